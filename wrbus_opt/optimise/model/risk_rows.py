"""Risk target rows shared by the menu and the extensive formulation (formulations/risk.md).

Both formulations hand :func:`add_risk_target` an affine failure indicator ``f[b, s]`` (menu:
``sum_o fail[o,s] x[b,o]``; extensive: ``z[b,s]``) or a constant 0/1 where the pair is decided
before the solve, plus the scenario weights ``p_s``. The measure itself (:class:`~wrbus_opt.
optimise.risk.RiskSpec`, :func:`~wrbus_opt.simulate.risk.risk_value`) is in
:mod:`wrbus_opt.simulate.risk`.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import pyomo.environ as pyo

from wrbus_opt.optimise.menu import ModelOptions
from wrbus_opt.optimise.model.joint import JointBounds, add_joint_strengthened
from wrbus_opt.simulate.risk import RISK_RHS_TOL, RiskSpec


def add_risk_target(
    m: pyo.ConcreteModel,
    fail: Mapping[tuple[int, int], Any],
    weights: np.ndarray,
    n_blocks: int,
    opts: ModelOptions,
    groups: np.ndarray | None = None,
    joint: JointBounds | None = None,
) -> None:
    """Risk rows (risk.md): ``risk_fleet_mean``, ``risk_per_block[b]`` or ``joint_excess[s]``
    with ``joint_target``; with ``groups`` (robust over winters) the target rows are written
    once per group instead: ``risk_fleet_mean_group[g]``, ``risk_per_block_group[g, b]``,
    ``joint_target_group[g]``.

    Parameters
    ----------
    fail : Mapping
        ``(b, s) -> f[b,s]``: a Pyomo affine expression in binaries, or an int 0/1 constant.
    weights : numpy.ndarray
        ``(S,)`` scenario probabilities ``p_s``.
    opts : ModelOptions
        The measure and target (``opts.risk``); ``opts.min_risk``: ``alpha`` replaced by a
        variable ``risk_level`` (the min-risk problem's objective); ``opts.mutable_alpha``: the
        target a mutable Param ``risk_alpha`` (one model re-solved per alpha).
    groups : numpy.ndarray or None
        ``(G, S)`` within-group scenario weights ``p^g_s`` (each row sums to 1, zero outside
        group ``g``; :func:`group_weights`): the measure must hold in every group.
    joint : JointBounds or None
        Joint measure: the strengthened rows of
        :func:`~wrbus_opt.optimise.model.joint.add_joint_strengthened` with these bounds (computed
        for the same target and groups); None: the big-M rows below.

    Notes
    -----
    Joint, ``joint`` None (``bigm``): ``y[s]`` binary, ``sum_b f[b,s] - k <= M_s y[s]`` with
    ``M_s = n_s - k`` where ``n_s`` counts the blocks that can fail in ``s`` (``f`` not the
    constant 0); scenarios with ``M_s <= 0`` cannot exceed ``k`` and get no ``y``. Valid:
    ``sum_b f[b,s] <= n_s``. With ``joint``: the strengthened rows (risk.md).
    """
    spec, min_risk, mutable_alpha = opts.risk, opts.min_risk, opts.mutable_alpha
    p = np.asarray(weights, dtype=float)
    n_scen = len(p)
    m.risk_zero = pyo.Var(bounds=(0.0, 0.0))
    rhs = risk_rhs(m, spec, min_risk, mutable_alpha)

    def f(b: int, s: int) -> Any:
        return fail.get((b, s), 0)

    if groups is not None:
        _add_group_rows(m, f, np.asarray(groups, dtype=float), n_blocks, spec, rhs, joint)
        return
    if spec.measure == "fleet-mean":
        expr = sum(p[s] / n_blocks * f(b, s) for b in range(n_blocks) for s in range(n_scen))
        m.risk_fleet_mean = pyo.Constraint(expr=_le(m, expr, rhs))
    elif spec.measure == "per-block":
        m.risk_per_block = pyo.Constraint(
            range(n_blocks),
            rule=lambda _m, b: _le(_m, sum(p[s] * f(b, s) for s in range(n_scen)), rhs),
        )
    else:
        _add_joint_rows(m, f, n_blocks, n_scen, spec.k, joint)
        m.joint_target = pyo.Constraint(expr=_le(m, sum(p[s] * m.y[s] for s in m.S_joint), rhs))


def _add_joint_rows(m: pyo.ConcreteModel, f: Any, n_blocks: int, n_scen: int, k: int,
                    joint: JointBounds | None) -> None:  # fmt: skip
    if joint is None:
        _add_joint_excess(m, f, n_blocks, n_scen, k)
    else:
        add_joint_strengthened(m, f, joint, n_blocks, k)


def _add_joint_excess(m: pyo.ConcreteModel, f: Any, n_blocks: int, n_scen: int, k: int) -> None:
    """``y[s]`` and ``joint_excess[s]``: ``sum_b f[b,s] - k <= M_s y[s]``, ``M_s = n_s - k``
    (scenarios that cannot exceed ``k`` get no ``y``)."""
    n_can = {s: sum(1 for b in range(n_blocks) if not _is_zero(f(b, s))) for s in range(n_scen)}
    big_m = {s: n_can[s] - k for s in range(n_scen)}
    m.S_joint = pyo.Set(initialize=[s for s in range(n_scen) if big_m[s] > 0])
    m.y = pyo.Var(m.S_joint, domain=pyo.Binary)
    m.joint_excess = pyo.Constraint(
        m.S_joint,
        rule=lambda _m, s: sum(f(b, s) for b in range(n_blocks)) - k <= big_m[s] * _m.y[s],
    )


def _add_group_rows(m: pyo.ConcreteModel, f: Any, groups: np.ndarray, n_blocks: int,
                    spec: RiskSpec, rhs: Any, joint: JointBounds | None) -> None:  # fmt: skip
    """The target rows of :func:`add_risk_target`, once per group ``g`` (risk.md, "Robust over
    winters")."""
    n_g, n_scen = groups.shape
    m.GROUPS = pyo.RangeSet(0, n_g - 1)  # not ``G``: the extensive model's charge index set
    support = [np.nonzero(groups[g] > 0)[0] for g in range(n_g)]
    if spec.measure == "fleet-mean":
        m.risk_fleet_mean_group = pyo.Constraint(m.GROUPS, rule=lambda _m, g: _le(_m, sum(
            groups[g, s] / n_blocks * f(b, s) for b in range(n_blocks) for s in support[g]
        ), rhs))  # fmt: skip
    elif spec.measure == "per-block":
        m.risk_per_block_group = pyo.Constraint(m.GROUPS, range(n_blocks), rule=lambda _m, g,
            b: _le(_m, sum(groups[g, s] * f(b, s) for s in support[g]), rhs))  # fmt: skip
    else:
        _add_joint_rows(m, f, n_blocks, n_scen, spec.k, joint)
        m.joint_target_group = pyo.Constraint(m.GROUPS, rule=lambda _m, g: _le(_m, sum(
            groups[g, s] * _m.y[s] for s in _m.S_joint if groups[g, s] > 0), rhs))  # fmt: skip


def risk_rhs(m: pyo.ConcreteModel, spec: RiskSpec, min_risk: bool = False,
             mutable_alpha: bool = False) -> Any:  # fmt: skip
    """The right-hand side of the risk target rows: ``alpha + tol``; the variable
    ``risk_level`` in the min-risk problem; with ``mutable_alpha`` the mutable Param
    ``risk_alpha`` (value ``alpha + tol``), so that a persistent solver re-solves the same
    model at another alpha by changing that one value (:mod:`wrbus_opt.optimise.persistent`)."""
    if min_risk:
        m.risk_level = pyo.Var(bounds=(0.0, 1.0))
        return m.risk_level
    if mutable_alpha:
        m.risk_alpha = pyo.Param(mutable=True, initialize=spec.alpha + RISK_RHS_TOL)
        return m.risk_alpha
    return spec.alpha + RISK_RHS_TOL


def add_option_risk_target(
    m: pyo.ConcreteModel,
    x: Any,
    option_block: np.ndarray,
    option_prob: np.ndarray,
    n_blocks: int,
    opts: ModelOptions,
    group_prob: np.ndarray | None = None,
) -> None:
    """Fleet-mean and per-block rows on the option variables directly (menu formulation).

    With exactly one option per block (``one_option``), ``sum_s p_s f[b,s] = sum_o pi_o
    x[b,o]`` where ``pi_o = sum_s p_s fail[o,s]`` (the option's failure probability), so
    ``risk_fleet_mean``: ``(1/|B|) sum_(b,o) pi_o x[b,o] <= alpha + tol`` and
    ``risk_per_block[b]``: ``sum_o pi_o x[b,o] <= alpha + tol`` are the rows of
    :func:`add_risk_target` with one term per option instead of one per (block, scenario)
    (risk.md). The joint measure needs ``f[b,s]`` itself: use :func:`add_risk_target`.
    ``group_prob`` ``(G, N)``: ``pi^g_o = sum_s p^g_s fail[o,s]`` per winter group; the rows are
    then ``risk_fleet_mean_group[g]`` / ``risk_per_block_group[g, b]`` (robust over winters).
    """
    spec, min_risk, mutable_alpha = opts.risk, opts.min_risk, opts.mutable_alpha
    if spec.measure not in ("fleet-mean", "per-block"):
        raise ValueError("add_option_risk_target: fleet-mean or per-block only")
    from pyomo.core.expr.numeric_expr import LinearExpression

    prob = np.asarray(option_prob, dtype=float)
    blocks = np.asarray(option_block, dtype=np.int64)
    rhs = risk_rhs(m, spec, min_risk, mutable_alpha)
    if group_prob is not None:
        _add_option_group_rows(m, x, blocks, np.asarray(group_prob, float), n_blocks, spec, rhs)
        return
    if spec.measure == "fleet-mean":
        lhs = LinearExpression(
            constant=0.0, linear_coefs=list(prob / n_blocks),
            linear_vars=[x[int(b), o] for o, b in enumerate(blocks)],
        )  # fmt: skip
        m.risk_fleet_mean = pyo.Constraint(expr=lhs <= rhs)
        return
    by_block = _options_by_block(blocks, n_blocks)

    def row(_m: pyo.ConcreteModel, b: int) -> Any:
        opts = by_block[b]
        lhs = LinearExpression(constant=0.0, linear_coefs=[float(prob[o]) for o in opts],
                               linear_vars=[x[b, o] for o in opts])  # fmt: skip
        return lhs <= rhs

    m.risk_per_block = pyo.Constraint(range(n_blocks), rule=row)


def _add_option_group_rows(m: pyo.ConcreteModel, x: Any, blocks: np.ndarray, prob: np.ndarray,
                           n_blocks: int, spec: RiskSpec, rhs: Any) -> None:  # fmt: skip
    from pyomo.core.expr.numeric_expr import LinearExpression

    m.GROUPS = pyo.RangeSet(0, prob.shape[0] - 1)
    by_block = _options_by_block(blocks, n_blocks)
    if spec.measure == "fleet-mean":
        m.risk_fleet_mean_group = pyo.Constraint(m.GROUPS, rule=lambda _m, g: LinearExpression(
            constant=0.0, linear_coefs=list(prob[g] / n_blocks),
            linear_vars=[x[int(b), o] for o, b in enumerate(blocks)]) <= rhs)  # fmt: skip
        return
    m.risk_per_block_group = pyo.Constraint(m.GROUPS, range(n_blocks), rule=lambda _m, g, b: (
        LinearExpression(constant=0.0, linear_coefs=[float(prob[g, o]) for o in by_block[b]],
                         linear_vars=[x[b, o] for o in by_block[b]]) <= rhs))  # fmt: skip


def _options_by_block(blocks: np.ndarray, n_blocks: int) -> list[list[int]]:
    """Option indices of each block, in option order."""
    out: list[list[int]] = [[] for _ in range(n_blocks)]
    for o, b in enumerate(blocks):
        out[int(b)].append(o)
    return out


def _is_zero(v: Any) -> bool:
    return isinstance(v, int | float) and v == 0


def _le(m: pyo.ConcreteModel, lhs: Any, rhs: Any) -> Any:
    """``lhs <= rhs``; a constant ``lhs`` gets a fixed-at-zero variable so that an unmeetable
    target becomes an infeasible model (reported by the solver) rather than a build error."""
    return lhs + m.risk_zero <= rhs
