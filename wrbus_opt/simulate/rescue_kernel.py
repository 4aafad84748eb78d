"""Which failing blocks a spare bus can rescue, per scenario (formulations/spares.md).

A spare bus stationed at a location ``l`` (a terminal of ``tt.lay_terminal``) takes over a
block's remaining trips at a layover there. For a block that fails in a scenario (the kernel's
first trip ending below ``s_min``, :func:`first_failures`), the candidate swaps are, per
location, the *latest* layover at ``l`` strictly before the failing trip whose buffered duration
is at least ``spare_swap_s``. The rescue is feasible if the spare -- leaving the depot at the
block's depot start SoC (:func:`~wrbus_opt.simulate.depot.depot_start_soc`), without a
fuel-fired heater and **without charging** (conservative: spares never occupy a charger) --
runs every remaining layover (the swap layover included) and trip of that scenario without
ending a trip below ``s_min``. The spare's energies are the same scenario draws of the policy
``(heater off, the block's buffer)`` (common random numbers: block ``b``'s energies depend
only on its own heater and buffer).

:class:`RescueTask` wraps a :class:`~wrbus_opt.simulate.scoring.ScoringTask` (same day, block
chunk and policies) and :func:`rescue_task` returns, per policy, the sparse
:class:`RescueRows` ``(variant, block, scenario, swap trip)`` of its rescuable failures. It runs
only when spares are on, so default runs are unchanged.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numba import njit

from wrbus_opt.scenarios.trip_draws import spec_tables
from wrbus_opt.simulate.depot import depot_start_soc
from wrbus_opt.simulate.kernel_failures import first_failures

if TYPE_CHECKING:
    from wrbus_opt.energy.timetable import Timetable
    from wrbus_opt.parameters import Parameters


@njit(cache=True, nogil=True)
def _spare_completes(k, last, s, trip_kwh, lay_kwh, has_lay, cap, s_min, s0):
    """A spare at ``s0`` taking over at the layover after trip ``k`` runs that layover and
    trips ``k + 1 .. last`` (with their layovers) of scenario ``s`` without charging."""
    x = s0 - lay_kwh[k, s] / cap
    for j in range(k + 1, last + 1):
        x = x - trip_kwh[j, s] / cap
        if x < s_min:
            return False
        if has_lay[j]:
            x = x - lay_kwh[j, s] / cap
    return True


@njit(cache=True, nogil=True)
def _rescue_kernel(first, first_trip, n_trips, has_lay, lay_ok, lay_term, n_term, spare_trip,
                   spare_lay, cap, s_min, s_start, fill, out_v, out_b, out_s, out_k):  # fmt: skip
    """Count (``fill`` False) or write the rows ``(v, b, s, k)``: per failing ``(v, b, s)`` and
    location, the latest eligible layover ``k`` before the failing trip whose spare completes."""
    stamp = np.full(n_term, -1, dtype=np.int64)
    tag = 0
    n = 0
    for v in range(first.shape[0]):
        for b in range(first.shape[1]):
            k0 = first_trip[b]
            last = k0 + n_trips[b] - 1
            for s in range(first.shape[2]):
                p = first[v, b, s]
                if p <= 0:
                    continue
                tag += 1
                for k in range(k0 + p - 1, k0 - 1, -1):
                    t = lay_term[k]
                    if not has_lay[k] or not lay_ok[k] or t < 0 or stamp[t] == tag:
                        continue
                    stamp[t] = tag
                    if _spare_completes(k, last, s, spare_trip, spare_lay, has_lay, cap, s_min,
                                        s_start[b]):  # fmt: skip
                        if fill:
                            out_v[n], out_b[n], out_s[n], out_k[n] = v, b, s, k
                        n += 1
    return n


@dataclass(frozen=True, eq=False)
class RescueRows:
    """Rescuable failures of one policy: ``(R,)`` int64 charging variant, block, scenario
    column and the global trip whose following layover is the swap."""

    variant: np.ndarray
    block: np.ndarray
    scenario: np.ndarray
    trip: np.ndarray

    @staticmethod
    def empty() -> RescueRows:
        z = np.zeros(0, dtype=np.int64)
        return RescueRows(z, z, z, z)

    def __len__(self) -> int:
        return len(self.block)


def rescue_rows(tt: Timetable, trip_kwh: np.ndarray, lay_kwh: np.ndarray, charge_kwh: np.ndarray,
                spare_trip_kwh: np.ndarray, spare_lay_kwh: np.ndarray, buffer: np.ndarray,
                params: Parameters, spare_params: Parameters | None = None) -> RescueRows:  # fmt: skip
    """:class:`RescueRows` (indices local to ``tt``) of one policy's draws ``trip_kwh``,
    ``lay_kwh`` ``(K, S)`` under charging variants ``charge_kwh`` ``(V, K)``, with the spare's
    draws ``spare_*`` (heater off, same ``buffer`` ``(B,)``). ``params``: the failing bus's
    (its pack bounds the recursion); ``spare_params``: the spare's pack, ``soc_min`` and depot
    start (default ``params``; with ``--bus-types`` the reference type's)."""
    first = first_failures(tt, trip_kwh, lay_kwh, charge_kwh, params)
    sp = params if spare_params is None else spare_params
    lay_ok = np.asarray(tt.buffered_layover_s(np.asarray(buffer, float)) >= float(
        params.spare_swap_s), dtype=bool)  # fmt: skip
    args = (
        first, np.asarray(tt.block_first_trip, np.int64), np.asarray(tt.block_n_trips, np.int64),
        np.asarray(tt.lay_after_trip, bool), lay_ok, np.asarray(tt.lay_terminal, np.int64),
        max(1, len(tt.terminal_ids)), np.ascontiguousarray(spare_trip_kwh, dtype=np.float64),
        np.ascontiguousarray(spare_lay_kwh, dtype=np.float64), float(sp.battery_usable_kwh),
        float(sp.soc_min),
        np.ascontiguousarray(depot_start_soc(tt.block_span_s, sp), dtype=np.float64),
    )  # fmt: skip
    z = np.zeros(0, dtype=np.int64)
    n = _rescue_kernel(*args, False, z, z, z, z)
    out = [np.empty(n, dtype=np.int64) for _ in range(4)]
    _rescue_kernel(*args, True, *out)
    return RescueRows(*out)


@dataclass(frozen=True, eq=False)
class RescueTask:
    """A scoring task (:class:`~wrbus_opt.simulate.scoring.ScoringTask`) whose rescue rows are
    wanted instead of its failure bits. ``spare_params``: the spare's parameters when they are
    not the task's (``--bus-types``: a spare is the reference type; None: the task's)."""

    task: Any
    spare_params: Parameters | None = None


@dataclass(frozen=True, eq=False)
class RescuePart:
    """Result of one :class:`RescueTask`: per policy of the task, rows with global block and
    trip indices and global scenario columns."""

    policies: tuple[Any, ...]
    rows: tuple[RescueRows, ...]


def rescue_task(rt: RescueTask) -> RescuePart:
    """Run one :class:`RescueTask` (pure; draws as :func:`~wrbus_opt.simulate.scoring.
    score_task` draws them, plus the heater-off draws of each policy's buffers)."""
    from wrbus_opt.scenarios.trip_draws import day_trip_draws
    from wrbus_opt.simulate.scoring import task_blocks

    task = rt.task
    tb = task_blocks(task)
    spec, params = task.spec, tb.ctx.params
    tt, b0, k0 = tb.tt, tb.b0, tb.k0
    vecs, charges = tb.vecs, tb.charges
    spare_index: list[int] = []
    draws = list(vecs)
    for _, buf in vecs:  # the spare's policy: heater off, the same buffers
        key = (np.zeros(len(buf), bool), buf)
        j = next((i for i, (h, u) in enumerate(draws)
                  if not h.any() and np.array_equal(u, buf)), -1)  # fmt: skip
        if j < 0:
            j = len(draws)
            draws.append(key)
        spare_index.append(j)
    n_r = spec.draws_per_day
    parts: list[list[RescueRows]] = [[] for _ in vecs]
    spare_p = rt.spare_params
    spare_ctx = None
    if spare_p is not None:  # the tables depend on the cabin heat source only, not the pack
        spare_ctx = tb.ctx.with_params(spare_p)
        same = int(spare_p.cabin_heater_mode) == int(params.cabin_heater_mode)
        spare_ctx = spare_ctx.with_tables(tb.ctx.tables if same else spec_tables(spare_ctx, spec))
    for d, day in enumerate(spec.days):
        got = {i: (dd.trip_kwh, dd.lay_kwh) for i, dd in day_trip_draws(
            tb.ctx, spec, day, draws, trip0=k0)}  # fmt: skip
        spare_got = got
        if spare_ctx is not None:  # the spare's own draws (same streams) under its parameters
            want = sorted(set(spare_index))
            spare_got = {want[i]: (dd.trip_kwh, dd.lay_kwh) for i, dd in day_trip_draws(
                spare_ctx, spec, day, [draws[j] for j in want], trip0=k0)}  # fmt: skip
        for i in range(len(vecs)):
            sp = spare_got[spare_index[i]]
            r = rescue_rows(tt, got[i][0], got[i][1], charges[i], sp[0], sp[1], vecs[i][1],
                            params, spare_p)  # fmt: skip
            parts[i].append(RescueRows(r.variant, r.block + b0, r.scenario + task.column0 + d * n_r,
                                       r.trip + k0))  # fmt: skip
    return RescuePart(tuple(task.policies), tuple(concat_rows(p) for p in parts))


def concat_rows(rows: Sequence[RescueRows]) -> RescueRows:
    """Rows of several parts, sorted by (variant, block, scenario, trip) (deterministic)."""
    if not rows:
        return RescueRows.empty()
    cols = [np.concatenate([getattr(r, f) for r in rows]) for f in
            ("variant", "block", "scenario", "trip")]  # fmt: skip
    order = np.lexsort(cols[::-1])
    return RescueRows(*(c[order] for c in cols))


def reduce_rescues(parts: Iterable[RescuePart]) -> dict[Any, RescueRows]:
    """Rows per policy over every part."""
    by: dict[Any, list[RescueRows]] = {}
    for p in parts:
        for pol, r in zip(p.policies, p.rows, strict=True):
            by.setdefault(pol, []).append(r)
    return {k: concat_rows(v) for k, v in by.items()}


def run_rescue_tasks(tasks: Sequence[Any], map_fn: Any = None,
                     spare_params: Parameters | None = None) -> dict[Any, RescueRows]:  # fmt: skip
    """:func:`rescue_task` of every scoring task (``map_fn`` default: the in-process engine,
    as :func:`~wrbus_opt.simulate.scoring.score_policies`); ``spare_params``: the spare's
    parameters (None: each task's own)."""
    if map_fn is None:
        from wrbus_opt.engine import make_engine

        map_fn = make_engine().map
    return reduce_rescues(list(map_fn(rescue_task, [RescueTask(t, spare_params)
                                                    for t in tasks])))  # fmt: skip
