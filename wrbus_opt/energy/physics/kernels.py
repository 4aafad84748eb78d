"""Compiled (numba, float64) loops of the leg-energy arithmetic over (leg, realisation) pairs.

The same arithmetic as the float64 reference :func:`~wrbus_opt.energy.physics.legs.leg_energy` per
(hour, realisation), read from the tables of :mod:`wrbus_opt.energy.physics.tables` and the per-leg
constants of :mod:`wrbus_opt.energy.physics.leg_constants`, fused with the sums the trip-level
scenario generator needs so that no ``(L, R)`` array is formed:

* :func:`cabin_point`: electric cabin power, heater-delivered heat and the power's sd at one
  (hour, realisation) (:func:`~wrbus_opt.energy.physics.legs.cabin_energy` per unit time), and
  :func:`cabin_at`, the same at the nominal demand of a ventilation volume and occupant gain;
* :func:`leg_moment_terms` and :func:`layover_draw`: one leg's energy mean and variance, and
  one drawn layover, from those cabin terms (shared with the cabin-state path of
  :mod:`wrbus_opt.energy.physics.cabin_states`, which reads the terms from tables; scalars
  only, so the inlined helpers add no reference counting to the loops);
* :func:`moments_kernel`: trip mean and variance and block fuel of the drag-linear legs
  (:func:`~wrbus_opt.energy.physics.moments.trip_moments`);
* :func:`layover_kernel`: drawn layover energies and block layover fuel
  (:func:`~wrbus_opt.scenarios.trip_draws.layover_draws`).

Checked against the reference in tests/energy/test_moments.py and tests/energy/test_energy_reference.py
(Kingston legs). The callers in :mod:`wrbus_opt.energy.physics.moments` check shapes and policies.
"""

from __future__ import annotations

import math

from numba import njit

_SQRT1_2 = 1.0 / math.sqrt(2.0)


@njit(cache=True, nogil=True, inline="always")
def cabin_point(qn, f, icop, g, sd, sdf, is_heat, cap, par, with_sd, sat):
    """Electric cabin power, heater-delivered heat and the power's sd at one (hour,
    realisation) for a nominal demand ``qn`` [kW] (``cabin_energy`` of legs.py, per unit time).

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


@njit(cache=True, nogil=True, inline="always")
def cabin_at(a, b, vol, occ_kw, f, icop, g, sd, sdf, is_heat, cap, par, with_sd, sat):
    """:func:`cabin_point` of the nominal demand ``Q_n = [a + b vol - c]_+`` (eq.
    hvac_demand; ``a``, ``b`` and ``f .. sdf`` of one (hour, realisation), ``vol`` [m^3/h],
    ``occ_kw`` = ``c`` [kW])."""
    qn = a + b * vol - occ_kw
    if qn < 0.0:
        qn = 0.0
    return cabin_point(qn, f, icop, g, sd, sdf, is_heat, cap, par, with_sd, sat)


@njit(cache=True, nogil=True, inline="always")
def leg_moment_terms(k, cab, s, alpha, beta, ta, tb, t_h, with_sd, k2, cv2):
    """``(mean, variance)`` of one leg's energy at drag factor ``k`` with cabin power ``cab``
    and its sd ``s`` (:func:`cabin_point`): ``[alpha + beta k + cab t]_+`` and
    ``cv^2 (ta + tb k)^2 (+ k2 (s t)^2)``."""
    tot = alpha + beta * k + cab * t_h
    if tot < 0.0:
        tot = 0.0
    trac = ta + tb * k
    s2 = cv2 * trac * trac
    if with_sd:
        s *= t_h
        s2 += k2 * s * s
    return tot, s2


@njit(cache=True, nogil=True, inline="always")
def layover_draw(e, s, hrs, aux_kw, k, w):
    """A drawn layover energy ``[(e + aux) hrs + k s hrs w]_+`` from the cabin power ``e``
    and its sd ``s`` (:func:`cabin_point`) and the standard normal ``w``."""
    mu = e * hrs + aux_kw * hrs
    x = mu + k * (s * hrs) * w
    return x if x > 0.0 else 0.0


@njit(cache=True, nogil=True)
def moments_kernel(  # noqa: PLR0913 - flat arrays for the compiled loop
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
            cab, d, s = cabin_at(ta_[h, r], tb_[h, r], vol[i], occ_kw[i], tf_[h, r],
                                 ticop[h, r], tg[h, r], tsd[h, r], tsdf[h, r], is_heat, cap,
                                 par, with_sd, sat)  # fmt: skip
            if is_heat:
                fuel[b, r] += d * tf[i]
            tot, s2 = leg_moment_terms(tk[h, r], cab, s, c_alpha[i], c_beta[i], c_ta[i],
                                       c_tb[i], t_h[i], with_sd, k2, cv2)  # fmt: skip
            mean[j, r] += tot
            var[j, r] += s2


@njit(cache=True, nogil=True)
def layover_kernel(  # noqa: PLR0913 - flat arrays for the compiled loop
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
        for r in range(n_r):  # doors closed: one volume and occupant gain
            e, d, s = cabin_at(ta_[h, r], tb_[h, r], vol, occ_kw, tf_[h, r], ticop[h, r],
                               tg[h, r], tsd[h, r], tsdf[h, r], is_heat, cap, par, with_sd,
                               sat)  # fmt: skip
            if is_heat:
                fuel[b, r] += d * inv_eff_lhv * hrs
            out[j, r] = layover_draw(e, s, hrs, aux_kw, k, w[j, r])
