"""Trip moments of the leg-energy draws: the kernel's sufficient statistic (formulations/trips.md).

The scenario generator draws leg ``i`` of a scenario as ``E_i = max(0, mu_i + k sd_i z_i +
cv T_i y_i)`` with ``z_i, y_i`` independent standard normals (``wrbus_opt.scenarios``). The
kernel's failure test reads only trip sums ``E_k = sum_{i in k} E_i``; without the truncation
at zero that sum is exactly normal with

    M_k = sum_i mu_i                      (eq. trip_mean)
    V_k = sum_i (k sd_i)^2 + (cv T_i)^2    (eq. trip_var)

given the scenario's forecast offset and ensemble member. :func:`trip_moments` computes
``(M_k, V_k)`` and each block's heater fuel for ``R`` weather realisations of one day in one
fused pass over (leg, realisation) pairs (the compiled loops of :mod:`wrbus_opt.energy.physics.kernels`;
float64, the arithmetic of :func:`~wrbus_opt.energy.physics.legs.leg_energy`) without forming any
``(L, R)`` array (the layovers: :func:`wrbus_opt.scenarios.trip_draws.layover_draws`).
:func:`truncation_mass_kwh` bounds what the truncation at zero adds to a trip.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from wrbus_opt.energy.physics.batch import batch_legs
from wrbus_opt.energy.physics.cabin_states import cabin_states, state_moments, states_pay
from wrbus_opt.energy.physics.kernels import moments_kernel
from wrbus_opt.energy.physics.leg_constants import leg_constants
from wrbus_opt.energy.physics.legs import DayWeather, check_policy, fleet_heaters
from wrbus_opt.energy.physics.tables import NDTR_SATURATION, DayTables, check_tables

if TYPE_CHECKING:
    from wrbus_opt.energy.timetable import Timetable
    from wrbus_opt.parameters import Parameters


@dataclass(frozen=True, eq=False)
class TripMoments:
    """Moments of the trip energies of ``R`` realisations of one day.

    Attributes
    ----------
    mean_kwh : numpy.ndarray (K, R) float64 [kWh]
        ``M_k`` (eq. trip_mean): sum of the trip's leg means ``mu_i`` (each ``>= 0``).
    var_kwh2 : numpy.ndarray (K, R) float64 [kWh^2]
        ``V_k`` (eq. trip_var).
    fuel_l : numpy.ndarray (B, R) float64 [L]
        Heater fuel of each block's legs (not noised).
    """

    mean_kwh: np.ndarray
    var_kwh2: np.ndarray
    fuel_l: np.ndarray


def trip_moments(
    tt: Timetable,
    weather: DayWeather,
    params: Parameters,
    heater: np.ndarray,
    tables: DayTables,
    leg_noise_scale: float,
    traction_cv: float,
) -> TripMoments:
    """``(M_k, V_k)`` of every trip and each block's fuel at the realisations of ``tables``.

    Parameters
    ----------
    tt : Timetable
    weather : DayWeather
    params : Parameters
    heater : numpy.ndarray (B,) bool
    tables : DayTables
        Of the day's realisations (:func:`~wrbus_opt.energy.physics.tables.make_day_tables`).
    leg_noise_scale, traction_cv : float [1]
        ``k`` and ``cv`` of the leg noise (``ScenarioSpec.leg_noise_scale``,
        ``params.traction_cv``).

    Notes
    -----
    Legs whose traction is drag-linear (nearly all) go through the compiled loop; the others
    through the elementwise batch path (float32, general traction formula), summed into the
    same trips. The result does not depend on how the timetable's blocks are chunked.
    """
    heater, _ = check_policy(tt, heater, np.ones(len(tt.block_ids)))
    heater = fleet_heaters(heater, params)
    check_tables(tables, weather, "trip_moments")
    tabs = tables.tabs
    const = leg_constants(tt, weather, params, heater, float(tabs["k"].max()))
    pl = const.per_leg
    lin = np.asarray(const.drag.linear, dtype=bool)
    n_r, n_k, n_b = tables.n_realisations, len(tt.trip_block), len(tt.block_ids)
    mean = np.zeros((n_k, n_r))
    var = np.zeros((n_k, n_r))
    fuel = np.zeros((n_b, n_r))
    k2, cv2 = float(leg_noise_scale) ** 2, float(traction_cv) ** 2
    ht = {name: np.ascontiguousarray(tabs[name].T) for name in
          ("k", "a", "b", "f", "icop", "g", "sd", "sdf")}  # fmt: skip
    cap, par = float(params.ffh_efficiency * params.ffh_thermal_kw), float(params.ffh_parasitic_kw)
    states = cabin_states(const.hour, pl["vol"], pl["c"], const.heater, lin)
    if states_pay(states, int(lin.sum()), n_r):  # bit-identical, one cabin_point per state
        state_moments(ht, states, const.hour, const.heater, pl, tt.leg_trip, tt.leg_block,
                      cap, par, bool(tables.with_sd), k2, cv2, float(NDTR_SATURATION), mean,
                      var, fuel)  # fmt: skip
    else:
        _leg_moments(ht, const, lin, tt, cap, par, bool(tables.with_sd), k2, cv2, mean, var,
                     fuel)  # fmt: skip
    nonlin = np.flatnonzero(~lin)
    if nonlin.size:
        be = batch_legs(tt, weather, params, heater, np.ones(n_b), tables.temp_offset_c,
                        tables.member, tables.temp_rh, tabs, tables.with_sd, const, nonlin)  # fmt: skip
        trips = np.asarray(tt.leg_trip)[nonlin]
        s2 = k2 * be.cabin_sd_kwh.astype(float) ** 2 + cv2 * be.traction_kwh.astype(float) ** 2
        np.add.at(mean, trips, be.total_kwh.T.astype(float))
        np.add.at(var, trips, s2.T)
        np.add.at(fuel, np.asarray(tt.leg_block)[nonlin], be.fuel_l.T.astype(float))
    return TripMoments(mean_kwh=mean, var_kwh2=var, fuel_l=fuel)


def _leg_moments(ht: dict[str, np.ndarray], const: Any, lin: np.ndarray, tt: Timetable, cap: float,
                 par: float, with_sd: bool, k2: float, cv2: float, mean: np.ndarray,
                 var: np.ndarray, fuel: np.ndarray) -> None:  # fmt: skip
    """The per-leg compiled loop (:func:`~wrbus_opt.energy.physics.kernels.moments_kernel`)."""
    pl = const.per_leg
    moments_kernel(
        ht["k"], ht["a"], ht["b"], ht["f"], ht["icop"], ht["g"], ht["sd"], ht["sdf"],
        np.asarray(const.hour, np.int64), np.asarray(const.heater, bool), lin,
        pl["ta"], pl["tb"], pl["alpha"], pl["beta"], pl["vol"], pl["c"], pl["t"], pl["tf"],
        np.asarray(tt.leg_trip, np.int64), np.asarray(tt.leg_block, np.int64), cap, par,
        with_sd, k2, cv2, float(NDTR_SATURATION), mean, var, fuel,
    )  # fmt: skip


def truncation_mass_kwh(mu_kwh: np.ndarray, sd_kwh: np.ndarray) -> np.ndarray:
    """``E[max(0, -X)]`` of ``X ~ N(mu, sd^2)`` per leg [kWh]: what ``max(0, .)`` adds to it.

    ``sd phi(mu / sd) - mu Phi(-mu / sd)`` (0 where ``sd = 0`` and ``mu >= 0``). Summed over a
    trip's legs it bounds the difference between the mean of the leg-level trip sum and
    ``M_k`` of eq. trip_mean.
    """
    from scipy.special import ndtr

    mu = np.asarray(mu_kwh, dtype=float)
    sd = np.asarray(sd_kwh, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(sd > 0.0, mu / sd, np.inf)
    phi = np.exp(-0.5 * np.minimum(ratio, 40.0) ** 2) / math.sqrt(2.0 * math.pi)
    out = np.where(sd > 0.0, sd * phi - mu * ndtr(-ratio), np.maximum(-mu, 0.0))
    return np.maximum(out, 0.0)
