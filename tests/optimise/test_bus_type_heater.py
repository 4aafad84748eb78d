"""A bus type fitted with a fuel-fired heater pays the heater's capital (issue 13 leftover).

A catalogue row with ``cabin_heater_mode`` 2 on an instance whose fleet heats otherwise is a
bus bought with the heater: every option of that type carries the heater (``heater`` true),
so ``c_o``, plan.json's ``cost_breakdown`` (``heaters``), the report's cost table and the
simulator's cost include its dailyised capital, computed here by hand from the catalogue
(formulations/cost.md, "Bus types"). Instances are written to ``tmp_path``.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from tiny_instance import write_tiny_instance

from wrbus_opt.cli import main
from wrbus_opt.energy.physics.model import PhysicsModel
from wrbus_opt.errors import InputError
from wrbus_opt.optimise.api import prepare
from wrbus_opt.optimise.config import SolveConfig
from wrbus_opt.optimise.dominance import prune_menu
from wrbus_opt.optimise.settings import SolveSettings
from wrbus_opt.optimise.solve_plan import solve_menu
from wrbus_opt.simulate.plan_check import load_plan_context
from wrbus_opt.simulate.plan_types import plan_type_groups
from wrbus_opt.simulate.risk import RiskSpec

HEADER = ("bus_type,usable_kwh,curb_mass_kg,capital_premium_usd,lifetime_years,max_charge_kw,"
          "source,description,cabin_heater_mode\n")  # fmt: skip
LEVELS = (1.0, 1.1)
PREMIUM_USD, PREMIUM_YEARS = 5000.0, 12.0


def annuity_usd_per_day(capital_usd: float, rate: float, years: float, days: float) -> float:
    """By hand: capital x r / (1 - (1 + r)^-n) per year, over the service days."""
    return capital_usd * rate / (1.0 - (1.0 + rate) ** -years) / days


def heater_usd_per_day(params) -> float:
    return annuity_usd_per_day(float(params.heater_capital_usd), float(params.discount_rate),
                               float(params.heater_lifetime_years),
                               float(params.service_days_per_year))  # fmt: skip


def premium_usd_per_day(params) -> float:
    return annuity_usd_per_day(PREMIUM_USD, float(params.discount_rate), PREMIUM_YEARS,
                               float(params.service_days_per_year))  # fmt: skip


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    f = write_tiny_instance(tmp_path_factory.mktemp("ffh") / "tiny", battery_usable_kwh=26.0,
                            draws_per_day=12, oos_draws_per_day=120)  # fmt: skip
    (f / "bus_types.csv").write_text(
        HEADER + "ref,26,13500,0,12,,test,heat pump (the instance's),\n"
        f"ffh,26,13500,{PREMIUM_USD:g},{PREMIUM_YEARS:g},,test,fuel-fired heater fitted,2\n"
    )
    return f


@pytest.fixture(scope="module")
def typed(folder):
    return prepare(folder, SolveConfig(buffer_levels=LEVELS, bus_types="all", winter_cv=False), PhysicsModel(), keep_energies=True)


def test_the_instance_heats_with_a_heat_pump(typed):
    assert int(typed.inst.params.cabin_heater_mode) == 0


def test_every_option_of_a_fitted_type_carries_the_heater(typed):
    menu = typed.menu
    typ, heater, ob = (np.asarray(menu.bus_type), np.asarray(menu.heater),
                       np.asarray(menu.option_block))  # fmt: skip
    assert heater[typ == 1].all()
    assert (~heater[typ == 0]).any() and heater[typ == 0].any()
    for b in range(menu.n_blocks):  # the heater is not a choice: half the reference's options
        assert 2 * np.sum((ob == b) & (typ == 1)) == np.sum((ob == b) & (typ == 0))


def test_option_cost_holds_the_heater_capital_once(typed):
    """c_o of a fitted-heater option = that of the reference option with the same levers and
    the heater, plus the premium and the fuel difference; against the same levers without the
    heater, plus the heater's capital too (hand annuities)."""
    menu, params = typed.menu, typed.inst.params
    fuel_price = float(params.fuel_price_usd_per_l)
    c_heat, c_prem = heater_usd_per_day(params), premium_usd_per_day(params)
    assert c_heat > 1.0 and c_prem > 0.5  # hand figures: 12000 USD over 10 y at 5 %
    typ, cost, fuel = (np.asarray(menu.bus_type), np.asarray(menu.cost_usd_per_day),
                       np.asarray(menu.fuel_l))  # fmt: skip
    key = {}
    for o in range(len(typ)):
        key[(int(typ[o]), int(menu.option_block[o]), bool(menu.heater[o]),
             float(menu.buffer[o]), menu.option_terminals[o])] = o  # fmt: skip
    checked = 0
    for (t, b, _h, buf, ts), o in key.items():
        if t != 1:
            continue
        with_h, without = key[(0, b, True, buf, ts)], key[(0, b, False, buf, ts)]
        assert cost[o] == pytest.approx(cost[with_h] + c_prem
                                        + fuel_price * (fuel[o] - fuel[with_h]), abs=1e-9)  # fmt: skip
        assert cost[o] == pytest.approx(cost[without] + c_heat + c_prem
                                        + fuel_price * (fuel[o] - fuel[without]), abs=1e-9)  # fmt: skip
        checked += 1
    assert checked == np.sum(typ == 1)


def test_a_plan_on_the_fitted_type_pays_exactly_the_heater(typed):
    """Every block on the fitted type, alpha 1 (the cheapest options: no charging, no buffer):
    objective = sum_b (heater capital + premium + fuel price x fuel), by component."""
    menu, params = typed.menu, typed.inst.params
    only = prune_menu(menu, np.nonzero(np.asarray(menu.bus_type) == 1)[0])
    plan = solve_menu(only, None, RiskSpec("fleet-mean", 1.0, 0), SolveSettings(profile="highs"))
    assert plan.status == "optimal"
    n_b = menu.n_blocks
    assert [b["bus_type"] for b in plan.blocks] == ["ffh"] * n_b
    assert all(b["heater"] and not b["opportunity_charging"] and b["buffer"] == 1.0
               for b in plan.blocks)  # fmt: skip
    fuel_usd = float(params.fuel_price_usd_per_l) * sum(b["fuel_l"] for b in plan.blocks)
    c_heat, c_prem = heater_usd_per_day(params), premium_usd_per_day(params)
    assert plan.objective_usd_per_day == pytest.approx(n_b * (c_heat + c_prem) + fuel_usd,
                                                       rel=1e-9)  # fmt: skip
    cb = plan.cost_breakdown
    assert cb["heaters"] == pytest.approx(n_b * c_heat, rel=1e-12)
    assert cb["bus_type_capital"] == pytest.approx(n_b * c_prem, rel=1e-12)
    assert cb["buffers"] == 0.0 and cb["opportunity_charging"] == 0.0
    assert sum(cb.values()) == pytest.approx(plan.objective_usd_per_day, rel=1e-12)


def _fitted_reference(folder, tmp_path):
    """A copy of ``folder`` whose catalogue's only type, the reference, has the heater."""
    import shutil

    inst = tmp_path / "inst"
    shutil.copytree(folder, inst)
    (inst / "bus_types.csv").write_text(HEADER + "ffh,26,13500,0,12,,test,fitted heater,2\n")
    return inst


def test_solve_report_and_simulator_price_the_fitted_heater(folder, tmp_path, capsys):
    inst = _fitted_reference(folder, tmp_path)
    out = tmp_path / "p"
    code = main(["solve", str(inst), "--alpha", "1.0", "--model", "physics", "--bus-types",
                 "--out", str(out)])  # fmt: skip
    assert code == 0, capsys.readouterr().err
    doc = json.loads((out / "plan.json").read_text())
    from wrbus_opt.instance import load_instance

    params = load_instance(inst).params
    c_heat = heater_usd_per_day(params)
    n_b = len(doc["blocks"])
    assert all(b["heater"] and b["bus_type"] == "ffh" for b in doc["blocks"])
    assert doc["cost_breakdown"]["heaters"] == pytest.approx(n_b * c_heat, rel=1e-12)
    assert doc["cost_breakdown"]["bus_type_capital"] == 0.0
    fuel_usd = float(params.fuel_price_usd_per_l) * sum(b["fuel_l"] for b in doc["blocks"])
    assert doc["objective_usd_per_day"] == pytest.approx(n_b * c_heat + fuel_usd, rel=1e-9)
    # the report's cost table: the heater row holds it, and the rows sum to the objective
    assert main(["report", str(out)]) == 0
    html = (out / "report.html").read_text()
    assert f"{n_b * c_heat:,.2f}" in html.split("fuel-fired heaters (capital, annuitised)")[1][:80]
    # the simulator prices the same heaters (realised plant, leg level)
    code = main(["simulate", str(inst), "--plan", str(out / "plan.json"), "--model", "physics",
                 "--out", str(tmp_path / "s")])  # fmt: skip
    assert code == 0, capsys.readouterr().err
    fleet = json.loads((tmp_path / "s" / "fleet.json").read_text())["fleet"]
    assert fleet["cost_heater_usd"] == pytest.approx(n_b * c_heat, rel=1e-12)
    assert fleet["ffh_fraction"] == 1.0


def test_a_replayed_fitted_block_without_its_heater_is_refused(folder, tmp_path, capsys):
    inst = _fitted_reference(folder, tmp_path)
    out = tmp_path / "p"
    assert main(["solve", str(inst), "--alpha", "1.0", "--model", "physics", "--bus-types",
                 "--out", str(out)]) == 0  # fmt: skip
    capsys.readouterr()
    doc = json.loads((out / "plan.json").read_text())
    doc["blocks"][1]["heater"] = False
    (tmp_path / "edited.json").write_text(json.dumps(doc))
    ctx = load_plan_context(inst, tmp_path / "edited.json")
    with pytest.raises(InputError, match=r"blocks\[1\]\.heater.*fuel-fired heater"):
        plan_type_groups(ctx.plan, ctx.inst, [str(b) for b in ctx.tt.block_ids])
    code = main(["simulate", str(inst), "--plan", str(tmp_path / "edited.json"),
                 "--model", "physics", "--out", str(tmp_path / "s")])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 2 and "blocks[1].heater" in err and err.count("\n") == 1


def test_a_fuel_fired_instance_keeps_its_own_heaters_unpriced(tmp_path):
    """On an instance whose fleet is fuel-fired already, a type with mode 2 is not a purchase
    of a heater: its options keep the heater choice (today's convention)."""
    f = write_tiny_instance(tmp_path / "ff", battery_usable_kwh=26.0, draws_per_day=12,
                            oos_draws_per_day=120, cabin_heater_mode=2)  # fmt: skip
    (f / "bus_types.csv").write_text(
        HEADER + "ref,26,13500,0,12,,test,the instance's,\nffh,26,13500,0,12,,test,same,2\n")
    menu = prepare(f, SolveConfig(buffer_levels=LEVELS, bus_types="all", winter_cv=False), PhysicsModel(), keep_energies=True).menu
    typ, heater = np.asarray(menu.bus_type), np.asarray(menu.heater)
    assert (~heater[typ == 1]).any() and np.sum(typ == 1) == np.sum(typ == 0)
