"""Brute-force oracle of a small instance: every combination of the raw levers, scored by the
simulator and priced by the simulator's cost (formulations/validation.md).

The oracle shares nothing with the optimiser's option menu: it does not enumerate the menu's
options, does not use the menu's scores, fail rows, option costs, eligible-terminal sets,
charger-occupancy intervals or clique rows, and imports nothing from :mod:`wrbus_opt.optimise`.
For every combination of per-block levers

    (heater_b, buffer_b, opportunity_charging_b)  for b = 1 .. B

it draws the in-sample scenarios of that *mixed* policy with the public trip-level scenario
generator (:func:`~wrbus_opt.trip_scenarios.draw_trip_scenarios`, the plan's seed, days and
draws), runs the simulator kernel (:func:`~wrbus_opt.simulate.kernel.simulate`, the full SoC
recursion, not the menu's compiled failure scorer) with the simulator's charge plan
(:func:`~wrbus_opt.simulate.policies.block_plan_charge`), and prices it with the simulator's
daily cost (:func:`~wrbus_opt.simulate.results.daily_cost_usd`, eq. cost of
:mod:`wrbus_opt.cost` -- the definition, shared on purpose). The risk measures are evaluated
here from their definitions (risk.md) on the kernel's failure matrix.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from datetime import date
from typing import Any

import numpy as np

from wrbus_opt.simulate.kernel import simulate
from wrbus_opt.simulate.policies import BlockPlan, block_plan_charge
from wrbus_opt.simulate.results import daily_cost_usd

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
class _TripsAsLegs:
    """A timetable with one "leg" per trip, for the kernel on trip-level draws."""

    block_ids: np.ndarray
    leg_block: np.ndarray
    trip_block: np.ndarray
    trip_first_leg: np.ndarray
    trip_last_leg: np.ndarray
    block_first_trip: np.ndarray
    block_n_trips: np.ndarray
    leg_distance_km: np.ndarray
    lay_after_trip: np.ndarray


@dataclass(frozen=True)
class _Draws:
    leg_kwh: np.ndarray
    lay_kwh: np.ndarray
    leg_fuel_l: np.ndarray
    lay_fuel_l: np.ndarray


def trips_as_legs(tt: Any) -> _TripsAsLegs:
    """The kernel's timetable view of trip-level draws: leg ``k`` is trip ``k``."""
    k = np.arange(len(tt.trip_block), dtype=np.int64)
    km = np.add.reduceat(np.asarray(tt.leg_distance_km, float), np.asarray(tt.trip_first_leg))
    return _TripsAsLegs(
        np.asarray(tt.block_ids), np.asarray(tt.trip_block), np.asarray(tt.trip_block), k, k,
        np.asarray(tt.block_first_trip), np.asarray(tt.block_n_trips), km,
        np.asarray(tt.lay_after_trip, bool),
    )  # fmt: skip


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


def brute_force_levers(tt: Any, weather_by_day: dict[date, Any], params: Any, model: Any,
                       spec: Any, grid: LeverGrid = DEFAULT_GRID) -> BruteTable:  # fmt: skip
    """Score and price every combination of ``grid``'s levers over the blocks of ``tt``
    (``grid.per_block ** B`` kernel runs; draws once per (heater, buffer) combination)."""
    from wrbus_opt.trip_scenarios import draw_trip_scenarios, spec_day_tables

    n_b = len(tt.block_ids)
    view = trips_as_legs(tt)
    tables = spec_day_tables(spec, weather_by_day, params, model)
    heaters, buffers, ocs, fails, costs = [], [], [], [], []
    for h in itertools.product(grid.heater_choices, repeat=n_b):
        hv = np.array(h, dtype=bool)
        for b in itertools.product(grid.buffer_levels, repeat=n_b):
            bv = np.array(b, dtype=float)
            d = draw_trip_scenarios(tt, weather_by_day, params, model, spec, hv, bv, tables)
            draws = _Draws(d.trip_kwh, d.lay_kwh, d.leg_fuel_l, d.lay_fuel_l)
            for oc in itertools.product(grid.charging_choices, repeat=n_b):
                plan = BlockPlan("brute", hv, bv, np.array(oc, dtype=bool))
                res = simulate(view, draws, block_plan_charge(tt, params, plan), params)
                fuel_l_per_day = float(res.fuel_l.mean(axis=1).sum())
                cost = daily_cost_usd(tt, plan, fuel_l_per_day, params)["cost_usd_per_day"]
                heaters.append(hv)
                buffers.append(bv)
                ocs.append(plan.opportunity_charging)
                fails.append(res.failed)
                costs.append(cost)
    return BruteTable(np.array(heaters), np.array(buffers), np.array(ocs), np.array(fails),
                      np.array(costs, dtype=float),
                      tuple(str(b) for b in tt.block_ids))  # fmt: skip
