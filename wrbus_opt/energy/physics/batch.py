"""The float32 batched leg energy: many (forecast offset, member) realisations of one day.

:func:`leg_energy_batch` evaluates :func:`~wrbus_opt.energy.physics.legs.leg_energy` elementwise
over ``(R, L)`` realisations x legs in float32 (legs) from the per-hour tables of
:mod:`wrbus_opt.energy.physics.tables` and the per-leg constants of
:mod:`wrbus_opt.energy.physics.leg_constants`; layovers through the reference's own
:func:`~wrbus_opt.energy.physics.legs.layover_energy` (float64, bit-identical). Legs agree with the
reference within float32 rounding (tests/energy/test_legs.py, tests/energy/test_energy_reference.py).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from scipy.special import ndtr

from wrbus_opt.energy.physics.leg_constants import LegConstants, leg_constants, subset_profile
from wrbus_opt.energy.physics.legs import DayWeather, check_policy, fleet_heaters, layover_energy
from wrbus_opt.energy.physics.model import EnergyModel
from wrbus_opt.energy.physics.tables import NDTR_SATURATION, check_realisations, day_tables
from wrbus_opt.energy.physics.traction import traction_energy
from wrbus_opt.energy.timetable import Timetable

if TYPE_CHECKING:
    from wrbus_opt.parameters import Parameters

#: Target number of (draw, leg) elements per cache-resident chunk of the batched path.
BATCH_CHUNK_ELEMENTS = 65_536


@dataclass(frozen=True, eq=False)
class LegEnergyBatch:
    """Energy of every leg and layover at ``R`` weather realisations of one day.

    Leg arrays are ``(R, L)`` float32 (row ``r`` = realisation ``r``), layover arrays
    ``(R, K)`` float64; the fields mean the same as in
    :class:`~wrbus_opt.energy.physics.legs.LegEnergy`.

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


def leg_energy_batch(
    tt: Timetable,
    weather: DayWeather,
    params: Parameters,
    model: EnergyModel,
    heater: np.ndarray,
    buffer: np.ndarray,
    temp_offset_c: np.ndarray,
    member: np.ndarray,
    legs: np.ndarray | None = None,
) -> LegEnergyBatch:
    """:func:`~wrbus_opt.energy.physics.legs.leg_energy` at ``R`` (offset, member) pairs of one day,
    vectorised.

    Parameters
    ----------
    tt, weather, params, model, heater, buffer
        As in :func:`~wrbus_opt.energy.physics.legs.leg_energy`.
    temp_offset_c : numpy.ndarray (R,) [K]
        Fleet-wide offset of each realisation.
    member : numpy.ndarray (R,) int
        Ensemble member of each realisation; ``-1`` = ensemble mean/variance (``None`` of
        :func:`~wrbus_opt.energy.physics.legs.leg_energy`).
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
    ``k`` (:func:`~wrbus_opt.energy.physics.leg_constants.drag_linear_traction`; general formula for
    the few legs where it is not) and the cabin demand of eq. ``hvac_demand`` is ``[UA dT +
    rho c_p dT (ACH V + V_door n) / 3600 - N q_occ]_+``, affine in the per-leg ventilation
    volume. Legs are processed in chunks of
    about :data:`BATCH_CHUNK_ELEMENTS` (draw, leg) pairs so temporaries stay in cache.
    """
    heater, buffer = check_policy(tt, heater, buffer)
    heater = fleet_heaters(heater, params)
    offs, members = check_realisations(temp_offset_c, member)
    temp_rh, tabs64, with_sd = day_tables(weather, params, model, offs, members)
    const = leg_constants(tt, weather, params, heater, float(tabs64["k"].max()))
    sel = np.arange(len(tt.leg_block)) if legs is None else np.asarray(legs, dtype=np.int64)
    return batch_legs(tt, weather, params, heater, buffer, offs, members, temp_rh, tabs64,
                       with_sd, const, sel)  # fmt: skip


def batch_legs(
    tt: Timetable,
    weather: DayWeather,
    params: Parameters,
    heater: np.ndarray,
    buffer: np.ndarray,
    offs: np.ndarray,
    members: np.ndarray,
    temp_rh: np.ndarray,
    tabs64: dict[str, np.ndarray],
    with_sd: bool,
    const: LegConstants,
    sel: np.ndarray,
) -> LegEnergyBatch:
    """Elementwise float32 evaluation of legs ``sel`` from precomputed tables and leg
    constants (the core of :func:`leg_energy_batch`, also used by the affine path and the
    trip moments for their non-affine / non-drag-linear legs)."""
    n_r = len(offs)
    f32 = np.float32
    tabs = {name: np.ascontiguousarray(v, dtype=f32) for name, v in tabs64.items()}
    n_l = len(sel)
    h, leg_heater = const.hour[sel], const.heater[sel]
    per_leg = {name: v[sel].astype(f32) for name, v in const.per_leg.items()}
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
    nonlin = np.flatnonzero(~const.drag.linear[sel])
    if nonlin.size:
        g = sel[nonlin]
        tr = traction_energy(tt.leg_distance_km[g], tt.leg_duration_s[g], temp_rh[:, h[nonlin]],
                             params, subset_profile(const.profile, g))  # fmt: skip
        out["traction_kwh"][:, nonlin] = tr.traction_kwh
        out["regen_kwh"][:, nonlin] = tr.regen_kwh
        tot = tr.traction_kwh + out["cabin_kwh"][:, nonlin] + const.aux_kwh[g] - tr.regen_kwh
        out["total_kwh"][:, nonlin] = np.maximum(tot, 0.0)
    lay_kwh, lay_sd, lay_fuel = layover_energy(tt, weather, params, heater, buffer, temp_rh,
                                               tabs64["f"], tabs64["sd"])  # fmt: skip
    return LegEnergyBatch(
        **out,
        aux_kwh=const.aux_kwh[sel],
        lay_kwh=lay_kwh,
        lay_sd_kwh=lay_sd,
        lay_fuel_l=lay_fuel,
        temp_offset_c=offs,
        member=members,
    )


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
