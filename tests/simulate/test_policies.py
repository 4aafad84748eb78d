"""Tests of policies, plan files and the policy summaries (cost, CI)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import binom
from test_kernel import make_timetable

from wrbus_opt.energy.context import EnergyContext
from wrbus_opt.errors import InputError
from wrbus_opt.parameters import daily_capital_usd, make_parameters
from wrbus_opt.simulate.bounds import clopper_pearson
from wrbus_opt.simulate.policies import BlockPlan, Policy, policy_arrays
from wrbus_opt.simulate.results import added_hours, daily_cost_usd


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [({"ffh_fraction": 1.2}, "ffh_fraction"), ({"ffh_fraction": -0.1}, "ffh_fraction"),
     ({"buffer": 0.9}, "buffer"), ({"buffer": float("nan")}, "buffer"),
     ({"opportunity_charging": "yes"}, "opportunity_charging"), ({"name": ""}, "name")],
)  # fmt: skip
def test_invalid_policy_rejected(kwargs, field):
    args = {"name": "p", "ffh_fraction": 0.5, "buffer": 1.0, "opportunity_charging": False}
    with pytest.raises(InputError, match=field):
        Policy(**(args | kwargs))


def test_heaters_on_highest_demand_blocks():
    plan = policy_arrays(Policy("p", 0.5, 1.1, True), np.array([5.0, 9.0, 1.0, 7.0]))
    assert plan.heater.tolist() == [False, True, False, True]
    assert plan.buffer.tolist() == [1.1] * 4 and plan.opportunity_charging.all()
    assert policy_arrays(Policy("p", 0.0, 1, False), np.ones(3)).heater.sum() == 0


def test_clopper_pearson_coverage_definition():
    lo, hi = clopper_pearson(np.array([3, 0, 10]), 10)
    # exact interval: P(X >= 3 | lo) = 0.025 and P(X <= 3 | hi) = 0.025
    assert binom.sf(2, 10, lo[0]) == pytest.approx(0.025, abs=1e-9)
    assert binom.cdf(3, 10, hi[0]) == pytest.approx(0.025, abs=1e-9)
    assert lo[1] == 0.0 and hi[2] == 1.0


def test_daily_cost_by_hand():
    p = make_parameters({})
    tt = make_timetable([[[1.0], [1.0], [1.0]], [[1.0], [1.0]]], running_s=np.full(5, 3600.0))
    plan = BlockPlan("x", np.array([True, False]), np.array([1.5, 1.0]), np.array([True, True]))
    # block 0 has two layovers, each + 0.5 * 3600 s
    assert added_hours(tt, plan.buffer) == pytest.approx(1.0)
    c = daily_cost_usd(tt, plan, fuel_l_per_day=10.0, params=p)
    heater = 12000 * 0.05 / (1 - 1.05**-10) / 365
    assert daily_capital_usd(12000, 0.05, 10, 365) == pytest.approx(heater)
    expected = heater + 1.2 * 10 + 60 * 2 + 45 * 1.0
    assert c["cost_usd_per_day"] == pytest.approx(expected)


# scenario-clustered fleet interval and one-sided bounds ------------------------------------

Z975, Z95 = 1.959963984540054, 1.6448536269514722  # standard normal quantiles


def _failed():
    """3 blocks x 4 scenarios; fleet fractions per scenario 1/3, 0, 2/3, 1/3."""
    return np.array([[1, 0, 1, 0], [0, 0, 1, 1], [0, 0, 0, 0]], dtype=bool)


def test_fleet_ci_is_clustered_by_scenario():
    from wrbus_opt.simulate.bounds import fleet_failure_ci

    mean, lo, hi = fleet_failure_ci(_failed())
    # f = (1/3, 0, 2/3, 1/3): mean 1/3, deviations (0, -1/3, 1/3, 0), var = (2/9)/3
    sd = np.sqrt(2.0 / 27.0)
    assert mean == pytest.approx(1 / 3)
    assert lo == pytest.approx(1 / 3 - Z975 * sd / 2.0)
    assert hi == pytest.approx(1 / 3 + Z975 * sd / 2.0)
    # perfectly correlated blocks: the clustered interval is wider than a pooled one
    together = np.repeat(np.array([[1, 0, 0, 1, 0, 0, 0, 0]], dtype=bool), 50, axis=0)
    _, lo_c, hi_c = fleet_failure_ci(together)
    p = 0.25
    pooled_half = Z975 * np.sqrt(p * (1 - p) / together.size)
    assert hi_c - lo_c > 5 * 2 * pooled_half
    assert fleet_failure_ci(np.zeros((3, 5), bool)) == (0.0, 0.0, 0.0)


def test_fleet_mean_upper_bound_by_hand():
    from wrbus_opt.simulate.bounds import fleet_mean_upper_bound

    ub = fleet_mean_upper_bound(_failed(), level=0.95)
    assert ub == pytest.approx(1 / 3 + Z95 * np.sqrt(2.0 / 27.0) / 2.0)
    assert fleet_mean_upper_bound(np.ones((2, 3), bool)) == 1.0
    assert fleet_mean_upper_bound(_failed()[:, :1]) == pytest.approx(1 / 3)  # S = 1: sd 0


def test_block_upper_bound_clopper_pearson_one_sided():
    from wrbus_opt.simulate.bounds import block_upper_bound

    ub = block_upper_bound(_failed(), level=0.9)
    # k = 0 of n = 4: (1 - p)^4 = 0.1 -> p = 1 - 0.1^(1/4)
    assert ub[2] == pytest.approx(1 - 0.1**0.25, rel=1e-12)
    # k = 2 of 4: P(X <= 2 | p_up) = 0.1
    assert binom.cdf(2, 4, ub[0]) == pytest.approx(0.1, abs=1e-12)
    assert block_upper_bound(np.ones((1, 4), bool))[0] == 1.0


def test_joint_upper_bound_counts_scenarios_with_more_than_k_failures():
    from wrbus_opt.simulate.bounds import joint_upper_bound

    failed = _failed()  # failed blocks per scenario: 1, 0, 2, 1
    # k = 1: only scenario 2 has more than one failed block -> x = 1 of 4
    ub = joint_upper_bound(failed, k=1, level=0.95)
    assert binom.cdf(1, 4, ub) == pytest.approx(0.05, abs=1e-12)
    # k = 2: no scenario -> 1 - 0.05^(1/4)
    assert joint_upper_bound(failed, k=2) == pytest.approx(1 - 0.05**0.25, rel=1e-12)
    # k = 0: x = 3 of 4
    assert binom.cdf(3, 4, joint_upper_bound(failed, 0)) == pytest.approx(0.05, abs=1e-12)
    with pytest.raises(InputError, match="k"):
        joint_upper_bound(failed, -1)
    with pytest.raises(InputError, match="level"):
        joint_upper_bound(failed, 1, level=1.5)
    with pytest.raises(InputError, match="failed"):
        joint_upper_bound(np.zeros(3, bool), 1)


def test_evaluate_plan_streams_days_without_changing_results(tmp_path):
    """Day-by-day streaming equals drawing all days at once (streams keyed by seed, day, draw)."""
    from datetime import date

    from tiny_instance import write_tiny_instance

    from wrbus_opt.energy.physics.legs import day_weather, timetable_from_instance
    from wrbus_opt.energy.physics.model import PhysicsModel
    from wrbus_opt.instance import load_instance
    from wrbus_opt.scenarios.leg_draws import draw_scenarios
    from wrbus_opt.scenarios.spec import ScenarioSpec
    from wrbus_opt.simulate.kernel import charge_plan, simulate
    from wrbus_opt.simulate.policies import BlockPlan
    from wrbus_opt.simulate.results import evaluate_plan

    inst = load_instance(write_tiny_instance(tmp_path / "t", battery_usable_kwh=25.0))
    tt, p = timetable_from_instance(inst), inst.params
    days = (date(2017, 1, 10), date(2017, 1, 5))
    weather = {d: day_weather(inst.model_weather, d) for d in days}
    plan = BlockPlan(
        "mixed", np.array([True, False]), np.array([1.0, 1.1]), np.array([False, True])
    )
    spec = ScenarioSpec(days, 7, 11, p.forecast_error_sd_c, p.leg_noise_scale, realised=False)
    res = evaluate_plan(EnergyContext(tt, weather, p, PhysicsModel()), plan, spec)
    draws = draw_scenarios(
        EnergyContext(tt, weather, p, PhysicsModel()), spec, plan.heater, plan.buffer
    )
    sim = simulate(tt, draws, charge_plan(tt, p, plan.opportunity_charging, plan.buffer), p)
    np.testing.assert_allclose(
        res.blocks["failure_probability"].to_numpy(), sim.failed.mean(axis=1), rtol=0, atol=0
    )
    np.testing.assert_allclose(res.blocks["deficit_km_mean"].to_numpy(),
                               sim.deficit_km.mean(axis=1), rtol=1e-12)  # fmt: skip
    assert len(res.days) == len(days)
