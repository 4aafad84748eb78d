"""Risk measures by hand, and the risk rows in a tiny menu."""

from __future__ import annotations

import numpy as np
import pytest

from wrbus_opt.errors import InputError
from wrbus_opt.optimise.menu import Menu
from wrbus_opt.optimise.settings import SolveSettings
from wrbus_opt.optimise.solve_plan import solve_menu
from wrbus_opt.simulate.risk import RiskSpec, risk_value

ABS_TOL = 1e-9  # a HiGHS objective of integer costs [USD/day]: exact up to its tolerances

FAILED = np.array([[1, 0, 0, 0], [1, 1, 0, 0], [0, 0, 0, 1]], dtype=bool)  # (B=3, S=4)
W = np.full(4, 0.25)


def test_risk_value_by_hand() -> None:
    assert risk_value(FAILED, W, RiskSpec("fleet-mean", 0.1)) == pytest.approx(4 / 12)
    assert risk_value(FAILED, W, RiskSpec("per-block", 0.1)) == pytest.approx(0.5)
    assert risk_value(FAILED, W, RiskSpec("joint", 0.1, 0)) == pytest.approx(3 / 4)
    assert risk_value(FAILED, W, RiskSpec("joint", 0.1, 1)) == pytest.approx(1 / 4)


def test_bad_spec_raises() -> None:
    with pytest.raises(InputError):
        RiskSpec("mean", 0.1)
    with pytest.raises(InputError):
        RiskSpec("joint", 1.5)


def _menu(fail_rows: np.ndarray, cost: np.ndarray, block: np.ndarray) -> Menu:
    n = len(block)
    return Menu(
        block_ids=tuple(f"b{b}" for b in range(block.max() + 1)), option_block=block,
        opportunity_charging=np.zeros(n, bool), heater=np.zeros(n, bool), buffer=np.ones(n),
        option_terminals=tuple(() for _ in range(n)), fail=fail_rows, fuel_l=np.zeros(n),
        cost_usd_per_day=cost, weights=np.full(fail_rows.shape[1], 1 / fail_rows.shape[1]),
        day_index=np.zeros(fail_rows.shape[1], dtype=np.int64),
    )  # fmt: skip


def test_joint_versus_fleet_mean_by_hand() -> None:
    # per block: option 0 free, fails in scenario s=b; option 1 costs 1, never fails
    fail = np.array([[1, 0], [0, 0], [0, 1], [0, 0]], dtype=bool)
    menu = _menu(fail, np.array([0.0, 1.0, 0.0, 1.0]), np.array([0, 0, 1, 1]))

    def cost(spec: RiskSpec) -> float:  # HiGHS's objective: exact up to its tolerances
        return solve_menu(menu, None, spec, SolveSettings()).objective_usd_per_day
    # fleet-mean 0.25 allows one failing (block, scenario) pair of 4: cost 1
    assert cost(RiskSpec("fleet-mean", 0.25)) == pytest.approx(1.0, abs=ABS_TOL)
    # joint k=0, alpha 0.5: one of two scenarios may break: cost 1
    assert cost(RiskSpec("joint", 0.5)) == pytest.approx(1.0, abs=ABS_TOL)
    # joint k=1: at most one block fails in each scenario anyway: cost 0
    assert cost(RiskSpec("joint", 0.0, 1)) == pytest.approx(0.0, abs=ABS_TOL)
    # per-block 0.5: each block may fail half the time: cost 0
    assert cost(RiskSpec("per-block", 0.5)) == pytest.approx(0.0, abs=ABS_TOL)
    assert cost(RiskSpec("per-block", 0.4)) == pytest.approx(2.0, abs=ABS_TOL)
