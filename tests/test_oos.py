"""Out-of-sample bounds by hand and on a synthetic plan."""

from __future__ import annotations

import numpy as np
import pytest

from wrbus_opt.optimise.oos import clopper_pearson_upper, oos_bound, plan_policy, simulate_policy
from wrbus_opt.optimise.options import OptionSpace
from wrbus_opt.optimise.plan import solve_menu
from wrbus_opt.optimise.risk import RiskSpec
from wrbus_opt.optimise.validation import case_menu, random_case, synthetic_draws


def test_clopper_pearson_closed_forms() -> None:
    # k = 0: upper = 1 - (1 - conf)^(1/n); k = n - 1: upper = conf^(1/n)
    assert clopper_pearson_upper(0, 50, 0.95) == pytest.approx(1 - 0.05 ** (1 / 50))
    assert clopper_pearson_upper(49, 50, 0.95) == pytest.approx(0.95 ** (1 / 50))
    assert clopper_pearson_upper(5, 5) == 1.0


def test_fleet_mean_clt_uses_scenario_fractions() -> None:
    # perfectly correlated blocks: every scenario all-fail or all-ok
    failed = np.zeros((4, 100), dtype=bool)
    failed[:, :10] = True
    r = oos_bound(failed, RiskSpec("fleet-mean", 0.2))
    sd = np.std(np.r_[np.ones(10), np.zeros(90)], ddof=1)
    assert r.failure == pytest.approx(0.1)
    assert r.ci_high == pytest.approx(0.1 + 1.6448536269514722 * sd / 10)
    assert r.meets_target


def test_oos_on_fresh_draws() -> None:
    case = random_case(4, n_blocks=3, n_scenarios=10)
    menu, _ = case_menu(case, OptionSpace(buffer_levels=(1.0, 1.1)))
    plan = solve_menu(menu, None, RiskSpec("joint", 0.0))
    heater, buffer, oc, terms = plan_policy(menu, plan.choice)
    res = simulate_policy(case.tt, lambda h, b: synthetic_draws(case, h, b, 100, case.seed + 1),
                          case.params, heater, buffer, oc, terms)  # fmt: skip
    assert res.failed.shape == (3, 100)
    r = oos_bound(res.failed, RiskSpec("joint", 0.0))
    k = int(res.failed.any(axis=0).sum())
    assert r.ci_high == pytest.approx(clopper_pearson_upper(k, 100))
    assert r.meets_target is False  # alpha = 0 is never certified by a finite sample
