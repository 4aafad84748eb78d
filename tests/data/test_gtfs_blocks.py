"""Tests for block, trip, leg, layover and rejected tables (hand-made three-trip block)."""

from __future__ import annotations

import datetime as dt
import math
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from wrbus_opt.data.gtfs import (
    DEADHEAD_DETOUR_FACTOR,
    DEADHEAD_SPEED_KMH,
    build_block_tables,
    read_feed,
)
from wrbus_opt.data.gtfs_blocks import (
    BLOCK_COLUMNS,
    LAYOVER_COLUMNS,
    LEG_COLUMNS,
    REJECTED_COLUMNS,
    TERMINAL_COLUMNS,
    TRIP_COLUMNS,
)
from wrbus_opt.errors import InputError

DATA = Path(__file__).resolve().parents[1] / "fixtures" / "gtfs"
THREE = DATA / "three_trip"
WED = dt.date(2026, 3, 18)
R_KM = 6371.0088
STEP_KM = R_KM * math.radians(0.009)  # stops 0.009 deg apart on one meridian
C2_B_KM = R_KM * math.radians(43.01817986 - 43.009)
TOL_KM = 1e-9


def hms(h: int, m: int, s: int = 0) -> int:
    return h * 3600 + m * 60 + s


@pytest.fixture(scope="module")
def tables():
    return build_block_tables(read_feed(THREE), WED)


def test_columns_exact(tables) -> None:
    assert tuple(tables.blocks.columns) == BLOCK_COLUMNS
    assert tuple(tables.trips.columns) == TRIP_COLUMNS
    assert tuple(tables.legs.columns) == LEG_COLUMNS
    assert tuple(tables.layovers.columns) == LAYOVER_COLUMNS
    assert tuple(tables.terminals.columns) == TERMINAL_COLUMNS
    assert tuple(tables.rejected.columns) == REJECTED_COLUMNS


def test_trips_in_time_order_past_midnight(tables) -> None:
    t = tables.trips
    assert t["trip_id"].tolist() == ["T1", "T2", "T3"]  # trips.txt lists T3 first
    assert t["trip_seq"].tolist() == [0, 1, 2]
    assert t["start_s"].tolist() == [hms(23, 0), hms(23, 22), hms(24, 0)]
    assert t["end_s"].tolist() == [hms(23, 10), hms(23, 40), hms(24, 15, 30)]
    assert t["first_stop_id"].tolist() == ["A", "C2", "D"]
    assert t["last_stop_id"].tolist() == ["C", "A", "E"]
    assert t["n_legs"].tolist() == [2, 2, 1]
    np.testing.assert_allclose(
        t["distance_km"], [2 * STEP_KM, C2_B_KM + STEP_KM, STEP_KM], atol=TOL_KM
    )


def test_legs_by_hand(tables) -> None:
    legs = tables.legs
    dh_km = DEADHEAD_DETOUR_FACTOR * STEP_KM  # A -> D, one step south of A
    dh_s = round(dh_km / DEADHEAD_SPEED_KMH * 3600)
    assert legs["leg_seq"].tolist() == [0, 1, 2, 3, 4, 5]
    assert legs["kind"].tolist() == ["revenue"] * 4 + ["deadhead", "revenue"]
    assert legs["trip_id"].tolist() == ["T1", "T1", "T2", "T2", "", "T3"]
    assert legs["trip_seq"].tolist() == [0, 0, 1, 1, 1, 2]
    assert legs["from_stop_id"].tolist() == ["A", "B", "C2", "B", "A", "D"]
    assert legs["to_stop_id"].tolist() == ["B", "C", "B", "A", "D", "E"]
    assert legs["depart_s"].tolist() == [
        hms(23, 0),
        hms(23, 5, 30),
        hms(23, 22),
        hms(23, 30),
        hms(23, 40),
        hms(24, 0),
    ]
    assert legs["arrive_s"].tolist() == [
        hms(23, 5),
        hms(23, 10),
        hms(23, 30),
        hms(23, 40),
        hms(23, 40) + dh_s,
        hms(24, 15, 30),
    ]
    assert (legs["duration_s"] == legs["arrive_s"] - legs["depart_s"]).all()
    # dwell at B on T1 is 30 s; 0 at trips' last stops (A's 23:41 departure is ignored)
    assert legs["dwell_s"].tolist() == [30, 0, 0, 0, 0, 0]
    np.testing.assert_allclose(
        legs["distance_km"], [STEP_KM, STEP_KM, C2_B_KM, STEP_KM, dh_km, STEP_KM], atol=TOL_KM
    )
    assert legs["distance_method"].tolist() == ["haversine"] * 4 + [
        "deadhead_estimate",
        "haversine",
    ]
    assert tables.legs_per_method == {"haversine": 5, "deadhead_estimate": 1}


def test_layovers_by_hand(tables) -> None:
    lay = tables.layovers
    dh_km = DEADHEAD_DETOUR_FACTOR * STEP_KM
    dh_s = round(dh_km / DEADHEAD_SPEED_KMH * 3600)
    assert lay["after_trip_seq"].tolist() == [0, 1]
    assert lay["stop_id"].tolist() == ["C2", "D"]
    # C -> C2 is 20 m: same terminal, no deadhead, the whole gap is layover
    assert lay["deadhead"].tolist() == [False, True]
    assert lay["start_s"].tolist() == [hms(23, 10), hms(23, 40) + dh_s]
    assert lay["end_s"].tolist() == [hms(23, 22), hms(24, 0)]
    assert lay["duration_s"].tolist() == [12 * 60, 20 * 60 - dh_s]
    np.testing.assert_allclose(lay["deadhead_km"], [0.0, dh_km], atol=TOL_KM)
    assert lay["terminal_id"].tolist() == ["T002", "T003"]  # T001 = {A}: no layover there


def test_terminals_merge_20m(tables) -> None:
    term = tables.terminals.set_index("terminal_id")
    assert term.index.tolist() == ["T002", "T003"]
    assert term.loc["T002", "stop_ids"] == "C;C2"
    assert term.loc["T002", "name"] == "Charlie Terminal Bay 2"
    assert term.loc["T002", "lat"] == pytest.approx((43.018 + 43.01817986) / 2, abs=1e-12)
    assert term.loc["T003", "stop_ids"] == "D"
    assert term["n_layovers"].tolist() == [1, 1]


def test_small_radius_splits_terminal_and_adds_deadhead() -> None:
    bt = build_block_tables(read_feed(THREE), WED, terminal_radius_m=10.0)
    lay = bt.layovers
    assert lay["deadhead"].tolist() == [True, True]
    c_c2_km = R_KM * math.radians(43.01817986 - 43.018)
    assert c_c2_km * 1000 == pytest.approx(20.0, abs=0.01)
    assert lay["deadhead_km"].iloc[0] == pytest.approx(DEADHEAD_DETOUR_FACTOR * c_c2_km)
    dh_s = round(DEADHEAD_DETOUR_FACTOR * c_c2_km / DEADHEAD_SPEED_KMH * 3600)
    assert lay["duration_s"].iloc[0] == 12 * 60 - dh_s
    assert len(bt.legs) == 7


def test_block_totals_and_time_balance(tables) -> None:
    b = tables.blocks.iloc[0]
    assert b["block_id"] == "BLK1"
    assert b["n_trips"] == 3 and b["n_legs"] == 6
    assert b["start_s"] == hms(23, 0) and b["end_s"] == hms(24, 15, 30)
    assert b["service_hours"] == pytest.approx((hms(24, 15, 30) - hms(23, 0)) / 3600)
    assert b["distance_km"] == pytest.approx(tables.legs["distance_km"].sum())
    # running + dwell + layover time fills the block exactly
    total = (
        tables.legs["duration_s"].sum()
        + tables.legs["dwell_s"].sum()
        + tables.layovers["duration_s"].sum()
    )
    assert total == b["end_s"] - b["start_s"]
    assert tables.rejected.empty


def test_special_service_day() -> None:
    bt = build_block_tables(read_feed(THREE), dt.date(2026, 3, 21))
    assert bt.blocks["block_id"].tolist() == ["BLK9"]
    assert bt.layovers["duration_s"].tolist() == [600]
    assert bt.layovers["deadhead"].tolist() == [False]


def test_no_active_service() -> None:
    with pytest.raises(InputError, match="no trips of an active service"):
        build_block_tables(read_feed(THREE), dt.date(2026, 3, 22))


def _broken_feed(tmp_path: Path) -> Path:
    d = tmp_path / "broken"
    shutil.copytree(THREE, d)
    extra_trips = [
        ("SINGLE", "X1"),
        ("OVER", "O1"),
        ("OVER", "O2"),
        ("ONESTOP", "P1"),
        ("ONESTOP", "P2"),
        ("NOST", "N1"),
        ("NOST", "N2"),
        ("BACK", "K1"),
        ("BACK", "K2"),
        ("", "U1"),
        ("", "U2"),
    ]
    with open(d / "trips.txt", "a") as f:
        for block, trip in extra_trips:
            f.write(f"R9,WK,{trip},{block},\n")
    st = [
        "X1,08:00:00,08:00:00,A,1",
        "X1,08:10:00,08:10:00,B,2",
        "O1,08:00:00,08:00:00,A,1",
        "O1,08:30:00,08:30:00,B,2",
        "O2,08:20:00,08:20:00,B,1",
        "O2,08:40:00,08:40:00,A,2",
        "P1,08:00:00,08:00:00,A,1",
        "P2,09:00:00,09:00:00,A,1",
        "P2,09:10:00,09:10:00,B,2",
        "N1,08:00:00,08:00:00,A,1",
        "N1,08:10:00,08:10:00,B,2",
        "K1,08:00:00,08:00:00,A,1",
        "K1,07:50:00,07:50:00,B,2",
        "K2,09:00:00,09:00:00,B,1",
        "K2,09:10:00,09:10:00,A,2",
        "U1,08:00:00,08:00:00,A,1",
        "U1,08:10:00,08:10:00,B,2",
        "U2,09:00:00,09:00:00,B,1",
        "U2,09:10:00,09:10:00,A,2",
    ]
    with open(d / "stop_times.txt", "a") as f:
        f.write("\n".join(st) + "\n")
    return d


def test_rejected_blocks_with_reasons(tmp_path: Path) -> None:
    bt = build_block_tables(read_feed(_broken_feed(tmp_path)), WED)
    rej = dict(zip(bt.rejected["block_id"], bt.rejected["reason"], strict=True))
    assert set(rej) == {"", "OVER", "ONESTOP", "NOST", "BACK"}  # SINGLE (one trip) is built
    assert rej[""] == "2 active trips have no block_id"
    assert "overlapping" in rej["OVER"] and "O2" in rej["OVER"]
    assert "fewer than 2 stops" in rej["ONESTOP"] and "P1" in rej["ONESTOP"]
    assert "no stop_times" in rej["NOST"] and "N2" in rej["NOST"]
    assert "decrease" in rej["BACK"] and "K1" in rej["BACK"]
    kinds = dict(zip(bt.rejected["block_id"], bt.rejected["kind"], strict=True))
    assert kinds == {
        "": "no block_id",
        "OVER": "overlapping trips",
        "ONESTOP": "trip with fewer than 2 stops",
        "NOST": "trip without stop_times",
        "BACK": "stop times decrease or stop_sequence repeats",
    }
    assert (bt.n_active_trips, bt.n_trips_without_block, bt.n_usable_blocks) == (14, 2, 2)
    assert bt.blocks["block_id"].tolist() == ["BLK1", "SINGLE"]
    assert set(bt.legs["trip_id"]) == {"T1", "T2", "T3", "X1", ""}


def test_bad_time_error(tmp_path: Path) -> None:
    d = tmp_path / "badtime"
    shutil.copytree(THREE, d)
    text = (d / "stop_times.txt").read_text().replace("23:05:00,23:05:30", "23:05:00,23:65:30")
    (d / "stop_times.txt").write_text(text)
    with pytest.raises(InputError) as exc:
        build_block_tables(read_feed(d), WED)
    assert exc.value.source.endswith("stop_times.txt")
    assert exc.value.where == "row 2 (line 3), column 'departure_time'"
    assert "23:65:30" in exc.value.message


def _many_blocks_feed(tmp_path: Path, n: int) -> Path:
    d = tmp_path / "many"
    shutil.copytree(THREE, d)
    with open(d / "trips.txt", "a") as f, open(d / "stop_times.txt", "a") as g:
        for k in range(n):
            for j, (a, b) in enumerate((("A", "B"), ("B", "A"))):
                f.write(f"R1,WK,M{k}_{j},M{k:02d},\n")
                g.write(f"M{k}_{j},0{6 + j}:00:00,0{6 + j}:00:00,{a},1\n")
                g.write(f"M{k}_{j},0{6 + j}:30:00,0{6 + j}:30:00,{b},2\n")
    return d


def test_sampling(tmp_path: Path) -> None:
    feed = read_feed(_many_blocks_feed(tmp_path, 12))
    usable = sorted(["BLK1"] + [f"M{k:02d}" for k in range(12)])
    rng = np.random.default_rng(7)
    expected = sorted(usable[i] for i in rng.choice(len(usable), size=5, replace=False))
    bt = build_block_tables(feed, WED, n_blocks=5, seed=7)
    assert bt.blocks["block_id"].tolist() == expected
    assert set(bt.legs["block_id"]) == set(expected)
    again = build_block_tables(feed, WED, n_blocks=5, seed=7)
    assert again.blocks["block_id"].tolist() == expected
    assert len(build_block_tables(feed, WED).blocks) == 13
    with pytest.raises(InputError, match="--blocks"):
        build_block_tables(feed, WED, n_blocks=14, seed=1)


def test_kingston_cut_against_raw_file() -> None:
    d = DATA / "kingston_cut"
    bt = build_block_tables(read_feed(d), WED)
    st = pd.read_csv(d / "stop_times.txt", dtype={"trip_id": str}, encoding="utf-8-sig")
    st = st.sort_values(["trip_id", "stop_sequence"])
    span_km = st.groupby("trip_id")["shape_dist_traveled"].agg(lambda x: x.iloc[-1] - x.iloc[0])
    got = bt.trips.set_index("trip_id")["distance_km"]
    np.testing.assert_allclose(got.sort_index(), span_km.sort_index() / 1000.0, rtol=1e-12)
    assert bt.unit_report.shape_dist_unit == "m"
    assert len(bt.legs[bt.legs["kind"] == "revenue"]) == len(st) - st["trip_id"].nunique()
    assert bt.blocks["n_trips"].tolist() == [3]


def test_one_trip_blocks_are_built(tmp_path: Path) -> None:
    # the SPECIAL day: S1 (A->B, 08:00-08:10) and S2 (B->A, 08:20-08:30), each its own block
    d = tmp_path / "trippers"
    shutil.copytree(THREE, d)
    trips = (d / "trips.txt").read_text().replace("R1,SPECIAL,S2,BLK9,", "R1,SPECIAL,S2,BLK8,")
    (d / "trips.txt").write_text(trips)
    bt = build_block_tables(read_feed(d), dt.date(2026, 3, 21))
    assert bt.rejected.empty and bt.n_usable_blocks == 2
    assert bt.layovers.empty and tuple(bt.layovers.columns) == LAYOVER_COLUMNS
    assert bt.terminals.empty and tuple(bt.terminals.columns) == TERMINAL_COLUMNS
    blocks = bt.blocks.set_index("block_id")
    assert blocks["n_trips"].to_dict() == {"BLK8": 1, "BLK9": 1}
    assert blocks["n_legs"].to_dict() == {"BLK8": 1, "BLK9": 1}
    assert blocks.loc["BLK9", ["start_s", "end_s"]].tolist() == [8 * 3600, 8 * 3600 + 600]
    assert blocks.loc["BLK8", ["start_s", "end_s"]].tolist() == [8 * 3600 + 1200, 8 * 3600 + 1800]
    # A and B are 0.009 deg of latitude apart on one meridian (stops.txt): R * 0.009 deg
    km = 6371.0088 * math.radians(0.009)
    np.testing.assert_allclose(blocks["distance_km"], km, rtol=1e-9)
    legs = bt.legs.set_index("block_id")
    assert legs.loc["BLK9", ["trip_id", "from_stop_id", "to_stop_id"]].tolist() == ["S1", "A", "B"]
    assert (bt.legs["kind"] == "revenue").all()


def test_all_blocks_rejected_gives_empty_tables(tmp_path: Path) -> None:
    d = tmp_path / "allbad"
    shutil.copytree(THREE, d)
    st = (d / "stop_times.txt").read_text().replace("S2,08:20:00,08:20:00", "S2,08:05:00,08:05:00")
    (d / "stop_times.txt").write_text(st)  # S2 now starts before S1 ends
    bt = build_block_tables(read_feed(d), dt.date(2026, 3, 21))
    assert bt.rejected["block_id"].tolist() == ["BLK9"]
    assert bt.rejected["kind"].tolist() == ["overlapping trips"]
    for name, cols in (
        ("blocks", BLOCK_COLUMNS),
        ("trips", TRIP_COLUMNS),
        ("legs", LEG_COLUMNS),
        ("layovers", LAYOVER_COLUMNS),
        ("terminals", TERMINAL_COLUMNS),
    ):
        df = getattr(bt, name)
        assert df.empty and tuple(df.columns) == cols, name
