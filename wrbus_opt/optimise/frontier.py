"""Cost-risk frontier: an alpha sweep (warm-started) plus the seed's four fixed policies.

Alphas are solved in increasing order so the previous (tighter) plan is feasible for the next
one and is passed as the MIP start.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from wrbus_opt.io import json_default, write_csv_atomic, write_text_atomic
from wrbus_opt.optimise.menu import Menu
from wrbus_opt.optimise.persistent import AlphaSweep
from wrbus_opt.optimise.plan import Plan
from wrbus_opt.optimise.settings import SolveSettings
from wrbus_opt.optimise.solve_plan import solve_menu
from wrbus_opt.simulate.policies import SEED_POLICIES, Policy
from wrbus_opt.simulate.risk import RiskSpec, risk_value

FRONTIER_COLUMNS = (
    "alpha", "cost_usd_per_day", "in_sample_failure", "out_of_sample_failure",
    "out_of_sample_ci_high", "meets_target", "status", "winter_cv_failure_min",
    "winter_cv_failure_max", "winter_cv_meets_target", "robust_premium_usd_per_day",
)  # fmt: skip
"""Columns of ``frontier.csv`` (the ``winter_cv_*`` ones empty without the winter check)."""

BUS_TYPE_CAPITAL_COLUMN = "bus_type_capital_usd_per_day"
SPARE_COLUMNS = ("spare_buses", "spares_usd_per_day", "spare_locations")
"""Columns appended after :data:`FRONTIER_COLUMNS` when a lever is on (formulations/plan.md,
"frontier.csv"): with ``--bus-types``, ``blocks_<type id>`` per selected type (catalogue order)
then :data:`BUS_TYPE_CAPITAL_COLUMN`; with ``--spare-buses``, :data:`SPARE_COLUMNS`."""


def bus_type_columns(type_ids: Sequence[str]) -> tuple[str, ...]:
    """The bus-type columns of ``frontier.csv``: ``blocks_<id>`` per type, then the premium."""
    return (*(f"blocks_{t}" for t in type_ids), BUS_TYPE_CAPITAL_COLUMN)


def frontier_levers(menu: Menu, spares: Any = None) -> dict[str, Any]:
    """The :func:`frontier_table` keywords of a menu and its spare-bus inputs (None: off)."""
    typed = menu.bus_type is not None and menu.bus_type_ids is not None
    return {"bus_type_ids": tuple(menu.bus_type_ids) if typed else None,
            "spares": spares is not None}  # fmt: skip


def fixed_policy_choice(menu: Menu, policy: Policy) -> tuple[int, ...] | None:
    """Per block, the option matching one of the seed's fixed policies
    (:data:`~wrbus_opt.simulate.policies.SEED_POLICIES`: heaters on all or no blocks; charging
    at every eligible terminal: the option with the most terminals); None if some block has no
    such option."""
    if policy.ffh_fraction not in (0.0, 1.0):
        raise ValueError(f"{policy.name}: a fixed menu policy puts heaters on all or no blocks")
    oc, heater, buffer = policy.opportunity_charging, policy.ffh_fraction == 1.0, policy.buffer
    out = []
    for b in range(menu.n_blocks):
        cand = [
            int(o) for o in menu.block_options(b)
            if bool(menu.heater[o]) == heater and math.isclose(menu.buffer[o], buffer)
            and bool(menu.opportunity_charging[o]) == oc
        ]  # fmt: skip
        if not cand and oc:  # a block without eligible layovers cannot charge
            cand = [
                int(o) for o in menu.block_options(b)
                if bool(menu.heater[o]) == heater and math.isclose(menu.buffer[o], buffer)
            ]  # fmt: skip
        if not cand:
            return None
        out.append(max(cand, key=lambda o: len(menu.option_terminals[o])))
    return tuple(out)


def run_frontier(
    menu: Menu,
    alphas: Sequence[float],
    base: RiskSpec,
    settings: SolveSettings = SolveSettings(),
    *,
    sweep: AlphaSweep | None = None,
    spares: Any = None,
    oos: Callable[[Plan], Plan] | None = None,
    progress: bool = False,
) -> tuple[pd.DataFrame, list[Plan], pd.DataFrame]:
    """Sweep ``alphas``; returns (frontier table, plans, fixed-policy table).

    ``spares``: the spare-bus lever's :class:`~wrbus_opt.optimise.model.spares.SpareInputs` (None:
    off).

    ``base``: the risk measure (its ``alpha`` is replaced by each of ``alphas``). ``oos``
    (optional) fills a plan's out-of-sample fields. The solves share one model (``sweep``,
    default a new :class:`~wrbus_opt.optimise.persistent.AlphaSweep` of ``menu`` and these
    settings: built once, only the risk target's rhs changes between alphas; the extensive
    formulation needs one made with the option energies). The tables and plans are written by
    :func:`write_frontier`, the figure by report/.
    """
    from tqdm import tqdm

    measure, k = base.measure, base.k
    if sweep is None and spares is None:
        if settings.formulation == "extensive":
            raise ValueError("the extensive frontier needs a sweep made with the option energies")
        sweep = AlphaSweep(menu, None, measure, k, settings, base.joint_formulation)
    plans: list[Plan] = []
    warm = None
    ordered = sorted(float(v) for v in alphas)
    for a in tqdm(ordered, desc="frontier", unit="alpha", disable=not progress):
        if spares is None:
            assert sweep is not None
            plan = sweep.solve(a, warm_choice=warm)
        else:  # the spare-bus model is rebuilt per alpha (formulations/spares.md)
            plan = solve_menu(menu, None, dataclasses.replace(base, alpha=a), settings,
                              warm_choice=warm, spares=spares)  # fmt: skip
        if oos is not None and plan.choice is not None:
            plan = oos(plan)
        if plan.choice is not None:
            warm = plan.choice
        plans.append(plan)
    table = frontier_table(plans, **frontier_levers(menu, spares))
    spec = dataclasses.replace(base, alpha=1.0)
    fixed_rows = []
    for pol in SEED_POLICIES:
        name = pol.name
        choice = fixed_policy_choice(menu, pol)
        if choice is None:
            continue
        o = np.asarray(choice)
        fixed_rows.append({
            "policy": name,
            "cost_usd_per_day": float(np.asarray(menu.cost_usd_per_day)[o].sum()),
            "in_sample_failure": risk_value(np.asarray(menu.fail)[o], menu.weights, spec),
        })  # fmt: skip
    fixed = pd.DataFrame(fixed_rows, columns=["policy", "cost_usd_per_day", "in_sample_failure"])
    return table, plans, fixed


def frontier_table(plans: Sequence[Plan], bus_type_ids: Sequence[str] | None = None,
                   spares: bool = False) -> pd.DataFrame:  # fmt: skip
    """One row per plan, :data:`FRONTIER_COLUMNS`; then, with ``bus_type_ids`` (the menu's
    types), :func:`bus_type_columns` and, with ``spares``, :data:`SPARE_COLUMNS` (empty for a
    plan without a solution)."""
    rows = []
    columns = list(FRONTIER_COLUMNS)
    if bus_type_ids is not None:
        columns += bus_type_columns(bus_type_ids)
    if spares:
        columns += SPARE_COLUMNS
    for p in plans:
        fails = [c["failure"] for c in (p.winter_cv or []) if c["failure"] is not None]
        lever = {**(_bus_type_cells(p, bus_type_ids) if bus_type_ids is not None else {}),
                 **(_spare_cells(p) if spares else {})}  # fmt: skip
        rows.append({**lever,
            "alpha": p.alpha, "cost_usd_per_day": p.objective_usd_per_day,
            "in_sample_failure": p.in_sample_failure,
            "out_of_sample_failure": p.out_of_sample_failure,
            "out_of_sample_ci_high": p.out_of_sample_ci_high, "meets_target": p.meets_target,
            "status": p.status, "winter_cv_failure_min": min(fails) if fails else None,
            "winter_cv_failure_max": p.winter_cv_failure_max,
            "winter_cv_meets_target": p.winter_cv_meets_target,
            "robust_premium_usd_per_day": p.robust_premium_usd_per_day,
        })  # fmt: skip
    return pd.DataFrame(rows, columns=columns)


def _bus_type_cells(plan: Plan, type_ids: Sequence[str]) -> dict[str, Any]:
    """``blocks_<id>`` and the pack premium of a typed plan (None without a solution)."""
    s = plan.bus_type_summary
    if plan.choice is None or s is None:
        return dict.fromkeys(bus_type_columns(type_ids))
    per = s["blocks_per_type"]
    return {**{f"blocks_{t}": int(per.get(t, 0)) for t in type_ids},
            BUS_TYPE_CAPITAL_COLUMN: float(s["bus_type_capital_usd_per_day"])}  # fmt: skip


def _spare_cells(plan: Plan) -> dict[str, Any]:
    """Total spares, their daily cost and ``location=count`` pairs (``;``-separated) of a
    spared plan (None without a solution)."""
    if plan.choice is None:
        return dict.fromkeys(SPARE_COLUMNS)
    rows = [r for r in plan.spare_buses if int(r["count"]) > 0]
    return {
        "spare_buses": sum(int(r["count"]) for r in rows),
        "spares_usd_per_day": float((plan.cost_breakdown or {}).get("spares", 0.0)),
        "spare_locations": ";".join(f"{r['location']}={int(r['count'])}" for r in rows),
    }


def with_winter_cv(
    prep: Any, plans: list[Plan], base: RiskSpec, settings: SolveSettings, progress: bool = False
) -> tuple[pd.DataFrame, list[Plan]]:  # fmt: skip
    """Each leave-one-winter-out fold swept over the plans' alphas (increasing, warm-started
    like the main sweep) and checked on its held-out winter; the plans gain ``winter_cv``."""
    from tqdm import tqdm

    from wrbus_opt.optimise.winter_cv import solve_fold, winter_cv_fields

    measure, k = base.measure, base.k
    order = sorted(range(len(plans)), key=lambda i: plans[i].alpha)
    checks: dict[int, list] = {i: [] for i in order}
    folds: dict[int, list] = {i: [] for i in order}
    for fold in tqdm(prep.folds, desc="winter check", unit="winter", disable=not progress):
        warm = None
        sweep = None  # with spares every alpha rebuilds the fold's model (spares.md)
        if prep.spares is None:
            fold_menu, fold_energies = prep.menu_for(fold.train_days)
            sweep = AlphaSweep(fold_menu, fold_energies, measure, k, settings,
                               base.joint_formulation)  # fmt: skip
        for i in order:
            spec = dataclasses.replace(base, alpha=plans[i].alpha)
            p, c = solve_fold(prep, fold, spec, spec, settings, warm, sweep)
            warm = p.choice if p.choice is not None else warm
            checks[i].append(c)
            folds[i].append(p)
    out = [dataclasses.replace(p, **winter_cv_fields(checks[i]), fold_plans=tuple(folds[i]))
           for i, p in enumerate(plans)]  # fmt: skip
    return frontier_table(out, **frontier_levers(prep.menu, prep.spares)), out


def with_observed_winters(prep: Any, plans: list[Plan], measure: str, k: int
                          ) -> tuple[pd.DataFrame, list[Plan]]:  # fmt: skip
    """Design plans: each scored on every winter's observed days (no refit)."""
    from wrbus_opt.optimise.winter_cv import observed_winter_checks, winter_cv_fields

    out = []
    for p in plans:
        fps, checks = observed_winter_checks(prep, p, RiskSpec(measure, p.alpha, k))
        out.append(dataclasses.replace(p, **winter_cv_fields(checks), fold_plans=tuple(fps))
                   if checks else p)  # fmt: skip
    return frontier_table(out, **frontier_levers(prep.menu, prep.spares)), out


def write_frontier(
    out: Path,
    table: pd.DataFrame,
    plans: list[Plan],
    fixed: pd.DataFrame,
    provenance: dict[str, Any] | None = None,
    baselines: pd.DataFrame | None = None,
) -> None:
    """Write ``frontier.csv``, ``fixed_policies.csv``, ``frontier.json`` (provenance), one
    ``plan_alpha_<a>.json/.csv`` per point and, given ``baselines`` (the quantile-padding
    plans), ``baselines.csv``; every file atomically. ``frontier.png`` is drawn from these
    tables by :func:`wrbus_opt.report.frontier_figure.write_frontier_figure`."""
    out.mkdir(parents=True, exist_ok=True)
    write_csv_atomic(table, out / "frontier.csv")
    write_csv_atomic(fixed, out / "fixed_policies.csv")
    if baselines is not None:
        write_csv_atomic(baselines, out / "baselines.csv")
    for p in plans:
        p.to_json(out / f"plan_alpha_{p.alpha:g}.json")
        p.to_csv(out / f"plan_alpha_{p.alpha:g}.csv")
        write_fold_plans(out, p, f"plan_alpha_{p.alpha:g}_")
    doc = {
        "points": table.to_dict(orient="records"),
        "fixed_policies": fixed.to_dict(orient="records"),
        "baselines": None if baselines is None else baselines.to_dict(orient="records"),
        "provenance": provenance or {},
    }
    write_text_atomic(out / "frontier.json", json.dumps(doc, indent=2, default=json_default))


def write_fold_plans(out: Path, plan: Plan, prefix: str = "plan_") -> None:
    """``out/winter_cv/<prefix><winter>.json/.csv``: the plan of each leave-one-winter-out fold
    (its out-of-sample scenarios are the held-out winter's: ``wrbus simulate --plan ...
    --replay-oos`` reproduces the fold's verdict)."""
    if not plan.fold_plans:
        return
    folder = out / "winter_cv"
    folder.mkdir(parents=True, exist_ok=True)
    for fp in plan.fold_plans:
        name = f"{prefix}{fp.provenance['winter_cv_fold']}"
        fp.to_json(folder / f"{name}.json")
        if fp.blocks:
            fp.to_csv(folder / f"{name}.csv")
