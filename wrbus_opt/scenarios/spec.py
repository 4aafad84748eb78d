"""Which scenarios to draw and the one realisation stream every generator reads.

A scenario ``s = day_index * draws_per_day + r`` is one realisation of a service day's energy
use. No global RNG: every random number of scenario ``(day, r)`` comes from a generator keyed
by ``(seed, day.toordinal(), r, ...)``, so any subset of scenarios is reproducible and every
policy sees the same standard normals (common random numbers).

The realisation stream (defined here, once)
-------------------------------------------
* :func:`draw_seed` ``(seed, day, r)``: ``SeedSequence(seed, spawn_key=(day.toordinal(), r))``,
  the stream of scenario ``(day, r)``. Its first two numbers (:func:`realisation_numbers`) are
  the offset normal ``z0`` and the member uniform ``u``; the leg-level generator
  (:mod:`wrbus_opt.scenarios.leg_draws`) continues the same stream with its leg and layover
  normals.
* :func:`realisations`: forecast offset ``o = forecast_error_sd_c * z0`` [K] (0 when
  ``realised``) and ensemble member ``m = min(floor(u M), M - 1)``.
* :func:`trip_group_seed` ``(seed, day, r, g)``: the trip-level normals of trip group ``g``
  (:mod:`wrbus_opt.scenarios.trip_draws`), ``spawn_key=(day.toordinal(), r, TRIP_STREAM, g)``.

:func:`day_realisations` puts these together for one day; the leg-level draws, the trip-level
draws and the streamed scoring tasks (:mod:`wrbus_opt.simulate.scoring`, through the day
tables of :func:`~wrbus_opt.scenarios.trip_draws.spec_day_tables`) all take their offsets and
members from it, so a scenario index means the same weather realisation everywhere.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from datetime import date
from typing import TYPE_CHECKING

import numpy as np

from wrbus_opt.errors import InputError

if TYPE_CHECKING:
    from wrbus_opt.parameters import Parameters

TRIP_STREAM = 1
"""Third spawn-key entry of the trip-level streams (a draw's own stream has two entries)."""


def traction_cv(params: Parameters) -> float:
    """The catalogue's per-leg coefficient of variation of traction energy ``traction_cv`` [1]."""
    return float(params.traction_cv)


@dataclass(frozen=True)
class ScenarioSpec:
    """Which scenarios to draw.

    Attributes
    ----------
    days : tuple of datetime.date
        Service days (cold-wave days), in scenario order.
    draws_per_day : int
        Draws ``R`` per day.
    seed : int
        Base seed of every stream.
    forecast_error_sd_c : float [K]
        SD of the fleet-wide temperature offset (ignored when ``realised``).
    leg_noise_scale : float [1]
        Multiplier on the member's per-leg cabin sd.
    realised : bool
        Observed weather (offset 0) instead of a forecast with error.
    """

    days: tuple[date, ...]
    draws_per_day: int
    seed: int
    forecast_error_sd_c: float
    leg_noise_scale: float
    realised: bool

    def __post_init__(self) -> None:
        if len(self.days) == 0:
            raise InputError("ScenarioSpec", "days", "expected at least one day")
        if len(set(self.days)) != len(self.days):
            raise InputError("ScenarioSpec", "days", "duplicate days")
        if not (isinstance(self.draws_per_day, int | np.integer) and self.draws_per_day >= 1):
            raise InputError("ScenarioSpec", "draws_per_day", "expected an integer >= 1")
        if not (isinstance(self.seed, int | np.integer) and self.seed >= 0):
            raise InputError("ScenarioSpec", "seed", "expected an integer >= 0")
        for name in ("forecast_error_sd_c", "leg_noise_scale"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0):
                raise InputError("ScenarioSpec", name, f"expected a finite value >= 0, got {value}")

    @classmethod
    def from_params(
        cls, params: Parameters, days: Sequence[date], draws_per_day: int | None = None,
        seed: int | None = None, realised: bool = False,
    ) -> ScenarioSpec:  # fmt: skip
        """The spec of ``days`` x ``draws_per_day`` draws with the catalogue's forecast error
        ``forecast_error_sd_c`` and leg noise ``leg_noise_scale``: the one way a spec is made
        from the parameters.

        ``draws_per_day`` and ``seed`` default to the catalogue's ``draws_per_day`` and
        ``seed`` (as ``int``); given ones are used as given. ``realised``: observed weather
        (no forecast offset) instead of a forecast with error.
        """
        draws = int(params.draws_per_day) if draws_per_day is None else draws_per_day
        return cls(tuple(days), draws, int(params.seed) if seed is None else seed,
                   params.forecast_error_sd_c, params.leg_noise_scale, realised)  # fmt: skip

    @property
    def n_scenarios(self) -> int:
        """``S = len(days) * draws_per_day``."""
        return len(self.days) * self.draws_per_day


def draw_seed(seed: int, day: date, draw: int) -> np.random.SeedSequence:
    """The stream of scenario ``(day, draw)``: ``SeedSequence(seed, (day.toordinal(), draw))``."""
    return np.random.SeedSequence(int(seed), spawn_key=(day.toordinal(), int(draw)))


def trip_group_seed(seed: int, day: date, draw: int, group: int) -> np.random.SeedSequence:
    """The trip-level stream of trip group ``group`` of scenario ``(day, draw)``."""
    return np.random.SeedSequence(
        int(seed), spawn_key=(day.toordinal(), int(draw), TRIP_STREAM, int(group))
    )


def realisation_numbers(rng: np.random.Generator) -> tuple[float, float]:
    """``(z0, u)``: the first two numbers of a draw's stream (offset normal, member uniform)."""
    return float(rng.standard_normal()), float(rng.random())


def member_index(member_u: np.ndarray, n_members: int) -> np.ndarray:
    """Ensemble member ``min(floor(u M), M - 1)`` of member uniforms ``u`` (int64)."""
    return np.minimum((np.asarray(member_u) * n_members).astype(np.int64), n_members - 1)


def realisations(
    spec: ScenarioSpec, offset_z: np.ndarray, member_u: np.ndarray, n_members: int
) -> tuple[np.ndarray, np.ndarray]:
    """``(temp_offset_c [K], member)`` of the draws whose stream numbers are ``(z0, u)``.

    ``o = forecast_error_sd_c z0`` (zeros when ``spec.realised``), ``m`` of
    :func:`member_index`.
    """
    z = np.asarray(offset_z, dtype=float)
    offs = np.zeros(z.shape) if spec.realised else spec.forecast_error_sd_c * z
    return offs, member_index(member_u, n_members)


@dataclass(frozen=True, eq=False)
class DayRealisations:
    """The weather realisations of one day's draws ``0 .. R - 1``.

    Attributes
    ----------
    day : datetime.date
    seed : int
        The spec's base seed (the draws' streams are :func:`draw_seed` ``(seed, day, r)``).
    temp_offset_c : numpy.ndarray (R,) float64 [K]
    member : numpy.ndarray (R,) int64
    """

    day: date
    seed: int
    temp_offset_c: np.ndarray
    member: np.ndarray

    @property
    def n_draws(self) -> int:
        """``R``."""
        return len(self.member)


def day_realisations(spec: ScenarioSpec, day_index: int, n_members: int) -> DayRealisations:
    """Forecast offset and ensemble member of every draw of day ``spec.days[day_index]``."""
    day = spec.days[int(day_index)]
    z = np.empty(spec.draws_per_day)
    u = np.empty(spec.draws_per_day)
    for r in range(spec.draws_per_day):
        z[r], u[r] = realisation_numbers(np.random.default_rng(draw_seed(spec.seed, day, r)))
    offs, mems = realisations(spec, z, u, n_members)
    return DayRealisations(day=day, seed=int(spec.seed), temp_offset_c=offs, member=mems)


def scenario_realisations(
    spec: ScenarioSpec, n_members: int, day_index: int | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """``(temp_offset_c (S,), member (S,))`` of every scenario (or of day ``day_index``'s)."""
    days = range(len(spec.days)) if day_index is None else [int(day_index)]
    parts = [day_realisations(spec, d, n_members) for d in days]
    return (np.concatenate([p.temp_offset_c for p in parts]),
            np.concatenate([p.member for p in parts]))  # fmt: skip


def day_columns(scored: Sequence[date], days: Sequence[date], draws: int) -> np.ndarray:
    """Scenario columns of ``days`` (in that order) among the ``draws`` per day of ``scored``."""
    index = {d: i for i, d in enumerate(scored)}
    return np.concatenate([np.arange(index[d] * draws, (index[d] + 1) * draws) for d in days])
