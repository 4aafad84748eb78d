"""Extensive formulation: presolve bounds by hand; menu = extensive on mid-size cases."""

from __future__ import annotations

import numpy as np
import pytest

from wrbus_opt.optimise.model.extensive import pair_bounds
from wrbus_opt.optimise.settings import SolveSettings
from wrbus_opt.optimise.solve_plan import solve_menu
from wrbus_opt.simulate.options import OptionSpace
from wrbus_opt.simulate.risk import RiskSpec
from wrbus_opt.validation.ladder import case_menu, random_case


def test_pair_bounds_by_hand() -> None:
    case = random_case(2, n_blocks=2, n_scenarios=4)
    menu, en = case_menu(case, OptionSpace(buffer_levels=(1.0,)))
    bnd = pair_bounds(menu, en)
    b, s = 0, 1
    opts = menu.block_options(b)
    # worst option's uncharged drain after trip 1: trips 0,1 plus layover 0
    drain = en.trip_kwh[opts, 0, s] + en.lay_kwh[opts, 0, s] + en.trip_kwh[opts, 1, s]
    assert bnd.soc_low[b, 1, s] == pytest.approx(en.soc_max - drain.max() / en.battery_kwh)
    # pairs that the presolve says cannot fail never fail in the kernel's scoring
    for bb in range(menu.n_blocks):
        never = bnd.status[bb] == 0
        assert not menu.fail[menu.block_options(bb)][:, never].any()


@pytest.mark.parametrize("measure", ["fleet-mean", "per-block", "joint"])
def test_menu_equals_extensive_mid_size(measure: str) -> None:
    case = random_case(21, n_blocks=6, n_trips=5, n_scenarios=12)
    menu, en = case_menu(case, OptionSpace())
    for alpha in (0.05, 0.2):
        spec = RiskSpec(measure, alpha)
        a = solve_menu(menu, en, spec, SolveSettings(formulation="menu"))
        b = solve_menu(menu, en, spec, SolveSettings(formulation="extensive"))
        assert a.status == b.status
        if a.status == "optimal":
            assert a.objective_usd_per_day == pytest.approx(b.objective_usd_per_day, rel=1e-6)
            # the extensive plan's kernel failure also meets the target
            fail = menu.fail[np.asarray(b.choice)]
            assert b.in_sample_failure == pytest.approx(
                {"fleet-mean": fail.mean(), "per-block": fail.mean(axis=1).max(),
                 "joint": fail.any(axis=0).mean()}[measure]
            ) and b.in_sample_failure <= alpha + 1e-9  # fmt: skip
