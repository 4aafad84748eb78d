"""Spare buses with the leave-one-winter-out check and design days (issue 13;
formulations/spares.md "Winters and design days"): a fold's rescue candidates are those of a
preparation on its training days alone, its solve matches brute force, spares never raise its
cost, its held-out verdict is what ``wrbus simulate --replay-oos`` reproduces, and a design
plan's spares are dispatched on every observed winter the same way."""

from __future__ import annotations

import itertools
import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest
from test_spares import feasible_sets, latest_swaps
from test_winters import write_winters_instance

from wrbus_opt.cli import main
from wrbus_opt.energy.physics.model import PhysicsModel
from wrbus_opt.errors import InputError
from wrbus_opt.optimise.config import SolveConfig
from wrbus_opt.optimise.prepare import prepare
from wrbus_opt.optimise.settings import SolveSettings
from wrbus_opt.optimise.solve_plan import solve_menu
from wrbus_opt.optimise.spare_prepare import fold_spares
from wrbus_opt.simulate.risk import RiskSpec, risk_value

CHEAP = {"spare_bus_capital_usd": 1000.0, "spare_driver_hours_per_day": 0.0}
FIELDS = ("key", "scenario", "location", "start_s", "end_s")
REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def cv_dir(tmp_path_factory) -> Path:
    return write_winters_instance(tmp_path_factory.mktemp("sparecv") / "w", **CHEAP)


@pytest.fixture(scope="module")
def prep_sp(cv_dir):
    return prepare(cv_dir, SolveConfig(spare_buses=True, winter_cv=True), PhysicsModel(), keep_energies=True)


def run(argv: list) -> None:
    assert main([str(a) for a in argv]) == 0


def replay(folder: Path, plan: Path, out: Path) -> dict:
    run(["simulate", folder, "--plan", plan, "--replay-oos", "--out", out])
    return json.loads((out / "fleet.json").read_text())["fleet"]


# --- the fold's candidates and its MILP --------------------------------------------------


def test_fold_candidates_equal_a_prepare_on_the_fold_days_bitwise(prep_sp, cv_dir):
    assert prep_sp.folds and prep_sp.spares is not None
    alone = prepare(cv_dir, SolveConfig(spare_buses=True, winter_cv=False), PhysicsModel(), days=prep_sp.days, keep_energies=True)
    sets = [(prep_sp.days, prep_sp.spares, alone.spares)]
    for fold in prep_sp.folds:
        ref = prepare(cv_dir, SolveConfig(spare_buses=True, winter_cv=False), PhysicsModel(), days=fold.train_days, keep_energies=True).spares
        sets.append((fold.train_days, fold_spares(prep_sp, fold.train_days), ref))
    for days, got, ref in sets:
        assert got is not None and ref is not None and len(ref.rescues) > 0, days
        for f in FIELDS:
            a, b = getattr(got.rescues, f), getattr(ref.rescues, f)
            assert a.dtype == b.dtype and np.array_equal(a, b), (days, f)
        assert got.usd_per_day == ref.usd_per_day
    # the folds differ from each other: the candidates are really re-cut per fold
    tables = [s[1].rescues for s in sets[1:]]
    assert any(len(a) != len(b) or not np.array_equal(a.scenario, b.scenario)
               for a, b in itertools.combinations(tables, 2))  # fmt: skip


def brute_separable(menu, table, usd: float, spec: RiskSpec, n_max: int = 2) -> float:
    """Cheapest (choice, spare counts) meeting a fleet-mean or joint ``spec`` when every
    scenario rescues the most failing blocks its spares allow (both measures only fall as a
    scenario's rescues grow, so each scenario's largest feasible set is optimal), each
    (option, scenario) at its latest swap (spares.md)."""
    table = latest_swaps(table)
    locs = sorted({int(v) for v in table.location})
    w = np.asarray(menu.weights)
    cost_o = np.asarray(menu.cost_usd_per_day, float)
    fail_o = np.asarray(menu.fail, bool)
    best = math.inf
    for choice in itertools.product(*(menu.block_options(b) for b in range(menu.n_blocks))):
        c = list(choice)
        base = float(cost_o[c].sum())
        fail0 = fail_o[c]
        rows_s: dict[int, list] = {}
        for i in range(len(table)):
            o, s = int(table.key[i]), int(table.scenario[i])
            if o in c and fail0[c.index(o), s]:
                rows_s.setdefault(s, []).append((c.index(o), int(table.location[i]),
                                                 float(table.start_s[i]), float(table.end_s[i])))  # fmt: skip
        for ns in itertools.product(range(n_max + 1), repeat=len(locs)):
            cost = base + usd * sum(ns)
            if cost >= best:
                continue
            counts = {lo: n for lo, n in zip(locs, ns, strict=True) if n > 0}
            fail = fail0.copy()
            for s, rows in rows_s.items():
                if counts:
                    rescued = max(feasible_sets(rows, counts), key=len)
                    fail[list(rescued), s] = False
            if risk_value(fail, w, spec) <= spec.alpha + 1e-9:
                best = cost
    return best


@pytest.mark.parametrize("measure,alpha,k", [("fleet-mean", 0.1, 0), ("joint", 0.3, 0)])
def test_fold_solve_matches_brute_force_and_never_costs_more(prep_sp, measure, alpha, k):
    spec = RiskSpec(measure, alpha, k)
    lowered = 0
    for fold in prep_sp.folds:
        menu, _ = prep_sp.menu_for(fold.train_days)
        sp = fold_spares(prep_sp, fold.train_days)
        plan = solve_menu(menu, None, spec, SolveSettings(), spares=sp)
        plain = solve_menu(menu, None, spec, SolveSettings())
        want = brute_separable(menu, sp.rescues, sp.usd_per_day, spec)
        got = plan.objective_usd_per_day if plan.choice is not None else math.inf
        assert got == pytest.approx(want, rel=1e-6, abs=1e-6), fold.winter
        plain_cost = plain.objective_usd_per_day if plain.choice is not None else math.inf
        assert got <= plain_cost + 1e-6, fold.winter
        lowered += got < plain_cost - 1e-6
    assert lowered >= 1  # the lever is used in some fold: the comparison is not vacuous


# --- the CLI: default winter check with spares, replay of every fold ---------------------


@pytest.fixture(scope="module")
def solved_cv(cv_dir, tmp_path_factory):
    root = tmp_path_factory.mktemp("solved_cv")
    for name, extra in {"plain": [], "spares": ["--spare-buses"]}.items():
        run(["solve", cv_dir, "--model", "physics", "--alpha", "0.1", "--out", root / name, *extra])
    return root


def test_default_solve_with_spares_runs_the_winter_check(solved_cv):
    plain = json.loads((solved_cv / "plain" / "plan.json").read_text())
    doc = json.loads((solved_cv / "spares" / "plan.json").read_text())
    assert len(doc["winter_cv"]) == 3 and doc["winter_cv_meets_target"] is not None
    assert all("spare_buses" not in c for c in plain["winter_cv"])  # lever off: key absent
    by_w = {c["winter"]: c for c in plain["winter_cv"]}
    bought = 0
    for c in doc["winter_cv"]:
        fold = json.loads((solved_cv / "spares" / "winter_cv" / f"plan_{c['winter']}.json")
                          .read_text())  # fmt: skip
        assert c["spare_buses"] == fold["spare_buses"]
        assert c["cost_usd_per_day"] == pytest.approx(fold["objective_usd_per_day"])
        # a fold with spares never costs more in sample than the same fold without them
        assert c["cost_usd_per_day"] <= by_w[c["winter"]]["cost_usd_per_day"] + 1e-6
        cb = fold["cost_breakdown"]
        assert cb["spares"] == pytest.approx(sum(r["count"] for r in fold["spare_buses"])
                                             * doc["provenance"]["spares"]["usd_per_spare_day"])  # fmt: skip
        bought += bool(fold["spare_buses"])
    assert bought >= 1


def test_every_fold_verdict_is_reproduced_by_the_replay(solved_cv, cv_dir, tmp_path):
    doc = json.loads((solved_cv / "spares" / "plan.json").read_text())
    more = 0
    for c in doc["winter_cv"]:
        path = solved_cv / "spares" / "winter_cv" / f"plan_{c['winter']}.json"
        fleet = replay(cv_dir, path, tmp_path / c["winter"])
        assert fleet["reproduces_plan"] is True
        assert fleet["failure_probability"] == c["failure"]
        assert fleet["risk_ci_high"] == c["ci_high"]
        assert fleet["scenarios"]["days"] == c["days"]
        fold = json.loads(path.read_text())
        if fold["spare_buses"]:  # the same fold plan without its spares fails more
            (tmp_path / "bare.json").write_text(json.dumps({**fold, "spare_buses": []}))
            bare = replay(cv_dir, tmp_path / "bare.json", tmp_path / f"bare_{c['winter']}")
            more += bare["failure_probability"] > fleet["failure_probability"]
    assert more >= 1


def test_frontier_fold_sweep_with_spares_agrees_with_the_solve(solved_cv, cv_dir, tmp_path):
    run(["frontier", cv_dir, "--model", "physics", "--alphas", "0.1", "--spare-buses",
         "--out", tmp_path / "f"])  # fmt: skip
    solve = json.loads((solved_cv / "spares" / "plan.json").read_text())
    point = json.loads((tmp_path / "f" / "plan_alpha_0.1.json").read_text())
    for a, b in zip(point["winter_cv"], solve["winter_cv"], strict=True):
        assert a["winter"] == b["winter"] and a["spare_buses"] == b["spare_buses"]
        assert a["cost_usd_per_day"] == pytest.approx(b["cost_usd_per_day"])
        assert a["failure"] == b["failure"]
    assert (tmp_path / "f" / "winter_cv" / f"plan_alpha_0.1_{solve['winter_cv'][0]['winter']}.json").exists()


# --- design days --------------------------------------------------------------------------


@pytest.mark.slow
def test_design_plan_with_spares_is_checked_and_replayed_on_every_winter(cv_dir, tmp_path):
    for name, extra in {"plain": [], "spares": ["--spare-buses"]}.items():
        run(["solve", cv_dir, "--model", "physics", "--alpha", "0.1", "--design-return-years",
             "10", "--out", tmp_path / name, *extra])  # fmt: skip
    doc = json.loads((tmp_path / "spares" / "plan.json").read_text())
    plain = json.loads((tmp_path / "plain" / "plan.json").read_text())
    assert "design" in doc["provenance"] and doc["provenance"]["spare_buses"] is True
    assert doc["spare_buses"] and doc["objective_usd_per_day"] <= plain["objective_usd_per_day"]
    fleet = replay(cv_dir, tmp_path / "spares" / "plan.json", tmp_path / "r")
    assert fleet["reproduces_plan"] is True  # the design days' shifted weather, with spares
    assert fleet["scenarios"]["temp_shift_c"]
    for c in doc["winter_cv"]:
        assert c["spare_buses"] == doc["spare_buses"]
        path = tmp_path / "spares" / "winter_cv" / f"plan_{c['winter']}.json"
        got = replay(cv_dir, path, tmp_path / f"r_{c['winter']}")
        assert got["reproduces_plan"] is True and got["failure_probability"] == c["failure"]
    (tmp_path / "bare.json").write_text(json.dumps({**doc, "spare_buses": []}))
    bare = replay(cv_dir, tmp_path / "bare.json", tmp_path / "bare")
    assert bare["failure_probability"] > fleet["failure_probability"]


# --- a real instance: the planner's default command ----------------------------------------


def test_default_command_with_spares_on_kingston_3(tmp_path):
    folder = tmp_path / "kingston-3"
    shutil.copytree(REPO / "instances" / "validation" / "kingston-3", folder)
    toml = (folder / "instance.toml").read_text()
    assert "[parameters.cost]\n" in toml
    (folder / "instance.toml").write_text(toml.replace(
        "[parameters.cost]\n", "[parameters.cost]\nspare_bus_capital_usd = 1000.0\n"
        "spare_driver_hours_per_day = 0.0\n"))  # fmt: skip
    run(["solve", folder, "--alpha", "0.05", "--spare-buses", "--out", tmp_path / "s"])
    doc = json.loads((tmp_path / "s" / "plan.json").read_text())
    fleet = replay(folder, tmp_path / "s" / "plan.json", tmp_path / "r")
    assert fleet["reproduces_plan"] is True
    assert fleet["failure_probability"] == doc["out_of_sample_failure"]


# --- what stays refused ---------------------------------------------------------------------


def test_bad_spare_locations_are_one_line_errors(cv_dir):
    with pytest.raises(InputError) as exc:
        prepare(cv_dir, SolveConfig(spare_buses=True, spare_locations=("nowhere",), winter_cv=True), PhysicsModel(), keep_energies=True)  # fmt: skip
    assert "--spare-locations" in str(exc.value) and "\n" not in str(exc.value)
    with pytest.raises(InputError, match="needs --spare-buses"):
        prepare(cv_dir, SolveConfig(spare_locations=("T1",), winter_cv=True), PhysicsModel(), keep_energies=True)
