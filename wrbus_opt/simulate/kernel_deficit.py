"""Deficit kilometres of the block-feasibility kernel (paper eq. deficit) for one block chunk,
by trip regime: a trip that ends at or above ``s_min`` contributes nothing, a trip that starts
below it its whole distance, and only the ``(trip, scenario)`` pairs that cross ``s_min`` are
expanded to leg level (:func:`deficit`). Called by :func:`wrbus_opt.simulate.kernel.simulate`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from wrbus_opt.energy.timetable import Timetable
    from wrbus_opt.simulate.trip_view import TripTimetable

DEFICIT_CHUNK_ELEMENTS = 1_000_000
"""Leg-scenario pairs of trips crossing ``s_min`` expanded at once in the deficit pass."""


EPS_KWH = 1e-9
"""epsilon_E of paper eq. deficit [kWh]."""


def deficit(
    tt: Timetable | TripTimetable,
    leg_kwh: np.ndarray,
    soc_start: np.ndarray,
    soc_after: np.ndarray,
    k0: int,
    cap: float,
    s_min: float,
    trip_km: np.ndarray,
    deficit_km: np.ndarray,
    first_fail_trip: np.ndarray,
    first_fail_leg: np.ndarray,
) -> None:
    """Add eq. deficit (and the first failing leg) for the trips of one block chunk.

    Three exact cases per (trip ``k``, scenario) with start SoC ``s_k`` and end SoC ``e_k``
    (the SoC is non-increasing inside a trip, so ``s_i`` of every leg lies in ``[e_k, s_k]``):

    - ``e_k >= s_min``: every leg ends at or above ``s_min``, ``E_i <= C (s_i - s_min)``, the
      fraction is ``<= 0``: no deficit;
    - ``s_k < s_min``: every leg starts below, ``E_i - C (s_i - s_min) > E_i`` (and ``> 0``
      for ``E_i = 0``), the fraction clips at 1: the deficit is the trip's distance, and the
      first leg is the first one ending below ``s_min``;
    - otherwise the trip crosses ``s_min``: leg level, with the inclusive within-trip sum
      ``c_i`` (float64, sequential), fraction ``clip((c_i - C (s_k - s_min)) / max(E_i, eps),
      0, 1)`` -- algebraically the literal ``(E_i - C (s_i - s_min)) / max(E_i, eps)``.
      Crossing pairs are expanded sparsely, about :data:`DEFICIT_CHUNK_ELEMENTS` legs at once.
    """
    kc, n_scen = soc_start.shape
    first_leg = np.asarray(tt.trip_first_leg, dtype=np.int64)
    last_leg = np.asarray(tt.trip_last_leg, dtype=np.int64)
    trip_block = np.asarray(tt.trip_block, dtype=np.int64)[k0 : k0 + kc]
    start_below = soc_start < s_min
    if start_below.any():
        blocks, b_start = np.unique(trip_block, return_index=True)  # trips sorted by block
        full = np.where(start_below, trip_km[k0 : k0 + kc, None], 0.0)
        deficit_km[blocks] += np.add.reduceat(full, b_start, axis=0)
    kk, ss = np.nonzero(~start_below & (soc_after < s_min))
    cross_leg = np.full((kc, n_scen), -1, dtype=np.int64)
    if kk.size:
        dist = np.append(np.asarray(tt.leg_distance_km, dtype=np.float64), 0.0)  # [-1]: pad
        n_leg = last_leg[kk + k0] - first_leg[kk + k0] + 1
        order = np.argsort(n_leg, kind="stable")  # similar lengths together, trip-major within
        kk, ss, n_leg = kk[order], ss[order], n_leg[order]
        a = 0
        while a < len(kk):  # chunk [a, z): (z - a) pairs padded to the longest, n_leg[z - 1]
            width = n_leg[a : a + DEFICIT_CHUNK_ELEMENTS]
            fits = np.arange(1, len(width) + 1) * width <= DEFICIT_CHUNK_ELEMENTS
            z = a + max(1, int(np.count_nonzero(fits)))
            k, s, n = kk[a:z] + k0, ss[a:z], n_leg[a:z]
            a = z
            # (position in trip, pair) layout: a position's gather reads neighbouring scenarios
            # of the same leg row (pairs are in trip-major order), the cumsum runs down axis 0
            pos = np.arange(int(n.max()))[:, None]
            valid = pos < n[None, :]
            legs = first_leg[k][None, :] + np.where(valid, pos, 0)
            e = leg_kwh[legs, s[None, :]].astype(np.float64)  # exact widening
            e[~valid] = 0.0
            c = np.cumsum(e, axis=0)
            s0 = soc_start[k - k0, s]
            frac = (c - cap * (s0 - s_min)) / np.maximum(e, EPS_KWH)
            np.clip(frac, 0.0, 1.0, out=frac)
            frac *= dist[np.where(valid, legs, -1)]
            np.add.at(deficit_km, (trip_block[k - k0], s), frac.sum(axis=0))
            below = valid & (s0 - c / cap < s_min)
            hit = below.any(axis=0)
            j = np.argmax(below, axis=0)
            cross_leg[k[hit] - k0, s[hit]] = legs[j[hit], np.flatnonzero(hit)]
    # first failing leg of each block-scenario whose first failing trip lies in this chunk
    bft = np.asarray(tt.block_first_trip, dtype=np.int64)
    chunk_blocks = np.unique(trip_block)
    sub = first_fail_trip[chunk_blocks]
    bb, sc = np.nonzero(sub >= 0)
    if bb.size:
        k = bft[chunk_blocks[bb]] + sub[bb, sc] - k0
        first_fail_leg[chunk_blocks[bb], sc] = np.where(
            start_below[k, sc], first_leg[k + k0], cross_leg[k, sc]
        )
