"""The kernel's view of a timetable on trip-level draws: one "leg" per trip.

Trip-level draws (formulations/trips.md) carry per-trip energies; the kernel's SoC recursion
reads only trip sums, so running it on this view with the trip energies as "leg" energies gives
the failure flags, first failing trips, SoC and fuel of a leg-level run with those trip sums.
Used by the optimiser's scoring and out-of-sample check and by the independent brute-force
oracle alike.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from wrbus_opt.energy.timetable import Timetable


@dataclass(frozen=True)
class TripTimetable:
    """The kernel's view of a timetable with one "leg" per trip (leg ``k`` = trip ``k``).

    With per-trip energies as leg draws, the kernel's SoC recursion (which reads only trip
    sums) and hence its failure flags, first failing trips, SoC and fuel are those of a
    leg-level run with these trip sums; deficit kilometres are trip-level (unused here).
    """

    block_ids: np.ndarray
    leg_block: np.ndarray
    trip_block: np.ndarray
    trip_first_leg: np.ndarray
    trip_last_leg: np.ndarray
    block_first_trip: np.ndarray
    block_n_trips: np.ndarray
    leg_distance_km: np.ndarray
    lay_after_trip: np.ndarray
    block_span_s: np.ndarray


def trip_timetable(tt: Timetable) -> TripTimetable:
    """:class:`TripTimetable` of ``tt`` (trip distances summed over legs)."""
    n_k = len(tt.trip_block)
    trips = np.arange(n_k, dtype=np.int64)
    km = np.add.reduceat(np.asarray(tt.leg_distance_km, dtype=np.float64),
                         np.asarray(tt.trip_first_leg))  # fmt: skip
    return TripTimetable(
        block_ids=np.asarray(tt.block_ids), leg_block=np.asarray(tt.trip_block),
        trip_block=np.asarray(tt.trip_block), trip_first_leg=trips, trip_last_leg=trips,
        block_first_trip=np.asarray(tt.block_first_trip),
        block_n_trips=np.asarray(tt.block_n_trips), leg_distance_km=km,
        lay_after_trip=np.asarray(tt.lay_after_trip, dtype=bool),
        block_span_s=np.asarray(tt.block_span_s, dtype=float),
    )  # fmt: skip

