"""Malformed GTFS and weather input through ``wrbus instance build`` (issue 22): every bad file,
table, column and value is one ``wrbus: error:`` line naming the file and the row or field,
exit status 2, no traceback (:func:`cli_errors.assert_one_line_error`).

The base feed is ``tests/fixtures/gtfs/three_trip`` copied into tmp_path with a ``routes.txt`` and a
``shapes.txt`` (trip T1 on shape SH1) added, so that every table the builder reads is present;
:func:`test_base_feed_and_weather_build` shows it builds, so each failure below is the edit's.
Weather cases edit copies of the real cut fixtures of ``tests/fixtures/weather``. Nothing under
tests/fixtures is written.
"""

from __future__ import annotations

import gzip
import shutil
import zipfile
from collections.abc import Callable
from pathlib import Path

import pandas as pd
import pytest
from cli_errors import assert_one_line_error

from wrbus_opt import cli

DATA = Path(__file__).resolve().parents[1] / "fixtures"
THREE = DATA / "gtfs" / "three_trip"
WEATHER_DIR = DATA / "weather"
ECCC = WEATHER_DIR / "eccc_legacy_2017-01_cut.csv"
DAY = "2026-03-17"  # a Tuesday: service WK runs, block BLK1 (T1, T2, T3)

ROUTES = "route_id,route_short_name,route_type\nR1,1,3\nR2,2,3\n"
SHAPES = (
    "shape_id,shape_pt_lat,shape_pt_lon,shape_pt_sequence\n"
    "SH1,43.000,-79.000,1\nSH1,43.009,-79.000,2\nSH1,43.018,-79.000,3\n"
)


def base_feed(tmp_path: Path) -> Path:
    """three_trip with routes.txt and shapes.txt (T1 on SH1), in tmp_path."""
    feed = tmp_path / "feed"
    shutil.copytree(THREE, feed)
    (feed / "routes.txt").write_text(ROUTES, encoding="utf-8")
    (feed / "shapes.txt").write_text(SHAPES, encoding="utf-8")
    trips = feed / "trips.txt"
    trips.write_text(trips.read_text(encoding="utf-8").replace("R1,WK,T1,BLK1,", "R1,WK,T1,BLK1,SH1"),
                     encoding="utf-8")  # fmt: skip
    return feed


def build_argv(tmp_path: Path, feed: Path, *weather: Path, extra: tuple = ()) -> list:
    argv: list = ["instance", "build", "--gtfs", feed, "--service-date", DAY,
                  "--out", tmp_path / "inst", *extra]  # fmt: skip
    for w in weather or (ECCC,):
        argv += ["--weather", w]
    return argv


def replace_once(path: Path, old: str, new: str) -> None:
    """Replace the first ``old`` in ``path`` (which must hold it) by ``new``."""
    text = path.read_text(encoding="utf-8-sig")
    assert old in text, (path.name, old)
    path.write_text(text.replace(old, new, 1), encoding="utf-8")


def test_base_feed_and_weather_build(tmp_path, capsys):
    argv = build_argv(tmp_path, base_feed(tmp_path), extra=("--epw-template",
                      WEATHER_DIR / "epw_toronto_cwec_cut.epw"))  # fmt: skip
    assert cli.main([str(a) for a in argv]) == 0, capsys.readouterr().err
    legs = pd.read_parquet(tmp_path / "inst" / "legs.parquet")
    # shapes.txt is read: T1 runs on SH1 and its distances are projected onto it
    assert set(legs.loc[legs["trip_id"] == "T1", "distance_method"]) == {"shape_projection"}


# --- the feed itself ------------------------------------------------------------------------


def _zip(tmp_path: Path, members: dict[str, bytes]) -> Path:
    path = tmp_path / "feed.zip"
    with zipfile.ZipFile(path, "w") as zf:
        for name, raw in members.items():
            zf.writestr(name, raw)
    return path


def _feed_members(tmp_path: Path, drop: str = "") -> dict[str, bytes]:
    feed = base_feed(tmp_path)
    return {p.name: p.read_bytes() for p in sorted(feed.iterdir()) if p.name != drop}


def _not_a_zip(tmp_path: Path) -> tuple[Path, tuple[str, ...]]:
    path = tmp_path / "feed.zip"
    path.write_text("route_id,trip_id\n", encoding="utf-8")
    return path, ("feed.zip", "neither a GTFS directory nor a zip file")


def _empty_file(tmp_path: Path) -> tuple[Path, tuple[str, ...]]:
    path = tmp_path / "feed.zip"
    path.write_bytes(b"")
    return path, ("feed.zip", "neither a GTFS directory nor a zip file")


def _empty_zip(tmp_path: Path) -> tuple[Path, tuple[str, ...]]:
    return _zip(tmp_path, {}), ("feed.zip!trips.txt", "required GTFS file is missing")


def _zip_without(name: str) -> Callable[[Path], tuple[Path, tuple[str, ...]]]:
    def make(tmp_path: Path) -> tuple[Path, tuple[str, ...]]:
        path = _zip(tmp_path, _feed_members(tmp_path, drop=name))
        return path, (f"feed.zip!{name}", "required GTFS file is missing")

    return make


def _zip_without_calendars(tmp_path: Path) -> tuple[Path, tuple[str, ...]]:
    members = _feed_members(tmp_path)
    del members["calendar.txt"], members["calendar_dates.txt"]
    return _zip(tmp_path, members), ("calendar.txt", "neither calendar.txt nor calendar_dates.txt")


def _zip_corrupt_member(tmp_path: Path) -> tuple[Path, tuple[str, ...]]:
    path = _zip(tmp_path, _feed_members(tmp_path))
    raw = bytearray(path.read_bytes())
    at = raw.find(b"T1,23:05:00")  # inside stop_times.txt (stored, not compressed)
    raw[at : at + 2] = b"X9"  # the member's CRC no longer matches
    path.write_bytes(bytes(raw))
    return path, ("feed.zip!stop_times.txt", "cannot be read from the zip", "CRC")


def _dir_without_stop_times(tmp_path: Path) -> tuple[Path, tuple[str, ...]]:
    feed = base_feed(tmp_path)
    (feed / "stop_times.txt").unlink()
    return feed, ("stop_times.txt", "required GTFS file is missing")


@pytest.mark.parametrize(
    "make",
    [_not_a_zip, _empty_file, _empty_zip, _zip_without("stops.txt"), _zip_without("trips.txt"),
     _zip_without("stop_times.txt"), _zip_without_calendars, _zip_corrupt_member,
     _dir_without_stop_times],
    ids=["not-a-zip", "empty-file", "empty-zip", "zip-no-stops", "zip-no-trips",
         "zip-no-stop_times", "zip-no-calendar", "zip-corrupt-member", "dir-no-stop_times"],
)  # fmt: skip
def test_bad_feed_file(tmp_path, capsys, make):
    feed, names = make(tmp_path)
    assert_one_line_error(build_argv(tmp_path, feed), capsys, *names)
    assert not (tmp_path / "inst").exists()


# --- each table: a missing column, a bad value --------------------------------------------

#: (file, text in it, replacement, what the error line must name)
TABLE_CASES = [
    ("stops.txt", "stop_lat", "latitude", ("stops.txt", "stop_lat", "missing")),
    ("stops.txt", "B,Bravo St,43.009", "B,Bravo St,north", ("stops.txt", "line 3", "stop_lat")),
    ("stops.txt", "43.000,-79.000,", "43.000,west,", ("stops.txt", "line 2", "stop_lon")),
    ("trips.txt", "route_id,", "route,", ("trips.txt", "route_id", "missing")),
    ("trips.txt", "R1,WK,T2,", "R1,WK,T1,", ("trips.txt", "trip_id", "'T1' appears twice")),
    ("trips.txt", "R1,WK,T2,BLK1,", '"R1,WK,T2,BLK1,', ("trips.txt",)),
    ("stop_times.txt", "stop_sequence", "seq", ("stop_times.txt", "stop_sequence", "missing")),
    ("stop_times.txt", "T1,23:05:00,23:05:30", "T1,23:05:00,11pm",
     ("stop_times.txt", "line 3", "departure_time", "'11pm'")),
    ("stop_times.txt", "T1,23:10:00", "T1,23:61:00", ("stop_times.txt", "line 4", "arrival_time")),
    ("stop_times.txt", "B,2", "B,two", ("stop_times.txt", "line 3", "stop_sequence", "'two'")),
    ("stop_times.txt", "T2,", "T\x002,", ("stop_times.txt", "line 5", "trip_id", "NUL")),
    ("stop_times.txt", "23:30:00,B", "23:30:00,\x07B", ("stop_times.txt", "line 6", "stop_id")),
    ("routes.txt", "route_id", "id", ("routes.txt", "route_id", "missing")),
    ("calendar.txt", "monday", "mon", ("calendar.txt", "monday", "missing")),
    ("calendar.txt", "WK,1,1,", "WK,1,yes,", ("calendar.txt", "line 2", "tuesday", "'yes'")),
    ("calendar.txt", "20260301", "2026-03-01", ("calendar.txt", "line 2", "start_date")),
    ("calendar_dates.txt", "exception_type", "kind",
     ("calendar_dates.txt", "exception_type", "missing")),
    ("calendar_dates.txt", "20260320", "Mar 20", ("calendar_dates.txt", "line 2", "'date'")),
    ("calendar_dates.txt", "20260320,2", "20260317,3",
     ("calendar_dates.txt", "line 2", "exception_type", "'3'")),
    ("shapes.txt", "shape_pt_lat", "lat", ("shapes.txt", "shape_pt_lat", "missing")),
    ("shapes.txt", "SH1,43.009", "SH1,43.0o9", ("shapes.txt", "line 3", "shape_pt_lat", "43.0o9")),
    ("shapes.txt", "-79.000,3", "-79.000,third",
     ("shapes.txt", "line 4", "shape_pt_sequence", "third")),
]  # fmt: skip


@pytest.mark.parametrize(("file", "old", "new", "names"), TABLE_CASES,
                         ids=[f"{c[0]}:{c[2]!r}" for c in TABLE_CASES])  # fmt: skip
def test_bad_table(tmp_path, capsys, file, old, new, names):
    feed = base_feed(tmp_path)
    replace_once(feed / file, old, new)
    assert_one_line_error(build_argv(tmp_path, feed), capsys, *names)
    assert not (tmp_path / "inst").exists()


def test_nul_in_real_trip_id_is_an_error_not_a_shorter_trip(tmp_path, capsys):
    # kingston_cut (real, UTF-8 BOM): a NUL inside the trip_id of the 5th stop of trip
    # 2182211:563353:568927 would make that row an orphan and the trip one stop short
    feed = tmp_path / "kc"
    shutil.copytree(DATA / "gtfs" / "kingston_cut", feed)
    st = feed / "stop_times.txt"
    lines = st.read_bytes().split(b"\n")
    assert lines[5].startswith(b"2182211:563353:568927,")
    lines[5] = b"2182211:563353\x00:568927" + lines[5][len(b"2182211:563353:568927"):]
    st.write_bytes(b"\n".join(lines))
    argv = ["instance", "build", "--gtfs", feed, "--weather", ECCC, "--service-date",
            "2026-03-17", "--out", tmp_path / "inst"]  # fmt: skip
    assert_one_line_error(argv, capsys, "stop_times.txt", "line 6", "column 'trip_id'", "NUL")
    assert not (tmp_path / "inst").exists()


def test_bad_shape_dist_traveled(tmp_path, capsys):
    feed = base_feed(tmp_path)
    st = feed / "stop_times.txt"
    lines = st.read_text(encoding="utf-8").splitlines()
    values = ["shape_dist_traveled", "0", "1.0", "2.0", "0", "1.0", "2.0", "0", "1.7", "0", "1.0",
              "0", "1.0"]  # fmt: skip
    values[2] = "1.0km"
    st.write_text("\n".join(f"{ln},{v}" for ln, v in zip(lines, values, strict=True)) + "\n",
                  encoding="utf-8")  # fmt: skip
    assert_one_line_error(build_argv(tmp_path, feed), capsys,
                          "stop_times.txt", "line 3", "shape_dist_traveled", "'1.0km'")  # fmt: skip


def test_utf16_table(tmp_path, capsys):
    feed = base_feed(tmp_path)
    text = (feed / "trips.txt").read_text(encoding="utf-8")
    (feed / "trips.txt").write_bytes(text.encode("utf-16"))  # with its byte-order mark
    assert_one_line_error(build_argv(tmp_path, feed), capsys, "trips.txt", "UTF-16", "UTF-8")


def test_empty_table(tmp_path, capsys):
    feed = base_feed(tmp_path)
    (feed / "stop_times.txt").write_bytes(b"")
    assert_one_line_error(build_argv(tmp_path, feed), capsys, "stop_times.txt", "cannot be read")


def test_non_utf8_table(tmp_path, capsys):
    feed = base_feed(tmp_path)
    (feed / "stops.txt").write_bytes(
        (feed / "stops.txt").read_bytes().replace(b"Bravo St", "Bravo Café".encode("latin-1"))
    )
    assert_one_line_error(build_argv(tmp_path, feed), capsys, "stops.txt", "UTF-8")


# --- weather: every format, a missing column, a non-numeric value, a bad time -------------

Edit = Callable[[str], str]


def sub(old: str, new: str) -> Edit:
    """Replace the first ``old`` (which must be there) by ``new``."""

    def edit(text: str) -> str:
        assert old in text, old
        return text.replace(old, new, 1)

    return edit


def first_row_field(sep_header: str, column: str | int, value: str, skip: int = 1) -> Edit:
    """Set field ``column`` (a header name, or an index) of the first data row (after ``skip``
    lines) to ``value``."""

    def edit(text: str) -> str:
        lines = text.split("\n")
        fields = lines[skip].split(",")
        i = column if isinstance(column, int) else lines[0].split(sep_header).index(column)
        fields[i] = value
        lines[skip] = ",".join(fields)
        return "\n".join(lines)

    return edit


def epw_row(fields_kept: int | None = None, field: int = 0, value: str = "") -> Edit:
    """First EPW data row (line 9) cut to ``fields_kept`` fields, or field ``field`` set."""

    def edit(text: str) -> str:
        lines = text.split("\n")
        fields = lines[8].split(",")
        if fields_kept is not None:
            fields = fields[:fields_kept]
        else:
            fields[field] = value
        lines[8] = ",".join(fields)
        return "\n".join(lines)

    return edit


EPW_CASES = [
    ("epw-fields", epw_row(fields_kept=20), ("row 9", "expected 35 fields, got 20")),
    ("epw-value", epw_row(field=6, value="-1.2.3"), ("row 9", "field 7", "'-1.2.3'")),
    ("epw-hour", epw_row(field=3, value="25"), ("row 9", "field 4", "hour 1-24")),
    ("epw-date", epw_row(field=2, value="32"), ("row 9", "fields 1-3", "1969-1-32")),
]  # fmt: skip

#: (case id, fixture, edit, what the error line must name besides the file)
WEATHER_CASES = [
    ("eccc_legacy-column", "eccc_legacy_2017-01_cut.csv", sub('"Temp (°C)"', '"Temperature"'),
     ("row 16", "missing required column 'Temp (°C)'")),
    ("eccc_legacy-value", "eccc_legacy_2017-01_cut.csv", sub('"0.5"', '"half"'),
     ("row 17", "Temp (°C)", "'half'")),
    ("eccc_legacy-time", "eccc_legacy_2017-01_cut.csv", sub('"2017-01-01 02:00"', '"2017-01-01 2am"'),
     ("row 19", "Date/Time", "'2017-01-01 2am'")),
    ("eccc_current-column", "eccc_current_2019-11_cut.csv", sub('"Date/Time"', '"When"'),
     ("Date/Time",)),
    ("eccc_current-value", "eccc_current_2019-11_cut.csv", sub('"78"', '"seventy"'),
     ("row 2", "Rel Hum (%)", "'seventy'")),
    ("eccc_current-time", "eccc_current_2019-11_cut.csv", sub('"2019-11-01 05:00"', '"2019-11-31 05:00"'),
     ("row 7", "Date/Time", "'2019-11-31 05:00'")),
    ("weatherstats-column", "weatherstats_full_2019-11-03_cut.csv", sub(",temperature,", ",temp,"),
     ("row 1", "missing required column 'temperature'")),
    ("weatherstats-value", "weatherstats_temp_2018-07-07_blank_cut.csv",
     first_row_field(",", "temperature", "hot"), ("row 2", "temperature", "'hot'")),
    ("weatherstats-time", "weatherstats_temp_2018-07-07_blank_cut.csv",
     first_row_field(",", "date_time_local", "7th of July"),
     ("row 2", "date_time_local", "'7th of July'")),
    ("nasa_csv-column", "nasa_power_hourly_utc.csv", sub("YEAR,MO,", "YEAR,MON,"),
     ("row 12", "missing required column 'MO'")),
    ("nasa_csv-value", "nasa_power_hourly_utc.csv", sub("2019,1,1,1,-2.81", "2019,1,1,1,-2.8.1"),
     ("row 14", "T2M", "'-2.8.1'")),
    ("nasa_csv-time", "nasa_power_hourly_utc.csv", sub("2019,1,1,1,", "2019,1,32,1,"),
     ("row 14", "YEAR,MO,DY,HR")),
    ("nasa_json-column", "nasa_power_hourly_utc.json", sub('"T2M": {', '"TEMP": {'),
     ("properties.parameter", "'T2M'")),
    ("nasa_json-value", "nasa_power_hourly_utc.json", sub('"2019010101": -2.81', '"2019010101": "cold"'),
     ("properties.parameter.T2M.2019010101", "'cold'")),
    ("nasa_json-time", "nasa_power_hourly_utc.json", sub('"2019010101": -2.81', '"2019-01-01T01": -2.81'),
     ("properties.parameter", "'2019-01-01T01'")),
    ("nasa_json-fill", "nasa_power_hourly_utc.json", sub('"fill_value": -999.0', '"fill_value": "n/a"'),
     ("header.fill_value", "'n/a'")),
    ("nasa_json-parameter", "nasa_power_hourly_utc.json",
     sub('"WS2M": {"2019010100": 3.41, "2019010101": 3.05, "2019010102": 2.88, "2019010103": 2.64}',
         '"WS2M": [3.41, 3.05, 2.88, 2.64]'),
     ("properties.parameter.WS2M", "expected an object")),
    ("nasa_json-syntax", "nasa_power_hourly_utc.json", sub('"T2M": {', '"T2M" {'),
     ("row 6", "invalid JSON")),
    *((case, "epw_toronto_cwec_cut.epw", edit, names) for case, edit, names in EPW_CASES),
]  # fmt: skip


@pytest.mark.parametrize("fixture", sorted({c[1] for c in WEATHER_CASES}))
def test_unedited_weather_fixtures_build(tmp_path, capsys, fixture):
    argv = build_argv(tmp_path, base_feed(tmp_path), WEATHER_DIR / fixture)
    assert cli.main([str(a) for a in argv]) == 0, capsys.readouterr().err


@pytest.mark.parametrize(("fixture", "edit", "names"), [c[1:] for c in WEATHER_CASES],
                         ids=[c[0] for c in WEATHER_CASES])  # fmt: skip
def test_bad_weather(tmp_path, capsys, fixture, edit, names):
    bad = tmp_path / f"bad_{fixture}"
    bad.write_text(edit((WEATHER_DIR / fixture).read_text(encoding="utf-8-sig")), encoding="utf-8")
    assert_one_line_error(build_argv(tmp_path, base_feed(tmp_path), bad), capsys,
                          bad.name, *names)  # fmt: skip
    assert not (tmp_path / "inst").exists()


def test_unknown_weather_format(tmp_path, capsys):
    bad = tmp_path / "mystery.csv"
    bad.write_text("when,what\n2019-01-01,cold\n", encoding="utf-8")
    assert_one_line_error(build_argv(tmp_path, base_feed(tmp_path), bad), capsys, "mystery.csv")


def test_missing_weather_file(tmp_path, capsys):
    assert_one_line_error(build_argv(tmp_path, base_feed(tmp_path), tmp_path / "nope.csv"),
                          capsys, "nope.csv", "not found")  # fmt: skip


def _template_header_broken(text: str) -> str:
    lines = text.split("\n")
    lines[1] = "NOT A HEADER"
    return "\n".join(lines)


TEMPLATE_CASES = [
    *EPW_CASES,
    ("epw-header", _template_header_broken, ("row 2", "DESIGN CONDITIONS")),
    ("epw-location", sub("-5.0,173.0", "EST,173.0"), ("row 1", "time zone", "'EST'")),
]


@pytest.mark.parametrize(("edit", "names"), [c[1:] for c in TEMPLATE_CASES],
                         ids=[c[0] for c in TEMPLATE_CASES])  # fmt: skip
def test_bad_epw_template(tmp_path, capsys, edit, names):
    bad = tmp_path / "template.epw"
    bad.write_text(edit((WEATHER_DIR / "epw_toronto_cwec_cut.epw").read_text(encoding="latin-1")),
                   encoding="latin-1")  # fmt: skip
    argv = build_argv(tmp_path, base_feed(tmp_path), extra=("--epw-template", bad))
    assert_one_line_error(argv, capsys, bad.name, *names)
    assert not (tmp_path / "inst").exists()


@pytest.mark.parametrize("how", ["missing", "truncated gzip"])
def test_unreadable_epw_template(tmp_path, capsys, how):
    bad = tmp_path / ("none.epw" if how == "missing" else "template.epw.gz")
    if how != "missing":
        raw = (WEATHER_DIR / "epw_toronto_cwec_cut.epw").read_bytes()
        bad.write_bytes(gzip.compress(raw)[:-20])
    argv = build_argv(tmp_path, base_feed(tmp_path), extra=("--epw-template", bad))
    assert_one_line_error(argv, capsys, bad.name)
    assert not (tmp_path / "inst").exists()
