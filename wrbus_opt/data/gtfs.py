"""GTFS feed -> vehicle blocks, stop-to-stop legs, layovers and terminals (public facade).

The work is split by concern:

- :mod:`wrbus_opt.data.gtfs_feed` -- read a feed, parse times, active services of a date;
- :mod:`wrbus_opt.data.gtfs_integrity` -- orphan rows and dangling references, counted;
- :mod:`wrbus_opt.data.gtfs_distance` -- stop distances along trips (three methods);
- :mod:`wrbus_opt.data.terminals` -- group layover stops into terminals;
- :mod:`wrbus_opt.data.gtfs_blocks` -- build the block tables of one service day;
- :mod:`wrbus_opt.data.gtfs_block_trips` -- trip rows and trip/block checks of the blocks;
- :mod:`wrbus_opt.data.gtfs_block_legs` -- revenue legs, layovers and deadheads of the blocks.
"""

from __future__ import annotations

from wrbus_opt.data.gtfs_block_legs import DEADHEAD_DETOUR_FACTOR, DEADHEAD_SPEED_KMH
from wrbus_opt.data.gtfs_blocks import BlockTables, build_block_tables
from wrbus_opt.data.gtfs_distance import (
    METHODS,
    DistanceReport,
    haversine_km,
    project_monotone,
    stop_distances_km,
)
from wrbus_opt.data.gtfs_feed import (
    GtfsFeed,
    active_service_ids,
    parse_gtfs_time,
    parse_gtfs_times,
    read_feed,
)
from wrbus_opt.data.gtfs_integrity import DanglingReference, FeedIntegrity, check_feed
from wrbus_opt.data.terminals import DEFAULT_TERMINAL_RADIUS_M

__all__ = [
    "DEADHEAD_DETOUR_FACTOR",
    "DEADHEAD_SPEED_KMH",
    "DEFAULT_TERMINAL_RADIUS_M",
    "METHODS",
    "BlockTables",
    "DanglingReference",
    "DistanceReport",
    "FeedIntegrity",
    "GtfsFeed",
    "active_service_ids",
    "build_block_tables",
    "check_feed",
    "haversine_km",
    "parse_gtfs_time",
    "parse_gtfs_times",
    "project_monotone",
    "read_feed",
    "stop_distances_km",
]
