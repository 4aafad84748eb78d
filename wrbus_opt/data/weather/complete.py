"""Hourly model inputs: the instance's weather with RH and wind completed from a template EPW.

The merged weather record keeps missing variables missing (the weatherstats 2018-21 Toronto
record has temperature only). The energy models need relative humidity and wind for every hour,
so -- as the EnergyPlus reference does for the EPW it writes -- hours lacking them take the
template (typical-year CWEC) value of the same hour of the year in local standard time, and are
flagged ``<var>_from_template``. Temperature is never taken from the template: an hour without a
measured (or short-gap interpolated) temperature stays NaN and cannot be used as a scenario day.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from wrbus_opt.data.weather import read_weather, standard_offset
from wrbus_opt.data.weather.epw_format import to_local_standard

FILLED_VARIABLES: tuple[str, ...] = ("rh_pct", "wind_ms")
FALLBACK = {"temp_c": 0.0, "rh_pct": 70.0, "wind_ms": 4.0}
"""Values of a variable the record never observed (the climatology has nothing to average)."""


def _hour_of_year_key(time_utc: pd.Series, offset_h: float) -> np.ndarray:
    """(month, day, hour) of local standard time as one int; Feb 29 folds onto Feb 28."""
    lst = pd.DatetimeIndex(time_utc).tz_convert("UTC").tz_localize(None) + pd.Timedelta(
        hours=offset_h
    )
    day = np.where((lst.month == 2) & (lst.day == 29), 28, lst.day)
    return np.asarray(lst.month * 10000 + day * 100 + lst.hour)


def model_weather(weather: pd.DataFrame, template_epw: str | Path, tz: str) -> pd.DataFrame:
    """``weather`` with NaN RH/wind filled from ``template_epw`` by hour of year.

    Parameters
    ----------
    weather : pandas.DataFrame
        Instance weather (``time_utc``, ``time_local``, ``temp_c`` [degC], ``rh_pct`` [%],
        ``wind_ms`` [m/s]).
    template_epw : path
        Typical-year EPW (``.epw`` or ``.epw.gz``) of the same place.
    tz : str
        Time zone of the instance (its standard offset defines local standard time).

    Returns
    -------
    pandas.DataFrame
        A copy with ``rh_pct`` and ``wind_ms`` complete and boolean columns
        ``rh_pct_from_template`` and ``wind_ms_from_template``.
    """
    template = read_weather(template_epw, fmt="epw", tz=tz).frame
    offset_h = standard_offset(tz).total_seconds() / 3600.0
    tkey = _hour_of_year_key(template["time_utc"], offset_h)
    out = weather.copy()
    wkey = _hour_of_year_key(out["time_utc"], offset_h)
    for var in FILLED_VARIABLES:
        lookup = pd.Series(template[var].to_numpy(float), index=tkey)
        lookup = lookup[~lookup.index.duplicated()]
        missing = out[var].isna().to_numpy()
        filled = lookup.reindex(wkey[missing]).to_numpy(float)
        values = out[var].to_numpy(float).copy()
        values[missing] = filled
        out[var] = values
        out[f"{var}_from_template"] = missing
    return out


def _keys(lst: pd.DatetimeIndex) -> tuple[np.ndarray, np.ndarray]:
    """(month*10000 + day*100 + hour, month*100 + hour) of naive LST; Feb 29 folds onto Feb 28."""
    day = np.where((lst.month == 2) & (lst.day == 29), 28, lst.day)
    return (np.asarray(lst.month * 10000 + day * 100 + lst.hour),
            np.asarray(lst.month * 100 + lst.hour))  # fmt: skip


def climatology(weather: pd.DataFrame, var: str, instants_lst: pd.DatetimeIndex,
                utc_offset_h: float) -> np.ndarray:  # fmt: skip
    """The record's climatological ``var`` at each naive-LST instant: the mean of the same
    month-day-hour over every year, else of the same month-hour, else of the record, else
    :data:`FALLBACK`."""
    lst = to_local_standard(pd.DatetimeIndex(weather["time_utc"]), utc_offset_h)
    values = pd.to_numeric(weather[var], errors="coerce").to_numpy(float)
    ok = np.isfinite(values)
    fine, coarse = _keys(lst)
    want_fine, want_coarse = _keys(pd.DatetimeIndex(instants_lst))
    if not ok.any():
        return np.full(len(instants_lst), FALLBACK[var])
    by_fine = pd.Series(values[ok]).groupby(fine[ok]).mean()
    by_coarse = pd.Series(values[ok]).groupby(coarse[ok]).mean()
    out = by_fine.reindex(want_fine).to_numpy(float).copy()
    gap = ~np.isfinite(out)
    out[gap] = by_coarse.reindex(want_coarse[gap]).to_numpy(float)
    return np.where(np.isfinite(out), out, float(values[ok].mean()))


def fill_from_climatology(weather: pd.DataFrame, tz: str) -> pd.DataFrame:
    """``weather`` with NaN RH/wind taken from the record's own climatology (flagged
    ``<var>_from_climatology``); temperature is never filled."""
    offset_h = standard_offset(tz).total_seconds() / 3600.0
    out = weather.copy()
    lst = to_local_standard(pd.DatetimeIndex(out["time_utc"]), offset_h)
    for var in FILLED_VARIABLES:
        values = pd.to_numeric(out[var], errors="coerce").to_numpy(float).copy()
        missing = ~np.isfinite(values)
        if missing.any():
            values[missing] = climatology(weather, var, lst[missing], offset_h)
        out[var] = values
        out[f"{var}_from_climatology"] = missing
    return out
