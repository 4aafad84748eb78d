"""Bus type per block (issue 13, ``--bus-types`` / ``--one-bus-type``).

Known optima are derived: a brute force over every block's (bus type, heater, buffer,
charging) through the simulator's kernel, run under each type's parameters, and priced with
the simulator's cost function plus the type's premium computed here from the catalogue's
figures. Shipped instances are only read; instances are written to ``tmp_path``.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import shutil

import numpy as np
import pytest
from tiny_instance import write_tiny_instance

from wrbus_opt.bus_types import (
    BUS_TYPES_PATH,
    load_bus_types,
    read_bus_types,
    type_parameters,
)
from wrbus_opt.cli import main
from wrbus_opt.cost import COST_BREAKDOWN_KEYS
from wrbus_opt.energy.context import EnergyContext
from wrbus_opt.energy.physics.legs import day_weather
from wrbus_opt.energy.physics.model import PhysicsModel
from wrbus_opt.errors import InputError
from wrbus_opt.optimise.api import prepare, solve_prepared
from wrbus_opt.optimise.bus_type_menu import combine_menus
from wrbus_opt.optimise.config import SolveConfig
from wrbus_opt.optimise.dominance import dominators
from wrbus_opt.optimise.settings import SolveSettings
from wrbus_opt.optimise.solve_plan import solve_menu
from wrbus_opt.parameters import CATALOGUE
from wrbus_opt.scenarios.spec import ScenarioSpec
from wrbus_opt.scenarios.trip_draws import draw_trip_scenarios
from wrbus_opt.simulate.kernel import charge_plan, simulate
from wrbus_opt.simulate.plan_schema import read_plan
from wrbus_opt.simulate.policies import BlockPlan
from wrbus_opt.simulate.results import daily_cost_usd
from wrbus_opt.simulate.risk import RiskSpec
from wrbus_opt.simulate.scoring import as_trip_draws
from wrbus_opt.simulate.trip_view import trip_timetable

LEVELS = (1.0, 1.1)
HEADER = ("bus_type,usable_kwh,curb_mass_kg,capital_premium_usd,lifetime_years,max_charge_kw,"
          "source,description\n")  # fmt: skip
ROWS = {  # id: (usable kWh, curb kg, premium USD, life years, max kW)
    "ref": (20.0, 13500.0, 0.0, 12.0, None),
    "big": (40.0, 13800.0, 20000.0, 12.0, None),
    "huge": (80.0, 14500.0, 60000.0, 10.0, 100.0),
}


def catalogue_text(rows=ROWS) -> str:
    lines = [f"{k},{u:g},{m:g},{p:g},{y:g},{'' if kw is None else f'{kw:g}'},test,{k}\n"
             for k, (u, m, p, y, kw) in rows.items()]  # fmt: skip
    return HEADER + "".join(lines)


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    f = write_tiny_instance(tmp_path_factory.mktemp("bt") / "tiny", battery_usable_kwh=20.0,
                            draws_per_day=12, oos_draws_per_day=120)  # fmt: skip
    (f / "bus_types.csv").write_text(catalogue_text())
    return f


@pytest.fixture(scope="module")
def typed(folder):
    return prepare(folder, SolveConfig(buffer_levels=LEVELS, bus_types="all", winter_cv=False), PhysicsModel(), keep_energies=True)


@pytest.fixture(scope="module")
def plain(folder):
    return prepare(folder, SolveConfig(buffer_levels=LEVELS, winter_cv=False), PhysicsModel(), keep_energies=True)


def premium_usd_per_day(params, premium_usd: float, years: float) -> float:
    """Annuity by hand: r / (1 - (1 + r)^-n) per year over the service days."""
    r = float(params.discount_rate)
    factor = 1.0 / years if r == 0 else r / (1.0 - (1.0 + r) ** -years)
    return premium_usd * factor / float(params.service_days_per_year)


# catalogue -----------------------------------------------------------------------------------


def test_shipped_catalogue_has_the_reference_and_two_larger_packs():
    cat = read_bus_types(BUS_TYPES_PATH)
    ref = cat.reference
    assert ref.capital_premium_usd == 0.0
    assert ref.usable_kwh == CATALOGUE["battery_usable_kwh"].default == 350.0
    larger = [t for t in cat.types if t.usable_kwh > ref.usable_kwh]
    assert len(larger) >= 2
    for t in cat.types:
        assert t.source.strip(), t.bus_type
    for t in larger:  # a bigger pack is heavier and costs more
        assert t.curb_mass_kg > ref.curb_mass_kg and t.capital_premium_usd > 0.0


def test_instance_catalogue_replaces_the_shipped_one(folder, tmp_path):
    assert load_bus_types(folder).ids == tuple(ROWS)
    assert load_bus_types(tmp_path).path == str(BUS_TYPES_PATH)
    assert load_bus_types(folder).select(["huge"]).ids == ("ref", "huge")
    with pytest.raises(InputError, match="unknown bus type"):
        load_bus_types(folder).select(["nope"])


@pytest.mark.parametrize("text, where", [
    ("bus_type,usable_kwh\nref,20\n", "header"),
    (HEADER + "ref,20,13500,0,12,,s,d\nbig,abc,13800,1,12,,s,d\n", "row 3, field 'usable_kwh'"),
    (HEADER + "ref,20,13500,0,12,,s,d\nbig,40,-5,1,12,,s,d\n", "row 3, field 'curb_mass_kg'"),
    (HEADER + "ref,20,13500,0,12,,s,d\nref,40,13800,1,12,,s,d\n", "row 3, field 'bus_type'"),
    (HEADER + "ref,20,13500,5,12,,s,d\n", "row 2, field 'capital_premium_usd'"),
    (HEADER + "ref,20,13500,0,0,,s,d\n", "row 2, field 'lifetime_years'"),
    (HEADER + "ref,20,13500,0,12,0,s,d\n", "row 2, field 'max_charge_kw'"),
    (HEADER + "ref,20,13500,0,12,,,d\n", "row 2, field 'source'"),
    (HEADER + "ref,20,13500,0,12,,s\n", "row 2"),
])  # fmt: skip
def test_bad_catalogue_rows_are_one_line_errors(tmp_path, text, where):
    path = tmp_path / "bus_types.csv"
    path.write_text(text)
    with pytest.raises(InputError) as exc:
        read_bus_types(path)
    msg = str(exc.value)
    assert str(path) in msg and where in msg and "\n" not in msg


def test_type_parameters_shift_mass_and_cap_charging(folder, plain):
    cat, p = load_bus_types(folder), plain.inst.params
    assert type_parameters(p, cat, "ref") is p
    big, huge = type_parameters(p, cat, "big"), type_parameters(p, cat, "huge")
    assert big.battery_usable_kwh == 40.0 and big.vehicle_mass_kg == p.vehicle_mass_kg + 300.0
    assert big.opp_charger_kw == p.opp_charger_kw
    assert huge.vehicle_mass_kg == p.vehicle_mass_kg + 1000.0
    assert huge.opp_charger_kw == min(100.0, p.opp_charger_kw)


# menu ----------------------------------------------------------------------------------------


def test_each_type_is_scored_as_an_instance_with_its_parameters(folder, typed, tmp_path):
    """Type t's options equal the plain menu of an instance whose catalogue values are the
    type's (the pack's mass enters the traction energy), priced plus the premium."""
    cat, p = load_bus_types(folder), typed.inst.params
    menu = typed.menu
    for i, name in enumerate(cat.ids):
        u, m, prem, years, kw = ROWS[name]
        over = {"battery_usable_kwh": u, "vehicle_mass_kg": p.vehicle_mass_kg + m - 13500.0,
                "draws_per_day": 12, "oos_draws_per_day": 120}  # fmt: skip
        if kw is not None:
            over["opp_charger_kw"] = min(kw, p.opp_charger_kw)
        other = write_tiny_instance(tmp_path / name, **over)
        ref = prepare(other, SolveConfig(buffer_levels=LEVELS, winter_cv=False), PhysicsModel(), keep_energies=True).menu
        mine = np.nonzero(np.asarray(menu.bus_type) == i)[0]
        assert np.array_equal(menu.fail[mine], ref.fail)
        assert np.allclose(menu.fuel_l[mine], ref.fuel_l, rtol=0, atol=1e-12)
        assert np.allclose(menu.cost_usd_per_day[mine],
                           ref.cost_usd_per_day + premium_usd_per_day(p, prem, years),
                           rtol=1e-12, atol=1e-9)  # fmt: skip
    # a heavier pack costs traction energy: same levers, more failures never fewer
    b0 = np.asarray(menu.option_block) == 0
    assert np.all(np.diff(np.asarray(menu.option_block)) >= 0)  # block options contiguous
    assert b0.sum() == 3 * int((np.asarray(typed.layout.option_block) == 0).sum())


def test_a_bigger_pack_removes_the_failures_of_a_long_block(typed):
    """Without charging, block B fails every scenario on the 20 kWh reference pack whatever
    the heater and buffer, and never on the 80 kWh pack."""
    m = typed.menu
    prob = np.asarray(m.fail, float) @ m.weights
    typ, blk, oc = np.asarray(m.bus_type), np.asarray(m.option_block), m.opportunity_charging
    b = m.block_ids.index("B")
    assert np.all(prob[(blk == b) & ~oc & (typ == 0)] == 1.0)
    assert np.all(prob[(blk == b) & ~oc & (typ == 2)] == 0.0)


def brute_force(prep, folder, alpha: float, one_type: bool) -> float:
    """Least cost over every block's (type, heater, buffer, charging) with fleet-mean failure
    <= alpha, each block's rows from a kernel run of its type's parameters."""
    tt, p = prep.tt, prep.inst.params
    cat = load_bus_types(folder)
    weather = {d: day_weather(prep.inst.model_weather, d) for d in prep.days}
    spec = ScenarioSpec(prep.days, int(p.draws_per_day), prep.seed, p.forecast_error_sd_c,
                        p.leg_noise_scale, realised=False)  # fmt: skip
    n_b = len(tt.block_ids)
    rows = {}  # (type, heater, buffer, oc) -> (fail (B, S), fuel per block (B,))
    for t, h, u, oc in itertools.product(cat.ids, (False, True), LEVELS, (False, True)):
        pt = type_parameters(p, cat, t)
        hv, uv, ov = np.full(n_b, h), np.full(n_b, u), np.full(n_b, oc)
        draws = as_trip_draws(
            tt, draw_trip_scenarios(EnergyContext(tt, weather, pt, prep.model), spec, hv, uv)
        )
        res = simulate(trip_timetable(tt), draws, charge_plan(tt, pt, ov, uv, None), pt)
        rows[(t, h, u, oc)] = (res.failed, res.fuel_l.mean(axis=1))
    prem = {t: premium_usd_per_day(p, *ROWS[t][2:4]) for t in cat.ids}
    best = np.inf
    for combo in itertools.product(rows, repeat=n_b):
        if one_type and len({c[0] for c in combo}) > 1:
            continue
        fail = np.stack([rows[c][0][b] for b, c in enumerate(combo)])
        if fail.mean() > alpha + 1e-12:
            continue
        fuel = float(sum(rows[c][1][b] for b, c in enumerate(combo)))
        plan = BlockPlan("bf", np.array([c[1] for c in combo]), np.array([c[2] for c in combo]),
                         np.array([c[3] for c in combo]))  # fmt: skip
        cost = daily_cost_usd(tt, plan, fuel, p)["cost_usd_per_day"]
        best = min(best, cost + sum(prem[c[0]] for c in combo))
    return best


@pytest.mark.parametrize("alpha", [0.0, 0.2, 0.5])
@pytest.mark.parametrize("one_type", [False, True])
def test_planner_matches_brute_force_over_types(folder, typed, alpha, one_type):
    menu = dataclasses.replace(typed.menu, one_bus_type=one_type)
    plan = solve_menu(menu, None, RiskSpec("fleet-mean", alpha, 0), SolveSettings())
    want = brute_force(typed, folder, alpha, one_type)
    assert plan.status == "optimal"
    assert plan.objective_usd_per_day == pytest.approx(want, rel=1e-9, abs=1e-6)
    types = {b["bus_type"] for b in plan.blocks}
    if one_type:
        assert len(types) == 1
    cb = plan.cost_breakdown
    assert tuple(cb) == COST_BREAKDOWN_KEYS
    assert sum(cb.values()) == pytest.approx(plan.objective_usd_per_day, rel=1e-12)
    assert cb["bus_type_capital"] == pytest.approx(sum(b["bus_type_usd_per_day"]
                                                       for b in plan.blocks))  # fmt: skip


def test_one_bus_type_joint_with_dominance_matches_fleet_wide_best(typed):
    """The joint measure prunes dominated options; with one type for the fleet a dominator
    must be of the same type, so the optimum is the best single-type plan."""
    spec = RiskSpec("joint", 0.0, 0)
    menu = dataclasses.replace(typed.menu, one_bus_type=True)
    got = solve_menu(menu, None, spec, SolveSettings())
    per_type = []
    for t in range(len(menu.bus_type_ids)):
        keep = np.nonzero(np.asarray(menu.bus_type) == t)[0]
        sub = combine_menus([_restrict(typed.menu, keep)], np.zeros(1), ("x",))[0]
        sub = dataclasses.replace(sub, cost_usd_per_day=typed.menu.cost_usd_per_day[keep])
        per_type.append(solve_menu(sub, None, spec, SolveSettings()).objective_usd_per_day)
    assert got.objective_usd_per_day == pytest.approx(min(per_type), rel=1e-12)
    dom = dominators(menu, False, by_type=True)
    typ = np.asarray(menu.bus_type)
    assert np.all(typ[dom[dom >= 0]] == typ[dom >= 0])


def _restrict(menu, keep):
    from wrbus_opt.optimise.dominance import prune_menu

    return prune_menu(menu, keep)


def test_adding_types_never_raises_the_optimum(folder, typed, plain):
    only_ref = prepare(folder, SolveConfig(buffer_levels=LEVELS, bus_types="ref", winter_cv=False), PhysicsModel(), keep_energies=True)
    two = prepare(folder, SolveConfig(buffer_levels=LEVELS, bus_types="big", winter_cv=False), PhysicsModel(), keep_energies=True)
    for alpha in (0.0, 0.3):
        costs = [solve_prepared(p, alpha=alpha).objective_usd_per_day
                 for p in (plain, only_ref, two, typed)]  # fmt: skip
        assert costs[1] == pytest.approx(costs[0], rel=1e-12)  # the reference alone: no change
        assert costs[2] <= costs[1] + 1e-9 and costs[3] <= costs[2] + 1e-9


def test_without_the_flag_the_menu_has_no_types(plain, typed):
    assert plain.menu.bus_type is None and plain.bus_types is None
    plan = solve_prepared(plain, alpha=0.2)
    assert plan.cost_breakdown["bus_type_capital"] == 0.0 and plan.bus_type_summary is None
    assert all("bus_type" not in b for b in plan.blocks)
    # the reference type's options are the plain menu's, at the plain cost
    ref = np.asarray(typed.menu.bus_type) == 0
    assert np.array_equal(typed.menu.fail[ref], plain.menu.fail)
    assert np.array_equal(typed.menu.cost_usd_per_day[ref], plain.menu.cost_usd_per_day)


def test_winter_subsets_keep_the_types(typed):
    menu, energies = typed.menu_for(typed.days[:1])
    assert energies is None and menu.bus_type is not None
    assert np.array_equal(menu.bus_type, typed.menu.bus_type)
    assert set(typed.menu.options_frame()["bus_type"]) == set(ROWS)


# plan file and replay ------------------------------------------------------------------------


def test_plan_round_trip_and_replay_honour_types(folder, tmp_path, capsys):
    inst = tmp_path / "inst"
    shutil.copytree(folder, inst)
    out = tmp_path / "p"
    code = main(["solve", str(inst), "--alpha", "0.0", "--model", "physics", "--bus-types",
                 "--out", str(out)])  # fmt: skip
    printed, err = capsys.readouterr()
    assert code == 0, err
    assert "bus-type capital" in printed and "bigger pack" in printed
    doc = json.loads((out / "plan.json").read_text())
    kinds = {b["bus_type"] for b in doc["blocks"]}
    assert kinds - {"ref"}, "the fixture must buy a bigger pack"
    assert doc["bus_type_summary"]["bigger_pack_blocks"]
    rec = read_plan(out / "plan.json")
    assert [d.bus_type for d in rec.blocks] == [b["bus_type"] for b in doc["blocks"]]
    assert "bus_type" in (out / "plan.csv").read_text().splitlines()[0]
    # the analyst's report lists each block's type and the blocks on a bigger pack
    assert main(["report", str(out)]) == 0
    html = (out / "report.html").read_text()
    assert "<th>bus type</th>" in html and "pack premium" in html
    for b in doc["bus_type_summary"]["bigger_pack_blocks"]:
        assert b in html.split("Bus types (battery packs):")[1].split("</p>")[0]
    code = main(["simulate", str(inst), "--plan", str(out / "plan.json"), "--replay-oos",
                 "--out", str(tmp_path / "r")])  # fmt: skip
    assert code == 0, capsys.readouterr().err
    fleet = json.loads((tmp_path / "r" / "fleet.json").read_text())
    assert fleet["fleet"]["reproduces_plan"] is True
    assert fleet["failure_probability"] == doc["out_of_sample_failure"]
    replayed = (tmp_path / "r" / "blocks.csv").read_text().splitlines()
    assert replayed[0].endswith(",bus_type") and len(replayed) == len(doc["blocks"]) + 1
    # the same levers on the reference pack alone fail more: the replay did read the types
    for b in doc["blocks"]:
        b.pop("bus_type")
    (tmp_path / "untyped.json").write_text(json.dumps(doc))
    assert main(["simulate", str(inst), "--plan", str(tmp_path / "untyped.json"), "--replay-oos",
                 "--out", str(tmp_path / "u")]) == 0  # fmt: skip
    capsys.readouterr()
    untyped = json.loads((tmp_path / "u" / "fleet.json").read_text())
    assert untyped["failure_probability"] > fleet["failure_probability"]
    # the leg-level modes honour the types too: fewer failures than on the reference pack, the
    # forecast-error check agrees with the plan, and the premium is priced
    legs = {}
    for name, plan in (("typed", out / "plan.json"), ("untyped", tmp_path / "untyped.json")):
        for mode, extra in (("real", ["--model", "physics"]), ("fe", ["--forecast-error"])):
            code = main(["simulate", str(inst), "--plan", str(plan), *extra,
                         "--out", str(tmp_path / name / mode)])  # fmt: skip
            assert code == 0, capsys.readouterr().err
            capsys.readouterr()
            legs[name, mode] = json.loads((tmp_path / name / mode / "fleet.json").read_text())
    premium = sum(b["bus_type_usd_per_day"]
                  for b in json.loads((out / "plan.json").read_text())["blocks"])  # fmt: skip
    assert premium > 0
    for mode in ("real", "fe"):
        typed_f, untyped_f = legs["typed", mode]["fleet"], legs["untyped", mode]["fleet"]
        assert typed_f["failure_probability"] < untyped_f["failure_probability"]
        assert typed_f["cost_bus_type_usd"] == pytest.approx(premium)
        want = untyped_f["cost_usd_per_day"] + premium  # the fuel differs a little
        assert typed_f["cost_usd_per_day"] == pytest.approx(want, rel=0.05)
        assert "cost_bus_type_usd" not in untyped_f
    assert legs["typed", "fe"]["fleet"]["agrees_with_plan"] is True


def test_old_plans_without_bus_type_still_read(folder, tmp_path, capsys):
    out = tmp_path / "p"
    assert main(["solve", str(folder), "--alpha", "0.3", "--model", "physics", "--out",
                 str(out)]) == 0  # fmt: skip
    capsys.readouterr()
    doc = json.loads((out / "plan.json").read_text())
    assert all("bus_type" not in b for b in doc["blocks"])
    assert all(d.bus_type is None for d in read_plan(out / "plan.json").blocks)


def test_bad_bus_type_flags_are_one_line_errors(folder, tmp_path, capsys):
    code = main(["solve", str(folder), "--alpha", "0.1", "--model", "physics", "--bus-types",
                 "ref,nope", "--out", str(tmp_path / "a")])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 2 and "--bus-types" in err and "nope" in err and err.count("\n") == 1
    code = main(["solve", str(folder), "--alpha", "0.1", "--model", "physics", "--bus-types",
                 "--formulation", "extensive", "--out", str(tmp_path / "b")])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 2 and "--bus-types" in err and "extensive" in err


def test_one_bus_type_components_are_named_in_formulations(typed):
    import re
    from pathlib import Path

    import pyomo.environ as pyo

    from wrbus_opt.optimise.menu import ModelOptions
    from wrbus_opt.optimise.model.menu_model import build_model

    docs = Path(__file__).resolve().parents[2] / "formulations"
    names = set(re.findall(r"`([A-Za-z_][A-Za-z0-9_]*)",
                           "\n".join(p.read_text() for p in docs.glob("*.md"))))  # fmt: skip
    m = build_model(typed.menu, ModelOptions(RiskSpec("fleet-mean", 0.2, 0), one_bus_type=True))
    built = {c.local_name for c in m.component_objects(
        (pyo.Var, pyo.Constraint, pyo.Set, pyo.RangeSet, pyo.Expression, pyo.Objective))}  # fmt: skip
    built = {n for n in built if not n.endswith("_index")}
    assert {"BT", "use_type", "one_bus_type", "BTO", "type_option"} <= built
    assert not sorted(built - names)


def test_a_type_may_bring_its_own_cabin_heat_source(tmp_path):
    """A resistive-heat type (cabin_heater_mode 1) is scored as an instance whose fleet heats
    resistively (its own weather tables: the COP enters them)."""
    f = write_tiny_instance(tmp_path / "hp", battery_usable_kwh=26.0, draws_per_day=12,
                            oos_draws_per_day=120)  # fmt: skip
    (f / "bus_types.csv").write_text(
        HEADER.rstrip("\n") + ",cabin_heater_mode\n"
        "ref,26,13500,0,12,,test,heat pump,\nresistive,26,13500,0,12,,test,resistive,1\n"
    )
    menu = prepare(f, SolveConfig(buffer_levels=LEVELS, bus_types="all", winter_cv=False), PhysicsModel(), keep_energies=True).menu
    other = write_tiny_instance(tmp_path / "res", battery_usable_kwh=26.0, draws_per_day=12,
                                oos_draws_per_day=120, cabin_heater_mode=1)  # fmt: skip
    want = prepare(other, SolveConfig(buffer_levels=LEVELS, winter_cv=False), PhysicsModel(), keep_energies=True).menu
    typ = np.asarray(menu.bus_type)
    assert np.array_equal(menu.fail[typ == 1], want.fail)
    assert menu.fail[typ == 1].sum() > menu.fail[typ == 0].sum()  # resistive heat costs energy
    bad = tmp_path / "bad.csv"
    bad.write_text(HEADER.rstrip("\n") + ",cabin_heater_mode\nref,20,13500,0,12,,s,d,7\n")
    with pytest.raises(InputError, match="row 2, field 'cabin_heater_mode'"):
        read_bus_types(bad)


def test_frontier_over_types_is_never_costlier(folder, tmp_path, capsys):
    def sweep(out, *extra):
        code = main(["frontier", str(folder), "--alphas", "0.5,0.2,0.0", "--model", "physics",
                     "--no-winter-cv", "--out", str(out), *extra])  # fmt: skip
        assert code == 0, capsys.readouterr().err
        capsys.readouterr()
        return json.loads((out / "frontier.json").read_text())

    plain, typed = sweep(tmp_path / "plain"), sweep(tmp_path / "typed", "--bus-types")
    rows_p, rows_t = plain["points"], typed["points"]
    assert len(rows_p) == 3 and [r["alpha"] for r in rows_p] == [r["alpha"] for r in rows_t]
    for p, t in zip(rows_p, rows_t, strict=True):
        assert t["cost_usd_per_day"] <= p["cost_usd_per_day"] + 1e-9
    plans = sorted((tmp_path / "typed").glob("plan_alpha_*.json"))
    assert plans and all("bus_type" in b for f in plans
                         for b in json.loads(f.read_text())["blocks"])  # fmt: skip
