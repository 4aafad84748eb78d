"""Spare-bus rescue candidates in time and the simulator's dispatch (formulations/spares.md).

:class:`RescueTable` places the rescue rows of :mod:`~wrbus_opt.simulate.rescue_kernel` in
space and time: the swap location ``l`` (the swap layover's terminal) and the spare's busy
interval ``[start_s, end_s)``, from the swap layover's start to the block's pull-in (both
shifted by the buffer's layover extensions, as the charger intervals of chargers.md are).

:func:`dispatch` is the simulator's rule (``wrbus simulate --plan``, ``--replay-oos`` and the
out-of-sample check): in each scenario, the largest number of failing blocks rescued with at
most ``n_l`` spares of each location busy at once (exact: every block rescuable at its first
candidate when no location is over-subscribed; per location the earliest-end greedy on ``n_l``
identical spares when each block has one candidate location; else a small MILP). The MILP's
rescues of the same plan and scenario are one feasible assignment, so the simulator never
counts more failures than the MILP claims (fleet-mean, joint).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from wrbus_opt.errors import InputError
from wrbus_opt.simulate.occupancy import interval_cliques
from wrbus_opt.simulate.rescue_kernel import RescueRows

if TYPE_CHECKING:
    from wrbus_opt.energy.timetable import Timetable
    from wrbus_opt.simulate.options import MenuLayout


@dataclass(frozen=True, eq=False)
class RescueTable:
    """Rescue candidates ``(R,)``: ``key`` (option index of a menu, or block index of a plan),
    ``scenario`` column, ``location`` (terminal index), busy interval ``start_s``, ``end_s``
    [s] (half-open)."""

    key: np.ndarray
    scenario: np.ndarray
    location: np.ndarray
    start_s: np.ndarray
    end_s: np.ndarray

    def __len__(self) -> int:
        return len(self.key)

    def take(self, idx: np.ndarray) -> RescueTable:
        return RescueTable(*(np.asarray(getattr(self, f))[idx] for f in
                             ("key", "scenario", "location", "start_s", "end_s")))  # fmt: skip

    def columns(self, cols: np.ndarray) -> RescueTable:
        """The rows of scenario columns ``cols`` (in that order), renumbered ``0 ..``."""
        cols = np.asarray(cols, dtype=np.int64)
        new = np.full(int(max(cols.max(initial=-1), self.scenario.max(initial=-1))) + 1, -1,
                      dtype=np.int64)  # fmt: skip
        new[cols] = np.arange(len(cols))
        keep = np.nonzero(new[self.scenario] >= 0)[0]
        t = self.take(keep)
        order = np.lexsort((t.location, new[t.scenario], t.key))
        t = t.take(order)
        return RescueTable(t.key, new[t.scenario], t.location, t.start_s, t.end_s)


def swap_times(tt: Timetable, block: np.ndarray, trip: np.ndarray, buffer_of_block: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """Busy interval ``[start_s, end_s)`` of a spare swapping in at the layover after global
    ``trip`` of ``block``: layover start to the block's last arrival, with the buffer's
    extensions of the earlier layovers (``buffer_of_block`` ``(B,)``)."""
    ext = tt.layover_extension_s(np.asarray(buffer_of_block, float))
    cum = np.cumsum(ext) - ext  # extensions of the trips before k (global cumsum)
    first = np.asarray(tt.block_first_trip, np.int64)
    last = first + np.asarray(tt.block_n_trips, np.int64) - 1
    b, k = np.asarray(block, np.int64), np.asarray(trip, np.int64)
    start = np.asarray(tt.lay_start_s, float)[k] + cum[k] - cum[first[b]]
    last_leg = np.asarray(tt.trip_last_leg, np.int64)[last[b]]
    arrive = (np.asarray(tt.leg_depart_s, float)[last_leg]
              + np.asarray(tt.leg_duration_s, float)[last_leg])  # fmt: skip
    end = arrive + cum[last[b]] - cum[first[b]]
    return start, np.maximum(end, start)


def option_rescue_table(tt: Timetable, layout: MenuLayout,
                        rows: Mapping[Any, RescueRows]) -> RescueTable:  # fmt: skip
    """The rescue candidates of every option of ``layout`` (rows per policy of a menu's
    scoring: option = (block, policy, charging variant))."""
    n_b = len(tt.block_ids)
    parts = []
    for p, pol in enumerate(layout.policies):
        r = rows.get(pol)
        if r is None or not len(r):
            continue
        sel = np.nonzero(layout.option_policy == p)[0]
        n_v = int(layout.charge_kwh[p].shape[0])
        of = np.full((n_v, n_b), -1, dtype=np.int64)
        of[layout.option_variant[sel], layout.option_block[sel]] = sel
        opt = of[r.variant, r.block]
        keep = opt >= 0
        start, end = swap_times(tt, r.block[keep], r.trip[keep], np.full(n_b, float(pol[1])))
        parts.append((opt[keep], r.scenario[keep], np.asarray(tt.lay_terminal)[r.trip[keep]],
                      start, end))  # fmt: skip
    return _table(parts)


def plan_rescue_table(tt: Timetable, rows: RescueRows, buffer_of_block: np.ndarray) -> RescueTable:
    """The rescue candidates of one plan (keyed by block) from its mixed policy's rows."""
    keep = rows.variant == 0
    b, k = rows.block[keep], rows.trip[keep]
    start, end = swap_times(tt, b, k, buffer_of_block)
    return _table([(b, rows.scenario[keep], np.asarray(tt.lay_terminal)[k], start, end)])


def _table(parts: list[tuple]) -> RescueTable:
    if not parts:
        z = np.zeros(0, dtype=np.int64)
        return RescueTable(z, z, z, np.zeros(0), np.zeros(0))
    cols = [np.concatenate([p[i] for p in parts]) for i in range(5)]
    order = np.lexsort((cols[2], cols[1], cols[0]))
    key, scenario, location = (np.asarray(c)[order] for c in cols[:3])
    return RescueTable(key, scenario, location, np.asarray(cols[3], float)[order],
                       np.asarray(cols[4], float)[order])  # fmt: skip


def chosen_rescues(table: RescueTable, choice: np.ndarray) -> RescueTable:
    """The option-keyed rows of the chosen options, re-keyed by block."""
    choice = np.asarray(choice, dtype=np.int64)
    block_of = np.full(int(max(choice.max(initial=-1), table.key.max(initial=-1))) + 1, -1,
                       dtype=np.int64)  # fmt: skip
    block_of[choice] = np.arange(len(choice))
    t = table.take(np.nonzero(block_of[table.key] >= 0)[0])
    return RescueTable(block_of[t.key], t.scenario, t.location, t.start_s, t.end_s)


def _greedy(start: np.ndarray, end: np.ndarray, n: int) -> np.ndarray:
    """Most intervals on ``n`` identical machines: by earliest end, each on the free machine
    that became free last (exact; Carlisle and Lloyd 1995). Returns the chosen mask."""
    free = [-np.inf] * n
    out = np.zeros(len(start), dtype=bool)
    for i in np.lexsort((start, end)):
        best = -1
        for j in range(n):
            if free[j] <= start[i] and (best < 0 or free[j] > free[best]):
                best = j
        if best >= 0:
            free[best] = end[i]
            out[i] = True
    return out


def _overlap(start: np.ndarray, end: np.ndarray) -> int:
    """Largest number of the half-open intervals covering one instant."""
    ev = sorted([(float(a), 1) for a in start] + [(float(z), -1) for z in end])
    cur = best = 0
    for _, d in ev:  # ends (-1) sort before starts at equal times
        cur += d
        best = max(best, cur)
    return best


def _exact(t: RescueTable, counts: Mapping[int, int]) -> np.ndarray:
    """Max-count assignment by a MILP (blocks with several candidate locations)."""
    from scipy.optimize import Bounds, LinearConstraint, milp


    n = len(t)
    rows, rhs = [], []
    for b in np.unique(t.key):
        rows.append(t.key == b)
        rhs.append(1.0)
    for loc in np.unique(t.location):
        idx = np.nonzero(t.location == loc)[0]
        for c in interval_cliques(t.start_s[idx], t.end_s[idx]):
            if len(c) > counts.get(int(loc), 0):
                row = np.zeros(n, dtype=bool)
                row[idx[list(c)]] = True
                rows.append(row)
                rhs.append(float(counts.get(int(loc), 0)))
    a = np.array(rows, dtype=float)
    res = milp(-np.ones(n), constraints=LinearConstraint(a, -np.inf, np.array(rhs)),
               integrality=np.ones(n), bounds=Bounds(0, 1))  # fmt: skip
    if res.x is None:
        raise RuntimeError("spare dispatch: the assignment MILP failed")
    return res.x > 0.5


def dispatch(table: RescueTable, counts: Mapping[int, int], n_blocks: int, n_scenarios: int
             ) -> np.ndarray:  # fmt: skip
    """``(B, S)`` bool: blocks rescued by the ``counts`` spares per location (module
    docstring), from block-keyed candidates (rows of failing blocks only)."""
    out = np.zeros((n_blocks, n_scenarios), dtype=bool)
    have = np.array([counts.get(int(loc), 0) > 0 for loc in table.location], dtype=bool)
    t = table.take(np.nonzero(have)[0]) if len(table) else table
    if not len(t):
        return out
    order = np.argsort(t.scenario, kind="stable")
    t = t.take(order)
    cuts = np.nonzero(np.diff(t.scenario))[0] + 1
    for idx in np.split(np.arange(len(t)), cuts):
        ts = t.take(idx)
        s = int(ts.scenario[0])
        locs = np.unique(ts.location)
        if all(_overlap(ts.start_s[ts.location == loc], ts.end_s[ts.location == loc])
               <= counts[int(loc)] for loc in locs):  # fmt: skip
            out[np.unique(ts.key), s] = True
            continue
        if len(np.unique(ts.key)) == len(ts):  # one candidate location per block
            for loc in locs:
                sel = np.nonzero(ts.location == loc)[0]
                got = _greedy(ts.start_s[sel], ts.end_s[sel], int(counts[int(loc)]))
                out[ts.key[sel[got]], s] = True
            continue
        got = _exact(ts, counts)
        out[ts.key[got], s] = True
    return out


def apply_spares(failed: np.ndarray, table: RescueTable, counts: Mapping[int, int]) -> np.ndarray:
    """``failed`` ``(B, S)`` with the dispatched rescues removed (a rescued block does not
    count as failed)."""
    failed = np.asarray(failed, dtype=bool)
    if not counts or not len(table):
        return failed.copy()
    return failed & ~dispatch(table, counts, failed.shape[0], failed.shape[1])


def counts_from_records(records: Sequence[dict[str, Any]], terminal_ids: Sequence[str],
                        source: Any = "plan.json") -> dict[int, int]:  # fmt: skip
    """``{terminal index: count}`` of plan.json ``spare_buses`` (unknown location: error)."""
    index = {str(t): i for i, t in enumerate(terminal_ids)}
    out: dict[int, int] = {}
    for j, r in enumerate(records):
        loc = str(r["location"])
        if loc not in index:
            raise InputError(source, f"spare_buses[{j}].location",
                             f"terminal {loc!r} is not a terminal of the instance")  # fmt: skip
        out[index[loc]] = out.get(index[loc], 0) + int(r["count"])
    return out
