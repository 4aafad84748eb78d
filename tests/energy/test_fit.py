"""CasADi fit of the lumped cabin, the COP fit, calibration gain and the physics models."""

from __future__ import annotations

import numpy as np
import pytest

from wrbus_opt.energy.physics.cabin import cabin_demand_kw, cop
from wrbus_opt.energy.physics.fit import FittedPhysicsModel, fit_cabin, fit_cop
from wrbus_opt.energy.physics.model import (
    EnergyModel,
    PhysicsModel,
    calibration_gain,
    physics_cabin_hourly_kwh,
)
from wrbus_opt.errors import InputError
from wrbus_opt.parameters import CATALOGUE, make_parameters


@pytest.fixture
def temps():
    return np.random.default_rng(7).uniform(-30.0, 12.0, 240)


def test_physics_cabin_hourly_is_demand_times_one_hour(temps):
    p = make_parameters()
    stops = np.where(np.arange(240) % 24 >= 5, 30.0, 0.0)
    occ = np.where(stops > 0, 20.0, 0.0)
    y = physics_cabin_hourly_kwh(temps, p, stops_per_hour=stops, occupants=occ)
    np.testing.assert_allclose(y, cabin_demand_kw(temps, p, stops, occ), rtol=1e-12)
    with pytest.raises(InputError, match="hour 3"):
        physics_cabin_hourly_kwh(np.array([0.0, 1.0, 2.0, np.nan]), p)


def test_fit_recovers_ua_and_ach(temps):
    nominal = make_parameters()
    truth = make_parameters({"cabin_ua_kw_per_k": 0.55, "infiltration_base_ach": 7.0})
    y = physics_cabin_hourly_kwh(temps, truth)
    fit = fit_cabin(temps, y, nominal)
    assert fit.success and fit.status == "Solve_Succeeded" and fit.iterations > 0
    assert fit.values["cabin_ua_kw_per_k"] == pytest.approx(0.55, rel=1e-3)
    assert fit.values["infiltration_base_ach"] == pytest.approx(7.0, rel=1e-3)
    assert fit.objective < 1e-8


def test_fit_recovers_occupant_gain(temps):
    nominal = make_parameters()
    truth = make_parameters(
        {"cabin_ua_kw_per_k": 0.4, "infiltration_base_ach": 3.0, "occupant_sensible_w": 110.0}
    )
    occ = np.where(np.arange(240) % 3 == 0, 5.0, 30.0)  # varying load separates q_occ
    y = physics_cabin_hourly_kwh(temps, truth, occupants=occ)
    fit = fit_cabin(temps, y, nominal, occupants=occ, fit_occupant_gain=True)
    assert fit.values["cabin_ua_kw_per_k"] == pytest.approx(0.4, rel=1e-3)
    assert fit.values["infiltration_base_ach"] == pytest.approx(3.0, rel=1e-3)
    assert fit.values["occupant_sensible_w"] == pytest.approx(110.0, rel=1e-3)


def test_fit_respects_catalogue_bounds(temps):
    nominal = make_parameters()
    y = 10.0 * physics_cabin_hourly_kwh(temps, make_parameters({"cabin_ua_kw_per_k": 2.0}))
    fit = fit_cabin(temps, y, nominal)
    assert fit.values["cabin_ua_kw_per_k"] <= CATALOGUE["cabin_ua_kw_per_k"].maximum + 1e-9
    assert fit.values["infiltration_base_ach"] <= CATALOGUE["infiltration_base_ach"].maximum
    assert fit.values["cabin_ua_kw_per_k"] == pytest.approx(2.0, rel=1e-4)  # at the bound


def test_fit_cop_recovers_known_curve():
    t = np.linspace(-35.0, 15.0, 101)
    p = make_parameters()
    q = np.full_like(t, 10.0)
    e = q / cop(t, 3.2, p.cop_ref_temp_c, 0.09, 1.3)  # clip binds below 5 - 1.9/0.09 = -16 degC
    fit = fit_cop(t, q, e, p)
    assert fit.success
    assert fit.values["cop_ref"] == pytest.approx(3.2, rel=1e-3)
    assert fit.values["cop_slope_per_k"] == pytest.approx(0.09, rel=1e-3)
    assert fit.values["cop_min"] == pytest.approx(1.3, rel=1e-3)


def test_fitted_physics_model_factor(temps):
    p = make_parameters()
    truth = make_parameters({"cabin_ua_kw_per_k": 0.6})
    fit = fit_cabin(temps, physics_cabin_hourly_kwh(temps, truth), p)
    model = FittedPhysicsModel(p, fit)
    assert isinstance(model, EnergyModel) and model.n_members == 1
    mean, var = model.cabin_factor(temps[:10], np.zeros(10), np.zeros(10), np.zeros(10))
    expected = physics_cabin_hourly_kwh(temps[:10], truth) / physics_cabin_hourly_kwh(temps[:10], p)
    assert mean.shape == (1, 10) and (var == 0).all()
    np.testing.assert_allclose(mean[0], expected, rtol=1e-3)


def test_calibration_gain_by_hand():
    assert calibration_gain(np.array([1.0, 2.0]), np.array([2.0, 3.0])) == pytest.approx(1.6)
    f = np.array([3.0, 5.0, 8.0])
    assert calibration_gain(f, 1.3 * f) == pytest.approx(1.3)
    with pytest.raises(InputError, match="zero"):
        calibration_gain(np.zeros(3), np.ones(3))
    with pytest.raises(InputError, match="finite"):
        calibration_gain(np.array([1.0, np.nan]), np.ones(2))


def test_physics_model_gain():
    m = PhysicsModel(gain=1.25)
    assert isinstance(m, EnergyModel) and m.n_members == 1
    mean, var = m.cabin_factor(np.zeros(5), np.zeros(5), np.zeros(5), np.zeros(5))
    assert mean.shape == (1, 5) and (mean == 1.25).all() and (var == 0).all()
    with pytest.raises(InputError, match="gain"):
        PhysicsModel(gain=-1.0)
