"""Lumped cabin heating: thermal demand, heat-pump COP and the electric / fuel split.

Paper eqs. ``hvac_demand``, ``cop`` and ``hvac_energy``. All functions are NumPy-vectorised
and broadcast over their array arguments. :func:`cabin_heat_balance_kw` uses arithmetic only,
so it also evaluates on CasADi symbols (used by :mod:`wrbus_opt.energy.physics.fit`).

The fuel-fired heater (FFH) is *modulating*: it delivers ``min(Q, eta_ffh P_ffh)`` while there
is a demand and draws its parasitic load only while it runs (``Q > 0``). The paper's eq.
``hvac_energy`` charges the parasitic load whenever the heater is deployed; the two agree
whenever there is a heating demand, which is every hour of a cold wave.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from wrbus_opt.energy.physics.traction import air_density_kg_m3
from wrbus_opt.parameters import HEATER_RESISTIVE

if TYPE_CHECKING:
    from wrbus_opt.parameters import Parameters


def cabin_volume_m3(params: Parameters) -> float:
    """Cabin air volume ``length x width x height`` [m3]."""
    return params.cabin_length_m * params.cabin_width_m * params.cabin_height_m


def infiltration_kg_s(
    temp_c: np.ndarray | float,
    params: Parameters,
    stops_per_hour: np.ndarray | float,
    base_ach: np.ndarray | float | None = None,
) -> np.ndarray:
    """Outdoor-air mass flow into the cabin [kg/s].

    Parameters
    ----------
    temp_c : numpy.ndarray [degC]
        Outdoor temperature (sets the density of the infiltrating air).
    params : Parameters
        ``cabin_length_m``, ``cabin_width_m``, ``cabin_height_m``, ``infiltration_base_ach``,
        ``door_exchange_m3_per_stop``, ``air_pressure_pa``.
    stops_per_hour : numpy.ndarray [1/h]
        Door-opening cycles per hour.
    base_ach : numpy.ndarray or float or None [1/h]
        Override of ``infiltration_base_ach`` (for fitting).

    Returns
    -------
    numpy.ndarray [kg/s]
        ``m_dot = rho (ACH V + V_door n_stops) / 3600``.
    """
    ach = params.infiltration_base_ach if base_ach is None else base_ach
    volume_m3_h = ach * cabin_volume_m3(params) + params.door_exchange_m3_per_stop * np.asarray(
        stops_per_hour, dtype=float
    )
    return air_density_kg_m3(temp_c, params.air_pressure_pa) * volume_m3_h / 3600.0


def cabin_heat_balance_kw(
    temp_c: Any,
    setpoint_c: Any,
    ua_kw_per_k: Any,
    m_dot_kg_s: Any,
    cp_kj_per_kg_k: Any,
    occupants: Any,
    q_occ_w: Any,
) -> Any:
    """Signed steady heat balance before clipping [kW] (losses minus occupant gains).

    ``UA (T_set - T) + m_dot c_p (T_set - T) - N q_occ``; arithmetic only (NumPy or CasADi).
    """
    dt_k = setpoint_c - temp_c
    return ua_kw_per_k * dt_k + m_dot_kg_s * cp_kj_per_kg_k * dt_k - occupants * q_occ_w / 1000.0


def cabin_heat_demand_kw(
    temp_c: np.ndarray | float,
    setpoint_c: float,
    ua_kw_per_k: np.ndarray | float,
    m_dot_kg_s: np.ndarray | float,
    cp_kj_per_kg_k: float,
    occupants: np.ndarray | float,
    q_occ_w: np.ndarray | float,
) -> np.ndarray:
    """Cabin heating demand (paper eq. ``hvac_demand``).

    Parameters
    ----------
    temp_c : numpy.ndarray [degC]
        Ambient temperature ``T_h``.
    setpoint_c : float [degC]
        ``T_set``.
    ua_kw_per_k : float [kW/K]
        Envelope conductance ``UA``.
    m_dot_kg_s : numpy.ndarray [kg/s]
        Infiltration mass flow (:func:`infiltration_kg_s`).
    cp_kj_per_kg_k : float [kJ/(kg K)]
    occupants : numpy.ndarray [-]
        ``N_h``.
    q_occ_w : float [W]
        Sensible gain per occupant.

    Returns
    -------
    numpy.ndarray [kW]
        ``Q_dem = [UA dT + m_dot c_p dT - N q_occ]_+`` with ``dT = T_set - T``.
    """
    balance = cabin_heat_balance_kw(
        np.asarray(temp_c, dtype=float),
        setpoint_c,
        ua_kw_per_k,
        np.asarray(m_dot_kg_s, dtype=float),
        cp_kj_per_kg_k,
        np.asarray(occupants, dtype=float),
        q_occ_w,
    )
    return np.maximum(balance, 0.0)


def cabin_demand_kw(
    temp_c: np.ndarray | float,
    params: Parameters,
    stops_per_hour: np.ndarray | float,
    occupants: np.ndarray | float,
) -> np.ndarray:
    """:func:`cabin_heat_demand_kw` with every constant taken from the catalogue [kW]."""
    m_dot = infiltration_kg_s(temp_c, params, stops_per_hour)
    return cabin_heat_demand_kw(
        temp_c,
        params.cabin_setpoint_c,
        params.cabin_ua_kw_per_k,
        m_dot,
        params.air_cp_kj_per_kg_k,
        occupants,
        params.occupant_sensible_w,
    )


def cop(
    temp_c: np.ndarray | float,
    cop_ref: float,
    cop_ref_temp_c: float,
    cop_slope_per_k: float,
    cop_min: float,
) -> np.ndarray:
    """Heat-pump coefficient of performance (paper eq. ``cop``).

    Parameters
    ----------
    temp_c : numpy.ndarray [degC]
    cop_ref : float [-]
        ``COP_ref`` at and above ``T_ref``.
    cop_ref_temp_c : float [degC]
        ``T_ref``.
    cop_slope_per_k : float [1/K]
        ``kappa``.
    cop_min : float [-]
        ``COP_min`` (resistive back-up).

    Returns
    -------
    numpy.ndarray [-]
        ``max(COP_min, COP_ref - kappa [T_ref - T]_+)``.
    """
    below_k = np.maximum(cop_ref_temp_c - np.asarray(temp_c, dtype=float), 0.0)
    return np.maximum(cop_min, cop_ref - cop_slope_per_k * below_k)




def cop_from_params(temp_c: np.ndarray | float, params: Parameters) -> np.ndarray:
    """:func:`cop` with the catalogue's ``cop_ref``, ``cop_ref_temp_c``, ``cop_slope_per_k``,
    ``cop_min``; 1 everywhere when ``cabin_heater_mode`` is :data:`HEATER_RESISTIVE`."""
    if int(params.cabin_heater_mode) == HEATER_RESISTIVE:
        return np.ones_like(np.asarray(temp_c, dtype=float))
    return cop(
        temp_c, params.cop_ref, params.cop_ref_temp_c, params.cop_slope_per_k, params.cop_min
    )


@dataclass(frozen=True)
class CabinPower:
    """Electric and fuel rates of cabin heating (arrays broadcast from the inputs).

    Attributes
    ----------
    electric_kw : numpy.ndarray [kW]
        Heat-pump electric power plus heater parasitic.
    fuel_l_per_h : numpy.ndarray [L/h]
        Heater fuel rate.
    heater_kw : numpy.ndarray [kW]
        Heat delivered by the fuel-fired heater.
    cop : numpy.ndarray [-]
        Heat-pump COP at the ambient temperature.
    """

    electric_kw: np.ndarray
    fuel_l_per_h: np.ndarray
    heater_kw: np.ndarray
    cop: np.ndarray


def cabin_power(
    q_dem_kw: np.ndarray | float,
    temp_c: np.ndarray | float,
    heater_on: np.ndarray | bool,
    params: Parameters,
) -> CabinPower:
    """Split a thermal demand into heat pump, fuel-fired heater and parasitic load
    (paper eq. ``hvac_energy``, modulating heater).

    Parameters
    ----------
    q_dem_kw : numpy.ndarray [kW]
        Thermal demand ``Q`` (>= 0).
    temp_c : numpy.ndarray [degC]
        Ambient temperature (for the COP).
    heater_on : numpy.ndarray of bool
        Heater fitted and deployed (``u``).
    params : Parameters
        COP parameters, ``ffh_thermal_kw``, ``ffh_efficiency``, ``ffh_parasitic_kw``,
        ``fuel_lhv_kwh_per_l``.

    Returns
    -------
    CabinPower

    Notes
    -----
    Delivered heat ``D = u min(Q, eta_ffh P_ffh)``; fuel ``D / (eta_ffh LHV)`` [L/h];
    electric ``(Q - D) / COP(T) + P_par u [Q > 0]``. Deploying the heater changes the
    electric power by ``P_par - D / COP``: it never raises electric power exactly when
    ``P_par <= min(Q, eta_ffh P_ffh) / COP(T)`` (or ``Q == 0``).
    """
    q = np.asarray(q_dem_kw, dtype=float)
    u = np.asarray(heater_on, dtype=bool)
    c = cop_from_params(temp_c, params)
    delivered = np.where(u, np.minimum(q, params.ffh_efficiency * params.ffh_thermal_kw), 0.0)
    running = u & (q > 0.0)
    electric = (q - delivered) / c + np.where(running, params.ffh_parasitic_kw, 0.0)
    fuel = delivered / (params.ffh_efficiency * params.fuel_lhv_kwh_per_l)
    return CabinPower(electric_kw=electric, fuel_l_per_h=fuel, heater_kw=delivered, cop=c)


def cabin_electric_kw(
    q_dem_kw: np.ndarray | float,
    temp_c: np.ndarray | float,
    heater_on: np.ndarray | bool,
    params: Parameters,
) -> np.ndarray:
    """Electric cabin-heating power [kW]: ``cabin_power(...).electric_kw``."""
    return cabin_power(q_dem_kw, temp_c, heater_on, params).electric_kw
