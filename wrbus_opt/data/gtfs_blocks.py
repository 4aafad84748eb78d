"""Vehicle blocks of one service day: trips, stop-to-stop legs, layovers and terminals.

A block (paper, Methodology, "Problem definition") is the ordered sequence of trips and
layovers one bus runs; ``block_id`` in ``trips.txt`` names it. For a service date the active
trips are grouped by ``block_id`` and ordered by first departure. Each trip becomes one
revenue leg per pair of consecutive stops. Between trip k and trip k+1 of a block lies a
layover; when trip k+1 starts at another terminal than trip k ended, a deadhead leg is
inserted right after trip k (estimated with :data:`DEADHEAD_DETOUR_FACTOR` and
:data:`DEADHEAD_SPEED_KMH`) and the layover is the rest of the gap at trip k+1's first stop.

Times are integer seconds after the service day's midnight (they may exceed 86 400). A trip of
another service day that runs past midnight into ``service_date`` is not included.
Blocks that cannot be used are listed in ``rejected`` with the reason and its kind (one of
:data:`REJECTION_KINDS`), never dropped silently.

With ``infer`` (``wrbus instance build --infer-blocks``) the feed's ``block_id`` is ignored and
the usable trips of the day are chained into blocks by :func:`wrbus_opt.data.gtfs_infer.infer_blocks`
(fewest vehicles, then least deadhead); a trip that cannot be used becomes a block of its own
(``unchained:<trip_id>``), rejected with its reason.
"""

from __future__ import annotations

import datetime as dt
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from wrbus_opt.data.gtfs_distance import DistanceReport, haversine_km, stop_distances_km
from wrbus_opt.data.gtfs_feed import NO_BLOCK_ID, GtfsFeed, active_service_ids, parse_gtfs_times
from wrbus_opt.data.gtfs_infer import BlockingRules, InferredBlocks, assign_inferred_blocks
from wrbus_opt.data.terminals import (
    DEFAULT_TERMINAL_RADIUS_M,
    group_terminal_stops,
    terminal_table,
)
from wrbus_opt.errors import InputError
from wrbus_opt.parameters import CATALOGUE

#: Road distance of a deadhead over its great-circle distance [-]: the catalogue default of
#: ``deadhead_detour_factor`` (typical urban detour 1.2-1.4; GTFS carries no deadhead paths).
DEADHEAD_DETOUR_FACTOR = float(CATALOGUE["deadhead_detour_factor"].default)

#: Mean deadhead speed [km/h]: the catalogue default of ``deadhead_speed_kmh``. The deadhead
#: leg of a published block never takes longer than the scheduled gap between the two trips.
DEADHEAD_SPEED_KMH = float(CATALOGUE["deadhead_speed_kmh"].default)

BLOCK_COLUMNS = (
    "block_id",
    "n_trips",
    "n_legs",
    "distance_km",
    "start_s",
    "end_s",
    "service_hours",
)
TRIP_COLUMNS = (
    "block_id",
    "trip_id",
    "trip_seq",
    "route_id",
    "service_id",
    "start_s",
    "end_s",
    "first_stop_id",
    "last_stop_id",
    "n_legs",
    "distance_km",
)
LEG_COLUMNS = (
    "block_id",
    "leg_seq",
    "trip_id",
    "trip_seq",
    "kind",
    "from_stop_id",
    "to_stop_id",
    "depart_s",
    "arrive_s",
    "duration_s",
    "dwell_s",
    "distance_km",
    "distance_method",
)
LAYOVER_COLUMNS = (
    "block_id",
    "after_trip_seq",
    "stop_id",
    "terminal_id",
    "start_s",
    "end_s",
    "duration_s",
    "deadhead_km",
    "deadhead",
)
TERMINAL_COLUMNS = ("terminal_id", "name", "lat", "lon", "stop_ids", "n_layovers")
REJECTED_COLUMNS = ("block_id", "reason", "kind")

#: Why a block is rejected: the countable ``kind`` of ``rejected`` (a block with several trip
#: problems has their kinds joined by ``"; "``). ``no block_id`` is the row (``block_id ""``)
#: counting active trips without a block_id.
KIND_TIMES_DECREASE = "stop times decrease or stop_sequence repeats"
KIND_ZERO_DURATION = "trip ends when it starts"
KIND_NO_TIMES = "stop_times without times"
KIND_UNKNOWN_STOP = "stop_id not in stops.txt"
KIND_ONE_STOP = "trip with fewer than 2 stops"
KIND_NO_STOP_TIMES = "trip without stop_times"
KIND_SINGLE_TRIP = "single trip"
KIND_OVERLAP = "overlapping trips"
KIND_NO_BLOCK_ID = "no block_id"
REJECTION_KINDS = (
    KIND_TIMES_DECREASE, KIND_ZERO_DURATION, KIND_NO_TIMES, KIND_UNKNOWN_STOP, KIND_ONE_STOP,
    KIND_NO_STOP_TIMES, KIND_SINGLE_TRIP, KIND_OVERLAP, KIND_NO_BLOCK_ID,
)  # fmt: skip


@dataclass(frozen=True, eq=False)
class BlockTables:
    """The blocks of one service day as tables (see module docstring for conventions).

    Attributes
    ----------
    blocks : pandas.DataFrame
        ``block_id, n_trips, n_legs`` (revenue + deadhead), ``distance_km`` [km] (revenue +
        deadhead), ``start_s, end_s`` [s], ``service_hours`` [h] (``(end_s - start_s)/3600``).
    trips : pandas.DataFrame
        ``block_id, trip_id, trip_seq`` (0-based within block), ``route_id, service_id,
        start_s, end_s`` [s], ``first_stop_id, last_stop_id, n_legs`` (revenue legs),
        ``distance_km`` [km].
    legs : pandas.DataFrame
        ``block_id, leg_seq`` (0-based within block, time order), ``trip_id`` (``""`` for a
        deadhead), ``trip_seq`` (for a deadhead: the trip it follows), ``kind``
        (``"revenue"``/``"deadhead"``), ``from_stop_id, to_stop_id, depart_s, arrive_s,
        duration_s`` [s] (running time), ``dwell_s`` [s] (at ``to_stop_id``; 0 at a trip's
        last stop and for deadheads), ``distance_km`` [km], ``distance_method``.
    layovers : pandas.DataFrame
        ``block_id, after_trip_seq, stop_id`` (first stop of trip ``after_trip_seq + 1``),
        ``terminal_id, start_s, end_s, duration_s`` [s], ``deadhead_km`` [km], ``deadhead``.
        One row per pair of consecutive trips (a zero-length gap gives duration 0).
    terminals : pandas.DataFrame
        ``terminal_id, name, lat, lon`` [deg], ``stop_ids`` (``;``-joined), ``n_layovers``.
    rejected : pandas.DataFrame
        ``block_id, reason, kind`` (kinds in :data:`REJECTION_KINDS`); ``block_id == ""``
        counts active trips without a block_id.
    unit_report : DistanceReport
        How leg distances were obtained (unit of ``shape_dist_traveled``, trips per method).
    legs_per_method : dict of str to int
        Number of legs per ``distance_method``.
    service_date : datetime.date
    service_ids : frozenset of str
        Services active on ``service_date``.
    n_active_trips : int
        Trips of the active services (with or without a block_id).
    n_trips_without_block : int
        Active trips with an empty block_id (in no block).
    n_usable_blocks : int
        Blocks that passed every check, before sampling (``len(blocks)`` when not sampled).
    inferred : InferredBlocks or None
        The blocking inferred from the timetable (``infer`` given), else None.
    published_block_ids : int
        Active trips with a non-empty published block_id (ignored when ``inferred``).
    """

    blocks: pd.DataFrame
    trips: pd.DataFrame
    legs: pd.DataFrame
    layovers: pd.DataFrame
    terminals: pd.DataFrame
    rejected: pd.DataFrame
    unit_report: DistanceReport
    legs_per_method: dict[str, int] = field(default_factory=dict)
    service_date: dt.date | None = None
    service_ids: frozenset[str] = frozenset()
    n_active_trips: int = 0
    n_trips_without_block: int = 0
    n_usable_blocks: int = 0
    inferred: InferredBlocks | None = None
    published_block_ids: int = 0

    @property
    def blocks_inferred(self) -> bool:
        """True when the blocks were inferred from the timetable (``--infer-blocks``)."""
        return self.inferred is not None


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


def _trip_stop_rows(feed: GtfsFeed, trip_ids: pd.Index) -> pd.DataFrame:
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
        rows["shape_dist_traveled"] = st["shape_dist_traveled"].to_numpy()
    return rows.sort_values(["trip_id", "seq"], kind="stable").reset_index(drop=True)


def _trip_problems(rows: pd.DataFrame, known_stops: set[str]) -> pd.DataFrame:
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


def _sample_blocks(usable: list[str], n_blocks: int | None, seed: int | None) -> list[str]:
    usable = sorted(usable)
    if n_blocks is None or not usable:  # none usable: the caller reports why
        return usable
    if n_blocks < 1 or n_blocks > len(usable):
        raise InputError(
            "--blocks",
            None,
            f"asked for {n_blocks} blocks; expected 1..{len(usable)} (usable multi-trip blocks)",
        )
    rng = np.random.default_rng(seed)
    pick = rng.choice(len(usable), size=n_blocks, replace=False)
    return sorted(usable[i] for i in pick)


def _check_blocks(tt: pd.DataFrame) -> tuple[list[str], list[tuple[str, str, str]]]:
    """Split blocks (``tt``: one row per trip, index trip_id) into usable and rejected
    ``(block_id, reason, kind)``."""
    usable: list[str] = []
    rejected: list[tuple[str, str, str]] = []
    for bid, b in tt.groupby("block_id", sort=True):
        bad = b["problem"].notna()
        if bad.any():
            kinds = "; ".join(sorted(set(b.loc[bad, "problem_kind"])))
            rejected.append((bid, "; ".join(sorted(b.loc[bad, "problem"])), kinds))
            continue
        if len(b) < 2:
            rejected.append((bid, f"single trip ({b.index[0]})", KIND_SINGLE_TRIP))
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


def _trip_table(feed: GtfsFeed, trips: pd.DataFrame, rows: pd.DataFrame, stops: pd.DataFrame):
    """One row per block trip (index trip_id) with its span, end stops and problem (or NaN)."""
    problems = _trip_problems(rows, set(stops["stop_id"]))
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


def _gaps(tt: pd.DataFrame) -> pd.DataFrame:
    """Pairs of consecutive trips: trip k's row plus ``next_first`` and ``next_start``."""
    nxt = tt.groupby("block_id")[["first_stop_id", "start_s"]].shift(-1)
    gaps = tt.assign(next_first=nxt["first_stop_id"], next_start=nxt["start_s"])
    gaps = gaps[gaps["next_first"].notna()].copy()
    gaps["next_start"] = gaps["next_start"].astype(np.int64)
    return gaps


def _revenue_legs(rows: pd.DataFrame, method: pd.Series) -> pd.DataFrame:
    """Stop-to-stop legs of trips; ``rows`` sorted by block, trip_seq, stop order."""
    tid = rows["trip_id"].to_numpy()
    nxt_same = np.zeros(len(rows), dtype=bool)
    nxt_same[:-1] = tid[1:] == tid[:-1]
    i = np.flatnonzero(nxt_same)
    j = i + 1
    last_of_trip = ~nxt_same
    arr = rows["arr_s"].to_numpy()
    dep = rows["dep_s"].to_numpy()
    dist = rows["dist_km"].to_numpy()
    stop_ids = rows["stop_id"].to_numpy()
    return pd.DataFrame(
        {
            "block_id": rows["block_id"].to_numpy()[i],
            "trip_id": tid[i],
            "trip_seq": rows["trip_seq"].to_numpy()[i].astype(np.int64),
            "kind": "revenue",
            "from_stop_id": stop_ids[i],
            "to_stop_id": stop_ids[j],
            "depart_s": dep[i],
            "arrive_s": arr[j],
            "dwell_s": np.where(last_of_trip[j], 0, dep[j] - arr[j]),
            "distance_km": dist[j] - dist[i],
            "distance_method": method.reindex(tid[i]).to_numpy(),
        }
    )


def _layovers_and_deadheads(
    gaps: pd.DataFrame,
    term_of: pd.Series,
    stops: pd.DataFrame,
    detour: float = DEADHEAD_DETOUR_FACTOR,
    speed_kmh: float = DEADHEAD_SPEED_KMH,
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Layover rows and deadhead legs for consecutive-trip gaps.

    Notes
    -----
    Deadhead when trip k+1's first stop is in another terminal than trip k's last stop:
    ``d = detour * haversine``, ``tau = min(d / speed_kmh, gap)``
    (rounded to whole seconds); the layover is the rest of the gap at trip k+1's first stop.
    """
    end_s = gaps["end_s"].to_numpy(dtype=np.int64)
    next_start = gaps["next_start"].to_numpy(dtype=np.int64)
    from_stop = gaps["last_stop_id"].to_numpy()
    to_stop = gaps["next_first"].to_numpy()
    dh = gaps["last_stop_id"].map(term_of).to_numpy() != gaps["next_first"].map(term_of).to_numpy()
    coords = stops.set_index("stop_id")
    a, b = coords.loc[from_stop], coords.loc[to_stop]
    hav = haversine_km(
        a["lat"].to_numpy(), a["lon"].to_numpy(), b["lat"].to_numpy(), b["lon"].to_numpy()
    )
    dh_km = np.where(dh, hav * detour, 0.0)
    dh_s = np.minimum(np.rint(dh_km / speed_kmh * 3600.0).astype(np.int64), next_start - end_s)
    lay_start = end_s + dh_s
    layovers = pd.DataFrame(
        {
            "block_id": gaps["block_id"].to_numpy(),
            "after_trip_seq": gaps["trip_seq"].to_numpy(dtype=np.int64),
            "stop_id": to_stop,
            "terminal_id": gaps["next_first"].map(term_of).to_numpy(),
            "start_s": lay_start,
            "end_s": next_start,
            "duration_s": next_start - lay_start,
            "deadhead_km": dh_km,
            "deadhead": dh,
        }
    )
    dead = pd.DataFrame(
        {
            "block_id": gaps["block_id"].to_numpy()[dh],
            "trip_id": "",
            "trip_seq": gaps["trip_seq"].to_numpy(dtype=np.int64)[dh],
            "kind": "deadhead",
            "from_stop_id": from_stop[dh],
            "to_stop_id": to_stop[dh],
            "depart_s": end_s[dh],
            "arrive_s": lay_start[dh],
            "dwell_s": 0,
            "distance_km": dh_km[dh],
            "distance_method": "deadhead_estimate",
        }
    )
    return layovers.reset_index(drop=True), dead


def _order_legs(rev: pd.DataFrame, dead: pd.DataFrame) -> pd.DataFrame:
    """Concatenate legs in time order (a deadhead right after its trip) and number them."""
    parts = [rev.assign(_dead=False, _order=np.arange(len(rev)))]
    if len(dead):
        parts.append(dead.assign(_dead=True, _order=np.arange(len(dead))))
    legs = pd.concat(parts, ignore_index=True)
    legs = legs.sort_values(["block_id", "trip_seq", "_dead", "_order"], kind="stable")
    legs["leg_seq"] = legs.groupby("block_id").cumcount().astype(np.int64)
    for col in ("depart_s", "arrive_s", "dwell_s", "trip_seq"):
        legs[col] = legs[col].astype(np.int64)
    legs["distance_km"] = legs["distance_km"].astype(float)
    legs["duration_s"] = legs["arrive_s"] - legs["depart_s"]
    return legs[list(LEG_COLUMNS)].reset_index(drop=True)


def _block_summary(tt: pd.DataFrame, legs: pd.DataFrame) -> pd.DataFrame:
    bl = legs.groupby("block_id")
    bt = tt.groupby("block_id")
    blocks = pd.DataFrame(
        {
            "n_trips": bt.size().astype(np.int64),
            "n_legs": bl.size().astype(np.int64),
            "distance_km": bl["distance_km"].sum().astype(float),
            "start_s": bt["start_s"].min().astype(np.int64),
            "end_s": bt["end_s"].max().astype(np.int64),
        }
    )
    blocks["service_hours"] = (blocks["end_s"] - blocks["start_s"]) / 3600.0
    return blocks.rename_axis("block_id").reset_index()[list(BLOCK_COLUMNS)]


def build_block_tables(
    feed: GtfsFeed,
    service_date: dt.date,
    n_blocks: int | None = None,
    seed: int | None = None,
    terminal_radius_m: float = DEFAULT_TERMINAL_RADIUS_M,
    infer: BlockingRules | None = None,
) -> BlockTables:
    """Build block, trip, leg, layover and terminal tables for one service day.

    Parameters
    ----------
    feed : GtfsFeed
    service_date : datetime.date
        The service day (trips of services active on it, times from its midnight).
    n_blocks : int, optional
        Sample this many usable blocks uniformly without replacement with
        ``numpy.random.default_rng(seed)`` (None: all usable blocks).
    seed : int, optional
        Seed of the sample.
    terminal_radius_m : float [m]
        Layover stops closer than this are one terminal.
    infer : BlockingRules, optional
        Ignore the feed's block_id and chain the day's usable trips into blocks under these
        rules (:mod:`wrbus_opt.data.gtfs_infer`); deadhead legs then use the rules' speed
        and detour factor.

    Returns
    -------
    BlockTables

    Raises
    ------
    InputError
        Bad times, sequences or coordinates in the feed; ``n_blocks`` out of range; no
        active trip on ``service_date``; no active trip with a block_id. No usable block is
        not an error here (the tables are empty; :func:`wrbus_opt.build.build_instance`
        refuses to write such an instance). With ``infer`` a missing block_id is no error.

    Notes
    -----
    Terminals are built from every usable block of the day (so terminal ids do not depend
    on the sample) and listed when a sampled block lays over there. Leg distances are
    computed for the sampled blocks only, so ``unit_report`` describes the sample.
    """
    services = active_service_ids(feed, service_date)
    all_trips = feed.trips
    if all_trips["trip_id"].duplicated().any():
        dup = all_trips["trip_id"][all_trips["trip_id"].duplicated()].iloc[0]
        raise InputError(
            feed.source("trips.txt"), "column 'trip_id'", f"trip_id {dup!r} appears twice"
        )
    trips = all_trips[all_trips["service_id"].isin(services)].copy()
    if trips.empty:
        raise InputError(
            feed.source("calendar.txt"),
            None,
            f"no trips of an active service on {service_date.isoformat()} "
            f"(active services: {sorted(services) or 'none'})",
        )
    trips["block_id"] = trips["block_id"].str.strip()
    n_active = int(len(trips))
    rejected: list[tuple[str, str, str]] = []
    n_published = int((trips["block_id"] != "").sum())
    n_no_block = 0 if infer is not None else n_active - n_published
    if infer is None and n_no_block == n_active:
        raise InputError(
            feed.source("trips.txt"),
            "column 'block_id'",
            f"empty on all {n_active} active trips of {service_date.isoformat()}: {NO_BLOCK_ID}",
        )
    if n_no_block:
        rejected.append(("", f"{n_no_block} active trips have no block_id", KIND_NO_BLOCK_ID))
    if infer is None:
        trips = trips[trips["block_id"] != ""]

    stops = stop_coordinates(feed)
    rows = _trip_stop_rows(feed, pd.Index(trips["trip_id"]))
    tt = _trip_table(feed, trips, rows, stops)
    inferred = None
    if infer is not None:
        tt["block_id"], inferred = assign_inferred_blocks(tt, stops, infer, terminal_radius_m)
    usable, bad_blocks = _check_blocks(tt)
    rejected += bad_blocks
    tt = tt[tt["block_id"].isin(usable)].reset_index()
    tt = tt.sort_values(["block_id", "start_s", "end_s", "trip_id"], kind="stable")
    tt["trip_seq"] = tt.groupby("block_id").cumcount().astype(np.int64)
    for col in ("start_s", "end_s"):
        tt[col] = tt[col].astype(np.int64)

    gaps = _gaps(tt)
    ends = pd.Index(pd.concat([gaps["last_stop_id"], gaps["next_first"]]).unique())
    stop_terminal = group_terminal_stops(stops[stops["stop_id"].isin(ends)], terminal_radius_m)
    term_of = stop_terminal.set_index("stop_id")["terminal_id"]

    chosen = _sample_blocks(usable, n_blocks, seed)
    tt = tt[tt["block_id"].isin(chosen)].reset_index(drop=True)
    gaps = gaps[gaps["block_id"].isin(chosen)]

    rows = rows[rows["trip_id"].isin(tt["trip_id"])]
    rows = rows.join(tt.set_index("trip_id")[["block_id", "trip_seq", "shape_id"]], on="trip_id")
    rows = rows.sort_values(["block_id", "trip_seq", "seq"], kind="stable").reset_index(drop=True)
    rows = rows.join(stops.set_index("stop_id")[["lat", "lon"]], on="stop_id")
    rows["shape_id"] = rows["shape_id"].fillna("").astype(str)
    dist_km, method, report = stop_distances_km(rows, feed.shapes)
    rows["dist_km"] = dist_km

    if infer is None:
        layovers, dead = _layovers_and_deadheads(gaps, term_of, stops)
    else:
        layovers, dead = _layovers_and_deadheads(
            gaps, term_of, stops, infer.deadhead_detour_factor, infer.deadhead_speed_kmh
        )
    legs = _order_legs(_revenue_legs(rows, method), dead)

    rl = legs[legs["kind"] == "revenue"].groupby("trip_id")
    tt["n_legs"] = tt["trip_id"].map(rl.size()).astype(np.int64)
    tt["distance_km"] = tt["trip_id"].map(rl["distance_km"].sum()).astype(float)

    counts = legs["distance_method"].value_counts()
    return BlockTables(
        blocks=_block_summary(tt, legs),
        trips=tt[list(TRIP_COLUMNS)].reset_index(drop=True),
        legs=legs,
        layovers=layovers,
        terminals=terminal_table(stops, stop_terminal, layovers)[list(TERMINAL_COLUMNS)],
        rejected=pd.DataFrame(rejected, columns=list(REJECTED_COLUMNS)),
        unit_report=report,
        legs_per_method={str(k): int(v) for k, v in counts.items()},
        service_date=service_date,
        service_ids=services,
        n_active_trips=n_active,
        n_trips_without_block=n_no_block,
        n_usable_blocks=len(usable),
        inferred=inferred,
        published_block_ids=n_published,
    )
