"""Tests for wrbus_opt.data.coldwaves on hand-made series (expected values by hand)."""

from __future__ import annotations

from datetime import date, timedelta

import numpy as np
import pandas as pd
import pytest

from wrbus_opt.data.coldwaves import (
    coldest_cold_wave_days,
    daily_minima,
    daily_minima_report,
    detect_cold_waves,
)
from wrbus_opt.errors import InputError

D0 = date(2020, 1, 1)


def series(values: list[float], start: date = D0) -> pd.Series:
    idx = pd.Index([start + timedelta(days=k) for k in range(len(values))], name="date_local")
    return pd.Series(values, index=idx, dtype="float64")


def test_windows_by_hand() -> None:
    # 30 days, day k = k degC except four cold ones. Sorted: -10, -9, -8, -7, 0, 1, ...
    # P10 (linear) is at rank 0.1 * 29 = 2.9, between -8 (rank 2) and -7 (rank 3):
    # -8 + 0.9 * 1 = -7.1. Cold days (strictly below): -10, -9, -8.
    vals = [float(k) for k in range(30)]
    vals[3], vals[4] = -9.0, -8.0  # days 3-4 consecutive: one 2-day window
    vals[10] = -7.0  # above the threshold: not cold
    vals[15] = -10.0  # isolated: a 1-day window, coldest of the record
    s = series(vals)
    res = detect_cold_waves(s, percentile=10.0)
    assert res.threshold_c == pytest.approx(-7.1)
    assert [(w.start, w.end, w.days) for w in res.windows] == [
        (D0 + timedelta(3), D0 + timedelta(4), 2),
        (D0 + timedelta(15), D0 + timedelta(15), 1),
    ]
    assert res.windows[0].min_c == -9.0 and res.windows[0].coldest_date == D0 + timedelta(3)
    assert res.coldest_day == D0 + timedelta(15) and res.coldest_day_min_c == -10.0
    assert res.n_days == 30
    assert res.cold_days == (D0 + timedelta(3), D0 + timedelta(4), D0 + timedelta(15))


def test_strict_threshold_equal_values_are_not_cold() -> None:
    # 10 days all -3 except one 0: P10 = -3, nothing strictly below -> no windows
    s = series([-3.0] * 9 + [0.0])
    res = detect_cold_waves(s)
    assert res.threshold_c == -3.0 and res.windows == ()
    assert res.coldest_day == D0  # earliest of the ties


def test_missing_day_breaks_window_and_unsorted_input() -> None:
    # cold on Jan 1, Jan 2, Jan 4 (Jan 3 absent) -> two windows; give them unsorted
    idx = [date(2020, 1, 4), date(2020, 1, 1), date(2020, 1, 2)] + [
        date(2020, 2, k) for k in range(1, 28)
    ]
    vals = [-10.0, -12.0, -11.0] + [1.0] * 27
    s = pd.Series(vals, index=pd.Index(idx))
    res = detect_cold_waves(s)
    # 30 values: P10 rank 2.9 between -10 (3rd) and 1 (4th): -10 + 0.9 * 11 = -0.1
    assert res.threshold_c == pytest.approx(-0.1)
    assert [(w.start, w.days) for w in res.windows] == [
        (date(2020, 1, 1), 2),
        (date(2020, 1, 4), 1),
    ]
    assert res.windows[0].coldest_date == date(2020, 1, 1)


def test_coldest_cold_wave_days_ties_by_date() -> None:
    # 40 days; sorted -6, -6, -5, -5, 10, ...: P10 rank 3.9 -> -5 + 0.9 * 15 = 8.5,
    # so all four sub-zero days are cold: windows days 2-4 and day 20
    vals = [10.0] * 40
    vals[2], vals[3], vals[4] = -5.0, -6.0, -5.0  # window 1
    vals[20] = -6.0  # window 2, ties with day 3
    s = series(vals)
    res = detect_cold_waves(s)
    assert res.threshold_c == pytest.approx(8.5)
    assert [w.days for w in res.windows] == [3, 1]
    got = coldest_cold_wave_days(res, s, n=3)
    assert got == [D0 + timedelta(3), D0 + timedelta(20), D0 + timedelta(2)]
    assert coldest_cold_wave_days(res, s, n=8) == [
        D0 + timedelta(3),
        D0 + timedelta(20),
        D0 + timedelta(2),
        D0 + timedelta(4),
    ]


def test_detect_rejects_empty_and_nan() -> None:
    with pytest.raises(InputError):
        detect_cold_waves(pd.Series([], dtype="float64"))
    with pytest.raises(InputError, match="NaN"):
        detect_cold_waves(series([1.0, np.nan]))


def hourly_frame(start: str, temps: list[float]) -> pd.DataFrame:
    t = pd.date_range(start, periods=len(temps), freq="h", tz="UTC")
    return pd.DataFrame(
        {"time_local": t.tz_convert("America/Toronto").tz_localize(None), "temp_c": temps}
    )


def test_daily_minima_local_day_and_min_hours() -> None:
    # 2020-01-01 00:00 EST = 05:00 UTC; 24 h of day 1 then 10 h of day 2
    temps = [float(h) for h in range(24)] + [-1.0] * 10
    temps[7] = -4.0  # 07:00 local on day 1
    frame = hourly_frame("2020-01-01 05:00", temps)
    frame.loc[3, "temp_c"] = np.nan  # 23 valid hours on day 1
    rep = daily_minima_report(frame, min_hours=20)
    assert rep.daily_min_c.to_dict() == {date(2020, 1, 1): -4.0}
    assert rep.excluded_days == (date(2020, 1, 2),)
    assert rep.valid_hours.to_dict() == {date(2020, 1, 1): 23, date(2020, 1, 2): 10}
    s = daily_minima(frame, min_hours=20)
    assert s.attrs["n_excluded"] == 1 and list(s.index) == [date(2020, 1, 1)]
    # with min_hours=10 the short day is kept
    assert daily_minima(frame, min_hours=10).to_dict()[date(2020, 1, 2)] == -1.0


def test_daily_minima_uses_wall_clock_not_utc() -> None:
    # 03:00 UTC on Jan 2 is 22:00 EST on Jan 1: its -30 belongs to Jan 1
    temps = [0.0] * 48
    temps[22] = -30.0  # 2020-01-01 05:00Z + 22 h = 2020-01-02 03:00Z = Jan 1 22:00 EST
    rep = daily_minima_report(hourly_frame("2020-01-01 05:00", temps), min_hours=20)
    assert rep.daily_min_c[date(2020, 1, 1)] == -30.0
    assert rep.daily_min_c[date(2020, 1, 2)] == 0.0


def test_daily_minima_requires_columns() -> None:
    with pytest.raises(InputError, match="time_local"):
        daily_minima(pd.DataFrame({"temp_c": [1.0]}))
