"""Realisation-independent per-leg quantities of the batched leg-energy paths.

Per leg: departure hour, speed profile, drag-linear traction coefficients
(:func:`drag_linear_traction`), door-cycle ventilation volume, occupant gain, duration and
heater; float64, computed as in :func:`~wrbus_opt.energy.physics.legs.leg_energy`. The batched paths
(:mod:`wrbus_opt.energy.physics.batch`, :mod:`wrbus_opt.energy.physics.affine`,
:mod:`wrbus_opt.energy.physics.moments`) combine them with the per-hour tables of
:mod:`wrbus_opt.energy.physics.tables`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from wrbus_opt.energy.physics.cabin import cabin_volume_m3
from wrbus_opt.energy.physics.legs import DayWeather, hour_index, leg_profile
from wrbus_opt.energy.physics.traction import GRAVITY_M_S2, J_PER_KWH, SpeedProfile
from wrbus_opt.energy.timetable import Timetable

if TYPE_CHECKING:
    from wrbus_opt.parameters import Parameters


@dataclass(frozen=True, eq=False)
class DragLinearTraction:
    """Traction and regeneration of each leg as affine functions of the drag constant.

    ``traction = a + b k`` and ``regen = c + d k`` with ``k = rho A_f C_d / 2`` [kg/m], exact
    (same closed-form phase integrals as :func:`~wrbus_opt.energy.physics.traction.wheel_energy_j`)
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
    profile: SpeedProfile, params: Parameters, k_max_kg_m: float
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
    m, a, d = params.vehicle_mass_kg, params.accel_m_s2, params.decel_m_s2
    resist = m * GRAVITY_M_S2 * (np.sin(params.grade_rad)
                                 + params.rolling_coefficient * np.cos(params.grade_rad))  # fmt: skip
    c_a, c_b = m * a + resist, -m * d + resist
    v = profile.cruise_speed_m_s
    v2 = v * v
    dc = profile.cruise_distance_m
    to_tr = float(params.traction_scale) / params.drivetrain_efficiency / J_PER_KWH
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


def subset_profile(profile: SpeedProfile, idx: np.ndarray) -> SpeedProfile:
    """The speed profiles of legs ``idx``."""
    return SpeedProfile(**{f: getattr(profile, f)[idx] for f in SpeedProfile.__dataclass_fields__})


@dataclass(frozen=True, eq=False)
class LegConstants:
    """Realisation-independent quantities of every leg (float64).

    Attributes
    ----------
    hour : numpy.ndarray (L,) int
        Departure hour (:func:`~wrbus_opt.energy.physics.legs.hour_index`).
    profile : SpeedProfile
    drag : DragLinearTraction
    heater : numpy.ndarray (L,) bool
        The leg's block has a heater.
    aux_kwh : numpy.ndarray (L,) [kWh]
    per_leg : dict of str to numpy.ndarray (L,)
        ``ta, tb, rc, rd`` (traction / regen ``= a + b k``), ``alpha = ta - rc + aux``,
        ``beta = tb - rd``, ``vol`` ventilation volume [m^3/h], ``c`` occupant gain [kW],
        ``t`` duration [h], ``tf`` fuel per delivered kW [L/kW].
    """

    hour: np.ndarray
    profile: SpeedProfile
    drag: DragLinearTraction
    heater: np.ndarray
    aux_kwh: np.ndarray
    per_leg: dict[str, np.ndarray]


def leg_constants(
    tt: Timetable, weather: DayWeather, params: Parameters, heater: np.ndarray, k_max: float
) -> LegConstants:
    """:class:`LegConstants` of ``tt``'s legs for drag constants up to ``k_max`` [kg/m]."""
    h = hour_index(tt.leg_depart_s, weather, "leg")
    profile = leg_profile(tt, params)
    lin = drag_linear_traction(profile, params, k_max)
    t_s = tt.leg_duration_s + tt.leg_dwell_s
    t_h = t_s / 3600.0
    rev = ~tt.leg_is_deadhead
    stops = np.divide(3600.0, t_s, out=np.zeros_like(t_s), where=rev & (t_s > 0.0))
    occ = np.where(rev, params.occupants, params.layover_occupants)
    vol = params.infiltration_base_ach * cabin_volume_m3(params) + (
        params.door_exchange_m3_per_stop * stops
    )
    aux = params.aux_power_kw * t_h
    return LegConstants(
        hour=h, profile=profile, drag=lin, heater=heater[tt.leg_block], aux_kwh=aux,
        per_leg={
            "ta": lin.traction_a_kwh, "tb": lin.traction_b, "rc": lin.regen_c_kwh,
            "rd": lin.regen_d, "alpha": lin.traction_a_kwh - lin.regen_c_kwh + aux,
            "beta": lin.traction_b - lin.regen_d, "vol": vol,
            "c": occ * params.occupant_sensible_w / 1000.0, "t": t_h,
            "tf": t_h / (params.ffh_efficiency * params.fuel_lhv_kwh_per_l),
        },
    )  # fmt: skip
