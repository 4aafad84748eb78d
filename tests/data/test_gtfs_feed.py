"""Tests for reading GTFS feeds, times and the service calendar."""

from __future__ import annotations

import datetime as dt
import shutil
import zipfile
from pathlib import Path

import pandas as pd
import pytest

from wrbus_opt.data.gtfs import active_service_ids, parse_gtfs_time, parse_gtfs_times, read_feed
from wrbus_opt.errors import InputError

DATA = Path(__file__).resolve().parents[1] / "fixtures" / "gtfs"
THREE = DATA / "three_trip"


def copy_feed(tmp_path: Path, src: Path = THREE) -> Path:
    dst = tmp_path / src.name
    shutil.copytree(src, dst)
    return dst


def test_parse_time_past_midnight() -> None:
    assert parse_gtfs_time("25:10:00") == 25 * 3600 + 10 * 60
    assert parse_gtfs_time("25:10:00") == 90600
    assert parse_gtfs_time("5:01:02") == 5 * 3600 + 62
    assert parse_gtfs_time(" 00:00:00 ") == 0


@pytest.mark.parametrize("bad", ["25:60:00", "12:00", "ab:cd:ef", "", "12:00:00:00", "-1:00:00"])
def test_parse_time_bad_value(bad: str) -> None:
    with pytest.raises(InputError, match="HH:MM:SS"):
        parse_gtfs_time(bad, "stop_times.txt", 4, "arrival_time")


def test_parse_times_vectorised_names_first_bad_row() -> None:
    s = pd.Series(["08:00:00", "24:30:15", "8:61:00", "xx"], index=[0, 1, 2, 3])
    with pytest.raises(InputError) as exc:
        parse_gtfs_times(s, "f.txt", "departure_time")
    assert exc.value.source == "f.txt"
    assert "row 3 (line 4)" in exc.value.where
    assert "departure_time" in exc.value.where
    ok = parse_gtfs_times(s.iloc[:2], "f.txt", "departure_time")
    assert ok.tolist() == [8 * 3600, 24 * 3600 + 30 * 60 + 15]


def test_read_feed_directory_and_zip(tmp_path: Path) -> None:
    feed = read_feed(THREE)
    assert feed.path == THREE
    assert len(feed.trips) == 5 and len(feed.stop_times) == 12
    assert feed.shapes is None
    zpath = tmp_path / "feed.zip"
    with zipfile.ZipFile(zpath, "w") as zf:
        for p in THREE.iterdir():
            zf.write(p, f"inner/{p.name}")
    zfeed = read_feed(zpath)
    pd.testing.assert_frame_equal(zfeed.stop_times, feed.stop_times)
    assert (zfeed.stop_times.dtypes == feed.stop_times.dtypes).all()


def test_read_feed_bom_and_text_ids() -> None:
    feed = read_feed(DATA / "kingston_cut")
    assert feed.trips.columns[0] == "route_id"  # BOM stripped
    # stop ids with leading zeros stay text
    assert "00284" in set(feed.stop_times["stop_id"])


def test_missing_block_id_column(tmp_path: Path) -> None:
    d = copy_feed(tmp_path)
    t = pd.read_csv(d / "trips.txt", dtype=str).drop(columns="block_id")
    t.to_csv(d / "trips.txt", index=False)
    with pytest.raises(InputError) as exc:
        read_feed(d)
    assert exc.value.source.endswith("trips.txt")
    assert "block_id" in exc.value.where
    assert "publishes no block_id" in exc.value.message
    assert "use `wrbus instance build --infer-blocks`" in exc.value.message
    assert "not yet available" not in exc.value.message


def test_missing_required_file(tmp_path: Path) -> None:
    d = copy_feed(tmp_path)
    (d / "stops.txt").unlink()
    with pytest.raises(InputError, match="stops.txt"):
        read_feed(d)
    d2 = copy_feed(tmp_path / "x")
    (d2 / "calendar.txt").unlink()
    (d2 / "calendar_dates.txt").unlink()
    with pytest.raises(InputError, match="calendar"):
        read_feed(d2)


def test_missing_feed_path(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="not found"):
        read_feed(tmp_path / "nope.zip")


@pytest.mark.parametrize(
    ("day", "expected"),
    [
        (dt.date(2026, 3, 18), {"WK"}),  # Wednesday inside calendar
        (dt.date(2026, 3, 20), set()),  # Friday removed by exception_type 2
        (dt.date(2026, 3, 21), {"SPECIAL"}),  # Saturday added by exception_type 1
        (dt.date(2026, 3, 22), set()),  # Sunday
        (dt.date(2026, 4, 1), set()),  # Wednesday after end_date
        (dt.date(2026, 3, 31), {"WK"}),  # end_date inclusive
    ],
)
def test_active_service_ids(day: dt.date, expected: set[str]) -> None:
    assert active_service_ids(read_feed(THREE), day) == frozenset(expected)


def test_calendar_dates_only_feed() -> None:
    feed = read_feed(DATA / "kingston_cut")
    assert feed.calendar is None
    assert active_service_ids(feed, dt.date(2026, 3, 18)) == {"1743"}
    assert active_service_ids(feed, dt.date(2026, 3, 21)) == frozenset()


def test_bad_calendar_date(tmp_path: Path) -> None:
    d = copy_feed(tmp_path)
    (d / "calendar_dates.txt").write_text("service_id,date,exception_type\nWK,2026-03-20,2\n")
    with pytest.raises(InputError, match="YYYYMMDD"):
        active_service_ids(read_feed(d), dt.date(2026, 3, 18))
