"""Streamed kernel scoring of option policies on trip-level draws (formulations/menu.md,
"Scoring"; formulations/trips.md).

A :class:`ScoringTask` is one pure, picklable unit: one service day x one contiguous chunk of
blocks x a set of policies. It draws its trips' energies once per heater choice and the
layovers of every policy with the reference generator's own per-day step
(:func:`~wrbus_opt.scenarios.trip_draws.day_trip_draws`), runs the
simulator kernel's SoC recursion on the per-trip energies
(:func:`~wrbus_opt.simulate.kernel.failures`: the flags of ``simulate``, bit for bit) and returns
only packed failure bits and per-block fuel (and, for the extensive formulation, the trip and
layover energies). Random numbers are keyed by (seed, day, draw, trip group), so a task's draws
are exactly its rows and columns of the whole scenario set whatever the chunking, and
:func:`reduce_parts` reassembles them deterministically.

Memory of a task: about :data:`TASK_BYTES_PER_TRIP_DRAW` bytes per (trip, draw) of its day
and chunk; chunks are cut so that this stays within the task budget (default
:data:`SCORING_TASK_BYTES`), independently of the number of workers. No ``(L, S)`` array of
legs x scenarios exists anywhere.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, replace
from datetime import date
from typing import TYPE_CHECKING, Any

import numpy as np

from wrbus_opt.scenarios.trip_draws import spec_tables
from wrbus_opt.simulate.kernel import contiguous_chunks, failures, fuel_by_block

if TYPE_CHECKING:
    from wrbus_opt.energy.context import EnergyContext
    from wrbus_opt.energy.physics.legs import DayWeather
    from wrbus_opt.energy.physics.tables import DayTables
    from wrbus_opt.energy.timetable import Timetable
    from wrbus_opt.parameters import Parameters
    from wrbus_opt.scenarios.spec import ScenarioSpec

MapFn = Callable[[Callable[[Any], Any], Iterable[Any]], Iterable[Any]]
"""``map_fn(score_task, tasks)``: results in task order (builtin :func:`map`, a thread pool's
``map``, a Dask client's ``map`` + ``gather``)."""

SCORING_TASK_BYTES = 3 << 28
"""Memory budget of one :class:`ScoringTask` [bytes] (768 MiB)."""

TASK_BYTES_PER_TRIP_DRAW = 96
"""Working memory of a task per (trip, draw) of its day [bytes]: trip moments, trip and
layover energies, normals and kernel temporaries (float64)."""


@dataclass(frozen=True, eq=False)
class TripDraws:
    """Per-trip draws in the layout the kernel reads.

    ``leg_kwh`` ``(K, S)`` float64: trip energies; ``lay_kwh`` ``(K, S)``; ``leg_fuel_l``,
    ``lay_fuel_l`` ``(B, S)`` [L].
    """

    leg_kwh: np.ndarray
    lay_kwh: np.ndarray
    leg_fuel_l: np.ndarray
    lay_fuel_l: np.ndarray


def kernel_trip_kwh(tt: Timetable, leg_kwh: np.ndarray) -> np.ndarray:
    """``(K, S)`` float64 trip energies of leg-level draws exactly as the kernel sums them."""
    from wrbus_opt.simulate.kernel import trip_sums

    first, last = np.asarray(tt.trip_first_leg), np.asarray(tt.trip_last_leg)
    return trip_sums(leg_kwh, first, last, 0, len(first))


def as_trip_draws(tt: Timetable, draws: Any) -> TripDraws:
    """:class:`TripDraws` of trip-level draws (``trip_kwh``) or of leg-level ones
    (``leg_kwh`` ``(L, S)``, summed as the kernel sums them)."""
    trip = getattr(draws, "trip_kwh", None)
    if trip is None:
        trip = kernel_trip_kwh(tt, draws.leg_kwh)
    return TripDraws(np.asarray(trip, dtype=np.float64), draws.lay_kwh, draws.leg_fuel_l,
                     draws.lay_fuel_l)  # fmt: skip


def score_trip_draws(
    tt: Timetable, draws: TripDraws, charge_kwh: np.ndarray, params: Parameters
) -> tuple[np.ndarray, np.ndarray]:
    """Kernel failure flags ``(V, B, S)`` bool under each charging variant (rows of
    ``charge_kwh``, ``(V, K)``; :func:`~wrbus_opt.simulate.kernel.failures`, the flags of
    ``simulate``) and per-block fuel ``(B, S)`` [L] of one policy's trip draws."""
    n_b, n_s = len(tt.block_first_trip), draws.leg_kwh.shape[1]
    return (failures(tt, draws.leg_kwh, draws.lay_kwh, charge_kwh, params),
            fuel_by_block(draws, n_b, n_s))  # fmt: skip


def policy_vectors(policy: tuple[Any, Any], n_blocks: int) -> tuple[np.ndarray, np.ndarray]:
    """``(heater (B,) bool, buffer (B,) float)`` of a policy (scalars apply to every block)."""
    h, b = policy
    return (np.broadcast_to(np.asarray(h, dtype=bool), (n_blocks,)).copy(),
            np.broadcast_to(np.asarray(b, dtype=float), (n_blocks,)).copy())  # fmt: skip


@dataclass(frozen=True, eq=False)
class ScoringTask:
    """One pure unit of scoring: one day x one block chunk x a set of policies.

    Attributes
    ----------
    ctx : EnergyContext or None
        The whole timetable (the task slices its blocks), the weather of at least the task's
        day, the parameters, the energy model (only used when the context has no tables) and
        the day tables of the task's realisations (made here when None). None only in a light
        task (:func:`engine_map_fn`), whose worker puts the shared context back.
    spec : ScenarioSpec
        The task's day (a one-day restriction of the full spec: same seed, draws and noise).
    column0 : int
        Column of the task's first scenario in the full scenario set.
    blocks : (int, int)
        Block chunk ``b0 .. b1 - 1``.
    policies : tuple of (heater, buffer)
        ``(bool, float)``: applied to every block; or ``(tuple of B bool, tuple of B float)``:
        a per-block (mixed) policy, e.g. one plan's.
    charge_kwh : tuple of numpy.ndarray
        Per policy ``(V, K)`` charging variants of the whole timetable (the same objects for
        every task of a call; the task reads its chunk's columns).
    keep_energies : bool
        Also return trip and layover energies (extensive formulation).
    keep_fuel : bool
        Return per-block fuel (the in-sample menu's fuel cost; the out-of-sample check needs
        failures only: ``(B, S)`` float64 per policy is 1.7 GB at 6,600 blocks x 4,000).
    """

    ctx: EnergyContext | None
    spec: ScenarioSpec
    column0: int
    blocks: tuple[int, int]
    policies: tuple[tuple[Any, Any], ...]
    charge_kwh: tuple[np.ndarray, ...]
    keep_energies: bool = False
    keep_fuel: bool = True

    @property
    def energy(self) -> EnergyContext:
        """The task's context (an error on a light task without it)."""
        if self.ctx is None:
            raise ValueError("a light scoring task has no context (see score_light_task)")
        return self.ctx


@dataclass(frozen=True, eq=False)
class ScoringPart:
    """Result of one :class:`ScoringTask`, per policy (same order as the task's).

    Attributes
    ----------
    column0, n_scenarios : int
        The task's columns ``column0 .. column0 + n_scenarios - 1``.
    block0, n_blocks : int
        The task's blocks.
    policies : tuple
    fail_bits : tuple of numpy.ndarray
        ``(V, B_c, ceil(S_c / 8))`` uint8, :func:`numpy.packbits` of the kernel's ``failed``
        along scenarios.
    fuel_l : tuple of numpy.ndarray or None
        ``(B_c, S_c)`` float64 [L], the kernel's per-block fuel (None unless ``keep_fuel``).
    trip_kwh, lay_kwh : tuple of numpy.ndarray or None
        ``(K_c, S_c)`` float64 [kWh] (``keep_energies`` only).
    """

    column0: int
    n_scenarios: int
    block0: int
    n_blocks: int
    policies: tuple[tuple[Any, Any], ...]
    fail_bits: tuple[np.ndarray, ...]
    fuel_l: tuple[np.ndarray, ...] | None
    trip_kwh: tuple[np.ndarray, ...] | None = None
    lay_kwh: tuple[np.ndarray, ...] | None = None


@dataclass(frozen=True, eq=False)
class TaskBlocks:
    """What a task's runs read of its block range ``blocks = (b0, b1)``: the chunk's context
    ``ctx`` (its ``tt`` the sub-timetable, its ``tables`` the day tables), its trips ``k0:k1``
    of the whole timetable, each policy's ``(heater, buffer)`` vectors and each policy's
    charge plans on those blocks and trips."""

    ctx: EnergyContext
    b0: int
    b1: int
    k0: int
    k1: int
    vecs: list[tuple[np.ndarray, np.ndarray]]
    charges: list[np.ndarray]

    @property
    def tt(self) -> Timetable:
        """The sub-timetable of blocks ``b0 .. b1 - 1``."""
        return self.ctx.tt

    @property
    def tables(self) -> Mapping[date, DayTables]:
        """The day tables of the task's realisations."""
        return self.ctx.tables or {}


def task_blocks(task: ScoringTask) -> TaskBlocks:
    """The :class:`TaskBlocks` of ``task`` (the day tables made when the task carries none)."""
    from wrbus_opt.energy.timetable import block_trip_range, timetable_blocks

    ctx = task.energy
    n_b_all = len(ctx.tt.block_ids)
    b0, b1 = task.blocks
    k0, k1 = block_trip_range(ctx.tt, b0, b1)
    tt = ctx.tt if (b0, b1) == (0, n_b_all) else timetable_blocks(ctx.tt, b0, b1)
    tables = spec_tables(ctx, task.spec)
    vecs = [(h[b0:b1], b[b0:b1])
            for h, b in (policy_vectors(pol, n_b_all) for pol in task.policies)]  # fmt: skip
    charges = [np.ascontiguousarray(np.atleast_2d(c)[:, k0:k1]) for c in task.charge_kwh]
    return TaskBlocks(ctx.with_timetable(tt).with_tables(tables), b0, b1, k0, k1, vecs, charges)


def score_task(task: ScoringTask) -> ScoringPart:
    """Run one :class:`ScoringTask` (pure; importable for remote executors)."""
    from wrbus_opt.scenarios.trip_draws import day_trip_draws

    tb = task_blocks(task)
    spec, params = task.spec, tb.ctx.params
    tt, b0, b1, k0, k1 = tb.tt, tb.b0, tb.b1, tb.k0, tb.k1
    vecs, charges = tb.vecs, tb.charges
    n_p, n_s, n_r = len(vecs), spec.n_scenarios, spec.draws_per_day
    n_k, n_bc = k1 - k0, b1 - b0
    fail = [np.empty((c.shape[0], n_bc, n_s), dtype=bool) for c in charges]
    fuel = [np.empty((n_bc, n_s)) for _ in range(n_p)] if task.keep_fuel else None
    keep = task.keep_energies
    trips = [np.empty((n_k, n_s)) for _ in range(n_p)] if keep else []
    lays = [np.empty((n_k, n_s)) for _ in range(n_p)] if keep else []
    for d, day in enumerate(spec.days):
        cols = slice(d * n_r, (d + 1) * n_r)
        for i, dd in day_trip_draws(tb.ctx, spec, day, vecs, trip0=k0):
            f, fu = score_trip_draws(tt, TripDraws(dd.trip_kwh, dd.lay_kwh, dd.leg_fuel_l,
                                                   dd.lay_fuel_l), charges[i], params)  # fmt: skip
            fail[i][:, :, cols] = f
            if fuel is not None:
                fuel[i][:, cols] = fu
            if keep:
                trips[i][:, cols], lays[i][:, cols] = dd.trip_kwh, dd.lay_kwh
    return ScoringPart(
        column0=int(task.column0), n_scenarios=n_s, block0=b0, n_blocks=n_bc,
        policies=task.policies, fail_bits=tuple(np.packbits(f, axis=-1) for f in fail),
        fuel_l=None if fuel is None else tuple(fuel), trip_kwh=tuple(trips) if keep else None,
        lay_kwh=tuple(lays) if keep else None,
    )  # fmt: skip


def block_chunks(tt: Timetable, draws_per_day: int, task_bytes: int) -> list[tuple[int, int]]:
    """Contiguous block ranges whose trips x draws fit ``task_bytes`` (at least one block).

    Depends only on the timetable, the draws per day and the budget (not on the workers).
    """
    per_chunk = max(1, int(task_bytes) // (TASK_BYTES_PER_TRIP_DRAW * max(1, draws_per_day)))
    return contiguous_chunks(np.asarray(tt.block_n_trips), per_chunk)


def chunk_tasks(
    ctx: EnergyContext,
    spec: ScenarioSpec,
    policies: Sequence[tuple[Any, Any]],
    charge_kwh: Sequence[np.ndarray],
    keep_energies: bool = False,
    task_bytes: int = SCORING_TASK_BYTES,
    keep_fuel: bool = True,
) -> list[ScoringTask]:
    """:class:`ScoringTask` s of explicit policies (see :attr:`ScoringTask.policies`) and their
    ``(V, K)`` charging variants: one per (day, block chunk of :func:`block_chunks`).

    The day tables of ``spec``'s realisations are ``ctx.tables`` or, when the context has
    none, made here once (in the caller's process) and shared by the tasks of each day.
    """
    ctx = ctx.with_tables(spec_tables(ctx, spec))
    chunks = block_chunks(ctx.tt, spec.draws_per_day, task_bytes)
    charges = tuple(np.atleast_2d(np.asarray(c, dtype=np.float64)) for c in charge_kwh)
    tasks = []
    for d, day in enumerate(spec.days):
        one_day = dataclasses.replace(spec, days=(day,))
        day_ctx = ctx.for_days((day,))
        for blocks in chunks:
            tasks.append(ScoringTask(
                ctx=day_ctx, spec=one_day, column0=d * spec.draws_per_day, blocks=blocks,
                policies=tuple(policies), charge_kwh=charges, keep_energies=keep_energies,
                keep_fuel=keep_fuel,
            ))  # fmt: skip
    return tasks


@dataclass(frozen=True, eq=False)
class PolicyScores:
    """Reduced scores of every scored policy on the whole scenario set.

    ``fail`` per policy ``(V, B, S)`` bool; ``fuel_l`` ``(B, S)`` (None when the tasks kept no
    fuel); ``trip_kwh``/``lay_kwh`` ``(K, S)`` float64 or None; all keyed by the policy.
    """

    n_scenarios: int
    fail: dict[Any, np.ndarray]
    fuel_l: dict[Any, np.ndarray] | None
    trip_kwh: dict[Any, np.ndarray] | None = None
    lay_kwh: dict[Any, np.ndarray] | None = None


def slice_scores(scores: PolicyScores, columns: np.ndarray) -> PolicyScores:
    """The scores of the scenario ``columns`` (in that order) of ``scores``, C-contiguous like
    :func:`reduce_parts`' arrays (``v[..., cols]`` alone is not: a row's strided dot product
    with the weights rounds differently, so a sliced menu's ``fuel_l`` and costs would differ
    in the last bit from scoring those columns alone)."""
    cols = np.asarray(columns, dtype=np.int64)

    def cut(d: dict[Any, np.ndarray]) -> dict[Any, np.ndarray]:
        return {k: np.ascontiguousarray(v[..., cols]) for k, v in d.items()}

    def cut_optional(d: dict[Any, np.ndarray] | None) -> dict[Any, np.ndarray] | None:
        return None if d is None else cut(d)

    return PolicyScores(len(cols), cut(scores.fail), cut_optional(scores.fuel_l),
                        cut_optional(scores.trip_kwh), cut_optional(scores.lay_kwh))  # fmt: skip


def present(value: tuple[np.ndarray, ...] | None) -> tuple[np.ndarray, ...]:
    """``value``, which the parts of one reduction all carry (an error if one does not)."""
    if value is None:
        raise ValueError("scoring parts disagree on which arrays they keep")
    return value


def reduce_parts(parts: Iterable[ScoringPart]) -> PolicyScores:
    """Deterministic reduction: parts ordered by (column, block), concatenated along blocks
    within a column range and then along scenarios.

    Raises ``ValueError`` unless the parts tile (scenarios x blocks) exactly once with the
    same policies.
    """
    parts = sorted(parts, key=lambda p: (p.column0, p.block0))
    if not parts:
        raise ValueError("no scoring parts")
    pol = parts[0].policies
    rows: list[list[ScoringPart]] = []
    col = 0
    for p in parts:
        if p.policies != pol:
            raise ValueError("scoring parts do not tile the scenario set")
        if rows and p.column0 == rows[-1][0].column0:
            last = rows[-1][-1]
            if p.block0 != last.block0 + last.n_blocks or p.n_scenarios != last.n_scenarios:
                raise ValueError("scoring parts do not tile the blocks")
            rows[-1].append(p)
            continue
        if p.column0 != col or p.block0 != 0:
            raise ValueError("scoring parts do not tile the scenario set")
        rows.append([p])
        col += p.n_scenarios
    n_blocks = {sum(p.n_blocks for p in r) for r in rows}
    if len(n_blocks) != 1:
        raise ValueError("scoring parts do not tile the blocks")

    def cat(get: Callable[[ScoringPart, int], np.ndarray], block_axis: int, s_axis: int) -> dict:
        return {key: np.concatenate([np.concatenate([get(p, i) for p in r], axis=block_axis)
                                     for r in rows], axis=s_axis)
                for i, key in enumerate(pol)}  # fmt: skip

    fail = cat(lambda p, i: np.unpackbits(p.fail_bits[i], axis=-1, count=p.n_scenarios)
               .astype(bool), 1, 2)  # fmt: skip
    keep = parts[0].trip_kwh is not None
    with_fuel = parts[0].fuel_l is not None
    return PolicyScores(
        n_scenarios=col, fail=fail,
        fuel_l=cat(lambda p, i: present(p.fuel_l)[i], 0, 1) if with_fuel else None,
        trip_kwh=cat(lambda p, i: present(p.trip_kwh)[i], 0, 1) if keep else None,
        lay_kwh=cat(lambda p, i: present(p.lay_kwh)[i], 0, 1) if keep else None,
    )  # fmt: skip


def score_policies(tasks: Sequence[ScoringTask], map_fn: MapFn | None = None) -> PolicyScores:
    """Run ``tasks`` with ``map_fn`` and reduce them (default: the in-process engine, one
    thread per CPU, :func:`wrbus_opt.engine.make_engine`)."""
    if map_fn is None:
        from wrbus_opt.engine import make_engine

        map_fn = make_engine().map
    return reduce_parts(list(map_fn(score_task, list(tasks))))


@dataclass(frozen=True, eq=False)
class ScoringContext:
    """The read-only inputs every :class:`ScoringTask` of one call shares (uploaded once):
    the energy context of all the tasks' days (with their tables) and the charging variants."""

    energy: EnergyContext
    charge_kwh: tuple[np.ndarray, ...]


def _light(task: ScoringTask) -> ScoringTask:
    """``task`` without its shared inputs (what travels per task to a worker: its day, block
    chunk, policies and flags)."""
    return replace(task, ctx=None, charge_kwh=())


def score_light_task(task: ScoringTask, ctx: ScoringContext) -> ScoringPart:
    """:func:`score_task` of a light task with the shared context put back (worker side)."""
    return score_task(replace(task, ctx=ctx.energy.for_days(task.spec.days),
                              charge_kwh=ctx.charge_kwh))  # fmt: skip


def _shared_context(tasks: list[ScoringTask]) -> ScoringContext | None:
    """The context of ``tasks`` when they share it (same objects), else None."""
    first = tasks[0].ctx
    if first is None:
        return None
    same = all(
        t.ctx is not None and t.ctx.tt is first.tt and t.ctx.params is first.params
        and t.ctx.model is first.model and t.charge_kwh is tasks[0].charge_kwh
        and t.ctx.tables is not None
        for t in tasks
    )  # fmt: skip
    if not same:
        return None
    weather: dict[date, DayWeather] = {}
    tables: dict[date, DayTables] = {}
    for t in tasks:
        weather.update(t.energy.weather_by_day)
        tables.update(t.energy.tables or {})
    energy = replace(first, weather_by_day=weather, tables=tables)
    return ScoringContext(energy, tasks[0].charge_kwh)


def engine_map_fn(engine: Any) -> MapFn:
    """A ``map_fn`` running scoring tasks on ``engine`` (:mod:`wrbus_opt.engine`).

    On a cluster the timetable, weather, its tables, parameters, energy model and charging
    variants go to every worker once per call (they are the same objects for every task of a
    call); each task then carries only its day, block chunk and policies. Results come back in
    task order, so the reduction -- and the plan -- is identical to the in-process path.
    """

    def map_fn(fn: Callable, tasks: Any) -> list[Any]:
        tasks = list(tasks)
        if fn is not score_task or not tasks or getattr(engine, "client", None) is None:
            return list(engine.map(fn, tasks))
        ctx = _shared_context(tasks)
        if ctx is None:
            return list(engine.map(fn, tasks))
        return list(engine.map(score_light_task, [_light(t) for t in tasks], shared=ctx))

    return map_fn
