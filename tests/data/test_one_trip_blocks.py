"""One-trip blocks (trippers) are built, simulated and solved like any other block (issue 22).

The feed is ``tests/fixtures/gtfs/kingston_cut`` (one real Kingston block 568927 of three trips)
copied into tmp_path with each trip given a block of its own, so every block has one trip, no
layover, and the instance no terminal. The feed unchanged is the reference: the trips, their
legs and their energy are the same whether a trip runs alone or inside its block. Weather:
January 2017 at Toronto (the shipped ECCC source, read only).
"""

from __future__ import annotations

import contextlib
import io
import json
import shutil
from pathlib import Path

import pandas as pd
import pytest

from wrbus_opt import cli
from wrbus_opt.instance import load_instance

REPO = Path(__file__).resolve().parents[2]
KINGSTON_CUT = Path(__file__).resolve().parents[1] / "fixtures" / "gtfs" / "kingston_cut"
WEATHER = (REPO / "instances/sources/weather_toronto_eccc_hourly_2016_2017"
           / "eng-hourly-01012017-01312017.csv")  # fmt: skip
DAY = "2026-03-17"
DRAWS = "6"
REL = 1e-9  # the same legs in the same weather: equal up to summation order


def main(argv) -> tuple[int, str]:
    """``wrbus argv`` in process; (exit status, stdout)."""
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        code = cli.main([str(a) for a in argv])
    return code, out.getvalue()


def tripper_feed(folder: Path) -> Path:
    shutil.copytree(KINGSTON_CUT, folder)
    trips = pd.read_csv(folder / "trips.txt", dtype=str, keep_default_na=False,
                        encoding="utf-8-sig")  # fmt: skip
    trips["block_id"] = [f"TRIPPER{k}" for k in range(len(trips))]
    trips.to_csv(folder / "trips.txt", index=False)
    return folder


def build(feed: Path, out: Path) -> str:
    code, text = main(["instance", "build", "--gtfs", feed, "--weather", WEATHER,
                       "--service-date", DAY, "--out", out])  # fmt: skip
    assert code == 0
    return text


def with_parameters(src: Path, dst: Path, **values: float) -> Path:
    """A copy of instance ``src`` at ``dst`` with ``name = value`` lines of instance.toml set."""
    shutil.copytree(src, dst)
    toml = dst / "instance.toml"
    lines = toml.read_text(encoding="utf-8").splitlines()
    for name, value in values.items():
        hits = [i for i, ln in enumerate(lines) if ln.startswith(f"{name} = ")]
        assert len(hits) == 1, name
        lines[hits[0]] = f"{name} = {value!r}"
    toml.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return dst


def simulate(folder: Path, out: Path) -> pd.DataFrame:
    code, _ = main(["simulate", folder, "--model", "physics", "--draws", DRAWS, "--out", out])
    assert code == 0
    return pd.read_csv(out / "blocks.csv").set_index("block_id")


def solve(folder: Path, out: Path, alpha: float) -> dict:
    code, _ = main(["solve", folder, "--alpha", alpha, "--model", "physics", "--no-winter-cv",
                    "--out", out])  # fmt: skip
    assert code == 0
    return json.loads((out / "plan.json").read_text(encoding="utf-8"))


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """(one-trip instance, its build output, the three-trip reference instance)."""
    root = tmp_path_factory.mktemp("trippers")
    text = build(tripper_feed(root / "feed"), root / "one")
    build(KINGSTON_CUT, root / "three")
    return root / "one", text, root / "three"


def test_one_trip_blocks_build_like_the_trips_of_a_block(built):
    one_dir, text, three_dir = built
    assert "blocks: 3 built; 0 rejected" in text.splitlines()
    report = json.loads((one_dir / "build_report.json").read_text(encoding="utf-8"))
    assert report["rejection_reasons"] == {} and report["blocks_rejected"] == 0
    one, three = load_instance(one_dir), load_instance(three_dir)
    assert one.layovers.empty and one.terminals.empty
    assert one.blocks["n_trips"].tolist() == [1, 1, 1]
    cols = ["trip_id", "start_s", "end_s", "first_stop_id", "last_stop_id", "n_legs", "distance_km"]
    pd.testing.assert_frame_equal(one.trips[cols].sort_values("trip_id").reset_index(drop=True),
                                  three.trips[cols].sort_values("trip_id").reset_index(drop=True))  # fmt: skip
    leg_cols = ["trip_id", "from_stop_id", "to_stop_id", "depart_s", "arrive_s", "distance_km"]
    revenue = three.legs[three.legs["kind"] == "revenue"]
    pd.testing.assert_frame_equal(
        one.legs[leg_cols].sort_values(["trip_id", "depart_s"]).reset_index(drop=True),
        revenue[leg_cols].sort_values(["trip_id", "depart_s"]).reset_index(drop=True),
    )
    # each block is its trip: same span, legs and km (no deadhead, no layover)
    trip = one.trips.set_index("block_id")
    blocks = one.blocks.set_index("block_id")
    assert (blocks["n_legs"] == trip["n_legs"]).all()
    pd.testing.assert_series_equal(blocks["distance_km"], trip["distance_km"], rtol=REL)
    assert (blocks[["start_s", "end_s"]] == trip[["start_s", "end_s"]]).all().all()


def test_one_trip_block_energy_is_its_trips_energy(built, tmp_path):
    one_dir, _, three_dir = built
    one = simulate(one_dir, tmp_path / "one")
    three = simulate(three_dir, tmp_path / "three")
    assert len(one) == 3 and len(three) == 1
    # the trips' traction, regeneration, auxiliaries and cabin, alone or in their block
    for part in ("traction_kwh_mean", "regen_kwh_mean", "aux_kwh_mean", "cabin_kwh_mean"):
        assert one[part].sum() == pytest.approx(three[part].iloc[0], rel=REL), part
    inst = load_instance(one_dir)
    p = inst.params
    hours = (inst.blocks.set_index("block_id")["end_s"]
             - inst.blocks.set_index("block_id")["start_s"]) / 3600.0  # fmt: skip
    pd.testing.assert_series_equal(one["aux_kwh_mean"], p.aux_power_kw * hours,
                                   check_names=False, rtol=REL)  # fmt: skip
    assert (one["layover_kwh_mean"] == 0).all() and (one["charged_kwh_mean"] == 0).all()
    assert (three["layover_kwh_mean"] > 0).all()  # the reference block does lay over
    # no charging: the lowest state of charge is the end of the trip's net draw
    expected_min = p.soc_max - one["energy_kwh_mean"] / p.battery_usable_kwh
    pd.testing.assert_series_equal(one["min_soc_mean"], expected_min, check_names=False, rtol=1e-6)
    window_kwh = (p.soc_max - p.soc_min) * p.battery_usable_kwh
    assert (one["energy_kwh_mean"] < window_kwh).all() and (one["failure_probability"] == 0).all()


def test_one_trip_block_fails_and_no_lever_can_help(built, tmp_path):
    # a 0.2 kWh window (20 kWh x (0.30 - 0.29)) is less than the auxiliaries alone draw on the
    # shortest trip (4 kW x 13 min): every block fails on every draw, and with no layover there
    # is nowhere to charge and no layover to lengthen, so no plan meets alpha = 0.2
    one_dir, _, _ = built
    short = with_parameters(one_dir, tmp_path / "short", battery_usable_kwh=20.0, soc_max=0.3,
                            soc_min=0.29)  # fmt: skip
    p = load_instance(short).params
    window_kwh = (p.soc_max - p.soc_min) * p.battery_usable_kwh
    sim = simulate(short, tmp_path / "sim")
    assert (sim["aux_kwh_mean"] > window_kwh).all()
    assert (sim["failure_probability"] == 1.0).all() and (sim["first_fail_trip_min"] == 0).all()
    plan = solve(short, tmp_path / "plan", 0.2)
    assert plan["status"] == "infeasible"
    assert plan["min_achievable_risk"] == pytest.approx(1.0, rel=REL)


def test_one_trip_blocks_solve_and_replay(built, tmp_path):
    # a 14 kWh window (20 kWh x (0.95 - 0.25)): some trips need more with electric cabin heat;
    # the plan must meet the target and the kernel replay must reproduce it
    one_dir, _, _ = built
    tight = with_parameters(one_dir, tmp_path / "tight", battery_usable_kwh=20.0, soc_min=0.25)
    p = load_instance(tight).params
    window_kwh = (p.soc_max - p.soc_min) * p.battery_usable_kwh
    sim = simulate(tight, tmp_path / "sim")
    assert (sim["failure_probability"] > 0).any()  # without a lever some block fails ...
    # ... but none needs more than the window once the cabin is heated by fuel
    assert (sim["energy_kwh_mean"] - sim["cabin_kwh_mean"] < 0.8 * window_kwh).all()
    alpha = 0.1
    plan = solve(tight, tmp_path / "plan", alpha)
    assert plan["status"] == "optimal" and plan["in_sample_failure"] <= alpha
    rows = pd.read_csv(tmp_path / "plan" / "plan.csv").set_index("block_id")
    assert sorted(rows.index) == sorted(sim.index)
    failing = sim.index[sim["failure_probability"] > 0]
    assert rows.loc[failing, "heater"].any()  # a lever is bought for a one-trip block
    # with no layover, charging and a longer layover buy nothing: the least-cost plan has none
    assert not rows["opportunity_charging"].any() and (rows["buffer"] == 1.0).all()
    code, _ = main(["simulate", tight, "--plan", tmp_path / "plan" / "plan.json",
                       "--replay-oos", "--out", tmp_path / "replay"])  # fmt: skip
    assert code == 0
    doc = json.loads((tmp_path / "replay" / "fleet.json").read_text(encoding="utf-8"))["fleet"]
    assert doc["reproduces_plan"] is True and doc["n_blocks"] == 3
    assert doc["failure_probability"] == pytest.approx(plan["out_of_sample_failure"], abs=1e-12)
