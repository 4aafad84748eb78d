"""Solver validation ladder: tiny synthetic instances solved by brute force, menu and extensive.

A :class:`SyntheticCase` is pure data (``instances/validation/tiny-*/case.json``): a
timetable with the fields the kernel reads and a toy energy model whose draws use common
random numbers (the standard normals depend only on the seed, never on the policy). Brute
force enumerates every combination of per-block options, draws the *mixed* policy, runs the
simulator kernel on it, finds the chargers each terminal needs by a time sweep, and keeps the
cheapest combination meeting the risk target -- independently of the menu's scoring and of
the clique rows.
"""

from __future__ import annotations

import itertools
import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from wrbus_opt.cost import cost_rates, option_cost_usd_per_day
from wrbus_opt.energy.timetable import Timetable
from wrbus_opt.errors import InputError
from wrbus_opt.optimise.menu import Menu
from wrbus_opt.optimise.model.extensive import OptionEnergies
from wrbus_opt.optimise.options import build_menu
from wrbus_opt.optimise.settings import SolveSettings
from wrbus_opt.parameters import make_parameters
from wrbus_opt.simulate.kernel import charge_plan, masked_plan, simulate
from wrbus_opt.simulate.options import OptionSpace, option_intervals
from wrbus_opt.simulate.results import buffer_base_hours
from wrbus_opt.simulate.risk import RiskSpec, risk_value


@dataclass(frozen=True)
class SyntheticDraws:
    """Draws in the :class:`~wrbus_opt.scenarios.leg_draws.ScenarioDraws` layout."""

    leg_kwh: np.ndarray
    lay_kwh: np.ndarray
    leg_fuel_l: np.ndarray
    lay_fuel_l: np.ndarray
    day_index: np.ndarray


@dataclass(frozen=True)
class SyntheticCase:
    """A tiny validation instance (pure data).

    Attributes
    ----------
    tt : Timetable
        Leg durations, dwells and departures are 0 (the synthetic energies do not use them).
    leg_base_kwh : numpy.ndarray
        ``(L,)`` [kWh] traction + aux energy of each leg.
    leg_cabin_kwh : numpy.ndarray
        ``(L,)`` [kWh] electric cabin heating of each leg without a heater.
    lay_kw : float
        [kW] electric draw during a layover (cabin + aux) without a heater.
    heater_cut : float
        [1] share of cabin electric energy removed by the heater.
    fuel_l_per_kwh : float
        [L/kWh] heater fuel per kWh of cabin electric energy removed.
    sigma : float
        [1] log-normal noise of every leg and layover.
    n_scenarios, seed : int
    buffer_base_h : numpy.ndarray
        ``(B,)`` [h].
    params : Any
        Catalogue parameters.
    """

    name: str
    tt: Timetable
    leg_base_kwh: np.ndarray
    leg_cabin_kwh: np.ndarray
    lay_kw: float
    heater_cut: float
    fuel_l_per_kwh: float
    sigma: float
    n_scenarios: int
    seed: int
    buffer_base_h: np.ndarray
    params: Any = field(default_factory=make_parameters)


def synthetic_draws(case: SyntheticCase, heater: np.ndarray, buffer: np.ndarray,
                    n_scenarios: int | None = None, seed: int | None = None) -> SyntheticDraws:  # fmt: skip
    """Draws of a per-block (heater, buffer) policy; normals from ``seed`` only (CRN)."""
    tt = case.tt
    n_s = case.n_scenarios if n_scenarios is None else n_scenarios
    rng = np.random.default_rng(case.seed if seed is None else seed)
    z_leg = rng.standard_normal((len(tt.leg_block), n_s))
    z_lay = rng.standard_normal((len(tt.trip_block), n_s))
    z_day = rng.standard_normal(n_s)  # fleet-wide common shock (cross-block correlation)
    h_leg = np.asarray(heater, bool)[tt.leg_block]
    cabin = case.leg_cabin_kwh[:, None] * np.exp(case.sigma * (z_leg + z_day))
    cut = np.where(h_leg, case.heater_cut, 0.0)[:, None]
    leg = case.leg_base_kwh[:, None] * np.exp(0.3 * case.sigma * z_leg) + cabin * (1 - cut)
    dur = tt.buffered_layover_s(buffer)
    dur = np.where(tt.lay_after_trip, dur, 0.0)
    h_trip = np.asarray(heater, bool)[tt.trip_block]
    lay_cabin = (case.lay_kw * dur / 3600.0)[:, None] * np.exp(case.sigma * (z_lay + z_day))
    lay_cut = np.where(h_trip, case.heater_cut, 0.0)[:, None]
    lay = lay_cabin * (1 - lay_cut)
    n_b = len(tt.block_ids)
    fuel_leg = np.zeros((n_b, n_s))
    np.add.at(fuel_leg, tt.leg_block, cabin * cut * case.fuel_l_per_kwh)
    fuel_lay = np.zeros((n_b, n_s))
    np.add.at(fuel_lay, tt.trip_block, lay_cabin * lay_cut * case.fuel_l_per_kwh)
    return SyntheticDraws(
        leg.astype(np.float32), lay.astype(np.float32), fuel_leg, fuel_lay,
        np.zeros(n_s, dtype=np.int64),
    )  # fmt: skip


def random_case(seed: int, n_blocks: int = 2, n_trips: int = 3, n_terminals: int = 2,
                n_scenarios: int = 6, legs_per_trip: int = 2,
                energy_scale: float = 1.0) -> SyntheticCase:  # fmt: skip
    """A random tiny case; energies scaled so that failures are neither rare nor certain."""
    rng = np.random.default_rng(seed)
    leg_block: list[int] = []
    leg_trip: list[int] = []
    trip_block: list[int] = []
    first: list[int] = []
    last: list[int] = []
    lay_after: list[bool] = []
    lay_dur: list[float] = []
    lay_start: list[float] = []
    lay_term: list[int] = []
    running: list[float] = []
    k = 0
    for b in range(n_blocks):
        t_s = 6 * 3600 + rng.uniform(0, 1800)
        for p in range(n_trips):
            first.append(len(leg_block))
            for _ in range(legs_per_trip):
                leg_block.append(b)
                leg_trip.append(k)
            last.append(len(leg_block) - 1)
            trip_block.append(b)
            run = rng.uniform(2400, 4200)
            running.append(run)
            t_s += run
            has = p < n_trips - 1
            lay_after.append(has)
            d = rng.uniform(300, 1500) if has else 0.0
            lay_dur.append(d)
            lay_start.append(t_s)
            lay_term.append(int(rng.integers(n_terminals)) if has else -1)
            t_s += d
            k += 1
    n_legs = len(leg_block)
    tt = Timetable(
        block_ids=np.array([f"B{b}" for b in range(n_blocks)]),
        leg_block=np.array(leg_block), leg_trip=np.array(leg_trip),
        trip_block=np.array(trip_block), trip_first_leg=np.array(first),
        trip_last_leg=np.array(last),
        block_first_trip=np.arange(n_blocks) * n_trips,
        block_n_trips=np.full(n_blocks, n_trips),
        leg_distance_km=rng.uniform(3, 8, n_legs),
        leg_duration_s=np.zeros(n_legs), leg_dwell_s=np.zeros(n_legs),
        leg_depart_s=np.zeros(n_legs), leg_is_deadhead=np.zeros(n_legs, dtype=bool),
        lay_after_trip=np.array(lay_after), lay_duration_s=np.array(lay_dur),
        lay_start_s=np.array(lay_start), lay_terminal=np.array(lay_term),
        terminal_ids=np.array([f"T{t}" for t in range(n_terminals)]),
        trip_running_s=np.array(running),
    )  # fmt: skip
    params = make_parameters({
        "battery_usable_kwh": 100.0, "charger_capital_usd": 40000.0,
        "site_capital_usd": 20000.0, "opp_charging_usd_per_block_day": 15.0,
        "opp_charger_kw": 150.0,
    })  # fmt: skip
    budget = 100.0 * 0.8  # usable kWh between s_max and s_min
    per_leg = budget / (n_trips * legs_per_trip) * rng.uniform(1.05, 1.35) * energy_scale
    return SyntheticCase(
        name=f"random-{seed}", tt=tt,
        leg_base_kwh=per_leg * rng.uniform(0.5, 0.7, n_legs),
        leg_cabin_kwh=per_leg * rng.uniform(0.3, 0.5, n_legs),
        lay_kw=float(rng.uniform(3, 8)), heater_cut=0.35, fuel_l_per_kwh=0.12,
        sigma=0.15, n_scenarios=n_scenarios, seed=seed,
        buffer_base_h=buffer_base_hours(tt),
        params=params,
    )  # fmt: skip


def case_menu(case: SyntheticCase, space: OptionSpace) -> tuple[Menu, OptionEnergies]:
    """Kernel-scored menu (and extensive energies) of a case."""
    return build_menu(
        case.tt, lambda h, b: synthetic_draws(case, h, b), case.params,
        case.buffer_base_h, space,
    )  # fmt: skip


def max_occupancy(intervals: list[tuple[int, float, float]], n_terminals: int) -> np.ndarray:
    """Per terminal, the largest number of intervals covering one instant (time sweep)."""
    out = np.zeros(n_terminals, dtype=np.int64)
    for t in range(n_terminals):
        iv = [(a, z) for (tt_, a, z) in intervals if tt_ == t and z > a]
        for a, _ in iv:
            out[t] = max(out[t], sum(1 for (a2, z2) in iv if a2 <= a < z2))
    return out


@dataclass(frozen=True)
class BruteResult:
    """Cheapest combination meeting the target (``cost`` = inf when none does)."""

    cost_usd_per_day: float
    choice: tuple[int, ...] | None
    min_risk: float


def brute_force(
    case: SyntheticCase, menu: Menu, spec: RiskSpec, site_chargers: bool
) -> BruteResult:
    """Enumerate every combination of the menu's per-block options; score each with the
    kernel on the mixed policy's own draws (not the menu's fail rows)."""
    tt, params = case.tt, case.params
    rates = cost_rates(params)
    n_b = menu.n_blocks
    per_block = [menu.block_options(b) for b in range(n_b)]
    best, best_choice, min_risk = np.inf, None, np.inf
    n_t = len(tt.terminal_ids)
    for combo in itertools.product(*per_block):
        o = np.array(combo)
        hv, bv, ocv = menu.heater[o], menu.buffer[o], menu.opportunity_charging[o]
        draws = synthetic_draws(case, hv, bv)
        plan = masked_plan(
            tt, charge_plan(tt, params, ocv, bv),
            [menu.option_terminals[oi] if ocv[b] else None for b, oi in enumerate(o)],
        )  # fmt: skip
        res = simulate(tt, draws, plan, params)
        risk = risk_value(res.failed, menu.weights, spec)
        min_risk = min(min_risk, risk)
        fuel = res.fuel_l @ menu.weights
        cost = float(option_cost_usd_per_day(rates, hv, ocv, bv, fuel, case.buffer_base_h).sum())
        if site_chargers:
            iv = [x for b, oi in enumerate(o) if ocv[b]
                  for x in option_intervals(tt, b, float(bv[b]), plan.charge_kwh,
                                            menu.option_terminals[oi])]  # fmt: skip
            need = max_occupancy(iv, n_t)
            opened = {t for b, oi in enumerate(o) for t in menu.option_terminals[oi]}
            # capital and demand charge of the chargers (cost.md), priced from the catalogue
            cost += (rates.site_usd_per_day * len(opened) + (rates.charger_usd_per_day
                     + rates.demand_usd_per_charger_day) * need.sum())  # fmt: skip
        if risk <= spec.alpha + 1e-9 and cost < best - 1e-9:
            best, best_choice = cost, tuple(int(v) for v in o)
    return BruteResult(float(best), best_choice, float(min_risk))


CASE_FILE = "case.json"


def load_case(folder: str | Path) -> SyntheticCase:
    """Read ``case.json`` (keys: name, seed, n_blocks, n_trips, n_terminals, n_scenarios,
    legs_per_trip): the case is regenerated by :func:`random_case` from these."""
    path = Path(folder) / CASE_FILE
    if not path.is_file():
        raise InputError(path, None, "missing validation case file")
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise InputError(path, None, f"invalid JSON: {exc}") from None
    keys = ("seed", "n_blocks", "n_trips", "n_terminals", "n_scenarios", "legs_per_trip")
    for key in keys:
        if not isinstance(doc.get(key), int) or doc[key] < 1:
            raise InputError(path, key, "expected a positive integer")
    case = random_case(**{k: doc[k] for k in keys})
    return SyntheticCase(**{**case.__dict__, "name": str(doc.get("name", Path(folder).name))})


def validate_solver(
    folders: Sequence[str | Path],
    alphas: tuple[float, ...] = (0.0, 0.1, 0.3, 1.0),
    measures: tuple[str, ...] = ("fleet-mean", "per-block", "joint"),
    site_chargers: bool = False,
    profile: Any = None,
) -> pd.DataFrame:
    """Brute force vs menu vs extensive on each case folder.

    Returns
    -------
    pandas.DataFrame
        Columns: case, measure, alpha, site_chargers, brute_usd_per_day, menu_usd_per_day,
        extensive_usd_per_day, menu_status, extensive_status, agree.
    """
    from wrbus_opt.optimise.solve_plan import solve_menu

    rows = []
    space = OptionSpace(buffer_levels=(1.0, 1.2), site_chargers=site_chargers)
    for folder in folders:
        case = load_case(folder)
        menu, en = case_menu(case, space)
        for measure in measures:
            for alpha in alphas:
                spec = RiskSpec(measure, alpha, 0)
                brute = brute_force(case, menu, spec, site_chargers)
                res = {}
                for form in ("menu", "extensive"):
                    plan = solve_menu(menu, en, spec, SolveSettings(formulation=form, site_chargers=site_chargers, profile=profile))
                    res[form] = plan
                agree = all(
                    (np.isinf(brute.cost_usd_per_day) and p.status == "infeasible")
                    or abs(p.objective_usd_per_day - brute.cost_usd_per_day)
                    <= 1e-6 * max(1.0, brute.cost_usd_per_day)
                    for p in res.values()
                )
                rows.append({
                    "case": case.name, "measure": measure, "alpha": alpha,
                    "site_chargers": site_chargers, "brute_usd_per_day": brute.cost_usd_per_day,
                    "menu_usd_per_day": res["menu"].objective_usd_per_day,
                    "extensive_usd_per_day": res["extensive"].objective_usd_per_day,
                    "menu_status": res["menu"].status,
                    "extensive_status": res["extensive"].status, "agree": bool(agree),
                })  # fmt: skip
    return pd.DataFrame(rows)
