"""The quantile-padding baseline (ebusopt's ``energy_method = quantile``), formulations/baselines.md.

A planner without a stochastic model pads each trip's energy to a quantile of its distribution
and plans deterministically. For a level ``q``:

1. each trip's energy (and each layover's) under each (heater, buffer) policy is set to its
   ``q``-quantile over the in-sample scenarios (the draws the stochastic plan was fitted to);
2. every option of every block is run once through the simulator's kernel on those padded
   energies (one deterministic scenario): the option is *feasible at q* when the block does not
   fail;
3. each block takes its cheapest feasible option (``cost_usd_per_day`` of the menu, the cost the
   optimiser pays for the same option); a block with no feasible option takes its most
   protective one (the option with the most levers, the costliest) and is counted in
   ``n_blocks_infeasible``.

Every such plan is scored on the out-of-sample draws the frontier's plans are scored on (the
same scorer), so its risk and the stochastic plans' are comparable point by point.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from wrbus_opt.optimise.menu import Menu
from wrbus_opt.scenarios.trip_draws import spec_tables
from wrbus_opt.simulate.oos import oos_bound
from wrbus_opt.simulate.options import option_fail
from wrbus_opt.simulate.risk import RiskSpec
from wrbus_opt.simulate.scoring import PolicyScores, TripDraws, score_trip_draws

if TYPE_CHECKING:
    from wrbus_opt.optimise.prepare import Prepared

DEFAULT_QUANTILES: tuple[float, ...] = (0.5, 0.75, 0.9, 0.95, 0.99)

PADDING_CHUNK_BYTES = 3 << 27
"""Memory budget of one block chunk of :func:`padded_fail` [bytes] (384 MiB, half a scoring
task's): its draws and :func:`numpy.quantile`'s sorted copy live in the main process beside
the frontier's prepared menu and out-of-sample tables, where the 6,600-block frontier peaks
(bench_frontier_scale). The padded plans do not depend on it (each trip's quantile is its
own row's; the draws are keyed by timetable row)."""
"""The padding levels ``q`` swept by ``wrbus frontier`` (ebusopt's range)."""

BASELINE_COLUMNS: tuple[str, ...] = (
    "method", "q", "cost_usd_per_day", "out_of_sample_failure", "out_of_sample_ci_high",
    "n_blocks_infeasible", "stochastic_alpha", "stochastic_cost_usd_per_day",
    "stochastic_out_of_sample_failure",
    "stochastic_out_of_sample_ci_high", "saving_usd_per_day",
)  # fmt: skip
"""Columns of ``baselines.csv``; the first five are the issue's contract."""


@dataclass(frozen=True)
class PaddedPlan:
    """The quantile-padding plan of one level ``q``.

    Attributes
    ----------
    q : float
        Padding quantile in (0, 1).
    choice : tuple of int
        Per block, the chosen option (index into the menu).
    cost_usd_per_day : float
        Sum of the chosen options' menu cost [USD/day].
    n_blocks_infeasible : int
        Blocks with no option feasible on the padded energies (given their most protective one).
    """

    q: float
    choice: tuple[int, ...]
    cost_usd_per_day: float
    n_blocks_infeasible: int


def padded_draws(draws: TripDraws, q: float) -> TripDraws:
    """One deterministic scenario: every trip's and layover's energy at its ``q``-quantile over
    the scenarios (columns) of ``draws``; fuel at its mean (fuel does not enter feasibility)."""
    if not 0.0 < q < 1.0:
        raise ValueError(f"padding quantile must be in (0, 1), got {q}")

    def col(a: np.ndarray, quantile: bool) -> np.ndarray:
        a = np.asarray(a, dtype=np.float64)
        v = np.quantile(a, q, axis=1) if quantile else a.mean(axis=1)
        return np.ascontiguousarray(v[:, None])

    return TripDraws(col(draws.leg_kwh, True), col(draws.lay_kwh, True),
                     col(draws.leg_fuel_l, False), col(draws.lay_fuel_l, False))  # fmt: skip


def padded_fail(prep: Prepared, quantiles: Sequence[float],
                chunk_bytes: int = PADDING_CHUNK_BYTES) -> dict[float, np.ndarray]:  # fmt: skip
    """``{q: (N,) bool}``: does each menu option fail on the ``q``-padded energies of its
    (heater, buffer) policy?

    The day tables are made once; block chunk by block chunk (a trip's quantile is its own
    row's, and a chunk's draws are the whole timetable's rows: ``trip0``), every policy is
    drawn on each day in one :func:`~wrbus_opt.scenarios.trip_draws.day_trip_draws` step --
    trip moments once per heater choice, layovers per policy, as the scoring tasks draw them
    -- and all levels ``q`` come from one :func:`numpy.quantile` per array. Chunks are cut so
    that the chunk's trip and layover energies of every policy on all in-sample scenarios fit
    ``chunk_bytes`` (:data:`PADDING_CHUNK_BYTES`)."""
    from wrbus_opt.energy.timetable import block_trip_range, timetable_blocks
    from wrbus_opt.scenarios.trip_draws import day_trip_draws
    from wrbus_opt.simulate.scoring import block_chunks

    layout, tt, params, spec = prep.layout, prep.tt, prep.inst.params, prep.spec_in
    qs = [float(q) for q in quantiles]
    for q in qs:
        if not 0.0 < q < 1.0:
            raise ValueError(f"padding quantile must be in (0, 1), got {q}")
    n_b, n_p, n_r = len(tt.block_ids), len(layout.policies), spec.draws_per_day
    ctx = prep.energy
    ctx = ctx.with_tables(spec_tables(ctx, spec))
    fail = {q: {pol: np.empty((layout.charge_kwh[i].shape[0], n_b, 1), dtype=bool)
                for i, pol in enumerate(layout.policies)} for q in qs}  # fmt: skip
    # per (trip, scenario): one trip array per heater choice + one layover array per policy
    # (float64; a task's budget is 12 of them per trip and draw)
    per_draw = max(1, (n_p + 2) * spec.n_scenarios // 12)
    for b0, b1 in block_chunks(tt, per_draw, chunk_bytes):
        part = timetable_blocks(tt, b0, b1)
        k0, k1 = block_trip_range(tt, b0, b1)
        vecs = [(np.full(b1 - b0, bool(h)), np.full(b1 - b0, float(buf)))
                for h, buf in layout.policies]  # fmt: skip
        heaters = sorted({bool(h) for h, _ in layout.policies})
        trip = {h: np.empty((k1 - k0, spec.n_scenarios)) for h in heaters}  # buffer-free
        lay = [np.empty((k1 - k0, spec.n_scenarios)) for _ in range(n_p)]
        for d, day in enumerate(spec.days):
            cols = slice(d * n_r, (d + 1) * n_r)
            for i, dd in day_trip_draws(ctx.with_timetable(part), spec, day, vecs, trip0=k0):
                trip[bool(layout.policies[i][0])][:, cols] = dd.trip_kwh
                lay[i][:, cols] = dd.lay_kwh
        trip_q = {h: np.quantile(trip.pop(h), qs, axis=1) for h in heaters}
        none = np.zeros((b1 - b0, 1))
        for i, (h, buf) in enumerate(layout.policies):
            lay_q = np.quantile(lay[i], qs, axis=1)
            lay[i] = np.empty((0, 0))  # free the chunk's draws as we go
            charge = np.atleast_2d(layout.charge_kwh[i])[:, k0:k1]
            for j, q in enumerate(qs):
                padded = TripDraws(np.ascontiguousarray(trip_q[bool(h)][j][:, None]),
                                   np.ascontiguousarray(lay_q[j][:, None]), none, none)  # fmt: skip
                f, _ = score_trip_draws(part, padded, charge, params)
                fail[q][(h, buf)][:, b0:b1] = f
    return {q: option_fail(layout, PolicyScores(1, fail[q], {}, None, None))[:, 0]
            for q in qs}  # fmt: skip


def cheapest_feasible(menu: Menu, feasible: np.ndarray) -> tuple[tuple[int, ...], int]:
    """Per block the cheapest option with ``feasible[o]``; a block with none takes its costliest
    option. Returns (choice, number of blocks with none)."""
    cost = np.asarray(menu.cost_usd_per_day, dtype=float)
    out, n_none = [], 0
    for b in range(menu.n_blocks):
        opts = np.asarray(menu.block_options(b), dtype=np.int64)
        ok = opts[feasible[opts]]
        if len(ok):
            out.append(int(ok[np.argmin(cost[ok])]))  # argmin: the first of equal costs
        else:
            n_none += 1
            out.append(int(opts[np.argmax(cost[opts])]))
    return tuple(out), n_none


def quantile_padding_plans(prep: Prepared, quantiles: Sequence[float] = DEFAULT_QUANTILES
                           ) -> list[PaddedPlan]:  # fmt: skip
    """The :class:`PaddedPlan` of every ``q`` (formulations/baselines.md)."""
    menu = prep.menu
    if not np.array_equal(np.asarray(menu.option_block), np.asarray(prep.layout.option_block)):
        raise RuntimeError("menu and layout enumerate options in different orders")
    cost = np.asarray(menu.cost_usd_per_day, dtype=float)
    plans = []
    for q, fail in padded_fail(prep, quantiles).items():
        choice, n_none = cheapest_feasible(menu, ~fail)
        plans.append(PaddedPlan(float(q), choice, float(cost[list(choice)].sum()), n_none))
    return plans


StochasticAt = Callable[[float], "tuple[float, float, float, float] | None"]
"""``risk -> (alpha used, cost [USD/day], out-of-sample risk, its 95 % bound)``: the cheapest
stochastic plan found whose out-of-sample risk is at most ``risk`` (None if none)."""


def baselines_table(prep: Prepared, spec: RiskSpec, stochastic_at: StochasticAt | None = None,
                    quantiles: Sequence[float] = DEFAULT_QUANTILES) -> pd.DataFrame:  # fmt: skip
    """``baselines.csv``: each padded plan's cost and out-of-sample risk (``spec``'s measure on
    the frontier's out-of-sample scenarios) and, with ``stochastic_at``, its stochastic peer:
    the optimiser's plan whose out-of-sample risk (same scenarios) is at most the padded
    plan's, its target alpha, cost, own risk, and the saving (padded cost minus stochastic
    cost; negative when padding is cheaper)."""
    rows = []
    for p in quantile_padding_plans(prep, quantiles):
        o = oos_bound(prep.oos.failed(p.choice, prep.days), spec)
        st = None if stochastic_at is None else stochastic_at(float(o.failure))
        a_used, cost, fail, hi = (float("nan"),) * 4 if st is None else st
        rows.append({"method": "quantile", "q": p.q, "cost_usd_per_day": p.cost_usd_per_day,
                     "out_of_sample_failure": o.failure, "out_of_sample_ci_high": o.ci_high,
                     "n_blocks_infeasible": p.n_blocks_infeasible,
                     "stochastic_alpha": a_used, "stochastic_cost_usd_per_day": cost,
                     "stochastic_out_of_sample_failure": fail,
                     "stochastic_out_of_sample_ci_high": hi,
                     "saving_usd_per_day": p.cost_usd_per_day - cost})  # fmt: skip
    return pd.DataFrame(rows, columns=list(BASELINE_COLUMNS))
