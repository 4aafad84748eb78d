"""The risk measure (formulations/risk.md): :class:`RiskSpec` (fleet-mean, per-block, joint
and their target ``alpha``) and :func:`risk_value` of a failure matrix. The model's rows for it
are in :mod:`wrbus_opt.optimise.model.risk_rows`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from wrbus_opt.errors import InputError
from wrbus_opt.simulate.bounds import RISK_MEASURES

RISK_RHS_TOL = 1e-9
"""Slack on the rhs of the risk rows so that a target met exactly by counts is not lost to
floating-point rounding of ``p_s`` [1]."""

JOINT_FORMULATIONS = ("strengthened", "bigm")
"""``strengthened`` (default; menu formulation only) or ``bigm`` (one aggregated row per
scenario with ``M_s = n_s - k``; the extensive formulation always uses it)."""


@dataclass(frozen=True)
class RiskSpec:
    """Risk target.

    Attributes
    ----------
    measure : str
        ``fleet-mean`` (mean over blocks and scenarios of failure <= alpha), ``per-block``
        (each block's failure probability <= alpha) or ``joint`` (P(more than k blocks fail
        in a scenario) <= alpha).
    alpha : float
        Target in [0, 1].
    k : int
        Joint measure only: number of failing blocks tolerated in a scenario.
    joint_formulation : str
        Joint measure, menu formulation only: ``strengthened`` (dominated options removed,
        quantile big-M, k = 0 disaggregated; risk.md) or ``bigm`` (the aggregated rows with
        ``M_s = n_s - k``). Both give the same optimum.
    """

    measure: str = "fleet-mean"
    alpha: float = 0.10
    k: int = 0
    joint_formulation: str = "strengthened"

    def __post_init__(self) -> None:
        if self.measure not in RISK_MEASURES:
            raise InputError("--risk", None, f"expected one of {RISK_MEASURES}, got {self.measure!r}")
        if not 0.0 <= self.alpha <= 1.0:
            raise InputError("--alpha", None, f"expected 0 <= alpha <= 1, got {self.alpha}")
        if self.k < 0:
            raise InputError("--k", None, f"expected an integer k >= 0, got {self.k!r}")
        if self.joint_formulation not in JOINT_FORMULATIONS:
            raise InputError("--joint-formulation", None, f"expected one of {JOINT_FORMULATIONS}, "
                             f"got {self.joint_formulation!r}")  # fmt: skip


def risk_value(failed: np.ndarray, weights: np.ndarray, spec: RiskSpec) -> float:
    """The measure of ``spec`` evaluated on a ``(B, S)`` bool failure matrix [1].

    ``per-block`` returns the worst block's failure probability.
    """
    failed = np.asarray(failed, dtype=bool)
    w = np.asarray(weights, dtype=float)
    if spec.measure == "fleet-mean":
        return float((failed.mean(axis=0) * w).sum()) if failed.size else 0.0
    if spec.measure == "per-block":
        return float((failed @ w).max()) if failed.size else 0.0
    return float(((failed.sum(axis=0) > spec.k) * w).sum())


def group_weights(weights: np.ndarray, group: np.ndarray) -> np.ndarray:
    """``(G, S)`` within-group weights ``p^g_s = p_s 1[group_s = g] / sum_(s in g) p_s``
    (groups ``0 .. G-1``; every group needs a scenario)."""
    w = np.asarray(weights, dtype=float)
    grp = np.asarray(group, dtype=np.int64)
    n_g = int(grp.max()) + 1 if len(grp) else 0
    out = np.zeros((n_g, len(w)))
    for g in range(n_g):
        sel = grp == g
        if not sel.any() or w[sel].sum() <= 0:
            raise ValueError(f"group {g} has no scenario of positive weight")
        out[g, sel] = w[sel] / w[sel].sum()
    return out
