"""THE leg-energy function: energy of every leg and layover at one weather realisation.

Used by the scenario generator, the simulator and the optimiser alike (paper eq.
``energy_total``). Traction and regeneration come from :mod:`wrbus_opt.energy.traction`, cabin
heating from :mod:`wrbus_opt.energy.cabin` corrected by an
:class:`~wrbus_opt.energy.model.EnergyModel` factor, auxiliaries are a constant power.

Hour lookup: hour index ``h = floor(depart_s / 3600)`` counts hours from the service day's
midnight, so legs after 24:00 read the next day's hours. The service day's time origin is GTFS's
"noon minus 12 h" (equal to local midnight except on daylight-saving change days).
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass
from datetime import date, datetime
from typing import Any

import numpy as np
import pandas as pd
from scipy.special import ndtr

from wrbus_opt.energy.cabin import LAYOVER_OCCUPANTS, cabin_demand_kw, cabin_power
from wrbus_opt.energy.model import EnergyModel
from wrbus_opt.energy.timetable import Timetable, timetable_from_instance, timetable_from_tables
from wrbus_opt.energy.traction import SpeedProfile, profile_from_params, traction_energy
from wrbus_opt.errors import InputError

__all__ = [
    "DayWeather",
    "LegEnergy",
    "Timetable",
    "day_weather",
    "leg_energy",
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


def _member_factor(
    model: EnergyModel, weather: DayWeather, temp_c: np.ndarray, member: int | None
) -> tuple[np.ndarray, np.ndarray]:
    """Per-hour factor mean and variance for one member or the ensemble (eqs. ens_mean/var)."""
    mean, var = model.cabin_factor(
        temp_c, weather.rh_pct, weather.wind_ms, weather.hour_start_local
    )
    mean = np.asarray(mean, dtype=float)
    var = np.asarray(var, dtype=float)
    shape = (model.n_members, weather.hours)
    if mean.shape != shape or var.shape != shape:
        raise InputError(
            f"model {model.name!r}", "cabin_factor",
            f"expected (mean, var) of shape {shape}, got {mean.shape} and {var.shape}",
        )  # fmt: skip
    if member is None:
        f_bar = mean.mean(axis=0)
        return f_bar, (var + (mean - f_bar) ** 2).mean(axis=0)
    if not (isinstance(member, int | np.integer) and 0 <= member < model.n_members):
        raise InputError(
            "member", None, f"expected None or 0..{model.n_members - 1}, got {member!r}"
        )
    return mean[member], var[member]


def _cabin(
    q_nom_kw: np.ndarray,
    temp_c: np.ndarray,
    factor: np.ndarray,
    sd_factor: np.ndarray,
    heater_on: np.ndarray,
    hours: np.ndarray,
    params: Any,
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


def _leg_profile(tt: Timetable, params: Any) -> SpeedProfile:
    """Speed profiles of ``tt``'s legs, cached per timetable and profile parameters."""
    key = tuple(
        getattr(params, n, None)
        for n in ("accel_m_s2", "decel_m_s2", "max_speed_m_s", "zero_duration_speed_m_s")
    )
    hit = _PROFILES.get(tt)
    if hit is not None and hit[0] == key:
        return hit[1]
    profile = profile_from_params(tt.leg_distance_km, tt.leg_duration_s, params)
    _PROFILES[tt] = (key, profile)
    return profile


def _check_policy(
    tt: Timetable, heater: np.ndarray, buffer: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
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


def _hour_index(t_s: np.ndarray, weather: DayWeather, what: str) -> np.ndarray:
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
    params: Any,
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
    heater, buffer = _check_policy(tt, heater, buffer)
    if not np.isfinite(temp_offset_c):
        raise InputError("temp_offset_c", None, f"expected a finite offset, got {temp_offset_c!r}")
    temp_h = weather.temp_c + float(temp_offset_c)
    factor_h, var_h = _member_factor(model, weather, temp_h, member)
    if not (np.all(np.isfinite(factor_h)) and np.all(var_h >= 0.0)):
        raise InputError(f"model {model.name!r}", "cabin_factor", "non-finite factor or var < 0")
    sd_h = np.sqrt(var_h)
    occ_lay = getattr(params, "layover_occupants", LAYOVER_OCCUPANTS)

    # legs
    h = _hour_index(tt.leg_depart_s, weather, "leg")
    temp = temp_h[h]
    tr = traction_energy(
        tt.leg_distance_km, tt.leg_duration_s, temp, params, _leg_profile(tt, params)
    )
    t_s = tt.leg_duration_s + tt.leg_dwell_s
    t_h = t_s / 3600.0
    rev = ~tt.leg_is_deadhead
    stops = np.divide(3600.0, t_s, out=np.zeros_like(t_s), where=rev & (t_s > 0.0))
    occ = np.where(rev, params.occupants, occ_lay)
    q_nom = cabin_demand_kw(temp, params, stops, occ)
    leg_heater = heater[tt.leg_block]
    cabin, cabin_sd, fuel = _cabin(q_nom, temp, factor_h[h], sd_h[h], leg_heater, t_h, params)
    aux = params.aux_power_kw * t_h
    total = np.maximum(tr.traction_kwh + cabin + aux - tr.regen_kwh, 0.0)

    # layovers
    lay = tt.lay_after_trip
    lay_s = np.where(
        lay, tt.lay_duration_s + (buffer[tt.trip_block] - 1.0) * tt.trip_running_s, 0.0
    )
    hl = np.where(lay, _hour_index(np.where(lay, tt.lay_start_s, 0.0), weather, "layover"), 0)
    temp_l = temp_h[hl]
    q_lay = cabin_demand_kw(temp_l, params, 0.0, occ_lay)
    lay_h = lay_s / 3600.0
    l_cab, l_sd, l_fuel = _cabin(
        q_lay, temp_l, factor_h[hl], sd_h[hl], heater[tt.trip_block], lay_h, params
    )
    return LegEnergy(
        traction_kwh=tr.traction_kwh,
        regen_kwh=tr.regen_kwh,
        aux_kwh=aux,
        cabin_kwh=cabin,
        cabin_sd_kwh=cabin_sd,
        fuel_l=fuel,
        total_kwh=total,
        lay_kwh=l_cab + params.aux_power_kw * lay_h,
        lay_sd_kwh=l_sd,
        lay_fuel_l=l_fuel,
    )
