"""Baselines of the energy validation: physics (uncalibrated, calibrated, fitted) and pure ML.

Paper section "Physics-anchored Sci-ML residual ensemble" (last paragraph) and table
``tab:ep``. Every baseline sees the same training rows (the caller's ``train_mask``, the
``T >= -2 degC`` support) and, for the ML models, the same normalised covariates
(:mod:`wrbus_opt.energy.sciml.features`); seeds are fixed. Pure-ML predictions are clipped at 0
(an energy is never negative; clipping can only reduce their error).
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from sklearn.ensemble import HistGradientBoostingRegressor, RandomForestRegressor
from sklearn.exceptions import ConvergenceWarning
from sklearn.linear_model import LinearRegression
from sklearn.neural_network import MLPRegressor
from threadpoolctl import threadpool_limits

from wrbus_opt.energy.physics.model import calibration_gain
from wrbus_opt.errors import InputError

PHYSICS_MODELS = ("physics_uncalibrated", "physics_calibrated", "physics_fitted")
ML_MODELS = ("ml_linear", "ml_gbm", "ml_rf", "ml_mlp")


def make_ml_regressor(name: str, seed: int) -> Any:
    """The scikit-learn estimator of a pure-ML baseline (fixed seed, settings in the code).

    Parameters
    ----------
    name : str
        One of :data:`ML_MODELS`.
    seed : int
        ``random_state`` of the stochastic estimators.
    """
    if name == "ml_linear":
        return LinearRegression()
    if name == "ml_gbm":
        return HistGradientBoostingRegressor(
            max_iter=300, learning_rate=0.05, early_stopping=False, random_state=seed
        )
    if name == "ml_rf":
        return RandomForestRegressor(
            n_estimators=200, min_samples_leaf=2, n_jobs=1, random_state=seed
        )
    if name == "ml_mlp":
        return MLPRegressor(
            hidden_layer_sizes=(64, 64),
            alpha=1e-4,
            batch_size=500,
            learning_rate_init=3e-3,
            max_iter=200,
            early_stopping=True,
            validation_fraction=0.15,
            n_iter_no_change=15,
            random_state=seed,
        )
    raise InputError("baselines", "name", f"unknown ML baseline {name!r}; expected {ML_MODELS}")


def fit_predict_ml(
    name: str, z: np.ndarray, y_kwh: np.ndarray, train_mask: np.ndarray, seed: int
) -> np.ndarray:
    """Fit one pure-ML baseline on the training rows and predict every row [kWh] (>= 0)."""
    mask = np.asarray(train_mask, bool)
    est = make_ml_regressor(name, seed)
    if name == "ml_mlp":
        # early stopping holds out validation_fraction of the rows; the batch must fit the rest
        est.set_params(batch_size=max(1, min(est.batch_size, int(0.8 * mask.sum()))))
    # one OpenMP/BLAS thread: reproducible, and immune to oversubscription on a shared machine
    with warnings.catch_warnings(), threadpool_limits(limits=1):
        # the iteration budget is a fixed setting of the baseline, not an error
        warnings.simplefilter("ignore", ConvergenceWarning)
        est.fit(np.asarray(z[mask], dtype=float), np.asarray(y_kwh[mask], dtype=float))
        pred = est.predict(np.asarray(z, dtype=float))
    return np.maximum(pred, 0.0)


@dataclass(frozen=True)
class PhysicsFit:
    """Physics baselines over N rows.

    Attributes
    ----------
    predictions : Mapping[str, numpy.ndarray]
        (N,) [kWh] per model name of :data:`PHYSICS_MODELS` that could be built.
    gain : float
        ``gamma*`` of the calibrated model (paper eq. ``calibration``).
    skipped : Mapping[str, str]
        Model name -> reason, for models that could not be built.
    info : Mapping[str, Any]
        Fitted parameters of ``physics_fitted`` (if any).
    """

    predictions: Mapping[str, np.ndarray]
    gain: float
    skipped: Mapping[str, str]
    info: Mapping[str, Any]


#: ``fitter(train_mask) -> (predict_all_rows (N,) [kWh], info dict)``.
PhysicsFitter = Callable[[np.ndarray], tuple[np.ndarray, Mapping[str, Any]]]


def physics_baselines(
    f_kwh: np.ndarray,
    y_kwh: np.ndarray,
    train_mask: np.ndarray,
    fitter: PhysicsFitter | None = None,
) -> PhysicsFit:
    """Uncalibrated (gain 1), calibrated (``gamma*``) and fitted physics predictions.

    Parameters
    ----------
    f_kwh : numpy.ndarray [kWh]
        (N,) backbone ``f_theta``.
    y_kwh : numpy.ndarray [kWh]
        (N,) reference.
    train_mask : numpy.ndarray of bool
        Rows of the training period.
    fitter : callable, optional
        Fits the physics parameters on the training rows (CasADi, :mod:`wrbus_opt.energy.physics.fit`)
        and predicts every row; ``physics_fitted`` is reported as skipped when None.
    """
    mask = np.asarray(train_mask, bool)
    gain = calibration_gain(f_kwh[mask], y_kwh[mask])
    preds = {"physics_uncalibrated": np.asarray(f_kwh, float), "physics_calibrated": gain * f_kwh}
    skipped: dict[str, str] = {}
    info: Mapping[str, Any] = {}
    if fitter is None:
        skipped["physics_fitted"] = "no physics fitter supplied"
    else:
        pred, info = fitter(mask)
        preds["physics_fitted"] = np.asarray(pred, dtype=float)
    return PhysicsFit(preds, float(gain), skipped, dict(info))
