"""Leg-level scenario draws: drawn leg and layover energies for (cold-wave day, draw) pairs.

A scenario ``s = day_index * draws_per_day + r`` is one realisation of a service day's energy
use. No Pyomo, no global RNG: every random number of scenario ``(day, r)`` comes from the
draw's stream ``default_rng(draw_seed(seed, day, r))`` (:mod:`wrbus_opt.scenarios.spec`) in a
fixed order, so any subset of scenarios is reproducible and every policy sees the same standard
normals (common random numbers; a policy changes only the means and scales they multiply).

Stochastic model (per scenario; documented choice)
--------------------------------------------------
1. forecast offset ``o = forecast_error_sd_c * z0`` [K], ``z0 ~ N(0, 1)``, added to every hour
   and shared by the fleet; ``realised=True`` sets ``o = 0`` (the observed weather);
2. ensemble member ``m = floor(u M)``, ``u ~ U(0, 1)``: the model error of that member is
   shared by all legs and blocks of the scenario (1 and 2:
   :func:`~wrbus_opt.scenarios.spec.realisations`, the first two numbers of the stream);
3. per leg ``i``: ``E_i = max(0, mu_i(o, m) + k sigma_i(o, m) z_i + cv T_i y_i)`` with
   ``mu_i`` the leg's total energy (eq. energy_total), ``sigma_i`` the member's cabin sd
   (``cabin_sd_kwh``), ``k = leg_noise_scale``, ``T_i`` the traction energy, ``cv`` the
   traction coefficient of variation (the catalogue's ``traction_cv``) and
   ``z_i, y_i ~ N(0, 1)`` independent across legs;
4. per layover ``k``: ``E_k = max(0, mu_k(o, m) + k sigma_k(o, m) w_k)``, ``w_k ~ N(0, 1)``.

Legs of one scenario are therefore positively correlated through ``o`` and ``m``; the
independent noise averages out over a block. Truncation at zero (paper, after eq. ens_var) is
the only non-Gaussian step. Heater fuel is not noised (the mean at ``(o, m)``).

Efficiency (:func:`draw_scenarios`): the random numbers of a spec are generated once
(:func:`~wrbus_opt.scenarios.leg_noise.scenario_noise`, threaded by draw) and reused for every
policy (explicit ``noise=`` or a one-entry cache up to
:data:`~wrbus_opt.scenarios.leg_noise.NOISE_CACHE_BYTES`). With forecast offsets a day's draws
are evaluated together by :func:`~wrbus_opt.energy.physics.affine.leg_energy_affine` (each leg affine in a
few per-(hour, draw) tables: one small float32 matrix product per hour; legs near a branch
point elementwise by :func:`~wrbus_opt.energy.physics.batch.leg_energy_batch`); legs agree with the
per-draw path within float32 rounding, layovers and offsets/members exactly; with
``realised=True`` one float64 :func:`~wrbus_opt.energy.physics.legs.leg_energy` per (day, member) and
the per-draw arithmetic make the draws bit-identical to the per-draw path
(``batched=False``, kept as the reference). Days are processed by parallel threads.
"""

from __future__ import annotations

import contextlib
from concurrent.futures import ThreadPoolExecutor
from contextlib import AbstractContextManager
from dataclasses import dataclass, field
from datetime import date
from typing import TYPE_CHECKING

import numpy as np

from wrbus_opt.energy.physics.affine import AffineLegEnergy, leg_energy_affine
from wrbus_opt.energy.physics.legs import LegEnergy, leg_energy
from wrbus_opt.errors import InputError
from wrbus_opt.scenarios.leg_noise import (
    ScenarioNoise,
    day_noise,
    noise_rows,
    scenario_normals,
    spec_noise,
    thread_count,
)
from wrbus_opt.scenarios.spec import ScenarioSpec, realisations, traction_cv

if TYPE_CHECKING:
    from wrbus_opt.energy.context import EnergyContext
    from wrbus_opt.energy.timetable import Timetable

COMPONENTS = ("traction", "regen", "aux", "cabin", "layover")
"""Energy components reported per block (means at the scenario's offset and member)."""


@dataclass(frozen=True, eq=False)
class ScenarioDraws:
    """Drawn energies of every leg and layover for ONE policy.

    Attributes
    ----------
    leg_kwh : numpy.ndarray (L, S) float32 [kWh]
    lay_kwh : numpy.ndarray (K, S) float32 [kWh]
    leg_fuel_l, lay_fuel_l : numpy.ndarray (B, S) float64 [L]
        Heater fuel of each block's legs and layovers.
    day_index : numpy.ndarray (S,) int
    temp_offset_c : numpy.ndarray (S,) float64 [K]
        Forecast offset of each scenario (0 when realised).
    member : numpy.ndarray (S,) int
        Ensemble member of each scenario.
    component_kwh : dict of str to numpy.ndarray (B, S) float64 [kWh]
        Mean energy by component (:data:`COMPONENTS`) per block at each scenario's (o, m).
    """

    leg_kwh: np.ndarray
    lay_kwh: np.ndarray
    leg_fuel_l: np.ndarray
    lay_fuel_l: np.ndarray
    day_index: np.ndarray
    temp_offset_c: np.ndarray = field(default_factory=lambda: np.zeros(0))
    member: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    component_kwh: dict[str, np.ndarray] = field(default_factory=dict)


DRAW_CHUNK = 100
"""Draws of one day evaluated together by the batched path [draws] (bounds its ``(R, L)``
working memory; not part of the random streams).

Observed weather (``realised``): the draws are bit-identical whatever the chunk (the per-draw
float64 arithmetic; ``tests/scenarios/test_scenarios.py``). With forecast offsets the legs go through
float32 matrix products over the chunk's draws, whose rounding may depend on the chunk width:
leg draws then agree across chunk sizes within float32 rounding (a few ulp), layovers,
offsets and members exactly."""


def _by_block(values: np.ndarray, index: np.ndarray, n_blocks: int) -> np.ndarray:
    return np.bincount(index, weights=values, minlength=n_blocks)


def draw_scenarios(
    ctx: EnergyContext,
    spec: ScenarioSpec,
    heater: np.ndarray,
    buffer: np.ndarray,
    noise: ScenarioNoise | None = None,
    batched: bool = True,
    workers: int | None = None,
) -> ScenarioDraws:
    """Draw leg and layover energies of every scenario of ``spec`` for one policy.

    Parameters
    ----------
    ctx : EnergyContext
        Timetable, parameters, energy model and the weather of every day of ``spec.days``
        (its tables are not read: the leg-level paths make their own).
    spec : ScenarioSpec
    heater : numpy.ndarray (B,) bool
    buffer : numpy.ndarray (B,) float >= 1
    noise : ScenarioNoise or None
        Precomputed random numbers of ``spec``
        (:func:`~wrbus_opt.scenarios.leg_noise.scenario_noise`); None = reuse the cached ones
        of the previous call with the same spec and sizes, or generate (and cache when below
        :data:`~wrbus_opt.scenarios.leg_noise.NOISE_CACHE_BYTES`).
    batched : bool
        False = the per-draw reference path (one :func:`~wrbus_opt.energy.physics.legs.leg_energy`
        call per scenario; slow, for tests and benchmarks).
    workers : int or None
        Threads (None = one per CPU): random numbers by draw, energies by day; results do not
        depend on it.

    Returns
    -------
    ScenarioDraws

    Notes
    -----
    See the module docstring for the stochastic model (offset, member, per-leg noise, truncation
    at zero; paper eqs. ens_mean, ens_var and the sampling sentence after them).

    Batched path. ``realised``: one float64 :func:`leg_energy` per (day, member) and the noise
    in float64, exactly the reference's arithmetic: results are bit-identical to
    ``batched=False``. With forecast offsets: one
    :func:`~wrbus_opt.energy.physics.affine.leg_energy_affine` per day and chunk of draws (float32 leg
    arithmetic) and the noise in float32; leg draws agree with the reference within float32 rounding (a few ulp),
    layover draws are bit-identical, per-block leg fuel and components are float32 values
    summed in float64 (relative differences ~1e-7).
    """
    missing = [d for d in spec.days if d not in ctx.weather_by_day]
    if missing:
        raise InputError("weather", f"day {missing[0].isoformat()}", "no weather for this day")
    if not batched:
        return _draw_per_draw(ctx, spec, heater, buffer)
    n_legs, n_trips = len(ctx.tt.leg_block), len(ctx.tt.trip_block)
    noise = spec_noise(spec, n_legs, n_trips, noise, workers)
    with _single_threaded_blas():  # tiny matrix products in threads: no BLAS thread pools
        return _draw_batched(ctx, spec, heater, buffer, noise, workers)


def _single_threaded_blas() -> AbstractContextManager[object]:
    """``threadpoolctl.threadpool_limits(1, "blas")`` when available, else a no-op context.

    The batched path calls many small matrix products (and runs days in threads); multi-
    threaded BLAS spins on them and is ~20x slower on a busy machine.
    """
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover - optional
        return contextlib.nullcontext()
    return threadpool_limits(limits=1, user_api="blas")


def _scenario_arrays(tt: Timetable, spec: ScenarioSpec) -> dict[str, np.ndarray]:
    n_legs, n_trips, n_blocks = len(tt.leg_block), len(tt.trip_block), len(tt.block_ids)
    n_scen = spec.n_scenarios
    return {
        "leg_kwh": np.empty((n_legs, n_scen), dtype=np.float32),
        "lay_kwh": np.empty((n_trips, n_scen), dtype=np.float32),
        "leg_fuel_l": np.zeros((n_blocks, n_scen)),
        "lay_fuel_l": np.zeros((n_blocks, n_scen)),
        "offsets": np.zeros(n_scen),
        "members": np.zeros(n_scen, dtype=np.int64),
        **{f"comp_{c}": np.zeros((n_blocks, n_scen)) for c in COMPONENTS},
    }


def _finish(spec: ScenarioSpec, a: dict[str, np.ndarray]) -> ScenarioDraws:
    return ScenarioDraws(
        leg_kwh=a["leg_kwh"],
        lay_kwh=a["lay_kwh"],
        leg_fuel_l=a["leg_fuel_l"],
        lay_fuel_l=a["lay_fuel_l"],
        day_index=np.repeat(np.arange(len(spec.days)), spec.draws_per_day),
        temp_offset_c=a["offsets"],
        member=a["members"],
        component_kwh={c: a[f"comp_{c}"] for c in COMPONENTS},
    )


TILE_LEGS = 2048
"""Legs per cache-resident tile when writing draws into the ``(L, S)`` output."""


def _draw_batched(
    ctx: EnergyContext,
    spec: ScenarioSpec,
    heater: np.ndarray,
    buffer: np.ndarray,
    noise: ScenarioNoise | None,
    workers: int | None,
) -> ScenarioDraws:
    tt, weather_by_day, params, model = ctx.tt, ctx.weather_by_day, ctx.params, ctx.model
    cv = traction_cv(params)
    k = float(spec.leg_noise_scale)
    n_legs, n_trips, n_blocks = len(tt.leg_block), len(tt.trip_block), len(tt.block_ids)
    n_members = int(model.n_members)
    idx = {"leg": np.asarray(tt.leg_block), "trip": np.asarray(tt.trip_block)}
    a = _scenario_arrays(tt, spec)
    n_r = spec.draws_per_day
    n_workers = thread_count(workers, len(spec.days))

    def one_day(d: int) -> None:  # writes only day d's columns of ``a``
        w = weather_by_day[spec.days[d]]
        by_member: dict[int, LegEnergy] = {}
        buf = None if noise is not None else noise_rows(min(DRAW_CHUNK, n_r), n_legs, n_trips)
        for r0 in range(0, n_r, DRAW_CHUNK):
            r1 = min(r0 + DRAW_CHUNK, n_r)
            c0 = d * n_r + r0
            cols = slice(c0, d * n_r + r1)
            rows = day_noise(spec, noise, d, r0, r1, buf, 1 if n_workers > 1 else workers)
            off_z, mem_u, z, y, lz = rows
            off, mem = realisations(spec, off_z, mem_u, n_members)
            if spec.realised:
                for m in np.unique(mem):
                    if int(m) not in by_member:
                        by_member[int(m)] = leg_energy(tt, w, params, model, heater, buffer,
                                                       temp_offset_c=0.0, member=int(m))  # fmt: skip
                _realised_chunk(by_member, k, cv, mem, z, y, lz, c0, a, idx, n_blocks)
            else:
                af = leg_energy_affine(tt, w, params, model, heater, buffer, off, mem)
                _offset_chunk(af, k, cv, z, y, lz, c0, a)
                sums = af.block_sums(("fuel_l", "traction_kwh", "regen_kwh", "cabin_kwh"),
                                     idx["leg"], n_blocks)  # fmt: skip
                for name, fld in (
                    ("leg_fuel_l", "fuel_l"),
                    ("comp_traction", "traction_kwh"),
                    ("comp_regen", "regen_kwh"),
                    ("comp_cabin", "cabin_kwh"),
                ):
                    a[name][:, cols] = sums[fld].T  # fmt: skip
                a["comp_aux"][:, cols] = _by_block(af.aux_kwh, idx["leg"], n_blocks)[:, None]
                be = af.fallback_batch  # its layover arrays cover every layover
                for i in range(r1 - r0):
                    a["lay_fuel_l"][:, c0 + i] = _by_block(be.lay_fuel_l[i], idx["trip"], n_blocks)
                    a["comp_layover"][:, c0 + i] = _by_block(be.lay_kwh[i], idx["trip"], n_blocks)
            a["offsets"][cols], a["members"][cols] = off, mem

    if n_workers <= 1:
        for d in range(len(spec.days)):
            one_day(d)
    else:  # NumPy releases the GIL inside its loops: days run in parallel
        with ThreadPoolExecutor(n_workers) as ex:
            list(ex.map(one_day, range(len(spec.days))))
    return _finish(spec, a)


def _offset_chunk(
    af: AffineLegEnergy,
    k: float,
    cv: float,
    z: np.ndarray,
    y: np.ndarray,
    lz: np.ndarray,
    c0: int,
    a: dict[str, np.ndarray],
) -> None:
    """Forecast offsets: float32 noise on a factored batch, written hour group by hour group.

    ``E = max(total + cv T y + k sd z, 0)`` with ``total``, ``T``, ``sd`` of an hour's affine
    legs from one small matrix product each (``(L_h, J) @ (J, R)``), the fallback legs from
    their elementwise values.
    """
    n = z.shape[0]
    cols = slice(c0, c0 + n)
    k32, cv32 = np.float32(k), np.float32(cv)
    fb, be = af.fallback, af.fallback_batch
    with_sd = k != 0.0 and bool(np.any(af.coef["cabin_sd_kwh"]) or np.any(be.cabin_sd_kwh))
    for h, legs in enumerate(af.hour_legs):
        if not legs.size:
            continue
        e = af.hour_values("total_kwh", h)  # (L_h, R)
        tr = af.hour_values("traction_kwh", h)
        tr *= cv32
        tr *= y[:, legs].T
        e += tr
        if with_sd:
            sd = af.hour_values("cabin_sd_kwh", h)
            sd *= k32
            sd *= z[:, legs].T
            e += sd
        np.maximum(e, 0.0, out=e)
        a["leg_kwh"][legs, cols] = e
    if fb.size:
        e = cv32 * be.traction_kwh * y[:, fb]
        if with_sd:
            e += k32 * be.cabin_sd_kwh * z[:, fb]
        e += be.total_kwh
        np.maximum(e, 0.0, out=e)
        a["leg_kwh"][fb, cols] = e.T
    lay = be.lay_kwh + k * be.lay_sd_kwh * lz
    out = np.empty(lay.shape, dtype=np.float32)
    np.maximum(lay, 0.0, out=out, casting="unsafe")
    a["lay_kwh"][:, cols] = out.T


def _realised_chunk(
    by_member: dict[int, LegEnergy],
    k: float,
    cv: float,
    mem: np.ndarray,
    z: np.ndarray,
    y: np.ndarray,
    lz: np.ndarray,
    c0: int,
    a: dict[str, np.ndarray],
    idx: dict[str, np.ndarray],
    n_blocks: int,
) -> None:
    """Observed weather: the reference's float64 arithmetic per draw, tile by tile.

    ``E = max(total + ((k sd) z + (cv T) y), 0)`` cast to float32 exactly as the per-draw path
    (the ``k sd z`` term is skipped when every sd is 0: adding a signed zero is exact).
    """
    ms = sorted(by_member)
    pos = np.searchsorted(ms, mem)
    tot = np.stack([by_member[m].total_kwh for m in ms])
    ksd = np.stack([k * by_member[m].cabin_sd_kwh for m in ms])
    cvt = np.stack([cv * by_member[m].traction_kwh for m in ms])
    with_sd = bool(np.any(ksd))
    n, n_l = z.shape
    out = np.empty((n, TILE_LEGS), dtype=np.float32)
    rows = slice(0, 1) if len(ms) == 1 else pos  # one member: broadcast its rows
    for l0 in range(0, n_l, TILE_LEGS):
        l1 = min(l0 + TILE_LEGS, n_l)
        e = cvt[rows, l0:l1] * y[:, l0:l1]
        if with_sd:
            e = ksd[rows, l0:l1] * z[:, l0:l1] + e
        np.add(tot[rows, l0:l1], e, out=e)
        o = out[:, : l1 - l0]
        np.maximum(e, 0.0, out=o, casting="unsafe")
        a["leg_kwh"][l0:l1, c0 : c0 + n] = o.T
    lay_mu = np.stack([by_member[m].lay_kwh for m in ms])[pos]
    lay_ksd = np.stack([k * by_member[m].lay_sd_kwh for m in ms])[pos]
    lay_out = np.empty(lay_mu.shape, dtype=np.float32)
    np.maximum(lay_mu + lay_ksd * lz, 0.0, out=lay_out, casting="unsafe")
    a["lay_kwh"][:, c0 : c0 + n] = lay_out.T
    for m, le in by_member.items():
        sel = c0 + np.flatnonzero(mem == m)
        if sel.size == 0:
            continue
        for name, v, ix in (("leg_fuel_l", le.fuel_l, "leg"), ("lay_fuel_l", le.lay_fuel_l, "trip"),
                            ("comp_traction", le.traction_kwh, "leg"),
                            ("comp_regen", le.regen_kwh, "leg"), ("comp_aux", le.aux_kwh, "leg"),
                            ("comp_cabin", le.cabin_kwh, "leg"),
                            ("comp_layover", le.lay_kwh, "trip")):  # fmt: skip
            a[name][:, sel] = _by_block(v, idx[ix], n_blocks)[:, None]


def _draw_per_draw(
    ctx: EnergyContext, spec: ScenarioSpec, heater: np.ndarray, buffer: np.ndarray
) -> ScenarioDraws:
    """Reference path: one :func:`leg_energy` per scenario (cached per member if realised)."""
    tt, weather_by_day, params, model = ctx.tt, ctx.weather_by_day, ctx.params, ctx.model
    cv = traction_cv(params)
    n_legs, n_trips, n_blocks = len(tt.leg_block), len(tt.trip_block), len(tt.block_ids)
    n_members = int(model.n_members)
    n_scen = spec.n_scenarios
    legs_sl = np.empty((n_scen, n_legs), dtype=np.float32)
    lay_sl = np.empty((n_scen, n_trips), dtype=np.float32)
    a = _scenario_arrays(tt, spec)
    day_index = np.repeat(np.arange(len(spec.days)), spec.draws_per_day)
    cache: dict[tuple[date, float, int], LegEnergy] = {}
    leg_block = np.asarray(tt.leg_block)
    trip_block = np.asarray(tt.trip_block)
    for s in range(n_scen):
        day = spec.days[day_index[s]]
        z = scenario_normals(spec.seed, day, s % spec.draws_per_day, n_legs, n_trips)
        offs, mems = realisations(spec, np.array([z.offset_z]), np.array([z.member_u]), n_members)
        off, m = float(offs[0]), int(mems[0])
        key = (day, off, m)
        le = cache.get(key)
        if le is None:
            le = leg_energy(
                tt, weather_by_day[day], params, model, heater, buffer,
                temp_offset_c=off, member=m,
            )  # fmt: skip
            if spec.realised:  # offsets repeat only when realised; else keep memory flat
                cache[key] = le
        a["offsets"][s], a["members"][s] = off, m
        noise = spec.leg_noise_scale * le.cabin_sd_kwh * z.leg_z + cv * le.traction_kwh * z.leg_y
        np.maximum(le.total_kwh + noise, 0.0, out=legs_sl[s], casting="unsafe")
        lay_noise = spec.leg_noise_scale * le.lay_sd_kwh * z.lay_z
        np.maximum(le.lay_kwh + lay_noise, 0.0, out=lay_sl[s], casting="unsafe")
        a["leg_fuel_l"][:, s] = _by_block(le.fuel_l, leg_block, n_blocks)
        a["lay_fuel_l"][:, s] = _by_block(le.lay_fuel_l, trip_block, n_blocks)
        a["comp_traction"][:, s] = _by_block(le.traction_kwh, leg_block, n_blocks)
        a["comp_regen"][:, s] = _by_block(le.regen_kwh, leg_block, n_blocks)
        a["comp_aux"][:, s] = _by_block(le.aux_kwh, leg_block, n_blocks)
        a["comp_cabin"][:, s] = _by_block(le.cabin_kwh, leg_block, n_blocks)
        a["comp_layover"][:, s] = _by_block(le.lay_kwh, trip_block, n_blocks)
    a["leg_kwh"] = np.ascontiguousarray(legs_sl.T)
    a["lay_kwh"] = np.ascontiguousarray(lay_sl.T)
    return _finish(spec, a)
