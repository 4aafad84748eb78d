"""Demand charges on sited chargers and the plan's cost breakdown (formulations/cost.md)."""

from __future__ import annotations

import dataclasses
import json

import pytest

from wrbus_opt.cost import COST_BREAKDOWN_KEYS, cost_rates, siting_cost_usd_per_day
from wrbus_opt.optimise.settings import SolveSettings
from wrbus_opt.optimise.solve_plan import solve_menu
from wrbus_opt.parameters import make_parameters, replace_parameters
from wrbus_opt.simulate.options import OptionSpace
from wrbus_opt.simulate.risk import RiskSpec
from wrbus_opt.validation.ladder import brute_force, case_menu, random_case


def test_demand_charge_per_charger_by_hand():
    p = make_parameters({"demand_charge_usd_per_kw_month": 15.0, "opp_charger_kw": 450.0,
                         "service_days_per_year": 365.0})  # fmt: skip
    r = cost_rates(p)
    assert r.demand_usd_per_charger_day == pytest.approx(15.0 * 450.0 * 12 / 365)  # 221.92
    assert siting_cost_usd_per_day(r, 2, 3) == pytest.approx(
        2 * r.site_usd_per_day + 3 * (r.charger_usd_per_day + 15.0 * 450.0 * 12 / 365))
    assert cost_rates(make_parameters()).demand_usd_per_charger_day == 0.0  # the default


def _sited(demand: float, seed: int = 3, n_blocks: int = 3):
    case = random_case(seed, n_blocks=n_blocks, n_trips=3, n_scenarios=8)
    case = dataclasses.replace(case, params=replace_parameters(
        case.params, demand_charge_usd_per_kw_month=demand))  # fmt: skip
    menu, en = case_menu(case, OptionSpace(site_chargers=True))
    return case, menu, en


@pytest.mark.slow
@pytest.mark.parametrize("alpha", [0.0, 0.2])
def test_breakdown_sums_to_the_objective_and_prices_demand(alpha):
    case, menu, en = _sited(30.0)
    plan = solve_menu(menu, en, RiskSpec("fleet-mean", alpha), SolveSettings(formulation="menu", site_chargers=True))
    assert plan.status == "optimal"
    cb = plan.cost_breakdown
    assert tuple(cb) == COST_BREAKDOWN_KEYS
    assert sum(cb.values()) == pytest.approx(plan.objective_usd_per_day, rel=1e-9, abs=1e-6)
    n_chg = sum(t["chargers"] for t in plan.terminals)
    r = cost_rates(case.params)
    p = case.params
    assert n_chg > 0  # the case buys chargers (else the demand term says nothing)
    assert cb["demand_charges"] == pytest.approx(
        n_chg * 30.0 * p.opp_charger_kw * 12 / p.service_days_per_year)
    assert cb["sites"] == pytest.approx(len(plan.terminals) * r.site_usd_per_day)
    # the brute force prices the same demand charge: same optimum
    bf = brute_force(case, menu, RiskSpec("fleet-mean", alpha), site_chargers=True)
    assert bf.cost_usd_per_day == pytest.approx(plan.objective_usd_per_day, rel=1e-9)


def test_demand_charge_never_lowers_the_optimum():
    """Adding a cost term to the chargers cannot make the optimum cheaper."""
    for seed in (3, 5):
        costs = []
        for d in (0.0, 50.0):
            _, menu, en = _sited(d, seed)
            costs.append(solve_menu(menu, en, RiskSpec("fleet-mean", 0.0), SolveSettings(formulation="menu", site_chargers=True)).objective_usd_per_day)  # fmt: skip
        assert costs[1] >= costs[0] - 1e-9


def test_plan_json_carries_the_breakdown(tmp_path):
    _, menu, en = _sited(10.0)
    plan = solve_menu(menu, en, RiskSpec("fleet-mean", 0.1), SolveSettings(formulation="menu", site_chargers=True))
    doc = json.loads(plan.to_json(tmp_path / "plan.json").read_text())
    assert set(doc["cost_breakdown"]) == set(COST_BREAKDOWN_KEYS)


def test_report_costs_show_the_pack_premium_apart_from_buffers():
    """The report's cost table prices each block's pack premium (``bus_type_usd_per_day``, part
    of ``c_o``) as its own row, so buffers are not charged for it and the rows sum to the
    objective; a plan without the key (before bus types) has no premium."""
    from wrbus_opt.report.costs import cost_breakdown

    params = make_parameters()
    rates = cost_rates(params)
    heater = rates.heater_usd_per_day
    blocks = [
        {"heater": True, "opportunity_charging": False, "fuel_l": 2.0,
         "cost_usd_per_day": heater + 2.0 * rates.fuel_usd_per_l + 30.0,
         "bus_type_usd_per_day": 30.0},
        {"heater": False, "opportunity_charging": False, "fuel_l": 0.0,
         "cost_usd_per_day": 5.0, "bus_type_usd_per_day": 0.0},
    ]  # fmt: skip
    objective = sum(b["cost_usd_per_day"] for b in blocks)
    cb = cost_breakdown({"blocks": blocks, "objective_usd_per_day": objective}, params)
    assert cb.bus_type_usd_per_day == pytest.approx(30.0)
    assert cb.buffer_usd_per_day == pytest.approx(5.0)
    assert sum(v for _, v in cb.rows() if v is not None) == pytest.approx(objective)
    old = [{k: v for k, v in b.items() if k != "bus_type_usd_per_day"} for b in blocks]
    cb_old = cost_breakdown({"blocks": old, "objective_usd_per_day": objective}, params)
    assert cb_old.bus_type_usd_per_day == 0.0 and cb_old.buffer_usd_per_day == pytest.approx(35.0)
