"""Tests of the pure-data scenario generator: statistics, common random numbers, seeding."""

from __future__ import annotations

from datetime import date

import numpy as np
import pytest
from synthetic import ThreeMembers
from synthetic import sine_weather as weather
from test_kernel import make_timetable

from wrbus_opt.energy.context import EnergyContext
from wrbus_opt.energy.physics.legs import leg_energy
from wrbus_opt.energy.physics.model import PhysicsModel
from wrbus_opt.errors import InputError
from wrbus_opt.parameters import make_parameters
from wrbus_opt.scenarios.leg_draws import draw_scenarios
from wrbus_opt.scenarios.leg_noise import scenario_normals
from wrbus_opt.scenarios.spec import ScenarioSpec

DAY1, DAY2 = date(2019, 1, 21), date(2019, 1, 22)
PARAMS = make_parameters({})
DEFAULT_TRACTION_CV = PARAMS.traction_cv  # the catalogue default


def timetable():
    blocks = [[[1.0, 0.8, 1.2]] * 4, [[0.6, 0.9]] * 3, [[1.5]] * 2]
    tt = make_timetable(blocks)
    return tt


def spec(days=(DAY1,), draws=50, seed=7, realised=True, noise=1.0, sd_c=1.5):
    return ScenarioSpec(tuple(days), draws, seed, sd_c, noise, realised)


def block_energy(tt, draws):
    leg = np.asarray(draws.leg_kwh, dtype=np.float64)
    lay = np.asarray(draws.lay_kwh, dtype=np.float64)
    n_b = len(tt.block_ids)
    return np.stack(
        [np.bincount(tt.leg_block, leg[:, s], n_b) + np.bincount(tt.trip_block, lay[:, s], n_b)
         for s in range(leg.shape[1])], axis=1,
    )  # fmt: skip


def test_block_energy_variance_matches_analytic_member_model():
    tt = timetable()
    model = ThreeMembers()
    n_b = len(tt.block_ids)
    heater, buffer = np.zeros(n_b, bool), np.ones(n_b)
    w = weather(DAY1)
    r = 3000
    d = draw_scenarios(EnergyContext(tt, {DAY1: w}, PARAMS, model), spec(draws=r), heater, buffer)
    e_b = block_energy(tt, d)
    # independent calculation: mixture over members of (mean, independent noise variance)
    mu, var, mu_leg = [], [], []
    for m in range(3):
        le = leg_energy(tt, w, PARAMS, model, heater, buffer, member=m)
        mu_leg.append(le.total_kwh)
        mu.append(np.bincount(tt.leg_block, le.total_kwh, n_b)
                  + np.bincount(tt.trip_block, le.lay_kwh, n_b))  # fmt: skip
        v_leg = le.cabin_sd_kwh**2 + (DEFAULT_TRACTION_CV * le.traction_kwh) ** 2
        var.append(np.bincount(tt.leg_block, v_leg, n_b)
                   + np.bincount(tt.trip_block, le.lay_sd_kwh**2, n_b))  # fmt: skip
        assert np.all(le.total_kwh > 6 * np.sqrt(v_leg))  # truncation at 0 is negligible
    mu, var = np.array(mu), np.array(var)
    mean_expected = mu.mean(axis=0)
    var_expected = var.mean(axis=0) + mu.var(axis=0)
    assert np.all(mu.var(axis=0) > var.mean(axis=0))  # shared member error dominates
    se_mean = np.sqrt(var_expected / r)
    np.testing.assert_array_less(np.abs(e_b.mean(axis=1) - mean_expected), 4 * se_mean)
    np.testing.assert_allclose(e_b.var(axis=1, ddof=1), var_expected, rtol=0.12)
    # legs of different blocks are positively correlated through the shared member
    i, j = 0, int(np.flatnonzero(tt.leg_block == 2)[0])
    mu_leg = np.array(mu_leg)
    cov_expected = np.mean(
        (mu_leg[:, i] - mu_leg[:, i].mean()) * (mu_leg[:, j] - mu_leg[:, j].mean())
    )
    assert cov_expected > 0
    cov = np.cov(d.leg_kwh[i].astype(float), d.leg_kwh[j].astype(float))[0, 1]
    assert cov == pytest.approx(cov_expected, rel=0.2)


def test_forecast_offset_variance_matches_gauss_hermite():
    tt = timetable()
    model = PhysicsModel()
    n_b = len(tt.block_ids)
    heater, buffer = np.zeros(n_b, bool), np.ones(n_b)
    w = weather(DAY1)
    r, sd_c = 2000, 1.5
    d = draw_scenarios(
        EnergyContext(tt, {DAY1: w}, PARAMS, model), spec(draws=r, realised=False), heater, buffer
    )
    assert np.std(d.temp_offset_c) == pytest.approx(sd_c, rel=0.1)
    e_b = block_energy(tt, d)
    x, wt = np.polynomial.hermite_e.hermegauss(24)
    wt = wt / wt.sum()
    mus, vs = [], []
    for node in x:
        le = leg_energy(tt, w, PARAMS, model, heater, buffer, temp_offset_c=sd_c * node)
        mus.append(np.bincount(tt.leg_block, le.total_kwh, n_b)
                   + np.bincount(tt.trip_block, le.lay_kwh, n_b))  # fmt: skip
        vs.append(np.bincount(tt.leg_block, (DEFAULT_TRACTION_CV * le.traction_kwh) ** 2, n_b))
    mus, vs = np.array(mus), np.array(vs)
    mean_o = wt @ mus
    var_expected = wt @ vs + wt @ (mus - mean_o) ** 2
    np.testing.assert_allclose(e_b.var(axis=1, ddof=1), var_expected, rtol=0.15)


def test_common_random_numbers_across_policies():
    tt = timetable()
    model = ThreeMembers()
    n_b = len(tt.block_ids)
    w = {DAY1: weather(DAY1), DAY2: weather(DAY2, -10.0)}
    sp = spec(days=(DAY1, DAY2), draws=20, realised=False, noise=0.0)
    off = draw_scenarios(EnergyContext(tt, w, PARAMS, model), sp, np.zeros(n_b, bool), np.ones(n_b))
    on = draw_scenarios(
        EnergyContext(tt, w, PARAMS, model), sp, np.ones(n_b, bool), np.full(n_b, 1.1)
    )
    np.testing.assert_array_equal(off.temp_offset_c, on.temp_offset_c)
    np.testing.assert_array_equal(off.member, on.member)
    assert len(np.unique(off.member)) == 3
    # with no cabin noise the only leg noise is traction, which the heater does not change
    for s in (0, 7, 33):
        day = sp.days[off.day_index[s]]
        z = scenario_normals(
            sp.seed, day, s % sp.draws_per_day, len(tt.leg_block), len(tt.trip_block)
        )
        for d, heat in ((off, False), (on, True)):
            le = leg_energy(tt, w[day], PARAMS, model, np.full(n_b, heat),
                            np.full(n_b, 1.1 if heat else 1.0),
                            temp_offset_c=d.temp_offset_c[s], member=int(d.member[s]))  # fmt: skip
            y = (d.leg_kwh[:, s] - le.total_kwh) / (DEFAULT_TRACTION_CV * le.traction_kwh)
            np.testing.assert_allclose(y, z.leg_y, atol=1e-4)
    # fitting a heater never raises electric energy (cold day: P_par <= min(Q, cap)/COP)
    assert np.all(on.leg_kwh <= off.leg_kwh)
    assert np.all(on.leg_fuel_l >= off.leg_fuel_l) and on.leg_fuel_l.sum() > 0
    assert np.all(off.leg_fuel_l == 0)


def test_seeding_reproducible_and_subset_consistent():
    tt = timetable()
    model = ThreeMembers()
    n_b = len(tt.block_ids)
    w = {DAY1: weather(DAY1), DAY2: weather(DAY2)}
    args = (np.zeros(n_b, bool), np.ones(n_b))
    a = draw_scenarios(EnergyContext(tt, w, PARAMS, model), spec(days=(DAY1, DAY2), draws=5), *args)
    b = draw_scenarios(EnergyContext(tt, w, PARAMS, model), spec(days=(DAY1, DAY2), draws=5), *args)
    c = draw_scenarios(
        EnergyContext(tt, w, PARAMS, model), spec(days=(DAY1, DAY2), draws=5, seed=8), *args
    )
    sub = draw_scenarios(EnergyContext(tt, w, PARAMS, model), spec(days=(DAY2,), draws=5), *args)
    np.testing.assert_array_equal(a.leg_kwh, b.leg_kwh)
    np.testing.assert_array_equal(a.lay_kwh, b.lay_kwh)
    assert not np.array_equal(a.leg_kwh, c.leg_kwh)
    np.testing.assert_array_equal(a.leg_kwh[:, 5:], sub.leg_kwh)  # any subset reproducible
    assert a.leg_kwh.dtype == np.float32 and a.leg_kwh.shape == (len(tt.leg_block), 10)
    assert np.all(a.leg_kwh >= 0) and np.all(a.lay_kwh >= 0)


def test_spec_and_weather_validation():
    with pytest.raises(InputError, match="draws_per_day"):
        ScenarioSpec((DAY1,), 0, 1, 1.5, 1.0, True)
    with pytest.raises(InputError, match="duplicate"):
        ScenarioSpec((DAY1, DAY1), 2, 1, 1.5, 1.0, True)
    tt = timetable()
    n_b = len(tt.block_ids)
    with pytest.raises(InputError, match="2019-01-22"):
        draw_scenarios(
            EnergyContext(tt, {DAY1: weather(DAY1)}, PARAMS, PhysicsModel()),
            spec(days=(DAY1, DAY2)),
            np.zeros(n_b, bool),
            np.ones(n_b),
        )


def _mixed_policy(n_b):
    return np.arange(n_b) % 2 == 0, np.where(np.arange(n_b) % 2 == 0, 1.1, 1.0)


def test_batched_realised_is_bit_identical_to_per_draw():
    tt = timetable()
    n_b = len(tt.block_ids)
    w = {DAY1: weather(DAY1), DAY2: weather(DAY2, -8.0)}
    p = make_parameters({"ffh_thermal_kw": 5.0})  # heater capacity inside the demand range
    sp = spec(days=(DAY1, DAY2), draws=13, realised=True)
    ref = draw_scenarios(
        EnergyContext(tt, w, p, ThreeMembers()), sp, *_mixed_policy(n_b), batched=False
    )
    got = draw_scenarios(EnergyContext(tt, w, p, ThreeMembers()), sp, *_mixed_policy(n_b))
    for f in ("leg_kwh", "lay_kwh", "leg_fuel_l", "lay_fuel_l", "day_index", "temp_offset_c",
              "member"):  # fmt: skip
        np.testing.assert_array_equal(getattr(got, f), getattr(ref, f), err_msg=f)
    for c, v in ref.component_kwh.items():
        np.testing.assert_array_equal(got.component_kwh[c], v, err_msg=c)
    assert got.leg_kwh.dtype == np.float32 and got.leg_kwh.flags.c_contiguous


@pytest.mark.parametrize("model", [ThreeMembers(), PhysicsModel(gain=1.1)])
def test_batched_offsets_equal_per_draw_within_float32(model, monkeypatch):
    import wrbus_opt.scenarios.leg_draws as leg_draws

    monkeypatch.setattr(leg_draws, "DRAW_CHUNK", 4)  # several chunks per day
    tt = timetable()
    n_b = len(tt.block_ids)
    w = {DAY1: weather(DAY1), DAY2: weather(DAY2, -8.0)}
    p = make_parameters({"ffh_thermal_kw": 5.0})
    sp = spec(days=(DAY1, DAY2), draws=9, realised=False)
    ref = draw_scenarios(EnergyContext(tt, w, p, model), sp, *_mixed_policy(n_b), batched=False)
    got = draw_scenarios(EnergyContext(tt, w, p, model), sp, *_mixed_policy(n_b))
    np.testing.assert_array_equal(got.temp_offset_c, ref.temp_offset_c)
    np.testing.assert_array_equal(got.member, ref.member)
    assert np.std(got.temp_offset_c) > 0.5  # offsets really vary
    # legs: float32 arithmetic (a few float32 ulp); layovers: the same float64 code
    np.testing.assert_allclose(got.leg_kwh, ref.leg_kwh, rtol=3e-6, atol=1e-6)
    np.testing.assert_array_equal(got.lay_kwh, ref.lay_kwh)
    np.testing.assert_array_equal(got.lay_fuel_l, ref.lay_fuel_l)
    np.testing.assert_allclose(got.leg_fuel_l, ref.leg_fuel_l, rtol=1e-6)
    assert ref.leg_fuel_l.sum() > 0
    for c, v in ref.component_kwh.items():
        np.testing.assert_allclose(got.component_kwh[c], v, rtol=1e-6, err_msg=c)


def test_noise_object_reused_and_checked():
    from wrbus_opt.scenarios.leg_noise import scenario_noise

    tt = timetable()
    n_b = len(tt.block_ids)
    n_l, n_k = len(tt.leg_block), len(tt.trip_block)
    w = {DAY1: weather(DAY1), DAY2: weather(DAY2)}
    sp = spec(days=(DAY1, DAY2), draws=6, realised=False)
    one = scenario_noise(sp, n_l, n_k, workers=1)
    two = scenario_noise(sp, n_l, n_k, workers=2)
    np.testing.assert_array_equal(one.leg_z, two.leg_z)
    for s in (0, 7, 11):  # row s is scenario_normals of scenario s
        z = scenario_normals(sp.seed, sp.days[s // 6], s % 6, n_l, n_k)
        np.testing.assert_array_equal(one.leg_y[s], z.leg_y)
        np.testing.assert_array_equal(one.lay_z[s], z.lay_z)
        assert one.offset_z[s] == z.offset_z and one.member_u[s] == z.member_u
    pol = (np.zeros(n_b, bool), np.ones(n_b))
    a = draw_scenarios(EnergyContext(tt, w, PARAMS, ThreeMembers()), sp, *pol, noise=one)
    b = draw_scenarios(EnergyContext(tt, w, PARAMS, ThreeMembers()), sp, *pol)  # generates its own
    np.testing.assert_array_equal(a.leg_kwh, b.leg_kwh)
    with pytest.raises(InputError, match="noise"):
        draw_scenarios(
            EnergyContext(tt, w, PARAMS, ThreeMembers()),
            spec(days=(DAY1, DAY2), draws=5),
            *pol,
            noise=one,
        )


def test_uncached_chunked_generation_equals_reference(monkeypatch):
    import wrbus_opt.scenarios.leg_draws as leg_draws
    import wrbus_opt.scenarios.leg_noise as leg_noise

    monkeypatch.setattr(leg_noise, "NOISE_CACHE_BYTES", 0)  # generate chunk by chunk
    monkeypatch.setattr(leg_draws, "DRAW_CHUNK", 3)
    monkeypatch.setattr(leg_noise, "_NOISE_CACHE", {})
    tt = timetable()
    n_b = len(tt.block_ids)
    w = {DAY1: weather(DAY1)}
    sp = spec(draws=8, realised=True)
    ref = draw_scenarios(
        EnergyContext(tt, w, PARAMS, ThreeMembers()), sp, *_mixed_policy(n_b), batched=False
    )
    got = draw_scenarios(
        EnergyContext(tt, w, PARAMS, ThreeMembers()), sp, *_mixed_policy(n_b), workers=2
    )
    assert leg_noise._NOISE_CACHE == {}
    np.testing.assert_array_equal(got.leg_kwh, ref.leg_kwh)
    np.testing.assert_array_equal(got.lay_kwh, ref.lay_kwh)
