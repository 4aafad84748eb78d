"""Library entry points behind ``wrbus solve`` and ``wrbus frontier`` (the preparation --
days, scoring, menus -- is :mod:`wrbus_opt.optimise.prepare`).

Pipeline: instance -> Timetable -> scenarios (the ``n_cold_days`` coldest cold-wave days with
complete weather x ``draws_per_day``, forecast error on; trip-level draws,
:mod:`wrbus_opt.scenarios.trip_draws`) per (heater, buffer) -> kernel-scored menu (streamed scoring
tasks by day x block chunk, :mod:`wrbus_opt.simulate.scoring`) -> MILP -> plan ->
out-of-sample re-simulation by the same kernel on fresh draws of the same distribution
(seed + 1, ``oos_draws_per_day`` >= 10x in-sample): every needed option is scored once on the
fresh draws (:class:`~wrbus_opt.simulate.oos.OosScorer`) and a plan's failure matrix is a row
lookup, equal to re-simulating the plan (blocks are independent, draws use common random
numbers).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence
from datetime import date
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from wrbus_opt.optimise.config import SolveConfig
from wrbus_opt.optimise.persistent import AlphaSweep
from wrbus_opt.optimise.plan import Plan
from wrbus_opt.optimise.prepare import Prepared, model_name, prepare
from wrbus_opt.optimise.settings import SolveSettings
from wrbus_opt.optimise.solve_plan import solve_menu
from wrbus_opt.simulate.oos import oos_bound
from wrbus_opt.simulate.risk import RiskSpec
from wrbus_opt.simulate.scoring import MapFn

__all__ = ["DEFAULT_ALPHAS", "Prepared", "frontier_instance", "model_name", "oos_check",
           "prepare", "solve_instance", "solve_prepared"]  # fmt: skip

CALIBRATE_MAX_ITER = 5
CALIBRATE_SHRINK = 0.7
DEFAULT_ALPHAS: tuple[float, ...] = (0.5, 0.4, 0.3, 0.2, 0.15, 0.1, 0.05, 0.02, 0.01, 0.0)


def oos_check(prep: Prepared, plan: Plan, spec: RiskSpec) -> Plan:
    """``plan`` with its out-of-sample failure, one-sided 95 % bound and verdict filled in."""
    if plan.choice is None:
        raise ValueError("a plan without a choice (no feasible solution) has no out-of-sample check")
    if plan.spare_buses:  # the simulator's dispatch of the plan's spares (spares.md)
        from wrbus_opt.optimise.spare_prepare import oos_spare_failed
        from wrbus_opt.simulate.spare_dispatch import counts_from_records

        counts = counts_from_records(plan.spare_buses, prep.menu.terminal_ids)
        r = oos_bound(oos_spare_failed(prep, plan.choice, counts), spec)
    else:
        r = oos_bound(_oos_failed(prep, plan.choice), spec)
    return plan.with_oos(r.failure, r.ci_high, r.meets_target)


def _oos_failed(prep: Prepared, choice: tuple[int, ...],
                days: Sequence[date] | None = None) -> np.ndarray:  # fmt: skip
    """``(B, S_oos)`` kernel failures of ``choice`` on the out-of-sample scenarios of ``days``
    (default: the in-sample days)."""
    return prep.oos.failed(choice, prep.days if days is None else tuple(days))


def _with_provenance(prep: Prepared, plan: Plan, config: SolveConfig, **extra: Any) -> Plan:
    return dataclasses.replace(
        plan, provenance={**plan.provenance, **prep.provenance, **extra,
                          "config": config.to_dict()},
        instance_hash=prep.provenance["instance_hash"], scenarios=prep.scenario_records(),
    )  # fmt: skip


def solve_prepared(
    prep: Prepared,
    config: SolveConfig | None = None,
    *,
    alpha: float | None = None,
    warm_choice: tuple[int, ...] | None = None,
) -> Plan:
    """Solve the prepared instance for one alpha of ``config`` (default: the configuration it
    was prepared for, ``prep.config``; another one is refused when it asks for another
    preparation), check the plan out of sample and, when ``prep`` has folds, leave one winter
    out at a time (:mod:`~wrbus_opt.optimise.winter_cv`). ``alpha`` default ``config.alpha``.

    ``config.calibrate`` re-solves with a tighter internal alpha (x0.7 per step, at most 5
    steps) until the out-of-sample bound and every fold's bound meet ``alpha``
    (``provenance["calibrate_met"]`` says whether it got there). ``config.robust``: the risk
    rows hold in every winter group of the in-sample scenarios; the plan records the cost
    premium over the plain plan at the same internal alpha. ``config.joint_formulation``: the
    joint measure's rows (``strengthened`` or ``bigm``, same optimum; formulations/risk.md).
    """
    from wrbus_opt.optimise.winter_cv import (
        observed_winter_checks,
        run_winter_cv,
        winter_cv_fields,
    )

    config = prep.config if config is None else config.validate()
    en = prep.energies
    kept = en is not None and not (en.trip_kwh.shape[1] == 0 and en.n_trips.max(initial=0) > 0)
    config.check_prepared_for(prep.config, kept)
    spec = config.risk_spec(config.alpha if alpha is None else alpha, prep.inst.params.joint_k)
    formulation, site_chargers, robust = config.formulation, config.site_chargers, config.robust
    profile, calibrate = config.profile, config.calibrate
    settings = SolveSettings(formulation, site_chargers, profile, robust)

    def attempt(internal: RiskSpec, warm: tuple[int, ...] | None) -> tuple[Plan, list, list]:
        prep.oos.prefetch_tables(prep.days)  # made while HiGHS solves (oos.py)
        plan = solve_menu(prep.menu, prep.energies, internal, settings, warm_choice=warm,
                          spares=prep.spares)  # fmt: skip
        plan = dataclasses.replace(plan, alpha=spec.alpha)
        if plan.choice is not None:
            plan = oos_check(prep, plan, spec)
        if prep.observed_oos is not None:
            folds, checks = observed_winter_checks(prep, plan, spec)
        elif prep.folds:
            folds, checks = run_winter_cv(prep, internal, spec, settings)
        else:
            folds, checks = [], []
        return plan, folds, checks

    def met(plan: Plan, checks: list) -> bool:
        return bool(plan.meets_target) and all(c.meets_target for c in checks)

    internal = spec
    plan, folds, checks = attempt(internal, warm_choice)
    for _ in range(CALIBRATE_MAX_ITER if calibrate else 0):
        if plan.choice is None or met(plan, checks):
            break
        prep.oos.ensure()  # several checks follow: score every option once
        tighter = dataclasses.replace(internal, alpha=internal.alpha * CALIBRATE_SHRINK)
        nxt = attempt(tighter, plan.choice)
        if nxt[0].choice is None:
            break
        internal, (plan, folds, checks) = tighter, nxt
    extra: dict[str, Any] = {"internal_alpha": internal.alpha, "calibrate": calibrate}
    if calibrate:
        extra["calibrate_met"] = plan.choice is not None and met(plan, checks)
    if prep.folds or prep.observed_oos is not None:
        plan = dataclasses.replace(plan, **winter_cv_fields(checks), fold_plans=tuple(folds))
    if prep.observed_oos is not None:
        extra["winter_cv_mode"] = "design plan scored on each observed winter (no refit)"
    if robust:
        plan = _with_premium(prep, plan, internal, formulation, site_chargers, profile)
    return _with_provenance(prep, plan, config, **extra)


def _with_premium(prep: Prepared, plan: Plan, internal: RiskSpec, formulation: str,
                  site_chargers: bool, profile: Any) -> Plan:  # fmt: skip
    """A robust plan with ``robust_premium_usd_per_day``: its cost over the plain plan's at
    the same internal alpha (None when either has no solution)."""
    if plan.choice is None:
        return plan
    plain = solve_menu(prep.menu, prep.energies, internal,
                       SolveSettings(formulation, site_chargers, profile))
    if plain.choice is None:
        return plan
    return dataclasses.replace(plan, robust_premium_usd_per_day=float(
        plan.objective_usd_per_day - plain.objective_usd_per_day))  # fmt: skip


def solve_instance(
    folder: str | Path,
    config: SolveConfig | None = None,
    *,
    model: Any = None,
    days: list[date] | None = None,
) -> Plan:
    """Prepare ``folder`` for ``config`` and solve it for ``config.alpha`` (the leave-one-winter-
    out check runs when ``config.winter_cv`` says so; None: when the record has >= 3 winters
    with design days and ``days`` are not given)."""
    config = SolveConfig() if config is None else config
    return solve_prepared(prepare(folder, config, model, days=days))


def frontier_instance(
    folder: str | Path,
    config: SolveConfig | None = None,
    *,
    model: Any = None,
    out_dir: str | Path | None = None,
    progress: bool = True,
    map_fn: MapFn | None = None,
    cache: str | Path | None = None,
) -> tuple[pd.DataFrame, list[Plan], pd.DataFrame]:
    """Sweep ``config.alphas`` (default :data:`DEFAULT_ALPHAS` when ``config`` is None) on
    ``folder``: every point solved (warm-started) and checked out of sample (and, with the
    winter check, each fold swept the same way and checked on its held-out winter); the seed's
    four fixed policies scored on the same out-of-sample draws (every option scored once on
    them up front, then looked up per plan). ``out_dir``: the frontier's tables and plans
    (:func:`~wrbus_opt.optimise.frontier.write_frontier`; the figure is report/'s)."""
    from wrbus_opt.optimise.frontier import (
        frontier_levers,
        frontier_table,
        run_frontier,
        with_observed_winters,
        with_winter_cv,
    )

    config = SolveConfig(alphas=DEFAULT_ALPHAS) if config is None else config
    prep = prepare(folder, config, model, map_fn=map_fn, cache=cache)
    prep.oos.ensure()
    alphas, measure, formulation = config.alphas, config.measure, config.formulation
    site_chargers, profile, robust = config.site_chargers, config.profile, config.robust
    kk = int(prep.inst.params.joint_k if config.k is None else config.k)
    settings = SolveSettings(formulation, site_chargers, profile, robust)
    sweep = AlphaSweep(prep.menu, prep.energies, measure, kk, settings)
    base = RiskSpec(measure, 1.0, kk)
    table, plans, fixed = run_frontier(
        prep.menu, alphas, base, settings, sweep=None if prep.spares is not None else sweep,
        spares=prep.spares, progress=progress,
        oos=lambda plan: oos_check(prep, plan, RiskSpec(measure, plan.alpha, kk)),
    )  # fmt: skip
    plans = [_with_provenance(prep, p, config) for p in plans]
    if robust:
        plans = [_with_premium(prep, p, RiskSpec(measure, p.alpha, kk), formulation,
                               site_chargers, profile) for p in plans]  # fmt: skip
        table = frontier_table(plans, **frontier_levers(prep.menu, prep.spares))
    if prep.observed_oos is not None:
        table, plans = with_observed_winters(prep, plans, measure, kk)
    elif prep.folds:
        table, plans = with_winter_cv(prep, plans, base, settings, progress)
    fixed = _fixed_out_of_sample(prep, fixed, RiskSpec(measure, 1.0, kk))
    if out_dir is not None:
        from wrbus_opt.optimise.frontier import write_frontier
        from wrbus_opt.optimise.quantile_padding import baselines_table

        # sited plans buy chargers (typed plans packs, spared plans spares) the padded plans do
        # not price
        t0 = time.perf_counter()
        peers = sweep if not robust else AlphaSweep(
            prep.menu, prep.energies, measure, kk, SolveSettings(formulation, False, profile))
        unpriced = site_chargers or prep.bus_types is not None or prep.spares is not None
        baselines = None if unpriced else baselines_table(
            prep, RiskSpec(measure, 1.0, kk),
            lambda a: _stochastic_peer(prep, RiskSpec(measure, a, kk), formulation, profile,
                                       peers))  # fmt: skip
        prov = {**prep.provenance, "quantile_baseline_seconds": time.perf_counter() - t0,
                "config": config.to_dict()}
        write_frontier(Path(out_dir), table, plans, fixed, prov, baselines)
    return table, plans, fixed


PEER_SHRINK, PEER_TRIES = 0.8, 12
"""The stochastic peer of a padded plan: target its out-of-sample risk, shrunk by this factor
until the peer's own out-of-sample risk is no higher (at most this many solves)."""


def _stochastic_peer(prep: Prepared, spec: RiskSpec, formulation: str, profile: Any,
                     sweep: AlphaSweep | None = None
                     ) -> tuple[float, float, float, float] | None:  # fmt: skip
    """The cheapest (unsited) plan whose out-of-sample risk is at most ``spec.alpha`` found by
    targeting ``spec.alpha`` and shrinking the target: (alpha used, cost [USD/day],
    out-of-sample risk, its 95 % bound); None if no such plan is found. ``sweep``: an
    unsited, non-robust :class:`~wrbus_opt.optimise.persistent.AlphaSweep` of ``prep.menu``
    with ``spec``'s measure (the frontier's model, re-solved; default fresh solves)."""
    target = spec.alpha
    for _ in range(PEER_TRIES):
        internal = dataclasses.replace(spec, alpha=target)
        if sweep is not None:
            plan = sweep.solve(internal.alpha)
        else:
            plan = solve_menu(prep.menu, prep.energies, internal,
                              SolveSettings(formulation, False, profile))
        if plan.choice is None or plan.objective_usd_per_day is None:
            return None
        plan = oos_check(prep, plan, internal)
        fail = float(plan.out_of_sample_failure)  # type: ignore[arg-type]
        if fail <= spec.alpha:
            return (target, float(plan.objective_usd_per_day), fail,
                    float(plan.out_of_sample_ci_high))  # type: ignore[arg-type]  # fmt: skip
        if target == 0.0:
            return None
        target = target * PEER_SHRINK if target > 1e-6 else 0.0
    return None


def _fixed_out_of_sample(prep: Prepared, fixed: pd.DataFrame, spec: RiskSpec) -> pd.DataFrame:
    from wrbus_opt.optimise.frontier import fixed_policy_choice
    from wrbus_opt.simulate.policies import SEED_POLICIES

    by_name = {p.name: p for p in SEED_POLICIES}
    rows = []
    for _, r in fixed.iterrows():
        choice = fixed_policy_choice(prep.menu, by_name[r["policy"]])
        if choice is None:  # run_frontier lists only the policies the menu holds
            raise ValueError(f"fixed policy {r['policy']!r} is not in the menu")
        o = oos_bound(_oos_failed(prep, choice), spec)
        rows.append({**r.to_dict(), "out_of_sample_failure": o.failure,
                     "out_of_sample_ci_high": o.ci_high})  # fmt: skip
    return pd.DataFrame(rows)
