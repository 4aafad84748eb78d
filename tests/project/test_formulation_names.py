"""Every Pyomo component of every model is named in formulations/*.md (same names as the code).

The models are built (not solved) on a small synthetic case in every variant: both
formulations, every risk measure, with and without terminal siting, robust over winter groups,
and the min-risk objective. A component added to the code without its mathematics fails here.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pyomo.environ as pyo
import pytest

from wrbus_opt.optimise.model import extensive
from wrbus_opt.optimise.model import menu_model as menu
from wrbus_opt.simulate.options import OptionSpace
from wrbus_opt.simulate.risk import RiskSpec
from wrbus_opt.validation.ladder import case_menu, random_case

FORMULATIONS = Path(__file__).resolve().parents[2] / "formulations"


def _doc_names() -> set[str]:
    text = "\n".join(p.read_text(encoding="utf-8") for p in FORMULATIONS.glob("*.md"))
    return set(re.findall(r"`([A-Za-z_][A-Za-z0-9_]*)", text))


def _variants():
    for formulation in ("menu", "extensive"):
        for measure, k in (("fleet-mean", 0), ("per-block", 0), ("joint", 0), ("joint", 1)):
            for site in (False, True):
                for robust in (False, True):
                    yield formulation, measure, k, site, robust, False
        yield formulation, "fleet-mean", 0, False, False, True  # min-risk objective


def _build(formulation, measure, k, site, robust, min_risk):
    case = random_case(5, n_blocks=3, n_trips=3, n_scenarios=8)
    mn, en = case_menu(case, OptionSpace(site_chargers=site))
    if robust:  # two winter groups of the scenarios
        import dataclasses

        group = np.arange(mn.fail.shape[1]) % 2
        mn = dataclasses.replace(mn, scenario_group=group, group_labels=("w1", "w2"))
    opts = menu.ModelOptions(RiskSpec(measure, 0.2, k), site_chargers=site, min_risk=min_risk,
                             robust=robust)  # fmt: skip
    if formulation == "menu":
        return menu.build_model(mn, opts)
    return extensive.build_model(mn, en, opts)


@pytest.mark.parametrize("variant", list(_variants()), ids=lambda v: "-".join(map(str, v)))
def test_every_model_component_is_named_in_formulations(variant):
    m = _build(*variant)
    names = {c.local_name for c in m.component_objects(
        (pyo.Var, pyo.Constraint, pyo.Objective, pyo.Set, pyo.RangeSet, pyo.Param,
         pyo.Expression), descend_into=True)}  # fmt: skip
    names = {n for n in names if not n.endswith("_index")}  # Pyomo's implicit index sets
    missing = sorted(names - _doc_names())
    assert not missing, f"model components not named in formulations/*.md: {missing}"
