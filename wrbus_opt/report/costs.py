"""A plan's daily cost split by term of eq. cost (formulations/cost.md), from plan.json alone.

The split is the one of the solve, :func:`wrbus_opt.cost.cost_breakdown_usd_per_day` (what
plan.json's ``cost_breakdown`` holds), applied to the plan's blocks and terminals: each block's
``cost_usd_per_day`` is ``c_o`` = heater + fuel + opportunity charging + pack premium + buffer;
with the instance's parameters the heater, fuel and charging terms are priced from the block's
levers and ``fuel_l``, the buffer term is what remains of ``c_o`` (the buffer's base hours come
from the timetable, which the plan does not carry), and the siting capital is the breakdown's
siting terms (:data:`wrbus_opt.cost.SITING_KEYS`). Without the parameters: the blocks' costs
and the objective less them. This module only arranges the terms for the report.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from wrbus_opt.cost import SITING_KEYS, cost_breakdown_usd_per_day, cost_rates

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
    terms = doc.get("terminals") or []
    col = lambda key, kind: np.array([kind(b[key]) for b in blocks], dtype=kind)  # noqa: E731
    cb = cost_breakdown_usd_per_day(
        cost_rates(params), col("heater", bool), col("opportunity_charging", bool),
        col("fuel_l", float), col("cost_usd_per_day", float), len(terms),
        sum(int(t["chargers"]) for t in terms), packs, spares,
    )  # fmt: skip
    return CostBreakdown(cb["heaters"], cb["fuel"], cb["opportunity_charging"], cb["buffers"],
                         total_blocks, float(sum(cb[k] for k in SITING_KEYS)), objective, True,
                         cb["spares"], cb["bus_type_capital"])  # fmt: skip
