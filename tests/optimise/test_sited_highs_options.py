"""The HiGHS options of sited models (chargers.SITED_HIGHS_OPTIONS): forwarded to HiGHS only
when the model sites chargers, recorded in the plan, and the same optimum as the profile alone
and as brute force (derived by enumeration, never copied from a run)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from wrbus_opt.optimise.menu import ModelOptions
from wrbus_opt.optimise.model.chargers import SITED_HIGHS_OPTIONS, site_highs_options
from wrbus_opt.optimise.model.menu_model import build_model
from wrbus_opt.optimise.settings import SolveSettings
from wrbus_opt.optimise.solve import load_profile, solve_model
from wrbus_opt.optimise.solve_plan import solve_menu
from wrbus_opt.simulate.options import OptionSpace
from wrbus_opt.simulate.risk import RiskSpec
from wrbus_opt.validation.ladder import brute_force, case_menu, random_case

SPACE = OptionSpace(buffer_levels=(1.0, 1.2), site_chargers=True)


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(6))
def test_sited_options_same_optimum_as_profile_alone_and_brute_force(seed: int) -> None:
    case = random_case(100 + seed, n_blocks=3, n_trips=3, n_terminals=3, n_scenarios=6)
    menu, _ = case_menu(case, SPACE)
    prof = load_profile("highs")
    n_checked = 0
    for measure, alpha in (("fleet-mean", 0.2), ("joint", 0.0)):
        spec = RiskSpec(measure, alpha)
        brute = brute_force(case, menu, spec, True)
        if np.isinf(brute.cost_usd_per_day):
            continue
        objs = []
        for extra in ({}, SITED_HIGHS_OPTIONS):
            m = build_model(menu, ModelOptions(spec, site_chargers=True))
            out = solve_model(m, prof, highs_options=extra)
            assert out.status == "optimal"
            objs.append(out.objective)
        assert objs[0] == pytest.approx(brute.cost_usd_per_day, rel=1e-6)
        assert objs[1] == pytest.approx(brute.cost_usd_per_day, rel=1e-6)
        n_checked += 1
    assert n_checked > 0  # at least one feasible measure per case: not vacuous


def test_options_only_on_sited_models_and_recorded_in_the_plan() -> None:
    case = random_case(3, n_blocks=2, n_scenarios=6)
    spec = RiskSpec("fleet-mean", 0.2)
    sited, _ = case_menu(case, SPACE)
    plain, _ = case_menu(case, dataclasses.replace(SPACE, site_chargers=False))
    m_sited = build_model(sited, ModelOptions(spec, site_chargers=True))
    m_plain = build_model(plain, ModelOptions(spec))
    assert site_highs_options(m_sited) == SITED_HIGHS_OPTIONS
    assert site_highs_options(m_plain) == {}
    p_sited = solve_menu(sited, None, spec, SolveSettings(formulation="menu", site_chargers=True))
    p_plain = solve_menu(plain, None, spec, SolveSettings(formulation="menu", site_chargers=False))
    assert p_sited.provenance["highs_options"] == SITED_HIGHS_OPTIONS
    assert "highs_options" not in p_plain.provenance


def test_solve_model_forwards_highs_options() -> None:
    # a zero HiGHS time limit passed as a raw option stops the solve: the options reach HiGHS
    case = random_case(3, n_blocks=2, n_scenarios=6)
    menu, _ = case_menu(case, SPACE)
    m = build_model(menu, ModelOptions(RiskSpec("fleet-mean", 0.2), site_chargers=True))
    prof = load_profile("highs")
    assert solve_model(m, prof, highs_options={"time_limit": 0.0}).status != "optimal"
    assert solve_model(m, prof, highs_options=site_highs_options(m)).status == "optimal"
