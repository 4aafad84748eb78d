"""Vehicle blocks of one service day: trips, stop-to-stop legs, layovers and terminals.

A block (paper, Methodology, "Problem definition") is the ordered sequence of trips and
layovers one bus runs; ``block_id`` in ``trips.txt`` names it. For a service date the active
trips are grouped by ``block_id`` and ordered by first departure. Each trip becomes one
revenue leg per pair of consecutive stops. Between trip k and trip k+1 of a block lies a
layover; when trip k+1 starts at another terminal than trip k ended, a deadhead leg is
inserted right after trip k (estimated with
:data:`~wrbus_opt.data.gtfs_block_legs.DEADHEAD_DETOUR_FACTOR` and
:data:`~wrbus_opt.data.gtfs_block_legs.DEADHEAD_SPEED_KMH`) and the layover is the rest of the
gap at trip k+1's first stop.

Times are integer seconds after the service day's midnight (they may exceed 86 400). A trip of
another service day that runs past midnight into ``service_date`` is not included.
Blocks that cannot be used are listed in ``rejected`` with the reason and its kind (one of
:data:`~wrbus_opt.data.gtfs_block_trips.REJECTION_KINDS`), never dropped silently. A block of
one trip (a tripper) is used like any other: it has its legs and no layover.

With ``infer`` (``wrbus instance build --infer-blocks``) the feed's ``block_id`` is ignored and
the usable trips of the day are chained into blocks by :func:`wrbus_opt.data.gtfs_infer.infer_blocks`
(fewest vehicles, then least deadhead); a trip that cannot be used becomes a block of its own
(``unchained:<trip_id>``), rejected with its reason.

Module layout: the trip rows, trip and block checks are in
:mod:`wrbus_opt.data.gtfs_block_trips`, the revenue legs, layovers and deadheads in
:mod:`wrbus_opt.data.gtfs_block_legs`; this module holds the table columns,
:class:`BlockTables` and :func:`build_block_tables`.
"""

from __future__ import annotations

import datetime as dt
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from wrbus_opt.data.gtfs_block_legs import layovers_and_deadheads, revenue_legs, trip_gaps
from wrbus_opt.data.gtfs_block_trips import (
    KIND_NO_BLOCK_ID,
    check_blocks,
    check_shapes,
    sample_blocks,
    stop_coordinates,
    trip_stop_rows,
    trip_table,
)
from wrbus_opt.data.gtfs_distance import DistanceReport, stop_distances_km
from wrbus_opt.data.gtfs_feed import NO_BLOCK_ID, GtfsFeed, active_service_ids
from wrbus_opt.data.gtfs_infer import BlockingRules, InferredBlocks, assign_inferred_blocks
from wrbus_opt.data.terminals import (
    DEFAULT_TERMINAL_RADIUS_M,
    group_terminal_stops,
    terminal_table,
)
from wrbus_opt.errors import InputError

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


def order_legs(rev: pd.DataFrame, dead: pd.DataFrame) -> pd.DataFrame:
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


def block_summary(tt: pd.DataFrame, legs: pd.DataFrame) -> pd.DataFrame:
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
        Bad times, sequences, coordinates, shape points or shape distances in the feed;
        ``n_blocks`` out of range; no active trip on ``service_date``; no active trip with a
        block_id. No usable block is not an error here (the tables are empty;
        :func:`wrbus_opt.data.build.build_instance` refuses to write such an instance). With
        ``infer`` a missing block_id is no error.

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
    check_shapes(feed)
    rows = trip_stop_rows(feed, pd.Index(trips["trip_id"]))
    tt = trip_table(feed, trips, rows, stops)
    inferred = None
    if infer is not None:
        tt["block_id"], inferred = assign_inferred_blocks(tt, stops, infer, terminal_radius_m)
    usable, bad_blocks = check_blocks(tt)
    rejected += bad_blocks
    tt = tt[tt["block_id"].isin(usable)].reset_index()
    tt = tt.sort_values(["block_id", "start_s", "end_s", "trip_id"], kind="stable")
    tt["trip_seq"] = tt.groupby("block_id").cumcount().astype(np.int64)
    for col in ("start_s", "end_s"):
        tt[col] = tt[col].astype(np.int64)

    gaps = trip_gaps(tt)
    ends = pd.Index(pd.concat([gaps["last_stop_id"], gaps["next_first"]]).unique())
    stop_terminal = group_terminal_stops(stops[stops["stop_id"].isin(ends)], terminal_radius_m)
    term_of = stop_terminal.set_index("stop_id")["terminal_id"]

    chosen = sample_blocks(usable, n_blocks, seed)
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
        layovers, dead = layovers_and_deadheads(gaps, term_of, stops)
    else:
        layovers, dead = layovers_and_deadheads(
            gaps, term_of, stops, infer.deadhead_detour_factor, infer.deadhead_speed_kmh
        )
    legs = order_legs(revenue_legs(rows, method), dead)

    rl = legs[legs["kind"] == "revenue"].groupby("trip_id")
    tt["n_legs"] = tt["trip_id"].map(rl.size()).astype(np.int64)
    tt["distance_km"] = tt["trip_id"].map(rl["distance_km"].sum()).astype(float)

    counts = legs["distance_method"].value_counts()
    return BlockTables(
        blocks=block_summary(tt, legs),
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
