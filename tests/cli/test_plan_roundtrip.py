"""One plan, one truth: ``wrbus solve`` -> ``wrbus simulate --plan`` on real instances.

The replay of a plan's own out-of-sample scenarios must give its ``out_of_sample_failure``
exactly (fleet-mean) and its own measure's value and bound (per-block, joint); a leg-level
re-simulation with forecast error must agree within the interval; every verdict must be
``bound <= alpha`` of the plan's own alpha. Shipped instances are only read; instances that a
test changes are copies in ``tmp_path``.
"""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import pandas as pd
import pytest

from wrbus_opt.cli import main
from wrbus_opt.simulate.plan_schema import PLAN_SCHEMA_VERSION, read_plan

REPO = Path(__file__).resolve().parents[2]
KINGSTON = REPO / "instances" / "kingston"
DURHAM = REPO / "instances" / "durham"


def run(argv, capsys):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def solve(folder: Path, out: Path, capsys, *extra) -> dict:
    code, _, err = run(["solve", folder, "--out", out, *extra], capsys)
    assert code == 0, err
    return json.loads((out / "plan.json").read_text())


def replay(folder: Path, plan: Path, out: Path, capsys, *extra) -> dict:
    code, _, err = run(["simulate", folder, "--plan", plan, "--out", out, *extra], capsys)
    assert code == 0, err
    return json.loads((out / "fleet.json").read_text())


@pytest.fixture(scope="module")
def kingston_plans(tmp_path_factory):
    """Kingston plans: unsited fleet-mean (with the default leave-one-winter-out check), sited
    fleet-mean (charging chosen), joint, per-block (those three without it: its folds would
    multiply the sited and joint solves by five; tests/scenarios/test_winters.py covers the check)."""
    root = tmp_path_factory.mktemp("kingston_plans")
    plans = {}
    for name, args in {
        "unsited": ["--alpha", "0.1"],
        "sited": ["--alpha", "0.02", "--site-chargers", "--no-winter-cv"],
        "joint": ["--alpha", "0.05", "--risk", "joint", "--k", "3", "--no-winter-cv"],
        "per-block": ["--alpha", "0.3", "--risk", "per-block", "--no-winter-cv"],
    }.items():
        assert main(["solve", str(KINGSTON), "--model", "physics", "--out",
                     str(root / name), *args]) == 0  # fmt: skip
        plans[name] = root / name / "plan.json"
    return plans


@pytest.mark.slow
@pytest.mark.parametrize("name", ["unsited", "sited", "joint", "per-block"])
def test_replay_oos_reproduces_the_plan_exactly(kingston_plans, name, tmp_path, capsys):
    plan_path = kingston_plans[name]
    plan = json.loads(plan_path.read_text())
    assert plan["status"] == "optimal"
    fleet = replay(KINGSTON, plan_path, tmp_path / "r", capsys, "--replay-oos")
    assert fleet["fleet"]["mode"] == "replay-oos"
    assert fleet["risk_value"] == plan["out_of_sample_failure"]
    assert fleet["risk_ci_high"] == plan["out_of_sample_ci_high"]
    assert fleet["meets_target"] == plan["meets_target"]
    assert fleet["fleet"]["reproduces_plan"] is True
    n_s = plan["scenarios"]["out_of_sample"]["n_scenarios"]
    assert fleet["fleet"]["n_scenarios"] == n_s
    if plan["risk_measure"] == "fleet-mean":
        assert fleet["failure_probability"] == plan["out_of_sample_failure"]
    blocks = pd.read_csv(tmp_path / "r" / "blocks.csv", keep_default_na=False)
    want = pd.DataFrame(plan["blocks"])
    assert blocks["block_id"].astype(str).tolist() == want["block_id"].tolist()
    assert blocks["buffer"].tolist() == want["buffer"].tolist()
    assert blocks["heater"].tolist() == want["heater"].tolist()
    assert blocks["terminals"].astype(str).tolist() == want["terminals"].tolist()


def test_sited_plan_opens_terminals_and_charges_only_there(kingston_plans, tmp_path, capsys):
    plan = json.loads(kingston_plans["sited"].read_text())
    assert plan["site_chargers"] is True and plan["terminals"], "fixture must site chargers"
    opened = {t["terminal_id"] for t in plan["terminals"]}
    charging = [b for b in plan["blocks"] if b["opportunity_charging"]]
    assert charging and all(set(b["terminals"].split(";")) <= opened for b in charging)
    # realised plant (default mode): the plan's levers, charging on, siting priced
    fleet = replay(KINGSTON, kingston_plans["sited"], tmp_path / "real", capsys)["fleet"]
    assert fleet["mode"] == "realised-plant"
    assert fleet["cost_siting_usd"] > 0
    blocks = pd.read_csv(tmp_path / "real" / "blocks.csv")
    oc = blocks["opportunity_charging"].astype(bool)
    assert oc.sum() == len(charging)
    assert (blocks.loc[oc, "charged_kwh_mean"] > 0).any()
    assert (blocks.loc[~oc, "charged_kwh_mean"] == 0).all()


def test_realised_plant_keeps_the_plans_buffers(kingston_plans, tmp_path, capsys):
    plan = json.loads(kingston_plans["unsited"].read_text())
    replay(KINGSTON, kingston_plans["unsited"], tmp_path / "real", capsys, "--model", "physics")
    blocks = pd.read_csv(tmp_path / "real" / "blocks.csv")
    assert blocks["buffer"].tolist() == [b["buffer"] for b in plan["blocks"]]
    assert blocks["opportunity_charging"].tolist() == [
        b["opportunity_charging"] for b in plan["blocks"]
    ]


@pytest.mark.slow
def test_forecast_error_agrees_with_the_out_of_sample_failure(kingston_plans, tmp_path, capsys):
    plan = json.loads(kingston_plans["unsited"].read_text())
    fleet = replay(KINGSTON, kingston_plans["unsited"], tmp_path / "fe", capsys,
                   "--forecast-error", "--draws", "200")["fleet"]  # fmt: skip
    assert fleet["mode"] == "forecast-error" and fleet["realised"] is False
    assert fleet["n_days"] == len(plan["scenarios"]["out_of_sample"]["days"])
    assert fleet["seed"] != plan["scenarios"]["out_of_sample"]["seed"]  # fresh draws
    assert fleet["agrees_with_plan"] is True
    assert abs(fleet["difference_from_plan"]) <= fleet["difference_ci_half_width"]


@pytest.mark.slow
def test_durham_default_sciml_plan_replays_exactly(tmp_path, capsys):
    """The default energy model (the shipped Sci-ML ensemble) end to end on Durham."""
    plan = solve(DURHAM, tmp_path / "p", capsys, "--alpha", "0.1")
    assert plan["provenance"]["energy_model"] == "sciml"
    assert plan["scenarios"]["out_of_sample"]["energy_model"] == "sciml"
    fleet = replay(DURHAM, tmp_path / "p" / "plan.json", tmp_path / "r", capsys, "--replay-oos")
    assert fleet["failure_probability"] == plan["out_of_sample_failure"]
    assert fleet["meets_target"] == plan["meets_target"]
    assert plan["meets_target"] == (plan["out_of_sample_ci_high"] <= plan["alpha"])
    # the instance hash leaves the energy caches out; the plan's own hashes of them guard them
    assert len(plan["provenance"]["sciml_sha256"]) == 64
    doc = json.loads((tmp_path / "p" / "plan.json").read_text())
    doc["provenance"]["sciml_sha256"] = "0" * 64
    (tmp_path / "other.json").write_text(json.dumps(doc))
    code, _, err = run(["simulate", DURHAM, "--plan", tmp_path / "other.json", "--replay-oos",
                        "--out", tmp_path / "x"], capsys)  # fmt: skip
    assert code == 2 and "provenance.sciml_sha256" in err and "Sci-ML ensemble" in err


def test_plan_file_carries_the_schema(kingston_plans):
    doc = json.loads(kingston_plans["joint"].read_text())
    assert doc["schema_version"] == PLAN_SCHEMA_VERSION
    assert doc["risk"] == {"measure": "joint", "alpha": 0.05, "k": 3}
    for key in ("in_sample", "out_of_sample"):
        rec = doc["scenarios"][key]
        assert set(rec) >= {"days", "draws_per_day", "seed", "forecast_error_sd_c",
                            "leg_noise_scale", "realised", "energy_model"}  # fmt: skip
    assert doc["scenarios"]["in_sample"]["seed"] != doc["scenarios"]["out_of_sample"]["seed"]
    assert len(doc["instance_hash"]) == 64
    rec = read_plan(kingston_plans["joint"])
    assert [b.block_id for b in rec.blocks] == [b["block_id"] for b in doc["blocks"]]
    assert rec.out_of_sample.n_scenarios == doc["scenarios"]["out_of_sample"]["n_scenarios"]


# refusals -----------------------------------------------------------------------------------


def _edited(src: Path, tmp_path: Path, edit) -> Path:
    doc = json.loads(src.read_text())
    edit(doc)
    path = tmp_path / "plan.json"
    path.write_text(json.dumps(doc))
    return path


def _del_block_key(d):
    del d["blocks"][0]["buffer"]


def _bad_buffer(d):
    d["blocks"][0]["buffer"] = 0.9


def _unknown_block(d):
    d["blocks"][0]["block_id"] = "no-such-block"


def _missing_block(d):
    d["blocks"].pop()


def _old_schema(d):
    del d["schema_version"]


def _unopened_terminal(d):
    d["terminals"] = d["terminals"][:1]
    keep = d["terminals"][0]["terminal_id"]
    d["blocks"] = [b if b["terminals"] in ("", keep) else {**b, "terminals": "T999"}
                   for b in d["blocks"]]  # fmt: skip


@pytest.mark.parametrize(
    ("name", "edit", "field"),
    [("unsited", _del_block_key, r"blocks\[0\]\.buffer: missing key"),
     ("unsited", _bad_buffer, r"blocks\[0\]\.buffer: expected a number in \[1, inf\]"),
     ("unsited", _unknown_block, r"blocks\[0\]\.block_id: unknown block 'no-such-block'"),
     ("unsited", _missing_block, r"blocks: 1 of the instance's 99 blocks are missing"),
     ("unsited", _old_schema, r"schema_version: expected 2"),
     ("sited", _unopened_terminal, r"terminals: unknown terminal 'T999'")],
)  # fmt: skip
def test_simulate_refuses_a_bad_plan_with_one_line(kingston_plans, name, edit, field, tmp_path,
                                                   capsys):  # fmt: skip
    path = _edited(kingston_plans[name], tmp_path, edit)
    code, _, err = run(["simulate", KINGSTON, "--plan", path, "--replay-oos", "--out",
                        tmp_path / "o"], capsys)  # fmt: skip
    assert code == 2
    assert len(err.strip().splitlines()) == 1
    assert "plan.json" in err and re.search(field, err), err
    assert not (tmp_path / "o").exists()


def test_simulate_refuses_a_plan_of_another_instance(kingston_plans, tmp_path, capsys):
    other = tmp_path / "kingston_edited"
    shutil.copytree(KINGSTON, other)
    with open(other / "instance.toml", "a", encoding="utf-8") as fh:
        fh.write("\n# edited\n")
    code, _, err = run(["simulate", other, "--plan", kingston_plans["unsited"], "--out",
                        tmp_path / "o"], capsys)  # fmt: skip
    assert code == 2 and "instance_hash" in err and "another instance" in err


def test_replay_flags_need_a_plan(tmp_path, capsys):
    code, _, err = run(["simulate", KINGSTON, "--replay-oos", "--out", tmp_path], capsys)
    assert code == 2 and "--plan" in err


# honest verdicts ------------------------------------------------------------------------


def _few_draws_copy(tmp_path: Path) -> Path:
    """Kingston with 5 in-sample draws per day: plans fitted to 40 scenarios, some of which
    miss their target on the fresh draws."""
    folder = tmp_path / "kingston_few"
    shutil.copytree(KINGSTON, folder)
    toml = folder / "instance.toml"
    text = re.sub(r"(?m)^draws_per_day = \d+", "draws_per_day = 5", toml.read_text())
    text = re.sub(r"(?m)^oos_draws_per_day = \d+", "oos_draws_per_day = 50", text)
    toml.write_text(text)
    return folder


@pytest.mark.slow
def test_frontier_verdicts_are_each_plans_own_bound_le_alpha(tmp_path, capsys):
    folder = _few_draws_copy(tmp_path)
    out = tmp_path / "f"
    code, _, err = run(["frontier", folder, "--model", "physics", "--alphas",
                        "0.3,0.2,0.1,0.05", "--out", out], capsys)  # fmt: skip
    assert code == 0, err
    table = pd.read_csv(out / "frontier.csv")
    points = json.loads((out / "frontier.json").read_text())["points"]
    solved = table[table["out_of_sample_ci_high"].notna()]
    assert (solved["out_of_sample_ci_high"] > solved["alpha"]).any(), "needs a missed target"
    for _, r in solved.iterrows():
        assert bool(r["meets_target"]) == (r["out_of_sample_ci_high"] <= r["alpha"])
    for p in points:
        if p["out_of_sample_ci_high"] is not None:
            assert p["meets_target"] == (p["out_of_sample_ci_high"] <= p["alpha"])
    for a in table["alpha"]:
        plan = json.loads((out / f"plan_alpha_{a:g}.json").read_text())
        assert plan["meets_target"] == (plan["out_of_sample_ci_high"] <= plan["alpha"])


@pytest.mark.slow
def test_calibrate_meets_a_target_the_plain_plan_misses(tmp_path, capsys):
    folder = _few_draws_copy(tmp_path)
    plain = solve(folder, tmp_path / "plain", capsys, "--alpha", "0.2", "--model", "physics")
    assert plain["meets_target"] is False  # the frontier test's missed point
    cal = solve(folder, tmp_path / "cal", capsys, "--alpha", "0.2", "--model", "physics",
                "--calibrate")  # fmt: skip
    assert cal["meets_target"] is True and cal["alpha"] == 0.2
    assert cal["out_of_sample_ci_high"] <= 0.2
    assert cal["provenance"]["internal_alpha"] < 0.2
    assert cal["objective_usd_per_day"] >= plain["objective_usd_per_day"]


def test_extensive_formulation_from_the_cli_matches_the_menu(tmp_path, capsys):
    from tiny_instance import write_tiny_instance

    folder = write_tiny_instance(tmp_path / "tiny", battery_usable_kwh=22.0, draws_per_day=10,
                                 oos_draws_per_day=100)  # fmt: skip
    menu = solve(folder, tmp_path / "m", capsys, "--alpha", "0.2", "--model", "physics")
    ext = solve(folder, tmp_path / "e", capsys, "--alpha", "0.2", "--model", "physics",
                "--formulation", "extensive")  # fmt: skip
    assert ext["formulation"] == "extensive" and ext["status"] == "optimal"
    assert ext["objective_usd_per_day"] == pytest.approx(menu["objective_usd_per_day"],
                                                         rel=1e-6, abs=1e-6)  # fmt: skip
    assert ext["meets_target"] == (ext["out_of_sample_ci_high"] <= 0.2)


@pytest.mark.slow
def test_physics_calibrated_plan_replays_with_its_own_model(tmp_path, capsys):
    plan = solve(KINGSTON, tmp_path / "p", capsys, "--alpha", "0.1", "--model",
                 "physics_calibrated")  # fmt: skip
    assert plan["scenarios"]["out_of_sample"]["energy_model"] == "physics_calibrated"
    fleet = replay(KINGSTON, tmp_path / "p" / "plan.json", tmp_path / "r", capsys, "--replay-oos")
    assert fleet["failure_probability"] == plan["out_of_sample_failure"]
    code, _, err = run(["simulate", KINGSTON, "--plan", tmp_path / "p" / "plan.json",
                        "--replay-oos", "--model", "physics", "--out", tmp_path / "x"], capsys)  # fmt: skip
    assert code == 2 and "physics_calibrated" in err
