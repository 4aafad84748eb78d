"""Daily minima and cold-wave windows (paper, "Open data and simulation reference").

A cold-wave day has a daily minimum temperature strictly below the given percentile
(10th in the paper) of all daily minima; a cold-wave window is a run of consecutive
calendar days that are all cold-wave days.
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import date, timedelta

import numpy as np
import pandas as pd

from wrbus_opt.errors import InputError


@dataclass(frozen=True, eq=False)
class DailyMinima:
    """Daily minimum temperature over local civil days, with the days left out.

    Attributes
    ----------
    daily_min_c : pandas.Series
        Index ``date_local`` (``datetime.date``, sorted), value: minimum ``temp_c`` [degC]
        over the valid hours of that local day.
    valid_hours : pandas.Series
        Index ``date_local`` for every day seen, value: number of hours with a valid
        ``temp_c``.
    excluded_days : tuple of datetime.date
        Days with fewer than ``min_hours`` valid hours (not in ``daily_min_c``).
    min_hours : int
        Threshold used.
    """

    daily_min_c: pd.Series
    valid_hours: pd.Series
    excluded_days: tuple[date, ...]
    min_hours: int


@dataclass(frozen=True)
class ColdWaveWindow:
    """A run of consecutive cold-wave days.

    Attributes
    ----------
    start, end : datetime.date
        First and last day (inclusive).
    days : int
        ``(end - start).days + 1``.
    min_c : float
        Lowest daily minimum in the window [degC].
    coldest_date : datetime.date
        Day of ``min_c`` (the earliest on ties).
    """

    start: date
    end: date
    days: int
    min_c: float
    coldest_date: date


@dataclass(frozen=True)
class ColdWaveResult:
    """Cold-wave detection result.

    Attributes
    ----------
    threshold_c : float
        The ``percentile``-th percentile of all daily minima [degC] (NumPy linear
        interpolation); cold-wave days are strictly below it.
    windows : tuple of ColdWaveWindow
        In date order.
    coldest_day : datetime.date
        Day with the lowest daily minimum of the whole record (earliest on ties).
    coldest_day_min_c : float
        Its daily minimum [degC].
    percentile : float
        Percentile used [%].
    n_days : int
        Number of daily minima considered.
    """

    threshold_c: float
    windows: tuple[ColdWaveWindow, ...]
    coldest_day: date
    coldest_day_min_c: float
    percentile: float = 10.0
    n_days: int = 0

    @property
    def cold_days(self) -> tuple[date, ...]:
        """Every day inside a window, in date order."""
        return tuple(w.start + timedelta(days=k) for w in self.windows for k in range(w.days))


def daily_minima_report(frame: pd.DataFrame, min_hours: int = 20) -> DailyMinima:
    """Daily minimum ``temp_c`` per local civil day, keeping track of incomplete days.

    Parameters
    ----------
    frame : pandas.DataFrame
        Hourly rows with ``time_local`` (naive wall-clock time) and ``temp_c`` [degC],
        e.g. :attr:`wrbus_opt.data.weather.WeatherSeries.frame`. Interpolated hours
        count as valid.
    min_hours : int
        Days with fewer valid hours are excluded.

    Returns
    -------
    DailyMinima
    """
    for col in ("time_local", "temp_c"):
        if col not in frame.columns:
            raise InputError("frame", f"column {col!r}", "missing; expected hourly weather")
    if not 1 <= min_hours <= 25:
        raise InputError("min_hours", None, f"expected 1..25, got {min_hours}")
    local = pd.to_datetime(frame["time_local"])
    if isinstance(local.dtype, pd.DatetimeTZDtype):
        raise InputError("frame", "column 'time_local'", "expected naive wall-clock times")
    days = local.dt.date
    temp = frame["temp_c"].astype("float64")
    grouped = temp.groupby(days.to_numpy(), sort=True)
    valid = grouped.count().astype("int64")
    minima = grouped.min()
    keep = valid >= min_hours
    daily = minima[keep].astype("float64")
    daily.index = pd.Index(list(daily.index), name="date_local", dtype="object")
    daily.name = "daily_min_c"
    valid.index = pd.Index(list(valid.index), name="date_local", dtype="object")
    valid.name = "valid_hours"
    excluded = tuple(d for d, ok in zip(valid.index, keep, strict=True) if not ok)
    return DailyMinima(daily, valid, excluded, min_hours)


def daily_minima(frame: pd.DataFrame, min_hours: int = 20) -> pd.Series:
    """Daily minimum ``temp_c`` [degC] over each local civil day.

    Parameters
    ----------
    frame : pandas.DataFrame
        Hourly rows with ``time_local`` (naive wall clock) and ``temp_c`` [degC].
    min_hours : int
        Days with fewer valid hours are left out.

    Returns
    -------
    pandas.Series
        Index ``date_local`` (``datetime.date``), values [degC]. ``attrs`` holds
        ``"excluded_days"`` (tuple of dates left out) and ``"n_excluded"`` so the caller
        can report them; :func:`daily_minima_report` returns the same as a dataclass.
    """
    report = daily_minima_report(frame, min_hours)
    out = report.daily_min_c.copy()
    out.attrs["excluded_days"] = report.excluded_days
    out.attrs["n_excluded"] = len(report.excluded_days)
    out.attrs["min_hours"] = min_hours
    return out


def _as_dates(index: pd.Index) -> list[date]:
    return [pd.Timestamp(d).date() if not isinstance(d, date) else d for d in index]


def detect_cold_waves(daily_min: pd.Series, percentile: float = 10.0) -> ColdWaveResult:
    """Cold-wave windows: runs of consecutive days with minimum below the percentile.

    Parameters
    ----------
    daily_min : pandas.Series
        Daily minimum temperature [degC] indexed by date (e.g. :func:`daily_minima`).
    percentile : float
        Percentile of all daily minima [%] defining the threshold (paper: 10).

    Returns
    -------
    ColdWaveResult

    Notes
    -----
    Threshold :math:`T^* = P_{p}(\\{T_{\\min,d}\\})` with NumPy's linear percentile; day
    :math:`d` is a cold-wave day iff :math:`T_{\\min,d} < T^*` (strict). A day missing from
    ``daily_min`` (e.g. excluded for too few hours) breaks a run.
    """
    if len(daily_min) == 0:
        raise InputError("daily_min", None, "no daily minima; cannot detect cold waves")
    if not 0.0 < percentile < 100.0:
        raise InputError("percentile", None, f"expected 0 < percentile < 100, got {percentile}")
    values = daily_min.to_numpy(dtype="float64")
    if np.isnan(values).any():
        raise InputError("daily_min", None, "contains NaN; drop incomplete days first")
    dates = _as_dates(daily_min.index)
    order = sorted(range(len(dates)), key=lambda i: dates[i])
    dates = [dates[i] for i in order]
    values = values[order]
    if len(set(dates)) != len(dates):
        raise InputError("daily_min", None, "repeated dates in the index")
    threshold = float(np.percentile(values, percentile))
    windows: list[ColdWaveWindow] = []
    run: list[int] = []
    for i, (d, v) in enumerate(zip(dates, values, strict=True)):
        if v < threshold:
            if run and (d - dates[run[-1]]).days != 1:
                windows.append(_window(run, dates, values))
                run = []
            run.append(i)
        elif run:
            windows.append(_window(run, dates, values))
            run = []
    if run:
        windows.append(_window(run, dates, values))
    i_cold = int(np.argmin(values))  # first minimum = earliest date on ties
    return ColdWaveResult(
        threshold_c=threshold,
        windows=tuple(windows),
        coldest_day=dates[i_cold],
        coldest_day_min_c=float(values[i_cold]),
        percentile=float(percentile),
        n_days=len(dates),
    )


def _window(run: list[int], dates: list[date], values: np.ndarray) -> ColdWaveWindow:
    sub = values[run]
    k = int(np.argmin(sub))
    start, end = dates[run[0]], dates[run[-1]]
    return ColdWaveWindow(start, end, (end - start).days + 1, float(sub[k]), dates[run[k]])


def coldest_cold_wave_days(result: ColdWaveResult, daily_min: pd.Series, n: int = 8) -> list[date]:
    """The ``n`` coldest days inside cold-wave windows.

    Parameters
    ----------
    result : ColdWaveResult
        From :func:`detect_cold_waves` on ``daily_min``.
    daily_min : pandas.Series
        Daily minima [degC] indexed by date.
    n : int
        How many days (fewer if the windows hold fewer days).

    Returns
    -------
    list of datetime.date
        Sorted by daily minimum (coldest first), ties by date.
    """
    if n < 0:
        raise InputError("n", None, f"expected n >= 0, got {n}")
    lookup = dict(zip(_as_dates(daily_min.index), daily_min.to_numpy(dtype="float64"), strict=True))
    days = result.cold_days
    missing = [d for d in days if d not in lookup]
    if missing:
        raise InputError("daily_min", None, f"cold-wave day {missing[0]} not in daily minima")
    return sorted(days, key=lambda d: (lookup[d], d))[:n]


__all__ = [
    "ColdWaveResult",
    "ColdWaveWindow",
    "DailyMinima",
    "coldest_cold_wave_days",
    "daily_minima",
    "daily_minima_report",
    "detect_cold_waves",
]
