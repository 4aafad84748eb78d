"""Metrics and checks of the energy validation (:mod:`wrbus_opt.energy.validation.validate`, paper section
"Evaluation protocol"): the protocol's row splits (training support ``T >= -2 degC``,
day-blocked validation, cold tail ``T <= -12 degC``), error metrics, the paired bootstrap of
RMSE and the label-free monotonicity check of the Sci-ML members.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from wrbus_opt.errors import InputError

TRAIN_MIN_TEMP_C = -2.0
COLD_TAIL_MAX_TEMP_C = -12.0
MAPE_FLOOR_KWH = 0.1
VAL_EVERY_NTH_DAY = 5

#: Monotonicity sweep: every hour is cooled in ``MONO_SWEEP_STEP_K`` steps down to this
#: temperature (the physically relevant range of the cold tail).
MONO_SWEEP_MIN_TEMP_C = -40.0
MONO_SWEEP_STEP_K = 1.0
#: A member "falls" when its mean drops by more than this (float32 round-off) [kWh].
MONO_TOL_KWH = 1e-6


def perturbed_temp_c(temp_c: np.ndarray, setpoint_c: float, eps_k: float) -> np.ndarray:
    """Temperature whose heating degree is ``(T_set - T)_+ + eps``: ``min(T, T_set) - eps``."""
    return np.minimum(np.asarray(temp_c, float), setpoint_c) - eps_k


@dataclass(frozen=True)
class MonotonicityCheck:
    """Does some member's mean fall when an hour is made colder?

    Attributes
    ----------
    falls_1k : numpy.ndarray
        (N,) bool: some member's mean at ``T - 1 K`` is below its mean at ``T``.
    falls_sweep : numpy.ndarray
        (N,) bool: some member's mean falls between two consecutive temperatures of the
        sweep ``T, T - step, T - 2 step, ...`` down to ``min_temp_c``.
    worst_drop_kwh : float [kWh]
        Largest fall of one member over one step of the sweep (0 if none).
    min_temp_c, step_k : float [degC], [K]
        The sweep.
    """

    falls_1k: np.ndarray
    falls_sweep: np.ndarray
    worst_drop_kwh: float
    min_temp_c: float
    step_k: float


def monotonicity_check(
    member_mean: Callable[[np.ndarray], np.ndarray],
    temp_c: np.ndarray,
    min_temp_c: float = MONO_SWEEP_MIN_TEMP_C,
    step_k: float = MONO_SWEEP_STEP_K,
    tol_kwh: float = MONO_TOL_KWH,
) -> MonotonicityCheck:
    """Cool every hour step by step and record where a member's mean falls.

    Parameters
    ----------
    member_mean : callable
        ``member_mean(temp_c (N,)) -> (M, N)`` member means [kWh] with every other covariate
        of the N hours held fixed (the backbone recomputed at the given temperature).
    temp_c : numpy.ndarray (N,) [degC]
        The hours' own temperatures.
    min_temp_c : float [degC]
        Lower end of the sweep (hours already colder start and stay at their own ``T``).
    step_k : float [K]
        Sweep step; the first step is also the 1 K check when ``step_k = 1``.
    tol_kwh : float [kWh]
        Falls smaller than this are round-off.

    Notes
    -----
    The property checked is the one eq. ``loss`` encodes (a larger heating degree must not
    reduce heating energy), here off the training inputs: no labels are used.
    """
    temp = np.asarray(temp_c, float)
    if step_k <= 0:
        raise InputError("monotonicity_check", "step_k", "expected a positive step")
    prev = np.asarray(member_mean(temp), float)
    falls_1k = (np.asarray(member_mean(temp - 1.0), float) < prev - tol_kwh).any(axis=0)
    floor = np.minimum(temp, min_temp_c)
    falls = np.zeros(temp.shape, bool)
    worst = 0.0
    n_steps = int(np.ceil(max(float(temp.max()) - min_temp_c, 0.0) / step_k))
    for k in range(1, n_steps + 1):
        cur = np.asarray(member_mean(np.maximum(temp - k * step_k, floor)), float)
        drop = prev - cur
        falls |= (drop > tol_kwh).any(axis=0)
        worst = max(worst, float(drop.max()))
        prev = cur
    return MonotonicityCheck(np.asarray(falls_1k), falls, worst, float(min_temp_c), float(step_k))


@dataclass(frozen=True)
class Splits:
    """Boolean row masks of the protocol."""

    train: np.ndarray  # T >= -2 degC
    fit: np.ndarray  # train minus the validation days
    val: np.ndarray  # every VAL_EVERY_NTH_DAY-th calendar day inside train
    cold: np.ndarray  # T <= -12 degC
    day: np.ndarray  # calendar day index of each row (for the cluster bootstrap)


def protocol_splits(temp_c: np.ndarray, time_local: np.ndarray) -> Splits:
    """Training support, its day-blocked validation split and the cold tail."""
    temp = np.asarray(temp_c, float)
    days = np.asarray(time_local, dtype="datetime64[D]").astype(np.int64)
    train = temp >= TRAIN_MIN_TEMP_C
    val = train & (days % VAL_EVERY_NTH_DAY == 0)
    return Splits(train, train & ~val, val, temp <= COLD_TAIL_MAX_TEMP_C, days)


def error_metrics(pred: np.ndarray, y: np.ndarray, mape_floor_kwh: float) -> dict[str, float]:
    """RMSE, MAE, bias [kWh] and MAPE [%] (over ``y > mape_floor_kwh``) of one prediction."""
    err = np.asarray(pred, float) - np.asarray(y, float)
    big = y > mape_floor_kwh
    mape = float(np.mean(np.abs(err[big]) / y[big]) * 100.0) if big.any() else float("nan")
    return {
        "rmse_kwh": float(np.sqrt(np.mean(err**2))),
        "mae_kwh": float(np.mean(np.abs(err))),
        "mape_pct": mape,
        "bias_kwh": float(np.mean(err)),
        "n": int(err.size),
        "n_mape": int(big.sum()),
    }


def bootstrap_rmse(
    sq_err: np.ndarray, rng: np.random.Generator, n_boot: int, groups: np.ndarray | None = None
) -> np.ndarray:
    """Bootstrap RMSE replicates of (K, n) squared errors, paired across the K models.

    ``groups`` None: hours resampled i.i.d.; else whole groups (days) resampled.

    Returns
    -------
    numpy.ndarray (K, n_boot)
    """
    sq = np.atleast_2d(np.asarray(sq_err, float))
    n = sq.shape[1]
    if groups is None:
        idx = rng.integers(0, n, size=(n_boot, n))
        return np.sqrt(np.stack([row[idx].mean(axis=1) for row in sq]))
    labels, inv = np.unique(groups, return_inverse=True)
    d = labels.size
    sums = np.zeros((sq.shape[0], d))
    for k in range(sq.shape[0]):
        sums[k] = np.bincount(inv, weights=sq[k], minlength=d)
    counts = np.bincount(inv, minlength=d).astype(float)
    w = rng.multinomial(d, np.full(d, 1.0 / d), size=n_boot).astype(float)
    return np.sqrt((w @ sums.T).T / (w @ counts))
