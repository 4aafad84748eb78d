"""THE leg-energy function (the float64 reference): every leg and layover at one weather
realisation (paper eq. ``energy_total``).

Traction and regeneration come from :mod:`wrbus_opt.energy.physics.traction`, cabin heating from
:mod:`wrbus_opt.energy.physics.cabin` corrected by an :class:`~wrbus_opt.energy.physics.model.EnergyModel`
factor, auxiliaries are a constant power.

Hour lookup: hour index ``h = floor(depart_s / 3600)`` counts hours from the service day's
midnight, so legs after 24:00 read the next day's hours. The service day's time origin is GTFS's
"noon minus 12 h" (equal to local midnight except on daylight-saving change days).

Implementations of the same arithmetic (each checked against :func:`leg_energy`):

* :func:`leg_energy` here: float64, one realisation -- THE reference. Its layover part
  :func:`layover_energy` is also what every batched path uses for layovers (same code,
  broadcast over realisations: bit-identical).
* :func:`wrbus_opt.energy.physics.batch.leg_energy_batch`: float32 elementwise over ``(R, L)``
  realisations x legs, on the per-(realisation, hour) tables of
  :mod:`wrbus_opt.energy.physics.tables` and the per-leg constants of
  :mod:`wrbus_opt.energy.physics.leg_constants` (tests/energy/test_legs.py: ``rtol`` 2e-6 against this
  function; tests/energy/test_energy_reference.py on Kingston legs).
* :func:`wrbus_opt.energy.physics.affine.leg_energy_affine`: the float32 batch factored as per-leg
  coefficients times per-hour tables, exact float32 batch for the legs near a branch point
  (tests/energy/test_legs.py: against the batch).
* :mod:`wrbus_opt.energy.physics.kernels`: the compiled float64 loops behind trip moments and
  layover draws (:mod:`wrbus_opt.energy.physics.moments`; tests/energy/test_moments.py and
  tests/energy/test_energy_reference.py against this function).
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass
from datetime import date, datetime
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd
from scipy.special import ndtr

from wrbus_opt.energy.physics.cabin import cabin_demand_kw, cabin_power
from wrbus_opt.energy.physics.model import EnergyModel
from wrbus_opt.energy.physics.traction import SpeedProfile, profile_from_params, traction_energy
from wrbus_opt.energy.timetable import Timetable, timetable_from_instance, timetable_from_tables
from wrbus_opt.errors import InputError

if TYPE_CHECKING:
    from wrbus_opt.parameters import Parameters

__all__ = [
    "DayWeather",
    "LegEnergy",
    "Timetable",
    "cabin_energy",
    "check_policy",
    "day_weather",
    "hour_index",
    "layover_energy",
    "leg_energy",
    "leg_profile",
    "member_factor",
    "timetable_from_instance",
    "timetable_from_tables",
]

WEATHER_VARIABLES = ("temp_c", "rh_pct", "wind_ms")


@dataclass(frozen=True, eq=False)
class DayWeather:
    """The hourly weather that one service day's legs see.

    Attributes
    ----------
    day : datetime.date
        Service date (local).
    hour_start_local : numpy.ndarray (H,) datetime64[h]
        Local wall-clock start of hour ``h`` (hour 0 = the service day's midnight).
    temp_c, rh_pct, wind_ms : numpy.ndarray (H,) float64 [degC], [%], [m/s]
        NaN-free.
    """

    day: date
    hour_start_local: np.ndarray
    temp_c: np.ndarray
    rh_pct: np.ndarray
    wind_ms: np.ndarray

    @property
    def hours(self) -> int:
        """``H``."""
        return len(self.temp_c)


def day_weather(weather: pd.DataFrame, day: date, hours: int = 36) -> DayWeather:
    """Cut ``hours`` hourly rows starting at the service day's time origin.

    Parameters
    ----------
    weather : pandas.DataFrame
        Columns ``time_utc`` (UTC), ``time_local`` (naive local wall clock), ``temp_c``,
        ``rh_pct``, ``wind_ms`` on a regular hourly grid (the instance's ``weather`` table).
    day : datetime.date
        Service date.
    hours : int
        Hours to cover (36 covers legs up to 12:00 of the next day).

    Returns
    -------
    DayWeather

    Raises
    ------
    InputError
        The weather does not cover the day, a row is missing, or a value is NaN (naming the
        day, the local hour and the variable).
    """
    missing = [c for c in ("time_utc", "time_local", *WEATHER_VARIABLES) if c not in weather]
    if missing:
        raise InputError("weather", f"column {missing[0]!r}", "missing")
    utc = (
        pd.to_datetime(weather["time_utc"], utc=True).dt.tz_convert(None).to_numpy("datetime64[s]")
    )
    local = pd.to_datetime(weather["time_local"]).to_numpy("datetime64[s]")
    if len(np.unique(utc)) != len(utc):
        raise InputError("weather", "time_utc", "duplicate hours")
    noon = np.datetime64(datetime(day.year, day.month, day.day, 12), "s")
    midnight = np.datetime64(datetime(day.year, day.month, day.day), "s")
    at_noon = np.flatnonzero(local == noon)
    at_midnight = np.flatnonzero(local == midnight)
    if len(at_noon):
        origin = utc[at_noon[0]] - np.timedelta64(12, "h")
    elif len(at_midnight):
        origin = utc[at_midnight[0]]
    else:
        raise InputError("weather", f"day {day.isoformat()}", "the weather does not cover this day")
    want = origin + np.arange(hours) * np.timedelta64(1, "h")
    rows = pd.Index(utc).get_indexer(want)
    if (rows < 0).any():
        h = int(np.flatnonzero(rows < 0)[0])
        raise InputError("weather", f"day {day.isoformat()}, hour {h}",
                         f"no weather row at {want[h]} UTC")  # fmt: skip
    values = {v: weather[v].to_numpy(dtype=float)[rows] for v in WEATHER_VARIABLES}
    for var, arr in values.items():
        bad = ~np.isfinite(arr)
        if bad.any():
            h = int(np.flatnonzero(bad)[0])
            raise InputError(
                "weather",
                f"day {day.isoformat()}, hour {h} ({local[rows[h]]} local), {var}",
                "missing value; choose days with complete weather",
            )
    return DayWeather(
        day=day,
        hour_start_local=local[rows].astype("datetime64[h]"),
        temp_c=values["temp_c"],
        rh_pct=values["rh_pct"],
        wind_ms=values["wind_ms"],
    )


@dataclass(frozen=True, eq=False)
class LegEnergy:
    """Energy of every leg and layover at one weather realisation (float64 arrays).

    Attributes
    ----------
    traction_kwh : numpy.ndarray (L,) [kWh]
        Positive wheel energy / ``eta_drv`` (depends on weather only through air density).
    regen_kwh : numpy.ndarray (L,) [kWh]
        Recovered braking energy.
    aux_kwh : numpy.ndarray (L,) [kWh]
    cabin_kwh : numpy.ndarray (L,) [kWh]
        Electric cabin heating incl. heater parasitic.
    cabin_sd_kwh : numpy.ndarray (L,) [kWh]
        Ensemble sd of the cabin electric energy (0 for pure physics).
    fuel_l : numpy.ndarray (L,) [L]
    total_kwh : numpy.ndarray (L,) [kWh]
        ``max(traction + cabin + aux - regen, 0)``.
    lay_kwh, lay_sd_kwh, lay_fuel_l : numpy.ndarray (K,) [kWh], [kWh], [L]
        Layover after trip k (cabin + aux); 0 where there is none.
    """

    traction_kwh: np.ndarray
    regen_kwh: np.ndarray
    aux_kwh: np.ndarray
    cabin_kwh: np.ndarray
    cabin_sd_kwh: np.ndarray
    fuel_l: np.ndarray
    total_kwh: np.ndarray
    lay_kwh: np.ndarray
    lay_sd_kwh: np.ndarray
    lay_fuel_l: np.ndarray


def member_factor(
    model: EnergyModel, weather: DayWeather, mean: np.ndarray, var: np.ndarray, member: int
) -> tuple[np.ndarray, np.ndarray]:
    """Per-hour factor mean and variance ``(H,)`` of one member, or of the ensemble.

    ``mean``, ``var``: the model's ``cabin_factor`` ``(M, H)``; ``member`` ``-1`` = ensemble
    mean and variance (eqs. ``ens_mean``, ``ens_var``), else ``0 .. M - 1``.
    """
    shape = (model.n_members, weather.hours)
    if mean.shape != shape or var.shape != shape:
        raise InputError(
            f"model {model.name!r}", "cabin_factor",
            f"expected (mean, var) of shape {shape}, got {mean.shape} and {var.shape}",
        )  # fmt: skip
    if member < 0:  # ensemble mean / variance (eqs. ens_mean, ens_var)
        f_bar = mean.mean(axis=0)
        return f_bar, (var + (mean - f_bar) ** 2).mean(axis=0)
    if member >= model.n_members:
        raise InputError("member", None, f"expected -1 or 0..{model.n_members - 1}, got {member}")
    return mean[member], var[member]


def _reference_factor(
    model: EnergyModel, weather: DayWeather, temp_c: np.ndarray, member: int | None
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`member_factor` at temperatures ``temp_c`` for ``member`` None (ensemble) or int."""
    if member is not None and not (
        isinstance(member, int | np.integer) and 0 <= member < model.n_members
    ):
        raise InputError(
            "member", None, f"expected None or 0..{model.n_members - 1}, got {member!r}"
        )
    mean, var = model.cabin_factor(
        temp_c, weather.rh_pct, weather.wind_ms, weather.hour_start_local
    )
    mean = np.asarray(mean, dtype=float)
    var = np.asarray(var, dtype=float)
    return member_factor(model, weather, mean, var, -1 if member is None else int(member))


def cabin_energy(
    q_nom_kw: np.ndarray,
    temp_c: np.ndarray,
    factor: np.ndarray,
    sd_factor: np.ndarray,
    heater_on: np.ndarray,
    hours: np.ndarray,
    params: Parameters,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Electric energy, its sd (delta method) and fuel of cabin heating over ``hours``.

    ``sd_E = sd_f Q_nom / COP * P(Q > heater capacity) * hours``: the derivative of the electric
    power with respect to the demand is ``1/COP`` above the heater's delivered capacity and 0
    below; the indicator is smoothed to the normal probability ``Phi((Q - cap) / sd_Q)``.
    """
    q = factor * q_nom_kw
    power = cabin_power(q, temp_c, heater_on, params)
    sd_q = sd_factor * q_nom_kw
    cap = np.where(heater_on, params.ffh_efficiency * params.ffh_thermal_kw, 0.0)
    z = np.divide(q - cap, sd_q, out=np.where(q >= cap, np.inf, -np.inf), where=sd_q > 0.0)
    slope = np.where(heater_on, ndtr(z), 1.0)
    sd = sd_q / power.cop * slope * hours
    return power.electric_kw * hours, sd, power.fuel_l_per_h * hours


#: Weather-independent speed profiles per timetable (keyed weakly by the Timetable object).
_PROFILES: weakref.WeakKeyDictionary[Timetable, tuple[tuple, SpeedProfile]] = (
    weakref.WeakKeyDictionary()
)


def leg_profile(tt: Timetable, params: Parameters) -> SpeedProfile:
    """Speed profiles of ``tt``'s legs, cached per timetable and profile parameters."""
    key = tuple(
        getattr(params, n)
        for n in ("accel_m_s2", "decel_m_s2", "max_speed_m_s", "zero_duration_speed_m_s")
    )
    hit = _PROFILES.get(tt)
    if hit is not None and hit[0] == key:
        return hit[1]
    profile = profile_from_params(tt.leg_distance_km, tt.leg_duration_s, params)
    _PROFILES[tt] = (key, profile)
    return profile


def fleet_heaters(heater: np.ndarray, params: Parameters) -> np.ndarray:
    """Heater deployed per block: the policy's, or every block when the catalogue's
    ``cabin_heater_mode`` is :data:`~wrbus_opt.parameters.HEATER_FUEL_FIRED` (the fleet heats
    with fuel-fired heaters already)."""
    from wrbus_opt.parameters import HEATER_FUEL_FIRED

    if int(params.cabin_heater_mode) == HEATER_FUEL_FIRED:
        return np.ones_like(heater, dtype=bool)
    return heater


def check_policy(
    tt: Timetable, heater: np.ndarray, buffer: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """``heater`` (B,) as bool and ``buffer`` (B,) as float, checked (finite, >= 1)."""
    heater = np.asarray(heater)
    buffer = np.asarray(buffer, dtype=float)
    if heater.shape != (tt.n_blocks,):
        raise InputError("heater", None, f"expected shape ({tt.n_blocks},), got {heater.shape}")
    if buffer.shape != (tt.n_blocks,):
        raise InputError("buffer", None, f"expected shape ({tt.n_blocks},), got {buffer.shape}")
    bad = ~(np.isfinite(buffer) & (buffer >= 1.0))
    if bad.any():
        b = int(np.flatnonzero(bad)[0])
        raise InputError("buffer", f"block {tt.block_ids[b]}", f"expected >= 1, got {buffer[b]!r}")
    return heater.astype(bool), buffer


def hour_index(t_s: np.ndarray, weather: DayWeather, what: str) -> np.ndarray:
    """Hour ``floor(t_s / 3600)`` of each time [s after the service day's origin], checked to
    lie in the weather's ``H`` hours (InputError naming the ``what`` index otherwise)."""
    h = np.floor(t_s / 3600.0).astype(np.int64)
    bad = (h < 0) | (h >= weather.hours)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise InputError(
            "weather", f"day {weather.day.isoformat()}, hour {int(h[i])}",
            f"{what} {i} starts at {t_s[i]:.0f} s, outside the {weather.hours} h of weather",
        )  # fmt: skip
    return h


def leg_energy(
    tt: Timetable,
    weather: DayWeather,
    params: Parameters,
    model: EnergyModel,
    heater: np.ndarray,
    buffer: np.ndarray,
    temp_offset_c: float = 0.0,
    member: int | None = None,
) -> LegEnergy:
    """Energy of every leg and every layover of ``tt`` at one weather realisation.

    Parameters
    ----------
    tt : Timetable
    weather : DayWeather
    params : Parameters
    model : EnergyModel
        Cabin correction (factor on the physics thermal demand per hour).
    heater : numpy.ndarray (B,) bool
        Fuel-fired heater fitted and deployed on the block.
    buffer : numpy.ndarray (B,) float >= 1
        Layover after trip k is lengthened by ``(buffer - 1) * trip_running_s[k]``.
    temp_offset_c : float [K]
        Fleet-wide forecast offset added to every hour.
    member : int or None
        Ensemble member; ``None`` = ensemble mean factor and variance (eqs. ``ens_mean``,
        ``ens_var``).

    Returns
    -------
    LegEnergy

    Notes
    -----
    Per leg (hour ``h`` of its departure): traction from the synthesised speed profile at the
    air density of hour ``h``; cabin ``E = P_el(f_h Q_nom(T_h), T_h, u_b) (t_run + t_dwell)``
    with ``Q_nom`` from eq. ``hvac_demand`` (revenue legs: one door cycle per leg,
    ``n = 3600 / (t_run + t_dwell)`` per hour, ``params.occupants`` aboard; deadheads and
    layovers: doors closed, base infiltration only, ``layover_occupants`` aboard); auxiliaries
    ``aux_power_kw (t_run + t_dwell)``. The mean uses the plug-in mean factor (not the mean of
    the members' electric energies; they agree where the conversion is linear).
    """
    heater, buffer = check_policy(tt, heater, buffer)
    heater = fleet_heaters(heater, params)
    if not np.isfinite(temp_offset_c):
        raise InputError("temp_offset_c", None, f"expected a finite offset, got {temp_offset_c!r}")
    temp_h = weather.temp_c + float(temp_offset_c)
    factor_h, var_h = _reference_factor(model, weather, temp_h, member)
    scale = float(params.cabin_heat_scale)  # calibration multiplier on the model's factor
    factor_h, var_h = factor_h * scale, var_h * scale**2
    if not (np.all(np.isfinite(factor_h)) and np.all(var_h >= 0.0)):
        raise InputError(f"model {model.name!r}", "cabin_factor", "non-finite factor or var < 0")
    sd_h = np.sqrt(var_h)

    # legs
    h = hour_index(tt.leg_depart_s, weather, "leg")
    temp = temp_h[h]
    tr = traction_energy(
        tt.leg_distance_km, tt.leg_duration_s, temp, params, leg_profile(tt, params)
    )
    t_s = tt.leg_duration_s + tt.leg_dwell_s
    t_h = t_s / 3600.0
    rev = ~tt.leg_is_deadhead
    stops = np.divide(3600.0, t_s, out=np.zeros_like(t_s), where=rev & (t_s > 0.0))
    occ = np.where(rev, params.occupants, params.layover_occupants)
    q_nom = cabin_demand_kw(temp, params, stops, occ)
    leg_heater = heater[tt.leg_block]
    cabin, cabin_sd, fuel = cabin_energy(q_nom, temp, factor_h[h], sd_h[h], leg_heater, t_h, params)
    aux = params.aux_power_kw * t_h
    total = np.maximum(tr.traction_kwh + cabin + aux - tr.regen_kwh, 0.0)

    # layovers
    lay_kwh, lay_sd, lay_fuel = layover_energy(tt, weather, params, heater, buffer, temp_h,
                                               factor_h, sd_h)  # fmt: skip
    return LegEnergy(
        traction_kwh=tr.traction_kwh,
        regen_kwh=tr.regen_kwh,
        aux_kwh=aux,
        cabin_kwh=cabin,
        cabin_sd_kwh=cabin_sd,
        fuel_l=fuel,
        total_kwh=total,
        lay_kwh=lay_kwh,
        lay_sd_kwh=lay_sd,
        lay_fuel_l=lay_fuel,
    )


def layover_energy(
    tt: Timetable,
    weather: DayWeather,
    params: Parameters,
    heater: np.ndarray,
    buffer: np.ndarray,
    temp_c: np.ndarray,
    factor: np.ndarray,
    sd_factor: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Electric energy [kWh], its sd [kWh] and heater fuel [L] of the layover after each trip.

    Doors closed (base infiltration only), ``layover_occupants`` aboard, cabin plus
    auxiliaries over the buffered layover (:meth:`Timetable.buffered_layover_s`), at the hour
    the layover starts; 0 where no layover follows the trip.

    Parameters
    ----------
    tt, weather, params
        As in :func:`leg_energy`.
    heater, buffer : numpy.ndarray (B,)
        Checked policy (:func:`check_policy`).
    temp_c, factor, sd_factor : numpy.ndarray (H,) or (R, H)
        Hourly temperature [degC], cabin factor and factor sd of one realisation, or of ``R``
        (results are then ``(R, K)``).
    """
    lay = tt.lay_after_trip
    lay_s = tt.buffered_layover_s(buffer)
    hl = np.where(lay, hour_index(np.where(lay, tt.lay_start_s, 0.0), weather, "layover"), 0)
    temp_l = temp_c[..., hl]
    q_lay = cabin_demand_kw(temp_l, params, 0.0, params.layover_occupants)
    lay_h = lay_s / 3600.0
    l_cab, l_sd, l_fuel = cabin_energy(q_lay, temp_l, factor[..., hl], sd_factor[..., hl],
                                       heater[tt.trip_block], lay_h, params)  # fmt: skip
    return l_cab + params.aux_power_kw * lay_h, l_sd, l_fuel
