"""The reference side of the energy validation (:mod:`wrbus_opt.energy.validation.validate`): the lumped
backbone of the stationary EnergyPlus reference cabin (:class:`ReferenceBackbone`), its CasADi
fit (:func:`casadi_fitter`), the checked arrays of a reference table
(:func:`reference_arrays`) and the RH/wind of each reference hour (:func:`weather_for_reference`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from wrbus_opt.energy.validation.baselines import PhysicsFitter
from wrbus_opt.errors import InputError

#: ``backbone(temp_c (N,), time_local (N,) datetime64) -> f (N,) [kWh]``.
Backbone = Callable[[np.ndarray, np.ndarray], np.ndarray]


@dataclass(frozen=True)
class ReferenceBackbone:
    """The lumped backbone ``f_theta`` of the stationary reference cabin
    (:func:`wrbus_opt.energy.physics.model.physics_cabin_hourly_kwh`), callable as
    ``backbone(temp_c, time_local) -> kWh``.

    Attributes
    ----------
    params : Parameters
    service_hours : (start, end) or None [h, local]
        None: every hour in service (the model's defaults: ``params.occupants`` aboard and
        ``reference_stops_per_hour`` door cycles). Otherwise hours ``start <= hour < end`` are
        in service and the others are lay-up hours (no occupants, no door cycles), as in the
        EnergyPlus schedule.
    """

    params: Any
    service_hours: tuple[int, int] | None = None

    def schedule(self, time_local: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Door cycles per hour [1/h] and occupants [-] of each hour."""
        t = np.asarray(time_local, dtype="datetime64[h]")
        if self.service_hours is None:
            on = np.ones(t.shape, bool)
        else:
            hour = (t - t.astype("datetime64[D]")).astype(int)
            on = (hour >= self.service_hours[0]) & (hour < self.service_hours[1])
        stops = np.where(on, float(self.params.reference_stops_per_hour), 0.0)
        return stops, np.where(on, float(self.params.occupants), 0.0)

    def __call__(
        self, temp_c: np.ndarray, time_local: np.ndarray, params: Any = None
    ) -> np.ndarray:
        from wrbus_opt.energy.physics.model import physics_cabin_hourly_kwh

        stops, occ = self.schedule(time_local)
        return physics_cabin_hourly_kwh(
            temp_c, params or self.params, stops_per_hour=stops, occupants=occ
        )


def casadi_fitter(
    backbone: ReferenceBackbone, temp_c: np.ndarray, time_local: np.ndarray, y_kwh: np.ndarray
) -> PhysicsFitter:
    """``physics_fitted``: CasADi least-squares fit of ``UA`` and base ACH
    (:func:`wrbus_opt.energy.physics.fit.fit_cabin`) on the training rows, then the backbone with the
    fitted parameters on every row."""
    from wrbus_opt.energy.physics.fit import fit_cabin

    def fitter(train_mask: np.ndarray) -> tuple[np.ndarray, dict[str, Any]]:
        stops, occ = backbone.schedule(time_local)
        m = np.asarray(train_mask, bool)
        fitted = fit_cabin(temp_c[m], y_kwh[m], backbone.params, stops[m], occ[m])
        if not fitted.success:
            raise InputError("physics_fitted", "IPOPT", f"cabin fit failed: {fitted.status}")
        pred = backbone(temp_c, time_local, fitted.apply(backbone.params))
        info = {
            "values": dict(fitted.values),
            "objective_kwh2": fitted.objective,
            "status": fitted.status,
            "iterations": fitted.iterations,
        }
        return pred, info

    return fitter


def reference_column(frame: pd.DataFrame, name: str, source: str) -> np.ndarray:
    if name not in frame.columns:
        raise InputError(source, f"column '{name}'", "missing")
    values = pd.to_numeric(frame[name], errors="coerce").to_numpy(dtype=float)
    bad = ~np.isfinite(values)
    if bad.any():
        raise InputError(
            source, f"row {int(np.flatnonzero(bad)[0])}, column '{name}'", "not finite"
        )
    return values


def reference_arrays(
    reference: pd.DataFrame, weather: pd.DataFrame | None
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None]:
    src = "EnergyPlus reference"
    if "time_local_standard" not in reference.columns:
        raise InputError(src, "column 'time_local_standard'", "missing")
    time_local = pd.to_datetime(reference["time_local_standard"]).to_numpy(dtype="datetime64[s]")
    temp = reference_column(reference, "outdoor_temp_c", src)
    y = reference_column(reference, "heating_kwh", src)
    if (y < 0).any():
        raise InputError(src, f"row {int(np.flatnonzero(y < 0)[0])}", "heating_kwh < 0")
    rh = wind = None
    if {"rh_pct", "wind_ms"} <= set(reference.columns):
        rh, wind = (
            reference_column(reference, "rh_pct", src),
            reference_column(reference, "wind_ms", src),
        )
    elif weather is not None:
        w = weather.assign(time_local_standard=pd.to_datetime(weather["time_local_standard"]))
        keys = pd.DataFrame({"time_local_standard": pd.to_datetime(time_local)})
        merged = keys.merge(w, on="time_local_standard", how="left", validate="one_to_one")
        rh = reference_column(merged, "rh_pct", "weather (joined on time_local_standard)")
        wind = reference_column(merged, "wind_ms", "weather (joined on time_local_standard)")
    return time_local, temp, y, rh, wind


def weather_for_reference(
    weather: pd.DataFrame, time_local_standard: Any, utc_offset_h: float
) -> pd.DataFrame:
    """RH and wind of each reference hour from an hourly UTC record.

    Parameters
    ----------
    weather : pandas.DataFrame
        ``time_utc`` (tz-aware UTC), ``rh_pct`` [%], ``wind_ms`` [m/s] (instance weather).
    time_local_standard : array_like of datetime
        Hour starts of the reference in local standard time.
    utc_offset_h : float [h]
        Offset of local standard time from UTC (-5 for Toronto).

    Returns
    -------
    pandas.DataFrame
        ``time_local_standard``, ``rh_pct``, ``wind_ms``: the mean of the observations at the
        hour's start and end (EnergyPlus interpolates linearly between the instantaneous EPW
        values, so this is the hour's mean).

    Raises
    ------
    InputError
        If an hour has no observation at either end (the EPW filled such hours from its
        template; this record cannot reproduce them).
    """
    w = weather.loc[:, ["time_utc", "rh_pct", "wind_ms"]].copy()
    w["t"] = pd.to_datetime(w["time_utc"], utc=True).dt.tz_localize(None) + pd.Timedelta(
        hours=utc_offset_h
    )
    w = w.drop_duplicates("t").set_index("t")[["rh_pct", "wind_ms"]]
    start = pd.DatetimeIndex(pd.to_datetime(time_local_standard))
    a = w.reindex(start).to_numpy(float)
    b = w.reindex(start + pd.Timedelta(hours=1)).to_numpy(float)
    both = np.where(np.isfinite(a) & np.isfinite(b), 0.5 * (a + b), np.where(np.isfinite(a), a, b))
    bad = ~np.isfinite(both).all(axis=1)
    if bad.any():
        raise InputError(
            "weather",
            f"{int(bad.sum())} reference hours, first {start[int(np.flatnonzero(bad)[0])]}",
            "no RH/wind observation at the hour's start or end",
        )
    return pd.DataFrame({"time_local_standard": start, "rh_pct": both[:, 0], "wind_ms": both[:, 1]})
