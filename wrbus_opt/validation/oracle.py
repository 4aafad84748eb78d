"""Brute-force oracle of a small instance: every combination of the raw levers, scored by the
simulator and priced by the simulator's cost (formulations/validation.md).

The oracle shares nothing with the optimiser's option menu: it does not enumerate the menu's
options, does not use the menu's scores, fail rows, option costs, eligible-terminal sets,
charger-occupancy intervals or clique rows, and imports nothing from :mod:`wrbus_opt.optimise`.
For every combination of per-block levers

    (heater_b, buffer_b, opportunity_charging_b)  for b = 1 .. B

it draws the in-sample scenarios of that *mixed* policy as the public trip-level scenario
generator does (:func:`~wrbus_opt.scenarios.trip_draws.draw_trip_scenarios`, the plan's seed, days and
draws; :func:`policy_draws` runs its steps, the normals once per day), runs the simulator kernel (:func:`~wrbus_opt.simulate.kernel.simulate`, the full SoC
recursion, not the menu's compiled failure scorer) with the simulator's charge plan
(:func:`~wrbus_opt.simulate.policies.block_plan_charge`), and prices it with the simulator's
daily cost (:func:`~wrbus_opt.simulate.results.daily_cost_usd`, eq. cost of
:mod:`wrbus_opt.cost` -- the definition, shared on purpose). The risk measures are evaluated
here from their definitions (risk.md) on the kernel's failure matrix.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from wrbus_opt.scenarios.trip_draws import spec_tables
from wrbus_opt.simulate.kernel import simulate
from wrbus_opt.simulate.policies import BlockPlan, block_plan_charge
from wrbus_opt.simulate.results import daily_cost_usd
from wrbus_opt.simulate.trip_view import TripTimetable, trip_timetable

if TYPE_CHECKING:
    from wrbus_opt.energy.context import EnergyContext
    from wrbus_opt.scenarios.spec import ScenarioSpec

RISK_TOL = 1e-9
"""A combination meets ``alpha`` when its measure is ``<= alpha + RISK_TOL`` [1] (the MILP's
rows carry the same slack, for targets met exactly by counts)."""


@dataclass(frozen=True)
class LeverGrid:
    """The raw levers of one block.

    Attributes
    ----------
    buffer_levels : tuple of float
        Schedule buffers [1] (``wrbus solve``'s default grid).
    heater_choices, charging_choices : tuple of bool
    """

    buffer_levels: tuple[float, ...] = (1.0, 1.05, 1.1, 1.2)
    heater_choices: tuple[bool, ...] = (False, True)
    charging_choices: tuple[bool, ...] = (False, True)

    @property
    def per_block(self) -> int:
        return len(self.buffer_levels) * len(self.heater_choices) * len(self.charging_choices)


DEFAULT_GRID = LeverGrid()


@dataclass(frozen=True)
class TripDrawArrays:
    """Trip-level draws in the kernel's layout: ``leg_kwh`` ``(K, S)`` trip energies [kWh],
    ``lay_kwh`` ``(K, S)`` [kWh], ``leg_fuel_l``/``lay_fuel_l`` ``(B, S)`` [L]."""

    leg_kwh: np.ndarray
    lay_kwh: np.ndarray
    leg_fuel_l: np.ndarray
    lay_fuel_l: np.ndarray


@dataclass(frozen=True, eq=False)
class BruteTable:
    """Every combination, scored and priced.

    Attributes
    ----------
    heater, opportunity_charging : numpy.ndarray (N, B) bool
    buffer : numpy.ndarray (N, B) float [1]
    failed : numpy.ndarray (N, B, S) bool
        The kernel's failure flags of combination ``n``.
    cost_usd_per_day : numpy.ndarray (N,) float [USD/day]
        :func:`~wrbus_opt.simulate.results.daily_cost_usd` with the expected daily fuel.
    block_ids : tuple of str
    """

    heater: np.ndarray
    buffer: np.ndarray
    opportunity_charging: np.ndarray
    failed: np.ndarray
    cost_usd_per_day: np.ndarray
    block_ids: tuple[str, ...]

    def risk(self, measure: str, k: int = 0) -> np.ndarray:
        """``(N,)`` the risk measure of every combination (uniform scenario weights)."""
        f = self.failed
        if measure == "fleet-mean":  # mean over blocks and scenarios
            return f.mean(axis=(1, 2))
        if measure == "per-block":  # worst block's failure probability
            return f.mean(axis=2).max(axis=1)
        if measure == "joint":  # P(more than k blocks fail in a scenario)
            return (f.sum(axis=1) > int(k)).mean(axis=1)
        raise ValueError(f"unknown measure {measure!r}")

    def best(self, measure: str, alpha: float, k: int = 0) -> int | None:
        """Index of the cheapest combination meeting ``alpha`` (the first in enumeration order
        among equal costs); None when none does."""
        ok = np.nonzero(self.risk(measure, k) <= float(alpha) + RISK_TOL)[0]
        if ok.size == 0:
            return None
        return int(ok[np.argmin(self.cost_usd_per_day[ok])])

    def describe(self, n: int) -> str:
        """``block:heater=0,buffer=1.05,opp=1;...`` of combination ``n``."""
        return ";".join(
            f"{b}:heater={int(self.heater[n, i])},buffer={self.buffer[n, i]:g},"
            f"opp={int(self.opportunity_charging[n, i])}"
            for i, b in enumerate(self.block_ids)
        )


def policy_draws(ctx: EnergyContext, spec: ScenarioSpec, heater: np.ndarray,
                 buffers: list[np.ndarray]) -> list[TripDrawArrays]:  # fmt: skip
    """The in-sample draws of the mixed policies ``(heater, buffers[i])``: the generator's own
    per-day step (:func:`~wrbus_opt.scenarios.trip_draws.day_trip_draws`, the one step of
    ``draw_trip_scenarios`` and of the optimiser's scoring) on every day, the trip energies
    computed once for the shared heater vector; ``tests/validation/test_validation_instances.py`` checks
    the equality with ``draw_trip_scenarios`` of each policy alone, bit for bit.
    ``ctx.tables``: those of ``spec``'s realisations (made here when None)."""
    from wrbus_opt.scenarios.trip_draws import day_trip_draws

    ctx = ctx.with_tables(spec_tables(ctx, spec))
    tt = ctx.tt

    n_k, n_b, n_r, n_s = len(tt.trip_block), len(tt.block_ids), spec.draws_per_day, spec.n_scenarios
    trip, leg_fuel = np.empty((n_k, n_s)), np.empty((n_b, n_s))
    lay = [np.empty((n_k, n_s)) for _ in buffers]
    lay_fuel = [np.empty((n_b, n_s)) for _ in buffers]
    policies = [(heater, bv) for bv in buffers]
    for d, day in enumerate(spec.days):
        cols = slice(d * n_r, (d + 1) * n_r)
        for i, dd in day_trip_draws(ctx, spec, day, policies):
            trip[:, cols], leg_fuel[:, cols] = dd.trip_kwh, dd.leg_fuel_l
            lay[i][:, cols], lay_fuel[i][:, cols] = dd.lay_kwh, dd.lay_fuel_l
    return [TripDrawArrays(trip, lay[i], leg_fuel, lay_fuel[i]) for i in range(len(buffers))]


def replicate_view(view: TripTimetable, n_copies: int) -> TripTimetable:
    """``n_copies`` copies of the timetable view side by side (copy ``c``'s block ``b`` is
    block ``c B + b``): one kernel run simulates ``n_copies`` independent fleets."""
    n_b, n_k = len(view.block_ids), len(view.trip_block)
    cb = np.repeat(np.arange(n_copies), n_k) * n_b
    ck = np.repeat(np.arange(n_copies), n_b) * n_k
    k = np.arange(n_copies * n_k, dtype=np.int64)
    trip_block = np.tile(view.trip_block, n_copies) + cb
    return TripTimetable(
        np.arange(n_copies * n_b), trip_block, trip_block, k, k,
        np.tile(view.block_first_trip, n_copies) + ck, np.tile(view.block_n_trips, n_copies),
        np.tile(view.leg_distance_km, n_copies), np.tile(view.lay_after_trip, n_copies),
        np.tile(view.block_span_s, n_copies),
    )  # fmt: skip


def brute_force_levers(ctx: EnergyContext, spec: ScenarioSpec,
                       grid: LeverGrid = DEFAULT_GRID) -> BruteTable:  # fmt: skip
    """Score and price every combination of ``grid``'s levers over the blocks of ``ctx.tt``.

    Per heater vector, the draws of every buffer vector (:func:`policy_draws`) are laid
    side by side with every charging vector as copies of the fleet (:func:`replicate_view`), so
    one :func:`~wrbus_opt.simulate.kernel.simulate` call runs ``(#buffers * #charging)^B``
    independent fleets; each copy is exactly the kernel run of that combination alone (blocks
    never interact in the SoC recursion).
    """
    from wrbus_opt.simulate.kernel import ChargePlan

    tt, params = ctx.tt, ctx.params
    n_b = len(tt.block_ids)
    view = trip_timetable(tt)
    ctx = ctx.with_tables(spec_tables(ctx, spec))
    heaters, buffers, ocs, fails, costs = [], [], [], [], []
    oc_vectors = [np.array(oc, dtype=bool)
                  for oc in itertools.product(grid.charging_choices, repeat=n_b)]  # fmt: skip
    for h in itertools.product(grid.heater_choices, repeat=n_b):
        hv = np.array(h, dtype=bool)
        plans, trip, lay, fuel = [], [], [], []
        bvs = [np.array(b, dtype=float) for b in itertools.product(grid.buffer_levels, repeat=n_b)]
        for bv, d in zip(bvs, policy_draws(ctx, spec, hv, bvs),
                         strict=True):  # fmt: skip
            for oc in oc_vectors:
                plans.append(BlockPlan("brute", hv, bv, oc))
                trip.append(d.leg_kwh)  # trip energies, one "leg" per trip
                lay.append(d.lay_kwh)
                fuel.append(d.leg_fuel_l + d.lay_fuel_l)
        draws = TripDrawArrays(np.concatenate(trip), np.concatenate(lay), np.concatenate(fuel),
                       np.zeros((len(plans) * n_b, trip[0].shape[1])))  # fmt: skip
        charge = ChargePlan(np.concatenate([block_plan_charge(tt, params, p).charge_kwh
                                            for p in plans]))  # fmt: skip
        res = simulate(replicate_view(view, len(plans)), draws, charge, params)
        failed = res.failed.reshape(len(plans), n_b, -1)
        fuel_b = res.fuel_l.reshape(len(plans), n_b, -1)
        for i, plan in enumerate(plans):
            fuel_l_per_day = float(fuel_b[i].mean(axis=1).sum())
            heaters.append(plan.heater)
            buffers.append(plan.buffer)
            ocs.append(plan.opportunity_charging)
            fails.append(failed[i])
            costs.append(daily_cost_usd(tt, plan, fuel_l_per_day, params)["cost_usd_per_day"])
    return BruteTable(np.array(heaters), np.array(buffers), np.array(ocs), np.array(fails),
                      np.array(costs, dtype=float),
                      tuple(str(b) for b in tt.block_ids))  # fmt: skip
