"""Scale-test instances resampled from the tiny instance's blocks."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from tiny_instance import write_tiny_instance

from wrbus_opt.data.replicate import replicate_instance, sample_copies
from wrbus_opt.errors import InputError
from wrbus_opt.instance import instance_hash, load_instance

N = 9
SEED = 7


@pytest.fixture(scope="module")
def src(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = write_tiny_instance(tmp_path_factory.mktemp("src") / "tiny")
    (folder / "energyplus").mkdir()
    (folder / "energyplus" / "heating_hourly.csv.gz").write_bytes(b"\x1f\x8bfake")
    (folder / "energyplus" / "energyplus_out").mkdir()
    (folder / "energyplus" / "energyplus_out" / "eplusout.eso").write_bytes(b"scratch")
    return folder


@pytest.fixture(scope="module")
def rep(src: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    return replicate_instance(src, N, SEED, tmp_path_factory.mktemp("rep") / "scale")


def _expected_draws() -> list[str]:
    """The blocks default_rng(SEED) draws (independent of the module's code)."""
    picks = np.random.default_rng(SEED).integers(0, 2, size=N)
    return [["A", "B"][i] for i in picks]


def test_counts_and_unique_ids(src: Path, rep: Path) -> None:
    s, r = load_instance(src), load_instance(rep)
    draws = Counter(_expected_draws())
    assert len(r.blocks) == N
    assert r.blocks["block_id"].is_unique
    assert r.trips["trip_id"].is_unique
    legs_per = s.legs.groupby("block_id").size()
    trips_per = s.trips.groupby("block_id").size()
    lay_per = s.layovers.groupby("block_id").size()
    assert len(r.legs) == sum(legs_per[b] * n for b, n in draws.items())
    assert len(r.trips) == sum(trips_per[b] * n for b, n in draws.items())
    assert len(r.layovers) == sum(lay_per[b] * n for b, n in draws.items())
    expected_ids = {f"{b}#{k}" for b, n in draws.items() for k in range(n)}
    assert set(r.blocks["block_id"]) == expected_ids
    assert r.rejected.empty


def test_copy_legs_identical_to_source(src: Path, rep: Path) -> None:
    s, r = load_instance(src), load_instance(rep)
    same = [c for c in s.legs.columns if c not in ("block_id", "trip_id")]
    for new_id in r.blocks["block_id"]:
        orig, copy = new_id.split("#")
        a = s.legs[s.legs["block_id"] == orig].reset_index(drop=True)
        b = r.legs[r.legs["block_id"] == new_id].reset_index(drop=True)
        pd.testing.assert_frame_equal(a[same], b[same])
        assert list(b["trip_id"]) == [f"{t}#{copy}" for t in a["trip_id"]]
        la = s.layovers[s.layovers["block_id"] == orig].reset_index(drop=True)
        lb = r.layovers[r.layovers["block_id"] == new_id].reset_index(drop=True)
        keep = ["after_trip_seq", "stop_id", "start_s", "end_s", "duration_s", "deadhead_km"]
        pd.testing.assert_frame_equal(la[keep], lb[keep])
        assert list(lb["terminal_id"]) == [f"{t}#g{copy}" for t in la["terminal_id"]]


def test_terminals_per_copy_group(src: Path, rep: Path) -> None:
    s, r = load_instance(src), load_instance(rep)
    lay = r.layovers.assign(copy=r.layovers["block_id"].str.split("#").str[1])
    # a terminal is used by one copy group only, and copies of one block never share one
    groups = lay.groupby("terminal_id")["copy"].nunique()
    assert (groups == 1).all()
    orig = lay["block_id"].str.split("#").str[0]
    for _, g in lay.assign(orig=orig).groupby("orig"):
        by_copy = g.groupby("copy")["terminal_id"].apply(set)
        sets = list(by_copy)
        for i in range(len(sets)):
            for j in range(i + 1, len(sets)):
                assert not sets[i] & sets[j]
    # terminals table rebuilt: exactly the used (terminal, group) pairs, counts recomputed
    assert set(r.terminals["terminal_id"]) == set(r.layovers["terminal_id"])
    counts = r.layovers.groupby("terminal_id").size()
    got = r.terminals.set_index("terminal_id")["n_layovers"]
    assert (got.loc[counts.index] == counts).all()
    src_names = s.terminals.set_index("terminal_id")["name"]
    for tid, name in r.terminals.set_index("terminal_id")["name"].items():
        assert name == src_names[tid.split("#")[0]]


def test_same_seed_same_output_and_meta(src: Path, rep: Path, tmp_path: Path) -> None:
    again = replicate_instance(src, N, SEED, tmp_path / "scale")
    assert instance_hash(again) == instance_hash(rep)
    other = replicate_instance(src, N, SEED + 1, tmp_path / "other")
    assert load_instance(other).meta["seed"] == SEED + 1
    meta = load_instance(rep).meta
    assert meta["n_blocks"] == N and meta["seed"] == SEED
    assert meta["replicated_from"] == "tiny"
    assert meta["source_sha256"] == instance_hash(src)
    text = (rep / "SOURCE.md").read_text(encoding="utf-8")
    assert "SCALE BENCHMARK" in text and "# tiny" in text
    assert (rep / "energyplus" / "heating_hourly.csv.gz").read_bytes() == b"\x1f\x8bfake"
    assert not (rep / "energyplus" / "energyplus_out").exists()


def test_weather_and_params_copied(src: Path, rep: Path) -> None:
    s, r = load_instance(src), load_instance(rep)
    pd.testing.assert_frame_equal(s.weather, r.weather)
    assert s.params == r.params


def test_sample_copies_numbers_copies_in_draw_order() -> None:
    df = sample_copies(np.array(["A", "B", "C"]), 20, 3)
    seen: Counter[str] = Counter()
    for b, k in zip(df["block_id"], df["copy"], strict=True):
        assert k == seen[b]
        seen[b] += 1


@pytest.mark.parametrize("n", [0, -3, 2.5])
def test_bad_block_count(src: Path, tmp_path: Path, n: object) -> None:
    with pytest.raises(InputError, match="--blocks"):
        replicate_instance(src, n, 1, tmp_path / "x")  # type: ignore[arg-type]


def test_not_an_instance_and_same_folder(src: Path, tmp_path: Path) -> None:
    with pytest.raises(InputError, match="not an instance"):
        replicate_instance(tmp_path, 3, 1, tmp_path / "x")
    before = instance_hash(src)
    with pytest.raises(InputError, match="source instance"):
        replicate_instance(src, 3, 1, src)
    assert instance_hash(src) == before
