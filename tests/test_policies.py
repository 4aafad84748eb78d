"""Tests of policies, plan files and the policy summaries (cost, CI)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.stats import binom
from test_kernel import make_timetable

from wrbus_opt.errors import InputError
from wrbus_opt.parameters import daily_capital_usd, make_parameters
from wrbus_opt.simulate.policies import BlockPlan, Policy, plan_policy, policy_arrays
from wrbus_opt.simulate.results import added_hours, clopper_pearson, daily_cost_usd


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


def test_plan_json_read_and_unknown_block_named(tmp_path):
    doc = {"blocks": [{"block_id": "b1", "opportunity_charging": True, "heater": True,
                       "buffer": 1.2}], "terminals": [{"terminal_id": "T1", "open": True}]}  # fmt: skip
    path = tmp_path / "plan.json"
    path.write_text(json.dumps(doc))
    plan = plan_policy(path, np.array(["b0", "b1"]), np.array(["T0", "T1"]))
    assert plan.heater.tolist() == [False, True] and plan.buffer.tolist() == [1.0, 1.2]
    assert plan.terminal_open.tolist() == [False, True]
    doc["blocks"][0]["block_id"] = "nope"
    path.write_text(json.dumps(doc))
    with pytest.raises(InputError, match="plan.json.*nope"):
        plan_policy(path, np.array(["b0", "b1"]), np.array(["T0", "T1"]))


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
