"""Trip moments of the leg-energy draws: the kernel's sufficient statistic (formulations/trips.md).

The scenario generator draws leg ``i`` of a scenario as ``E_i = max(0, mu_i + k sd_i z_i +
cv T_i y_i)`` with ``z_i, y_i`` independent standard normals (``wrbus_opt.scenarios``). The
kernel's failure test reads only trip sums ``E_k = sum_{i in k} E_i``; without the truncation
at zero that sum is exactly normal with

    M_k = sum_i mu_i                      (eq. trip_mean)
    V_k = sum_i (k sd_i)^2 + (cv T_i)^2    (eq. trip_var)

given the scenario's forecast offset and ensemble member. :func:`trip_moments` computes
``(M_k, V_k)`` and each block's heater fuel for ``R`` weather realisations of one day in one
fused pass over (leg, realisation) pairs (``numba``; float64, the arithmetic of
:func:`~wrbus_opt.energy.legs.leg_energy`) without forming any ``(L, R)`` array.
:func:`truncation_mass_kwh` bounds what the truncation at zero adds to a trip.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit

from wrbus_opt.energy.legs import (
    NDTR_SATURATION,
    DayWeather,
    _batch_core,
    _leg_constants,
    check_policy,
    fleet_heaters,
)

_SQRT1_2 = 1.0 / math.sqrt(2.0)


@dataclass(frozen=True, eq=False)
class DayTables:
    """Per (hour, realisation) tables of one day (:func:`~wrbus_opt.energy.legs.day_tables`).

    Attributes
    ----------
    temp_offset_c : numpy.ndarray (R,) [K]
    member : numpy.ndarray (R,) int
    temp_rh : numpy.ndarray (R, H) [degC]
    tabs : dict of str to numpy.ndarray (R, H) float64
        ``k, a, b, f, icop, g, sd, sdf`` (see ``day_tables``).
    with_sd : bool
        Any factor sd is positive.
    """

    temp_offset_c: np.ndarray
    member: np.ndarray
    temp_rh: np.ndarray
    tabs: dict[str, np.ndarray]
    with_sd: bool

    @property
    def n_realisations(self) -> int:
        return len(self.temp_offset_c)

    def rows(self, r0: int, r1: int) -> DayTables:
        """The tables of realisations ``r0 .. r1 - 1``."""
        return DayTables(self.temp_offset_c[r0:r1], self.member[r0:r1], self.temp_rh[r0:r1],
                         {k: v[r0:r1] for k, v in self.tabs.items()}, self.with_sd)  # fmt: skip


def _check_tables(tables: DayTables, weather: DayWeather, what: str) -> None:
    """The compiled loops index the tables by the weather's hours: their shapes must agree."""
    from wrbus_opt.errors import InputError

    shape = np.shape(tables.tabs["k"])
    if len(shape) != 2 or shape[1] != weather.hours or shape[0] != tables.n_realisations:
        raise InputError(what, "tables", f"expected (R, {weather.hours}) tables of this day's "
                         f"weather, got {shape}")  # fmt: skip


def make_day_tables(
    weather: DayWeather, params: Any, model: Any, temp_offset_c: np.ndarray, member: np.ndarray
) -> DayTables:
    """:class:`DayTables` of the realisations ``(temp_offset_c[r], member[r])``."""
    from wrbus_opt.energy.legs import check_realisations, day_tables

    offs, members = check_realisations(temp_offset_c, member)
    temp_rh, tabs, with_sd = day_tables(weather, params, model, offs, members)
    return DayTables(offs, members, temp_rh, tabs, with_sd)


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


@njit(cache=True, nogil=True, inline="always")
def _cabin_point(qn, f, icop, g, sd, sdf, is_heat, cap, par, with_sd, sat):
    """Electric cabin power, heater-delivered heat and the power's sd at one (hour,
    realisation) for a nominal demand ``qn`` [kW] (``_cabin`` of legs.py, per unit time).

    Returns ``(electric_kw, delivered_kw, sd_kw)``: with a heater ``D = min(Q, cap)``,
    electric ``(Q - D) / COP + P_par [Q > 0]``; without, ``Q / COP``; sd ``sd_f Q_nom / COP``,
    times the smoothed slope ``Phi((Q - cap) / sd_Q)`` with a heater (0 or 1 beyond
    ``|z| >= sat``).
    """
    q = f * qn
    if is_heat:
        d = q if q < cap else cap
        e = (q - d) * icop
        if q > 0.0:
            e += par
    else:
        d = 0.0
        e = qn * g
    s = 0.0
    if with_sd:
        s = sdf * qn
        if is_heat:
            sdq = sd * qn
            if sdq > 0.0:
                z = (q - cap) / sdq
                if z <= -sat:
                    s = 0.0
                elif z < sat:
                    s *= 0.5 * math.erfc(-z * _SQRT1_2)
            elif q < cap:
                s = 0.0
    return e, d, s


@njit(cache=True, nogil=True)
def _moments_kernel(  # noqa: PLR0913 - flat arrays for the compiled loop
    tk, ta_, tb_, tf_, ticop, tg, tsd, tsdf,  # (H, R) tables
    hour, heat, use, c_ta, c_tb, c_alpha, c_beta, vol, occ_kw, t_h, tf,
    leg_trip, leg_block, cap, par, with_sd, k2, cv2, sat,
    mean, var, fuel,
):  # fmt: skip
    n_r = tk.shape[1]
    for i in range(hour.shape[0]):
        if not use[i]:
            continue
        h = hour[i]
        j = leg_trip[i]
        b = leg_block[i]
        is_heat = heat[i]
        for r in range(n_r):
            k = tk[h, r]
            qn = ta_[h, r] + tb_[h, r] * vol[i] - occ_kw[i]  # eq. hvac_demand, [.]_+
            if qn < 0.0:
                qn = 0.0
            cab, d, s = _cabin_point(qn, tf_[h, r], ticop[h, r], tg[h, r], tsd[h, r],
                                     tsdf[h, r], is_heat, cap, par, with_sd, sat)  # fmt: skip
            if is_heat:
                fuel[b, r] += d * tf[i]
            tot = c_alpha[i] + c_beta[i] * k + cab * t_h[i]
            if tot < 0.0:
                tot = 0.0
            trac = c_ta[i] + c_tb[i] * k
            s2 = cv2 * trac * trac
            if with_sd:
                s *= t_h[i]
                s2 += k2 * s * s
            mean[j, r] += tot
            var[j, r] += s2


def trip_moments(
    tt: Any,
    weather: DayWeather,
    params: Any,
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
        Of the day's realisations (:func:`make_day_tables`).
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
    _check_tables(tables, weather, "trip_moments")
    tabs = tables.tabs
    const = _leg_constants(tt, weather, params, heater, float(tabs["k"].max()))
    pl = const["per_leg"]
    lin = np.asarray(const["lin"].linear, dtype=bool)
    n_r, n_k, n_b = tables.n_realisations, len(tt.trip_block), len(tt.block_ids)
    mean = np.zeros((n_k, n_r))
    var = np.zeros((n_k, n_r))
    fuel = np.zeros((n_b, n_r))
    k2, cv2 = float(leg_noise_scale) ** 2, float(traction_cv) ** 2
    ht = {name: np.ascontiguousarray(tabs[name].T) for name in
          ("k", "a", "b", "f", "icop", "g", "sd", "sdf")}  # fmt: skip
    _moments_kernel(
        ht["k"], ht["a"], ht["b"], ht["f"], ht["icop"], ht["g"], ht["sd"], ht["sdf"],
        np.asarray(const["h"], np.int64), np.asarray(const["heater"], bool), lin,
        pl["ta"], pl["tb"], pl["alpha"], pl["beta"], pl["vol"], pl["c"], pl["t"], pl["tf"],
        np.asarray(tt.leg_trip, np.int64), np.asarray(tt.leg_block, np.int64),
        float(params.ffh_efficiency * params.ffh_thermal_kw), float(params.ffh_parasitic_kw),
        bool(tables.with_sd), k2, cv2, float(NDTR_SATURATION), mean, var, fuel,
    )  # fmt: skip
    nonlin = np.flatnonzero(~lin)
    if nonlin.size:
        be = _batch_core(tt, weather, params, heater, np.ones(n_b), tables.temp_offset_c,
                         tables.member, tables.temp_rh, tabs, tables.with_sd, const, nonlin)  # fmt: skip
        trips = np.asarray(tt.leg_trip)[nonlin]
        s2 = k2 * be.cabin_sd_kwh.astype(float) ** 2 + cv2 * be.traction_kwh.astype(float) ** 2
        np.add.at(mean, trips, be.total_kwh.T.astype(float))
        np.add.at(var, trips, s2.T)
        np.add.at(fuel, np.asarray(tt.leg_block)[nonlin], be.fuel_l.T.astype(float))
    return TripMoments(mean_kwh=mean, var_kwh2=var, fuel_l=fuel)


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


@njit(cache=True, nogil=True)
def _layover_kernel(  # noqa: PLR0913 - flat arrays for the compiled loop
    ta_, tb_, tf_, ticop, tg, tsd, tsdf,  # (H, R) tables
    hour, heat, lay_h, vol, occ_kw, inv_eff_lhv, aux_kw, trip_block, cap, par, with_sd, k,
    sat, w, out, fuel,
):  # fmt: skip
    n_r = ta_.shape[1]
    for j in range(hour.shape[0]):
        hrs = lay_h[j]
        if hrs == 0.0:  # no layover after this trip (or zero length): nothing is drawn
            for r in range(n_r):
                out[j, r] = 0.0
            continue
        h = hour[j]
        b = trip_block[j]
        is_heat = heat[j]
        for r in range(n_r):
            qn = ta_[h, r] + tb_[h, r] * vol - occ_kw  # eq. hvac_demand, doors closed
            if qn < 0.0:
                qn = 0.0
            e, d, s = _cabin_point(qn, tf_[h, r], ticop[h, r], tg[h, r], tsd[h, r],
                                   tsdf[h, r], is_heat, cap, par, with_sd, sat)  # fmt: skip
            if is_heat:
                fuel[b, r] += d * inv_eff_lhv * hrs
            mu = e * hrs + aux_kw * hrs
            x = mu + k * (s * hrs) * w[j, r]
            out[j, r] = x if x > 0.0 else 0.0


def layover_draws(
    tt: Any,
    weather: DayWeather,
    params: Any,
    heater: np.ndarray,
    buffer: np.ndarray,
    tables: DayTables,
    leg_noise_scale: float,
    w: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Drawn layover energies ``(K, R)`` [kWh] and each block's layover fuel ``(B, R)`` [L].

    ``max(0, mu_k + k sd_k W_k)`` with ``mu_k, sd_k`` the layover's electric energy and its sd
    (the arithmetic of :func:`~wrbus_opt.energy.legs.leg_energy`'s layovers: doors closed,
    ``layover_occupants`` aboard, lengthened by ``(buffer - 1) trip_running_s``) at each
    realisation of ``tables``; ``w`` ``(K, R)`` standard normals. One fused compiled pass.
    """
    from wrbus_opt.energy.cabin import LAYOVER_OCCUPANTS, cabin_volume_m3
    from wrbus_opt.energy.legs import _hour_index

    heater, buffer = check_policy(tt, heater, buffer)
    heater = fleet_heaters(heater, params)
    _check_tables(tables, weather, "layover_draws")
    occ_lay = getattr(params, "layover_occupants", LAYOVER_OCCUPANTS)
    lay = np.asarray(tt.lay_after_trip, dtype=bool)
    trip_block = np.asarray(tt.trip_block, dtype=np.int64)
    lay_s = np.where(lay, tt.lay_duration_s + (buffer[trip_block] - 1.0) * tt.trip_running_s, 0.0)
    hl = np.where(lay, _hour_index(np.where(lay, tt.lay_start_s, 0.0), weather, "layover"), 0)
    tabs = tables.tabs
    ht = {name: np.ascontiguousarray(tabs[name].T) for name in
          ("a", "b", "f", "icop", "g", "sd", "sdf")}  # fmt: skip
    n_k, n_r = len(trip_block), tables.n_realisations
    out = np.empty((n_k, n_r))
    fuel = np.zeros((len(tt.block_ids), n_r))
    w = np.ascontiguousarray(w, dtype=np.float64)
    if w.shape != (n_k, n_r):
        raise ValueError(f"w must be (K, R) = {(n_k, n_r)}, got {w.shape}")
    _layover_kernel(
        ht["a"], ht["b"], ht["f"], ht["icop"], ht["g"], ht["sd"], ht["sdf"],
        np.asarray(hl, np.int64), np.asarray(heater[trip_block], bool),
        np.ascontiguousarray(lay_s / 3600.0),
        float(params.infiltration_base_ach * cabin_volume_m3(params)),
        float(occ_lay * params.occupant_sensible_w / 1000.0),
        float(1.0 / (params.ffh_efficiency * params.fuel_lhv_kwh_per_l)),
        float(params.aux_power_kw), trip_block,
        float(params.ffh_efficiency * params.ffh_thermal_kw), float(params.ffh_parasitic_kw),
        bool(tables.with_sd), float(leg_noise_scale), float(NDTR_SATURATION), w, out, fuel,
    )  # fmt: skip
    return out, fuel
