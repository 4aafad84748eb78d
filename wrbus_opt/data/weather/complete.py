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

FILLED_VARIABLES: tuple[str, ...] = ("rh_pct", "wind_ms")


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
