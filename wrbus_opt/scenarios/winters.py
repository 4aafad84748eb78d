"""Winters of a weather record and the design days a plan is fitted to and checked on
(formulations/risk.md, "Winters").

A winter is a July-June season (``winter_label``: 2018-07-01 .. 2019-06-30 is ``"2018-19"``).
Its design days are its cold-wave days (:mod:`wrbus_opt.data.coldwaves`, threshold over the
whole record) with complete weather for the service hours, coldest first. ``--days`` picks the
in-sample days from them (:class:`DaySelection`):

* ``coldest:N`` -- the ``N`` coldest design days of the record (``N`` default: the catalogue's
  ``n_cold_days``); a leave-one-winter-out fold fits to the ``N`` coldest design days of the
  other winters and is checked on the ``N`` coldest of the held-out winter;
* ``cold-waves`` -- every design day; a fold fits to every design day of the other winters
  and is checked on every design day of the held-out one.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from datetime import date
from typing import Any

import pandas as pd

from wrbus_opt.data.coldwaves import coldest_cold_wave_days, daily_minima, detect_cold_waves
from wrbus_opt.energy.physics.legs import DayWeather, day_weather
from wrbus_opt.errors import InputError

MIN_CV_WINTERS = 3
"""Winters with design days needed for the leave-one-winter-out check to run by default."""

SEASON_START_MONTH = 7
"""A winter runs from July (this month) to June."""


def winter_label(day: date) -> str:
    """The July-June season of ``day``: ``"2018-19"`` for 2018-07-01 .. 2019-06-30."""
    y0 = day.year if day.month >= SEASON_START_MONTH else day.year - 1
    return f"{y0}-{(y0 + 1) % 100:02d}"


@dataclass(frozen=True)
class DaySelection:
    """Which design days are in sample (``--days``).

    Attributes
    ----------
    kind : str
        ``coldest`` or ``cold-waves``.
    n : int or None
        ``coldest``: the number of days (None: the catalogue's ``n_cold_days``).
    """

    kind: str = "coldest"
    n: int | None = None

    @classmethod
    def parse(cls, text: str) -> DaySelection:
        """``coldest``, ``coldest:N`` or ``cold-waves``."""
        t = str(text).strip()
        if t == "cold-waves":
            return cls("cold-waves", None)
        m = re.fullmatch(r"coldest(?::(\d+))?", t)
        if m is None or (m.group(1) is not None and int(m.group(1)) < 1):
            raise InputError("--days", None, f"expected coldest:N (N >= 1) or cold-waves, got {t!r}")
        return cls("coldest", None if m.group(1) is None else int(m.group(1)))

    def text(self, n_default: int) -> str:
        return "cold-waves" if self.kind == "cold-waves" else f"coldest:{self.count(n_default)}"

    def count(self, n_default: int) -> int | None:
        """Days per selection (None: all)."""
        return None if self.kind == "cold-waves" else int(self.n or n_default)


@dataclass(frozen=True)
class WinterDays:
    """The design days of a record, by winter.

    Attributes
    ----------
    days : tuple of datetime.date
        Every design day of the record, coldest first (ties by date).
    daily_min_c : dict of date to float [degC]
        Daily minimum of each design day.
    winter_of : dict of date to str
    """

    days: tuple[date, ...]
    daily_min_c: dict[date, float]
    winter_of: dict[date, str]

    @property
    def winters(self) -> tuple[str, ...]:
        """Winters with at least one design day, in time order."""
        return tuple(sorted(set(self.winter_of.values())))

    def of(self, winters: set[str] | tuple[str, ...]) -> tuple[date, ...]:
        """Design days of ``winters``, coldest first."""
        keep = set(winters)
        return tuple(d for d in self.days if self.winter_of[d] in keep)

    def select(self, selection: DaySelection, n_default: int,
               winters: set[str] | tuple[str, ...] | None = None) -> tuple[date, ...]:  # fmt: skip
        """The in-sample days of ``selection`` among ``winters`` (default all), coldest first."""
        pool = self.days if winters is None else self.of(winters)
        n = selection.count(n_default)
        return pool if n is None else pool[:n]


def weather_or_none(weather: pd.DataFrame, day: date) -> DayWeather | None:
    """``day``'s :class:`DayWeather`, or None when its service hours are incomplete."""
    try:
        return day_weather(weather, day)
    except InputError:
        return None


def complete_cold_days(inst: Any, n: int) -> tuple[list[date], dict[date, DayWeather], pd.Series]:
    """The ``n`` coldest cold-wave days whose weather is complete for the service hours.

    Returns the days (coldest first), their :class:`DayWeather` and the daily minima.
    Cold-wave days with missing weather are skipped (not filled).
    """
    dm = daily_minima(inst.model_weather)
    cw = detect_cold_waves(dm, inst.params.coldwave_percentile)
    days, weather = [], {}
    for d in coldest_cold_wave_days(cw, dm, len(dm)):
        w = weather_or_none(inst.model_weather, d)
        if w is not None:
            days.append(d)
            weather[d] = w
        if len(days) == n:
            break
    if not days:
        raise InputError(inst.path, "weather", "no cold-wave day has complete weather")
    return days, weather, dm


def design_days(inst: Any) -> WinterDays:
    """Every cold-wave day of ``inst``'s record with complete weather, by winter."""
    days, _, dm = complete_cold_days(inst, len(inst.model_weather))
    return WinterDays(
        days=tuple(days), daily_min_c={d: float(dm[d]) for d in days},
        winter_of={d: winter_label(d) for d in days},
    )  # fmt: skip


@dataclass(frozen=True)
class WinterFold:
    """One leave-one-winter-out fold: fit on ``train_days``, check on ``test_days``."""

    winter: str
    train_days: tuple[date, ...]
    test_days: tuple[date, ...]


def winter_folds(wd: WinterDays, selection: DaySelection, n_default: int) -> tuple[WinterFold, ...]:
    """One fold per winter with design days (leave that winter out)."""
    out = []
    for w in wd.winters:
        others = tuple(v for v in wd.winters if v != w)
        out.append(WinterFold(w, wd.select(selection, n_default, others),
                              wd.select(selection, n_default, (w,))))  # fmt: skip
    return tuple(out)
