"""Leave-one-winter-out check of a plan's settings (formulations/risk.md, "Winters").

For each winter ``W`` of the record with design days (:func:`~wrbus_opt.scenarios.winters.
winter_folds`): solve with the same settings (risk target, formulation, siting, robustness,
internal alpha) on the in-sample scenarios of the other winters' days, then score that plan on
``W``'s days with fresh draws and the same bound as the plan's own out-of-sample check. A fold
is a re-weighting of already scored scenarios (:meth:`Prepared.menu_for` takes their
columns), not a new simulation; its check reads the out-of-sample scorer
(:class:`~wrbus_opt.simulate.oos.OosScorer`) on ``W``'s days.

With ``--spare-buses`` a fold is solved with the rescue candidates of its training days' columns
(:func:`~wrbus_opt.optimise.spare_prepare.fold_spares`) and its held-out check dispatches the
fold plan's spares on the held-out draws as the simulator does
(:func:`~wrbus_opt.optimise.spare_prepare.plan_oos_failed`); a design plan's observed-winter
check dispatches its spares on each observed winter's draws.

Every fold's plan is kept (``Plan.fold_plans``) with its own scenario records, so ``wrbus
simulate --plan winter_cv/plan_<W>.json --replay-oos`` reproduces its verdict.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from datetime import date
from typing import Any

from wrbus_opt.optimise.plan import Plan
from wrbus_opt.optimise.settings import SolveSettings
from wrbus_opt.optimise.solve_plan import solve_menu
from wrbus_opt.optimise.spare_prepare import fold_spares, plan_oos_failed
from wrbus_opt.scenarios.winters import WinterFold
from wrbus_opt.simulate.oos import oos_bound
from wrbus_opt.simulate.risk import RiskSpec


@dataclass(frozen=True)
class FoldCheck:
    """One fold's result (an entry of ``plan.json`` ``winter_cv``).

    Attributes
    ----------
    winter : str
        The held-out winter (``"2018-19"``).
    days : tuple of date
        Its days (the check's scenarios: fresh draws of these days).
    train_days : tuple of date
    status : str
        The fold's solve status.
    failure, ci_high : float or None [1]
        The measure on the held-out days and its one-sided 95 % bound (None: no plan).
    meets_target : bool
        ``ci_high <= alpha`` (False without a plan).
    cost_usd_per_day : float or None
    """

    winter: str
    days: tuple[date, ...]
    train_days: tuple[date, ...]
    status: str
    failure: float | None
    ci_high: float | None
    meets_target: bool
    cost_usd_per_day: float | None
    spare_buses: tuple[dict[str, Any], ...] | None = None
    """The fold plan's ``spare_buses`` (``--spare-buses``; None: the lever is off)."""

    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {
            "winter": self.winter, "days": [d.isoformat() for d in self.days],
            "failure": self.failure, "ci_high": self.ci_high, "meets_target": self.meets_target,
            "status": self.status, "cost_usd_per_day": self.cost_usd_per_day,
            "train_days": [d.isoformat() for d in self.train_days],
        }  # fmt: skip
        if self.spare_buses is not None:
            d["spare_buses"] = [dict(r) for r in self.spare_buses]
        return d


def solve_fold(
    prep: Any, fold: WinterFold, internal: RiskSpec, spec: RiskSpec, settings: SolveSettings,
    warm_choice: tuple[int, ...] | None = None, sweep: Any = None,
) -> tuple[Plan, FoldCheck]:  # fmt: skip
    """Solve ``fold`` at ``internal`` and check it against ``spec`` on the held-out days.
    ``sweep``: an :class:`~wrbus_opt.optimise.persistent.AlphaSweep` of the fold's menu and
    these settings (the fold's model built once for all its alphas; default a fresh solve)."""
    spares = fold_spares(prep, fold.train_days)
    if sweep is not None and spares is None:
        plan = sweep.solve(internal.alpha, warm_choice)
    else:  # with spares: the fold's rescue candidates, the model rebuilt and started from
        # the fold's plan without spares (never worse than it; spares.md)
        menu, energies = prep.menu_for(fold.train_days)
        plan = solve_menu(menu, energies, internal, settings, warm_choice=warm_choice if spares is None else None, spares=spares)
    plan = dataclasses.replace(plan, alpha=spec.alpha)
    spare_buses = None if spares is None else tuple(plan.spare_buses)
    if plan.choice is None:
        check = FoldCheck(fold.winter, fold.test_days, fold.train_days, plan.status, None, None,
                          False, None, spare_buses)  # fmt: skip
    else:
        failed = plan_oos_failed(prep.oos, plan, prep.menu.terminal_ids, fold.test_days)
        r = oos_bound(failed, spec)
        plan = plan.with_oos(r.failure, r.ci_high, r.meets_target)
        check = FoldCheck(fold.winter, fold.test_days, fold.train_days, plan.status, r.failure,
                          r.ci_high, r.meets_target, float(plan.objective_usd_per_day),
                          spare_buses)  # fmt: skip
    plan = dataclasses.replace(
        plan, instance_hash=prep.provenance["instance_hash"],
        scenarios=prep.scenario_records(fold.train_days, fold.test_days),
        provenance={**plan.provenance, **prep.provenance, "winter_cv_fold": fold.winter,
                    "days": [d.isoformat() for d in fold.train_days],
                    "internal_alpha": internal.alpha},
    )  # fmt: skip
    return plan, check


def winter_cv_fields(checks: Sequence[FoldCheck]) -> dict[str, Any]:
    """``plan.json``'s ``winter_cv``, ``winter_cv_failure_max`` and ``winter_cv_meets_target``
    (``failure_max`` over folds with a plan; ``meets_target`` only when every fold meets)."""
    fails = [c.failure for c in checks if c.failure is not None]
    return {
        "winter_cv": [c.to_dict() for c in checks],
        "winter_cv_failure_max": max(fails) if fails else None,
        "winter_cv_meets_target": bool(checks) and all(c.meets_target for c in checks),
    }


def run_winter_cv(
    prep: Any, internal: RiskSpec, spec: RiskSpec, settings: SolveSettings
) -> tuple[list[Plan], list[FoldCheck]]:
    """Every fold of ``prep`` at one internal alpha."""
    plans, checks = [], []
    for fold in prep.folds:
        p, c = solve_fold(prep, fold, internal, spec, settings)
        plans.append(p)
        checks.append(c)
    return plans, checks


def observed_winter_checks(prep: Any, plan: Plan, spec: RiskSpec) -> tuple[list[Plan], list[FoldCheck]]:
    """A design plan scored, as it is, on each winter's observed days (fresh draws of the
    observed weather; ``prep.observed_oos``): the plan is not refitted per winter (its design
    days come from the coldest observed days of the whole record)."""
    if plan.choice is None:
        return [], []
    from wrbus_opt.simulate.plan_schema import scenario_record

    in_sample = prep.scenario_records()["in_sample"]
    plans, checks = [], []
    spare_buses = None if prep.spares is None else tuple(plan.spare_buses)
    for fold in prep.observed_folds:
        failed = plan_oos_failed(prep.observed_oos, plan, prep.menu.terminal_ids, fold.test_days)
        r = oos_bound(failed, spec)
        checks.append(FoldCheck(fold.winter, fold.test_days, (), plan.status, r.failure,
                                r.ci_high, r.meets_target, float(plan.objective_usd_per_day),
                                spare_buses))  # fmt: skip
        oos_spec = dataclasses.replace(prep.observed_oos.spec, days=fold.test_days)
        records = {"in_sample": in_sample,
                   "out_of_sample": scenario_record(oos_spec, in_sample.energy_model)}  # fmt: skip
        plans.append(dataclasses.replace(
            plan.with_oos(r.failure, r.ci_high, r.meets_target), scenarios=records,
            instance_hash=prep.provenance["instance_hash"], winter_cv=None,
            provenance={**plan.provenance, **prep.provenance, "winter_cv_fold": fold.winter},
        ))  # fmt: skip
    return plans, checks
