"""Spare buses end to end (issue 13): ``wrbus solve --spare-buses`` on the tiny instance with
cheap spares buys one, ``plan.json`` carries ``spare_buses`` and the ``spares`` cost, and
``wrbus simulate --replay-oos`` honours them and reproduces the plan's verdict."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from wrbus_opt.cli import main
from wrbus_opt.cost import COST_BREAKDOWN_KEYS
from wrbus_opt.errors import InputError
from wrbus_opt.optimise.config import SolveConfig
from wrbus_opt.simulate.plan_schema import SpareBuses, read_plan


@pytest.fixture(scope="module")
def solved(tmp_path_factory):
    from tiny_instance import write_tiny_instance

    root = tmp_path_factory.mktemp("spares")
    folder = write_tiny_instance(root / "tiny", battery_usable_kwh=22.0, draws_per_day=20,
                                 oos_draws_per_day=200, spare_bus_capital_usd=1000.0,
                                 spare_driver_hours_per_day=0.0)  # fmt: skip
    out = {}
    for name, extra in {"plain": [], "spares": ["--spare-buses"]}.items():
        assert main(["solve", str(folder), "--model", "physics", "--alpha", "0.05",
                     "--no-winter-cv", "--out", str(root / name), *extra]) == 0  # fmt: skip
        out[name] = root / name / "plan.json"
    return folder, out


def replay(folder: Path, plan: Path, out: Path) -> dict:
    assert main(["simulate", str(folder), "--plan", str(plan), "--replay-oos", "--out",
                 str(out)]) == 0  # fmt: skip
    return json.loads((out / "fleet.json").read_text())["fleet"]


def test_spares_are_bought_priced_and_lower_the_cost(solved):
    _, plans = solved
    plain = json.loads(plans["plain"].read_text())
    doc = json.loads(plans["spares"].read_text())
    assert plain["spare_buses"] == [] and plain["cost_breakdown"]["spares"] == 0.0
    assert doc["spare_buses"] and all(r["count"] >= 1 for r in doc["spare_buses"])
    assert doc["objective_usd_per_day"] < plain["objective_usd_per_day"]
    cb = doc["cost_breakdown"]
    assert tuple(cb) == COST_BREAKDOWN_KEYS and cb["spares"] > 0
    assert sum(cb.values()) == pytest.approx(doc["objective_usd_per_day"], rel=1e-9)


def test_plan_round_trip_reads_spares(solved, tmp_path):
    _, plans = solved
    doc = json.loads(plans["spares"].read_text())
    rec = read_plan(plans["spares"])
    assert rec.spare_buses == tuple(SpareBuses(r["location"], r["count"])
                                    for r in doc["spare_buses"])  # fmt: skip
    old = {k: v for k, v in doc.items() if k != "spare_buses"}  # a plan before the lever
    (tmp_path / "old.json").write_text(json.dumps(old))
    assert read_plan(tmp_path / "old.json").spare_buses == ()
    bad = {**doc, "spare_buses": [{"location": "T1", "count": 0}]}
    (tmp_path / "bad.json").write_text(json.dumps(bad))
    with pytest.raises(InputError, match=r"spare_buses\[0\]"):
        read_plan(tmp_path / "bad.json")


def test_replay_honours_the_spares_and_reproduces_the_plan(solved, tmp_path):
    folder, plans = solved
    doc = json.loads(plans["spares"].read_text())
    fleet = replay(folder, plans["spares"], tmp_path / "r")
    assert fleet["reproduces_plan"] is True
    assert fleet["failure_probability"] == doc["out_of_sample_failure"]
    # the same plan without its spares fails more: the replay is not vacuous
    bare = {**doc, "spare_buses": []}
    (tmp_path / "bare.json").write_text(json.dumps(bare))
    without = replay(folder, tmp_path / "bare.json", tmp_path / "b")
    assert without["failure_probability"] > fleet["failure_probability"]
    # a spare at an unknown terminal is refused with the field named
    wrong = {**doc, "spare_buses": [{"location": "nowhere", "count": 1}]}
    (tmp_path / "wrong.json").write_text(json.dumps(wrong))
    assert main(["simulate", str(folder), "--plan", str(tmp_path / "wrong.json"),
                 "--replay-oos", "--out", str(tmp_path / "w")]) != 0  # fmt: skip


@pytest.mark.parametrize("mode", [[], ["--forecast-error", "--draws", "50"]],
                         ids=["realised", "forecast-error"])  # fmt: skip
def test_leg_level_modes_dispatch_the_spares(solved, tmp_path, mode):
    folder, plans = solved
    doc = json.loads(plans["spares"].read_text())
    assert main(["simulate", str(folder), "--plan", str(plans["spares"]), "--model", "physics",
                 "--out", str(tmp_path / "s"), *mode]) == 0  # fmt: skip
    fleet = json.loads((tmp_path / "s" / "fleet.json").read_text())
    fleet = fleet.get("fleet", fleet)
    assert fleet["spare_buses"] == doc["spare_buses"]
    assert fleet["failure_probability"] < fleet["failure_probability_before_spares"]


def test_report_cost_table_shows_the_spares(solved):
    from wrbus_opt.instance import load_instance
    from wrbus_opt.report.costs import cost_breakdown

    folder, plans = solved
    doc = json.loads(plans["spares"].read_text())
    for params in (load_instance(folder).params, None):
        c = cost_breakdown(doc, params)
        assert c.spares_usd_per_day == doc["cost_breakdown"]["spares"] > 0
        assert c.blocks_usd_per_day + c.siting_usd_per_day + c.spares_usd_per_day == pytest.approx(
            doc["objective_usd_per_day"], rel=1e-9)  # fmt: skip
    # the analyst's report says where the spares stand
    assert main(["report", str(plans["spares"].parent)]) == 0
    html = (plans["spares"].parent / "report.html").read_text()
    for r in doc["spare_buses"]:
        assert f"{r['count']} at {r['location']}" in html.split("Spare buses:")[1].split("</p>")[0]


def test_spare_locations_need_the_flag(solved):
    from wrbus_opt.optimise.api import prepare

    folder, _ = solved
    with pytest.raises(InputError, match="--spare-buses"):
        prepare(folder, SolveConfig(spare_locations=("T1",), winter_cv=False), "physics", keep_energies=False)


def test_frontier_with_spares_agrees_with_the_solve(solved, tmp_path):
    """A spared frontier solves each alpha with the spare lever (no persistent sweep): its point
    at the solve's alpha is the solve's plan, and it writes no quantile baseline (the padded
    plans do not price spares)."""
    folder, out = solved
    assert main(["frontier", str(folder), "--model", "physics", "--alphas", "0.05,0.5",
                 "--no-winter-cv", "--spare-buses", "--out", str(tmp_path / "f")]) == 0  # fmt: skip
    solve = json.loads(out["spares"].read_text())
    point = json.loads((tmp_path / "f" / "plan_alpha_0.05.json").read_text())
    assert point["objective_usd_per_day"] == pytest.approx(solve["objective_usd_per_day"])
    assert point["spare_buses"] == solve["spare_buses"] and point["spare_buses"]
    assert not (tmp_path / "f" / "baselines.csv").exists()


def test_reported_cost_is_that_of_whole_spares(tmp_path):
    """HiGHS may hold a spare count at 0.99999998 (within its integrality tolerance); the plan
    reports whole spares, so its cost must be theirs: ``objective_usd_per_day`` equals the sum
    of ``cost_breakdown`` (spares = rate x whole count) to rounding (kingston-3 with cheap
    spares and bus types at alpha 0, where this solve returned such a count)."""
    import shutil

    folder = tmp_path / "k3"
    shutil.copytree(Path(__file__).resolve().parents[2] / "instances/validation/kingston-3", folder)
    toml = folder / "instance.toml"
    toml.write_text(toml.read_text().replace(
        "[parameters.cost]\n",
        "[parameters.cost]\nspare_bus_capital_usd = 20000.0\nspare_driver_hours_per_day = 0.0\n",
        1))  # fmt: skip
    assert main(["solve", str(folder), "--alpha", "0", "--spare-buses", "--bus-types",
                 "--out", str(tmp_path / "out")]) == 0  # fmt: skip
    doc = json.loads((tmp_path / "out" / "plan.json").read_text())
    n = sum(r["count"] for r in doc["spare_buses"])
    assert n >= 1  # spares are bought (else the test says nothing)
    cb = doc["cost_breakdown"]
    assert cb["spares"] == pytest.approx(n * doc["provenance"]["spares"]["usd_per_spare_day"],
                                         rel=1e-12)  # fmt: skip
    assert sum(cb.values()) == pytest.approx(doc["objective_usd_per_day"], rel=1e-12)
