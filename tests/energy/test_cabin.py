"""Lumped cabin demand, COP and the heat-pump / fuel-fired-heater split."""

from __future__ import annotations

import numpy as np
import pytest

from wrbus_opt.energy.physics.cabin import (
    cabin_demand_kw,
    cabin_electric_kw,
    cabin_heat_demand_kw,
    cabin_power,
    cop,
    infiltration_kg_s,
)
from wrbus_opt.parameters import make_parameters

REL = 1e-12


def test_cop_clipping():
    temps = np.array([20.0, 5.0, 0.0, -10.0, -40.0])
    c = cop(temps, cop_ref=2.5, cop_ref_temp_c=5.0, cop_slope_per_k=0.07, cop_min=1.0)
    np.testing.assert_allclose(c, [2.5, 2.5, 2.5 - 0.35, 2.5 - 1.05, 1.0], rtol=REL)
    # the affine branch would be 2.5 - 0.07 * 45 = -0.65 at -40 degC: clipped to COP_min
    assert (c >= 1.0).all()


def test_demand_by_hand_and_clipped_at_zero():
    q = cabin_heat_demand_kw(-10.0, 20.0, 0.3, 0.1, 1.0, 10, 100.0)
    assert q == pytest.approx(0.3 * 30 + 0.1 * 1.0 * 30 - 10 * 0.1, REL)  # 11.0 kW
    assert cabin_heat_demand_kw(19.0, 20.0, 0.3, 0.1, 1.0, 20, 100.0) == 0.0


def test_infiltration_by_hand():
    p = make_parameters()
    rho = p.air_pressure_pa / (287.05 * (273.15 - 15.0))
    vol = p.cabin_length_m * p.cabin_width_m * p.cabin_height_m
    expected = rho * (p.infiltration_base_ach * vol + p.door_exchange_m3_per_stop * 40.0) / 3600
    assert infiltration_kg_s(-15.0, p, 40.0) == pytest.approx(expected, REL)
    q = cabin_demand_kw(-15.0, p, 40.0, 20)
    dt = p.cabin_setpoint_c + 15.0
    hand = p.cabin_ua_kw_per_k * dt + expected * p.air_cp_kj_per_kg_k * dt - 20 * 0.075
    assert q == pytest.approx(hand, REL)


def test_no_heater_is_demand_over_cop():
    p = make_parameters()
    temps = np.array([-25.0, -5.0, 10.0])
    q = np.array([12.0, 8.0, 2.0])
    c = cop(temps, p.cop_ref, p.cop_ref_temp_c, p.cop_slope_per_k, p.cop_min)
    out = cabin_power(q, temps, False, p)
    np.testing.assert_allclose(out.electric_kw, q / c, rtol=REL)
    assert (out.fuel_l_per_h == 0).all() and (out.heater_kw == 0).all()


def test_fuel_formula_modulating_heater():
    p = make_parameters()
    cap = p.ffh_efficiency * p.ffh_thermal_kw  # 25.5 kW delivered at full fire
    out = cabin_power(np.array([50.0, 10.0, 0.0]), -20.0, True, p)
    np.testing.assert_allclose(out.heater_kw, [cap, 10.0, 0.0], rtol=REL)
    lph = np.array([cap, 10.0, 0.0]) / (p.ffh_efficiency * p.fuel_lhv_kwh_per_l)
    np.testing.assert_allclose(out.fuel_l_per_h, lph, rtol=REL)
    c = cop(-20.0, p.cop_ref, p.cop_ref_temp_c, p.cop_slope_per_k, p.cop_min)
    np.testing.assert_allclose(
        out.electric_kw, [(50.0 - cap) / c + p.ffh_parasitic_kw, p.ffh_parasitic_kw, 0.0]
    )


def test_heater_never_raises_electric_under_stated_condition():
    # heater on - heater off = P_par - min(Q, eta P_ffh) / COP(T): no increase iff
    # P_par <= min(Q, eta P_ffh) / COP(T) (or Q == 0)
    p = make_parameters({"ffh_parasitic_kw": 1.5})
    q = np.linspace(0.0, 60.0, 241)[:, None]
    t = np.linspace(-35.0, 15.0, 51)[None, :]
    on = cabin_electric_kw(q, t, True, p)
    off = cabin_electric_kw(q, t, False, p)
    c = cop(t, p.cop_ref, p.cop_ref_temp_c, p.cop_slope_per_k, p.cop_min)
    cond = (p.ffh_parasitic_kw <= np.minimum(q, p.ffh_efficiency * p.ffh_thermal_kw) / c) | (q == 0)
    assert cond.any() and (~cond).any()
    assert (on[cond] <= off[cond] + 1e-12).all()
    assert (on[~cond] > off[~cond]).all()
