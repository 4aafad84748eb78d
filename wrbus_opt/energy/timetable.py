"""NumPy view of an instance's timetable: blocks, trips, legs and layovers as flat arrays.

Built once per instance; the leg-energy function, the scenario generator, the simulator and the
optimiser all index these arrays. Legs are in (block, leg_seq) order, trips in (block,
trip_seq) order; ``trip_first_leg``/``trip_last_leg`` and ``block_first_trip``/
``block_n_trips`` are CSR offsets. A deadhead leg belongs to the trip it follows.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from wrbus_opt.errors import InputError

LEG_KINDS = ("revenue", "deadhead")


@dataclass(frozen=True, eq=False)
class Timetable:
    """Flat arrays of one instance's timetable (see CONTRACTS.md).

    Attributes
    ----------
    block_ids : numpy.ndarray (B,) str
    leg_block, leg_trip : numpy.ndarray (L,) int
        Block index and global trip index of each leg.
    trip_block : numpy.ndarray (K,) int
    trip_first_leg, trip_last_leg : numpy.ndarray (K,) int
        First and last (inclusive) leg of each trip; deadheads belong to the trip they follow.
    block_first_trip, block_n_trips : numpy.ndarray (B,) int
    leg_distance_km : numpy.ndarray (L,) [km]
    leg_duration_s, leg_dwell_s, leg_depart_s : numpy.ndarray (L,) [s]
        Running time, dwell at the arrival stop, departure (s after service-day midnight).
    leg_is_deadhead : numpy.ndarray (L,) bool
    lay_after_trip : numpy.ndarray (K,) bool
        A layover follows trip k (never for the last trip of a block).
    lay_duration_s, lay_start_s : numpy.ndarray (K,) [s]
        0 where there is no layover.
    lay_terminal : numpy.ndarray (K,) int
        Index into ``terminal_ids``; -1 where there is no layover.
    terminal_ids : numpy.ndarray (T,) str
    trip_running_s : numpy.ndarray (K,) [s]
        Scheduled running time of trip k (first departure to last arrival of the trip).
    """

    block_ids: np.ndarray
    leg_block: np.ndarray
    leg_trip: np.ndarray
    trip_block: np.ndarray
    trip_first_leg: np.ndarray
    trip_last_leg: np.ndarray
    block_first_trip: np.ndarray
    block_n_trips: np.ndarray
    leg_distance_km: np.ndarray
    leg_duration_s: np.ndarray
    leg_dwell_s: np.ndarray
    leg_depart_s: np.ndarray
    leg_is_deadhead: np.ndarray
    lay_after_trip: np.ndarray
    lay_duration_s: np.ndarray
    lay_start_s: np.ndarray
    lay_terminal: np.ndarray
    terminal_ids: np.ndarray
    trip_running_s: np.ndarray

    @property
    def n_blocks(self) -> int:
        """``B``."""
        return len(self.block_ids)

    @property
    def n_trips(self) -> int:
        """``K``."""
        return len(self.trip_block)

    @property
    def block_span_s(self) -> np.ndarray:
        """``(B,)`` [s] from each block's first departure to its last arrival (pull-out to
        pull-in, deadheads included)."""
        first = np.asarray(self.trip_first_leg)[np.asarray(self.block_first_trip)]
        last = np.asarray(self.trip_last_leg)[np.asarray(self.block_first_trip)
                                             + np.asarray(self.block_n_trips) - 1]  # fmt: skip
        dep = np.asarray(self.leg_depart_s, dtype=float)
        return dep[last] + np.asarray(self.leg_duration_s, dtype=float)[last] - dep[first]

    @property
    def n_legs(self) -> int:
        """``L``."""
        return len(self.leg_block)

    def layover_extension_s(self, buffer: Any, trips: slice = slice(None)) -> np.ndarray:
        """How much a schedule buffer lengthens the layover after each trip [s].

        ``(buffer_b - 1) trip_running_s[k]`` for trip ``k`` of block ``b`` where a layover
        follows it, 0 elsewhere (paper: the buffer lengthens layovers in proportion to the
        running time before them).

        Parameters
        ----------
        buffer : numpy.ndarray (B,) or float [1]
            Buffer factor ``>= 1`` of each block, or one factor for the blocks of ``trips``.
        trips : slice
            The trips to return (default all ``K``).

        Returns
        -------
        numpy.ndarray (len(trips),) float64 [s]
        """
        buf = np.asarray(buffer, dtype=np.float64)
        per_trip = buf if buf.ndim == 0 else buf[self.trip_block[trips]]
        ext = (per_trip - 1.0) * self.trip_running_s[trips]
        return np.where(self.lay_after_trip[trips], ext, 0.0)

    def buffered_layover_s(self, buffer: Any, trips: slice = slice(None)) -> np.ndarray:
        """Layover duration after each trip under schedule buffers [s].

        ``lay_duration_s[k] + (buffer_b - 1) trip_running_s[k]`` where a layover follows trip
        ``k`` (block ``b``), 0 elsewhere; arguments as in :meth:`layover_extension_s`.
        """
        ext = self.layover_extension_s(buffer, trips)
        return np.where(self.lay_after_trip[trips], self.lay_duration_s[trips] + ext, 0.0)


def _first(mask: np.ndarray) -> int:
    return int(np.flatnonzero(mask)[0])


def _trip_keys(block_idx: np.ndarray, trip_seq: np.ndarray, width: int) -> np.ndarray:
    return block_idx.astype(np.int64) * width + trip_seq.astype(np.int64)


def timetable_from_tables(
    blocks: pd.DataFrame,
    trips: pd.DataFrame,
    legs: pd.DataFrame,
    layovers: pd.DataFrame,
    terminals: pd.DataFrame,
    source: str | Path | None = None,
) -> Timetable:
    """Build a :class:`Timetable` from instance tables (columns of ``TABLE_COLUMNS``).

    Raises
    ------
    InputError
        A leg or layover names a trip that does not exist, the legs of a trip are not
        contiguous, a trip has no legs, a layover follows the last trip of its block, or a
        leg kind is unknown.
    """
    src = Path(source) if source is not None else None

    def where(table: str) -> str | Path:
        return (src / f"{table}.parquet") if src is not None else table

    block_ids = np.array(sorted(blocks["block_id"].astype(str).unique()), dtype=str)
    bindex = pd.Index(block_ids)
    n_blocks = len(block_ids)

    tr_block = bindex.get_indexer(trips["block_id"].astype(str))
    if (tr_block < 0).any():
        raise InputError(where("trips"), f"row {_first(tr_block < 0)}, block_id", "not in blocks")
    tr_seq = trips["trip_seq"].to_numpy(dtype=np.int64)
    order = np.lexsort((tr_seq, tr_block))
    tr_block, tr_seq = tr_block[order], tr_seq[order]
    trips_sorted = trips.iloc[order]
    width = int(max(tr_seq.max(initial=0), legs["trip_seq"].max() if len(legs) else 0)) + 2
    tkeys = _trip_keys(tr_block, tr_seq, width)
    if len(np.unique(tkeys)) != len(tkeys):
        raise InputError(where("trips"), "block_id, trip_seq", "duplicate (block_id, trip_seq)")
    tindex = pd.Index(tkeys)
    n_trips = len(tkeys)
    running = trips_sorted["end_s"].to_numpy(float) - trips_sorted["start_s"].to_numpy(float)
    if (running < 0).any():
        raise InputError(where("trips"), f"row {int(order[_first(running < 0)])}, end_s",
                         "expected end_s >= start_s")  # fmt: skip
    block_n_trips = np.bincount(tr_block, minlength=n_blocks).astype(np.int64)
    block_first_trip = np.concatenate([[0], np.cumsum(block_n_trips)[:-1]]).astype(np.int64)

    lg_block = bindex.get_indexer(legs["block_id"].astype(str))
    if (lg_block < 0).any():
        raise InputError(where("legs"), f"row {_first(lg_block < 0)}, block_id", "not in blocks")
    lorder = np.lexsort((legs["leg_seq"].to_numpy(np.int64), lg_block))
    lg = legs.iloc[lorder]
    lg_block = lg_block[lorder]
    kind = lg["kind"].astype(str).to_numpy()
    bad_kind = ~np.isin(kind, LEG_KINDS)
    if bad_kind.any():
        raise InputError(where("legs"), f"row {int(lorder[_first(bad_kind)])}, kind",
                         f"expected one of {LEG_KINDS}, got {kind[_first(bad_kind)]!r}")  # fmt: skip
    leg_trip = tindex.get_indexer(_trip_keys(lg_block, lg["trip_seq"].to_numpy(np.int64), width))
    if (leg_trip < 0).any():
        raise InputError(where("legs"), f"row {int(lorder[_first(leg_trip < 0)])}, trip_seq",
                         "no such trip of that block in trips.parquet")  # fmt: skip
    if (np.diff(leg_trip) < 0).any():
        i = _first(np.diff(leg_trip) < 0) + 1
        raise InputError(where("legs"), f"row {int(lorder[i])}, trip_seq",
                         "legs of a trip must be contiguous and in trip order")  # fmt: skip
    ks = np.arange(n_trips)
    first = np.searchsorted(leg_trip, ks, side="left").astype(np.int64)
    last = (np.searchsorted(leg_trip, ks, side="right") - 1).astype(np.int64)
    if (last < first).any():
        k = _first(last < first)
        raise InputError(where("trips"), f"trip {trips_sorted['trip_id'].iloc[k]!r}", "has no legs")

    terminal_ids = terminals["terminal_id"].astype(str).to_numpy().astype(str)
    lay_after = np.zeros(n_trips, dtype=bool)
    lay_duration = np.zeros(n_trips)
    lay_start = np.zeros(n_trips)
    lay_terminal = np.full(n_trips, -1, dtype=np.int64)
    if len(layovers):
        ly_block = bindex.get_indexer(layovers["block_id"].astype(str))
        ly_k = tindex.get_indexer(
            _trip_keys(ly_block, layovers["after_trip_seq"].to_numpy(np.int64), width)
        )
        ly_k[ly_block < 0] = -1
        if (ly_k < 0).any():
            raise InputError(where("layovers"), f"row {_first(ly_k < 0)}, after_trip_seq",
                             "no such trip of that block")  # fmt: skip
        last_trip = (ly_k + 1 >= n_trips) | (
            tr_block[np.minimum(ly_k + 1, n_trips - 1)] != ly_block
        )
        if last_trip.any():
            raise InputError(where("layovers"), f"row {_first(last_trip)}, after_trip_seq",
                             "a layover cannot follow the last trip of a block")  # fmt: skip
        if len(np.unique(ly_k)) != len(ly_k):
            raise InputError(where("layovers"), "block_id, after_trip_seq", "duplicate layover")
        term = pd.Index(terminal_ids).get_indexer(layovers["terminal_id"].astype(str))
        if (term < 0).any():
            raise InputError(where("layovers"), f"row {_first(term < 0)}, terminal_id",
                             "not in terminals")  # fmt: skip
        dur = layovers["duration_s"].to_numpy(float)
        if not (dur >= 0).all():
            raise InputError(where("layovers"), f"row {_first(~(dur >= 0))}, duration_s",
                             "expected a value >= 0")  # fmt: skip
        lay_after[ly_k] = True
        lay_duration[ly_k] = dur
        lay_start[ly_k] = layovers["start_s"].to_numpy(float)
        lay_terminal[ly_k] = term

    return Timetable(
        block_ids=block_ids,
        leg_block=lg_block.astype(np.int64),
        leg_trip=leg_trip.astype(np.int64),
        trip_block=tr_block.astype(np.int64),
        trip_first_leg=first,
        trip_last_leg=last,
        block_first_trip=block_first_trip,
        block_n_trips=block_n_trips,
        leg_distance_km=lg["distance_km"].to_numpy(float),
        leg_duration_s=lg["duration_s"].to_numpy(float),
        leg_dwell_s=lg["dwell_s"].to_numpy(float),
        leg_depart_s=lg["depart_s"].to_numpy(float),
        leg_is_deadhead=kind == "deadhead",
        lay_after_trip=lay_after,
        lay_duration_s=lay_duration,
        lay_start_s=lay_start,
        lay_terminal=lay_terminal,
        terminal_ids=terminal_ids,
        trip_running_s=running,
    )


def timetable_from_instance(inst: Any) -> Timetable:
    """The :class:`Timetable` of a loaded :class:`~wrbus_opt.instance.Instance`."""
    return timetable_from_tables(
        inst.blocks, inst.trips, inst.legs, inst.layovers, inst.terminals, source=inst.path
    )


def block_trip_range(tt: Timetable, b0: int, b1: int) -> tuple[int, int]:
    """``(k0, k1)``: the trips of blocks ``b0 .. b1 - 1`` are ``k0 .. k1 - 1``."""
    n_b = len(tt.block_ids)
    if not (0 <= b0 < b1 <= n_b):
        raise InputError("timetable", "blocks", f"expected 0 <= b0 < b1 <= {n_b}, got {b0}, {b1}")
    first, n = np.asarray(tt.block_first_trip), np.asarray(tt.block_n_trips)
    return int(first[b0]), int(first[b1 - 1] + n[b1 - 1])


def timetable_blocks(tt: Timetable, b0: int, b1: int) -> Timetable:
    """The timetable of blocks ``b0 .. b1 - 1`` (``0 <= b0 < b1 <= B``), re-indexed from 0.

    Legs and trips are contiguous per block, so every array is a slice (offsets shifted);
    terminals keep the full ``terminal_ids`` and their indices.
    """
    k0, k1 = block_trip_range(tt, b0, b1)
    l0, l1 = int(tt.trip_first_leg[k0]), int(tt.trip_last_leg[k1 - 1]) + 1
    legs, trips = slice(l0, l1), slice(k0, k1)
    return Timetable(
        block_ids=tt.block_ids[b0:b1],
        leg_block=tt.leg_block[legs] - b0,
        leg_trip=tt.leg_trip[legs] - k0,
        trip_block=tt.trip_block[trips] - b0,
        trip_first_leg=tt.trip_first_leg[trips] - l0,
        trip_last_leg=tt.trip_last_leg[trips] - l0,
        block_first_trip=tt.block_first_trip[b0:b1] - k0,
        block_n_trips=tt.block_n_trips[b0:b1],
        leg_distance_km=tt.leg_distance_km[legs],
        leg_duration_s=tt.leg_duration_s[legs],
        leg_dwell_s=tt.leg_dwell_s[legs],
        leg_depart_s=tt.leg_depart_s[legs],
        leg_is_deadhead=tt.leg_is_deadhead[legs],
        lay_after_trip=tt.lay_after_trip[trips],
        lay_duration_s=tt.lay_duration_s[trips],
        lay_start_s=tt.lay_start_s[trips],
        lay_terminal=tt.lay_terminal[trips],
        terminal_ids=tt.terminal_ids,
        trip_running_s=tt.trip_running_s[trips],
    )
