"""Compiled (numba, float64) loops of the leg-energy arithmetic over (leg, realisation) pairs.

The same arithmetic as the float64 reference :func:`~wrbus_opt.energy.physics.legs.leg_energy` per
(hour, realisation), read from the tables of :mod:`wrbus_opt.energy.physics.tables` and the per-leg
constants of :mod:`wrbus_opt.energy.physics.leg_constants`, fused with the sums the trip-level
scenario generator needs so that no ``(L, R)`` array is formed:

* :func:`cabin_point`: electric cabin power, heater-delivered heat and the power's sd at one
  (hour, realisation) (:func:`~wrbus_opt.energy.physics.legs.cabin_energy` per unit time);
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
            k = tk[h, r]
            qn = ta_[h, r] + tb_[h, r] * vol[i] - occ_kw[i]  # eq. hvac_demand, [.]_+
            if qn < 0.0:
                qn = 0.0
            cab, d, s = cabin_point(qn, tf_[h, r], ticop[h, r], tg[h, r], tsd[h, r],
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
        for r in range(n_r):
            qn = ta_[h, r] + tb_[h, r] * vol - occ_kw  # eq. hvac_demand, doors closed
            if qn < 0.0:
                qn = 0.0
            e, d, s = cabin_point(qn, tf_[h, r], ticop[h, r], tg[h, r], tsd[h, r],
                                   tsdf[h, r], is_heat, cap, par, with_sd, sat)  # fmt: skip
            if is_heat:
                fuel[b, r] += d * inv_eff_lhv * hrs
            mu = e * hrs + aux_kw * hrs
            x = mu + k * (s * hrs) * w[j, r]
            out[j, r] = x if x > 0.0 else 0.0
