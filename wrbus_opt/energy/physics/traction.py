"""Traction and regenerative energy of stop-to-stop legs from a synthesised speed profile.

Each leg is driven as accelerate - cruise - brake (a trapezoid in speed over time) that covers
the leg's distance in its scheduled running time (dwell is standing still and not part of it).
The wheel force of the longitudinal balance (paper eq. ``force``) is integrated over each phase
in closed form, with the positive and the negative part of the wheel power separated exactly
(paper eq. ``traction``). Everything is vectorised over legs.

The derivation is in ``formulations/energy.md``, section "Speed profile".
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from wrbus_opt.parameters import Parameters

#: Standard gravity [m/s2].
GRAVITY_M_S2 = 9.80665
#: Specific gas constant of dry air [J/(kg K)].
R_DRY_AIR_J_KG_K = 287.05
#: Celsius to kelvin offset [K].
KELVIN_OFFSET = 273.15
#: Joules per kilowatt-hour.
J_PER_KWH = 3.6e6

#: Profile kinds of :class:`SpeedProfile`.
TRAPEZOID, TRIANGLE, CAPPED = 0, 1, 2


def air_density_kg_m3(temp_c: np.ndarray | float, pressure_pa: float) -> np.ndarray:
    """Dry-air density from the ideal gas law.

    Parameters
    ----------
    temp_c : numpy.ndarray [degC]
    pressure_pa : float [Pa]

    Returns
    -------
    numpy.ndarray [kg/m3]
        ``rho = p / (R_d (T + 273.15))``.
    """
    return pressure_pa / (R_DRY_AIR_J_KG_K * (np.asarray(temp_c, dtype=float) + KELVIN_OFFSET))


@dataclass(frozen=True)
class SpeedProfile:
    """Accelerate - cruise - brake profiles of many legs (arrays of shape (L,)).

    Attributes
    ----------
    cruise_speed_m_s : numpy.ndarray [m/s]
        Peak speed ``v_c`` (the cruise speed; the apex of a triangle).
    accel_time_s, cruise_time_s, brake_time_s : numpy.ndarray [s]
        Phase durations ``v_c/a``, ``D_c/v_c``, ``v_c/d``.
    cruise_distance_m : numpy.ndarray [m]
        Distance driven at constant speed ``D_c = D - beta v_c^2``.
    run_time_s : numpy.ndarray [s]
        Running time used to build the profile (the scheduled one, or the zero-duration
        fallback ``D / v_typ``).
    kind : numpy.ndarray of int
        :data:`TRAPEZOID` (scheduled time met), :data:`TRIANGLE` (the time is too short for the
        accelerations: minimum-time triangle, runs late) or :data:`CAPPED` (the needed speed
        exceeds ``max_speed_m_s``: driven at the cap, runs late).
    zero_duration : numpy.ndarray of bool
        The scheduled running time was zero and the fallback speed was used.
    """

    cruise_speed_m_s: np.ndarray
    accel_time_s: np.ndarray
    cruise_time_s: np.ndarray
    brake_time_s: np.ndarray
    cruise_distance_m: np.ndarray
    run_time_s: np.ndarray
    kind: np.ndarray
    zero_duration: np.ndarray

    @property
    def total_time_s(self) -> np.ndarray:
        """Time the profile actually takes [s] (longer than scheduled for triangle/capped)."""
        return self.accel_time_s + self.cruise_time_s + self.brake_time_s


def speed_profile(
    distance_m: np.ndarray,
    run_time_s: np.ndarray,
    accel_m_s2: float,
    decel_m_s2: float,
    max_speed_m_s: float,
    zero_duration_speed_m_s: float,
) -> SpeedProfile:
    """Synthesise the accelerate - cruise - brake profile of each leg in closed form.

    Parameters
    ----------
    distance_m : numpy.ndarray [m]
        Leg distance ``D >= 0``.
    run_time_s : numpy.ndarray [s]
        Scheduled running time ``T >= 0`` (departure to arrival, dwell excluded).
    accel_m_s2, decel_m_s2 : float [m/s2]
        Constant acceleration ``a`` and deceleration ``d`` (both > 0).
    max_speed_m_s : float [m/s]
        Cap ``v_max`` on the cruise speed.
    zero_duration_speed_m_s : float [m/s]
        Typical running speed ``v_typ``: a leg with ``T == 0`` and ``D > 0`` is given
        ``T = D / v_typ`` (GTFS often gives two consecutive stops the same time; catalogue
        ``zero_duration_speed_m_s``).

    Returns
    -------
    SpeedProfile

    Notes
    -----
    With ``beta = (1/a + 1/d) / 2`` a trapezoid of peak ``v_c`` covers
    ``D = v_c T - beta v_c^2``; the smaller root
    ``v_c = (T - sqrt(T^2 - 4 beta D)) / (2 beta)`` is the cruise speed. When
    ``T^2 < 4 beta D`` no trapezoid fits and the minimum-time triangle ``v_c = sqrt(D/beta)``
    is driven. Finally ``v_c <- min(v_c, v_max)``; the cruise distance is then
    ``D_c = D - beta v_c^2 >= 0`` in every case.
    """
    d = np.asarray(distance_m, dtype=float)
    t_sched = np.asarray(run_time_s, dtype=float)
    zero = (t_sched <= 0.0) & (d > 0.0)
    t = np.where(zero, d / zero_duration_speed_m_s, t_sched)
    beta = 0.5 * (1.0 / accel_m_s2 + 1.0 / decel_m_s2)
    disc = t * t - 4.0 * beta * d
    fits = disc >= 0.0
    v_trap = (t - np.sqrt(np.where(fits, disc, 0.0))) / (2.0 * beta)
    v_tri = np.sqrt(d / beta)
    v_need = np.where(fits, v_trap, v_tri)
    capped = v_need > max_speed_m_s
    v = np.minimum(v_need, max_speed_m_s)
    d_cruise = np.maximum(d - beta * v * v, 0.0)
    t_cruise = np.divide(d_cruise, v, out=np.zeros_like(d), where=v > 0.0)
    kind = np.where(capped, CAPPED, np.where(fits, TRAPEZOID, TRIANGLE)).astype(np.int8)
    return SpeedProfile(
        cruise_speed_m_s=v,
        accel_time_s=v / accel_m_s2,
        cruise_time_s=t_cruise,
        brake_time_s=v / decel_m_s2,
        cruise_distance_m=d_cruise,
        run_time_s=t,
        kind=kind,
        zero_duration=zero,
    )


def ramp_energy_j(
    const_force_n: np.ndarray, drag_k: np.ndarray, speed_m_s: np.ndarray, rate_m_s2: float
) -> tuple[np.ndarray, np.ndarray]:
    """Positive and negative wheel energy of a constant-rate speed ramp between 0 and ``v``.

    The force is ``F(v) = c0 + k v^2`` (``c0`` holds ``m a`` with the sign of the phase, grade
    and rolling). With ``dt = dv / rate`` the energy is ``int_0^v (c0 u + k u^3) du / rate``;
    ``F`` increases with speed, so it is negative below ``v* = sqrt(-c0/k)`` (when ``c0 < 0``)
    and positive above.

    Parameters
    ----------
    const_force_n : numpy.ndarray [N]
        ``c0``.
    drag_k : numpy.ndarray [kg/m]
        ``k = rho A_f C_d / 2``.
    speed_m_s : numpy.ndarray [m/s]
        Speed at the fast end of the ramp.
    rate_m_s2 : float [m/s2]
        Magnitude of the acceleration (``a``) or deceleration (``d``).

    Returns
    -------
    (positive_j, negative_j) : tuple of numpy.ndarray [J]
        ``int [F v]_+ dt`` and ``int [-F v]_+ dt`` (both >= 0).
    """
    c0 = np.asarray(const_force_n, dtype=float)
    k = np.asarray(drag_k, dtype=float)
    v = np.asarray(speed_m_s, dtype=float)
    c0, k, v = np.broadcast_arrays(c0, k, v)
    ratio = np.divide(-c0, k, out=np.full(c0.shape, np.inf), where=k > 0.0)
    v_star = np.sqrt(np.maximum(ratio, 0.0))
    lo = np.where(c0 < 0.0, np.minimum(v_star, v), 0.0)

    def primitive(u: np.ndarray) -> np.ndarray:
        u2 = u * u
        return u2 * (0.5 * c0 + 0.25 * k * u2)

    negative = -primitive(lo) / rate_m_s2
    positive = (primitive(v) - primitive(lo)) / rate_m_s2
    return np.maximum(positive, 0.0), np.maximum(negative, 0.0)


@dataclass(frozen=True)
class WheelEnergy:
    """Wheel-side energy split of many legs (arrays of shape (L,), [J]).

    Attributes
    ----------
    positive_j, negative_j : numpy.ndarray [J]
        ``int [F v]_+ dt`` and ``int [-F v]_+ dt`` summed over the three phases.
    profile : SpeedProfile
    """

    positive_j: np.ndarray
    negative_j: np.ndarray
    profile: SpeedProfile


def wheel_energy_j(
    profile: SpeedProfile,
    rho_kg_m3: np.ndarray | float,
    mass_kg: float,
    rolling_coefficient: float,
    drag_area_m2: float,
    grade_rad: float,
    accel_m_s2: float,
    decel_m_s2: float,
) -> WheelEnergy:
    """Integrate the force balance (paper eq. ``force``) over each phase in closed form.

    Parameters
    ----------
    profile : SpeedProfile
    rho_kg_m3 : numpy.ndarray or float [kg/m3]
        Air density per leg.
    mass_kg : float [kg]
    rolling_coefficient : float [-]
        ``C_rr``.
    drag_area_m2 : float [m2]
        ``A_f C_d``.
    grade_rad : float [rad]
        Road angle ``alpha`` (constant; positive uphill).
    accel_m_s2, decel_m_s2 : float [m/s2]
        The rates the profile was built with.

    Returns
    -------
    WheelEnergy

    Notes
    -----
    ``F = m a + m g sin(alpha) + C_rr m g cos(alpha) + rho A_f C_d v^2 / 2`` with ``a = +a``
    while accelerating, ``0`` while cruising and ``-d`` while braking. The cruise phase has a
    constant force, its energy is ``F(v_c) D_c``.
    """
    v = profile.cruise_speed_m_s
    k = 0.5 * np.asarray(rho_kg_m3, dtype=float) * drag_area_m2 * np.ones_like(v)
    resist_n = (
        mass_kg * GRAVITY_M_S2 * (np.sin(grade_rad) + rolling_coefficient * np.cos(grade_rad))
    )
    acc_pos, acc_neg = ramp_energy_j(mass_kg * accel_m_s2 + resist_n, k, v, accel_m_s2)
    brk_pos, brk_neg = ramp_energy_j(-mass_kg * decel_m_s2 + resist_n, k, v, decel_m_s2)
    cruise_j = (resist_n + k * v * v) * profile.cruise_distance_m
    positive = acc_pos + brk_pos + np.maximum(cruise_j, 0.0)
    negative = acc_neg + brk_neg + np.maximum(-cruise_j, 0.0)
    return WheelEnergy(positive_j=positive, negative_j=negative, profile=profile)


@dataclass(frozen=True)
class TractionEnergy:
    """Battery-side traction and regeneration of many legs (arrays of shape (L,)).

    Attributes
    ----------
    traction_kwh : numpy.ndarray [kWh]
        Positive wheel energy / ``eta_drv``.
    regen_kwh : numpy.ndarray [kWh]
        ``eta_reg`` x negative wheel energy.
    profile : SpeedProfile
    """

    traction_kwh: np.ndarray
    regen_kwh: np.ndarray
    profile: SpeedProfile


def profile_from_params(
    distance_km: np.ndarray, run_time_s: np.ndarray, params: Parameters
) -> SpeedProfile:
    """:func:`speed_profile` with the catalogue's accelerations, cap and fallback speed."""
    return speed_profile(
        np.asarray(distance_km, dtype=float) * 1000.0,
        run_time_s,
        params.accel_m_s2,
        params.decel_m_s2,
        params.max_speed_m_s,
        params.zero_duration_speed_m_s,
    )


def traction_energy(
    distance_km: np.ndarray,
    run_time_s: np.ndarray,
    temp_c: np.ndarray | float,
    params: Parameters,
    profile: SpeedProfile | None = None,
) -> TractionEnergy:
    """Traction and regenerative energy of each leg (paper eqs. ``force``, ``traction``).

    Parameters
    ----------
    distance_km : numpy.ndarray [km]
    run_time_s : numpy.ndarray [s]
        Scheduled running time (``duration_s``; the dwell is not driving).
    temp_c : numpy.ndarray or float [degC]
        Ambient temperature per leg, for the air density.
    params : Parameters
        Catalogue: ``vehicle_mass_kg``, ``rolling_coefficient``, ``drag_coefficient``,
        ``frontal_area_m2``, ``air_pressure_pa``, ``grade_rad``, ``accel_m_s2``,
        ``decel_m_s2``, ``max_speed_m_s``, ``drivetrain_efficiency``, ``regen_efficiency``,
        ``zero_duration_speed_m_s``.
    profile : SpeedProfile or None
        Precomputed :func:`profile_from_params` of the same legs (weather-independent).

    Returns
    -------
    TractionEnergy
    """
    if profile is None:
        profile = profile_from_params(distance_km, run_time_s, params)
    wheel = wheel_energy_j(
        profile,
        air_density_kg_m3(temp_c, params.air_pressure_pa),
        params.vehicle_mass_kg,
        params.rolling_coefficient,
        params.frontal_area_m2 * params.drag_coefficient,
        params.grade_rad,
        params.accel_m_s2,
        params.decel_m_s2,
    )
    return TractionEnergy(
        # ``traction_scale``: calibration multiplier (1 exactly reproduces the uncalibrated)
        traction_kwh=wheel.positive_j / params.drivetrain_efficiency / J_PER_KWH
        * float(params.traction_scale),
        regen_kwh=params.regen_efficiency * wheel.negative_j / J_PER_KWH,
        profile=profile,
    )
