"""Solve and read back a plan with the spare-bus lever (formulations/spares.md).

The plan's in-sample failure is that of the simulator's dispatch
(:func:`~wrbus_opt.simulate.spare_dispatch.apply_spares`) of its spares on the in-sample
scenarios: the same rule the out-of-sample check and ``wrbus simulate --plan`` apply.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pyomo.environ as pyo

from wrbus_opt.optimise.menu import Menu, ModelOptions
from wrbus_opt.optimise.model.menu_model import chosen_options
from wrbus_opt.optimise.model.spares import (
    SpareInputs,
    build_spares_model,
    spare_counts,
    spare_records,
)
from wrbus_opt.optimise.plan import (
    Plan,
    per_group_risk,
    plan_from_model,
    solve_plain,
    without_solution,
)
from wrbus_opt.optimise.settings import SolveSettings
from wrbus_opt.optimise.solve import load_profile, solve_model
from wrbus_opt.optimise.spare_bound import free_rescue_menu, lower_bound_usd, max_spares
from wrbus_opt.optimise.spare_dominance import prune_spares
from wrbus_opt.simulate.risk import RiskSpec, risk_value
from wrbus_opt.simulate.spare_dispatch import RescueTable, apply_spares, chosen_rescues


def rescued_failed(menu: Menu, spares: SpareInputs, choice: np.ndarray,
                   counts: dict[int, int]) -> np.ndarray:  # fmt: skip
    """``(B, S)`` in-sample failures of ``choice`` after dispatching ``counts`` spares."""
    choice = np.asarray(choice, dtype=np.int64)
    fail = np.asarray(menu.fail, dtype=bool)[choice]
    return apply_spares(fail, chosen_rescues(spares.usable(menu), choice), counts)


def with_spares(plan: Plan, menu: Menu, spares: SpareInputs, spec: RiskSpec,
                counts: dict[int, int], info: dict[str, Any] | None = None) -> Plan:  # fmt: skip
    """``plan`` with ``spare_buses``, its ``spares`` cost and the in-sample failures of the
    dispatched spares; ``info``: the solve's sizes and bounds for the provenance."""
    if plan.choice is None:
        return plan
    fail = rescued_failed(menu, spares, np.asarray(plan.choice), counts)
    w = np.asarray(menu.weights, dtype=float)
    blocks = [{**row, "in_sample_failure": float(fail[b] @ w)} for b, row in enumerate(plan.blocks)]
    breakdown = None if plan.cost_breakdown is None else {
        **plan.cost_breakdown, "spares": spares.usd_per_day * sum(counts.values())}  # fmt: skip
    return dataclasses.replace(
        plan, blocks=blocks, in_sample_failure=risk_value(fail, w, spec),
        per_winter_in_sample=per_group_risk(menu, fail, spec) or None,
        spare_buses=spare_records(counts, menu.terminal_ids), cost_breakdown=breakdown,
        provenance={**plan.provenance, "spares": {
            "usd_per_spare_day": spares.usd_per_day, "rescue_candidates": len(spares.rescues),
            "joint_rows": "bigm" if spec.measure == "joint" else None, **(info or {})}},
    )  # fmt: skip


def spare_count_bound(menu: Menu, usable: RescueTable, spares: SpareInputs, spec: RiskSpec,
                      plain: Plan, settings: SolveSettings, deadline: Any
                      ) -> tuple[int | None, dict[str, Any]]:  # fmt: skip
    """``N_max`` of :mod:`~wrbus_opt.optimise.spare_bound` from the plan without spares
    (``C_up``) and the free-rescue relaxation (``LB_free``); None when either has no
    solution."""
    if plain.choice is None or not len(usable):
        return None, {}
    free = solve_plain(free_rescue_menu(menu, usable), None, spec, settings, deadline=deadline)
    if free.choice is None:
        return None, {}
    lb = lower_bound_usd(free.objective_usd_per_day, free.mip_gap)
    n_max = max_spares(plain.objective_usd_per_day, lb, spares.usd_per_day)
    return n_max, {"max_spares": n_max, "free_rescue_bound_usd_per_day": lb,
                   "no_spare_usd_per_day": plain.objective_usd_per_day}  # fmt: skip


def solve_with_spares(
    menu: Menu, spares: SpareInputs, spec: RiskSpec, settings: SolveSettings, deadline: Any,
    warm_choice: tuple[int, ...] | None,
) -> Plan:  # fmt: skip
    """:func:`~wrbus_opt.optimise.solve_plan.solve_menu` with spares: the plan without spares
    first (the MIP start and ``C_up``), the spare-count bound ``N_max`` (0: that plan is
    optimal), then the spare model on the options left by spare-aware dominance
    (:mod:`~wrbus_opt.optimise.spare_dominance`), with row ``spare_total``."""
    prof = load_profile(settings.profile)
    site_chargers, robust = settings.site_chargers, settings.robust
    plain_settings = dataclasses.replace(settings, formulation="menu", profile=prof)
    opts = ModelOptions(risk=spec, site_chargers=site_chargers, robust=robust)
    plain = solve_plain(menu, None, spec, plain_settings, deadline=deadline)
    start = plain.choice if plain.choice is not None else warm_choice
    usable = spares.usable(menu)
    n_max, info = spare_count_bound(menu, usable, spares, spec, plain, plain_settings, deadline)
    if n_max == 0 or not len(usable):  # no spare can pay: the plan without spares is optimal
        return with_spares(plain, menu, spares, spec, {}, {**info, "rescue_columns": 0})
    pruned = prune_spares(menu, usable, site_chargers, by_type=menu.one_bus_type)
    m = build_spares_model(pruned.menu, spares, opts, pruned.rescues, n_max)
    info = {**info, "options": len(menu.option_block), "options_kept": len(pruned.kept),
            "rescue_columns_usable": len(usable), "rescue_columns": len(pruned.rescues),
            "spare_capacity_rows": len(m.spare_capacity)}  # fmt: skip
    wc = pruned.model_choice(start)
    if wc is not None:
        for b, o in m.BO:
            m.x[b, o].set_value(1.0 if wc[b] == o else 0.0)
        for lo in m.L:
            m.spares[lo].set_value(0)
        for i in m.RESCUE:
            m.rescue[i].set_value(0)
        if hasattr(m, "use_type") and pruned.menu.bus_type is not None:  # --one-bus-type
            used = {int(np.asarray(pruned.menu.bus_type)[o]) for o in wc}
            for t in m.BT:
                m.use_type[t].set_value(1 if t in used else 0)
    out = solve_model(m, prof, deadline, warm_start=wc is not None)
    if out.status == "infeasible":
        mr = build_spares_model(pruned.menu, spares, dataclasses.replace(opts, min_risk=True),
                                pruned.rescues)  # fmt: skip
        out_r = solve_model(mr, prof, deadline)
        min_risk = None
        if out_r.has_solution:
            fail = rescued_failed(menu, spares, pruned.full_choice(chosen_options(
                mr, pruned.menu, "x")), spare_counts(mr))  # fmt: skip
            by_group = per_group_risk(menu, fail, spec) if robust else {}
            min_risk = max(by_group.values()) if by_group else float(
                risk_value(fail, menu.weights, spec))  # fmt: skip
        return plan_from_model(menu, spec, "menu", without_solution(out, out_r.solve_seconds),
                               None, min_risk, m, prof)  # fmt: skip
    if not out.has_solution:
        return plan_from_model(menu, spec, "menu", without_solution(out), None, None, m, prof)
    choice = pruned.full_choice(chosen_options(m, pruned.menu, "x"))
    counts = spare_counts(m)
    # the objective of the rounded spare counts (HiGHS may return 0.99999998 of a spare)
    solved = sum(float(pyo.value(m.spares[lo]) or 0.0) for lo in m.L)
    objective = out.objective + spares.usd_per_day * (sum(counts.values()) - solved)
    plan = plan_from_model(menu, spec, "menu", dataclasses.replace(out, objective=objective),
                           choice, None, m, prof)  # fmt: skip
    return with_spares(plan, menu, spares, spec, counts,
                       {**info, "bound_usd_per_day": out.bound})  # fmt: skip
