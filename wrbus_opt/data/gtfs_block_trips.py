"""Trips of one service day for the block tables (:mod:`wrbus_opt.data.gtfs_blocks`): stop
coordinates, the stop-time rows of the active trips, each trip's span and problems, the
rejection of unusable blocks (:data:`REJECTION_KINDS`) and the seeded sample of usable blocks.

Times are integer seconds after the service day's midnight (they may exceed 86 400).
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from wrbus_opt.data.gtfs_feed import GtfsFeed, parse_gtfs_times
from wrbus_opt.errors import InputError

#: Why a block is rejected: the countable ``kind`` of ``rejected`` (a block with several trip
#: problems has their kinds joined by ``"; "``). ``no block_id`` is the row (``block_id ""``)
#: counting active trips without a block_id.
KIND_TIMES_DECREASE = "stop times decrease or stop_sequence repeats"
KIND_ZERO_DURATION = "trip ends when it starts"
KIND_NO_TIMES = "stop_times without times"
KIND_UNKNOWN_STOP = "stop_id not in stops.txt"
KIND_ONE_STOP = "trip with fewer than 2 stops"
KIND_NO_STOP_TIMES = "trip without stop_times"
KIND_OVERLAP = "overlapping trips"
KIND_NO_BLOCK_ID = "no block_id"
REJECTION_KINDS = (
    KIND_TIMES_DECREASE, KIND_ZERO_DURATION, KIND_NO_TIMES, KIND_UNKNOWN_STOP, KIND_ONE_STOP,
    KIND_NO_STOP_TIMES, KIND_OVERLAP, KIND_NO_BLOCK_ID,
)  # fmt: skip


def stop_coordinates(feed: GtfsFeed) -> pd.DataFrame:
    """``stop_id``, ``lat``, ``lon``, ``stop_name``, ``parent_station`` of every stop of ``feed``
    (coordinates checked in range for the stops that trips use)."""
    stops = feed.stops
    src = feed.source("stops.txt")
    out = pd.DataFrame({"stop_id": stops["stop_id"].to_numpy()})
    for col, name, lim in (("stop_lat", "lat", 90.0), ("stop_lon", "lon", 180.0)):
        val = pd.to_numeric(stops[col].str.strip(), errors="coerce")
        bad = val.isna() | (val.abs() > lim)
        # Stations/entrances (location_type 1-4) may lack coordinates only if unused.
        if bad.any():
            used_by_trips = set(feed.stop_times["stop_id"])
            bad &= stops["stop_id"].isin(used_by_trips)
            if bad.any():
                i = int(np.argmax(bad.to_numpy()))
                raise InputError(
                    src,
                    f"row {i + 1} (line {i + 2}), column '{col}'",
                    f"bad value {stops[col].iloc[i]!r}; expected degrees within +-{lim:g}",
                )
        out[name] = val.to_numpy(dtype=float)
    out["stop_name"] = (
        stops["stop_name"].to_numpy() if "stop_name" in stops else out["stop_id"].to_numpy()
    )
    out["parent_station"] = stops["parent_station"].to_numpy() if "parent_station" in stops else ""
    if out["stop_id"].duplicated().any():
        dup = out["stop_id"][out["stop_id"].duplicated()].iloc[0]
        raise InputError(src, "column 'stop_id'", f"stop_id {dup!r} appears more than once")
    return out


def _first_bad(values: pd.Series, bad: pd.Series, src: str, column: str, expected: str) -> None:
    """InputError at the first ``bad`` row (index = 0-based data row) when there is one."""
    if not bad.any():
        return
    i = values.index[int(np.argmax(bad.to_numpy()))]
    raise InputError(
        src, f"row {i + 1} (line {i + 2}), column '{column}'",
        f"bad value {values.loc[i]!r}; expected {expected}",
    )  # fmt: skip


def check_shapes(feed: GtfsFeed) -> None:
    """Every ``shapes.txt`` point has a latitude, longitude (degrees in range) and a numeric
    ``shape_pt_sequence`` (a bad point would otherwise be left out of the polyline silently).

    Raises
    ------
    InputError
        Naming the row, line, column and value of the first bad field.
    """
    shapes = feed.shapes
    if shapes is None:
        return
    src = feed.source("shapes.txt")
    for col, lim in (("shape_pt_lat", 90.0), ("shape_pt_lon", 180.0), ("shape_pt_sequence", None)):
        text = shapes[col]
        val = pd.to_numeric(text.str.strip(), errors="coerce")
        bad = val.isna() | ~np.isfinite(val)
        expected = "a number"
        if lim is not None:
            bad |= val.abs() > lim
            expected = f"degrees within +-{lim:g}"
        _first_bad(text, bad, src, col, expected)


def trip_stop_rows(feed: GtfsFeed, trip_ids: pd.Index) -> pd.DataFrame:
    """Parsed stop_times rows of ``trip_ids`` (times in s), sorted by trip and sequence."""
    st = feed.stop_times
    src = feed.source("stop_times.txt")
    st = st[st["trip_id"].isin(trip_ids)]
    seq = pd.to_numeric(st["stop_sequence"].str.strip(), errors="coerce")
    if seq.isna().any() or (seq % 1 != 0).any():
        bad = seq.isna() | (seq % 1 != 0)
        i = st.index[int(np.argmax(bad.to_numpy()))]
        raise InputError(
            src,
            f"row {i + 1} (line {i + 2}), column 'stop_sequence'",
            f"bad value {feed.stop_times['stop_sequence'].loc[i]!r}; expected an integer",
        )
    arr_txt = st["arrival_time"].str.strip()
    dep_txt = st["departure_time"].str.strip()
    no_time = (arr_txt == "") & (dep_txt == "")
    arr_txt = arr_txt.where(arr_txt != "", dep_txt)
    dep_txt = dep_txt.where(dep_txt != "", arr_txt)
    keep = ~no_time
    arr = np.full(len(st), -1, dtype=np.int64)
    dep = np.full(len(st), -1, dtype=np.int64)
    arr[keep.to_numpy()] = parse_gtfs_times(arr_txt[keep], src, "arrival_time")
    dep[keep.to_numpy()] = parse_gtfs_times(dep_txt[keep], src, "departure_time")
    rows = pd.DataFrame(
        {
            "trip_id": st["trip_id"].to_numpy(),
            "stop_id": st["stop_id"].to_numpy(),
            "seq": seq.to_numpy(dtype=np.int64),
            "arr_s": arr,
            "dep_s": dep,
            "no_time": no_time.to_numpy(),
        }
    )
    if "shape_dist_traveled" in st.columns:
        sdt = st["shape_dist_traveled"].str.strip()
        val = pd.to_numeric(sdt, errors="coerce")
        bad = (sdt != "") & (val.isna() | ~np.isfinite(val))
        _first_bad(st["shape_dist_traveled"], bad, src, "shape_dist_traveled",
                   "a distance (a number, or empty)")  # fmt: skip
        rows["shape_dist_traveled"] = st["shape_dist_traveled"].to_numpy()
    return rows.sort_values(["trip_id", "seq"], kind="stable").reset_index(drop=True)


def trip_problems(rows: pd.DataFrame, known_stops: set[str]) -> pd.DataFrame:
    """``problem`` (text) and ``kind`` of each trip that cannot be used (index trip_id).

    Where a trip has several problems, a later check below overrides an earlier one.
    """
    g = rows.groupby("trip_id", sort=False)
    n = g.size()
    same = rows["trip_id"].eq(rows["trip_id"].shift())
    back = same & ((rows["arr_s"] < rows["dep_s"].shift()) | (rows["seq"] == rows["seq"].shift()))
    back |= rows["dep_s"] < rows["arr_s"]
    problems: dict[str, tuple[str, str]] = {}
    for tid in rows.loc[back, "trip_id"].unique():
        problems[tid] = (f"trip {tid}: stop times decrease or stop_sequence repeats",
                         KIND_TIMES_DECREASE)  # fmt: skip
    start = g["dep_s"].first()
    end = g["arr_s"].last()
    for tid in n.index[(end <= start).to_numpy()]:
        problems.setdefault(
            tid, (f"trip {tid}: non-increasing times (ends when it starts)", KIND_ZERO_DURATION)
        )
    for tid in rows.loc[rows["no_time"], "trip_id"].unique():
        problems[tid] = (
            f"trip {tid}: stop_times without arrival/departure times (interpolation of "
            "non-timepoint times is not supported)",
            KIND_NO_TIMES,
        )
    unknown = ~rows["stop_id"].isin(known_stops)
    for tid, sid in rows.loc[unknown, ["trip_id", "stop_id"]].drop_duplicates("trip_id").values:
        problems[tid] = (f"trip {tid}: stop_id {sid!r} not in stops.txt", KIND_UNKNOWN_STOP)
    for tid in n.index[(n < 2).to_numpy()]:
        problems[tid] = (f"trip {tid}: fewer than 2 stops", KIND_ONE_STOP)
    return pd.DataFrame.from_dict(
        problems, orient="index", columns=["problem", "problem_kind"], dtype=object
    )


def sample_blocks(usable: list[str], n_blocks: int | None, seed: int | None) -> list[str]:
    usable = sorted(usable)
    if n_blocks is None or not usable:  # none usable: the caller reports why
        return usable
    if n_blocks < 1 or n_blocks > len(usable):
        raise InputError(
            "--blocks",
            None,
            f"asked for {n_blocks} blocks; expected 1..{len(usable)} (usable blocks)",
        )
    rng = np.random.default_rng(seed)
    pick = rng.choice(len(usable), size=n_blocks, replace=False)
    return sorted(usable[i] for i in pick)


def check_blocks(tt: pd.DataFrame) -> tuple[list[str], list[tuple[str, str, str]]]:
    """Split blocks (``tt``: one row per trip, index trip_id) into usable and rejected
    ``(block_id, reason, kind)``.

    A block of one good trip (a tripper) is usable: a real vehicle block without layovers,
    whose battery can fail like any other's.
    """
    usable: list[str] = []
    rejected: list[tuple[str, str, str]] = []
    for bid, b in tt.groupby("block_id", sort=True):
        bad = b["problem"].notna()
        if bad.any():
            kinds = "; ".join(sorted(set(b.loc[bad, "problem_kind"])))
            rejected.append((bid, "; ".join(sorted(b.loc[bad, "problem"])), kinds))
            continue
        b = b.sort_values(["start_s", "end_s"])
        overlap = b["start_s"].to_numpy()[1:] < b["end_s"].to_numpy()[:-1]
        if overlap.any():
            k = int(np.argmax(overlap))
            reason = f"overlapping trips: {b.index[k + 1]} starts before {b.index[k]} ends"
            rejected.append((bid, reason, KIND_OVERLAP))
            continue
        usable.append(bid)
    return usable, rejected


def trip_table(feed: GtfsFeed, trips: pd.DataFrame, rows: pd.DataFrame, stops: pd.DataFrame):
    """One row per block trip (index trip_id) with its span, end stops and problem (or NaN)."""
    problems = trip_problems(rows, set(stops["stop_id"]))
    g = rows.groupby("trip_id", sort=False)
    span = pd.DataFrame(
        {
            "start_s": g["dep_s"].first(),
            "end_s": g["arr_s"].last(),
            "first_stop_id": g["stop_id"].first(),
            "last_stop_id": g["stop_id"].last(),
        }
    )
    tt = trips.set_index("trip_id").join(span, how="left")
    if "shape_id" not in tt.columns:
        tt["shape_id"] = ""
    problems = problems.reindex(tt.index)
    tt["problem"] = problems["problem"]
    tt["problem_kind"] = problems["problem_kind"]
    missing = tt["start_s"].isna()
    tt.loc[missing, "problem"] = [f"trip {t}: no stop_times" for t in tt.index[missing]]
    tt.loc[missing, "problem_kind"] = KIND_NO_STOP_TIMES
    return tt
