"""Solve and read back a plan with the spare-bus lever (formulations/spares.md).

The plan's in-sample failure is that of the simulator's dispatch
(:func:`~wrbus_opt.simulate.spare_dispatch.apply_spares`) of its spares on the in-sample
scenarios: the same rule the out-of-sample check and ``wrbus simulate --plan`` apply.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from wrbus_opt.optimise.menu import Menu, ModelOptions, chosen_options
from wrbus_opt.optimise.plan import Plan, per_group_risk, plan_from_model
from wrbus_opt.optimise.risk import RiskSpec, risk_value
from wrbus_opt.optimise.solve import load_profile, solve_model
from wrbus_opt.optimise.spares import (
    SpareInputs,
    build_spares_model,
    spare_counts,
    spare_records,
)
from wrbus_opt.simulate.spare_dispatch import apply_spares, chosen_rescues


def rescued_failed(menu: Menu, spares: SpareInputs, choice: np.ndarray,
                   counts: dict[int, int]) -> np.ndarray:  # fmt: skip
    """``(B, S)`` in-sample failures of ``choice`` after dispatching ``counts`` spares."""
    choice = np.asarray(choice, dtype=np.int64)
    fail = np.asarray(menu.fail, dtype=bool)[choice]
    return apply_spares(fail, chosen_rescues(spares.usable(menu), choice), counts)


def with_spares(plan: Plan, menu: Menu, spares: SpareInputs, spec: RiskSpec,
                counts: dict[int, int]) -> Plan:  # fmt: skip
    """``plan`` with ``spare_buses``, its ``spares`` cost and the in-sample failures of the
    dispatched spares."""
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
            "joint_rows": "bigm" if spec.measure == "joint" else None}},
    )  # fmt: skip


def solve_with_spares(
    menu: Menu, spares: SpareInputs, spec: RiskSpec, site_chargers: bool, profile: Any,
    deadline: Any, warm_choice: tuple[int, ...] | None, robust: bool,
) -> Plan:  # fmt: skip
    """:func:`~wrbus_opt.optimise.plan.solve_menu` with spares (no dominance pruning: an
    option's rescuability is not in its failure row)."""
    from wrbus_opt.optimise.plan import solve_menu

    prof = load_profile(profile)
    opts = ModelOptions(risk=spec, site_chargers=site_chargers, robust=robust)
    if warm_choice is None:  # the plan without spares is feasible here: start from it
        plain = solve_menu(menu, None, spec, "menu", site_chargers, prof, deadline,
                           robust=robust)  # fmt: skip
        warm_choice = plain.choice
    m = build_spares_model(menu, spares, opts)
    if warm_choice is not None:
        for b, o in m.BO:
            m.x[b, o].set_value(1.0 if warm_choice[b] == o else 0.0)
        for lo in m.L:
            m.spares[lo].set_value(0)
        for i in m.RESCUE:
            m.rescue[i].set_value(0)
        if hasattr(m, "use_type") and menu.bus_type is not None:  # --one-bus-type
            used = {int(np.asarray(menu.bus_type)[o]) for o in warm_choice}
            for t in m.BT:
                m.use_type[t].set_value(1 if t in used else 0)
    out = solve_model(m, prof, deadline, warm_start=warm_choice is not None)
    if out.status == "infeasible":
        mr = build_spares_model(menu, spares, dataclasses.replace(opts, min_risk=True))
        out_r = solve_model(mr, prof, deadline)
        min_risk = None
        if out_r.has_solution:
            fail = rescued_failed(menu, spares, chosen_options(mr, menu, "x"), spare_counts(mr))
            by_group = per_group_risk(menu, fail, spec) if robust else {}
            min_risk = max(by_group.values()) if by_group else float(
                risk_value(fail, menu.weights, spec))  # fmt: skip
        return plan_from_model(menu, spec, "menu", out.status, math.nan, math.nan,
                               out.solve_seconds + out_r.solve_seconds, None, min_risk, m, prof)  # fmt: skip
    if not out.has_solution:
        return plan_from_model(menu, spec, "menu", out.status, math.nan, math.nan,
                               out.solve_seconds, None, None, m, prof)  # fmt: skip
    choice = chosen_options(m, menu, "x")
    plan = plan_from_model(menu, spec, "menu", out.status, out.objective, out.mip_gap,
                           out.solve_seconds, choice, None, m, prof)  # fmt: skip
    return with_spares(plan, menu, spares, spec, spare_counts(m))
