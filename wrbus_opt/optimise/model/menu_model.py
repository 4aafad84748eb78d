"""The menu formulation's model blocks (formulations/menu.md): :func:`build_model` turns a
:class:`~wrbus_opt.optimise.menu.Menu` into a Pyomo model by calling, in order,
:func:`add_block_options`, :func:`~wrbus_opt.optimise.model.risk_rows.add_option_risk_target`
(fleet-mean, per-block) or :func:`~wrbus_opt.optimise.model.risk_rows.add_risk_target` (joint),
:func:`~wrbus_opt.optimise.model.chargers.add_terminal_chargers` (siting on) and
:func:`~wrbus_opt.optimise.model.cost.add_cost`.
"""

from __future__ import annotations

import numpy as np
import pyomo.environ as pyo

from wrbus_opt.errors import InputError
from wrbus_opt.optimise.menu import Menu, ModelOptions
from wrbus_opt.optimise.model.chargers import add_terminal_chargers, terminal_cliques
from wrbus_opt.optimise.model.joint import JointBounds, joint_bounds
from wrbus_opt.optimise.model.risk_rows import add_option_risk_target, add_risk_target
from wrbus_opt.simulate.risk import group_weights


def add_block_options(m: pyo.ConcreteModel, menu: Menu) -> None:
    """Sets ``B``, ``BO``; variables ``x[b,o]`` binary (the first-stage choice of every
    formulation); rows ``one_option[b]`` (menu.md eq. one_option: exactly one option per
    block)."""
    m.B = pyo.RangeSet(0, menu.n_blocks - 1)
    m.BO = pyo.Set(
        dimen=2, initialize=[(int(b), o) for o, b in enumerate(menu.option_block)], ordered=True
    )
    m.x = x = pyo.Var(m.BO, domain=pyo.Binary)
    by_block = {b: [int(o) for o in menu.block_options(b)] for b in range(menu.n_blocks)}
    m.one_option = pyo.Constraint(m.B, rule=lambda _m, b: sum(x[b, o] for o in by_block[b]) == 1)


def failure_expressions(m: pyo.ConcreteModel, menu: Menu) -> dict[tuple[int, int], object]:
    """``f[b,s] = sum_o fail[o,s] x[b,o]`` (menu.md eq. fail_menu); a constant where all of the
    block's options agree."""
    fail = np.asarray(menu.fail, dtype=bool)
    out: dict[tuple[int, int], object] = {}
    for b in range(menu.n_blocks):
        opts = menu.block_options(b)
        sub = fail[opts]
        any_f, all_f = sub.any(axis=0), sub.all(axis=0)
        for s in np.nonzero(all_f)[0]:
            out[(b, int(s))] = 1
        for s in np.nonzero(any_f & ~all_f)[0]:
            out[(b, int(s))] = sum(m.x[b, int(o)] for o in opts[sub[:, s]])
    return out


def charger_bounds(menu: Menu, cliques: dict[int, list[tuple[int, ...]]]) -> np.ndarray:
    """``N_t``: the most distinct blocks in one clique at ``t`` (never more buses at once),
    optionally capped by ``menu.max_chargers_per_site``."""
    out = np.zeros(len(menu.terminal_ids), dtype=np.int64)
    for t, cl in cliques.items():
        out[t] = max(len({int(menu.option_block[o]) for o in c}) for c in cl)
    for ts in menu.option_terminals:
        for t in ts:
            out[t] = max(out[t], 1)
    if menu.max_chargers_per_site is not None:
        out = np.minimum(out, int(menu.max_chargers_per_site))
    return out


def add_menu_chargers(m: pyo.ConcreteModel, menu: Menu) -> None:
    """The siting block of chargers.md on the menu's options and occupancy intervals."""
    cliques = terminal_cliques(
        menu.interval_option, menu.interval_terminal, menu.interval_start_s,
        menu.interval_end_s, len(menu.terminal_ids),
    )  # fmt: skip
    add_terminal_chargers(
        m, menu.option_block, menu.option_terminals, cliques, charger_bounds(menu, cliques),
        menu.site_usd_per_day, menu.charger_usd_per_day,
    )  # fmt: skip


def build_model(menu: Menu, opts: ModelOptions) -> pyo.ConcreteModel:
    """The menu MILP (menu.md): options, risk target, chargers (optional), cost."""
    from wrbus_opt.optimise.model.cost import add_cost, add_min_risk_objective

    if opts.mutable_alpha and strengthened_joint(opts) and not opts.min_risk:
        raise ValueError("the strengthened joint rows depend on alpha: no mutable alpha")
    m = pyo.ConcreteModel(name="wrbus_menu")
    add_block_options(m, menu)
    groups = risk_groups(menu, opts)
    if opts.risk.measure in ("fleet-mean", "per-block"):  # linear in x: one term per option
        fail = np.asarray(menu.fail, dtype=float)
        prob = fail @ np.asarray(menu.weights, dtype=float)
        add_option_risk_target(m, m.x, menu.option_block, prob, menu.n_blocks, opts,
                               None if groups is None else (fail @ groups.T).T)  # fmt: skip
    else:
        add_risk_target(m, failure_expressions(m, menu), menu.weights, menu.n_blocks, opts,
                        groups, menu_joint_bounds(menu, opts))  # fmt: skip
    if opts.site_chargers:
        add_menu_chargers(m, menu)
    if opts.one_bus_type or menu.one_bus_type:
        from wrbus_opt.optimise.model.bus_type import add_one_bus_type

        add_one_bus_type(m, menu)
    add_cost(m, np.asarray(menu.cost_usd_per_day, float))
    if opts.min_risk:
        add_min_risk_objective(m)
    return m


def strengthened_joint(opts: ModelOptions) -> bool:
    """The joint measure with ``joint_formulation = "strengthened"`` (risk.md)."""
    return opts.risk.measure == "joint" and opts.risk.joint_formulation == "strengthened"


def menu_joint_bounds(menu: Menu, opts: ModelOptions) -> JointBounds | None:
    """The strengthened joint rows' bounds (risk.md) when ``opts.risk`` asks for them; the
    quantile bound uses the overall weights (a plan meeting the target in every winter group
    meets it overall) and is off in the min-risk problem (no target)."""
    if not strengthened_joint(opts):
        return None
    return joint_bounds(menu.fail, menu.option_block, menu.n_blocks, menu.weights, opts.risk.k,
                        None if opts.min_risk else opts.risk.alpha)  # fmt: skip


def risk_groups(menu: Menu, opts: ModelOptions) -> np.ndarray | None:
    """``(G, S)`` within-winter weights when ``opts.robust`` (None otherwise)."""
    if not opts.robust:
        return None
    if menu.scenario_group is None:
        raise InputError("--robust", None, "needs scenarios labelled by winter")
    return group_weights(menu.weights, menu.scenario_group)


def chosen_options(m: pyo.ConcreteModel, menu: Menu, var_name: str = "x") -> np.ndarray:
    """``(B,)`` global option index chosen per block (the ``x``/``w`` at 1)."""
    x = getattr(m, var_name)
    out = np.full(menu.n_blocks, -1, dtype=np.int64)
    for b, o in m.BO:
        v = x[b, o].value
        if v is not None and v > 0.5:
            out[b] = o
    return out
