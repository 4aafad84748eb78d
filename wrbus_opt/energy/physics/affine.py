"""The batched leg energy in factored form: per-leg coefficients times per-hour tables.

:func:`leg_energy_affine` returns :class:`AffineLegEnergy`: each leg whose every field is
affine in a few per-(hour, realisation) tables for all of a day's realisations (no branch
point crossed) is kept as coefficients; the others (``fallback``) are evaluated by the float32
batch (:func:`~wrbus_opt.energy.physics.batch.batch_legs`). The leg-level scenario generator with
forecast offsets (``wrbus_opt.scenarios``, ``realised=False``: ``wrbus simulate --plan P
--forecast-error``) draws from it. Values agree with
:func:`~wrbus_opt.energy.physics.batch.leg_energy_batch` within float32 rounding (tests/energy/test_legs.py).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from wrbus_opt.energy.physics.batch import LegEnergyBatch, batch_legs
from wrbus_opt.energy.physics.leg_constants import leg_constants
from wrbus_opt.energy.physics.legs import DayWeather, check_policy, fleet_heaters
from wrbus_opt.energy.physics.model import EnergyModel
from wrbus_opt.energy.physics.tables import NDTR_SATURATION, check_realisations, day_tables
from wrbus_opt.energy.timetable import Timetable

if TYPE_CHECKING:
    from wrbus_opt.parameters import Parameters

#: Column order of the per-hour tables of :class:`AffineLegEnergy`.
AFFINE_TABLES = ("one", "k", "ga", "gb", "g", "icop", "fa", "fb", "f", "sa", "sb", "sdf")

#: Fields of :class:`AffineLegEnergy` (names of :class:`~wrbus_opt.energy.physics.batch.LegEnergyBatch` leg arrays).
AFFINE_FIELDS = ("traction_kwh", "regen_kwh", "cabin_kwh", "cabin_sd_kwh", "fuel_l", "total_kwh")

#: Relative margin by which a leg must clear a branch point (heater capacity, zero demand,
#: zero total) for all realisations to use the affine form.
AFFINE_MARGIN = 1e-4


@dataclass(frozen=True, eq=False)
class AffineLegEnergy:
    """:class:`~wrbus_opt.energy.physics.batch.LegEnergyBatch` in factored form: per leg, each field is affine in a few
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
    params: Parameters,
    model: EnergyModel,
    heater: np.ndarray,
    buffer: np.ndarray,
    temp_offset_c: np.ndarray,
    member: np.ndarray,
) -> AffineLegEnergy:
    """:func:`~wrbus_opt.energy.physics.batch.leg_energy_batch` in factored form (same arguments; see :class:`AffineLegEnergy`).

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
    with :func:`~wrbus_opt.energy.physics.batch.leg_energy_batch` within float32 rounding.
    """
    heater, buffer = check_policy(tt, heater, buffer)
    heater = fleet_heaters(heater, params)
    offs, members = check_realisations(temp_offset_c, member)
    temp_rh, tabs64, with_sd = day_tables(weather, params, model, offs, members)
    const = leg_constants(tt, weather, params, heater, float(tabs64["k"].max()))
    h, pl, heat_leg = const.hour, const.per_leg, const.heater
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
        const.drag.linear & pos & (~heat_leg | heat_ok)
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
    tot[:, j["one"]] += const.aux_kwh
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
    fb = batch_legs(tt, weather, params, heater, buffer, offs, members, temp_rh, tabs64,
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
        aux_kwh=const.aux_kwh,
    )
