"""A hand-made two-block instance (tables built in code) shared by tests."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from wrbus_opt.instance import write_instance
from wrbus_opt.parameters import make_parameters


def tiny_tables(cold_c: float = -15.0) -> dict[str, pd.DataFrame]:
    """Two blocks: A with two trips of two legs, B with three trips of one leg.

    Weather: 20 days of hourly data, mild (+5 degC) except day 10 (``cold_c``).
    """
    legs = pd.DataFrame(
        {
            "block_id": ["A"] * 4 + ["B"] * 3,
            "leg_seq": [0, 1, 2, 3, 0, 1, 2],
            "trip_id": ["a1", "a1", "a2", "a2", "b1", "b2", "b3"],
            "trip_seq": [0, 0, 1, 1, 0, 1, 2],
            "kind": ["revenue"] * 7,
            "from_stop_id": ["s1", "s2", "s3", "s2", "s1", "s3", "s1"],
            "to_stop_id": ["s2", "s3", "s2", "s1", "s3", "s1", "s3"],
            "depart_s": [21600, 22200, 24000, 24600, 25200, 28800, 32400],
            "arrive_s": [22140, 22800, 24540, 25200, 27000, 30600, 34200],
            "duration_s": [540, 600, 540, 600, 1800, 1800, 1800],
            "dwell_s": [60, 0, 60, 0, 0, 0, 0],
            "distance_km": [3.0, 4.0, 4.0, 3.0, 10.0, 10.0, 10.0],
            "distance_method": ["shape_dist_traveled"] * 6 + ["haversine"],
        }
    )
    trips = pd.DataFrame(
        {
            "block_id": ["A", "A", "B", "B", "B"],
            "trip_id": ["a1", "a2", "b1", "b2", "b3"],
            "trip_seq": [0, 1, 0, 1, 2],
            "route_id": ["r1", "r1", "r2", "r2", "r2"],
            "service_id": ["wk"] * 5,
            "start_s": [21600, 24000, 25200, 28800, 32400],
            "end_s": [22800, 25200, 27000, 30600, 34200],
            "first_stop_id": ["s1", "s3", "s1", "s3", "s1"],
            "last_stop_id": ["s3", "s1", "s3", "s1", "s3"],
            "n_legs": [2, 2, 1, 1, 1],
            "distance_km": [7.0, 7.0, 10.0, 10.0, 10.0],
        }
    )
    blocks = pd.DataFrame(
        {
            "block_id": ["A", "B"],
            "n_trips": [2, 3],
            "n_legs": [4, 3],
            "distance_km": [14.0, 30.0],
            "start_s": [21600, 25200],
            "end_s": [25200, 34200],
            "service_hours": [1.0, 2.5],
        }
    )
    layovers = pd.DataFrame(
        {
            "block_id": ["A", "B", "B"],
            "after_trip_seq": [0, 0, 1],
            "stop_id": ["s3", "s3", "s1"],
            "terminal_id": ["T1", "T1", "T0"],
            "start_s": [22800, 27000, 30600],
            "end_s": [24000, 28800, 32400],
            "duration_s": [1200, 1800, 1800],
            "deadhead_km": [0.0, 0.0, 0.0],
            "deadhead": [False, False, False],
        }
    )
    terminals = pd.DataFrame(
        {
            "terminal_id": ["T0", "T1"],
            "name": ["Stop one", "Stop three"],
            "lat": [43.9, 43.91],
            "lon": [-78.9, -78.91],
            "stop_ids": ["s1", "s3"],
            "n_layovers": [1, 2],
        }
    )
    hours = pd.date_range("2017-01-01 05:00", periods=24 * 20, freq="h", tz="UTC")
    local = hours.tz_convert("America/Toronto").tz_localize(None)
    temp = np.where(local.normalize() == pd.Timestamp("2017-01-10"), cold_c, 5.0)
    weather = pd.DataFrame(
        {
            "time_utc": hours,
            "time_local": local,
            "temp_c": temp.astype(float),
            "rh_pct": np.full(len(hours), 70.0),
            "wind_ms": np.full(len(hours), 3.0),
        }
    )
    return {
        "blocks": blocks,
        "trips": trips,
        "legs": legs,
        "layovers": layovers,
        "terminals": terminals,
        "weather": weather,
    }


def write_tiny_instance(folder: Path, **param_overrides) -> Path:
    """Write the tiny instance to ``folder`` and return it."""
    meta = {"name": "tiny", "service_date": "2026-03-18", "timezone": "America/Toronto"}
    rejected = pd.DataFrame({"block_id": ["C"], "reason": ["single trip"]})
    return write_instance(
        folder, meta, make_parameters(param_overrides), tiny_tables(), rejected, "# tiny\n"
    )
