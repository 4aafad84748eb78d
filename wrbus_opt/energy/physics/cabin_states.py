"""Trip moments through the legs' distinct cabin states (formulations/trips.md, "Cabin
states").

In :func:`~wrbus_opt.energy.physics.kernels.moments_kernel` a leg's cabin terms at realisation ``r`` --
electric cabin power, heater-delivered heat and the power's sd
(:func:`~wrbus_opt.energy.physics.kernels.cabin_point`) -- depend on the leg only through its *cabin
state* ``u = (hour, ventilation volume, occupant gain, heater)``: the nominal demand is
``Q_n = [a(h, r) + b(h, r) vol - c]_+`` and everything else in ``cabin_point`` is read from
the hour's tables. The ventilation volume is a function of the leg's scheduled time (door
cycles per hour) and the occupant gain takes two values (revenue, deadhead), so timetables
with second- or minute-resolution times have few states: Durham's 94,150 legs have 4,949
(19x fewer), and its 6,600-block replica's 2.74 M legs the same 4,949 (its blocks are
resampled Durham blocks). The heater legs' slope ``Phi`` costs one ``erfc`` per evaluation,
about the whole cost of a (leg, realisation) pair.

:func:`state_moments` evaluates the cabin terms once per (state, realisation)
(:func:`cabin_states_kernel`) and then runs the leg loop of ``moments_kernel`` with those
values looked up (:func:`moments_from_states`). Both paths run the same compiled helpers --
:func:`~wrbus_opt.energy.physics.kernels.cabin_at` for the cabin terms,
:func:`~wrbus_opt.energy.physics.kernels.leg_moment_terms` for a leg's mean and variance,
:func:`~wrbus_opt.energy.physics.kernels.layover_draw` for a layover -- on the same operands
in the same order, so the trip means, variances, layover draws and fuel are bit-identical to
the per-leg kernels' (``tests/energy/test_cabin_states.py``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from wrbus_opt.energy.physics.kernels import cabin_at, layover_draw, leg_moment_terms

STATE_TABLE_BYTES = 1 << 28
"""Largest (state x realisation) table set :func:`state_moments` builds [bytes] (256 MiB);
beyond it, or when states are not at least :data:`MIN_LEGS_PER_STATE` times fewer than legs,
the caller runs the per-leg kernel."""

MIN_LEGS_PER_STATE = 4
"""Fewest legs per distinct cabin state for the state path to pay [1]."""


@dataclass(frozen=True, eq=False)
class CabinStates:
    """The distinct cabin states of the used legs.

    ``hour``, ``vol``, ``occ_kw``, ``heat`` ``(U,)``: each state's hour index, ventilation
    volume [m^3/h], occupant gain [kW] and heater; ``leg_state`` ``(L,)`` int64, each leg's
    state (``-1`` for legs not used).
    """

    hour: np.ndarray
    vol: np.ndarray
    occ_kw: np.ndarray
    heat: np.ndarray
    leg_state: np.ndarray

    @property
    def n_states(self) -> int:
        return len(self.hour)


def cabin_states(hour: np.ndarray, vol: np.ndarray, occ_kw: np.ndarray, heat: np.ndarray,
                 use: np.ndarray) -> CabinStates:  # fmt: skip
    """Distinct ``(hour, vol, occ_kw, heat)`` of the legs with ``use`` (exact equality)."""
    use = np.asarray(use, dtype=bool)
    idx = np.flatnonzero(use)
    hour = np.asarray(hour, dtype=np.int64)
    vol = np.asarray(vol, dtype=np.float64)
    occ = np.asarray(occ_kw, dtype=np.float64)
    heat = np.asarray(heat, dtype=bool)
    _, vol_id = np.unique(vol[idx], return_inverse=True)
    _, occ_id = np.unique(occ[idx], return_inverse=True)
    n_vol, n_occ = int(vol_id.max(initial=0)) + 1, int(occ_id.max(initial=0)) + 1
    h = hour[idx]
    key = ((h - h.min(initial=0)) * n_occ + occ_id) * n_vol + vol_id
    key = key * 2 + heat[idx]
    _, first, inv = np.unique(key, return_index=True, return_inverse=True)
    leg_state = np.full(len(use), -1, dtype=np.int64)
    leg_state[idx] = inv
    src = idx[first]
    return CabinStates(hour[src], vol[src], occ[src], heat[src], leg_state)


def states_pay(states: CabinStates, n_used_legs: int, n_realisations: int) -> bool:
    """Is the state path worth it (and within :data:`STATE_TABLE_BYTES`)?"""
    u = states.n_states
    return (u * MIN_LEGS_PER_STATE <= n_used_legs
            and 3 * 8 * u * n_realisations <= STATE_TABLE_BYTES)  # fmt: skip


@njit(cache=True, nogil=True)
def cabin_states_kernel(  # noqa: PLR0913 - flat arrays for the compiled loop
    ta_, tb_, tf_, ticop, tg, tsd, tsdf,  # (H, R) tables
    s_hour, s_vol, s_occ, s_heat, cap, par, with_sd, sat, cab_out, d_out, sd_out,
):  # fmt: skip
    """``cabin_point`` of every (state, realisation), the arithmetic of ``moments_kernel``."""
    n_r = ta_.shape[1]
    for u in range(s_hour.shape[0]):
        h = s_hour[u]
        for r in range(n_r):
            cab, d, s = cabin_at(ta_[h, r], tb_[h, r], s_vol[u], s_occ[u], tf_[h, r],
                                 ticop[h, r], tg[h, r], tsd[h, r], tsdf[h, r], s_heat[u], cap,
                                 par, with_sd, sat)  # fmt: skip
            cab_out[u, r] = cab
            d_out[u, r] = d
            sd_out[u, r] = s


@njit(cache=True, nogil=True)
def moments_from_states(  # noqa: PLR0913 - flat arrays for the compiled loop
    tk, hour, heat, leg_state, c_ta, c_tb, c_alpha, c_beta, t_h, tf, leg_trip, leg_block,
    cab_s, d_s, sd_s, with_sd, k2, cv2, mean, var, fuel,
):  # fmt: skip
    """The leg loop of ``moments_kernel`` with the cabin terms read from the state tables."""
    n_r = tk.shape[1]
    for i in range(hour.shape[0]):
        u = leg_state[i]
        if u < 0:
            continue
        h = hour[i]
        j = leg_trip[i]
        b = leg_block[i]
        is_heat = heat[i]
        for r in range(n_r):
            if is_heat:
                fuel[b, r] += d_s[u, r] * tf[i]
            tot, s2 = leg_moment_terms(tk[h, r], cab_s[u, r], sd_s[u, r], c_alpha[i],
                                       c_beta[i], c_ta[i], c_tb[i], t_h[i], with_sd, k2,
                                       cv2)  # fmt: skip
            mean[j, r] += tot
            var[j, r] += s2


def state_moments(ht: dict[str, np.ndarray], states: CabinStates, hour: np.ndarray,
                  heat: np.ndarray, per_leg: dict[str, np.ndarray], leg_trip: np.ndarray,
                  leg_block: np.ndarray, cap: float, par: float, with_sd: bool, k2: float,
                  cv2: float, sat: float, mean: np.ndarray, var: np.ndarray,
                  fuel: np.ndarray) -> None:  # fmt: skip
    """Add the used legs' trip means, variances and block fuel into ``mean``, ``var`` ``(K,
    R)`` and ``fuel`` ``(B, R)`` (what ``moments_kernel`` adds, bit for bit). ``ht``: the
    ``(H, R)`` tables ``k, a, b, f, icop, g, sd, sdf``."""
    n_u, n_r = states.n_states, ht["k"].shape[1]
    cab, d, sd = np.empty((n_u, n_r)), np.empty((n_u, n_r)), np.empty((n_u, n_r))
    cabin_states_kernel(
        ht["a"], ht["b"], ht["f"], ht["icop"], ht["g"], ht["sd"], ht["sdf"], states.hour,
        states.vol, states.occ_kw, states.heat, cap, par, with_sd, sat, cab, d, sd,
    )  # fmt: skip
    pl = per_leg
    moments_from_states(
        ht["k"], np.asarray(hour, np.int64), np.asarray(heat, bool), states.leg_state,
        pl["ta"], pl["tb"], pl["alpha"], pl["beta"], pl["t"], pl["tf"],
        np.asarray(leg_trip, np.int64), np.asarray(leg_block, np.int64), cab, d, sd,
        with_sd, k2, cv2, mean, var, fuel,
    )  # fmt: skip


@njit(cache=True, nogil=True)
def layover_states_kernel(  # noqa: PLR0913 - flat arrays for the compiled loop
    ta_, tb_, tf_, ticop, tg, tsd, tsdf, vol, occ_kw, cap, par, with_sd, sat, e_out, d_out,
    sd_out,
):  # fmt: skip
    """``cabin_point`` of a layover (doors closed: one volume and occupant gain) at every
    (heater, hour, realisation), the arithmetic of ``layover_kernel``; outputs ``(2, H, R)``."""
    n_h, n_r = ta_.shape
    for heat in range(2):
        for h in range(n_h):
            for r in range(n_r):  # doors closed
                e, d, s = cabin_at(ta_[h, r], tb_[h, r], vol, occ_kw, tf_[h, r], ticop[h, r],
                                   tg[h, r], tsd[h, r], tsdf[h, r], heat == 1, cap, par,
                                   with_sd, sat)  # fmt: skip
                e_out[heat, h, r] = e
                d_out[heat, h, r] = d
                sd_out[heat, h, r] = s


@njit(cache=True, nogil=True)
def layovers_from_states(  # noqa: PLR0913 - flat arrays for the compiled loop
    hour, heat, lay_h, inv_eff_lhv, aux_kw, trip_block, k, e_s, d_s, sd_s, w, out, fuel,
):  # fmt: skip
    """The trip loop of ``layover_kernel`` with the cabin terms read from the state tables."""
    n_r = w.shape[1]
    for j in range(hour.shape[0]):
        hrs = lay_h[j]
        if hrs == 0.0:  # no layover after this trip (or zero length): nothing is drawn
            for r in range(n_r):
                out[j, r] = 0.0
            continue
        h = hour[j]
        b = trip_block[j]
        is_heat = heat[j]
        c = 1 if is_heat else 0
        for r in range(n_r):
            if is_heat:
                fuel[b, r] += d_s[c, h, r] * inv_eff_lhv * hrs
            out[j, r] = layover_draw(e_s[c, h, r], sd_s[c, h, r], hrs, aux_kw, k, w[j, r])


def state_layovers(ht: dict[str, np.ndarray], hour: np.ndarray, heat: np.ndarray,
                   lay_h: np.ndarray, vol: float, occ_kw: float, inv_eff_lhv: float,
                   aux_kw: float, trip_block: np.ndarray, cap: float, par: float,
                   with_sd: bool, k: float, sat: float, w: np.ndarray, out: np.ndarray,
                   fuel: np.ndarray) -> None:  # fmt: skip
    """What ``layover_kernel`` writes into ``out`` ``(K, R)`` and adds into ``fuel`` ``(B,
    R)``, bit for bit, with one ``cabin_point`` per (heater, hour, realisation). ``ht``: the
    ``(H, R)`` tables ``a, b, f, icop, g, sd, sdf``."""
    n_h, n_r = ht["a"].shape
    e, d, sd = (np.empty((2, n_h, n_r)) for _ in range(3))
    layover_states_kernel(ht["a"], ht["b"], ht["f"], ht["icop"], ht["g"], ht["sd"], ht["sdf"],
                          float(vol), float(occ_kw), cap, par, with_sd, sat, e, d, sd)  # fmt: skip
    layovers_from_states(hour, heat, lay_h, float(inv_eff_lhv), float(aux_kw), trip_block,
                         float(k), e, d, sd, w, out, fuel)  # fmt: skip
