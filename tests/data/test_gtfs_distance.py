"""Tests for the three leg-distance methods and shape_dist_traveled unit detection."""

from __future__ import annotations

import datetime as dt
import math
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from wrbus_opt.data.gtfs import build_block_tables, haversine_km, project_monotone, read_feed

DATA = Path(__file__).resolve().parents[1] / "fixtures" / "gtfs"
THREE = DATA / "three_trip"
WED = dt.date(2026, 3, 18)
R_KM = 6371.0088
STEP_KM = R_KM * math.radians(0.009)
C2_B_KM = R_KM * math.radians(43.01817986 - 43.009)
TOL_KM = 1e-9

# stop_times of the three_trip fixture with shape_dist_traveled in metres (road ~1.1 x chain)
SDT_M = {
    ("T1", "A"): 0,
    ("T1", "B"): 1100,
    ("T1", "C"): 2200,
    ("T2", "C2"): 0,
    ("T2", "B"): 1110,
    ("T2", "A"): 2210,
    ("T3", "D"): 500,
    ("T3", "E"): 1600,
    ("S1", "A"): 0,
    ("S1", "B"): 1100,
    ("S2", "B"): 0,
    ("S2", "A"): 1100,
}
EXPECTED_KM = [1.1, 1.1, 1.11, 1.10, 1.1]  # revenue legs in block order


def _feed_with_sdt(tmp_path: Path, factor: float, decimals: int = 9) -> Path:
    d = tmp_path / f"sdt_{factor}"
    shutil.copytree(THREE, d)
    st = pd.read_csv(d / "stop_times.txt", dtype=str)
    st["shape_dist_traveled"] = [
        round(SDT_M[(t, s)] * factor, decimals)
        for t, s in zip(st["trip_id"], st["stop_id"], strict=True)
    ]
    st.to_csv(d / "stop_times.txt", index=False)
    return d


@pytest.mark.parametrize(
    ("unit", "factor"), [("m", 1.0), ("km", 1e-3), ("mi", 1 / 1609.344), ("ft", 1 / 0.3048)]
)
def test_shape_dist_traveled_unit_detected(tmp_path: Path, unit: str, factor: float) -> None:
    bt = build_block_tables(read_feed(_feed_with_sdt(tmp_path, factor)), WED)
    assert bt.unit_report.shape_dist_unit == unit
    assert unit in bt.unit_report.message
    rev = bt.legs[bt.legs["kind"] == "revenue"]
    np.testing.assert_allclose(rev["distance_km"], EXPECTED_KM, rtol=1e-6)
    assert (rev["distance_method"] == "shape_dist_traveled").all()
    assert bt.unit_report.trips_per_method["shape_dist_traveled"] == 3


def test_non_monotone_shape_dist_falls_back(tmp_path: Path) -> None:
    d = _feed_with_sdt(tmp_path, 1.0)
    st = pd.read_csv(d / "stop_times.txt", dtype=str)
    st.loc[(st["trip_id"] == "T2") & (st["stop_id"] == "A"), "shape_dist_traveled"] = "900"
    st.to_csv(d / "stop_times.txt", index=False)
    bt = build_block_tables(read_feed(d), WED)
    rev = bt.legs[bt.legs["kind"] == "revenue"].set_index("trip_id")
    assert (rev.loc["T2", "distance_method"] == "haversine").all()
    np.testing.assert_allclose(rev.loc["T2", "distance_km"], [C2_B_KM, STEP_KM], atol=TOL_KM)
    assert (rev.loc[["T1", "T3"], "distance_method"] == "shape_dist_traveled").all()
    assert bt.unit_report.trips_per_method == {
        "shape_dist_traveled": 2,
        "shape_projection": 0,
        "haversine": 1,
    }


def test_unrecognised_unit_not_used(tmp_path: Path) -> None:
    bt = build_block_tables(read_feed(_feed_with_sdt(tmp_path, 1e-5)), WED)  # 10 m per unit
    assert bt.unit_report.shape_dist_unit == "unrecognised"
    assert (bt.legs[bt.legs["kind"] == "revenue"]["distance_method"] == "haversine").all()


def _feed_with_shapes(tmp_path: Path, b_offset_deg: float) -> Path:
    """Straight north-south shapes 0.0003 deg west of the stops; B moved east by offset."""
    d = tmp_path / f"shapes_{b_offset_deg}"
    shutil.copytree(THREE, d)
    stops = pd.read_csv(d / "stops.txt", dtype=str, keep_default_na=False)
    stops.loc[stops["stop_id"] == "B", "stop_lon"] = f"{-79.0 + b_offset_deg:.6f}"
    stops.to_csv(d / "stops.txt", index=False)
    trips = pd.read_csv(d / "trips.txt", dtype=str, keep_default_na=False)
    trips["shape_id"] = trips["trip_id"].map({"T1": "SN", "T2": "NS"}).fillna("")
    trips.to_csv(d / "trips.txt", index=False)
    lats = np.linspace(42.99, 43.03, 9)
    rows = ["shape_id,shape_pt_lat,shape_pt_lon,shape_pt_sequence"]
    for sid, seq in (("SN", lats), ("NS", lats[::-1])):
        rows += [f"{sid},{lat:.6f},-79.0003,{k + 1}" for k, lat in enumerate(seq)]
    (d / "shapes.txt").write_text("\n".join(rows) + "\n")
    return d


def test_shape_projection_straight_line(tmp_path: Path) -> None:
    bt = build_block_tables(read_feed(_feed_with_shapes(tmp_path, 0.0005)), WED)
    rev = bt.legs[bt.legs["kind"] == "revenue"]
    # along a meridian the projected distance is R * dlat, whatever the east offset
    np.testing.assert_allclose(
        rev["distance_km"], [STEP_KM, STEP_KM, C2_B_KM, STEP_KM, STEP_KM], atol=1e-9
    )
    assert rev["distance_method"].tolist() == ["shape_projection"] * 4 + ["haversine"]
    # the stop chain of T1 is longer than the projection because B sits 0.0005 deg east
    b_off_km = R_KM * math.cos(math.radians(43.009)) * math.radians(0.0005)
    assert bt.trips["distance_km"].iloc[0] < 2 * math.hypot(STEP_KM, b_off_km) - 1e-4
    assert bt.unit_report.trips_per_method == {
        "shape_dist_traveled": 0,
        "shape_projection": 2,
        "haversine": 1,
    }


def test_shape_projection_too_far_falls_back(tmp_path: Path) -> None:
    bt = build_block_tables(read_feed(_feed_with_shapes(tmp_path, 0.01)), WED)  # B ~800 m off
    rev = bt.legs[bt.legs["kind"] == "revenue"].set_index("trip_id")
    assert (rev.loc["T1", "distance_method"] == "haversine").all()
    expected = haversine_km(43.0, -79.0, 43.009, -79.0 + 0.01)
    assert rev.loc["T1", "distance_km"].iloc[0] == pytest.approx(float(expected), abs=1e-12)


def test_project_monotone_out_and_back() -> None:
    # shape north 0.02 deg and back; stops: south end, north end, south end again
    shape_lat = np.array([43.00, 43.01, 43.02, 43.01, 43.00])
    shape_lon = np.full(5, -79.0)
    stop_lat = np.array([43.00, 43.02, 43.005, 43.00])
    stop_lon = np.array([-79.0001, -79.0001, -79.0001, -79.0001])
    along, max_off = project_monotone(shape_lat, shape_lon, stop_lat, stop_lon)
    deg = R_KM * math.radians(1.0)
    np.testing.assert_allclose(along, [0.0, 0.02 * deg, 0.035 * deg, 0.04 * deg], atol=1e-9)
    expected_off_m = 1000 * R_KM * math.cos(math.radians(43.01)) * math.radians(0.0001)
    assert max_off == pytest.approx(expected_off_m, rel=1e-3)


def test_haversine_hand_values() -> None:
    assert float(haversine_km(0.0, 0.0, 0.0, 1.0)) == pytest.approx(R_KM * math.pi / 180)
    # Toronto -> Montreal, against the spherical law of cosines
    p1, l1, p2, l2 = map(math.radians, (43.6532, -79.3832, 45.5019, -73.5674))
    cos_c = math.sin(p1) * math.sin(p2) + math.cos(p1) * math.cos(p2) * math.cos(l2 - l1)
    expected = R_KM * math.acos(cos_c)
    got = float(haversine_km(43.6532, -79.3832, 45.5019, -73.5674))
    assert got == pytest.approx(expected, rel=1e-9)
    assert 500 < got < 510
