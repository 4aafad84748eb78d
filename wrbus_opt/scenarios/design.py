"""Design cold waves beyond the record: the N-year return level of the winter minimum and the
design days shifted to reach it (formulations/risk.md, "Design cold waves").

Each winter (July-June, :func:`~wrbus_opt.scenarios.winters.winter_label`) with its cold season
covered contributes its minimum daily minimum ``m_w`` [degC]. The block minima are fitted by a
generalised extreme value distribution on ``x = -m`` (maxima; ``scipy.stats.genextreme``,
maximum likelihood, shape ``c`` in scipy's sign convention: ``c > 0`` a bounded upper tail of
``x``, i.e. a bounded cold tail). The ``N``-year return level is the winter minimum colder than
which one winter in ``N`` falls on average: ``T_N = -F^-1(1 - 1/N; c, loc, scale)``; its
interval is a nonparametric bootstrap over winters (resampled with replacement, refitted,
2.5 and 97.5 percentiles).

Design days: the in-sample cold-wave days, each shifted by ``delta_d = min(0, T_N - m_d)``
[K] on every hour (``m_d`` the day's own minimum), so each day's minimum reaches ``T_N`` with
its diurnal shape, humidity and wind as observed. A day already colder than ``T_N`` is kept.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from datetime import date
from typing import Any

import numpy as np
import pandas as pd
from scipy import stats

from wrbus_opt.errors import InputError
from wrbus_opt.scenarios.winters import winter_label

MIN_WINTERS_FIT = 3
"""Fewest covered winters a GEV fit is attempted on."""

WARN_WINTERS = 10
"""Below this many winters the return level is reported with a warning (the bootstrap interval
of a GEV on fewer block minima is wide and its shape poorly identified)."""

MAX_ABS_SHAPE = 0.5
"""Bound on the GEV shape ``|c|`` of :func:`fit_gev`."""

N_BOOTSTRAP = 200
"""Bootstrap resamples of the return-level interval."""

COLD_SEASON_MONTHS = (12, 1, 2)
COLD_SEASON_COVERAGE = 0.9
"""A winter counts when its December-February has daily minima on at least this share of days."""


@dataclass(frozen=True)
class GevFit:
    """GEV of the negated winter minima ``x = -m`` (scipy's ``genextreme(c, loc, scale)``)."""

    shape: float
    loc: float
    scale: float

    def return_level_c(self, return_years: float) -> float:
        """``T_N`` [degC]: the winter minimum reached or undercut once in ``N`` winters."""
        p = 1.0 - 1.0 / float(return_years)
        return -float(stats.genextreme.ppf(p, self.shape, self.loc, self.scale))


@dataclass(frozen=True)
class ReturnLevel:
    """The design temperature and its uncertainty.

    Attributes
    ----------
    return_years : float
    return_level_c, ci_low_c, ci_high_c : float [degC]
        ``T_N`` and its 95 % bootstrap interval (``ci_low_c`` the colder end).
    gev : GevFit
    n_winters : int
    winter_minima_c : dict of str to float [degC]
    warning : str or None
    """

    return_years: float
    return_level_c: float
    ci_low_c: float
    ci_high_c: float
    gev: GevFit
    n_winters: int
    winter_minima_c: dict[str, float]
    warning: str | None = None

    def to_dict(self) -> dict[str, Any]:
        """``plan.json`` provenance ``design``."""
        return {
            "return_years": self.return_years, "return_level_c": self.return_level_c,
            "ci_low_c": self.ci_low_c, "ci_high_c": self.ci_high_c,
            "gev": {"shape": self.gev.shape, "loc": self.gev.loc, "scale": self.gev.scale,
                    "variable": "negated winter minimum of daily minima [degC]",
                    "library": "scipy.stats.genextreme (MLE)"},
            "n_winters": self.n_winters, "winter_minima_c": self.winter_minima_c,
            "n_bootstrap": N_BOOTSTRAP, "warning": self.warning,
        }  # fmt: skip


def winter_minima(daily_min_c: pd.Series) -> pd.Series:
    """Minimum daily minimum [degC] of each winter whose cold season is covered
    (:data:`COLD_SEASON_COVERAGE` of December-February days present), indexed by label."""
    dm = daily_min_c.dropna()
    idx = pd.to_datetime(pd.Index(dm.index))
    labels = np.array([winter_label(d.date()) for d in idx])
    out = {}
    for w in sorted(set(labels)):
        sel = labels == w
        y0 = int(w[:4])
        season = pd.date_range(f"{y0}-12-01", f"{y0 + 1}-02-28", freq="D")
        have = idx[sel]
        covered = np.isin(season.normalize(), have[have.month.isin(COLD_SEASON_MONTHS)].normalize())
        if covered.mean() >= COLD_SEASON_COVERAGE:
            out[w] = float(dm[sel].min())
    return pd.Series(out, dtype=float)


def fit_gev(minima_c: np.ndarray) -> GevFit:
    """Maximum-likelihood GEV of ``x = -minima_c`` with the shape kept in
    ``|c| <= MAX_ABS_SHAPE``: when the unconstrained maximum lies outside, the fit is redone
    with the shape fixed at the nearer bound (on few block minima the unconstrained MLE often
    runs to ``c > 1``, where it is not regular; the bound is the usual physical range of
    hydro-climatic extremes, Martins & Stedinger 2000)."""
    x = -np.asarray(minima_c, dtype=float)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        c, loc, scale = stats.genextreme.fit(x)
        if abs(c) > MAX_ABS_SHAPE:
            c = float(np.clip(c, -MAX_ABS_SHAPE, MAX_ABS_SHAPE))
            c, loc, scale = stats.genextreme.fit(x, f0=c)
    return GevFit(float(c), float(loc), float(scale))


def return_level(
    minima_c: pd.Series, return_years: float, seed: int, n_boot: int = N_BOOTSTRAP
) -> ReturnLevel:
    """``T_N`` of the winter minima with a bootstrap interval (seeded: same seed, same interval).

    Raises
    ------
    InputError
        ``return_years <= 1`` or fewer than :data:`MIN_WINTERS_FIT` covered winters.
    """
    if not (np.isfinite(return_years) and return_years > 1):
        raise InputError("--design-return-years", None, f"expected a number > 1, got {return_years}")
    m = np.asarray(minima_c, dtype=float)
    if len(m) < MIN_WINTERS_FIT:
        raise InputError("weather", None, f"a return level needs >= {MIN_WINTERS_FIT} winters "
                         f"with their cold season covered; the record has {len(m)}")  # fmt: skip
    fit = fit_gev(m)
    level = fit.return_level_c(return_years)
    rng = np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(0x6E7,)))
    boot = []
    for _ in range(int(n_boot)):
        s = rng.choice(m, size=len(m), replace=True)
        if len(np.unique(s)) < MIN_WINTERS_FIT:
            continue
        lv = fit_gev(s).return_level_c(return_years)
        if np.isfinite(lv):
            boot.append(lv)
    lo, hi = (np.percentile(boot, [2.5, 97.5]) if boot else (np.nan, np.nan))
    warning = None
    if len(m) < WARN_WINTERS:
        warning = (f"only {len(m)} winters support the {return_years:g}-year return level "
                   f"(>= {WARN_WINTERS} advised; NASA POWER gives 40+: `wrbus weather fetch "
                   "nasa-power`)")  # fmt: skip
    return ReturnLevel(float(return_years), level, float(lo), float(hi), fit, len(m),
                       {str(k): float(v) for k, v in minima_c.items()}, warning)  # fmt: skip


def design_shifts(days: tuple[date, ...], daily_min_c: dict[date, float], level_c: float
                  ) -> dict[date, float]:  # fmt: skip
    """``delta_d = min(0, T_N - m_d)`` [K] per design day."""
    return {d: min(0.0, float(level_c) - float(daily_min_c[d])) for d in days}


def shifted_weather(weather: Any, shift_c: float) -> Any:
    """A :class:`~wrbus_opt.energy.physics.legs.DayWeather` with every hour ``shift_c`` [K] colder or
    warmer (humidity and wind as observed)."""
    import dataclasses

    return dataclasses.replace(weather, temp_c=np.asarray(weather.temp_c, float) + float(shift_c))
