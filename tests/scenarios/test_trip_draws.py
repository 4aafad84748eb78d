"""Trip-level scenario draws (eq. trip_draw): keying shared with the leg-level generator,
independence of block chunking and day subsets, and statistical agreement with the leg-level
draws' trip sums."""

from __future__ import annotations

import math
from datetime import date

import numpy as np
import pytest
from synthetic import ThreeMembers, fleet_tables
from synthetic import sine_weather as weather

import wrbus_opt.scenarios.trip_draws as trip_draws
from wrbus_opt.energy.context import EnergyContext
from wrbus_opt.energy.physics.batch import leg_energy_batch
from wrbus_opt.energy.physics.legs import timetable_from_tables
from wrbus_opt.energy.physics.model import PhysicsModel
from wrbus_opt.energy.physics.moments import trip_moments, truncation_mass_kwh
from wrbus_opt.energy.physics.tables import make_day_tables
from wrbus_opt.energy.timetable import block_trip_range, timetable_blocks
from wrbus_opt.parameters import make_parameters
from wrbus_opt.scenarios.leg_draws import draw_scenarios
from wrbus_opt.scenarios.spec import ScenarioSpec, scenario_realisations
from wrbus_opt.scenarios.trip_draws import (
    day_trip_draws,
    draw_trip_scenarios,
    spec_day_tables,
    trip_normals,
)

DAY1, DAY2, DAY3 = date(2019, 1, 21), date(2019, 1, 22), date(2019, 2, 3)
PARAMS = make_parameters({"ffh_thermal_kw": 12.0})  # heater capacity inside the demand range


WEATHER = {DAY1: weather(DAY1), DAY2: weather(DAY2, -8.0), DAY3: weather(DAY3, -22.0)}


def spec(days=(DAY1,), draws=6, seed=7, realised=False, noise=1.5, sd_c=1.5):
    return ScenarioSpec(tuple(days), draws, seed, sd_c, noise, realised)


def policy(n_b):
    heater = np.arange(n_b) % 3 != 1
    return heater, np.where(heater, 1.1, 1.0)


FIELDS = ("trip_kwh", "lay_kwh", "leg_fuel_l", "lay_fuel_l", "day_index", "temp_offset_c",
          "member")  # fmt: skip


# keying ------------------------------------------------------------------------------------


@pytest.mark.parametrize("realised", [False, True])
def test_realisations_equal_leg_level_offsets_and_members(realised):
    tt = timetable_from_tables(*fleet_tables(2, 2, 2))
    sp = spec(days=(DAY1, DAY2, DAY3), draws=40, realised=realised)
    model = ThreeMembers()
    d = draw_scenarios(EnergyContext(tt, WEATHER, PARAMS, model), sp, *policy(tt.n_blocks))
    offs, mems = scenario_realisations(sp, model.n_members)
    np.testing.assert_array_equal(offs, d.temp_offset_c)
    np.testing.assert_array_equal(mems, d.member)
    assert mems.dtype.kind == "i" and set(np.unique(mems)) == {0, 1, 2}
    if realised:
        assert np.all(offs == 0.0)
    else:
        assert np.std(offs) > 0.5
    for di in range(3):
        o, m = scenario_realisations(sp, model.n_members, di)
        np.testing.assert_array_equal(o, d.temp_offset_c[d.day_index == di])
        np.testing.assert_array_equal(m, d.member[d.day_index == di])
    # the trip-level draws carry the same realisations
    t = draw_trip_scenarios(EnergyContext(tt, WEATHER, PARAMS, model), sp, *policy(tt.n_blocks))
    np.testing.assert_array_equal(t.temp_offset_c, d.temp_offset_c)
    np.testing.assert_array_equal(t.member, d.member)
    np.testing.assert_array_equal(t.day_index, d.day_index)


# the per-day step -------------------------------------------------------------------------


def test_day_step_shares_trips_by_heater_and_equals_single_policy_draws():
    """``day_trip_draws`` on several policies (as a scoring task calls it) gives each policy
    exactly the draws of ``draw_trip_scenarios`` of that policy alone; trip energies are
    computed once per heater vector (policies with the same heater share the array)."""
    tt = timetable_from_tables(*fleet_tables(5, 3, 2))
    n_b = tt.n_blocks
    sp = spec(days=(DAY1, DAY3), draws=4)
    model = ThreeMembers()
    h_mixed, b_mixed = policy(n_b)
    pols = [(h_mixed, b_mixed), (np.ones(n_b, bool), np.full(n_b, 1.2)),
            (h_mixed.copy(), np.ones(n_b)), (np.ones(n_b, bool), np.ones(n_b))]  # fmt: skip
    tables = spec_day_tables(sp, WEATHER, PARAMS, model)
    for d, day in enumerate(sp.days):
        got = list(day_trip_draws(EnergyContext(tt, WEATHER, PARAMS, model, tables), sp, day, pols))
        assert [i for i, _ in got] == [0, 2, 1, 3]  # grouped by heater, first appearance
        by = dict(got)
        assert by[0].trip_kwh is by[2].trip_kwh and by[1].trip_kwh is by[3].trip_kwh
        assert not np.array_equal(by[0].lay_kwh, by[2].lay_kwh)  # buffers lengthen layovers
        cols = slice(d * sp.draws_per_day, (d + 1) * sp.draws_per_day)
        for i, pol in enumerate(pols):
            ref = draw_trip_scenarios(
                EnergyContext(tt, WEATHER, PARAMS, model, tables=tables), sp, *pol
            )
            np.testing.assert_array_equal(by[i].trip_kwh, ref.trip_kwh[:, cols])
            np.testing.assert_array_equal(by[i].lay_kwh, ref.lay_kwh[:, cols])
            np.testing.assert_array_equal(by[i].leg_fuel_l, ref.leg_fuel_l[:, cols])
            np.testing.assert_array_equal(by[i].lay_fuel_l, ref.lay_fuel_l[:, cols])


# chunking and subsets ----------------------------------------------------------------------


def _assert_rows(part, whole, k0, k1, b0, b1, cols=slice(None)):
    np.testing.assert_array_equal(part.trip_kwh, whole.trip_kwh[k0:k1, cols])
    np.testing.assert_array_equal(part.lay_kwh, whole.lay_kwh[k0:k1, cols])
    np.testing.assert_array_equal(part.leg_fuel_l, whole.leg_fuel_l[b0:b1, cols])
    np.testing.assert_array_equal(part.lay_fuel_l, whole.lay_fuel_l[b0:b1, cols])
    np.testing.assert_array_equal(part.temp_offset_c, whole.temp_offset_c[cols])
    np.testing.assert_array_equal(part.member, whole.member[cols])


def test_block_chunk_equals_rows_of_whole_small_groups(monkeypatch):
    """With a stream group of 2 trips, chunks cut across groups: each chunk's draws are its
    rows of the whole timetable's (the group size keys the streams; the chunking does not)."""
    monkeypatch.setattr(trip_draws, "TRIP_STREAM_GROUP", 2)
    tt = timetable_from_tables(*fleet_tables(7, 3, 2))
    sp = spec(days=(DAY1, DAY2), draws=5)
    model = ThreeMembers()
    heater, buffer = policy(tt.n_blocks)
    whole = draw_trip_scenarios(EnergyContext(tt, WEATHER, PARAMS, model), sp, heater, buffer)
    tables = spec_day_tables(sp, WEATHER, PARAMS, model)
    for b0, b1 in ((1, 3), (2, 7), (0, 1), (5, 6), (0, 7)):
        k0, k1 = block_trip_range(tt, b0, b1)
        assert k0 % 2 == 1 or k1 % 2 == 1 or (b0, b1) in ((0, 7), (0, 1))  # odd edges
        part_tt = timetable_blocks(tt, b0, b1)
        for tabs in (None, tables):
            part = draw_trip_scenarios(
                EnergyContext(part_tt, WEATHER, PARAMS, model, tables=tabs),
                sp,
                heater[b0:b1],
                buffer[b0:b1],
                trip0=k0,
            )
            _assert_rows(part, whole, k0, k1, b0, b1)
    # the whole timetable with precomputed tables is the same as without
    again = draw_trip_scenarios(
        EnergyContext(tt, WEATHER, PARAMS, model, tables=tables), sp, heater, buffer
    )
    for f in FIELDS:
        np.testing.assert_array_equal(getattr(again, f), getattr(whole, f), err_msg=f)
    # a chunk drawn with the wrong trip0 is not the same (the keying really is by global trip)
    k0, k1 = block_trip_range(tt, 2, 7)
    wrong = draw_trip_scenarios(
        EnergyContext(timetable_blocks(tt, 2, 7), WEATHER, PARAMS, model),
        sp,
        heater[2:7],
        buffer[2:7],
        trip0=0,
    )
    assert not np.array_equal(wrong.trip_kwh, whole.trip_kwh[k0:k1])


def test_block_chunk_straddling_default_trip_group():
    g = trip_draws.TRIP_STREAM_GROUP  # the shipped group size, whatever it is
    b_mid = g // 5
    tt = timetable_from_tables(*fleet_tables(b_mid + 3, 5, 2))
    sp = spec(days=(DAY1, DAY3), draws=3)
    model = PhysicsModel(gain=1.1)
    heater, buffer = policy(tt.n_blocks)
    whole = draw_trip_scenarios(EnergyContext(tt, WEATHER, PARAMS, model), sp, heater, buffer)
    b0, b1 = b_mid - 1, b_mid + 2
    k0, k1 = block_trip_range(tt, b0, b1)
    assert k0 < g < k1
    part = draw_trip_scenarios(
        EnergyContext(timetable_blocks(tt, b0, b1), WEATHER, PARAMS, model),
        sp,
        heater[b0:b1],
        buffer[b0:b1],
        trip0=k0,
    )
    _assert_rows(part, whole, k0, k1, b0, b1)


def test_day_and_draw_subsets_equal_columns():
    tt = timetable_from_tables(*fleet_tables(4, 3, 2))
    model = ThreeMembers()
    pol = policy(tt.n_blocks)
    n_k, n_b = tt.n_trips, tt.n_blocks
    whole = draw_trip_scenarios(
        EnergyContext(tt, WEATHER, PARAMS, model), spec(days=(DAY1, DAY2, DAY3)), *pol
    )
    sub = draw_trip_scenarios(
        EnergyContext(tt, WEATHER, PARAMS, model), spec(days=(DAY3, DAY1)), *pol
    )
    _assert_rows(sub, whole, 0, n_k, 0, n_b, cols=np.r_[12:18, 0:6])
    np.testing.assert_array_equal(sub.day_index, np.repeat([0, 1], 6))
    fewer = draw_trip_scenarios(
        EnergyContext(tt, WEATHER, PARAMS, model), spec(days=(DAY2,), draws=4), *pol
    )
    _assert_rows(fewer, whole, 0, n_k, 0, n_b, cols=slice(6, 10))


def test_same_seed_same_draws_other_seed_different():
    tt = timetable_from_tables(*fleet_tables(3, 3, 2))
    model = ThreeMembers()
    pol = policy(tt.n_blocks)
    sp = spec(days=(DAY1, DAY2), draws=8)
    a = draw_trip_scenarios(EnergyContext(tt, WEATHER, PARAMS, model), sp, *pol)
    b = draw_trip_scenarios(EnergyContext(tt, WEATHER, PARAMS, model), sp, *pol)
    c = draw_trip_scenarios(EnergyContext(tt, WEATHER, PARAMS, model), spec(days=(DAY1, DAY2), draws=8,
                                                             seed=8), *pol)  # fmt: skip
    for f in FIELDS:
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f), err_msg=f)
    assert not np.array_equal(a.trip_kwh, c.trip_kwh)
    assert not np.array_equal(a.lay_kwh, c.lay_kwh)
    assert not np.array_equal(a.temp_offset_c, c.temp_offset_c)
    # within a seed every (scenario, trip) gets its own normal
    assert len(np.unique(a.trip_kwh)) == a.trip_kwh.size


# statistics --------------------------------------------------------------------------------


def test_trip_draws_agree_with_leg_level_trip_sums():
    tt = timetable_from_tables(*fleet_tables(6, 4, 3, seed=9))
    n_k, n_b, r = tt.n_trips, tt.n_blocks, 150
    sp = spec(days=(DAY1, DAY3), draws=r, seed=21)
    model = ThreeMembers()
    heater, buffer = policy(n_b)
    legs = draw_scenarios(EnergyContext(tt, WEATHER, PARAMS, model), sp, heater, buffer)
    trips = draw_trip_scenarios(EnergyContext(tt, WEATHER, PARAMS, model), sp, heater, buffer)
    np.testing.assert_array_equal(trips.temp_offset_c, legs.temp_offset_c)
    np.testing.assert_array_equal(trips.member, legs.member)
    e_leg = np.add.reduceat(legs.leg_kwh, tt.trip_first_leg, axis=0, dtype=np.float64)
    mean, var = np.empty((n_k, sp.n_scenarios)), np.empty((n_k, sp.n_scenarios))
    lay_mu, lay_sd = np.ones_like(mean), np.ones_like(mean)
    for d, day in enumerate(sp.days):
        cols = slice(d * r, (d + 1) * r)
        offs, mems = legs.temp_offset_c[cols], legs.member[cols]
        tab = make_day_tables(WEATHER[day], PARAMS, model, offs, mems)
        mom = trip_moments(tt, WEATHER[day], PARAMS, heater, tab, sp.leg_noise_scale,
                           PARAMS.traction_cv)  # fmt: skip
        mean[:, cols], var[:, cols] = mom.mean_kwh, mom.var_kwh2
        # truncation at zero is negligible here: what it adds to a trip's standardized
        # residual is far below the Monte Carlo error of the checks below
        be = leg_energy_batch(tt, WEATHER[day], PARAMS, model, heater, buffer, offs, mems)
        sd_leg = np.hypot(sp.leg_noise_scale * be.cabin_sd_kwh.astype(float),
                          PARAMS.traction_cv * be.traction_kwh.astype(float))  # fmt: skip
        trunc = truncation_mass_kwh(be.total_kwh.astype(float), sd_leg)  # (R, L)
        trunc_trip = np.add.reduceat(trunc, tt.trip_first_leg, axis=1).T
        assert np.max(trunc_trip / np.sqrt(mom.var_kwh2)) < 1e-3 / math.sqrt(n_k * sp.n_scenarios)
        # the trip-level draws are eq. trip_draw with the trip_normals of the keying
        z, w = trip_normals(sp.seed, day, range(r), 0, n_k)
        np.testing.assert_allclose(trips.trip_kwh[:, cols], mom.mean_kwh + np.sqrt(
            mom.var_kwh2) * z.T, rtol=1e-13)  # fmt: skip
        lay = np.maximum(be.lay_kwh + sp.leg_noise_scale * be.lay_sd_kwh * w, 0.0)
        lay_mu[:, cols], lay_sd[:, cols] = be.lay_kwh.T, sp.leg_noise_scale * be.lay_sd_kwh.T
        np.testing.assert_allclose(trips.lay_kwh[:, cols], lay.T, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(trips.leg_fuel_l[:, cols], mom.fuel_l, rtol=1e-12)
    assert np.all(var > 0) and np.all(np.unique(legs.member) == [0, 1, 2])
    n = n_k * sp.n_scenarios
    assert n >= 5000
    for e in (e_leg, trips.trip_kwh):
        res = ((e - mean) / np.sqrt(var)).ravel()
        assert abs(res.mean()) < 4.0 / math.sqrt(n)
        # sample variance of n iid N(0, 1): sd sqrt(2 / (n - 1))
        assert abs(res.var(ddof=1) - 1.0) < 4.0 * math.sqrt(2.0 / (n - 1))
        # and normal tails: fraction beyond 2 sd (p = 0.0455, binomial sd)
        p2 = math.erfc(2.0 / math.sqrt(2.0))
        assert abs(np.mean(np.abs(res) > 2.0) - p2) < 4.0 * math.sqrt(p2 * (1 - p2) / n)
    # per-trip means: paired by scenario (same offset, member), the difference has mean 0 and
    # variance 2 V_ks per scenario
    diff = (e_leg - trips.trip_kwh).mean(axis=1)
    se = np.sqrt(2.0 * var.sum(axis=1)) / sp.n_scenarios
    np.testing.assert_array_less(np.abs(diff), 4.0 * se)
    # the shared offset/member spread dominates the per-trip means' sampling error unpaired
    assert np.all(e_leg.std(axis=1) > 2.0 * np.sqrt(var.mean(axis=1)))
    # heater fuel: means at (o, m) on both paths; layover fuel from the same float64 code
    np.testing.assert_allclose(trips.leg_fuel_l, legs.leg_fuel_l, rtol=1e-5)
    np.testing.assert_allclose(trips.lay_fuel_l, legs.lay_fuel_l, rtol=1e-12)
    assert trips.leg_fuel_l[heater].min() > 0 and np.all(trips.leg_fuel_l[~heater] == 0)
    # layovers: same formula, different normals: both standardized residuals ~ N(0, 1)
    lay = tt.lay_after_trip
    # selected on (mu, sd) only, not on the draws: sd > 0 (heater layovers far below capacity
    # have none) and the truncation at zero negligible
    noisy = lay[:, None] & (lay_sd > 0.0) & (lay_mu > 6.0 * lay_sd)
    n_lay = int(noisy.sum())
    assert n_lay > 2000
    for e in (legs.lay_kwh, trips.lay_kwh):
        res = (e[noisy] - lay_mu[noisy]) / lay_sd[noisy]
        assert abs(res.mean()) < 4.0 / math.sqrt(n_lay)
        assert abs(res.var(ddof=1) - 1.0) < 4.0 * math.sqrt(2.0 / (n_lay - 1))
    assert np.all(trips.lay_kwh[~lay] == 0.0)
