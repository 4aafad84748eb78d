"""Option enumeration and scoring with the simulator kernel (formulations/menu.md, "Options").

Every option of a block is scored by :func:`wrbus_opt.simulate.kernel.simulate` on the
scenario draws of its (heater, buffer) policy applied to every block (blocks are independent
and the draws use common random numbers, so block ``b``'s energies depend only on its own
heater and buffer), once per charging variant (no charging; charging at every eligible
terminal; or, with siting, the ``j``-th terminal subset of every block). The optimiser never
re-implements the SoC recursion.

Streaming (:func:`scoring_tasks`, :func:`score_task`, :func:`reduce_parts`): the scenarios are
cut into chunks of whole days (random streams are keyed by ``(seed, day, draw)``, so a chunk's
draws are exactly its columns of the full set); a :class:`ScoringTask` generates its chunk's
random numbers once, draws the legs once per heater choice (leg energies do not depend on the
buffer), the layovers of the other buffer levels (:func:`~wrbus_opt.scenarios.draw_layovers`),
and runs
the kernel on per-trip energies (:func:`trip_timetable`: the kernel's trip sums, one "leg" per
trip, so its failure flags are those of the leg-level run). It returns only the packed failure
bits and per-block fuel; no ``(L, S)`` array of the whole scenario set is ever held. Tasks are
pure and picklable and are run by a ``map_fn`` (builtin :func:`map` by default).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, replace
from datetime import date
from itertools import combinations
from typing import Any

import numpy as np

from wrbus_opt.optimise.cost import cost_rates, option_cost_usd_per_day
from wrbus_opt.optimise.extensive import OptionEnergies
from wrbus_opt.optimise.menu import Menu
from wrbus_opt.simulate.kernel import ChargePlan, charge_plan, simulate, trip_sums

DrawFn = Callable[[np.ndarray, np.ndarray], Any]
"""``draw_fn(heater (B,) bool, buffer (B,) float) -> ScenarioDraws`` on fixed scenarios."""

MapFn = Callable[[Callable[[Any], Any], Iterable[Any]], Iterable[Any]]
"""``map_fn(score_task, tasks)``: results in task order (builtin :func:`map`, a thread pool's
``map``, a Dask client's ``map`` + ``gather``)."""

SCORING_TASK_BYTES = 3 << 28
"""Memory budget of one :class:`ScoringTask` [bytes] (random numbers, one heater's leg draws
and their trip sums; see :func:`task_bytes_per_day`): 768 MiB, one Durham out-of-sample day
(0.57 GB) or all eight in-sample days (0.46 GB). Larger tasks run days in threads, which on
Durham with the Sci-ML model gains nothing measurable on 2 cores."""


@dataclass(frozen=True)
class OptionSpace:
    """Which options are enumerated per block.

    Attributes
    ----------
    buffer_levels : tuple of float
        Buffer levels [1] (default 1.0, 1.05, 1.1, 1.2).
    heater_choices : tuple of bool
    site_chargers : bool
        Options also fix the subset of the block's eligible terminals it charges at.
    max_terminal_subsets : int
        Cap on subsets per block (see :func:`terminal_subsets`).
    """

    buffer_levels: tuple[float, ...] = (1.0, 1.05, 1.1, 1.2)
    heater_choices: tuple[bool, ...] = (False, True)
    site_chargers: bool = False
    max_terminal_subsets: int = 8


def terminal_subsets(terminals: tuple[int, ...], cap: int) -> list[tuple[int, ...]]:
    """Non-empty charging subsets of a block's eligible terminals, at most ``cap``.

    All ``2^n - 1`` subsets when that fits; otherwise the full set, then every single
    terminal, then every "all but one", then pairs, in that order, until ``cap``.
    """
    terms = tuple(sorted(terminals))
    n = len(terms)
    if n == 0:
        return []
    if 2**n - 1 <= cap:
        return [c for r in range(n, 0, -1) for c in combinations(terms, r)]
    order = [terms] + [(t,) for t in terms] + list(combinations(terms, n - 1))
    order += list(combinations(terms, 2))
    out: list[tuple[int, ...]] = []
    for c in order:
        if c not in out:
            out.append(c)
        if len(out) >= cap:
            break
    return out


def masked_plan(
    tt: Any, plan: ChargePlan, block_terminals: list[tuple[int, ...] | None]
) -> ChargePlan:
    """The kernel's plan with each block's layovers outside its terminal subset zeroed
    (``None``: the block does not charge)."""
    term = np.asarray(tt.lay_terminal)
    trip_block = np.asarray(tt.trip_block)
    keep = np.zeros(len(term), dtype=bool)
    for b, ts in enumerate(block_terminals):
        if ts:
            keep |= (trip_block == b) & np.isin(term, list(ts))
    return ChargePlan(charge_kwh=np.where(keep, plan.charge_kwh, 0.0))


def option_intervals(
    tt: Any, b: int, buffer: float, charge_kwh: np.ndarray, terminals: tuple[int, ...]
) -> list[tuple[int, float, float]]:
    """Charger-occupancy intervals ``(terminal, start_s, end_s)`` of block ``b``'s charging
    layovers under a buffer level (chargers.md).

    The layover after trip ``k`` lasts ``duration + (buffer-1) running_k``; later trips slide
    by the extensions of the earlier layovers; the bus holds the charger the whole layover.
    """
    k0, n_k = int(tt.block_first_trip[b]), int(tt.block_n_trips[b])
    out: list[tuple[int, float, float]] = []
    shift = 0.0
    for k in range(k0, k0 + n_k):
        extra = (buffer - 1.0) * float(tt.trip_running_s[k]) if tt.lay_after_trip[k] else 0.0
        t = int(tt.lay_terminal[k])
        if charge_kwh[k] > 0 and t in terminals:
            start = float(tt.lay_start_s[k]) + shift
            out.append((t, start, start + float(tt.lay_duration_s[k]) + extra))
        shift += extra
    return out


def _trip_energy(tt: Any, draws: Any) -> np.ndarray:
    """``(K, S)`` float64 per-trip energy: ``reduceat`` of the leg draws (extensive model)."""
    return np.add.reduceat(
        np.asarray(draws.leg_kwh), np.asarray(tt.trip_first_leg), axis=0, dtype=np.float64
    )


@dataclass(frozen=True)
class MenuLayout:
    """Which options exist and which kernel run scores each (no scenario data).

    Attributes
    ----------
    policies : tuple of (bool, float)
        ``(heater, buffer)`` pairs, each applied to every block in one draw.
    charge_kwh : tuple of numpy.ndarray
        Per policy ``(V, K)`` float64 [kWh]: row 0 no charging, row ``1 + j`` the ``j``-th
        terminal subset of every block (:func:`masked_plan`).
    option_block, option_policy, option_variant : numpy.ndarray
        ``(N,)`` int: block, policy and charging variant (row of ``charge_kwh``) of option
        ``o``; options sorted by (block, OC, heater, buffer, terminals).
    opportunity_charging, heater : numpy.ndarray
        ``(N,)`` bool.
    buffer : numpy.ndarray
        ``(N,)`` float [1].
    option_terminals : tuple of tuple of int
    option_intervals : tuple of list of (int, float, float)
        Charger-occupancy intervals of each option (:func:`option_intervals`).
    """

    policies: tuple[tuple[bool, float], ...]
    charge_kwh: tuple[np.ndarray, ...]
    option_block: np.ndarray
    option_policy: np.ndarray
    option_variant: np.ndarray
    opportunity_charging: np.ndarray
    heater: np.ndarray
    buffer: np.ndarray
    option_terminals: tuple[tuple[int, ...], ...]
    option_intervals: tuple[list[tuple[int, float, float]], ...]

    @property
    def n_options(self) -> int:
        return len(self.option_block)


def menu_layout(tt: Any, params: Any, space: OptionSpace = OptionSpace()) -> MenuLayout:
    """Enumerate every block's options (menu.md, "Options") and their scoring runs."""
    n_b = len(tt.block_ids)
    first_trip = np.asarray(tt.block_first_trip)
    n_trips = np.asarray(tt.block_n_trips)
    ones, zeros = np.ones(n_b, bool), np.zeros(n_b, bool)
    # eligible terminals per block: any layover the kernel would charge at the largest buffer
    full = charge_plan(tt, params, ones, np.full(n_b, max(space.buffer_levels)))
    elig = [
        tuple(sorted({int(tt.lay_terminal[k]) for k in range(first_trip[b], first_trip[b] + n_trips[b])
                      if full.charge_kwh[k] > 0}))
        for b in range(n_b)
    ]  # fmt: skip
    if space.site_chargers:
        subsets = [terminal_subsets(e, space.max_terminal_subsets) for e in elig]
    else:
        subsets = [[e] if e else [] for e in elig]
    n_sub = max((len(s) for s in subsets), default=0)
    policies: list[tuple[bool, float]] = []
    charges: list[np.ndarray] = []
    rows: list[tuple] = []
    for heater in space.heater_choices:
        for buf in space.buffer_levels:
            p = len(policies)
            policies.append((bool(heater), float(buf)))
            bv = np.full(n_b, float(buf))
            plan_oc = charge_plan(tt, params, ones, bv)
            variants = [charge_plan(tt, params, zeros, bv)] + [
                masked_plan(tt, plan_oc, [s[j] if j < len(s) else None for s in subsets])
                for j in range(n_sub)
            ]
            charges.append(np.stack([v.charge_kwh for v in variants]))
            for v, plan in enumerate(variants):
                j = v - 1
                for b in range(n_b):
                    if j >= 0 and j >= len(subsets[b]):
                        continue
                    ts = () if j < 0 else subsets[b][j]
                    iv = option_intervals(tt, b, float(buf), plan.charge_kwh, ts)
                    rows.append((b, j >= 0, bool(heater), float(buf), ts, p, v, iv))
    rows.sort(key=lambda r: r[:5])
    return MenuLayout(
        policies=tuple(policies),
        charge_kwh=tuple(charges),
        option_block=np.array([r[0] for r in rows], dtype=np.int64),
        option_policy=np.array([r[5] for r in rows], dtype=np.int64),
        option_variant=np.array([r[6] for r in rows], dtype=np.int64),
        opportunity_charging=np.array([r[1] for r in rows], dtype=bool),
        heater=np.array([r[2] for r in rows], dtype=bool),
        buffer=np.array([r[3] for r in rows], dtype=float),
        option_terminals=tuple(tuple(r[4]) for r in rows),
        option_intervals=tuple(r[7] for r in rows),
    )


@dataclass(frozen=True)
class TripTimetable:
    """The kernel's view of a timetable with one "leg" per trip (leg ``k`` = trip ``k``).

    With per-trip energies as leg draws, the kernel's SoC recursion (which reads only trip
    sums) and hence its failure flags, first failing trips, SoC and fuel are those of the
    leg-level run; deficit kilometres and first failing legs are trip-level (unused here).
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


def trip_timetable(tt: Any) -> TripTimetable:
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
    )  # fmt: skip


@dataclass(frozen=True, eq=False)
class TripDraws:
    """Per-trip draws in the :class:`~wrbus_opt.scenarios.ScenarioDraws` layout.

    ``leg_kwh`` ``(K, S)`` float64: the kernel's trip sums of the leg draws; ``lay_kwh``
    ``(K, S)`` float32; ``leg_fuel_l``, ``lay_fuel_l`` ``(B, S)`` [L].
    """

    leg_kwh: np.ndarray
    lay_kwh: np.ndarray
    leg_fuel_l: np.ndarray
    lay_fuel_l: np.ndarray


def kernel_trip_kwh(tt: Any, leg_kwh: np.ndarray) -> np.ndarray:
    """``(K, S)`` float64 trip energies exactly as the kernel sums them (``trip_sums``)."""
    first, last = np.asarray(tt.trip_first_leg), np.asarray(tt.trip_last_leg)
    return trip_sums(leg_kwh, first, last, 0, len(first))


def score_trip_draws(
    ttrip: TripTimetable, draws: TripDraws, charge_kwh: np.ndarray, params: Any
) -> tuple[np.ndarray, np.ndarray]:
    """Kernel failure flags ``(V, B, S)`` bool under each charging variant (rows of
    ``charge_kwh``, ``(V, K)``) and per-block fuel ``(B, S)`` [L] of one policy's draws."""
    fails = []
    fuel = None
    for row in np.atleast_2d(charge_kwh):
        res = simulate(ttrip, draws, ChargePlan(charge_kwh=np.asarray(row, float)), params)
        fails.append(res.failed)
        fuel = res.fuel_l
    return np.stack(fails), fuel


@dataclass(frozen=True, eq=False)
class ScoringTask:
    """One pure unit of menu scoring: a chunk of whole days x a set of policies.

    Attributes
    ----------
    tt : Timetable
    weather_by_day : dict of date to DayWeather
        At least the days of ``spec``.
    params : Parameters
    model : EnergyModel
    spec : ScenarioSpec
        The chunk: a subset of the full spec's days, same seed, draws and noise settings
        (streams keyed by ``(seed, day, draw)``: its draws are the full set's columns).
    column0 : int
        Column of the chunk's first scenario in the full scenario set.
    policies : tuple of (heater, buffer)
        ``(bool, float)``: applied to every block; or ``(tuple of B bool, tuple of B float)``:
        a per-block (mixed) policy, e.g. one plan's.
    charge_kwh : tuple of numpy.ndarray
        Per policy ``(V, K)`` charging variants (:attr:`MenuLayout.charge_kwh`).
    keep_energies : bool
        Also return trip and layover energies (extensive formulation).
    """

    tt: Any
    weather_by_day: dict[date, Any]
    params: Any
    model: Any
    spec: Any
    column0: int
    policies: tuple[tuple[bool, float], ...]
    charge_kwh: tuple[np.ndarray, ...]
    keep_energies: bool = False


@dataclass(frozen=True, eq=False)
class ScoringPart:
    """Result of one :class:`ScoringTask`, per policy (same order as the task's).

    Attributes
    ----------
    column0, n_scenarios : int
        The chunk's columns ``column0 .. column0 + n_scenarios - 1``.
    policies : tuple of (bool, float)
    fail_bits : tuple of numpy.ndarray
        ``(V, B, ceil(S_c / 8))`` uint8, :func:`numpy.packbits` of the kernel's ``failed``
        along scenarios.
    fuel_l : tuple of numpy.ndarray
        ``(B, S_c)`` float64 [L], the kernel's per-block fuel.
    trip_kwh, lay_kwh : tuple of numpy.ndarray or None
        ``(K, S_c)`` float64 [kWh] (``keep_energies`` only).
    """

    column0: int
    n_scenarios: int
    policies: tuple[tuple[bool, float], ...]
    fail_bits: tuple[np.ndarray, ...]
    fuel_l: tuple[np.ndarray, ...]
    trip_kwh: tuple[np.ndarray, ...] | None = None
    lay_kwh: tuple[np.ndarray, ...] | None = None


def score_task(task: ScoringTask) -> ScoringPart:
    """Run one :class:`ScoringTask` (pure; importable for remote executors).

    Random numbers of the chunk are generated once; legs are drawn once per heater choice
    (they do not depend on the buffer) and reduced to the kernel's trip sums at once; the
    layovers of the other policies with that heater come from
    :func:`~wrbus_opt.scenarios.draw_layovers` (equal to their own full draws).
    """
    from wrbus_opt.scenarios import draw_layovers, draw_scenarios, scenario_noise

    tt, spec, params = task.tt, task.spec, task.params
    n_b, n_legs, n_trips = len(tt.block_ids), len(tt.leg_block), len(tt.trip_block)
    noise = scenario_noise(spec, n_legs, n_trips)
    vecs = [policy_vectors(pol, n_b) for pol in task.policies]
    ttrip = trip_timetable(tt)
    by_heater: dict[bytes, list[int]] = {}  # legs depend on the heater vector only
    for i, (h, _) in enumerate(vecs):
        by_heater.setdefault(h.tobytes(), []).append(i)
    # the first policy of each heater group takes its layovers from its own full draw
    rest = [i for idx in by_heater.values() for i in idx[1:]]
    lays: dict[int, tuple[np.ndarray, np.ndarray]] = {}
    if rest:
        got = draw_layovers(tt, task.weather_by_day, params, task.model, spec,
                            [vecs[i] for i in rest], noise)  # fmt: skip
        lays = dict(zip(rest, got, strict=True))
    n_p = len(task.policies)
    bits: list[Any] = [None] * n_p
    fuel: list[Any] = [None] * n_p
    trips: list[Any] = [None] * n_p
    for idx in by_heater.values():
        d = draw_scenarios(tt, task.weather_by_day, params, task.model, spec, *vecs[idx[0]],
                           noise=noise)  # fmt: skip
        trip = kernel_trip_kwh(tt, d.leg_kwh)
        ext = _trip_energy(tt, d) if task.keep_energies else None
        leg_fuel = d.leg_fuel_l
        lays[idx[0]] = (d.lay_kwh, d.lay_fuel_l)
        del d
        for i in idx:
            draws = TripDraws(trip, lays[i][0], leg_fuel, lays[i][1])
            fail, fuel[i] = score_trip_draws(ttrip, draws, task.charge_kwh[i], params)
            bits[i] = np.packbits(fail, axis=-1)
            trips[i] = ext
    keep = task.keep_energies
    return ScoringPart(
        column0=int(task.column0), n_scenarios=spec.n_scenarios, policies=task.policies,
        fail_bits=tuple(bits), fuel_l=tuple(fuel),
        trip_kwh=tuple(trips) if keep else None,
        lay_kwh=tuple(np.asarray(lays[i][0], dtype=np.float64) for i in range(n_p))
        if keep else None,
    )  # fmt: skip


def policy_vectors(policy: tuple[Any, Any], n_blocks: int) -> tuple[np.ndarray, np.ndarray]:
    """``(heater (B,) bool, buffer (B,) float)`` of a policy (scalars apply to every block)."""
    h, b = policy
    return (np.broadcast_to(np.asarray(h, dtype=bool), (n_blocks,)).copy(),
            np.broadcast_to(np.asarray(b, dtype=float), (n_blocks,)).copy())  # fmt: skip


def task_bytes_per_day(tt: Any, draws_per_day: int) -> int:
    """Memory of one day in a :class:`ScoringTask` [bytes]: random numbers ``R (2L + K)``
    float32, one heater's leg draws ``R L`` float32 and trip sums ``R K`` float64."""
    n_legs, n_trips = len(tt.leg_block), len(tt.trip_block)
    return int(draws_per_day) * (12 * n_legs + 12 * n_trips)


def scoring_tasks(
    tt: Any,
    weather_by_day: dict[date, Any],
    params: Any,
    model: Any,
    spec: Any,
    layout: MenuLayout,
    policies: Sequence[int] | None = None,
    keep_energies: bool = False,
    task_bytes: int = SCORING_TASK_BYTES,
) -> list[ScoringTask]:
    """Cut ``spec`` into chunks of whole days within ``task_bytes`` (at least one day each)
    and make one task per chunk for the ``policies`` (indices into ``layout.policies``;
    default all)."""
    pol = range(len(layout.policies)) if policies is None else list(policies)
    return chunk_tasks(
        tt, weather_by_day, params, model, spec, [layout.policies[p] for p in pol],
        [layout.charge_kwh[p] for p in pol], keep_energies, task_bytes,
    )  # fmt: skip


def chunk_tasks(
    tt: Any,
    weather_by_day: dict[date, Any],
    params: Any,
    model: Any,
    spec: Any,
    policies: Sequence[tuple[Any, Any]],
    charge_kwh: Sequence[np.ndarray],
    keep_energies: bool = False,
    task_bytes: int = SCORING_TASK_BYTES,
) -> list[ScoringTask]:
    """:class:`ScoringTask` s of explicit policies (see :attr:`ScoringTask.policies`) and their
    ``(V, K)`` charging variants, one per chunk of whole days within ``task_bytes``."""
    import dataclasses

    per_task = max(1, int(task_bytes) // max(1, task_bytes_per_day(tt, spec.draws_per_day)))
    tasks = []
    for d0 in range(0, len(spec.days), per_task):
        days = tuple(spec.days[d0 : d0 + per_task])
        tasks.append(ScoringTask(
            tt=tt, weather_by_day={d: weather_by_day[d] for d in days}, params=params,
            model=model, spec=dataclasses.replace(spec, days=days),
            column0=d0 * spec.draws_per_day,
            policies=tuple(policies), charge_kwh=tuple(np.atleast_2d(c) for c in charge_kwh),
            keep_energies=keep_energies,
        ))  # fmt: skip
    return tasks


@dataclass(frozen=True, eq=False)
class PolicyScores:
    """Reduced scores of every scored policy on the whole scenario set.

    ``fail`` per policy ``(V, B, S)`` bool; ``fuel_l`` ``(B, S)``; ``trip_kwh``/``lay_kwh``
    ``(K, S)`` float64 or None; all keyed by the policy ``(heater, buffer)``.
    """

    n_scenarios: int
    fail: dict[tuple[bool, float], np.ndarray]
    fuel_l: dict[tuple[bool, float], np.ndarray]
    trip_kwh: dict[tuple[bool, float], np.ndarray] | None = None
    lay_kwh: dict[tuple[bool, float], np.ndarray] | None = None


def reduce_parts(parts: Iterable[ScoringPart]) -> PolicyScores:
    """Deterministic reduction: parts ordered by column, concatenated along scenarios.

    Raises ``ValueError`` unless the parts cover columns ``0 .. S - 1`` exactly once with the
    same policies.
    """
    parts = sorted(parts, key=lambda p: p.column0)
    if not parts:
        raise ValueError("no scoring parts")
    pol = parts[0].policies
    col = 0
    for p in parts:
        if p.column0 != col or p.policies != pol:
            raise ValueError("scoring parts do not tile the scenario set")
        col += p.n_scenarios

    def cat(get: Callable[[ScoringPart, int], np.ndarray], axis: int) -> dict:
        return {key: np.concatenate([get(p, i) for p in parts], axis=axis)
                for i, key in enumerate(pol)}  # fmt: skip

    fail = cat(lambda p, i: np.unpackbits(p.fail_bits[i], axis=-1, count=p.n_scenarios)
               .astype(bool), 2)  # fmt: skip
    keep = parts[0].trip_kwh is not None
    return PolicyScores(
        n_scenarios=col, fail=fail, fuel_l=cat(lambda p, i: p.fuel_l[i], 1),
        trip_kwh=cat(lambda p, i: p.trip_kwh[i], 1) if keep else None,
        lay_kwh=cat(lambda p, i: p.lay_kwh[i], 1) if keep else None,
    )  # fmt: skip


def score_policies(tasks: Sequence[ScoringTask], map_fn: MapFn | None = None) -> PolicyScores:
    """Run ``tasks`` with ``map_fn`` (default builtin :func:`map`) and reduce them."""
    run = map if map_fn is None else map_fn
    return reduce_parts(list(run(score_task, list(tasks))))


def score_draw_fn(
    tt: Any, draw_fn: DrawFn, params: Any, layout: MenuLayout, keep_energies: bool = True
) -> PolicyScores:
    """Scores from a ``draw_fn`` on fixed scenarios (in process; synthetic cases)."""
    ttrip = trip_timetable(tt)
    n_b = len(tt.block_ids)
    fail, fuel, trip, lay = {}, {}, {}, {}
    n_s = 0
    for i, (h, buf) in enumerate(layout.policies):
        d = draw_fn(np.full(n_b, h), np.full(n_b, float(buf)))
        tds = TripDraws(kernel_trip_kwh(tt, d.leg_kwh), d.lay_kwh, d.leg_fuel_l, d.lay_fuel_l)
        fail[(h, buf)], fuel[(h, buf)] = score_trip_draws(ttrip, tds, layout.charge_kwh[i], params)
        if keep_energies:
            trip[(h, buf)] = _trip_energy(tt, d)
            lay[(h, buf)] = np.asarray(d.lay_kwh, dtype=np.float64)
        n_s = fail[(h, buf)].shape[2]
    return PolicyScores(n_s, fail, fuel, trip if keep_energies else None,
                        lay if keep_energies else None)  # fmt: skip


def option_fail(layout: MenuLayout, scores: PolicyScores) -> np.ndarray:
    """``(N, S)`` bool failure row of every option (its block under its policy and variant)."""
    out = np.empty((layout.n_options, scores.n_scenarios), dtype=bool)
    for o in range(layout.n_options):
        key = layout.policies[layout.option_policy[o]]
        out[o] = scores.fail[key][layout.option_variant[o], layout.option_block[o]]
    return out


def build_menu(
    tt: Any,
    draw_fn: DrawFn,
    params: Any,
    buffer_base_h: np.ndarray,
    space: OptionSpace = OptionSpace(),
    weights: np.ndarray | None = None,
    day_index: np.ndarray | None = None,
) -> tuple[Menu, OptionEnergies]:
    """Enumerate and kernel-score every block's options on the draws of ``draw_fn``.

    Parameters
    ----------
    tt : Timetable
    draw_fn : DrawFn
        Scenario draws of a per-block (heater, buffer) policy on the fixed scenario set.
    params : Parameters
    buffer_base_h : numpy.ndarray
        ``(B,)`` [h] scheduled service hours ``H_b`` (eq. cost buffer term).
    weights : numpy.ndarray or None
        ``(S,)`` scenario probabilities (uniform if None).

    Returns
    -------
    (Menu, OptionEnergies)
        The menu and, from the same draws and charge plans, the energies of the extensive
        formulation.
    """
    layout = menu_layout(tt, params, space)
    scores = score_draw_fn(tt, draw_fn, params, layout)
    return assemble_menu(tt, params, layout, scores, buffer_base_h, weights, day_index)


def build_menu_streamed(
    tt: Any,
    weather_by_day: dict[date, Any],
    params: Any,
    model: Any,
    spec: Any,
    buffer_base_h: np.ndarray,
    space: OptionSpace = OptionSpace(),
    map_fn: MapFn | None = None,
    task_bytes: int = SCORING_TASK_BYTES,
) -> tuple[Menu, OptionEnergies, MenuLayout]:
    """:func:`build_menu` on the scenarios of ``spec`` by streamed :class:`ScoringTask` s
    (same menu as ``build_menu`` with ``draw_fn = draw_scenarios(..., spec, ...)``)."""
    layout = menu_layout(tt, params, space)
    tasks = scoring_tasks(tt, weather_by_day, params, model, spec, layout, None, True,
                          task_bytes)  # fmt: skip
    scores = score_policies(tasks, map_fn)
    day_index = np.repeat(np.arange(len(spec.days)), spec.draws_per_day)
    menu, energies = assemble_menu(tt, params, layout, scores, buffer_base_h, None, day_index)
    return menu, energies, layout


def _weights(weights: np.ndarray | None, n_s: int) -> np.ndarray:
    return np.full(n_s, 1.0 / n_s) if weights is None else np.asarray(weights, float)


def assemble_menu(
    tt: Any, params: Any, layout: MenuLayout, scores: PolicyScores, buffer_base_h: np.ndarray,
    weights: np.ndarray | None = None, day_index: np.ndarray | None = None,
) -> tuple[Menu, OptionEnergies]:  # fmt: skip
    """The :class:`Menu` and :class:`OptionEnergies` of ``layout`` from its scores."""
    n, n_s = layout.n_options, scores.n_scenarios
    w = _weights(weights, n_s)
    rates = cost_rates(params)
    ob = layout.option_block
    first_trip = np.asarray(tt.block_first_trip)
    n_trips = np.asarray(tt.block_n_trips)
    keys = [layout.policies[p] for p in layout.option_policy]
    fuel = np.array([float(scores.fuel_l[k][b] @ w) for k, b in zip(keys, ob, strict=True)])
    cost = option_cost_usd_per_day(
        rates, layout.heater, layout.opportunity_charging, layout.buffer, fuel,
        np.asarray(buffer_base_h, float)[ob],
    )  # fmt: skip
    iv = [(o, t, a, z) for o, ivs in enumerate(layout.option_intervals) for (t, a, z) in ivs]
    has_lay_all = np.asarray(tt.lay_after_trip, dtype=bool)
    if scores.trip_kwh is not None:
        p_max = int(n_trips.max())
        trip = np.zeros((n, p_max, n_s))
        lay = np.zeros((n, p_max, n_s))
    else:  # energies not kept: the extensive formulation is unavailable
        trip = lay = np.zeros((n, 0, n_s))
        p_max = 0
    chg = np.zeros((n, int(n_trips.max())))
    for o in range(n):
        b = int(ob[o])
        k0, nk = int(first_trip[b]), int(n_trips[b])
        has_lay = has_lay_all[k0 : k0 + nk]
        chg[o, :nk] = layout.charge_kwh[layout.option_policy[o]][layout.option_variant[o],
                                                                  k0 : k0 + nk]  # fmt: skip
        chg[o, :nk][~has_lay] = 0.0
        if p_max:
            trip[o, :nk] = scores.trip_kwh[keys[o]][k0 : k0 + nk]
            lay[o, :nk] = scores.lay_kwh[keys[o]][k0 : k0 + nk]
            lay[o, :nk][~has_lay] = 0.0
    menu = Menu(
        block_ids=tuple(str(b) for b in tt.block_ids),
        option_block=ob,
        opportunity_charging=layout.opportunity_charging,
        heater=layout.heater,
        buffer=layout.buffer,
        option_terminals=layout.option_terminals,
        fail=option_fail(layout, scores),
        fuel_l=fuel,
        cost_usd_per_day=cost,
        weights=w,
        day_index=np.zeros(n_s, dtype=np.int64) if day_index is None else np.asarray(day_index),
        terminal_ids=tuple(str(t) for t in tt.terminal_ids),
        interval_option=np.array([v[0] for v in iv], dtype=np.int64),
        interval_terminal=np.array([v[1] for v in iv], dtype=np.int64),
        interval_start_s=np.array([v[2] for v in iv], dtype=float),
        interval_end_s=np.array([v[3] for v in iv], dtype=float),
        site_usd_per_day=rates.site_usd_per_day,
        charger_usd_per_day=rates.charger_usd_per_day,
        max_chargers_per_site=getattr(params, "max_chargers_per_site", None),
    )
    energies = OptionEnergies(
        n_trips=np.asarray(tt.block_n_trips, dtype=np.int64),
        trip_kwh=trip,
        lay_kwh=lay,
        charge_kwh=chg,
        battery_kwh=float(params.battery_usable_kwh),
        soc_min=float(params.soc_min),
        soc_max=float(params.soc_max),
    )
    return menu, energies


@dataclass(frozen=True, eq=False)
class ScoringContext:
    """The large, read-only inputs every :class:`ScoringTask` of one solve shares."""

    tt: Any
    weather_by_day: dict[date, Any]
    params: Any
    model: Any


def _light(task: ScoringTask) -> ScoringTask:
    """``task`` without its shared inputs (what travels per task to a worker)."""
    return replace(task, tt=None, weather_by_day={}, params=None, model=None)


def score_light_task(task: ScoringTask, ctx: ScoringContext) -> ScoringPart:
    """:func:`score_task` of a light task with the shared context put back (worker side)."""
    days = {d: ctx.weather_by_day[d] for d in task.spec.days}
    return score_task(
        replace(task, tt=ctx.tt, weather_by_day=days, params=ctx.params, model=ctx.model)
    )


def engine_map_fn(engine: Any) -> MapFn:
    """A ``map_fn`` running scoring tasks on ``engine`` (:mod:`wrbus_opt.engine`).

    The timetable, weather, parameters and energy model are uploaded to every worker once per
    call (they are the same objects for every task of a solve); each task then carries only its
    day chunk, policies and their small charging variants. Results come back in task order, so the
    reduction -- and the plan -- is identical to the in-process path.
    """

    def map_fn(fn: Callable, tasks: Any) -> list[Any]:
        tasks = list(tasks)
        if fn is not score_task or not tasks or getattr(engine, "client", None) is None:
            return list(engine.map(fn, tasks))
        first = tasks[0]
        same = all(
            t.tt is first.tt and t.params is first.params and t.model is first.model
            for t in tasks
        )  # fmt: skip
        if not same:
            return list(engine.map(fn, tasks))
        weather: dict[date, Any] = {}
        for t in tasks:
            weather.update(t.weather_by_day)
        ctx = ScoringContext(first.tt, weather, first.params, first.model)
        return list(engine.map(score_light_task, [_light(t) for t in tasks], shared=ctx))

    return map_fn
