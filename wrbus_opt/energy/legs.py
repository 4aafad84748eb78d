"""THE leg-energy function: energy of every leg and layover at one weather realisation.

Used by the scenario generator, the simulator and the optimiser alike (paper eq.
``energy_total``). Traction and regeneration come from :mod:`wrbus_opt.energy.traction`, cabin
heating from :mod:`wrbus_opt.energy.cabin` corrected by an
:class:`~wrbus_opt.energy.model.EnergyModel` factor, auxiliaries are a constant power.

Hour lookup: hour index ``h = floor(depart_s / 3600)`` counts hours from the service day's
midnight, so legs after 24:00 read the next day's hours. The service day's time origin is GTFS's
"noon minus 12 h" (equal to local midnight except on daylight-saving change days).

Batched paths (many forecast offsets / members of one day at once, for the scenario
generator): :func:`leg_energy_batch` (elementwise, float32 ``(R, L)``) and
:func:`leg_energy_affine` (the same values factored as per-leg coefficients times
per-(hour, realisation) tables). Both agree with :func:`leg_energy` within float32 rounding.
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
    "AffineLegEnergy",
    "DayWeather",
    "DragLinearTraction",
    "LegEnergy",
    "LegEnergyBatch",
    "Timetable",
    "day_weather",
    "drag_linear_traction",
    "leg_energy",
    "leg_energy_affine",
    "leg_energy_batch",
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


def cabin_heat_scale_of(params: Any) -> float:
    """The catalogue's calibration multiplier ``cabin_heat_scale`` on the energy model's cabin
    factor (1 when the parameters predate it)."""
    return float(getattr(params, "cabin_heat_scale", 1.0))


def fleet_heaters(heater: np.ndarray, params: Any) -> np.ndarray:
    """Heater deployed per block: the policy's, or every block when the catalogue's
    ``cabin_heater_mode`` is :data:`~wrbus_opt.energy.cabin.HEATER_FUEL_FIRED` (the fleet heats
    with fuel-fired heaters already)."""
    from wrbus_opt.energy.cabin import HEATER_FUEL_FIRED

    if int(getattr(params, "cabin_heater_mode", 0)) == HEATER_FUEL_FIRED:
        return np.ones_like(heater, dtype=bool)
    return heater


def check_policy(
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
    heater, buffer = check_policy(tt, heater, buffer)
    heater = fleet_heaters(heater, params)
    if not np.isfinite(temp_offset_c):
        raise InputError("temp_offset_c", None, f"expected a finite offset, got {temp_offset_c!r}")
    temp_h = weather.temp_c + float(temp_offset_c)
    factor_h, var_h = _member_factor(model, weather, temp_h, member)
    scale = cabin_heat_scale_of(params)
    factor_h, var_h = factor_h * scale, var_h * scale**2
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


# --------------------------------------------------------------------------------------------
# Batched path: many (offset, member) realisations of one day at once
# --------------------------------------------------------------------------------------------

#: Target number of (draw, leg) elements per cache-resident chunk of the batched path.
BATCH_CHUNK_ELEMENTS = 65_536

#: |z| beyond which the heater's smoothed slope ``Phi(z)`` is taken as exactly 0 or 1
#: (``Phi(-10) < 1e-23``: far below float32 resolution of any leg energy).
NDTR_SATURATION = 10.0


@dataclass(frozen=True, eq=False)
class LegEnergyBatch:
    """Energy of every leg and layover at ``R`` weather realisations of one day.

    Leg arrays are ``(R, L)`` float32 (row ``r`` = realisation ``r``), layover arrays
    ``(R, K)`` float64; the fields mean the same as in :class:`LegEnergy`.

    Attributes
    ----------
    traction_kwh, regen_kwh, cabin_kwh, cabin_sd_kwh, fuel_l, total_kwh : numpy.ndarray (R, L)
        float32 [kWh] / [L].
    aux_kwh : numpy.ndarray (L,) float64 [kWh]
        Weather-independent.
    lay_kwh, lay_sd_kwh, lay_fuel_l : numpy.ndarray (R, K) float64 [kWh], [kWh], [L]
    temp_offset_c : numpy.ndarray (R,) float64 [K]
    member : numpy.ndarray (R,) int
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
    temp_offset_c: np.ndarray
    member: np.ndarray


@dataclass(frozen=True, eq=False)
class DragLinearTraction:
    """Traction and regeneration of each leg as affine functions of the drag constant.

    ``traction = a + b k`` and ``regen = c + d k`` with ``k = rho A_f C_d / 2`` [kg/m], exact
    (same closed-form phase integrals as :func:`~wrbus_opt.energy.traction.wheel_energy_j`)
    for every ``k`` in ``[0, k_max_kg_m]`` on legs where ``linear`` holds.

    Attributes
    ----------
    traction_a_kwh, regen_c_kwh : numpy.ndarray (L,) [kWh]
    traction_b, regen_d : numpy.ndarray (L,) [kWh m/kg]
    linear : numpy.ndarray (L,) bool
    k_max_kg_m : float [kg/m]
    """

    traction_a_kwh: np.ndarray
    traction_b: np.ndarray
    regen_c_kwh: np.ndarray
    regen_d: np.ndarray
    linear: np.ndarray
    k_max_kg_m: float


def drag_linear_traction(
    profile: SpeedProfile, params: Any, k_max_kg_m: float
) -> DragLinearTraction:
    """Coefficients of :class:`DragLinearTraction` for drag constants up to ``k_max_kg_m``.

    Notes
    -----
    With resistance ``R = m g (sin alpha + C_rr cos alpha)``, acceleration force
    ``c_a = m a + R`` and braking force ``c_b = -m d + R``, the phase integrals of paper eq.
    ``traction`` are polynomials in ``k`` as long as every sign in them is fixed:
    accelerating ``F > 0`` (``c_a >= 0``), braking ``F < 0`` at every speed up to ``v_c``
    (``c_b < 0`` and ``k v_c^2 < -c_b``: the whole braking ramp regenerates) and cruising
    ``F >= 0`` (``R >= 0``). Then positive wheel energy
    ``= c_a v^2 / (2 a) + R D_c + k (v^4 / (4 a) + v^2 D_c)`` and negative wheel energy
    ``= -c_b v^2 / (2 d) - k v^4 / (4 d)``. Other legs (steep descents, very low braking
    rates) are flagged ``linear = False`` and evaluated with the general formula.
    """
    from wrbus_opt.energy.traction import GRAVITY_M_S2, J_PER_KWH, traction_scale_of

    m, a, d = params.vehicle_mass_kg, params.accel_m_s2, params.decel_m_s2
    resist = m * GRAVITY_M_S2 * (np.sin(params.grade_rad)
                                 + params.rolling_coefficient * np.cos(params.grade_rad))  # fmt: skip
    c_a, c_b = m * a + resist, -m * d + resist
    v = profile.cruise_speed_m_s
    v2 = v * v
    dc = profile.cruise_distance_m
    to_tr = traction_scale_of(params) / params.drivetrain_efficiency / J_PER_KWH
    to_rg = params.regen_efficiency / J_PER_KWH
    linear = (
        np.full(v.shape, (c_a >= 0.0) and (resist >= 0.0))
        & (c_b < 0.0)
        & (k_max_kg_m * v2 <= -c_b * (1.0 - 1e-9))
    )
    return DragLinearTraction(
        traction_a_kwh=(0.5 * c_a * v2 / a + resist * dc) * to_tr,
        traction_b=(0.25 * v2 * v2 / a + v2 * dc) * to_tr,
        regen_c_kwh=(-0.5 * c_b * v2 / d) * to_rg,
        regen_d=(-0.25 * v2 * v2 / d) * to_rg,
        linear=linear,
        k_max_kg_m=float(k_max_kg_m),
    )


def _subset_profile(profile: SpeedProfile, idx: np.ndarray) -> SpeedProfile:
    return SpeedProfile(**{f: getattr(profile, f)[idx] for f in SpeedProfile.__dataclass_fields__})


def _batch_factors(
    model: EnergyModel,
    weather: DayWeather,
    temp_rh: np.ndarray,
    offs: np.ndarray,
    members: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Factor mean and sd ``(R, H)`` per realisation (one model call per distinct offset)."""
    fac = np.empty_like(temp_rh)
    sd = np.empty_like(temp_rh)
    done: dict[float, tuple[np.ndarray, np.ndarray]] = {}
    for r in range(len(temp_rh)):
        key = float(offs[r])
        if key not in done:
            mean, var = model.cabin_factor(
                temp_rh[r], weather.rh_pct, weather.wind_ms, weather.hour_start_local
            )
            done[key] = (np.asarray(mean, dtype=float), np.asarray(var, dtype=float))
        mean, var = done[key]
        f, v = _member_factor_arrays(model, weather, mean, var, int(members[r]))
        fac[r], sd[r] = f, np.sqrt(v)
    return fac, sd


def _member_factor_arrays(
    model: EnergyModel, weather: DayWeather, mean: np.ndarray, var: np.ndarray, member: int
) -> tuple[np.ndarray, np.ndarray]:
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


def day_tables(
    weather: DayWeather, params: Any, model: EnergyModel, offs: np.ndarray, members: np.ndarray
) -> tuple[np.ndarray, dict[str, np.ndarray], bool]:
    """Per (realisation, hour) float64 tables ``(R, H)`` of the batched paths.

    Returns the temperatures, the tables (``k`` drag constant, ``a = UA dT``,
    ``b = rho c_p dT / 3600``, factor ``f``, ``icop = 1/COP``, ``g = f/COP``, factor sd ``sd``,
    ``sdf = sd/COP``) and whether any factor sd is positive.
    """
    from wrbus_opt.energy.cabin import cop_from_params
    from wrbus_opt.energy.traction import air_density_kg_m3

    temp_rh = weather.temp_c[None, :] + offs[:, None]
    factor_rh, sd_rh = _batch_factors(model, weather, temp_rh, offs, members)
    scale = cabin_heat_scale_of(params)
    factor_rh, sd_rh = factor_rh * scale, sd_rh * scale
    if not (np.all(np.isfinite(factor_rh)) and np.all(np.isfinite(sd_rh))):
        raise InputError(f"model {model.name!r}", "cabin_factor", "non-finite factor or var < 0")
    rho_rh = air_density_kg_m3(temp_rh, params.air_pressure_pa)
    dt_rh = params.cabin_setpoint_c - temp_rh
    icop_rh = 1.0 / cop_from_params(temp_rh, params)
    tabs = {
        "k": 0.5 * rho_rh * (params.frontal_area_m2 * params.drag_coefficient),
        "a": params.cabin_ua_kw_per_k * dt_rh,
        "b": rho_rh * params.air_cp_kj_per_kg_k * dt_rh / 3600.0,
        "f": factor_rh,
        "icop": icop_rh,
        "g": factor_rh * icop_rh,
        "sd": sd_rh,
        "sdf": sd_rh * icop_rh,
    }
    return temp_rh, tabs, bool(np.any(sd_rh > 0.0))


def _leg_constants(
    tt: Timetable, weather: DayWeather, params: Any, heater: np.ndarray, k_max: float
) -> dict[str, Any]:
    """Realisation-independent per-leg quantities (as in :func:`leg_energy`), float64."""
    from wrbus_opt.energy.cabin import cabin_volume_m3

    occ_lay = getattr(params, "layover_occupants", LAYOVER_OCCUPANTS)
    h = _hour_index(tt.leg_depart_s, weather, "leg")
    profile = _leg_profile(tt, params)
    lin = drag_linear_traction(profile, params, k_max)
    t_s = tt.leg_duration_s + tt.leg_dwell_s
    t_h = t_s / 3600.0
    rev = ~tt.leg_is_deadhead
    stops = np.divide(3600.0, t_s, out=np.zeros_like(t_s), where=rev & (t_s > 0.0))
    occ = np.where(rev, params.occupants, occ_lay)
    vol = params.infiltration_base_ach * cabin_volume_m3(params) + (
        params.door_exchange_m3_per_stop * stops
    )
    aux = params.aux_power_kw * t_h
    return {
        "h": h, "profile": profile, "lin": lin, "heater": heater[tt.leg_block], "aux": aux,
        "per_leg": {
            "ta": lin.traction_a_kwh, "tb": lin.traction_b, "rc": lin.regen_c_kwh,
            "rd": lin.regen_d, "alpha": lin.traction_a_kwh - lin.regen_c_kwh + aux,
            "beta": lin.traction_b - lin.regen_d, "vol": vol,
            "c": occ * params.occupant_sensible_w / 1000.0, "t": t_h,
            "tf": t_h / (params.ffh_efficiency * params.fuel_lhv_kwh_per_l),
        },
    }  # fmt: skip


def check_realisations(temp_offset_c: Any, member: Any) -> tuple[np.ndarray, np.ndarray]:
    offs = np.asarray(temp_offset_c, dtype=float).reshape(-1)
    members = np.asarray(member, dtype=np.int64).reshape(-1)
    if offs.shape != members.shape:
        raise InputError("member", None, f"expected shape {offs.shape}, got {members.shape}")
    if not np.all(np.isfinite(offs)):
        raise InputError("temp_offset_c", None, "expected finite offsets")
    return offs, members


def leg_energy_batch(
    tt: Timetable,
    weather: DayWeather,
    params: Any,
    model: EnergyModel,
    heater: np.ndarray,
    buffer: np.ndarray,
    temp_offset_c: np.ndarray,
    member: np.ndarray,
    legs: np.ndarray | None = None,
) -> LegEnergyBatch:
    """:func:`leg_energy` at ``R`` (offset, member) pairs of one day, vectorised.

    Parameters
    ----------
    tt, weather, params, model, heater, buffer
        As in :func:`leg_energy`.
    temp_offset_c : numpy.ndarray (R,) [K]
        Fleet-wide offset of each realisation.
    member : numpy.ndarray (R,) int
        Ensemble member of each realisation; ``-1`` = ensemble mean/variance (``None`` of
        :func:`leg_energy`).
    legs : numpy.ndarray of int or None
        Evaluate only these legs (leg arrays are then ``(R, len(legs))``); None = all.

    Returns
    -------
    LegEnergyBatch
        Row ``r`` equals ``leg_energy(..., temp_offset_c[r], member[r])`` within float32
        rounding for legs (float32 arithmetic) and exactly for layovers (same float64 code).

    Notes
    -----
    A leg's energy depends on the realisation only through its hour's temperature
    ``T_h + o_r``: per hour and realisation the air density, drag constant
    ``k = rho A_f C_d / 2``, COP, factor and factor sd form small ``(R, H)`` tables; per leg
    the speed profile, door-cycle rate, occupants and heater are fixed. Traction is affine in
    ``k`` (:func:`drag_linear_traction`; general formula for the few legs where it is not) and
    the cabin demand of eq. ``hvac_demand`` is ``[UA dT + rho c_p dT (ACH V + V_door n) / 3600
    - N q_occ]_+``, affine in the per-leg ventilation volume. Legs are processed in chunks of
    about :data:`BATCH_CHUNK_ELEMENTS` (draw, leg) pairs so temporaries stay in cache.
    """
    heater, buffer = check_policy(tt, heater, buffer)
    heater = fleet_heaters(heater, params)
    offs, members = check_realisations(temp_offset_c, member)
    temp_rh, tabs64, with_sd = day_tables(weather, params, model, offs, members)
    const = _leg_constants(tt, weather, params, heater, float(tabs64["k"].max()))
    sel = np.arange(len(tt.leg_block)) if legs is None else np.asarray(legs, dtype=np.int64)
    return _batch_core(tt, weather, params, heater, buffer, offs, members, temp_rh, tabs64,
                       with_sd, const, sel)  # fmt: skip


def _batch_core(
    tt: Timetable,
    weather: DayWeather,
    params: Any,
    heater: np.ndarray,
    buffer: np.ndarray,
    offs: np.ndarray,
    members: np.ndarray,
    temp_rh: np.ndarray,
    tabs64: dict[str, np.ndarray],
    with_sd: bool,
    const: dict[str, Any],
    sel: np.ndarray,
) -> LegEnergyBatch:
    """Elementwise evaluation of legs ``sel`` from precomputed tables and leg constants."""
    n_r = len(offs)
    f32 = np.float32
    tabs = {name: np.ascontiguousarray(v, dtype=f32) for name, v in tabs64.items()}
    n_l = len(sel)
    h, leg_heater = const["h"][sel], const["heater"][sel]
    per_leg = {name: v[sel].astype(f32) for name, v in const["per_leg"].items()}
    cap_kw = params.ffh_efficiency * params.ffh_thermal_kw
    heat = {"cap": f32(cap_kw), "par": f32(params.ffh_parasitic_kw)}
    out = {
        name: np.empty((n_r, n_l), dtype=f32)
        for name in ("traction_kwh", "regen_kwh", "cabin_kwh", "cabin_sd_kwh", "fuel_l",
                     "total_kwh")
    }  # fmt: skip
    step = max(64, BATCH_CHUNK_ELEMENTS // max(n_r, 1))
    # chunks never mix heater and no-heater legs (legs are in block order: long runs)
    runs = np.flatnonzero(np.diff(leg_heater.astype(np.int8))) + 1
    edges = np.concatenate([[0], runs, [n_l]]) if n_l else np.zeros(1, dtype=np.int64)
    for r0, r1 in zip(edges[:-1], edges[1:], strict=True):
        for l0 in range(int(r0), int(r1), step):
            sl = slice(l0, min(l0 + step, int(r1)))
            _batch_chunk(tabs, {n: v[sl] for n, v in per_leg.items()}, h[sl],
                         heat if leg_heater[l0] else None, with_sd,
                         {n: v[:, sl] for n, v in out.items()})  # fmt: skip
    nonlin = np.flatnonzero(~const["lin"].linear[sel])
    if nonlin.size:
        g = sel[nonlin]
        tr = traction_energy(tt.leg_distance_km[g], tt.leg_duration_s[g], temp_rh[:, h[nonlin]],
                             params, _subset_profile(const["profile"], g))  # fmt: skip
        out["traction_kwh"][:, nonlin] = tr.traction_kwh
        out["regen_kwh"][:, nonlin] = tr.regen_kwh
        tot = tr.traction_kwh + out["cabin_kwh"][:, nonlin] + const["aux"][g] - tr.regen_kwh
        out["total_kwh"][:, nonlin] = np.maximum(tot, 0.0)
    lay_kwh, lay_sd, lay_fuel = layover_batch(tt, weather, params, heater, buffer, temp_rh,
                                               tabs64)  # fmt: skip
    return LegEnergyBatch(
        **out,
        aux_kwh=const["aux"][sel],
        lay_kwh=lay_kwh,
        lay_sd_kwh=lay_sd,
        lay_fuel_l=lay_fuel,
        temp_offset_c=offs,
        member=members,
    )


def layover_batch(
    tt: Timetable,
    weather: DayWeather,
    params: Any,
    heater: np.ndarray,
    buffer: np.ndarray,
    temp_rh: np.ndarray,
    tabs64: dict[str, np.ndarray],
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Layover energy, sd and fuel ``(R, K)``: the float64 code of leg_energy, broadcast."""
    occ_lay = getattr(params, "layover_occupants", LAYOVER_OCCUPANTS)
    lay = tt.lay_after_trip
    lay_s = np.where(
        lay, tt.lay_duration_s + (buffer[tt.trip_block] - 1.0) * tt.trip_running_s, 0.0
    )
    hl = np.where(lay, _hour_index(np.where(lay, tt.lay_start_s, 0.0), weather, "layover"), 0)
    temp_l = temp_rh[:, hl]
    q_lay = cabin_demand_kw(temp_l, params, 0.0, occ_lay)
    lay_h = lay_s / 3600.0
    l_cab, l_sd, l_fuel = _cabin(
        q_lay, temp_l, tabs64["f"][:, hl], tabs64["sd"][:, hl], heater[tt.trip_block], lay_h,
        params,
    )  # fmt: skip
    return l_cab + params.aux_power_kw * lay_h, l_sd, l_fuel


def _batch_chunk(
    tabs: dict[str, np.ndarray],
    leg: dict[str, np.ndarray],
    h: np.ndarray,
    heat: dict[str, np.float32] | None,
    with_sd: bool,
    out: dict[str, np.ndarray],
) -> None:
    """Fill one leg chunk of the ``(R, Lc)`` outputs (float32, in place).

    ``heat`` holds the heater's delivered capacity and parasitic power when every leg of the
    chunk has a heater, None when none has.
    """
    k = tabs["k"][:, h]
    np.multiply(k, leg["tb"], out=out["traction_kwh"])
    out["traction_kwh"] += leg["ta"]
    np.multiply(k, leg["rd"], out=out["regen_kwh"])
    out["regen_kwh"] += leg["rc"]
    tot = out["total_kwh"]
    np.multiply(k, leg["beta"], out=tot)  # traction - regen
    tot += leg["alpha"]  # + aux
    q_nom = tabs["b"][:, h]  # eq. hvac_demand, physics (reuses the gathered buffer)
    q_nom *= leg["vol"]
    q_nom += tabs["a"][:, h]
    q_nom -= leg["c"]
    np.maximum(q_nom, 0.0, out=q_nom)
    cab = out["cabin_kwh"]
    if heat is None:
        np.multiply(q_nom, tabs["g"][:, h], out=cab)  # f Q_nom / COP
        out["fuel_l"][...] = 0.0
    else:
        q = tabs["f"][:, h]
        q *= q_nom
        np.minimum(q, heat["cap"], out=out["fuel_l"])  # delivered heat
        np.subtract(q, out["fuel_l"], out=cab)
        cab *= tabs["icop"][:, h]
        cab += np.where(q > 0.0, heat["par"], np.float32(0.0))
        out["fuel_l"] *= leg["tf"]
    cab *= leg["t"]
    tot += cab
    np.maximum(tot, 0.0, out=tot)
    sd = out["cabin_sd_kwh"]
    if not with_sd:
        sd[...] = 0.0
        return
    np.multiply(tabs["sdf"][:, h], q_nom, out=sd)  # sd_f Q_nom / COP
    if heat is not None:  # times the smoothed slope Phi((Q - cap) / sd_Q)
        sd_q = tabs["sd"][:, h] * q_nom
        with np.errstate(divide="ignore", invalid="ignore"):
            z = (q - heat["cap"]) / sd_q
        z = np.where(sd_q > 0.0, z, np.where(q >= heat["cap"], np.inf, -np.inf))
        slope = (z >= NDTR_SATURATION).astype(np.float32)
        mid = np.abs(z) < NDTR_SATURATION
        if mid.any():
            slope[mid] = ndtr(z[mid].astype(np.float64))
        sd *= slope
    sd *= leg["t"]


#: Column order of the per-hour tables of :class:`AffineLegEnergy`.
AFFINE_TABLES = ("one", "k", "ga", "gb", "g", "icop", "fa", "fb", "f", "sa", "sb", "sdf")

#: Fields of :class:`AffineLegEnergy` (names of :class:`LegEnergyBatch` leg arrays).
AFFINE_FIELDS = ("traction_kwh", "regen_kwh", "cabin_kwh", "cabin_sd_kwh", "fuel_l", "total_kwh")

#: Relative margin by which a leg must clear a branch point (heater capacity, zero demand,
#: zero total) for all realisations to use the affine form.
AFFINE_MARGIN = 1e-4


@dataclass(frozen=True, eq=False)
class AffineLegEnergy:
    """:class:`LegEnergyBatch` in factored form: per leg, each field is affine in a few
    per-(hour, realisation) tables.

    For an affine leg ``i`` with departure hour ``h_i`` and field ``x``:
    ``x_i(r) = sum_j coef[x][i, j] tables[h_i, j, r]`` (tables :data:`AFFINE_TABLES`).
    The other legs (``fallback``) are evaluated elementwise (``fallback_batch``).

    Attributes
    ----------
    hour_legs : list of numpy.ndarray
        Affine legs departing in hour ``h`` (ascending), ``h = 0 .. H-1``.
    tables : numpy.ndarray (H, J, R) float32
    tables64 : numpy.ndarray (H, J, R) float64
    coef : dict of str to numpy.ndarray (L, J) float32
        Of the fields the noise needs (total, traction, cabin sd); zero rows for fallback legs.
    coef64 : dict of str to numpy.ndarray (L, J) float64
        Of every field of :data:`AFFINE_FIELDS`.
    fallback : numpy.ndarray (F,) int
    fallback_batch : LegEnergyBatch
        Leg arrays ``(R, F)`` of the fallback legs; layover arrays ``(R, K)`` of all layovers.
    leg_hour : numpy.ndarray (L,) int
    aux_kwh : numpy.ndarray (L,) float64 [kWh]
    """

    hour_legs: list
    tables: np.ndarray
    tables64: np.ndarray
    coef: dict
    coef64: dict
    fallback: np.ndarray
    fallback_batch: LegEnergyBatch
    leg_hour: np.ndarray
    aux_kwh: np.ndarray

    def hour_values(self, field: str, h: int) -> np.ndarray:
        """``(len(hour_legs[h]), R)`` float32 values of ``field`` for hour ``h``'s legs."""
        coef = self.coef.get(field)
        if coef is None:  # only the noise fields are kept in float32
            coef = self.coef64[field].astype(np.float32)
        return coef[self.hour_legs[h]] @ self.tables[h]

    def materialize(self, field: str) -> np.ndarray:
        """``(R, L)`` float32 values of ``field`` (for tests and small instances)."""
        n_r = self.tables.shape[2]
        out = np.empty((n_r, len(self.leg_hour)), dtype=np.float32)
        for h, legs in enumerate(self.hour_legs):
            if legs.size:
                out[:, legs] = self.hour_values(field, h).T
        out[:, self.fallback] = getattr(self.fallback_batch, field)
        return out

    def block_sums(
        self, fields: tuple[str, ...], leg_block: np.ndarray, n_blocks: int
    ) -> dict[str, np.ndarray]:
        """``(R, B)`` float64 sums of each field over each block's legs.

        Affine legs through their coefficients aggregated by (block, hour) (float64, no
        ``(R, L)`` array); fallback legs from their float32 values.
        """
        n_h, n_j, _ = self.tables64.shape
        leg_block = np.asarray(leg_block)
        key = leg_block * n_h + self.leg_hour
        order = np.argsort(key, kind="stable")
        runs = np.flatnonzero(np.r_[True, np.diff(key[order]) != 0])
        stacked = np.concatenate([self.coef64[f] for f in fields], axis=1)[order]
        agg = np.add.reduceat(stacked, runs, axis=0)  # (runs, len(fields) J)
        full = np.zeros((n_blocks * n_h, agg.shape[1]))
        full[key[order][runs]] = agg
        full = full.reshape(n_blocks, n_h, len(fields), n_j)
        fb = self.fallback  # ascending: blocks non-decreasing
        fb_block = leg_block[fb]
        starts = np.flatnonzero(np.r_[True, np.diff(fb_block) != 0]) if fb.size else fb
        out = {}
        for i, f in enumerate(fields):
            out[f] = np.einsum("bhj,hjr->rb", full[:, :, i], self.tables64)
            if fb.size:
                vals = getattr(self.fallback_batch, f)
                out[f][:, fb_block[starts]] += np.add.reduceat(vals, starts, axis=1,
                                                               dtype=np.float64)  # fmt: skip
        return out


def leg_energy_affine(
    tt: Timetable,
    weather: DayWeather,
    params: Any,
    model: EnergyModel,
    heater: np.ndarray,
    buffer: np.ndarray,
    temp_offset_c: np.ndarray,
    member: np.ndarray,
) -> AffineLegEnergy:
    """:func:`leg_energy_batch` in factored form (same arguments; see :class:`AffineLegEnergy`).

    Notes
    -----
    With ``q_i(r) = f (a + b V_i - c_i)`` (eq. ``hvac_demand`` times the factor; ``a``, ``b``,
    ``f`` per (hour, realisation), ``V_i`` the ventilation volume, ``c_i`` the occupant gain)
    every field of a leg is affine in per-hour tables as long as no branch point is crossed
    for any realisation of the day: the demand stays positive, a heater leg stays entirely
    above (``cab = t (g a + g b V - g c - cap / COP + P_par)``, fuel ``cap t_f``) or entirely
    below its capacity (``cab = t P_par``, fuel ``t_f f (a + b V - c)``), traction is
    drag-linear and the total stays positive. Under a model with factor sd a heater leg's sd
    carries the slope ``Phi((q - cap) / sd_q)``; it is affine where ``|z| >=``
    :data:`NDTR_SATURATION` for every realisation (slope exactly 1: the non-heater sd; or 0).
    Legs that fail a test (checked with bounds over the day's realisations and margin
    :data:`AFFINE_MARGIN`) are evaluated elementwise. Values agree
    with :func:`leg_energy_batch` within float32 rounding.
    """
    heater, buffer = check_policy(tt, heater, buffer)
    heater = fleet_heaters(heater, params)
    offs, members = check_realisations(temp_offset_c, member)
    temp_rh, tabs64, with_sd = day_tables(weather, params, model, offs, members)
    const = _leg_constants(tt, weather, params, heater, float(tabs64["k"].max()))
    h, pl, heat_leg = const["h"], const["per_leg"], const["heater"]
    n_l, n_h = len(h), weather.hours
    cap = params.ffh_efficiency * params.ffh_thermal_kw
    par = params.ffh_parasitic_kw
    a_lo, a_hi = tabs64["a"].min(axis=0)[h], tabs64["a"].max(axis=0)[h]
    b_lo, b_hi = tabs64["b"].min(axis=0)[h], tabs64["b"].max(axis=0)[h]
    f_lo, f_hi = tabs64["f"].min(axis=0)[h], tabs64["f"].max(axis=0)[h]
    vol, c, t, tf = pl["vol"], pl["c"], pl["t"], pl["tf"]
    qn_lo = a_lo + b_lo * vol - c
    qn_hi = a_hi + b_hi * vol - c
    pos = qn_lo > AFFINE_MARGIN * np.abs(a_hi + b_hi * vol) + 1e-9
    above = heat_leg & (f_lo >= 0.0) & (f_lo * qn_lo > cap * (1.0 + AFFINE_MARGIN))
    below = heat_leg & (f_lo >= 0.0) & (f_hi * qn_hi < cap * (1.0 - AFFINE_MARGIN))
    # with a factor sd the heater leg's sd carries the slope Phi(z), z = (q - cap) / sd_q:
    # affine where |z| >= NDTR_SATURATION for every realisation (slope exactly 1 or 0)
    sat = NDTR_SATURATION * (1.0 + AFFINE_MARGIN)
    g_lo = (tabs64["f"] - sat * tabs64["sd"]).min(axis=0)[h]  # z >= sat <=> q_nom g >= cap
    g_hi = (tabs64["f"] + sat * tabs64["sd"]).max(axis=0)[h]  # z <= -sat <=> q_nom g <= cap
    sat_above = above & (g_lo >= 0.0) & (g_lo * qn_lo > cap * (1.0 + AFFINE_MARGIN))
    sat_below = below & (g_hi * qn_hi < cap * (1.0 - AFFINE_MARGIN))
    k_lo = tabs64["k"].min(axis=0)[h]
    base_lo = pl["alpha"] + pl["beta"] * k_lo  # beta = tb - rd >= 0: a lower bound of the total
    heat_ok = (above | below) if not with_sd else (sat_above | sat_below)
    affine = (
        const["lin"].linear & pos & (~heat_leg | heat_ok)
        & (base_lo > AFFINE_MARGIN * np.abs(pl["alpha"]) + 1e-12)
    )  # fmt: skip
    j = {name: i for i, name in enumerate(AFFINE_TABLES)}
    coef = {name: np.zeros((n_l, len(AFFINE_TABLES))) for name in AFFINE_FIELDS}
    coef["traction_kwh"][:, j["one"]] = pl["ta"]
    coef["traction_kwh"][:, j["k"]] = pl["tb"]
    coef["regen_kwh"][:, j["one"]] = pl["rc"]
    coef["regen_kwh"][:, j["k"]] = pl["rd"]
    cab = coef["cabin_kwh"]
    lin_cab = ~heat_leg | above  # t (g a + g b V - g c) part
    cab[lin_cab, j["ga"]] = t[lin_cab]
    cab[lin_cab, j["gb"]] = (t * vol)[lin_cab]
    cab[lin_cab, j["g"]] = -(t * c)[lin_cab]
    cab[above, j["icop"]] = -(t * cap)[above]
    cab[heat_leg, j["one"]] = (t * par)[heat_leg]
    fuel = coef["fuel_l"]
    fuel[above, j["one"]] = (cap * tf)[above]
    fuel[below, j["fa"]] = tf[below]
    fuel[below, j["fb"]] = (tf * vol)[below]
    fuel[below, j["f"]] = -(tf * c)[below]
    if with_sd:
        sd = coef["cabin_sd_kwh"]
        lin_sd = ~heat_leg | sat_above  # slope 1; saturated-below heater legs: sd = 0
        sd[lin_sd, j["sa"]] = t[lin_sd]
        sd[lin_sd, j["sb"]] = (t * vol)[lin_sd]
        sd[lin_sd, j["sdf"]] = -(t * c)[lin_sd]
    tot = coef["traction_kwh"] - coef["regen_kwh"] + coef["cabin_kwh"]
    tot[:, j["one"]] += const["aux"]
    coef["total_kwh"] = tot
    for name in AFFINE_FIELDS:
        coef[name][~affine] = 0.0
    t64 = {
        "one": np.ones_like(tabs64["k"]), "k": tabs64["k"], "ga": tabs64["g"] * tabs64["a"],
        "gb": tabs64["g"] * tabs64["b"], "g": tabs64["g"], "icop": tabs64["icop"],
        "fa": tabs64["f"] * tabs64["a"], "fb": tabs64["f"] * tabs64["b"], "f": tabs64["f"],
        "sa": tabs64["sdf"] * tabs64["a"], "sb": tabs64["sdf"] * tabs64["b"],
        "sdf": tabs64["sdf"],
    }  # fmt: skip
    tables64 = np.ascontiguousarray(np.stack([t64[n].T for n in AFFINE_TABLES], axis=1))
    fallback = np.flatnonzero(~affine)
    fb = _batch_core(tt, weather, params, heater, buffer, offs, members, temp_rh, tabs64,
                     with_sd, const, fallback)  # fmt: skip
    hour_legs = [np.flatnonzero(affine & (h == hh)) for hh in range(n_h)]
    return AffineLegEnergy(
        hour_legs=hour_legs,
        tables=tables64.astype(np.float32),
        tables64=tables64,
        coef={n: coef[n].astype(np.float32) for n in ("total_kwh", "traction_kwh", "cabin_sd_kwh")},
        coef64=coef,
        fallback=fallback,
        fallback_batch=fb,
        leg_hour=h,
        aux_kwh=const["aux"],
    )
