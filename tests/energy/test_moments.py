"""Trip moments (eqs. trip_mean, trip_var) against per-realisation leg energies, the truncation
mass against closed forms and Monte Carlo, and block slices of a timetable."""

from __future__ import annotations

import math

import numpy as np
import pytest
from synthetic import ToyEnsemble as _Ensemble
from synthetic import const_weather as _weather
from synthetic import fleet_tables
from synthetic import leg_tables as _tables

from wrbus_opt.energy.physics.leg_constants import drag_linear_traction
from wrbus_opt.energy.physics.legs import leg_energy, leg_profile, timetable_from_tables
from wrbus_opt.energy.physics.model import PhysicsModel
from wrbus_opt.energy.physics.moments import trip_moments, truncation_mass_kwh
from wrbus_opt.energy.physics.tables import make_day_tables
from wrbus_opt.energy.physics.traction import air_density_kg_m3
from wrbus_opt.energy.timetable import block_trip_range, timetable_blocks
from wrbus_opt.errors import InputError
from wrbus_opt.parameters import make_parameters


@pytest.fixture
def tt():
    return timetable_from_tables(*_tables())


WEATHER = _weather(-12.0 + 6.0 * np.sin(np.arange(36) / 3.0))
OFFSETS = np.array([-3.0, -1.0, 0.0, 0.5, 2.5, 4.0, 0.0])
K_NOISE, CV = 1.3, 0.07


def expected_moments(tt, w, p, model, heater, offsets, members, k, cv):
    """Independent calculation: trip sums of one float64 ``leg_energy`` per realisation.

    Returns ``(mean (K, R), var (K, R), fuel (B, R), [LegEnergy of each realisation])``.
    """
    n_k, n_b = tt.n_trips, tt.n_blocks
    means, vars_, fuels, les = [], [], [], []
    for o, m in zip(offsets, members, strict=True):
        le = leg_energy(tt, w, p, model, heater, np.ones(n_b), temp_offset_c=float(o),
                        member=None if m < 0 else int(m))  # fmt: skip
        v = (k * le.cabin_sd_kwh) ** 2 + (cv * le.traction_kwh) ** 2
        means.append(np.bincount(tt.leg_trip, weights=le.total_kwh, minlength=n_k))
        vars_.append(np.bincount(tt.leg_trip, weights=v, minlength=n_k))
        fuels.append(np.bincount(tt.leg_block, weights=le.fuel_l, minlength=n_b))
        les.append(le)
    return np.array(means).T, np.array(vars_).T, np.array(fuels).T, les


def heater_regimes(tt, p, heater, les_on, les_off):
    """Count heater legs (with running time) whose demand is above / below / around capacity.

    From leg_energy outputs only: delivered heat ``fuel eta LHV / t`` equals the capacity above
    it; with a factor sd the heater leg's sd over the no-heater sd is the slope
    ``Phi((Q - cap) / sd_Q)``, strictly inside (0, 1) around the capacity.
    """
    cap = p.ffh_efficiency * p.ffh_thermal_kw
    t_h = (tt.leg_duration_s + tt.leg_dwell_s) / 3600.0
    heat = heater[tt.leg_block] & (t_h > 0)
    seen = {"above": 0, "below": 0, "around": 0}
    for on, off in zip(les_on, les_off, strict=True):
        d = on.fuel_l[heat] * p.ffh_efficiency * p.fuel_lhv_kwh_per_l / t_h[heat]
        seen["above"] += int(np.sum(np.isclose(d, cap, rtol=1e-9)))
        seen["below"] += int(np.sum(d < cap * (1.0 - 1e-6)))
        sd_off = off.cabin_sd_kwh[heat]
        ok = sd_off > 0
        slope = on.cabin_sd_kwh[heat][ok] / sd_off[ok]
        seen["around"] += int(np.sum((slope > 1e-3) & (slope < 1.0 - 1e-3)))
    return seen


def _check(got, mean, var, fuel, rtol):
    scale_v = max(var.max(), 1e-30)
    np.testing.assert_allclose(got.mean_kwh, mean, rtol=rtol, atol=rtol * mean.max())
    np.testing.assert_allclose(got.var_kwh2, var, rtol=rtol, atol=rtol * scale_v)
    np.testing.assert_allclose(got.fuel_l, fuel, rtol=rtol, atol=rtol * max(fuel.max(), 1e-30))


HEATERS = {"off": [False, False], "on": [True, True], "A": [True, False], "B": [False, True]}


@pytest.mark.parametrize("model_name", ["physics", "ensemble"])
def test_trip_moments_equal_trip_sums_of_leg_energy(tt, model_name):
    if model_name == "physics":
        model, members = PhysicsModel(gain=1.1), np.zeros(len(OFFSETS), dtype=int)
    else:
        model, members = _Ensemble(), np.array([0, 1, 2, -1, 0, 2, 1])
    seen = {"above": 0, "below": 0, "around": 0}
    for thermal_kw in (5.0, 12.0, 16.0, 60.0):
        p = make_parameters({"ffh_thermal_kw": thermal_kw})
        les_off = None
        for name, heater in HEATERS.items():
            heater = np.array(heater)
            tables = make_day_tables(WEATHER, p, model, OFFSETS, members)
            got = trip_moments(tt, WEATHER, p, heater, tables, K_NOISE, CV)
            mean, var, fuel, les = expected_moments(tt, WEATHER, p, model, heater, OFFSETS,
                                                    members, K_NOISE, CV)  # fmt: skip
            assert got.mean_kwh.shape == (tt.n_trips, len(OFFSETS))
            assert got.fuel_l.shape == (tt.n_blocks, len(OFFSETS))
            _check(got, mean, var, fuel, 1e-10)
            if name == "off":
                les_off = les
                assert np.all(got.fuel_l == 0.0)
            else:
                assert np.all(got.fuel_l[heater] > 0.0)
                if model_name == "ensemble" and name == "on":
                    for key, v in heater_regimes(tt, p, heater, les, les_off).items():
                        seen[key] += v
    if model_name == "ensemble":  # the heater slope path runs in every regime
        assert all(v > 0 for v in seen.values()), seen
        assert np.all(var > 0)


def test_trip_moments_without_noise_are_the_means(tt):
    p = make_parameters({"ffh_thermal_kw": 12.0})
    members = np.array([0, 1, 2, -1, 0, 2, 1])
    tables = make_day_tables(WEATHER, p, _Ensemble(), OFFSETS, members)
    got = trip_moments(tt, WEATHER, p, np.array([True, False]), tables, 0.0, 0.0)
    mean, _, _, _ = expected_moments(tt, WEATHER, p, _Ensemble(), np.array([True, False]),
                                     OFFSETS, members, 0.0, 0.0)  # fmt: skip
    np.testing.assert_allclose(got.mean_kwh, mean, rtol=1e-10)
    assert np.all(got.var_kwh2 == 0.0)


NONLINEAR = {"decel_m_s2": 0.2, "vehicle_mass_kg": 5000.0, "drag_coefficient": 1.0,
             "frontal_area_m2": 15.0}  # fmt: skip


@pytest.mark.parametrize("thermal_kw", [5.0, 16.0])
def test_trip_moments_with_non_drag_linear_legs(tt, thermal_kw):
    p = make_parameters({**NONLINEAR, "ffh_thermal_kw": thermal_kw})
    # the case really mixes drag-linear and general-formula legs (k at the coldest hour)
    k_max = 0.5 * air_density_kg_m3((WEATHER.temp_c + OFFSETS.min()).min(), p.air_pressure_pa)
    k_max *= p.frontal_area_m2 * p.drag_coefficient
    lin = drag_linear_traction(leg_profile(tt, p), p, k_max).linear
    assert lin.any() and not lin.all()
    assert not lin[tt.trip_first_leg[0] : tt.trip_last_leg[0] + 1].all()  # a mixed trip
    assert lin[tt.trip_first_leg[0] : tt.trip_last_leg[0] + 1].any()
    for model, members in ((PhysicsModel(), np.zeros(len(OFFSETS), dtype=int)),
                           (_Ensemble(), np.array([0, 1, 2, -1, 0, 2, 1]))):  # fmt: skip
        for heater in HEATERS.values():
            heater = np.array(heater)
            tables = make_day_tables(WEATHER, p, model, OFFSETS, members)
            got = trip_moments(tt, WEATHER, p, heater, tables, K_NOISE, CV)
            mean, var, fuel, _ = expected_moments(tt, WEATHER, p, model, heater, OFFSETS,
                                                  members, K_NOISE, CV)  # fmt: skip
            _check(got, mean, var, fuel, 2e-6)  # general-formula legs: float32 arithmetic


# truncation mass ---------------------------------------------------------------------------


def test_truncation_mass_closed_forms():
    sd = np.array([0.1, 1.0, 2.5])
    np.testing.assert_allclose(truncation_mass_kwh(np.zeros(3), sd), sd / math.sqrt(2 * math.pi),
                               rtol=1e-14)  # fmt: skip
    mu = np.array([-2.0, -0.5, 0.0, 0.7, 3.0])
    np.testing.assert_array_equal(truncation_mass_kwh(mu, np.zeros(5)), np.maximum(-mu, 0.0))
    far = truncation_mass_kwh(np.array([30.0, 8.0, 1e3]), np.array([1.0, 1.0, 0.1]))
    assert np.all(far >= 0.0) and far.max() < 1e-15
    # far below zero: E[max(0, -X)] = -mu (up to the same tiny mass on the other side)
    np.testing.assert_allclose(truncation_mass_kwh(np.array([-30.0]), np.array([1.0])), 30.0,
                               rtol=1e-14)  # fmt: skip
    # numerical integral of (-x) pdf(x) over x < 0
    from scipy import integrate

    for m, s in ((0.3, 0.4), (-0.2, 1.5), (1.0, 0.5)):

        def neg_part(x, m=m, s=s):
            return -x * math.exp(-0.5 * ((x - m) / s) ** 2) / (s * math.sqrt(2 * math.pi))

        ref, _ = integrate.quad(neg_part, -np.inf, 0.0, epsabs=1e-14)
        assert truncation_mass_kwh(np.array([m]), np.array([s]))[0] == pytest.approx(ref, 1e-9)


def test_truncation_mass_monte_carlo():
    mu, sd, n = 0.4, 0.8, 2_000_000
    x = mu + sd * np.random.default_rng(11).standard_normal(n)
    sample = np.maximum(-x, 0.0)
    got = float(truncation_mass_kwh(np.array([mu]), np.array([sd]))[0])
    assert abs(sample.mean() - got) < 4 * sample.std() / math.sqrt(n)
    # it is what max(0, .) adds to the mean
    assert abs(np.maximum(x, 0.0).mean() - (x.mean() + got)) < 1e-12 + 4 * sample.std() / n**0.5


# block slices ------------------------------------------------------------------------------


def test_block_slices_give_the_same_leg_energy_and_moments():
    full = timetable_from_tables(*fleet_tables(7, 3, 3))
    assert full.n_blocks == 7 and full.n_trips == 21
    p = make_parameters({"ffh_thermal_kw": 12.0})
    model, members = _Ensemble(), np.array([0, 1, 2, -1, 0, 2, 1])
    heater = np.arange(7) % 3 == 0
    buffer = np.linspace(1.0, 1.2, 7)
    tables = make_day_tables(WEATHER, p, model, OFFSETS, members)
    mom = trip_moments(full, WEATHER, p, heater, tables, K_NOISE, CV)
    le_full = leg_energy(full, WEATHER, p, model, heater, buffer, temp_offset_c=-1.0, member=2)
    for b0, b1 in ((0, 7), (0, 1), (2, 5), (6, 7), (3, 7)):
        k0, k1 = block_trip_range(full, b0, b1)
        assert (k0, k1) == (3 * b0, 3 * b1)
        part = timetable_blocks(full, b0, b1)
        legs = np.flatnonzero((full.leg_block >= b0) & (full.leg_block < b1))
        assert part.n_blocks == b1 - b0 and part.n_trips == k1 - k0 and part.n_legs == legs.size
        np.testing.assert_array_equal(part.leg_trip, full.leg_trip[legs] - k0)
        np.testing.assert_array_equal(part.trip_first_leg, full.trip_first_leg[k0:k1] - legs[0])
        np.testing.assert_array_equal(part.block_first_trip, full.block_first_trip[b0:b1] - k0)
        le = leg_energy(part, WEATHER, p, model, heater[b0:b1], buffer[b0:b1],
                        temp_offset_c=-1.0, member=2)  # fmt: skip
        for f in ("total_kwh", "traction_kwh", "cabin_sd_kwh", "fuel_l"):
            np.testing.assert_array_equal(getattr(le, f), getattr(le_full, f)[legs], err_msg=f)
        for f in ("lay_kwh", "lay_sd_kwh", "lay_fuel_l"):
            np.testing.assert_array_equal(getattr(le, f), getattr(le_full, f)[k0:k1], err_msg=f)
        got = trip_moments(part, WEATHER, p, heater[b0:b1], tables, K_NOISE, CV)
        np.testing.assert_array_equal(got.mean_kwh, mom.mean_kwh[k0:k1])
        np.testing.assert_array_equal(got.var_kwh2, mom.var_kwh2[k0:k1])
        np.testing.assert_array_equal(got.fuel_l, mom.fuel_l[b0:b1])


def test_block_slice_with_non_drag_linear_legs():
    full = timetable_from_tables(*fleet_tables(5, 2, 3, seed=5))
    p = make_parameters({**NONLINEAR, "ffh_thermal_kw": 16.0})
    tables = make_day_tables(WEATHER, p, _Ensemble(), OFFSETS, np.array([0, 1, 2, -1, 0, 2, 1]))
    lin = drag_linear_traction(leg_profile(full, p), p, float(tables.tabs["k"].max())).linear
    assert lin.any() and not lin.all()
    heater = np.array([True, False, True, True, False])
    mom = trip_moments(full, WEATHER, p, heater, tables, K_NOISE, CV)
    k0, k1 = block_trip_range(full, 1, 4)
    got = trip_moments(timetable_blocks(full, 1, 4), WEATHER, p, heater[1:4], tables, K_NOISE, CV)
    np.testing.assert_array_equal(got.mean_kwh, mom.mean_kwh[k0:k1])
    np.testing.assert_array_equal(got.var_kwh2, mom.var_kwh2[k0:k1])
    np.testing.assert_array_equal(got.fuel_l, mom.fuel_l[1:4])


@pytest.mark.parametrize("b0, b1", [(0, 0), (2, 1), (-1, 2), (0, 8), (7, 8)])
def test_timetable_blocks_rejects_bad_ranges(b0, b1):
    full = timetable_from_tables(*fleet_tables(7, 2, 2))
    with pytest.raises(InputError, match="blocks"):
        timetable_blocks(full, b0, b1)
