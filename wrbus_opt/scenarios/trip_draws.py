"""Trip-level scenario draws: the optimiser's scenarios (formulations/trips.md).

The kernel's failure test, SoC and fuel read a block's legs only through trip sums
(``wrbus_opt.simulate.kernel``). Given a scenario's forecast offset ``o`` and ensemble member
``m``, the leg draws of :mod:`wrbus_opt.scenarios.leg_draws` are independent normals truncated
at zero,
so a trip's sum is drawn here directly (eq. trip_draw):

    E_k = max(0, M_k(o, m) + sqrt(V_k(o, m)) Z_k),   Z_k ~ N(0, 1)

with ``M_k, V_k`` of :func:`~wrbus_opt.energy.physics.moments.trip_moments`; layovers exactly as in
:mod:`wrbus_opt.scenarios.leg_draws` (``max(0, mu_k + k sd_k W_k)``, :func:`layover_draws`). This is the leg-level
distribution up to the truncation of individual legs at zero, whose mass
(:func:`~wrbus_opt.energy.physics.moments.truncation_mass_kwh`) is below 2e-7 kWh per trip on the
shipped instances' coldest days (``bench/bench_trip_draws.py``), and it needs ``2 K`` normals
per scenario instead of ``2 L + K`` (Durham: 38x fewer) and no ``(L, S)`` array.

Random numbers (common random numbers, any subset reproducible):

* offset and member of scenario ``(day, r)``:
  :func:`~wrbus_opt.scenarios.spec.day_realisations` (the first two numbers of the draw's
  stream) -- the same weather realisation as the leg-level scenario of that index;
* ``Z_k, W_k``: per group ``g`` of :data:`TRIP_STREAM_GROUP` consecutive trips, ``2 G``
  float64 normals (``G`` for the trips, then ``G`` for their layovers) from
  :func:`~wrbus_opt.scenarios.spec.trip_group_seed` ``(seed, day, r, g)``. A block chunk
  generates only the groups it overlaps, so the draws do not depend on the chunking.

:func:`day_trip_draws` is the one per-day step: the reference generator
:func:`draw_trip_scenarios` and the streamed scoring tasks
(:func:`~wrbus_opt.simulate.scoring.score_task`) both call it.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from datetime import date
from typing import TYPE_CHECKING

import numpy as np

from wrbus_opt.energy.physics.cabin import cabin_volume_m3
from wrbus_opt.energy.physics.cabin_states import state_layovers
from wrbus_opt.energy.physics.kernels import layover_kernel
from wrbus_opt.energy.physics.legs import check_policy, fleet_heaters, hour_index
from wrbus_opt.energy.physics.moments import TripMoments, trip_moments
from wrbus_opt.energy.physics.tables import (
    NDTR_SATURATION,
    DayTables,
    check_tables,
    make_day_tables,
)
from wrbus_opt.errors import InputError
from wrbus_opt.scenarios.spec import (
    ScenarioSpec,
    day_realisations,
    traction_cv,
    trip_group_seed,
)

if TYPE_CHECKING:
    from wrbus_opt.energy.context import EnergyContext
    from wrbus_opt.energy.physics.legs import DayWeather
    from wrbus_opt.energy.physics.model import EnergyModel
    from wrbus_opt.energy.timetable import Timetable
    from wrbus_opt.parameters import Parameters

LAYOVER_STATE_MIN_TRIPS_PER_HOUR = 4
"""A layover's cabin terms depend only on its hour and heater (doors closed): with at least
this many trips per (heater, hour) table row, :func:`layover_draws` evaluates them once per
(heater, hour, realisation) (:func:`~wrbus_opt.energy.physics.cabin_states.state_layovers`,
bit-identical), else per trip [1]."""

TRIP_STREAM_GROUP = 4096
"""Trips per trip-level random stream [trips] (``G`` of formulations/trips.md).

Part of the definition of the trip-level draws, like the seed: trip ``k`` of draw ``(day, r)``
reads its normals from stream :func:`~wrbus_opt.scenarios.spec.trip_group_seed`
``(seed, day, r, k // G)``, so changing ``G`` changes every draw. It is not a memory or
chunking knob: a block chunk (:func:`draw_trip_scenarios` with ``trip0``, a scoring task)
generates the groups it overlaps and cuts its trips out, so the draws do not depend on how the
blocks are chunked (``tests/scenarios/test_trip_draws.py``)."""


def spec_day_tables(
    spec: ScenarioSpec,
    weather_by_day: Mapping[date, DayWeather],
    params: Parameters,
    model: EnergyModel,
) -> dict[date, DayTables]:
    """:class:`~wrbus_opt.energy.physics.tables.DayTables` of each day's ``draws_per_day``
    realisations (:func:`~wrbus_opt.scenarios.spec.day_realisations`; one energy-model
    evaluation per realisation; shared by every block chunk and policy)."""
    missing = [d for d in spec.days if d not in weather_by_day]
    if missing:
        raise InputError("weather", f"day {missing[0].isoformat()}", "no weather for this day")
    out = {}
    for d, day in enumerate(spec.days):
        real = day_realisations(spec, d, int(model.n_members))
        out[day] = make_day_tables(weather_by_day[day], params, model, real.temp_offset_c,
                                   real.member)  # fmt: skip
    return out


def trip_normals(
    seed: int, day: date, draws: range, trip0: int, n_trips: int
) -> tuple[np.ndarray, np.ndarray]:
    """``(Z, W)`` ``(len(draws), n_trips)`` float64 of global trips ``trip0 ..``."""
    n_g = TRIP_STREAM_GROUP
    g0, g1 = trip0 // n_g, (trip0 + n_trips - 1) // n_g + 1
    z = np.empty((len(draws), (g1 - g0) * n_g))
    w = np.empty_like(z)
    for i, r in enumerate(draws):
        for g in range(g0, g1):
            v = np.random.default_rng(trip_group_seed(seed, day, r, g)).standard_normal(2 * n_g)
            sl = slice((g - g0) * n_g, (g - g0 + 1) * n_g)
            z[i, sl], w[i, sl] = v[:n_g], v[n_g:]
    a = trip0 - g0 * n_g
    return z[:, a : a + n_trips], w[:, a : a + n_trips]


def trip_energy(moments: TripMoments, z: np.ndarray) -> np.ndarray:
    """``(K, R)`` float64 trip energies ``max(0, M + sqrt(V) Z)`` (eq. trip_draw); ``z``
    ``(R, K)``."""
    e = np.sqrt(moments.var_kwh2)
    e *= z.T
    e += moments.mean_kwh
    np.maximum(e, 0.0, out=e)
    return e


@dataclass(frozen=True, eq=False)
class TripScenarioDraws:
    """Trip-level draws of ONE policy on every scenario of a spec.

    Attributes
    ----------
    trip_kwh : numpy.ndarray (K, S) float64 [kWh]
    lay_kwh : numpy.ndarray (K, S) float64 [kWh]
    leg_fuel_l, lay_fuel_l : numpy.ndarray (B, S) float64 [L]
    day_index : numpy.ndarray (S,) int
    temp_offset_c : numpy.ndarray (S,) float64 [K]
    member : numpy.ndarray (S,) int
    """

    trip_kwh: np.ndarray
    lay_kwh: np.ndarray
    leg_fuel_l: np.ndarray
    lay_fuel_l: np.ndarray
    day_index: np.ndarray
    temp_offset_c: np.ndarray
    member: np.ndarray


def layover_draws(
    tt: Timetable,
    weather: DayWeather,
    params: Parameters,
    heater: np.ndarray,
    buffer: np.ndarray,
    tables: DayTables,
    leg_noise_scale: float,
    w: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Drawn layover energies ``(K, R)`` [kWh] and each block's layover fuel ``(B, R)`` [L].

    ``max(0, mu_k + k sd_k W_k)`` with ``mu_k, sd_k`` the layover's electric energy and its sd
    (the arithmetic of :func:`~wrbus_opt.energy.physics.legs.leg_energy`'s layovers: doors closed,
    ``layover_occupants`` aboard, lengthened by ``(buffer - 1) trip_running_s``) at each
    realisation of ``tables``; ``w`` ``(K, R)`` standard normals. One fused compiled pass
    (:func:`~wrbus_opt.energy.physics.kernels.layover_kernel`).
    """
    heater, buffer = check_policy(tt, heater, buffer)
    heater = fleet_heaters(heater, params)
    check_tables(tables, weather, "layover_draws")
    lay = np.asarray(tt.lay_after_trip, dtype=bool)
    trip_block = np.asarray(tt.trip_block, dtype=np.int64)
    lay_s = tt.buffered_layover_s(buffer)
    hl = np.where(lay, hour_index(np.where(lay, tt.lay_start_s, 0.0), weather, "layover"), 0)
    tabs = tables.tabs
    ht = {name: np.ascontiguousarray(tabs[name].T) for name in
          ("a", "b", "f", "icop", "g", "sd", "sdf")}  # fmt: skip
    n_k, n_r = len(trip_block), tables.n_realisations
    out = np.empty((n_k, n_r))
    fuel = np.zeros((len(tt.block_ids), n_r))
    w = np.ascontiguousarray(w, dtype=np.float64)
    if w.shape != (n_k, n_r):
        raise ValueError(f"w must be (K, R) = {(n_k, n_r)}, got {w.shape}")
    args = (
        np.asarray(hl, np.int64), np.asarray(heater[trip_block], bool),
        np.ascontiguousarray(lay_s / 3600.0),
        float(params.infiltration_base_ach * cabin_volume_m3(params)),
        float(params.layover_occupants * params.occupant_sensible_w / 1000.0),
        float(1.0 / (params.ffh_efficiency * params.fuel_lhv_kwh_per_l)),
        float(params.aux_power_kw), trip_block,
        float(params.ffh_efficiency * params.ffh_thermal_kw), float(params.ffh_parasitic_kw),
        bool(tables.with_sd), float(leg_noise_scale), float(NDTR_SATURATION),
    )  # fmt: skip
    hour, heat, lay_h, vol, occ, inv, aux, tb, cap, par, with_sd, k, sat = args
    if n_k >= LAYOVER_STATE_MIN_TRIPS_PER_HOUR * 2 * ht["a"].shape[0]:  # bit-identical
        state_layovers(ht, hour, heat, lay_h, vol, occ, inv, aux, tb, cap, par, with_sd, k,
                       sat, w, out, fuel)  # fmt: skip
    else:
        layover_kernel(ht["a"], ht["b"], ht["f"], ht["icop"], ht["g"], ht["sd"], ht["sdf"],
                       *args, w, out, fuel)  # fmt: skip
    return out, fuel


@dataclass(frozen=True, eq=False)
class TripDayDraws:
    """Trip-level draws of one policy on the ``R`` draws of one day (one block range).

    Attributes
    ----------
    trip_kwh : numpy.ndarray (K, R) float64 [kWh]
        Trip energies (eq. trip_draw); shared by the policies with the same heater vector.
    lay_kwh : numpy.ndarray (K, R) float64 [kWh]
    leg_fuel_l, lay_fuel_l : numpy.ndarray (B, R) float64 [L]
    """

    trip_kwh: np.ndarray
    lay_kwh: np.ndarray
    leg_fuel_l: np.ndarray
    lay_fuel_l: np.ndarray


def day_trip_draws(
    ctx: EnergyContext,
    spec: ScenarioSpec,
    day: date,
    policies: Sequence[tuple[np.ndarray, np.ndarray]],
    trip0: int = 0,
) -> Iterator[tuple[int, TripDayDraws]]:
    """The per-day step: ``(i, draws)`` of every policy ``i`` on the draws of ``day``.

    Parameters
    ----------
    ctx : EnergyContext
        ``ctx.tt``: the whole timetable or a block chunk whose first trip is global trip
        ``trip0`` (:meth:`~wrbus_opt.energy.context.EnergyContext.with_timetable`); the day's
        weather and its tables (``ctx.tables[day]``, of the day's realisations:
        :func:`spec_day_tables`; required); the parameters.
    spec : ScenarioSpec
        Seed, draws per day and ``leg_noise_scale``.
    day : datetime.date
    policies : sequence of (heater (B,) bool, buffer (B,) float)
    trip0 : int
        Global index of ``tt``'s first trip (its random numbers are the whole timetable's).

    Yields
    ------
    (int, TripDayDraws)
        Policies grouped by heater vector, in order of first appearance: the trip moments and
        trip energies (which do not depend on the buffer) are computed once per heater vector
        and the layovers per policy; one policy's layover arrays are alive at a time.
    """
    if ctx.tables is None:
        raise ValueError("day_trip_draws reads the context's day tables (with_tables)")
    tt, weather, params = ctx.tt, ctx.weather_by_day[day], ctx.params
    tables = ctx.tables[day]
    n_r = spec.draws_per_day
    k, cv = float(spec.leg_noise_scale), traction_cv(params)
    z, wz = trip_normals(spec.seed, day, range(n_r), trip0, len(tt.trip_block))
    wz = np.ascontiguousarray(wz.T)  # (K, R), once for every policy
    by_heater: dict[bytes, list[int]] = {}
    for i, (h, _) in enumerate(policies):
        by_heater.setdefault(np.asarray(h, dtype=bool).tobytes(), []).append(i)
    for idx in by_heater.values():
        mom = trip_moments(tt, weather, params, policies[idx[0]][0], tables, k, cv)
        trip = trip_energy(mom, z)
        for i in idx:
            heater, buffer = policies[i]
            lay, lay_fuel = layover_draws(tt, weather, params, heater, buffer, tables, k, wz)
            yield i, TripDayDraws(trip, lay, mom.fuel_l, lay_fuel)


def draw_trip_scenarios(
    ctx: EnergyContext,
    spec: ScenarioSpec,
    heater: np.ndarray,
    buffer: np.ndarray,
    trip0: int = 0,
) -> TripScenarioDraws:
    """Trip and layover draws of one per-block policy on every scenario of ``spec``.

    The reference generator: :func:`day_trip_draws` on each day. ``ctx.tables``: precomputed
    :func:`spec_day_tables` (None: computed here). ``trip0``: global index of ``ctx.tt``'s
    first trip when it is a block chunk of a larger timetable
    (:func:`~wrbus_opt.energy.timetable.timetable_blocks`), so its random numbers are that
    timetable's.
    """
    tables = spec_tables(ctx, spec)
    ctx = ctx.with_tables(tables)
    tt = ctx.tt
    n_k, n_b, n_r = len(tt.trip_block), len(tt.block_ids), spec.draws_per_day
    n_s = spec.n_scenarios
    out = {"trip": np.empty((n_k, n_s)), "lay": np.empty((n_k, n_s)),
           "leg_fuel": np.empty((n_b, n_s)), "lay_fuel": np.empty((n_b, n_s))}  # fmt: skip
    offs, mems = np.empty(n_s), np.empty(n_s, dtype=np.int64)
    policy = (np.asarray(heater), np.asarray(buffer))
    for d, day in enumerate(spec.days):
        cols = slice(d * n_r, (d + 1) * n_r)
        tab = tables[day]
        for _, dd in day_trip_draws(ctx, spec, day, [policy], trip0):
            out["trip"][:, cols], out["leg_fuel"][:, cols] = dd.trip_kwh, dd.leg_fuel_l
            out["lay"][:, cols], out["lay_fuel"][:, cols] = dd.lay_kwh, dd.lay_fuel_l
        offs[cols], mems[cols] = tab.temp_offset_c, tab.member
    return TripScenarioDraws(
        trip_kwh=out["trip"], lay_kwh=out["lay"], leg_fuel_l=out["leg_fuel"],
        lay_fuel_l=out["lay_fuel"],
        day_index=np.repeat(np.arange(len(spec.days)), n_r), temp_offset_c=offs, member=mems,
    )  # fmt: skip


def spec_tables(ctx: EnergyContext, spec: ScenarioSpec) -> Mapping[date, DayTables]:
    """The day tables of ``spec``'s realisations: ``ctx``'s own when it has them, else made
    here (:func:`spec_day_tables`: one energy-model evaluation per realisation)."""
    if ctx.tables is not None:
        return ctx.tables
    return spec_day_tables(spec, ctx.weather_by_day, ctx.params, ctx.model)
