"""Intervention policies: fleet-level levers turned into per-block arrays, or a per-block plan.

A :class:`Policy` is the seed paper's intervention vector ``u = (u_ffh, u_opp, b_buf)``
(section "Block-feasibility simulation and interventions"); :data:`SEED_POLICIES` are the
seed's four fixed policies (Table "decision"), used by ``wrbus benchmark`` and by the frontier.
:func:`policy_arrays` turns a policy into the per-block heater / buffer / opportunity-charging
arrays the scenario generator and the kernel consume; :func:`block_plan_of` reads the same
arrays from an optimiser ``plan.json`` (:mod:`wrbus_opt.simulate.plan_schema`), and
:func:`block_plan_charge` gives the kernel the charger energy of either.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from wrbus_opt.errors import InputError
from wrbus_opt.simulate.kernel import ChargePlan, charge_plan, masked_plan
from wrbus_opt.simulate.plan_schema import PlanRecord, check_plan_instance

if TYPE_CHECKING:
    from wrbus_opt.energy.timetable import Timetable
    from wrbus_opt.parameters import Parameters


@dataclass(frozen=True)
class Policy:
    """Fleet-level levers.

    Attributes
    ----------
    name : str
    ffh_fraction : float [1]
        Share of blocks with a fuel-fired heater, in [0, 1].
    buffer : float [1]
        Multiplicative schedule buffer ``b_buf >= 1`` (layover after trip k lengthened by
        ``(b - 1) * trip_running_s[k]``).
    opportunity_charging : bool
        Blocks may charge during eligible layovers.
    """

    name: str
    ffh_fraction: float
    buffer: float
    opportunity_charging: bool

    def __post_init__(self) -> None:
        src = f"policy {self.name!r}"
        if not isinstance(self.name, str) or not self.name:
            raise InputError(src, "name", "expected a non-empty name")
        f = self.ffh_fraction
        if isinstance(f, bool) or not isinstance(f, int | float) or not (0.0 <= f <= 1.0):
            raise InputError(src, "ffh_fraction", f"expected a number in [0, 1], got {f!r}")
        b = self.buffer
        if isinstance(b, bool) or not isinstance(b, int | float) or not math.isfinite(b):
            raise InputError(src, "buffer", f"expected a finite number >= 1, got {b!r}")
        if b < 1.0:
            raise InputError(src, "buffer", f"expected >= 1 (1 = no buffer), got {b!r}")
        if not isinstance(self.opportunity_charging, bool | np.bool_):
            raise InputError(
                src,
                "opportunity_charging",
                f"expected True/False, got {self.opportunity_charging!r}",
            )


SEED_POLICIES: tuple[Policy, ...] = (
    Policy("weather-blind seasonal no-deploy", 0.0, 1.0, False),
    Policy("fixed 10% buffer", 0.0, 1.1, False),
    Policy("industry FFH-only", 1.0, 1.0, False),
    Policy("full robust", 1.0, 1.1, True),
)
"""The seed paper's four fixed policies (Table "decision"): ``(name, ffh_fraction, buffer,
opportunity_charging)``, every block alike."""


@dataclass(frozen=True, eq=False)
class BlockPlan:
    """Per-block lever arrays of one policy.

    Attributes
    ----------
    name : str
    heater : numpy.ndarray (B,) bool
    buffer : numpy.ndarray (B,) float [1]
    opportunity_charging : numpy.ndarray (B,) bool
    terminal_open : numpy.ndarray (T,) bool or None
        Terminals with a charger (None = all terminals).
    block_terminals : tuple of (tuple of int or None) or None
        Per block, the terminal indices it may charge at (None: it does not charge); None for
        the whole field = every open terminal (a fleet policy).
    terminal_chargers : numpy.ndarray (T,) int or None
        Chargers per terminal of a sited plan (None: not sited, no siting cost).
    """

    name: str
    heater: np.ndarray
    buffer: np.ndarray
    opportunity_charging: np.ndarray
    terminal_open: np.ndarray | None = None
    block_terminals: tuple[tuple[int, ...] | None, ...] | None = None
    terminal_chargers: np.ndarray | None = None


def policy_arrays(policy: Policy, block_demand_kwh: np.ndarray) -> BlockPlan:
    """Per-block arrays of a fleet policy.

    Parameters
    ----------
    policy : Policy
    block_demand_kwh : numpy.ndarray (B,) [kWh]
        Energy demand used to rank blocks for heaters (e.g. the no-heater mean block energy of
        the scenario set).

    Returns
    -------
    BlockPlan

    Notes
    -----
    FFH fraction ``F``: heaters go on the ``round(F * B)`` blocks with the highest energy
    demand (ties broken by block order, stable sort): the heater removes cabin load where the
    battery is shortest. ``round`` is Python's (half to even).
    """
    demand = np.asarray(block_demand_kwh, dtype=float)
    n = len(demand)
    k = int(round(policy.ffh_fraction * n))
    heater = np.zeros(n, dtype=bool)
    heater[np.argsort(-demand, kind="stable")[:k]] = True
    return BlockPlan(
        name=policy.name,
        heater=heater,
        buffer=np.full(n, float(policy.buffer)),
        opportunity_charging=np.full(n, bool(policy.opportunity_charging)),
    )


def block_plan_of(plan: PlanRecord, tt: Timetable, instance_hash: str) -> BlockPlan:
    """The per-block arrays of a ``plan.json`` record (:func:`wrbus_opt.simulate.plan_schema.read_plan`),
    indexed by the timetable's blocks and terminals.

    Each block charges only at its own ``terminals`` (the option the optimiser chose); a sited
    plan opens only its ``terminals`` (with their charger counts, priced by
    :func:`~wrbus_opt.simulate.results.daily_cost_usd`).

    Raises
    ------
    InputError
        The plan belongs to another instance or does not name each block once
        (:func:`wrbus_opt.simulate.plan_schema.check_plan_instance`).
    """
    block_ids = [str(b) for b in tt.block_ids]
    terminal_ids = [str(t) for t in tt.terminal_ids]
    check_plan_instance(plan, instance_hash, block_ids, terminal_ids)
    bindex = {b: i for i, b in enumerate(block_ids)}
    tindex = {t: i for i, t in enumerate(terminal_ids)}
    n = len(block_ids)
    heater, oc = np.zeros(n, dtype=bool), np.zeros(n, dtype=bool)
    buffer = np.ones(n)
    terms: list[tuple[int, ...] | None] = [None] * n
    for d in plan.blocks:
        i = bindex[d.block_id]
        heater[i], oc[i], buffer[i] = d.heater, d.opportunity_charging, d.buffer
        terms[i] = tuple(sorted(tindex[t] for t in d.terminals)) if d.opportunity_charging else None
    terminal_open = chargers = None
    if plan.site_chargers:
        terminal_open = np.zeros(len(terminal_ids), dtype=bool)
        chargers = np.zeros(len(terminal_ids), dtype=int)
        for t in plan.terminals:
            terminal_open[tindex[t.terminal_id]] = True
            chargers[tindex[t.terminal_id]] = t.chargers
    return BlockPlan(name=plan.name, heater=heater, buffer=buffer, opportunity_charging=oc,
                     terminal_open=terminal_open, block_terminals=tuple(terms),
                     terminal_chargers=chargers)  # fmt: skip


def block_plan_charge(tt: Timetable, params: Parameters, plan: BlockPlan) -> ChargePlan:
    """The kernel's charger energy per layover under ``plan``: eq. soc's charging of every
    eligible layover of a charging block, at open terminals, restricted to the block's own
    terminal subset when the plan names one (:func:`~wrbus_opt.simulate.kernel.masked_plan`)."""
    charge = charge_plan(tt, params, plan.opportunity_charging, plan.buffer, plan.terminal_open)
    if plan.block_terminals is None:
        return charge
    return masked_plan(tt, charge, list(plan.block_terminals))
