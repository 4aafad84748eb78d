"""Out-of-sample check of a plan on fresh draws (formulations/risk.md, "Out of sample").

The plan's per-block policy is re-drawn on a fresh scenario set (different seed, >= 10x the
in-sample count) and run through the simulator kernel. Bounds (one-sided, level ``conf``):

* per-block: Clopper-Pearson upper bound of each block's failure count; the worst block
  counts;
* fleet-mean: CLT bound on the mean over scenarios of the per-scenario fleet failure fraction
  ``F_s = mean_b I_bs`` (scenarios are iid, blocks within one are not: using ``F_s`` keeps the
  cross-block correlation in the variance);
* joint: Clopper-Pearson over scenarios of ``1(sum_b I_bs > k)``.

``meets_target`` iff the bound is ``<= alpha``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import stats

from wrbus_opt.optimise.risk import RiskSpec


@dataclass(frozen=True)
class OosResult:
    """Out-of-sample failure (the measure's point estimate), its upper bound and the verdict."""

    failure: float
    ci_high: float
    meets_target: bool
    n_scenarios: int


def clopper_pearson_upper(k: int, n: int, conf: float = 0.95) -> float:
    """One-sided Clopper-Pearson upper bound ``Beta^-1(conf; k+1, n-k)`` (1 when k = n)."""
    if n <= 0:
        return 1.0
    if k >= n:
        return 1.0
    return float(stats.beta.ppf(conf, k + 1, n - k))


def oos_bound(failed: np.ndarray, spec: RiskSpec, conf: float = 0.95) -> OosResult:
    """Bound of ``spec``'s measure from a ``(B, S)`` failure matrix of iid scenarios."""
    failed = np.asarray(failed, dtype=bool)
    n_b, n_s = failed.shape
    if spec.measure == "per-block":
        counts = failed.sum(axis=1)
        point = float(counts.max() / n_s)
        high = max(clopper_pearson_upper(int(c), n_s, conf) for c in counts)
    elif spec.measure == "joint":
        k = int((failed.sum(axis=0) > spec.k).sum())
        point, high = k / n_s, clopper_pearson_upper(k, n_s, conf)
    else:
        frac = failed.mean(axis=0)
        point = float(frac.mean())
        sd = float(frac.std(ddof=1)) if n_s > 1 else 0.0
        high = point + float(stats.norm.ppf(conf)) * sd / np.sqrt(n_s)
    return OosResult(point, float(high), bool(high <= spec.alpha + 1e-12), n_s)


def simulate_policy(
    tt: Any, draw_fn: Callable[[np.ndarray, np.ndarray], Any], params: Any,
    heater: np.ndarray, buffer: np.ndarray, opportunity_charging: np.ndarray,
    block_terminals: list[tuple[int, ...] | None],
) -> Any:  # fmt: skip
    """Kernel result of one per-block policy on the scenarios of ``draw_fn``."""
    from wrbus_opt.optimise.options import masked_plan
    from wrbus_opt.simulate.kernel import charge_plan, simulate

    draws = draw_fn(np.asarray(heater, bool), np.asarray(buffer, float))
    plan = masked_plan(
        tt, charge_plan(tt, params, np.asarray(opportunity_charging, bool), buffer),
        block_terminals,
    )  # fmt: skip
    return simulate(tt, draws, plan, params)


def plan_policy(menu: Any, choice: tuple[int, ...]) -> tuple[np.ndarray, ...] | Any:
    """``(heater, buffer, opportunity_charging, block_terminals)`` of a chosen option vector."""
    o = np.asarray(choice)
    oc = np.asarray(menu.opportunity_charging)[o]
    terms = [menu.option_terminals[oi] if oc[b] else None for b, oi in enumerate(o)]
    return np.asarray(menu.heater)[o], np.asarray(menu.buffer, float)[o], oc, terms
