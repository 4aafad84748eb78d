"""Brute force vs menu vs extensive on tiny synthetic cases, plus stochastic invariants.

Known optima are derived here by brute-force enumeration scored by the simulator kernel on
each combination's own draws (never copied from a run).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from wrbus_opt.optimise.settings import SolveSettings
from wrbus_opt.optimise.solve_plan import solve_menu
from wrbus_opt.simulate.kernel import charge_plan, simulate
from wrbus_opt.simulate.options import OptionSpace
from wrbus_opt.simulate.risk import RiskSpec
from wrbus_opt.validation.ladder import (
    brute_force,
    case_menu,
    load_case,
    random_case,
    synthetic_draws,
    validate_solver,
)

REL_TOL = 1e-6
SPACE = OptionSpace(buffer_levels=(1.0, 1.2))
VALIDATION_DIR = Path(__file__).resolve().parents[2] / "instances" / "validation"


def _close(a: float, b: float) -> bool:
    return abs(a - b) <= REL_TOL * max(1.0, abs(b))


@pytest.mark.parametrize("seed", range(8))
@pytest.mark.parametrize("site", [False, True])
def test_menu_extensive_brute_agree(seed: int, site: bool) -> None:
    case = random_case(seed, n_blocks=2, n_scenarios=6)
    menu, en = case_menu(case, dataclasses.replace(SPACE, site_chargers=site))
    for measure, alpha in [("fleet-mean", 0.1), ("per-block", 0.2), ("joint", 0.0)]:
        spec = RiskSpec(measure, alpha)
        brute = brute_force(case, menu, spec, site)
        for form in ("menu", "extensive"):
            plan = solve_menu(menu, en, spec, SolveSettings(formulation=form, site_chargers=site))
            if np.isinf(brute.cost_usd_per_day):
                assert plan.status == "infeasible"
                assert plan.min_achievable_risk == pytest.approx(brute.min_risk)
            else:
                assert plan.status == "optimal"
                assert _close(plan.objective_usd_per_day, brute.cost_usd_per_day), (form, spec)


def test_three_blocks_joint_k1() -> None:
    case = random_case(11, n_blocks=3, n_scenarios=5)
    menu, en = case_menu(case, OptionSpace(buffer_levels=(1.0,)))
    spec = RiskSpec("joint", 0.2, 1)
    brute = brute_force(case, menu, spec, False)
    for form in ("menu", "extensive"):
        assert _close(solve_menu(menu, en, spec, SolveSettings(formulation=form)).objective_usd_per_day,
                      brute.cost_usd_per_day)  # fmt: skip


@pytest.mark.parametrize("measure", ["fleet-mean", "per-block", "joint"])
def test_infeasible_alpha_reports_min_risk(measure: str) -> None:
    case = random_case(0, n_blocks=2, n_scenarios=6, energy_scale=1.8)
    menu, en = case_menu(case, SPACE)
    floor = brute_force(case, menu, RiskSpec(measure, 1.0), False).min_risk
    assert floor > 0  # by construction of the case: some scenario fails under every option
    target = RiskSpec(measure, floor / 2)
    assert np.isinf(brute_force(case, menu, target, False).cost_usd_per_day)
    for form in ("menu", "extensive"):
        p = solve_menu(menu, en, target, SolveSettings(formulation=form))
        assert p.status == "infeasible" and p.choice is None
        assert p.min_achievable_risk == pytest.approx(floor)
    at_floor = solve_menu(menu, en, RiskSpec(measure, floor), SolveSettings())
    assert at_floor.status == "optimal"


def test_one_scenario_equals_deterministic() -> None:
    """S = 1: the stochastic model is the deterministic "no block may fail" model."""
    case = dataclasses.replace(random_case(5, n_blocks=2), n_scenarios=1)
    menu, en = case_menu(case, SPACE)
    # deterministic model by hand: per block, the cheapest option that does not fail
    det = sum(
        min(menu.cost_usd_per_day[o] for o in menu.block_options(b) if not menu.fail[o, 0])
        for b in range(menu.n_blocks)
    )
    # with S = 1 any alpha < 1 forbids every failure for per-block and joint (k = 0);
    # fleet-mean needs alpha < 1/B
    for measure, alpha in (("fleet-mean", 0.4 / menu.n_blocks), ("per-block", 0.5), ("joint", 0.5)):
        for form in ("menu", "extensive"):
            plan = solve_menu(menu, en, RiskSpec(measure, alpha), SolveSettings(formulation=form))
            assert _close(plan.objective_usd_per_day, det)


def test_identical_scenarios_equal_one() -> None:
    case = random_case(6, n_blocks=2, n_scenarios=1)
    menu1, en1 = case_menu(case, SPACE)
    rep = 4
    menu4 = dataclasses.replace(
        menu1, fail=np.repeat(menu1.fail, rep, axis=1), weights=np.full(rep, 1 / rep),
        day_index=np.zeros(rep, dtype=np.int64),
    )  # fmt: skip
    en4 = dataclasses.replace(
        en1, trip_kwh=np.repeat(en1.trip_kwh, rep, axis=2),
        lay_kwh=np.repeat(en1.lay_kwh, rep, axis=2),
    )  # fmt: skip
    for form in ("menu", "extensive"):
        one = solve_menu(menu1, en1, RiskSpec("joint", 0.0), SolveSettings(formulation=form)).objective_usd_per_day
        four = solve_menu(menu4, en4, RiskSpec("joint", 0.0), SolveSettings(formulation=form)).objective_usd_per_day
        assert _close(one, four)


def test_cost_monotone_in_alpha_and_alpha_one_is_do_nothing() -> None:
    case = random_case(2, n_blocks=3, n_scenarios=8)
    menu, en = case_menu(case, OptionSpace())
    costs = [solve_menu(menu, en, RiskSpec("fleet-mean", a), SolveSettings()).objective_usd_per_day
             for a in (0.0, 0.05, 0.1, 0.2, 0.4, 1.0)]  # fmt: skip
    finite = [c for c in costs if np.isfinite(c)]
    assert all(a >= b - 1e-9 for a, b in zip(finite, finite[1:], strict=False))
    plan = solve_menu(menu, en, RiskSpec("fleet-mean", 1.0), SolveSettings())
    assert plan.objective_usd_per_day == pytest.approx(0.0, abs=1e-9)
    assert all(not r["heater"] and not r["opportunity_charging"] and r["buffer"] == 1.0
               for r in plan.blocks)  # fmt: skip


@pytest.mark.parametrize("site", [False, True])
def test_in_sample_failure_equals_simulator(site: bool) -> None:
    case = random_case(4, n_blocks=3, n_scenarios=10)
    menu, en = case_menu(case, dataclasses.replace(SPACE, site_chargers=site))
    plan = solve_menu(menu, en, RiskSpec("fleet-mean", 0.15), SolveSettings(formulation="menu", site_chargers=site))
    o = np.asarray(plan.choice)
    oc = menu.opportunity_charging[o]
    draws = synthetic_draws(case, menu.heater[o], menu.buffer[o])
    full = charge_plan(case.tt, case.params, oc, menu.buffer[o])
    keep = np.zeros(len(full.charge_kwh), dtype=bool)
    for b, oi in enumerate(o):
        if oc[b]:
            keep |= (case.tt.trip_block == b) & np.isin(case.tt.lay_terminal,
                                                         menu.option_terminals[oi])  # fmt: skip
    res = simulate(case.tt, draws, type(full)(np.where(keep, full.charge_kwh, 0.0)), case.params)
    assert np.array_equal(res.failed, menu.fail[o])
    assert plan.in_sample_failure == pytest.approx(res.failed.mean())


def test_validate_solver_on_checked_in_cases() -> None:
    folders = sorted(p for p in VALIDATION_DIR.iterdir() if (p / "case.json").is_file())
    assert folders
    table = validate_solver(folders[:1], alphas=(0.0, 0.2), measures=("fleet-mean", "joint"))
    assert len(table) == 4 and table["agree"].all()


# --- second solver: SCIP (pyscipopt, a dev dependency) on the same validation MILPs ------------
# Tolerance of "equal objectives": |HiGHS - SCIP| <= SCIP_REL_TOL * max(1, |SCIP|). HiGHS runs
# the default profile (mip_rel_gap 1e-6) and SCIP with rel_gap 1e-9, so two proven optima may
# differ by HiGHS's gap at most; 1e-6 relative is that gap (objectives are a few hundred USD/day).
SCIP_REL_TOL = 1e-6
SCIP_SPECS = [("fleet-mean", 0.0), ("fleet-mean", 0.1), ("fleet-mean", 0.3), ("per-block", 0.2),
              ("per-block", 0.6), ("joint", 0.0), ("joint", 0.3)]  # fmt: skip
SCIP_CASES = {  # the shipped validation cases, a larger random one, one infeasible at low alpha
    "tiny-1": lambda: load_case(VALIDATION_DIR / "tiny-1"),
    "tiny-2": lambda: load_case(VALIDATION_DIR / "tiny-2"),
    "random-2": lambda: random_case(2, n_blocks=3, n_scenarios=8),
    "hot-0": lambda: random_case(0, n_blocks=2, n_scenarios=6, energy_scale=1.8),
}


def _scip():
    from pyomo.contrib.solver.common.base import Availability
    from pyomo.contrib.solver.solvers.scip.scip_direct import ScipDirect

    opt = ScipDirect()
    assert opt.available() in (Availability.FullLicense, Availability.LimitedLicense), (
        "SCIP cross-check needs pyscipopt (a dev dependency: pip install -e '.[dev]')"
    )
    return opt


@pytest.mark.second_solver
@pytest.mark.parametrize("site", [False, True])
@pytest.mark.parametrize("form", ["menu", "extensive"])
@pytest.mark.parametrize("case_name", list(SCIP_CASES))
def test_second_solver_scip_agrees_with_highs(case_name: str, form: str, site: bool) -> None:
    """SCIP and HiGHS solve the same Pyomo model (each a fresh build): both terminate optimal
    (or both infeasible) with equal objectives, and SCIP's choice meets the risk target by the
    menu's own fail rows."""
    from pyomo.contrib.solver.common.results import TerminationCondition as TC

    from wrbus_opt.optimise.menu import ModelOptions
    from wrbus_opt.optimise.model.menu_model import chosen_options
    from wrbus_opt.optimise.plan import build_formulation
    from wrbus_opt.optimise.solve import load_profile, solve_model
    from wrbus_opt.simulate.risk import risk_value

    scip = _scip()
    case = SCIP_CASES[case_name]()
    menu, en = case_menu(case, dataclasses.replace(SPACE, site_chargers=site))
    statuses = []
    for measure, alpha in SCIP_SPECS:
        opts = ModelOptions(RiskSpec(measure, alpha), site_chargers=site)
        m_h, _ = build_formulation(menu, en, opts, form)
        highs = solve_model(m_h, load_profile("highs"))
        m_s, var = build_formulation(menu, en, opts, form)
        res = scip.solve(m_s, load_solutions=False, raise_exception_on_nonoptimal_result=False,
                         rel_gap=1e-9, abs_gap=0.0, time_limit=60.0)  # fmt: skip
        tc = res.termination_condition
        where = (case_name, form, site, measure, alpha, highs.status, tc)
        statuses.append(highs.status)
        if highs.status == "infeasible":
            assert tc in (TC.provenInfeasible, TC.infeasibleOrUnbounded), where
            continue
        assert highs.status == "optimal", where
        assert tc == TC.convergenceCriteriaSatisfied, where
        scip_obj = float(res.incumbent_objective)
        assert abs(highs.objective - scip_obj) <= SCIP_REL_TOL * max(1.0, abs(scip_obj)), where
        res.solution_loader.load_vars()
        choice = chosen_options(m_s, menu, var)
        assert (choice >= 0).all(), where
        fail = np.asarray(menu.fail, dtype=bool)[choice]
        assert risk_value(fail, menu.weights, RiskSpec(measure, alpha)) <= alpha + 1e-9, where
    assert statuses.count("optimal") >= 2  # the comparison compared objectives
    if case_name == "hot-0":  # by construction (test_infeasible_alpha_reports_min_risk)
        assert "infeasible" in statuses
