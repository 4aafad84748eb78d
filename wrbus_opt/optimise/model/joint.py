"""The strengthened joint chance constraint of the menu formulation (formulations/risk.md,
"Joint: strengthened formulation").

:func:`joint_bounds` computes, from the menu's failure matrix alone, which blocks can and must
fail in each scenario and the quantile bound ``q_s`` (Luedtke, Ahmed & Nemhauser 2010) on the
number of failing blocks of scenario ``s`` over every plan that meets the target;
:func:`add_joint_strengthened` writes the rows with those bounds.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import pyomo.environ as pyo

QUANTILE_TOL = 2e-9
"""Slack added to ``alpha`` when the quantile bound lets scenarios be violated: at least the
model's own ``RISK_RHS_TOL``, so the bound never cuts a plan the target row accepts [1]."""


@dataclass(frozen=True)
class JointBounds:
    """Presolve of the joint rows (risk.md).

    Attributes
    ----------
    can_fail : numpy.ndarray
        ``(B, S)`` bool: some option of block ``b`` fails in ``s``.
    must_fail : numpy.ndarray
        ``(B, S)`` bool: every option of block ``b`` fails in ``s``.
    q : numpy.ndarray
        ``(S,)`` int: ``q_s``, an upper bound on ``sum_b f[b,s]`` valid for every plan that
        meets the target (``n_s`` without a target, e.g. the min-risk problem).
    """

    can_fail: np.ndarray
    must_fail: np.ndarray
    q: np.ndarray

    @property
    def n_can(self) -> np.ndarray:
        """``(S,)`` ``n_s``: blocks that can fail in ``s``."""
        return self.can_fail.sum(axis=0)

    @property
    def n_must(self) -> np.ndarray:
        """``(S,)`` ``C_s``: blocks that fail in ``s`` under every option."""
        return self.must_fail.sum(axis=0)


def joint_bounds(fail: np.ndarray, option_block: np.ndarray, n_blocks: int,
                 weights: np.ndarray, k: int, alpha: float | None) -> JointBounds:  # fmt: skip
    """``can_fail``, ``must_fail`` and the quantile bound ``q_s`` (risk.md).

    ``h[s, s']`` = the most blocks that can fail in ``s`` when scenario ``s'`` has at most
    ``k`` failures (block by block: blocks with an option failing in ``s`` but not in ``s'``,
    plus blocks that fail in ``s'`` anyway and can fail in ``s``, plus at most the remaining
    budget ``k - C_s'`` of the others that can fail in ``s``). A plan meeting
    ``sum_s p_s y[s] <= alpha`` violates scenarios of total probability at most ``alpha``,
    so it satisfies some scenario outside any set of probability ``> alpha``; ``q_s`` is the
    value ``h[s, .]`` reaches after removing the smallest values of total probability
    ``<= alpha`` (the scenarios with ``C_s' > k`` are violated by every plan and use up their
    probability first). ``alpha`` None (no target): ``q_s = n_s``.
    """
    fail = np.asarray(fail, dtype=bool)
    blocks = np.asarray(option_block, dtype=np.int64)
    p = np.asarray(weights, dtype=float)
    n_s = fail.shape[1]
    can = np.zeros((n_blocks, n_s), dtype=bool)
    must = np.zeros((n_blocks, n_s), dtype=bool)
    for b in range(n_blocks):
        sub = fail[blocks == b]
        can[b], must[b] = sub.any(axis=0), sub.all(axis=0)
    n_can = can.sum(axis=0)
    n_must = must.sum(axis=0)
    q = n_can.astype(np.int64)
    unsat = n_must > k
    budget = (alpha + QUANTILE_TOL - p[unsat].sum()) if alpha is not None else -1.0
    if budget < 0 or n_s == 0:
        return JointBounds(can, must, q)
    alone = np.zeros((n_s, n_s))  # alone[s, s']: blocks with an option failing in s, not s'
    for b in range(n_blocks):
        sub = fail[blocks == b]
        if sub.any():
            f32 = sub.astype(np.float32)
            alone += (f32.T @ (1.0 - f32)) > 0
    anyway = can.T.astype(np.float64) @ must.astype(np.float64)  # fail in s' regardless
    rest = n_can[:, None] - alone - anyway
    h = alone + anyway + np.minimum(np.maximum(k - n_must, 0)[None, :], rest)
    sat = np.nonzero(~unsat)[0]
    for s in range(n_s):
        order = sat[np.argsort(h[s, sat], kind="stable")]
        j = int(np.searchsorted(np.cumsum(p[order]), budget, side="right"))
        if j < len(order):
            q[s] = min(int(round(h[s, order[j]])), int(n_can[s]))
    return JointBounds(can, must, q)


def add_joint_strengthened(m: pyo.ConcreteModel, f: Any, bounds: JointBounds,
                           n_blocks: int, k: int) -> None:  # fmt: skip
    """``y[s]`` on ``S_joint`` and the rows of risk.md "Joint: strengthened formulation":

    - ``C_s > k``: ``y[s]`` fixed at 1 (every plan exceeds ``k`` in ``s``), no row;
    - ``n_s <= k``: nothing (``s`` cannot exceed ``k``);
    - ``q_s <= k < n_s``: ``joint_cap[s]``: ``sum_b f[b,s] <= k``, no ``y`` (no plan meeting
      the target exceeds ``k`` in ``s``);
    - otherwise, ``k = 0``: ``joint_excess_block[b,s]``: ``f[b,s] <= y[s]`` for every block
      that can fail; ``k > 0``: ``joint_excess[s]``: ``sum_b f[b,s] - k <= (q_s - k) y[s]``.

    ``f(b, s)`` is ``f[b,s]`` (affine in binaries, or a constant 0/1).
    """
    n_can, n_must, q = bounds.n_can, bounds.n_must, bounds.q
    n_s = len(q)
    forced = [s for s in range(n_s) if n_must[s] > k]
    open_s = [s for s in range(n_s) if n_must[s] <= k and q[s] > k]
    capped = [s for s in range(n_s) if n_must[s] <= k < n_can[s] and q[s] <= k]
    m.S_joint = pyo.Set(initialize=sorted(forced + open_s))
    forced_set = set(forced)
    m.y = pyo.Var(m.S_joint, domain=pyo.Binary,
                  bounds=lambda _m, s: (1, 1) if s in forced_set else (0, 1))  # fmt: skip
    blocks_of = {s: np.nonzero(bounds.can_fail[:, s])[0] for s in open_s + capped}

    def total(s: int) -> Any:
        return sum(f(int(b), s) for b in blocks_of[s])

    m.joint_cap = pyo.Constraint(capped, rule=lambda _m, s: total(s) <= k)
    if k == 0:
        pairs = [(int(b), s) for s in open_s for b in blocks_of[s]]
        m.joint_excess_block = pyo.Constraint(pairs, rule=lambda _m, b, s: f(b, s) <= _m.y[s])
    else:
        m.joint_excess = pyo.Constraint(
            open_s, rule=lambda _m, s: total(s) - k <= int(q[s] - k) * _m.y[s]
        )
