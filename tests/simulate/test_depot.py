"""Depot charging sets each block's start SoC (formulations/simulator.md, "Depot")."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from wrbus_opt.optimise.settings import SolveSettings
from wrbus_opt.optimise.solve_plan import solve_menu
from wrbus_opt.parameters import make_parameters, replace_parameters
from wrbus_opt.simulate.depot import depot_start_soc, depot_window_h
from wrbus_opt.simulate.kernel import ChargePlan, failures, simulate
from wrbus_opt.simulate.kernel_reference import simulate_loop
from wrbus_opt.simulate.options import OptionSpace
from wrbus_opt.simulate.risk import RiskSpec
from wrbus_opt.validation.ladder import brute_force, case_menu, random_case


def test_start_soc_by_hand():
    p = make_parameters({"battery_usable_kwh": 350.0, "depot_charger_kw": 50.0,
                         "depot_window_h": 4.0, "charging_efficiency": 0.92,
                         "soc_min": 0.15, "soc_max": 0.95})  # fmt: skip
    span = np.array([10.0, 22.0, 24.0, 25.0]) * 3600
    np.testing.assert_allclose(depot_window_h(span, p), [4.0, 2.0, 0.0, 0.0])
    # 22 h block: 2 h x 50 kW x 0.92 / 350 kWh on top of the reserve
    np.testing.assert_allclose(depot_start_soc(span, p),
                               [0.15 + 0.92 * 200 / 350, 0.15 + 0.92 * 100 / 350, 0.15, 0.15])
    assert depot_start_soc(span[:1], make_parameters())[0] == 0.95  # the catalogue: full


def _short_depot(case):
    """The case's fleet with a small depot charger and a short window: start below s_max."""
    params = replace_parameters(case.params, depot_charger_kw=10.0, depot_window_h=4.0)
    return dataclasses.replace(case, params=params)


def test_kernel_paths_agree_on_a_low_start():
    case = _short_depot(random_case(11, n_blocks=3, n_trips=3, n_scenarios=8))
    s0 = depot_start_soc(case.tt.block_span_s, case.params)
    assert (s0 < case.params.soc_max).all()  # the start really is lower here
    from wrbus_opt.validation.ladder import synthetic_draws

    n_b = len(case.tt.block_ids)
    d = synthetic_draws(case, np.zeros(n_b, bool), np.ones(n_b))
    charge = ChargePlan(np.zeros(len(case.tt.trip_block)))
    sim = simulate(case.tt, d, charge, case.params)
    ref = simulate_loop(case.tt, d.leg_kwh, d.lay_kwh, charge, case.params)
    np.testing.assert_array_equal(sim.failed, ref["failed"])
    np.testing.assert_allclose(sim.min_soc, ref["min_soc"])
    assert (sim.min_soc <= s0[:, None]).all()
    from wrbus_opt.simulate.scoring import kernel_trip_kwh

    f = failures(case.tt, kernel_trip_kwh(case.tt, d.leg_kwh), d.lay_kwh, charge.charge_kwh[None],
                 case.params)[0]  # fmt: skip
    np.testing.assert_array_equal(f, sim.failed)
    full = simulate(case.tt, d, charge, replace_parameters(case.params, depot_window_h=24.0,
                                                            depot_charger_kw=1000.0))  # fmt: skip
    assert sim.failed.sum() > full.failed.sum()  # here the lower start fails more (24 vs 21)


@pytest.mark.slow
@pytest.mark.parametrize("alpha", [0.0, 0.3])
def test_menu_extensive_and_brute_force_agree_on_a_low_start(alpha):
    case = _short_depot(random_case(11, n_blocks=3, n_trips=3, n_scenarios=8))
    menu, en = case_menu(case, OptionSpace())
    assert en.soc_start is not None and (en.soc_start < case.params.soc_max).all()
    spec = RiskSpec("fleet-mean", alpha)
    a = solve_menu(menu, en, spec, SolveSettings(formulation="menu"))
    b = solve_menu(menu, en, spec, SolveSettings(formulation="extensive"))
    bf = brute_force(case, menu, spec, site_chargers=False)
    assert a.status == b.status
    if bf.choice is None:
        assert a.status == "infeasible"
        return
    assert a.objective_usd_per_day == pytest.approx(bf.cost_usd_per_day, rel=1e-9, abs=1e-9)
    assert b.objective_usd_per_day == pytest.approx(bf.cost_usd_per_day, rel=1e-9, abs=1e-9)


def test_a_short_depot_window_makes_the_plan_dearer():
    """Same case, same target: starting lower can only cost more; here it does (45 vs 18.4)."""
    case = random_case(11, n_blocks=3, n_trips=3, n_scenarios=8)
    costs = []
    for c in (case, _short_depot(case)):
        menu, en = case_menu(c, OptionSpace())
        costs.append(solve_menu(menu, en, RiskSpec("fleet-mean", 0.3), SolveSettings(formulation="menu"))
                     .objective_usd_per_day)  # fmt: skip
    assert costs[1] > costs[0] + 1.0
