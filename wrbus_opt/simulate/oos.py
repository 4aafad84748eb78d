"""Out-of-sample check of a plan on fresh draws (formulations/risk.md, "Out of sample").

The plan's per-block policy is re-simulated by the kernel on a fresh scenario set (different
seed, >= 10x the in-sample count) of trip-level draws (:mod:`wrbus_opt.scenarios.trip_draws`).
Since blocks are independent given the scenario and the draws use common random numbers keyed
by ``(seed, day, draw)`` and trip group, block ``b``'s failure
row under a plan is the row of its option scored on the fresh scenarios exactly as the
in-sample menu is scored: :class:`OosScorer` scores every needed option once (streamed
:class:`~wrbus_opt.simulate.scoring.ScoringTask` s, failure bits packed) and any plan's
``(B, S_oos)`` failure matrix is a row lookup (equal to a direct re-simulation of the plan:
``tests/simulate/test_oos.py``). Bounds (one-sided, level ``conf``):

* per-block: Clopper-Pearson upper bound of each block's failure count; the worst block
  counts;
* fleet-mean: CLT bound on the mean over scenarios of the per-scenario fleet failure fraction
  ``F_s = mean_b I_bs`` (scenarios are iid, blocks within one are not: using ``F_s`` keeps the
  cross-block correlation in the variance);
* joint: Clopper-Pearson over scenarios of ``1(sum_b I_bs > k)``.

``meets_target`` iff the bound is ``<= alpha``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterable, Mapping
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from datetime import date
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from wrbus_opt.scenarios.trip_draws import spec_tables
from wrbus_opt.simulate.bounds import DEFAULT_LEVEL, measure_bound
from wrbus_opt.simulate.risk import RiskSpec

if TYPE_CHECKING:
    from wrbus_opt.energy.context import EnergyContext
    from wrbus_opt.energy.physics.legs import DayWeather
    from wrbus_opt.energy.physics.model import EnergyModel
    from wrbus_opt.energy.physics.tables import DayTables
    from wrbus_opt.energy.timetable import Timetable
    from wrbus_opt.parameters import Parameters
    from wrbus_opt.scenarios.spec import ScenarioSpec
    from wrbus_opt.simulate.options import MenuLayout


@dataclass(frozen=True)
class OosResult:
    """Out-of-sample failure (the measure's point estimate), its upper bound and the verdict."""

    failure: float
    ci_high: float
    meets_target: bool
    n_scenarios: int


def oos_bound(failed: np.ndarray, spec: RiskSpec, conf: float = DEFAULT_LEVEL) -> OosResult:
    """Bound of ``spec``'s measure from a ``(B, S)`` failure matrix of iid scenarios
    (:func:`~wrbus_opt.simulate.bounds.measure_bound`); the verdict is exactly
    ``ci_high <= spec.alpha``."""
    r = measure_bound(failed, spec.measure, spec.k, conf)
    return OosResult(r.failure, r.ci_high, r.meets(spec.alpha), r.n_scenarios)


def simulate_on_draws(
    tt: Timetable, draw_fn: Callable[[np.ndarray, np.ndarray], Any], params: Parameters,
    heater: np.ndarray, buffer: np.ndarray, opportunity_charging: np.ndarray,
    block_terminals: list[tuple[int, ...] | None],
) -> Any:  # fmt: skip
    """Kernel result of one per-block policy on the scenarios ``draw_fn(heater, buffer)``
    draws: the direct re-simulation a plan's out-of-sample lookup is checked against.

    The policy charges as every plan does (:func:`~wrbus_opt.simulate.policies.block_plan_charge`
    of its :class:`~wrbus_opt.simulate.policies.BlockPlan`); trip-level draws run on the
    timetable's :class:`~wrbus_opt.simulate.trip_view.TripTimetable`. Unlike
    :func:`wrbus_opt.simulate.results.simulate_policy` (which draws a scenario spec's
    leg-level scenarios itself and summarises failure, deficit and cost per block, day and
    fleet), this takes the caller's draws and returns the kernel's raw result.
    """
    from wrbus_opt.simulate.kernel import simulate
    from wrbus_opt.simulate.policies import BlockPlan, block_plan_charge
    from wrbus_opt.simulate.scoring import as_trip_draws
    from wrbus_opt.simulate.trip_view import trip_timetable

    plan = BlockPlan("on-draws", np.asarray(heater, bool), np.asarray(buffer, float),
                     np.asarray(opportunity_charging, bool),
                     block_terminals=tuple(block_terminals))  # fmt: skip
    draws = draw_fn(plan.heater, plan.buffer)
    charge = block_plan_charge(tt, params, plan)
    if hasattr(draws, "trip_kwh"):
        return simulate(trip_timetable(tt), as_trip_draws(tt, draws), charge, params)
    return simulate(tt, draws, charge, params)


def plan_policy(menu: Any, choice: tuple[int, ...]) -> tuple[np.ndarray, ...] | Any:
    """``(heater, buffer, opportunity_charging, block_terminals)`` of a chosen option vector."""
    o = np.asarray(choice)
    oc = np.asarray(menu.opportunity_charging)[o]
    terms = [menu.option_terminals[oi] if oc[b] else None for b, oi in enumerate(o)]
    return np.asarray(menu.heater)[o], np.asarray(menu.buffer, float)[o], oc, terms


class PlanScorer(Protocol):
    """What a solve reads of its out-of-sample scorer: :class:`OosScorer` (one bus type) or
    :class:`~wrbus_opt.optimise.bus_type_menu.BusTypeOos` (one scorer per type)."""

    @property
    def spec(self) -> Any: ...

    @property
    def n_scenarios(self) -> int: ...

    def columns(self, days: Iterable[date] | None) -> np.ndarray: ...

    def ensure(self, policies: Iterable[int] | None = None) -> None: ...

    def failed(self, choice: Iterable[int], days: Iterable[date] | None = None) -> np.ndarray: ...

    def prefetch_tables(self, days: Iterable[date]) -> None: ...


class OosScorer:
    """Out-of-sample option scores, computed on demand policy by policy and kept packed.

    Parameters
    ----------
    layout : MenuLayout
        The in-sample menu's layout (same option indices).
    ctx : EnergyContext
        As for the in-sample scoring (timetable, weather by day, parameters, energy model);
        its tables, if any, are ignored: the scorer makes the tables of ``spec``'s fresh
        realisations itself, day by day (:meth:`day_tables`).
    spec : ScenarioSpec
        The fresh scenarios (seed + 1, ``oos_draws_per_day``).
    map_fn : MapFn or None
        Executor of the scoring tasks (default builtin :func:`map`).
    task_bytes : int or None
        Memory budget of one task (default :data:`~wrbus_opt.simulate.scoring.SCORING_TASK_BYTES`).

    Notes
    -----
    :meth:`failed` looks a plan up when its policies are scored (:meth:`ensure`), else
    re-simulates the plan itself (:meth:`simulate_plan`, streamed, one draw of its mixed
    policy: cheaper than scoring its policies for a single check). Both give the kernel's
    failures of the plan on the fresh draws. Memory: ``V B ceil(S / 8)`` bytes per scored
    (heater, buffer) policy.
    """

    def __init__(self, layout: MenuLayout, ctx: EnergyContext, spec: ScenarioSpec,
                 map_fn: Any = None, task_bytes: int | None = None) -> None:  # fmt: skip
        self.layout, self.ctx, self.spec = layout, ctx.with_tables(None), spec
        self.map_fn, self.task_bytes = map_fn, task_bytes
        self._bits: dict[int, np.ndarray] = {}
        self._tables: dict[date, DayTables] | None = None
        self._pending: Future[None] | None = None

    @property
    def tt(self) -> Timetable:
        return self.ctx.tt

    @property
    def weather_by_day(self) -> Mapping[date, DayWeather]:
        return self.ctx.weather_by_day

    @property
    def params(self) -> Parameters:
        return self.ctx.params

    @property
    def model(self) -> EnergyModel:
        return self.ctx.model

    def prefetch_tables(self, days: Iterable[date]) -> None:
        """Start :meth:`day_tables` of ``days`` in a background thread and return at once.

        The tables depend on the days alone (not on a plan), so a caller computes them while
        HiGHS, which releases the GIL, solves the plan they will check (the sited Durham
        solve: ~3 s of the out-of-sample check hidden behind ~12 s of branch and bound on the
        second core). :meth:`day_tables` waits for the thread (and re-raises its error); the
        tables are the same either way.
        """
        self._wait()
        todo = self._missing(tuple(days))
        if not todo:
            return
        pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="oos-tables")
        self._pending = pool.submit(self._compute_tables, todo)
        pool.shutdown(wait=False)

    def _wait(self) -> None:
        pending, self._pending = self._pending, None
        if pending is not None:
            pending.result()

    def _missing(self, days: tuple[date, ...]) -> tuple[date, ...]:
        return tuple(d for d in days if self._tables is None or d not in self._tables)

    def _compute_tables(self, todo: tuple[date, ...]) -> None:
        sub = dataclasses.replace(self.spec, days=todo)
        made = spec_tables(self.ctx, sub)
        self._tables = {**(self._tables or {}), **made}

    @property
    def tables(self) -> dict[date, DayTables]:
        """Weather tables of every day's fresh realisations (computed once per day)."""
        return self.day_tables(self.spec.days)

    def day_tables(self, days: Iterable[date]) -> dict[date, DayTables]:
        """Weather tables of ``days``' fresh realisations (computed once per day, on demand:
        each day's tables depend on that day alone)."""
        self._wait()
        days = tuple(days)
        todo = self._missing(days)
        if todo:
            self._compute_tables(todo)
        tables = self._tables or {}
        return {d: tables[d] for d in days}

    def columns(self, days: Iterable[date] | None) -> np.ndarray:
        """Scenario columns of ``days`` (in that order) in the scorer's scenario set."""
        if days is None:
            return np.arange(self.n_scenarios)
        index = {d: i for i, d in enumerate(self.spec.days)}
        r = int(self.spec.draws_per_day)
        try:
            return np.concatenate([np.arange(index[d] * r, (index[d] + 1) * r) for d in days])
        except KeyError as exc:
            raise ValueError(f"day {exc.args[0]} is not among the scorer's days") from None

    def _budget(self) -> int:
        from wrbus_opt.simulate.scoring import SCORING_TASK_BYTES

        return SCORING_TASK_BYTES if self.task_bytes is None else int(self.task_bytes)

    @property
    def n_scenarios(self) -> int:
        return int(self.spec.n_scenarios)

    def ensure(self, policies: Iterable[int] | None = None) -> None:
        """Score the policies (indices into ``layout.policies``; default all) not yet scored,
        together (one pass over the scenario chunks)."""
        from wrbus_opt.simulate.options import scoring_tasks
        from wrbus_opt.simulate.scoring import score_policies

        todo = range(len(self.layout.policies)) if policies is None else policies
        todo = sorted({int(p) for p in todo} - set(self._bits))
        if not todo:
            return
        tasks = scoring_tasks(self.ctx.with_tables(self.tables), self.spec, self.layout, todo,
                              False, self._budget(), keep_fuel=False)  # fmt: skip
        scores = score_policies(tasks, self.map_fn)
        for p in todo:
            self._bits[p] = np.packbits(scores.fail[self.layout.policies[p]], axis=-1)

    def _choice(self, choice: Iterable[int]) -> np.ndarray:
        o = np.asarray(list(choice), dtype=np.int64)
        if o.shape != (len(self.tt.block_ids),) or np.any(
            self.layout.option_block[o] != np.arange(len(o))
        ):
            raise ValueError("choice must give one option of each block, in block order")
        return o

    def failed(self, choice: Iterable[int], days: Iterable[date] | None = None) -> np.ndarray:
        """``(B, S)`` bool kernel failure matrix of the plan choosing option ``choice[b]``
        for block ``b`` on the scenarios of ``days`` (default all; lookup if its policies are
        scored, else :meth:`simulate_plan`)."""
        o = self._choice(choice)
        lay = self.layout
        days = None if days is None else tuple(days)
        if not {int(p) for p in lay.option_policy[o]} <= set(self._bits):
            return self.simulate_plan(o, days)
        rows = np.stack([self._bits[int(lay.option_policy[oi])][lay.option_variant[oi], b]
                         for b, oi in enumerate(o)])  # fmt: skip
        full = np.unpackbits(rows, axis=-1, count=self.n_scenarios).astype(bool)
        return full if days is None else full[:, self.columns(days)]

    def simulate_plan(self, choice: Iterable[int], days: Iterable[date] | None = None
                      ) -> np.ndarray:  # fmt: skip
        """``(B, S)`` failures of one plan on ``days`` (default all) by re-simulating its
        mixed per-block policy (:func:`plan_failures`, no lookup; streams are keyed by day,
        so the columns equal those of the whole scenario set)."""
        days = tuple(self.spec.days) if days is None else tuple(days)
        spec = dataclasses.replace(self.spec, days=days)
        o = self._choice(choice)
        lay = self.layout
        trip_block = np.asarray(self.tt.trip_block)
        charge = np.zeros(len(trip_block))
        for b, oi in enumerate(o):  # the option's charging on its own block's layovers
            own = trip_block == b
            charge[own] = lay.charge_kwh[lay.option_policy[oi]][lay.option_variant[oi], own]
        return plan_failures(self.ctx.with_tables(self.day_tables(days)), spec, lay.heater[o],
                             lay.buffer[o], charge, self.map_fn, self._budget())  # fmt: skip


def plan_failures(
    ctx: EnergyContext, spec: ScenarioSpec, heater: np.ndarray, buffer: np.ndarray,
    charge_kwh: np.ndarray, map_fn: Any = None, task_bytes: int | None = None,
) -> np.ndarray:  # fmt: skip
    """``(B, S)`` kernel failures of one per-block plan on ``spec``'s trip-level scenarios.

    The plan's (heater, buffer) per block is drawn as one mixed policy and scored on its
    charger energy per layover ``charge_kwh`` ``(K,)`` [kWh], in streamed
    :class:`~wrbus_opt.simulate.scoring.ScoringTask` s: the same tasks the out-of-sample
    check runs, so ``wrbus simulate --replay-oos`` reproduces a plan's
    ``out_of_sample_failure`` bit for bit. ``ctx.tables``: those of ``spec``'s realisations
    (made here when None).
    """
    from wrbus_opt.simulate.scoring import SCORING_TASK_BYTES, chunk_tasks, score_policies

    policy = (tuple(bool(h) for h in heater), tuple(float(u) for u in buffer))
    tasks = chunk_tasks(
        ctx, spec, [policy], [np.asarray(charge_kwh, dtype=np.float64)[None, :]], False,
        SCORING_TASK_BYTES if task_bytes is None else int(task_bytes), keep_fuel=False,
    )  # fmt: skip
    return score_policies(tasks, map_fn).fail[policy][0]
