"""Trip-level scenario draws: the optimiser's scenarios (formulations/trips.md).

The kernel's failure test, SoC and fuel read a block's legs only through trip sums
(``wrbus_opt.simulate.kernel``). Given a scenario's forecast offset ``o`` and ensemble member
``m``, the leg draws of :mod:`wrbus_opt.scenarios` are independent normals truncated at zero,
so a trip's sum is drawn here directly (eq. trip_draw):

    E_k = max(0, M_k(o, m) + sqrt(V_k(o, m)) Z_k),   Z_k ~ N(0, 1)

with ``M_k, V_k`` of :func:`~wrbus_opt.energy.moments.trip_moments`; layovers exactly as in
:mod:`wrbus_opt.scenarios` (``max(0, mu_k + k sd_k W_k)``). This is the leg-level
distribution up to the truncation of individual legs at zero, whose mass
(:func:`~wrbus_opt.energy.moments.truncation_mass_kwh`) is below 2e-7 kWh per trip on the
shipped instances' coldest days (``bench/bench_trip_draws.py``), and it needs ``2 K`` normals
per scenario instead of ``2 L + K`` (Durham: 38x fewer) and no ``(L, S)`` array.

Random numbers (common random numbers, any subset reproducible):

* offset and member of scenario ``(day, r)``: the first two numbers of the leg-level stream
  ``SeedSequence(seed, spawn_key=(day.toordinal(), r))`` -- the same weather realisation as
  the leg-level scenario of that index;
* ``Z_k, W_k``: per group ``g`` of :data:`TRIP_GROUP` consecutive trips, ``2 G`` float64
  normals (``G`` for the trips, then ``G`` for their layovers) from
  ``SeedSequence(seed, spawn_key=(day.toordinal(), r, TRIP_STREAM, g))``. A block chunk
  generates only the groups it overlaps, so the draws do not depend on the chunking.
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import date
from typing import Any

import numpy as np

from wrbus_opt.energy.moments import TripMoments, layover_draws, trip_moments
from wrbus_opt.energy.tables import DayTables, make_day_tables
from wrbus_opt.errors import InputError
from wrbus_opt.scenarios import ScenarioSpec, _member_index, traction_cv

TRIP_STREAM = 1
"""Third spawn-key entry of the trip streams (the leg-level streams have two entries)."""

TRIP_GROUP = 4096
"""Trips per random stream [trips]."""


def scenario_realisations(
    spec: ScenarioSpec, n_members: int, day_index: int | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """``(temp_offset_c (S,), member (S,))`` of every scenario (or of day ``day_index``'s).

    The leg-level stream's first two numbers: the offset normal and the member uniform.
    """
    days = range(len(spec.days)) if day_index is None else [int(day_index)]
    offs, mems = [], []
    for d in days:
        ordinal = spec.days[d].toordinal()
        z = np.empty(spec.draws_per_day)
        u = np.empty(spec.draws_per_day)
        for r in range(spec.draws_per_day):
            rng = np.random.default_rng(np.random.SeedSequence(int(spec.seed),
                                                               spawn_key=(ordinal, r)))  # fmt: skip
            z[r], u[r] = rng.standard_normal(), rng.random()
        offs.append(np.zeros_like(z) if spec.realised else spec.forecast_error_sd_c * z)
        mems.append(_member_index(u, n_members))
    return np.concatenate(offs), np.concatenate(mems)


def spec_day_tables(
    spec: ScenarioSpec, weather_by_day: dict[date, Any], params: Any, model: Any
) -> dict[date, DayTables]:
    """:class:`~wrbus_opt.energy.tables.DayTables` of each day's ``draws_per_day``
    realisations (one energy-model evaluation per realisation; shared by every block chunk
    and policy)."""
    missing = [d for d in spec.days if d not in weather_by_day]
    if missing:
        raise InputError("weather", f"day {missing[0].isoformat()}", "no weather for this day")
    out = {}
    for d, day in enumerate(spec.days):
        offs, mems = scenario_realisations(spec, int(model.n_members), d)
        out[day] = make_day_tables(weather_by_day[day], params, model, offs, mems)
    return out


def trip_normals(
    seed: int, day: date, draws: range, trip0: int, n_trips: int
) -> tuple[np.ndarray, np.ndarray]:
    """``(Z, W)`` ``(len(draws), n_trips)`` float64 of global trips ``trip0 ..``."""
    g0, g1 = trip0 // TRIP_GROUP, (trip0 + n_trips - 1) // TRIP_GROUP + 1
    z = np.empty((len(draws), (g1 - g0) * TRIP_GROUP))
    w = np.empty_like(z)
    ordinal = day.toordinal()
    for i, r in enumerate(draws):
        for g in range(g0, g1):
            ss = np.random.SeedSequence(int(seed), spawn_key=(ordinal, int(r), TRIP_STREAM, g))
            v = np.random.default_rng(ss).standard_normal(2 * TRIP_GROUP)
            sl = slice((g - g0) * TRIP_GROUP, (g - g0 + 1) * TRIP_GROUP)
            z[i, sl], w[i, sl] = v[:TRIP_GROUP], v[TRIP_GROUP:]
    a = trip0 - g0 * TRIP_GROUP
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


def draw_trip_scenarios(
    tt: Any,
    weather_by_day: dict[date, Any],
    params: Any,
    model: Any,
    spec: ScenarioSpec,
    heater: np.ndarray,
    buffer: np.ndarray,
    tables: dict[date, DayTables] | None = None,
    trip0: int = 0,
) -> TripScenarioDraws:
    """Trip and layover draws of one per-block policy on every scenario of ``spec``.

    ``tables``: precomputed :func:`spec_day_tables` (default: computed here). ``trip0``: global
    index of ``tt``'s first trip when ``tt`` is a block chunk of a larger timetable
    (:func:`~wrbus_opt.energy.timetable.timetable_blocks`), so its random numbers are that
    timetable's.
    """
    if tables is None:
        tables = spec_day_tables(spec, weather_by_day, params, model)
    n_k, n_b, n_r = len(tt.trip_block), len(tt.block_ids), spec.draws_per_day
    n_s = spec.n_scenarios
    out = {"trip": np.empty((n_k, n_s)), "lay": np.empty((n_k, n_s)),
           "leg_fuel": np.empty((n_b, n_s)), "lay_fuel": np.empty((n_b, n_s))}  # fmt: skip
    offs, mems = np.empty(n_s), np.empty(n_s, dtype=np.int64)
    k, cv = float(spec.leg_noise_scale), traction_cv(params)
    for d, day in enumerate(spec.days):
        cols = slice(d * n_r, (d + 1) * n_r)
        tab, w = tables[day], weather_by_day[day]
        z, wz = trip_normals(spec.seed, day, range(n_r), trip0, n_k)
        mom = trip_moments(tt, w, params, heater, tab, k, cv)
        out["trip"][:, cols] = trip_energy(mom, z)
        out["leg_fuel"][:, cols] = mom.fuel_l
        out["lay"][:, cols], out["lay_fuel"][:, cols] = layover_draws(
            tt, w, params, heater, buffer, tab, k, np.ascontiguousarray(wz.T)
        )  # fmt: skip
        offs[cols], mems[cols] = tab.temp_offset_c, tab.member
    return TripScenarioDraws(
        trip_kwh=out["trip"], lay_kwh=out["lay"], leg_fuel_l=out["leg_fuel"],
        lay_fuel_l=out["lay_fuel"],
        day_index=np.repeat(np.arange(len(spec.days)), n_r), temp_offset_c=offs, member=mems,
    )  # fmt: skip
