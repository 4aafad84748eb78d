"""A plan's daily cost split by term of eq. cost (formulations/cost.md), from plan.json alone.

Each block's ``cost_usd_per_day`` is ``c_o`` = heater + fuel + opportunity charging + buffer
(:func:`wrbus_opt.cost.cost_terms_usd_per_day`). With the instance's parameters the first three
are priced from the block's levers and ``fuel_l``, and the buffer term is what remains of
``c_o`` (the buffer's base hours come from the timetable, which the plan does not carry). The
siting capital is :func:`wrbus_opt.cost.siting_cost_usd_per_day` of the plan's terminals
(with the parameters) or the objective less the blocks' costs (without).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from wrbus_opt.cost import cost_rates, siting_cost_usd_per_day

TERM_LABELS = (
    ("heater_usd_per_day", "fuel-fired heaters (capital, annuitised)"),
    ("fuel_usd_per_day", "heater fuel"),
    ("opp_usd_per_day", "opportunity-charging access"),
    ("bus_type_usd_per_day", "larger battery packs (capital premium, annuitised)"),
    ("buffer_usd_per_day", "schedule buffers"),
    ("siting_usd_per_day", "charger sites and chargers (capital, annuitised)"),
    ("spares_usd_per_day", "spare buses (capital annuitised, standby drivers)"),
)
"""Terms in the order shown, with their labels."""


@dataclass(frozen=True)
class CostBreakdown:
    """Daily cost of a plan by term [USD/day]; a term is None when it cannot be told apart.

    Attributes
    ----------
    heater_usd_per_day, fuel_usd_per_day, opp_usd_per_day, buffer_usd_per_day : float or None
        The terms of ``c_o``; the buffer term is what remains of it after the others and the
        pack premiums.
    blocks_usd_per_day : float
        Sum of the blocks' ``cost_usd_per_day``.
    siting_usd_per_day : float
    objective_usd_per_day : float
        The plan's objective.
    priced : bool
        True: the per-block terms were priced with the instance's parameters.
    """

    heater_usd_per_day: float | None
    fuel_usd_per_day: float | None
    opp_usd_per_day: float | None
    buffer_usd_per_day: float | None
    blocks_usd_per_day: float
    siting_usd_per_day: float
    objective_usd_per_day: float
    priced: bool
    spares_usd_per_day: float = 0.0
    bus_type_usd_per_day: float | None = 0.0
    """The blocks' pack premiums (``bus_type_usd_per_day``, part of ``c_o``; menu.md "Bus
    types")."""

    def rows(self) -> list[tuple[str, float | None]]:
        """``(label, USD/day)`` per term, in :data:`TERM_LABELS` order."""
        return [(label, getattr(self, key)) for key, label in TERM_LABELS]

    def block_rows(self) -> list[tuple[str, float | None]]:
        """The per-block terms of :meth:`rows` (all but siting)."""
        return [r for (key, _), r in zip(TERM_LABELS, self.rows(), strict=True)
                if key not in ("siting_usd_per_day", "spares_usd_per_day")]  # fmt: skip


def cost_breakdown(doc: dict[str, Any], params: Any | None) -> CostBreakdown:
    """The breakdown of plan ``doc`` (a plan.json object with blocks); ``params``: the
    instance's catalogue parameters, or None (then only blocks vs siting)."""
    blocks = doc["blocks"]
    total_blocks = float(sum(float(b["cost_usd_per_day"]) for b in blocks))
    objective = float(doc.get("objective_usd_per_day") or 0.0)
    spares = float((doc.get("cost_breakdown") or {}).get("spares", 0.0))  # formulations/spares.md
    packs = float(sum(float(b.get("bus_type_usd_per_day") or 0.0) for b in blocks))
    if params is None:
        return CostBreakdown(None, None, None, None, total_blocks,
                             max(objective - total_blocks - spares, 0.0), objective, False,
                             spares, packs)  # fmt: skip
    rates = cost_rates(params)
    heater = sum(rates.heater_usd_per_day for b in blocks if b["heater"])
    fuel = sum(rates.fuel_usd_per_l * float(b["fuel_l"]) for b in blocks)
    opp = sum(rates.opp_usd_per_block_day for b in blocks if b["opportunity_charging"])
    terms = doc.get("terminals") or []
    siting = siting_cost_usd_per_day(rates, len(terms), sum(int(t["chargers"]) for t in terms))
    buffer = max(total_blocks - heater - fuel - opp - packs, 0.0)
    return CostBreakdown(float(heater), float(fuel), float(opp), float(buffer), total_blocks,
                         float(siting), objective, True, spares, packs)  # fmt: skip
