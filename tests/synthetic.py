"""Small synthetic timetables, weather and energy models shared by the energy and scenario
tests (plain helpers, like tiny_instance.py)."""

from __future__ import annotations

from dataclasses import dataclass
from datetime import date, datetime

import numpy as np
import pandas as pd

from wrbus_opt.energy.physics.legs import DayWeather

DAY = date(2019, 1, 21)


def leg_tables():
    """Block A: trip 0 (2 legs) + deadhead, layover, trip 1 (1 leg). Block B: one trip past
    midnight (departs 24:30)."""
    legs = pd.DataFrame(
        [
            ("A", 0, 0, "revenue", 6 * 3600, 120, 30, 0.8),
            ("A", 1, 0, "revenue", 6 * 3600 + 150, 90, 0, 0.5),
            ("A", 2, 0, "deadhead", 6 * 3600 + 240, 300, 0, 2.0),
            ("A", 3, 1, "revenue", 7 * 3600 + 600, 0, 20, 0.3),
            ("B", 0, 0, "revenue", 24 * 3600 + 1800, 100, 0, 0.6),
        ],
        columns=["block_id", "leg_seq", "trip_seq", "kind", "depart_s", "duration_s",
                 "dwell_s", "distance_km"],
    )  # fmt: skip
    trips = pd.DataFrame(
        [
            ("A", "a0", 0, 6 * 3600, 6 * 3600 + 240),
            ("A", "a1", 1, 7 * 3600 + 600, 7 * 3600 + 620),
            ("B", "b0", 0, 24 * 3600 + 1800, 24 * 3600 + 1900),
        ],
        columns=["block_id", "trip_id", "trip_seq", "start_s", "end_s"],
    )
    lay = pd.DataFrame(
        [("A", 0, "T1", 6 * 3600 + 540, 7 * 3600 + 600, 3660)],
        columns=["block_id", "after_trip_seq", "terminal_id", "start_s", "end_s", "duration_s"],
    )
    blocks = pd.DataFrame({"block_id": ["B", "A"]})
    terminals = pd.DataFrame({"terminal_id": ["T0", "T1"]})
    return blocks, trips, legs, lay, terminals


def fleet_tables(n_blocks: int, n_trips: int, n_legs: int, seed: int = 3):
    """``n_blocks`` blocks of ``n_trips`` trips of ``n_legs`` legs (the last leg of every second
    trip a deadhead), layovers between trips, departures spread over 05:00 .. 30:00."""
    rng = np.random.default_rng(seed)
    legs, trips, lays = [], [], []
    for b in range(n_blocks):
        bid = f"B{b:03d}"
        t = 5 * 3600.0 + 1500.0 * b % (6 * 3600)
        seq = 0
        for k in range(n_trips):
            start = t
            for i in range(n_legs):
                dur, dwell = float(rng.integers(90, 600)), float(rng.integers(0, 40))
                kind = "deadhead" if (i == n_legs - 1 and k % 2 == 1) else "revenue"
                legs.append((bid, seq, k, kind, t, dur, dwell, float(rng.uniform(0.4, 3.0))))
                t += dur + dwell
                seq += 1
            trips.append((bid, f"{bid}t{k}", k, start, t))
            if k < n_trips - 1:
                lay_s = float(rng.integers(300, 1800))
                lays.append((bid, k, f"T{k % 2}", t, t + lay_s, lay_s))
                t += lay_s
    legs = pd.DataFrame(legs, columns=["block_id", "leg_seq", "trip_seq", "kind", "depart_s",
                                       "duration_s", "dwell_s", "distance_km"])  # fmt: skip
    trips = pd.DataFrame(trips, columns=["block_id", "trip_id", "trip_seq", "start_s", "end_s"])
    lays = pd.DataFrame(lays, columns=["block_id", "after_trip_seq", "terminal_id", "start_s",
                                       "end_s", "duration_s"])  # fmt: skip
    blocks = pd.DataFrame({"block_id": [f"B{b:03d}" for b in range(n_blocks)]})
    terminals = pd.DataFrame({"terminal_id": ["T0", "T1"]})
    return blocks, trips, legs, lays, terminals


def const_weather(temp_c: float | np.ndarray = -15.0, hours: int = 36) -> DayWeather:
    temp = np.broadcast_to(np.asarray(temp_c, dtype=float), (hours,)).copy()
    return DayWeather(
        day=DAY,
        hour_start_local=np.datetime64("2019-01-21T00", "h") + np.arange(hours),
        temp_c=temp,
        rh_pct=np.full(hours, 70.0),
        wind_ms=np.full(hours, 3.0),
    )


def sine_weather(day, temp_c=-15.0):
    t0 = np.datetime64(datetime(day.year, day.month, day.day), "h")
    hours = t0 + np.arange(36)
    temp = temp_c + 2.0 * np.sin(np.arange(36) / 5.0)
    return DayWeather(day, hours, temp, np.full(36, 70.0), np.full(36, 3.0))


class ToyEnsemble:
    """Three members with constant factors and variance (a stand-in for the Sci-ML model)."""

    name = "toy-ensemble"
    n_members = 3
    means = np.array([0.9, 1.0, 1.1])
    var = 0.01

    def cabin_factor(self, temp_c, rh_pct, wind_ms, hour_local):
        h = len(temp_c)
        return np.repeat(self.means[:, None], h, axis=1), np.full((3, h), self.var)


@dataclass(frozen=True)
class ThreeMembers:
    """Test ensemble: member factors 0.7, 1.0, 1.4 with factor sd 0.1 each."""

    name: str = "three"

    @property
    def n_members(self) -> int:
        return 3

    def cabin_factor(self, temp_c, rh_pct, wind_ms, hour_local):
        h = np.asarray(temp_c).shape[-1]
        mean = np.repeat(np.array([[0.7], [1.0], [1.4]]), h, axis=1)
        return mean, np.full((3, h), 0.1**2)
