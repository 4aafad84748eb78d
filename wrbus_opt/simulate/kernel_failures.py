"""Compiled failure flags of the block-feasibility kernel and the per-trip energy sums.

:func:`trip_sums` widens groups of :data:`KERNEL_TRIP_BLOCK` float32 trips to float64 and sums
each trip's legs (used by :func:`wrbus_opt.simulate.kernel.simulate` and the scoring);
:func:`failures` is the numba-compiled SoC recursion of
:func:`~wrbus_opt.simulate.kernel.simulate` (paper eqs. soc, fail_prob) that returns only the
failure flags, bit for bit equal to ``simulate(...).failed``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from numba import njit

from wrbus_opt.errors import InputError
from wrbus_opt.simulate.depot import depot_start_soc

if TYPE_CHECKING:
    from wrbus_opt.energy.timetable import Timetable
    from wrbus_opt.parameters import Parameters
    from wrbus_opt.simulate.trip_view import TripTimetable

KERNEL_TRIP_BLOCK = 64
"""Trips whose float32 legs are widened to float64 together when summing trip energies
(:func:`trip_sums`) [trips].

A cache/memory bound only: each trip is summed sequentially over its own legs whatever the
block, so the trip sums, failures, SoC and fuel do not depend on it
(``tests/simulate/test_kernel.py::test_chunked_deficit_equals_unchunked``). Not the trip-level draws'
stream group (:data:`wrbus_opt.scenarios.trip_draws.TRIP_STREAM_GROUP`)."""


@njit(cache=True, nogil=True)
def _failure_kernel(first_trip, n_trips, trip_kwh, lay_kwh, chg, has_lay, cap, s_max, s_min,
                    s_start, out, first_out):  # fmt: skip
    """The SoC recursion: ``out[v, b, s]`` flags a trip ending below ``s_min``; where
    ``first_out`` has rows (``first_out.shape[0] > 0``), it gets the block-local index of the
    first such trip (-1: none)."""
    n_s = trip_kwh.shape[1]
    soc = np.empty(n_s)
    first = first_out.shape[0] > 0
    for v in range(chg.shape[0]):
        for b in range(first_trip.shape[0]):
            soc[:] = s_start[b]
            out[v, b, :] = False
            if first:
                first_out[v, b, :] = -1
            for p in range(n_trips[b]):
                k = first_trip[b] + p
                lay = has_lay[k]
                for s in range(n_s):
                    x = soc[s] - trip_kwh[k, s] / cap
                    if x < s_min:
                        if first and not out[v, b, s]:
                            first_out[v, b, s] = p
                        out[v, b, s] = True
                    if lay:
                        x = x - lay_kwh[k, s] / cap
                        x = x + chg[v, k] / cap
                        if x > s_max:
                            x = s_max
                    soc[s] = x


def _run_kernel(tt: Timetable | TripTimetable, trip_kwh: np.ndarray, lay_kwh: np.ndarray, charge_kwh: np.ndarray,
                params: Parameters, with_first: bool) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """Failure flags ``(V, B, S)`` bool and (``with_first``) first failing trips ``(V, B, S)``
    int64, else an empty array."""
    trip = np.ascontiguousarray(trip_kwh, dtype=np.float64)
    lay = np.ascontiguousarray(lay_kwh, dtype=np.float64)
    chg = np.ascontiguousarray(np.atleast_2d(charge_kwh), dtype=np.float64)
    n_k = len(tt.lay_after_trip)
    if trip.shape[0] != n_k or lay.shape != trip.shape or chg.shape[1] != n_k:
        raise InputError("failures", "trip_kwh/lay_kwh/charge_kwh",
                         f"expected (K, S), (K, S), (V, K) with K = {n_k}")  # fmt: skip
    shape = (chg.shape[0], len(tt.block_first_trip), trip.shape[1])
    out = np.empty(shape, dtype=bool)
    first = np.empty(shape if with_first else (0, 0, 0), dtype=np.int64)
    _failure_kernel(
        np.asarray(tt.block_first_trip, np.int64), np.asarray(tt.block_n_trips, np.int64),
        trip, lay, chg, np.asarray(tt.lay_after_trip, bool), float(params.battery_usable_kwh),
        float(params.soc_max), float(params.soc_min),
        np.ascontiguousarray(depot_start_soc(tt.block_span_s, params), dtype=np.float64), out,
        first,
    )  # fmt: skip
    return out, first


def failures(
    tt: Timetable | TripTimetable,
    trip_kwh: np.ndarray,
    lay_kwh: np.ndarray,
    charge_kwh: np.ndarray,
    params: Parameters,
) -> np.ndarray:
    """The kernel's failure flags from per-trip energies only: ``(V, B, S)`` bool.

    Parameters
    ----------
    tt : Timetable
        ``block_first_trip``, ``block_n_trips``, ``lay_after_trip`` and ``block_span_s`` (the
        depot start SoC, :func:`~wrbus_opt.simulate.depot.depot_start_soc`) are read.
    trip_kwh, lay_kwh : numpy.ndarray (K, S) [kWh]
        Trip energies (sums of their legs) and layover energies.
    charge_kwh : numpy.ndarray (V, K) [kWh]
        Charging variants (each a :class:`ChargePlan`'s ``charge_kwh``).
    params : Parameters

    Notes
    -----
    The SoC recursion of :func:`simulate` (paper eqs. soc, fail_prob) with the same float64
    operations in the same order (``s - E/C``; layover ``min(s_max, s - E_lay/C + E_chg/C)``),
    compiled and without the SoC and deficit outputs: the flags equal ``simulate(...).failed``
    bit for bit (``tests/simulate/test_kernel.py``).
    """
    return _run_kernel(tt, trip_kwh, lay_kwh, charge_kwh, params, with_first=False)[0]


def first_failures(tt: Timetable | TripTimetable, trip_kwh: np.ndarray, lay_kwh: np.ndarray, charge_kwh: np.ndarray,
                   params: Parameters) -> np.ndarray:  # fmt: skip
    """``(V, B, S)`` int64 block-local index of each block's first failing trip (-1: none),
    from the same compiled recursion as :func:`failures`: ``>= 0`` exactly where it flags
    (the spare buses' swap search, :mod:`~wrbus_opt.simulate.rescue_kernel`)."""
    return _run_kernel(tt, trip_kwh, lay_kwh, charge_kwh, params, with_first=True)[1]


def trip_sums(
    leg_kwh: np.ndarray, first_leg: np.ndarray, last_leg: np.ndarray, k0: int, k1: int
) -> np.ndarray:
    """Per-trip energy ``(k1 - k0, S)`` float64: sequential float64 sums of the float32 legs.

    Groups of :data:`KERNEL_TRIP_BLOCK` trips are widened to float64 and reduced (cache-resident;
    the same numbers as ``numpy.add.reduceat(..., dtype=float64)`` on the whole chunk).
    """
    out = np.empty((k1 - k0, leg_kwh.shape[1]))
    for a in range(k0, k1, KERNEL_TRIP_BLOCK):
        b = min(k1, a + KERNEL_TRIP_BLOCK)
        l0, l1 = int(first_leg[a]), int(last_leg[b - 1]) + 1
        wide = leg_kwh[l0:l1].astype(np.float64)
        out[a - k0 : b - k0] = np.add.reduceat(wide, first_leg[a:b] - l0, axis=0)
    return out
