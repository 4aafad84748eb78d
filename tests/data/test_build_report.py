"""`wrbus instance build` reports what it did: blocks built and rejected with the commonest
reasons, orphan stop_times rows and dangling references counted; no usable block -> exit 2.

Fixtures are real GTFS: ``tests/fixtures/gtfs/kingston_cut`` (one real Kingston block) copied into
tmp_path and varied there, and slices of the shipped Kingston feed
(``instances/sources/gtfs_kingston_transit``) written into tmp_path. Nothing shipped is modified.
"""

from __future__ import annotations

import ast
import datetime as dt
import json
import re
import shutil
from pathlib import Path

import pandas as pd
import pytest
from tiny_instance import write_tiny_instance

from wrbus_opt.cli import main
from wrbus_opt.data.build import build_instance
from wrbus_opt.data.build_report import BUILD_REPORT_FILE, BuildReport
from wrbus_opt.data.gtfs import active_service_ids, read_feed

REPO = Path(__file__).resolve().parents[2]
DATA = Path(__file__).resolve().parents[1] / "fixtures"
KINGSTON_CUT = DATA / "gtfs" / "kingston_cut"
KINGSTON_ZIP = REPO / "instances/sources/gtfs_kingston_transit/kingston_transit_gtfs_20251230.zip"
WEATHER = DATA / "weather" / "eccc_legacy_2017-01_cut.csv"
OFFHOUR = DATA / "weather" / "eccc_current_2011-04_offhour_cut.csv"  # 21:05 at line 9
CUT_DAY = "2026-03-17"  # service 1743 of kingston_cut runs
WED = dt.date(2026, 3, 18)
CUT_TRIPS = ("2182211:563353:568927", "2181996:566215:568927", "2182064:568780:568927")


def run(argv, capsys):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def build_argv(feed: Path, out: Path, day: str = CUT_DAY) -> list:
    return ["instance", "build", "--gtfs", feed, "--weather", WEATHER, "--service-date", day,
            "--out", out]  # fmt: skip


def read_gtfs(path: Path) -> pd.DataFrame:
    return pd.read_csv(path, dtype=str, keep_default_na=False, encoding="utf-8-sig")


def write_gtfs(frame: pd.DataFrame, path: Path) -> None:
    frame.to_csv(path, index=False)


def cut_copy(tmp_path: Path) -> Path:
    dst = tmp_path / "feed"
    shutil.copytree(KINGSTON_CUT, dst)
    return dst


def trip_rows(feed: Path, trip_id: str) -> pd.DataFrame:
    st = read_gtfs(feed / "stop_times.txt")
    return st[st["trip_id"] == trip_id].copy()


def add_trip(feed: Path, block_id: str, new_id: str, like: str, rows: pd.DataFrame) -> None:
    """Append trip ``new_id`` of ``block_id`` (route/service/shape of trip ``like``) and its
    stop_times ``rows`` to the feed."""
    trips = read_gtfs(feed / "trips.txt")
    rec = trips[trips["trip_id"] == like].iloc[0].copy()
    rec["trip_id"], rec["block_id"] = new_id, block_id
    write_gtfs(pd.concat([trips, rec.to_frame().T], ignore_index=True), feed / "trips.txt")
    st = read_gtfs(feed / "stop_times.txt")
    write_gtfs(pd.concat([st, rows.assign(trip_id=new_id)], ignore_index=True),
               feed / "stop_times.txt")  # fmt: skip


def report_json(out: Path) -> dict:
    return json.loads((out / BUILD_REPORT_FILE).read_text(encoding="utf-8"))


# --- orphans and dangling references -----------------------------------------------------


def test_orphan_stop_times_counted_and_reported(tmp_path, capsys):
    feed = cut_copy(tmp_path)
    ghost = trip_rows(feed, CUT_TRIPS[0]).head(4).assign(trip_id="GHOST:1")
    st = read_gtfs(feed / "stop_times.txt")
    write_gtfs(pd.concat([st, ghost], ignore_index=True), feed / "stop_times.txt")
    out = tmp_path / "inst"
    code, text, err = run(build_argv(feed, out), capsys)
    assert code == 0, err
    assert "stop_times: 53 rows, 4 orphan (trip_id not in trips.txt, e.g. 'GHOST:1')" in text
    doc = report_json(out)
    assert doc["orphan_stop_times"]["rows"] == 4
    assert doc["orphan_stop_times"]["examples"] == ["GHOST:1"]
    assert doc["stop_times_rows"] == 53
    assert (doc["blocks_built"], doc["trips_built"]) == (1, 3)  # the real block is unaffected


def test_dangling_references_counted(tmp_path):
    feed = cut_copy(tmp_path)
    # a trip of a service no calendar knows, through one stop that stops.txt lacks
    rows = trip_rows(feed, CUT_TRIPS[1]).head(3)
    rows.loc[rows.index[1], "stop_id"] = "NOSUCH"
    add_trip(feed, "568927", "LOST:1", CUT_TRIPS[1], rows)
    trips = read_gtfs(feed / "trips.txt")
    trips.loc[trips["trip_id"] == "LOST:1", "service_id"] = "9999"
    write_gtfs(trips, feed / "trips.txt")
    write_gtfs(pd.DataFrame({"route_id": ["701"]}), feed / "routes.txt")  # 702 missing
    report = build_instance(feed, [WEATHER], dt.date(2026, 3, 17), tmp_path / "inst")
    assert isinstance(report, BuildReport) and report.path == tmp_path / "inst"
    found = {d.key: (d.rows, d.examples) for d in report.dangling}
    assert found == {
        "stop_times.stop_id": (1, ("NOSUCH",)),
        "trips.service_id": (1, ("9999",)),
        "trips.route_id": (2, ("702",)),
    }
    assert report.unchecked == ("trips.shape_id (no shapes.txt)",)
    assert (report.blocks_built, report.trips_built, report.active_trips) == (1, 3, 3)
    doc = report_json(tmp_path / "inst")
    assert {d["column"]: d["rows"] for d in doc["dangling_references"]} == {
        "stop_id": 1, "service_id": 1, "route_id": 2,
    }  # fmt: skip


# --- weather rows set aside --------------------------------------------------------------


def test_offhour_weather_rows_counted_and_reported(tmp_path, capsys):
    out = tmp_path / "inst"
    argv = [*build_argv(cut_copy(tmp_path), out)]
    argv[argv.index(WEATHER)] = OFFHOUR
    code, text, err = run(argv, capsys)
    assert code == 0, err
    assert (
        "weather: 1 file(s), 1 off-hour observation(s) set aside, not used (observations "
        f"between the hours; {OFFHOUR.name}: 1, e.g. 2011-04-17 21:05 at line 9)"
    ) in text.splitlines()
    assert report_json(out)["weather_offhour_observations"] == {
        "rows": 1,
        "files": [{"file": OFFHOUR.name, "rows": 1,
                   "first": [{"line": 9, "time_local": "2011-04-17 21:05"}]}],
    }  # fmt: skip
    # the hour the special observation replaced (21:00 LST) is filled from 20:00 and 22:00
    weather = pd.read_parquet(out / "weather.parquet").set_index("time_utc")
    hour = weather.loc[pd.Timestamp("2011-04-18 02:00", tz="UTC")]
    assert bool(hour["temp_c_interpolated"]) and hour["temp_c"] == pytest.approx((2.4 + 2.0) / 2)
    assert "1 off-hour observations (between the hours) set aside" in (
        out / "SOURCE.md"
    ).read_text(encoding="utf-8")


def test_no_offhour_rows_reported_as_zero_per_file(tmp_path, capsys):
    out = tmp_path / "inst"
    code, text, err = run([*build_argv(cut_copy(tmp_path), out), "--weather", WEATHER], capsys)
    assert code == 0, err
    assert "weather: 2 file(s), 0 off-hour observation(s) set aside, not used" in text.splitlines()
    files = report_json(out)["weather_offhour_observations"]["files"]
    assert [(f["file"], f["rows"], f["first"]) for f in files] == [(WEATHER.name, 0, [])] * 2


# --- the terminal summary ----------------------------------------------------------------


def _feed_with_rejections(tmp_path: Path) -> Path:
    """kingston_cut plus a one-trip block (built) and 7 rejected blocks made of copies of its
    real trips: 3 with a stop without times, 2 overlapping trips, 1 unknown stop, 1 one-stop
    trip."""
    feed = cut_copy(tmp_path)
    first, second = trip_rows(feed, CUT_TRIPS[0]), trip_rows(feed, CUT_TRIPS[1])
    add_trip(feed, "SGL", "SGL:a", CUT_TRIPS[0], first)
    untimed = first.copy()
    untimed.loc[untimed.index[3], ["arrival_time", "departure_time"]] = ""
    for k in range(3):
        add_trip(feed, f"NOT{k}", f"NOT{k}:a", CUT_TRIPS[0], untimed)
        add_trip(feed, f"NOT{k}", f"NOT{k}:b", CUT_TRIPS[1], second)
    for k in range(2):
        add_trip(feed, f"OVL{k}", f"OVL{k}:a", CUT_TRIPS[0], first)
        add_trip(feed, f"OVL{k}", f"OVL{k}:b", CUT_TRIPS[0], first)
    unknown = first.copy()
    unknown.loc[unknown.index[2], "stop_id"] = "NOSUCH"
    add_trip(feed, "UNK", "UNK:a", CUT_TRIPS[0], unknown)
    add_trip(feed, "UNK", "UNK:b", CUT_TRIPS[1], second)
    add_trip(feed, "ONE", "ONE:a", CUT_TRIPS[0], first.head(1))
    add_trip(feed, "ONE", "ONE:b", CUT_TRIPS[1], second)
    return feed


def test_terminal_lists_blocks_built_rejected_and_top_three_reasons(tmp_path, capsys):
    out = tmp_path / "inst"
    code, text, err = run(build_argv(_feed_with_rejections(tmp_path), out), capsys)
    assert code == 0, err
    lines = text.splitlines()
    assert lines[0] == f"wrote instance {out}"
    assert lines[1] == (
        "blocks: 2 built; 7 rejected, commonest reasons: stop_times without times: 3, "
        "overlapping trips: 2, stop_id not in stops.txt: 1 (all in rejected_blocks.csv)"
    )
    assert "trip with fewer than 2 stops" not in text  # the fourth reason: file only
    assert lines[2] == "trips: 18 active on 2026-03-17, 4 in the built blocks, 0 without block_id"
    assert "stop_times.stop_id not in stops.txt: 1 row (e.g. 'NOSUCH')" in text
    assert lines[-1] == f"build report: {out / BUILD_REPORT_FILE}"
    doc = report_json(out)
    assert doc["rejection_reasons"] == {
        "stop_times without times": 3, "overlapping trips": 2, "stop_id not in stops.txt": 1,
        "trip with fewer than 2 stops": 1,
    }  # fmt: skip
    rejected = pd.read_csv(out / "rejected_blocks.csv", dtype=str, keep_default_na=False)
    assert len(rejected) == doc["blocks_rejected"] == 7
    assert sorted(rejected["block_id"]) == ["NOT0", "NOT1", "NOT2", "ONE", "OVL0", "OVL1", "UNK"]
    blocks = pd.read_parquet(out / "blocks.parquet").set_index("block_id")
    assert blocks["n_trips"].to_dict() == {"568927": 3, "SGL": 1}  # the one-trip block is built
    assert (pd.read_parquet(out / "layovers.parquet")["block_id"] == "SGL").sum() == 0


# --- no usable block: exit 2, one line ----------------------------------------------------


@pytest.fixture(scope="module")
def kingston():
    """The shipped Kingston feed (read only) and its trips active on 2026-03-18."""
    feed = read_feed(KINGSTON_ZIP)
    active = feed.trips[feed.trips["service_id"].isin(active_service_ids(feed, WED))]
    return feed, active


def _multi_trip_blocks(active: pd.DataFrame, n: int) -> list[pd.DataFrame]:
    sizes = active.groupby("block_id").size()
    ids = sorted(sizes.index[sizes >= 3])[:n]
    return [active[active["block_id"] == b] for b in ids]


def write_slice(feed, folder: Path, trip_ids, orphan_trip_ids=()) -> Path:
    """A real-format slice of ``feed``: trips ``trip_ids`` with their stop_times (and the
    stop_times of ``orphan_trip_ids``, whose trips are left out), every stop, route and
    calendar row, and the shapes the trips use."""
    folder.mkdir(parents=True)
    trips = feed.trips[feed.trips["trip_id"].isin(trip_ids)]
    keep = set(trip_ids) | set(orphan_trip_ids)
    write_gtfs(trips, folder / "trips.txt")
    write_gtfs(feed.stop_times[feed.stop_times["trip_id"].isin(keep)], folder / "stop_times.txt")
    write_gtfs(feed.shapes[feed.shapes["shape_id"].isin(trips["shape_id"])], folder / "shapes.txt")
    for name, table in (("stops", feed.stops), ("routes", feed.routes),
                        ("calendar_dates", feed.calendar_dates)):  # fmt: skip
        write_gtfs(table, folder / f"{name}.txt")
    return folder


def test_real_slice_reports_orphans_and_rejection(tmp_path, capsys, kingston):
    feed, active = kingston
    b1, b2, b3, b4 = _multi_trip_blocks(active, 4)
    dropped = b3["trip_id"].iloc[-1]
    kept = [*b1["trip_id"], *b2["trip_id"], *b3["trip_id"].iloc[:-1], b4["trip_id"].iloc[0]]
    folder = write_slice(feed, tmp_path / "slice", kept, orphan_trip_ids=[dropped])
    n_orphans = int((feed.stop_times["trip_id"] == dropped).sum())
    n_rows = int(feed.stop_times["trip_id"].isin([*kept, dropped]).sum())
    out = tmp_path / "inst"
    code, text, err = run(build_argv(folder, out, WED.isoformat()), capsys)
    assert code == 0, err
    assert "blocks: 4 built; 0 rejected" in text  # b4 cut to its first trip: a one-trip block
    assert f"stop_times: {n_rows} rows, {n_orphans} orphan (trip_id not in trips.txt, " \
           f"e.g. {dropped!r})" in text  # fmt: skip
    assert "dangling references: none" in text and "not checked" not in text
    doc = report_json(out)
    assert doc["trips_built"] == len(kept) == doc["active_trips"]
    assert doc["rejection_reasons"] == {}


def test_sampled_build_says_so(tmp_path, capsys, kingston):
    feed, active = kingston
    blocks = _multi_trip_blocks(active, 3)
    folder = write_slice(feed, tmp_path / "slice", [t for b in blocks for t in b["trip_id"]])
    out = tmp_path / "inst"
    argv = [*build_argv(folder, out, WED.isoformat()), "--blocks", "2", "--seed", "5"]
    code, text, err = run(argv, capsys)
    assert code == 0, err
    assert text.splitlines()[1] == "blocks: 2 built (sampled from 3 usable, seed 5); 0 rejected"
    doc = report_json(out)
    assert (doc["blocks_built"], doc["blocks_usable"], doc["sample_seed"]) == (2, 3, 5)


def test_every_block_rejected_exits_2_with_one_line(tmp_path, capsys, kingston):
    feed, active = kingston
    blocks = _multi_trip_blocks(active, 3)
    folder = write_slice(feed, tmp_path / "slice", [t for b in blocks for t in b["trip_id"]])
    st = read_gtfs(folder / "stop_times.txt")  # each block's last trip starts at 00:00:00
    order = st.assign(seq=st["stop_sequence"].astype(int)).sort_values(["trip_id", "seq"])
    first_stop = order.groupby("trip_id").head(1)
    for b in blocks:
        rows = first_stop[first_stop["trip_id"].isin(b["trip_id"])]
        st.loc[rows["departure_time"].idxmax(), ["arrival_time", "departure_time"]] = "00:00:00"
    write_gtfs(st, folder / "stop_times.txt")
    out = tmp_path / "inst"
    code, text, err = run(build_argv(folder, out, WED.isoformat()), capsys)
    assert code == 2
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert "no usable vehicle block on 2026-03-18: 3 blocks rejected" in err
    assert "overlapping trips: 3" in err and "no instance written" in err
    assert not out.exists() and text == ""


@pytest.mark.parametrize("how", ["no column", "empty"])
def test_feed_without_block_id_exits_2_with_one_line(tmp_path, capsys, how):
    feed = cut_copy(tmp_path)
    trips = read_gtfs(feed / "trips.txt")
    trips = trips.drop(columns="block_id") if how == "no column" else trips.assign(block_id="")
    write_gtfs(trips, feed / "trips.txt")
    out = tmp_path / "inst"
    code, _, err = run(build_argv(feed, out), capsys)
    assert code == 2
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert "trips.txt" in err and "publishes no block_id" in err
    assert "use `wrbus instance build --infer-blocks`" in err and "not yet" not in err
    assert not out.exists()


# --- errors that ask for a step name the wrbus command ------------------------------------


def test_missing_energyplus_reference_names_the_command(tmp_path, capsys):
    folder = write_tiny_instance(tmp_path / "tiny")
    code, _, err = run(["energy", "validate", folder, "--out", tmp_path / "o"], capsys)
    assert code == 2 and err.count("\n") == 1, err
    assert f"run `wrbus energyplus run {folder}`" in err
    assert "energyplus_reference" not in err


def test_energyplus_run_without_template_needs_a_full_year(tmp_path, capsys):
    # no epw_template: the EPW is made with pvlib from the record, which needs one full year
    folder = write_tiny_instance(tmp_path / "tiny")
    code, _, err = run(["energyplus", "run", folder], capsys)
    assert code == 2 and err.count("\n") == 1, err
    assert "no calendar year" in err and "temp_c 5.5%" in err
    assert not (folder / "energyplus" / "heating_hourly.csv.gz").exists()


def test_missing_sciml_ensemble_is_made_or_says_why_not(tmp_path, capsys):
    # the solve tries to make the ensemble (one line), and the tiny record's lack of a full
    # year is the one-line error
    folder = write_tiny_instance(tmp_path / "tiny")
    code, _, err = run(["solve", folder, "--alpha", "0.2", "--model", "sciml", "--out",
                        tmp_path / "o"], capsys)  # fmt: skip
    lines = err.splitlines()
    assert code == 2 and len(lines) == 2, err
    assert lines[0].startswith(f"wrbus: no Sci-ML ensemble for {folder}: running EnergyPlus")
    assert lines[1].startswith("wrbus: error:") and "no calendar year" in lines[1]
    assert not (folder / "energy_model" / "sciml").exists()


_STEP = re.compile(r"\b(?:run|rerun|call|rebuild|train|retrain)\s+`?([a-z]+_[a-z_]+)\b")


def _raised_texts(path: Path):
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Raise):
            parts = [c.value for c in ast.walk(node)
                     if isinstance(c, ast.Constant) and isinstance(c.value, str)]  # fmt: skip
            yield node.lineno, " ".join(parts)


def test_no_error_message_asks_to_run_a_python_function():
    offenders = [
        f"{path.relative_to(REPO)}:{line}: {text}"
        for path in sorted((REPO / "wrbus_opt").rglob("*.py"))
        for line, text in _raised_texts(path)
        if _STEP.search(text)
    ]
    assert offenders == []
