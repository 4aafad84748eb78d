"""Failure measures and their confidence bounds, defined once (formulations/risk.md, "Out of
sample"; paper eq. fail_prob).

Every verdict the tool prints -- the optimiser's out-of-sample check, ``wrbus simulate``'s
``fleet.json``, the frontier -- reads a ``(B, S)`` bool failure matrix of iid scenarios through
:func:`measure_bound`, so the same matrix gives the same number in every command.

Measures (``measure`` of :data:`RISK_MEASURES`):

* ``fleet-mean``: ``mean_s F_s`` with ``F_s = mean_b I_bs`` the fleet fraction failing in
  scenario ``s``; one-sided CLT bound over scenarios (blocks of one scenario share its weather
  draw, so the scenario is the independent unit), clipped to 1;
* ``per-block``: the worst block's failure share; bound = the largest per-block one-sided
  Clopper-Pearson upper bound;
* ``joint``: share of scenarios with more than ``k`` failing blocks; one-sided Clopper-Pearson.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.stats import beta, norm

from wrbus_opt.errors import InputError

RISK_MEASURES: tuple[str, ...] = ("fleet-mean", "per-block", "joint")
"""The risk measures of ``--risk`` (formulations/risk.md)."""

DEFAULT_LEVEL = 0.95
"""Confidence level of every one-sided bound [1]."""


def _check_failed(failed: np.ndarray) -> np.ndarray:
    f = np.asarray(failed)
    if f.ndim != 2 or f.shape[1] < 1:
        raise InputError("failed", None, f"expected a (B, S) array with S >= 1, got {f.shape}")
    return f.astype(bool, copy=False)


def _check_level(level: float) -> float:
    if not (0.0 < float(level) < 1.0):
        raise InputError("level", None, f"expected 0 < level < 1, got {level!r}")
    return float(level)


def clopper_pearson(k: np.ndarray, n: np.ndarray | int, level: float = DEFAULT_LEVEL) -> tuple:
    """Two-sided exact binomial interval ``(low, high)`` for ``k`` of ``n`` (arrays broadcast)."""
    k = np.asarray(k, dtype=float)
    n = np.asarray(n, dtype=float)
    a = (1.0 - _check_level(level)) / 2.0
    lo = np.where(k > 0, beta.ppf(a, np.maximum(k, 1e-300), n - k + 1), 0.0)
    hi = np.where(k < n, beta.ppf(1 - a, k + 1, np.maximum(n - k, 1e-300)), 1.0)
    return lo, hi


def clopper_pearson_upper(k: np.ndarray | int, n: int, level: float = DEFAULT_LEVEL) -> np.ndarray:
    """One-sided Clopper-Pearson upper bound ``Beta^-1(level; k+1, n-k)`` [1]; 1 where
    ``k >= n`` (and for ``n <= 0``). Scalar in, 0-d array out (use ``float()``)."""
    k = np.asarray(k, dtype=float)
    if n <= 0:
        return np.ones_like(k)
    lv = _check_level(level)
    return np.where(k < n, beta.ppf(lv, k + 1.0, np.maximum(n - k, 1e-300)), 1.0)


def fleet_fractions(failed: np.ndarray) -> np.ndarray:
    """``F_s = mean_b I_bs`` ``(S,)``: the fleet fraction failing in each scenario [1]."""
    return _check_failed(failed).mean(axis=0)


def fleet_failure(failed: np.ndarray) -> float:
    """The fleet failure probability ``mean_s F_s`` [1] (the fleet-mean measure; the mean over
    blocks and scenarios, summed in this one order so that every command prints the same
    float)."""
    return float(fleet_fractions(failed).mean())


def _fleet_mean_sd(failed: np.ndarray) -> tuple[float, float, int]:
    f_s = fleet_fractions(failed)
    n = len(f_s)
    return float(f_s.mean()), float(f_s.std(ddof=1)) if n > 1 else 0.0, n


def fleet_failure_se(failed: np.ndarray) -> float:
    """Standard error ``sd_s(F) / sqrt(S)`` (ddof=1; 0 when S = 1) of :func:`fleet_failure`."""
    _, sd, n = _fleet_mean_sd(failed)
    return sd / float(np.sqrt(n))


def fleet_failure_ci(
    failed: np.ndarray, level: float = DEFAULT_LEVEL
) -> tuple[float, float, float]:
    """Scenario-clustered two-sided CI ``(mean, low, high)`` of the fleet failure probability:
    ``mean -/+ z_{(1+level)/2} sd_s(F) / sqrt(S)`` (ddof=1), clipped to ``[0, 1]``.

    The days are fixed strata, so treating the ``S`` fractions as iid is conservative when the
    days differ.
    """
    mean, sd, n = _fleet_mean_sd(failed)
    half = float(norm.ppf(0.5 + _check_level(level) / 2.0)) * sd / np.sqrt(n)
    return mean, max(0.0, mean - half), min(1.0, mean + half)


def fleet_mean_upper_bound(failed: np.ndarray, level: float = DEFAULT_LEVEL) -> float:
    """One-sided bound ``min(1, mean_s F_s + z_level sd_s(F) / sqrt(S))`` [1]."""
    mean, sd, n = _fleet_mean_sd(failed)
    return min(1.0, mean + float(norm.ppf(_check_level(level))) * sd / np.sqrt(n))


def block_upper_bound(failed: np.ndarray, level: float = DEFAULT_LEVEL) -> np.ndarray:
    """Per-block one-sided Clopper-Pearson upper bound ``(B,)`` of ``p_b``."""
    f = _check_failed(failed)
    return clopper_pearson_upper(f.sum(axis=1), f.shape[1], level)


def joint_exceedances(failed: np.ndarray, k: int) -> int:
    """Scenarios with more than ``k`` failing blocks."""
    f = _check_failed(failed)
    if isinstance(k, bool) or not (isinstance(k, int | np.integer) and k >= 0):
        raise InputError("--k", None, f"expected an integer >= 0, got {k!r}")
    return int(np.sum(f.sum(axis=0) > k))


def joint_upper_bound(failed: np.ndarray, k: int, level: float = DEFAULT_LEVEL) -> float:
    """One-sided Clopper-Pearson upper bound of ``P(#failed blocks > k)`` over scenarios."""
    x = joint_exceedances(failed, k)
    return float(clopper_pearson_upper(x, _check_failed(failed).shape[1], level))


@dataclass(frozen=True)
class MeasureBound:
    """A risk measure on a failure matrix and its one-sided upper bound.

    Attributes
    ----------
    measure : str
    k : int
    failure : float [1]
        Point estimate of the measure.
    ci_high : float [1]
        One-sided upper bound at ``level``.
    level : float [1]
    n_scenarios : int
    """

    measure: str
    k: int
    failure: float
    ci_high: float
    level: float
    n_scenarios: int

    def meets(self, alpha: float) -> bool:
        """The verdict: exactly ``ci_high <= alpha`` (no tolerance)."""
        return bool(self.ci_high <= float(alpha))


def measure_bound(
    failed: np.ndarray, measure: str = "fleet-mean", k: int = 0, level: float = DEFAULT_LEVEL
) -> MeasureBound:
    """``measure``'s point estimate and one-sided bound on a ``(B, S)`` failure matrix."""
    f = _check_failed(failed)
    n_s = f.shape[1]
    if measure == "fleet-mean":
        point, high = fleet_failure(f), fleet_mean_upper_bound(f, level)
    elif measure == "per-block":
        point = float(f.sum(axis=1).max(initial=0) / n_s)
        high = float(block_upper_bound(f, level).max(initial=0.0))
    elif measure == "joint":
        point, high = joint_exceedances(f, k) / n_s, joint_upper_bound(f, k, level)
    else:
        raise InputError("--risk", None, f"expected one of {RISK_MEASURES}, got {measure!r}")
    return MeasureBound(measure, int(k), float(point), float(high), float(level), n_s)
