"""Normalised hourly covariates z for the Sci-ML residual and the pure-ML baselines.

One feature matrix feeds every learned model of the energy validation (paper section
"Physics-anchored Sci-ML residual ensemble", covariates ``z_i``). The heating degree
``delta = (T_set - T)_+`` is the *only* temperature-derived column, so the monotonicity penalty
(paper eq. ``loss``) perturbs temperature coherently by shifting that one column, and the Sci-ML
members, monotone by construction in that one column (:mod:`wrbus_opt.energy.sciml.ensemble`), are
monotone in temperature with every other covariate held fixed. Relative
humidity and wind speed are optional (omitted when not supplied); hour of day and day of year
enter as sine/cosine pairs (the day-of-year pair is a solar proxy).

The scaling (mean, scale per column) is fitted on the training rows only and stored with the
model, so a cached model normalises new weather exactly as in training.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from wrbus_opt.errors import InputError

DELTA = "heating_degree_k"
RH = "rh_pct"
WIND = "wind_ms"
HOUR_SIN, HOUR_COS = "hour_sin", "hour_cos"
DOY_SIN, DOY_COS = "doy_sin", "doy_cos"

_HOURS_PER_DAY = 24.0
_DAYS_PER_YEAR = 365.25


@dataclass(frozen=True)
class FeatureScaling:
    """Column names, affine normalisation and the setpoint that defines ``delta``.

    Attributes
    ----------
    names : tuple[str, ...]
        Column names, in matrix order.
    mean, scale : numpy.ndarray
        (F,) float64; ``z = (x - mean) / scale`` (scale > 0).
    setpoint_c : float [degC]
        ``T_set`` of ``delta = (T_set - T)_+``.
    """

    names: tuple[str, ...]
    mean: np.ndarray
    scale: np.ndarray
    setpoint_c: float

    @property
    def delta_index(self) -> int:
        """Column of the heating degree ``delta``."""
        return self.names.index(DELTA)

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable form (see :func:`scaling_from_dict`)."""
        return {
            "names": list(self.names),
            "mean": [float(v) for v in self.mean],
            "scale": [float(v) for v in self.scale],
            "setpoint_c": float(self.setpoint_c),
        }


def scaling_from_dict(data: Mapping[str, Any]) -> FeatureScaling:
    """Inverse of :meth:`FeatureScaling.to_dict`."""
    try:
        names = tuple(str(n) for n in data["names"])
        mean = np.asarray(data["mean"], dtype=float)
        scale = np.asarray(data["scale"], dtype=float)
        setpoint_c = float(data["setpoint_c"])
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError("feature scaling", None, f"malformed scaling record: {exc}") from exc
    if DELTA not in names or mean.shape != (len(names),) or scale.shape != (len(names),):
        raise InputError("feature scaling", "names", f"inconsistent scaling record {names}")
    if not np.all(scale > 0):
        raise InputError("feature scaling", "scale", "every scale must be > 0")
    return FeatureScaling(names, mean, scale, setpoint_c)


@dataclass(frozen=True)
class FeatureSet:
    """Normalised covariates of N hours.

    Attributes
    ----------
    z : numpy.ndarray
        (N, F) float32 normalised features.
    names : tuple[str, ...]
        Column names of ``z``.
    delta_index : int
        Column of the heating degree ``delta = (T_set - T)_+``.
    delta_k : numpy.ndarray [K]
        (N,) float64 un-normalised heating degree.
    scaling : FeatureScaling
        The normalisation used (fitted on the training rows).
    """

    z: np.ndarray
    names: tuple[str, ...]
    delta_index: int
    delta_k: np.ndarray
    scaling: FeatureScaling

    @property
    def delta_scale(self) -> float:
        """Normalised units per kelvin of heating degree: ``dz_delta / d delta`` [1/K]."""
        return 1.0 / float(self.scaling.scale[self.delta_index])


def _as_float(values: Any, name: str, n: int | None) -> np.ndarray:
    arr = np.asarray(values, dtype=float).reshape(-1)
    if n is not None and arr.shape[0] != n:
        raise InputError(name, None, f"expected {n} values, got {arr.shape[0]}")
    bad = ~np.isfinite(arr)
    if bad.any():
        raise InputError(
            name, f"row {int(np.flatnonzero(bad)[0])}", "expected a finite number, got NaN/inf"
        )
    return arr


def _calendar(time_local: Any, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Fractional hour of day [h] and day of year (0-based) of local wall-clock times."""
    t = np.asarray(time_local)
    if t.dtype.kind != "M":
        try:
            t = np.asarray(t, dtype="datetime64[s]")
        except (TypeError, ValueError) as exc:
            raise InputError("time_local", None, f"expected datetimes: {exc}") from exc
    t = t.reshape(-1).astype("datetime64[s]")
    if t.shape[0] != n:
        raise InputError("time_local", None, f"expected {n} times, got {t.shape[0]}")
    if np.isnat(t).any():
        raise InputError("time_local", f"row {int(np.flatnonzero(np.isnat(t))[0])}", "NaT")
    day = t.astype("datetime64[D]")
    hour = (t - day).astype("timedelta64[s]").astype(float) / 3600.0
    year_start = day.astype("datetime64[Y]").astype("datetime64[D]")
    doy = (day - year_start).astype(float)
    return hour, doy


def raw_features(
    temp_c: Any,
    rh_pct: Any | None,
    wind_ms: Any | None,
    time_local: Any,
    setpoint_c: float,
) -> tuple[np.ndarray, tuple[str, ...]]:
    """Un-normalised feature matrix (N, F) float64 and its column names.

    Parameters
    ----------
    temp_c : array_like [degC]
        Outdoor dry-bulb temperature.
    rh_pct : array_like [%] or None
        Relative humidity; omitted from the features when None.
    wind_ms : array_like [m/s] or None
        Wind speed; omitted from the features when None.
    time_local : array_like of datetime64
        Local wall-clock time of each hour (hour of day and day of year).
    setpoint_c : float [degC]
        Cabin setpoint ``T_set``.

    Notes
    -----
    ``delta = (T_set - T)_+`` (paper eq. ``loss``) is the only temperature-derived column.
    """
    temp = _as_float(temp_c, "temp_c", None)
    n = temp.shape[0]
    cols: list[np.ndarray] = [np.maximum(setpoint_c - temp, 0.0)]
    names: list[str] = [DELTA]
    if rh_pct is not None:
        cols.append(_as_float(rh_pct, "rh_pct", n))
        names.append(RH)
    if wind_ms is not None:
        cols.append(_as_float(wind_ms, "wind_ms", n))
        names.append(WIND)
    hour, doy = _calendar(time_local, n)
    ang_h = 2.0 * np.pi * hour / _HOURS_PER_DAY
    ang_d = 2.0 * np.pi * doy / _DAYS_PER_YEAR
    cols += [np.sin(ang_h), np.cos(ang_h), np.sin(ang_d), np.cos(ang_d)]
    names += [HOUR_SIN, HOUR_COS, DOY_SIN, DOY_COS]
    return np.column_stack(cols), tuple(names)


def fit_scaling(
    raw: np.ndarray, names: Sequence[str], train_mask: np.ndarray, setpoint_c: float
) -> FeatureScaling:
    """Column mean and standard deviation over the training rows (scale 1 for constants)."""
    mask = np.asarray(train_mask, dtype=bool)
    if mask.shape != (raw.shape[0],) or not mask.any():
        raise InputError("train_mask", None, "expected a boolean mask with >= 1 training row")
    mean = raw[mask].mean(axis=0)
    sd = raw[mask].std(axis=0)
    scale = np.where(sd > 1e-12, sd, 1.0)
    return FeatureScaling(tuple(names), mean, scale, float(setpoint_c))


def hourly_features(
    temp_c: Any,
    rh_pct: Any | None,
    wind_ms: Any | None,
    time_local: Any,
    *,
    setpoint_c: float = 19.0,
    train_mask: np.ndarray | None = None,
    scaling: FeatureScaling | None = None,
) -> FeatureSet:
    """Normalised covariates of hourly weather.

    Parameters
    ----------
    temp_c, rh_pct, wind_ms, time_local :
        See :func:`raw_features`; ``rh_pct``/``wind_ms`` may be None (column omitted).
    setpoint_c : float [degC]
        ``T_set``; ignored when ``scaling`` is given (the stored setpoint is used).
    train_mask : numpy.ndarray of bool, optional
        Rows the scaling is fitted on (default: all rows). Ignored when ``scaling`` is given.
    scaling : FeatureScaling, optional
        A stored scaling to apply (e.g. of a trained model); the supplied columns must match.

    Returns
    -------
    FeatureSet
    """
    if scaling is not None:
        setpoint_c = scaling.setpoint_c
    raw, names = raw_features(temp_c, rh_pct, wind_ms, time_local, setpoint_c)
    if scaling is None:
        mask = np.ones(raw.shape[0], bool) if train_mask is None else train_mask
        scaling = fit_scaling(raw, names, mask, setpoint_c)
    elif tuple(scaling.names) != names:
        raise InputError(
            "features",
            None,
            f"weather columns {names} do not match the trained model's {scaling.names}",
        )
    z = ((raw - scaling.mean) / scaling.scale).astype(np.float32)
    return FeatureSet(z, names, names.index(DELTA), raw[:, names.index(DELTA)], scaling)
