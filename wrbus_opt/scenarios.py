"""Pure-data scenarios: drawn leg and layover energies for (cold-wave day, draw) pairs.

A scenario ``s = day_index * draws_per_day + r`` is one realisation of a service day's energy
use. No Pyomo, no global RNG: every random number of scenario ``(day, r)`` comes from
``numpy.random.default_rng(SeedSequence(seed, spawn_key=(day.toordinal(), r)))`` in a fixed
order, so any subset of scenarios is reproducible and every policy sees the same standard
normals (common random numbers; a policy changes only the means and scales they multiply).

Stochastic model (per scenario; documented choice)
--------------------------------------------------
1. forecast offset ``o = forecast_error_sd_c * z0`` [K], ``z0 ~ N(0, 1)``, added to every hour
   and shared by the fleet; ``realised=True`` sets ``o = 0`` (the observed weather);
2. ensemble member ``m = floor(u M)``, ``u ~ U(0, 1)``: the model error of that member is
   shared by all legs and blocks of the scenario;
3. per leg ``i``: ``E_i = max(0, mu_i(o, m) + k sigma_i(o, m) z_i + cv T_i y_i)`` with
   ``mu_i`` the leg's total energy (eq. energy_total), ``sigma_i`` the member's cabin sd
   (``cabin_sd_kwh``), ``k = leg_noise_scale``, ``T_i`` the traction energy, ``cv`` the
   traction coefficient of variation (``params.traction_cv``, default
   :data:`DEFAULT_TRACTION_CV` until the catalogue has it) and ``z_i, y_i ~ N(0, 1)``
   independent across legs;
4. per layover ``k``: ``E_k = max(0, mu_k(o, m) + k sigma_k(o, m) w_k)``, ``w_k ~ N(0, 1)``.

Legs of one scenario are therefore positively correlated through ``o`` and ``m``; the
independent noise averages out over a block. Truncation at zero (paper, after eq. ens_var) is
the only non-Gaussian step. Heater fuel is not noised (the mean at ``(o, m)``).

Efficiency: :func:`~wrbus_opt.energy.legs.leg_energy` is evaluated once per distinct
``(day, offset, member)`` and cached; with ``realised=True`` that is at most ``M`` calls per
day, otherwise one call per (day, draw).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from datetime import date
from typing import Any

import numpy as np

from wrbus_opt.energy.legs import DayWeather, LegEnergy, leg_energy
from wrbus_opt.errors import InputError

DEFAULT_TRACTION_CV = 0.05
"""Per-leg coefficient of variation of traction energy (traffic, driver, load) [1]; proposed
catalogue row ``traction_cv`` (scenario group, 0..1)."""

COMPONENTS = ("traction", "regen", "aux", "cabin", "layover")
"""Energy components reported per block (means at the scenario's offset and member)."""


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

    @property
    def n_scenarios(self) -> int:
        """``S = len(days) * draws_per_day``."""
        return len(self.days) * self.draws_per_day


@dataclass(frozen=True, eq=False)
class ScenarioDraws:
    """Drawn energies of every leg and layover for ONE policy.

    Attributes
    ----------
    leg_kwh : numpy.ndarray (L, S) float32 [kWh]
    lay_kwh : numpy.ndarray (K, S) float32 [kWh]
    leg_fuel_l, lay_fuel_l : numpy.ndarray (B, S) float64 [L]
        Heater fuel of each block's legs and layovers.
    day_index : numpy.ndarray (S,) int
    temp_offset_c : numpy.ndarray (S,) float64 [K]
        Forecast offset of each scenario (0 when realised).
    member : numpy.ndarray (S,) int
        Ensemble member of each scenario.
    component_kwh : dict of str to numpy.ndarray (B, S) float64 [kWh]
        Mean energy by component (:data:`COMPONENTS`) per block at each scenario's (o, m).
    """

    leg_kwh: np.ndarray
    lay_kwh: np.ndarray
    leg_fuel_l: np.ndarray
    lay_fuel_l: np.ndarray
    day_index: np.ndarray
    temp_offset_c: np.ndarray = field(default_factory=lambda: np.zeros(0))
    member: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    component_kwh: dict[str, np.ndarray] = field(default_factory=dict)


@dataclass(frozen=True, eq=False)
class ScenarioNormals:
    """The policy-independent random numbers of one scenario ``(day, r)``."""

    offset_z: float
    member_u: float
    leg_z: np.ndarray  # (L,) float32, cabin noise
    leg_y: np.ndarray  # (L,) float32, traction noise
    lay_z: np.ndarray  # (K,) float32, layover noise


def scenario_normals(seed: int, day: date, draw: int, n_legs: int, n_trips: int) -> ScenarioNormals:
    """Random numbers of scenario ``(day, draw)``; depend only on ``(seed, day, draw)``.

    Draw order: offset normal, member uniform, ``n_legs`` cabin normals, ``n_legs`` traction
    normals, ``n_trips`` layover normals (float32).
    """
    ss = np.random.SeedSequence(int(seed), spawn_key=(day.toordinal(), int(draw)))
    rng = np.random.default_rng(ss)
    return ScenarioNormals(
        offset_z=float(rng.standard_normal()),
        member_u=float(rng.random()),
        leg_z=rng.standard_normal(n_legs, dtype=np.float32),
        leg_y=rng.standard_normal(n_legs, dtype=np.float32),
        lay_z=rng.standard_normal(n_trips, dtype=np.float32),
    )


def _by_block(values: np.ndarray, index: np.ndarray, n_blocks: int) -> np.ndarray:
    return np.bincount(index, weights=values, minlength=n_blocks)


def draw_scenarios(
    tt: Any,
    weather_by_day: dict[date, DayWeather],
    params: Any,
    model: Any,
    spec: ScenarioSpec,
    heater: np.ndarray,
    buffer: np.ndarray,
) -> ScenarioDraws:
    """Draw leg and layover energies of every scenario of ``spec`` for one policy.

    Parameters
    ----------
    tt : Timetable
    weather_by_day : dict of date to DayWeather
        Must hold every day of ``spec.days``.
    params : Parameters
    model : EnergyModel
    spec : ScenarioSpec
    heater : numpy.ndarray (B,) bool
    buffer : numpy.ndarray (B,) float >= 1

    Returns
    -------
    ScenarioDraws

    Notes
    -----
    See the module docstring for the stochastic model (offset, member, per-leg noise, truncation
    at zero; paper eqs. ens_mean, ens_var and the sampling sentence after them).
    """
    missing = [d for d in spec.days if d not in weather_by_day]
    if missing:
        raise InputError("weather", f"day {missing[0].isoformat()}", "no weather for this day")
    cv = float(getattr(params, "traction_cv", DEFAULT_TRACTION_CV))
    n_legs, n_trips, n_blocks = len(tt.leg_block), len(tt.trip_block), len(tt.block_ids)
    n_members = int(model.n_members)
    n_scen = spec.n_scenarios
    legs_sl = np.empty((n_scen, n_legs), dtype=np.float32)
    lay_sl = np.empty((n_scen, n_trips), dtype=np.float32)
    fuel_leg = np.zeros((n_blocks, n_scen))
    fuel_lay = np.zeros((n_blocks, n_scen))
    comp = {c: np.zeros((n_blocks, n_scen)) for c in COMPONENTS}
    day_index = np.repeat(np.arange(len(spec.days)), spec.draws_per_day)
    offsets = np.zeros(n_scen)
    members = np.zeros(n_scen, dtype=np.int64)
    cache: dict[tuple[date, float, int], LegEnergy] = {}
    leg_block = np.asarray(tt.leg_block)
    trip_block = np.asarray(tt.trip_block)
    for s in range(n_scen):
        day = spec.days[day_index[s]]
        z = scenario_normals(spec.seed, day, s % spec.draws_per_day, n_legs, n_trips)
        off = 0.0 if spec.realised else spec.forecast_error_sd_c * z.offset_z
        m = min(int(z.member_u * n_members), n_members - 1)
        key = (day, off, m)
        le = cache.get(key)
        if le is None:
            le = leg_energy(
                tt, weather_by_day[day], params, model, heater, buffer,
                temp_offset_c=off, member=m,
            )  # fmt: skip
            if spec.realised:  # offsets repeat only when realised; else keep memory flat
                cache[key] = le
        offsets[s], members[s] = off, m
        noise = spec.leg_noise_scale * le.cabin_sd_kwh * z.leg_z + cv * le.traction_kwh * z.leg_y
        np.maximum(le.total_kwh + noise, 0.0, out=legs_sl[s], casting="unsafe")
        lay_noise = spec.leg_noise_scale * le.lay_sd_kwh * z.lay_z
        np.maximum(le.lay_kwh + lay_noise, 0.0, out=lay_sl[s], casting="unsafe")
        fuel_leg[:, s] = _by_block(le.fuel_l, leg_block, n_blocks)
        fuel_lay[:, s] = _by_block(le.lay_fuel_l, trip_block, n_blocks)
        comp["traction"][:, s] = _by_block(le.traction_kwh, leg_block, n_blocks)
        comp["regen"][:, s] = _by_block(le.regen_kwh, leg_block, n_blocks)
        comp["aux"][:, s] = _by_block(le.aux_kwh, leg_block, n_blocks)
        comp["cabin"][:, s] = _by_block(le.cabin_kwh, leg_block, n_blocks)
        comp["layover"][:, s] = _by_block(le.lay_kwh, trip_block, n_blocks)
    return ScenarioDraws(
        leg_kwh=np.ascontiguousarray(legs_sl.T),
        lay_kwh=np.ascontiguousarray(lay_sl.T),
        leg_fuel_l=fuel_leg,
        lay_fuel_l=fuel_lay,
        day_index=day_index,
        temp_offset_c=offsets,
        member=members,
        component_kwh=comp,
    )
