"""Speed profile and closed-form traction energy (paper eqs. force, traction)."""

from __future__ import annotations

import numpy as np
import pytest

from wrbus_opt.energy.physics.traction import (
    CAPPED,
    GRAVITY_M_S2,
    TRAPEZOID,
    TRIANGLE,
    air_density_kg_m3,
    speed_profile,
    traction_energy,
    wheel_energy_j,
)
from wrbus_opt.parameters import make_parameters

#: The catalogue's running speed for zero-duration legs [m/s] (irrelevant where T > 0).
V_TYP = make_parameters().zero_duration_speed_m_s

REL = 1e-9


def _numeric_wheel_energy(prof, i, rho, m, crr, cda, grade, a, d, n=400_001):
    """Brute-force integral of [F v]_+ and [-F v]_+ on a fine time grid (independent check)."""
    v_c = prof.cruise_speed_m_s[i]
    t1, t2, t3 = prof.accel_time_s[i], prof.cruise_time_s[i], prof.brake_time_s[i]
    t = np.linspace(0.0, t1 + t2 + t3, n)
    v = np.where(t < t1, a * t, np.where(t < t1 + t2, v_c, v_c - d * (t - t1 - t2)))
    acc = np.where(t < t1, a, np.where(t < t1 + t2, 0.0, -d))
    force = m * acc + m * GRAVITY_M_S2 * (np.sin(grade) + crr * np.cos(grade))
    force = force + 0.5 * rho * cda * v**2
    p = force * np.maximum(v, 0.0)
    return np.trapezoid(np.maximum(p, 0), t), np.trapezoid(np.maximum(-p, 0), t)


def test_air_density_ideal_gas():
    assert air_density_kg_m3(0.0, 101325.0) == pytest.approx(101325.0 / (287.05 * 273.15), REL)
    assert air_density_kg_m3(-30.0, 101325.0) > air_density_kg_m3(20.0, 101325.0)


def test_profile_covers_distance_in_scheduled_time():
    d = np.array([400.0, 1500.0, 50.0])
    t = np.array([60.0, 150.0, 100.0])
    a, dec = 0.9, 1.1
    prof = speed_profile(d, t, a, dec, 22.2, V_TYP)
    covered = (
        prof.cruise_speed_m_s**2 / (2 * a)
        + prof.cruise_distance_m
        + prof.cruise_speed_m_s**2 / (2 * dec)
    )
    np.testing.assert_allclose(covered, d, rtol=1e-12)
    np.testing.assert_allclose(prof.total_time_s, t, rtol=1e-12)
    assert (prof.kind == TRAPEZOID).all()


def test_triangle_when_schedule_too_tight_and_cap():
    a, dec = 1.0, 1.0  # beta = 1
    prof = speed_profile(np.array([100.0, 5000.0]), np.array([10.0, 100.0]), a, dec, 20.0, V_TYP)
    # 100 m in 10 s needs T >= 2 sqrt(beta D) = 20 s: triangle with peak sqrt(D / beta) = 10 m/s
    assert prof.kind[0] == TRIANGLE
    assert prof.cruise_speed_m_s[0] == pytest.approx(10.0, REL)
    assert prof.cruise_distance_m[0] == pytest.approx(0.0, abs=1e-9)
    # 5 km in 100 s would need > 50 m/s: driven at the 20 m/s cap, 5000-400 m at cruise
    assert prof.kind[1] == CAPPED
    assert prof.cruise_speed_m_s[1] == 20.0
    assert prof.cruise_distance_m[1] == pytest.approx(5000.0 - 400.0, REL)
    assert prof.total_time_s[1] > 100.0


def test_zero_duration_fallback_speed():
    prof = speed_profile(np.array([400.0, 0.0]), np.array([0.0, 0.0]), 0.9, 1.1, 22.2, 8.0)
    assert prof.zero_duration.tolist() == [True, False]
    assert prof.run_time_s[0] == pytest.approx(50.0, REL)
    assert prof.total_time_s[0] == pytest.approx(50.0, REL)
    assert prof.cruise_speed_m_s[1] == 0.0
    assert np.isfinite(prof.cruise_time_s).all()


def test_cruise_only_leg_is_rolling_plus_drag():
    # with (nearly) instantaneous acceleration and braking the net wheel energy is rolling
    # + drag at v = D/T over the whole distance; the kinetic energy goes in and comes back
    m, crr, cda, rho = 15000.0, 0.008, 0.7 * 8.2, 1.3
    d_m, t_s = 2000.0, 200.0
    a = 1e7
    prof = speed_profile(np.array([d_m]), np.array([t_s]), a, a, 30.0, V_TYP)
    v = d_m / t_s
    w = wheel_energy_j(prof, rho, m, crr, cda, 0.0, a, a)
    resist = (crr * m * GRAVITY_M_S2 + 0.5 * rho * cda * v**2) * d_m
    ke = 0.5 * m * v**2
    assert w.positive_j[0] == pytest.approx(ke + resist, rel=1e-6)
    assert w.negative_j[0] == pytest.approx(ke, rel=1e-6)
    assert w.positive_j[0] - w.negative_j[0] == pytest.approx(resist, rel=1e-5)


def test_accelerate_then_brake_leg_by_hand():
    params = make_parameters({"max_speed_m_s": 35.0})
    a, dec = params.accel_m_s2, params.decel_m_s2
    beta = 0.5 * (1 / a + 1 / dec)
    d_m = 300.0
    t_s = 2 * np.sqrt(beta * d_m)  # exactly the minimum time: no cruise
    e = traction_energy(np.array([d_m / 1000]), np.array([t_s]), -10.0, params)
    m = params.vehicle_mass_kg
    rho = params.air_pressure_pa / (287.05 * (273.15 - 10.0))
    k = 0.5 * rho * params.frontal_area_m2 * params.drag_coefficient
    vp = np.sqrt(d_m / beta)
    roll = params.rolling_coefficient * m * GRAVITY_M_S2
    ke = 0.5 * m * vp**2
    # accelerating: KE + rolling over v^2/(2a) + drag int k v^3 dt = k vp^4 / (4 a)
    pos = ke + roll * vp**2 / (2 * a) + k * vp**4 / (4 * a)
    # braking (wheel force negative all the way here): KE minus losses during braking
    assert m * dec > roll + k * vp**2
    neg = ke - roll * vp**2 / (2 * dec) - k * vp**4 / (4 * dec)
    assert e.profile.cruise_distance_m[0] == pytest.approx(0.0, abs=1e-6)
    assert e.traction_kwh[0] == pytest.approx(pos / params.drivetrain_efficiency / 3.6e6, 1e-9)
    assert e.regen_kwh[0] == pytest.approx(params.regen_efficiency * neg / 3.6e6, 1e-9)


@pytest.mark.parametrize(
    ("decel", "grade", "mass"),
    [(1.1, 0.0, 15000.0), (0.2, 0.0, 5000.0), (0.9, -0.03, 15000.0), (0.5, 0.02, 8000.0)],
)
def test_closed_form_matches_numeric_quadrature(decel, grade, mass):
    # includes sign changes of F during braking (low decel, light bus) and a downhill cruise
    a, vmax, rho, crr, cda = 0.9, 30.0, 1.35, 0.012, 1.2 * 9.0
    prof = speed_profile(np.array([3000.0, 800.0]), np.array([140.0, 80.0]), a, decel, vmax, V_TYP)
    w = wheel_energy_j(prof, rho, mass, crr, cda, grade, a, decel)
    for i in range(2):
        pos, neg = _numeric_wheel_energy(prof, i, rho, mass, crr, cda, grade, a, decel)
        assert w.positive_j[i] == pytest.approx(pos, rel=1e-5, abs=1.0)
        assert w.negative_j[i] == pytest.approx(neg, rel=1e-5, abs=1.0)


def test_vectorised_equals_scalar():
    params = make_parameters()
    rng = np.random.default_rng(3)
    d_km = rng.uniform(0.0, 3.0, 50)
    t_s = rng.integers(0, 300, 50).astype(float)
    temp = rng.uniform(-30, 10, 50)
    vec = traction_energy(d_km, t_s, temp, params)
    for i in range(50):
        one = traction_energy(d_km[i : i + 1], t_s[i : i + 1], temp[i], params)
        assert one.traction_kwh[0] == pytest.approx(vec.traction_kwh[i], rel=1e-12, abs=0)
        assert one.regen_kwh[0] == pytest.approx(vec.regen_kwh[i], rel=1e-12, abs=0)
    assert (vec.traction_kwh >= vec.regen_kwh).all()


def test_colder_air_raises_traction():
    params = make_parameters()
    d, t = np.array([1.0]), np.array([100.0])
    cold = traction_energy(d, t, -30.0, params).traction_kwh[0]
    warm = traction_energy(d, t, 20.0, params).traction_kwh[0]
    assert cold > warm
