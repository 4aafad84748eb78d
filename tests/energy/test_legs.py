"""Timetable arrays, day weather and THE leg-energy function on a hand-made timetable."""

from __future__ import annotations

from datetime import date

import numpy as np
import pandas as pd
import pytest
from synthetic import DAY
from synthetic import ToyEnsemble as _Ensemble
from synthetic import const_weather as _weather
from synthetic import leg_tables as _tables

from wrbus_opt.energy.physics.legs import (
    day_weather,
    leg_energy,
    timetable_from_tables,
)
from wrbus_opt.energy.physics.model import PhysicsModel
from wrbus_opt.energy.physics.traction import traction_energy
from wrbus_opt.errors import InputError
from wrbus_opt.parameters import make_parameters


@pytest.fixture
def tt():
    return timetable_from_tables(*_tables())


def _policy(tt, heater=False, buffer=1.0):
    return np.full(tt.n_blocks, heater, dtype=bool), np.full(tt.n_blocks, buffer)


def test_timetable_arrays(tt):
    assert tt.block_ids.tolist() == ["A", "B"]
    assert tt.leg_block.tolist() == [0, 0, 0, 0, 1]
    assert tt.leg_trip.tolist() == [0, 0, 0, 1, 2]
    assert tt.trip_first_leg.tolist() == [0, 3, 4]
    assert tt.trip_last_leg.tolist() == [2, 3, 4]
    assert tt.block_first_trip.tolist() == [0, 2] and tt.block_n_trips.tolist() == [2, 1]
    assert tt.lay_after_trip.tolist() == [True, False, False]
    assert tt.lay_terminal.tolist() == [1, -1, -1]
    assert tt.lay_duration_s.tolist() == [3660.0, 0.0, 0.0]
    assert tt.trip_running_s.tolist() == [240.0, 20.0, 100.0]
    assert tt.leg_is_deadhead.tolist() == [False, False, True, False, False]


def test_timetable_rejects_leg_of_unknown_trip():
    blocks, trips, legs, lay, terminals = _tables()
    legs.loc[4, "trip_seq"] = 5
    with pytest.raises(InputError, match="no such trip"):
        timetable_from_tables(blocks, trips, legs, lay, terminals)


def test_timetable_rejects_layover_after_last_trip():
    blocks, trips, legs, lay, terminals = _tables()
    lay.loc[0, "after_trip_seq"] = 1
    with pytest.raises(InputError, match="last trip"):
        timetable_from_tables(blocks, trips, legs, lay, terminals)


def test_totals_equal_hand_sum(tt):
    p = make_parameters()
    temp = np.linspace(-20.0, -5.0, 36)
    w = _weather(temp)
    heater, buffer = _policy(tt)
    e = leg_energy(tt, w, p, PhysicsModel(), heater, buffer)
    np.testing.assert_allclose(e.total_kwh, e.traction_kwh + e.cabin_kwh + e.aux_kwh - e.regen_kwh)
    # leg 0 by hand: hour 6, one stop over 150 s, 20 occupants, no heater
    t0 = temp[6]
    rho = p.air_pressure_pa / (287.05 * (t0 + 273.15))
    vol = p.cabin_length_m * p.cabin_width_m * p.cabin_height_m
    m_dot = rho * (p.infiltration_base_ach * vol + p.door_exchange_m3_per_stop * 3600 / 150) / 3600
    dt = p.cabin_setpoint_c - t0
    q = p.cabin_ua_kw_per_k * dt + m_dot * p.air_cp_kj_per_kg_k * dt - p.occupants * 0.075
    c = max(p.cop_min, p.cop_ref - p.cop_slope_per_k * max(p.cop_ref_temp_c - t0, 0))
    assert e.cabin_kwh[0] == pytest.approx(q / c * 150 / 3600, rel=1e-12)
    assert e.aux_kwh[0] == pytest.approx(p.aux_power_kw * 150 / 3600, rel=1e-12)
    tr = traction_energy(np.array([0.8]), np.array([120.0]), t0, p)
    assert e.traction_kwh[0] == pytest.approx(tr.traction_kwh[0], rel=1e-12)
    # the deadhead (leg 2): doors closed, driver only, hour 6
    q_dh = (
        p.cabin_ua_kw_per_k + rho * p.infiltration_base_ach * vol / 3600 * p.air_cp_kj_per_kg_k
    ) * dt
    q_dh -= 1 * 0.075
    assert e.cabin_kwh[2] == pytest.approx(q_dh / c * 300 / 3600, rel=1e-12)
    # the layover after trip 0 (hour 6): same closed-door conditions for 3660 s, plus aux
    assert e.lay_kwh[0] == pytest.approx((q_dh / c + p.aux_power_kw) * 3660 / 3600, rel=1e-12)
    assert e.lay_kwh[1:].tolist() == [0.0, 0.0]
    # block B departs 24:30: it reads hour 24 (next day's 00:00)
    t24 = temp[24]
    tr_b = traction_energy(np.array([0.6]), np.array([100.0]), t24, p)
    assert e.traction_kwh[4] == pytest.approx(tr_b.traction_kwh[0], rel=1e-12)
    assert e.cabin_sd_kwh.max() == 0.0 and e.lay_sd_kwh.max() == 0.0
    assert (e.fuel_l == 0).all()


def test_heater_adds_fuel_and_never_raises_electric(tt):
    p = make_parameters()
    w = _weather(-20.0)
    off = leg_energy(tt, w, p, PhysicsModel(), *_policy(tt, heater=False))
    on = leg_energy(tt, w, p, PhysicsModel(), *_policy(tt, heater=True))
    # condition P_par <= min(Q, eta P)/COP holds at -20 degC on every leg with time > 0
    moving = (tt.leg_duration_s + tt.leg_dwell_s) > 0
    assert (on.cabin_kwh[moving] < off.cabin_kwh[moving]).all()
    assert (on.fuel_l[moving] > 0).all() and on.lay_fuel_l[0] > 0
    assert on.lay_kwh[0] < off.lay_kwh[0]
    np.testing.assert_array_equal(on.traction_kwh, off.traction_kwh)


def test_colder_weather_never_lowers_cabin_energy(tt):
    p = make_parameters()
    for heater in (False, True):
        pol = _policy(tt, heater=heater)
        prev = None
        for temp in (10.0, 0.0, -10.0, -20.0, -35.0):
            e = leg_energy(tt, _weather(temp), p, PhysicsModel(), *pol)
            if prev is not None:
                assert (e.cabin_kwh >= prev.cabin_kwh).all()
                assert (e.lay_kwh >= prev.lay_kwh).all()
                assert (e.fuel_l >= prev.fuel_l).all()
            prev = e
    # the forecast offset is the same as colder weather
    a = leg_energy(tt, _weather(-10.0), p, PhysicsModel(), *_policy(tt), temp_offset_c=-5.0)
    b = leg_energy(tt, _weather(-15.0), p, PhysicsModel(), *_policy(tt))
    np.testing.assert_allclose(a.cabin_kwh, b.cabin_kwh, rtol=1e-12)


def test_buffer_raises_layover_energy_linearly(tt):
    p = make_parameters()
    w = _weather(-15.0)
    lay = [
        leg_energy(tt, w, p, PhysicsModel(), *_policy(tt, buffer=b)).lay_kwh[0]
        for b in (1.0, 1.5, 2.0, 3.0)
    ]
    step = lay[1] - lay[0]
    assert step > 0
    assert lay[2] - lay[0] == pytest.approx(2 * step, rel=1e-12)
    assert lay[3] - lay[0] == pytest.approx(4 * step, rel=1e-12)
    # per added second: cabin + aux power at layover conditions; trip 0 runs 240 s
    rate_kw = lay[0] / (3660 / 3600)
    assert step == pytest.approx(rate_kw * 0.5 * 240 / 3600, rel=1e-12)


def test_ensemble_member_vs_mean(tt):
    p = make_parameters()
    w = _weather(-15.0)
    pol = _policy(tt)  # no heater: electric energy is linear in the factor
    ens = _Ensemble()
    phys = leg_energy(tt, w, p, PhysicsModel(), *pol)
    mean = leg_energy(tt, w, p, ens, *pol)
    members = [leg_energy(tt, w, p, ens, *pol, member=m) for m in range(3)]
    np.testing.assert_allclose(mean.cabin_kwh, phys.cabin_kwh, rtol=1e-12)
    np.testing.assert_allclose(
        np.mean([m.cabin_kwh for m in members], axis=0), mean.cabin_kwh, rtol=1e-12
    )
    np.testing.assert_allclose(members[2].cabin_kwh, 1.1 * phys.cabin_kwh, rtol=1e-12)
    # eq ens_var: 0.01 + mean((mu - 1)^2) = 0.01 + 0.02/3
    sd_f = np.sqrt(0.01 + 0.02 / 3)
    np.testing.assert_allclose(mean.cabin_sd_kwh, sd_f * phys.cabin_kwh, rtol=1e-12)
    np.testing.assert_allclose(members[0].cabin_sd_kwh, 0.1 * phys.cabin_kwh, rtol=1e-12)
    # traction and aux do not depend on the cabin model
    np.testing.assert_array_equal(mean.traction_kwh, phys.traction_kwh)
    with pytest.raises(InputError, match="member"):
        leg_energy(tt, w, p, ens, *pol, member=3)


def test_bad_inputs_rejected(tt):
    with pytest.raises(InputError, match="drivetrain_efficiency"):
        make_parameters({"drivetrain_efficiency": 1.5})
    p = make_parameters()
    w = _weather(-10.0)
    heater, buffer = _policy(tt)
    with pytest.raises(InputError, match="buffer.*block B"):
        leg_energy(tt, w, p, PhysicsModel(), heater, np.array([1.0, 0.9]))
    with pytest.raises(InputError, match="heater"):
        leg_energy(tt, w, p, PhysicsModel(), np.zeros(3, bool), buffer)
    with pytest.raises(InputError, match="hour 24"):
        leg_energy(tt, _weather(-10.0, hours=24), p, PhysicsModel(), heater, buffer)


def _weather_frame(start_local: str, hours: int) -> pd.DataFrame:
    local = pd.date_range(start_local, periods=hours, freq="h", tz="America/Toronto")
    return pd.DataFrame(
        {
            "time_utc": local.tz_convert("UTC"),
            "time_local": local.tz_localize(None),
            "temp_c": -10.0 - np.arange(hours) * 0.1,
            "rh_pct": 60.0,
            "wind_ms": 2.0,
        }
    )


def test_day_weather_cuts_from_local_midnight():
    frame = _weather_frame("2019-01-20 00:00", 96)
    w = day_weather(frame, DAY, hours=36)
    assert w.hours == 36
    assert w.hour_start_local[0] == np.datetime64("2019-01-21T00", "h")
    assert w.hour_start_local[25] == np.datetime64("2019-01-22T01", "h")
    np.testing.assert_allclose(w.temp_c, -10.0 - np.arange(24, 60) * 0.1)


def test_day_weather_missing_hour_names_day_and_hour():
    frame = _weather_frame("2019-01-20 00:00", 96)
    frame.loc[24 + 7, "temp_c"] = np.nan
    with pytest.raises(InputError, match=r"day 2019-01-21, hour 7 .*temp_c"):
        day_weather(frame, DAY)
    with pytest.raises(InputError, match="does not cover"):
        day_weather(frame, date(2019, 3, 1))


# batched path ------------------------------------------------------------------------------

BATCH_FIELDS = ("traction_kwh", "regen_kwh", "cabin_kwh", "cabin_sd_kwh", "fuel_l", "total_kwh")


def _assert_batch_matches(tt, w, p, model, heater, buffer, offsets, members):
    from wrbus_opt.energy.physics.batch import leg_energy_batch

    be = leg_energy_batch(tt, w, p, model, heater, buffer, offsets, members)
    for r, (o, m) in enumerate(zip(offsets, members, strict=True)):
        le = leg_energy(tt, w, p, model, heater, buffer, temp_offset_c=o,
                        member=None if m < 0 else int(m))  # fmt: skip
        for f in BATCH_FIELDS:  # float32 arithmetic: float32 rounding of each term
            ref = getattr(le, f)
            got = getattr(be, f)[r].astype(float)
            np.testing.assert_allclose(got, ref, rtol=2e-6, atol=1e-6 * ref.max(), err_msg=f)
        for f in ("lay_kwh", "lay_sd_kwh", "lay_fuel_l"):  # same float64 code: identical
            np.testing.assert_array_equal(getattr(be, f)[r], getattr(le, f), err_msg=f)
        np.testing.assert_array_equal(be.aux_kwh, le.aux_kwh)
    return be


def test_batch_equals_per_realisation_calls(tt):
    # small heater so the demand straddles its capacity: the smoothed slope Phi(z) is exercised
    p = make_parameters({"ffh_thermal_kw": 5.0})
    w = _weather(-15.0 + 3.0 * np.sin(np.arange(36) / 4.0))
    heater, buffer = np.array([True, False]), np.array([1.2, 1.0])
    offsets = np.array([-2.0, 0.0, 0.0, 1.3, 4.0])
    members = np.array([0, 2, -1, 1, 0])
    be = _assert_batch_matches(tt, w, p, _Ensemble(), heater, buffer, offsets, members)
    assert np.all(be.cabin_sd_kwh[:, 0] > 0) and np.all(be.fuel_l[:, 0] > 0)
    _assert_batch_matches(tt, w, p, PhysicsModel(gain=1.2), heater, buffer, offsets,
                          np.zeros(5, dtype=int))  # fmt: skip


def test_drag_linear_traction_equals_general_formula(tt):
    from wrbus_opt.energy.physics.leg_constants import drag_linear_traction
    from wrbus_opt.energy.physics.legs import leg_profile
    from wrbus_opt.energy.physics.traction import air_density_kg_m3

    p = make_parameters()
    prof = leg_profile(tt, p)
    for temp in (-30.0, -5.0, 20.0):
        k = (
            0.5
            * air_density_kg_m3(temp, p.air_pressure_pa)
            * p.frontal_area_m2
            * p.drag_coefficient
        )
        lin = drag_linear_traction(prof, p, k)
        tr = traction_energy(tt.leg_distance_km, tt.leg_duration_s, temp, p, prof)
        assert lin.linear.all()
        np.testing.assert_allclose(lin.traction_a_kwh + lin.traction_b * k, tr.traction_kwh,
                                   rtol=1e-12, atol=1e-15)  # fmt: skip
        np.testing.assert_allclose(lin.regen_c_kwh + lin.regen_d * k, tr.regen_kwh,
                                   rtol=1e-12, atol=1e-15)  # fmt: skip


def test_batch_falls_back_on_nonlinear_legs(tt):
    from wrbus_opt.energy.physics.leg_constants import drag_linear_traction
    from wrbus_opt.energy.physics.legs import leg_profile

    # steep descent: cruise force R + k v^2 < 0 and braking regenerates differently
    p = make_parameters({"grade_rad": -0.15})
    assert not drag_linear_traction(leg_profile(tt, p), p, 1.0).linear.any()
    _assert_batch_matches(tt, _weather(-10.0), p, PhysicsModel(), np.array([False, True]),
                          np.ones(2), np.array([-1.0, 0.5]), np.zeros(2, dtype=int))  # fmt: skip


def test_batch_rejects_bad_member(tt):
    from wrbus_opt.energy.physics.batch import leg_energy_batch

    with pytest.raises(InputError, match="member"):
        leg_energy_batch(tt, _weather(), make_parameters(), _Ensemble(), *_policy(tt),
                         np.zeros(2), np.array([0, 3]))  # fmt: skip


def test_affine_form_equals_elementwise_batch(tt):
    from wrbus_opt.energy.physics.affine import AFFINE_FIELDS, AFFINE_TABLES, leg_energy_affine
    from wrbus_opt.energy.physics.batch import leg_energy_batch

    w = _weather(-12.0 + 6.0 * np.sin(np.arange(36) / 3.0))
    offsets = np.array([-3.0, -1.0, 0.0, 0.5, 2.5, 4.0])
    seen = {"above": 0, "below": 0, "fallback": 0, "heater_sd_affine": 0}
    one, fa = AFFINE_TABLES.index("one"), AFFINE_TABLES.index("fa")
    cases = [(PhysicsModel(), np.zeros(6, int)), (_Ensemble(), np.array([0, 1, 2, -1, 0, 2]))]
    for thermal_kw in (5.0, 12.0, 16.0, 60.0):
        p = make_parameters({"ffh_thermal_kw": thermal_kw})
        for model, members in cases:
            heater, buffer = np.array([True, False]), np.array([1.1, 1.0])
            af = leg_energy_affine(tt, w, p, model, heater, buffer, offsets, members)
            be = leg_energy_batch(tt, w, p, model, heater, buffer, offsets, members)
            for f in AFFINE_FIELDS:
                ref = getattr(be, f).astype(float)
                np.testing.assert_allclose(af.materialize(f), ref, rtol=2e-6,
                                           atol=1e-6 * max(ref.max(), 1e-9), err_msg=f)  # fmt: skip
                sums = af.block_sums((f,), tt.leg_block, tt.n_blocks)[f]
                expected = np.stack([ref[:, tt.leg_block == b].sum(axis=1)
                                     for b in range(tt.n_blocks)], axis=1)  # fmt: skip
                np.testing.assert_allclose(sums, expected, rtol=2e-6, atol=1e-9, err_msg=f)
            np.testing.assert_array_equal(af.fallback_batch.lay_kwh, be.lay_kwh)
            fuel = af.coef64["fuel_l"]
            seen["above"] += int(np.count_nonzero(fuel[:, one]))
            seen["below"] += int(np.count_nonzero(fuel[:, fa]))
            seen["fallback"] += int(af.fallback.size)
            if isinstance(model, _Ensemble):  # factor sd: saturated heater legs stay affine
                heat_legs = np.flatnonzero(heater[tt.leg_block])
                seen["heater_sd_affine"] += int(np.setdiff1d(heat_legs, af.fallback).size)
    # the cases exercise both heater regimes and the elementwise fallback
    assert all(v > 0 for v in seen.values()), seen


def test_buffered_layover_by_hand(tt):
    buffer = np.resize(np.array([1.25, 1.0]), tt.n_blocks)
    got = tt.buffered_layover_s(buffer)
    ext = tt.layover_extension_s(buffer)
    for k in range(tt.n_trips):
        b = int(tt.trip_block[k])
        if tt.lay_after_trip[k]:
            want_ext = (buffer[b] - 1.0) * tt.trip_running_s[k]
            assert ext[k] == want_ext
            assert got[k] == tt.lay_duration_s[k] + want_ext
        else:
            assert got[k] == 0.0 and ext[k] == 0.0
    assert np.any(tt.lay_after_trip & (ext > 0.0))
    k0, n_k = int(tt.block_first_trip[0]), int(tt.block_n_trips[0])
    one = slice(k0, k0 + n_k)  # one block, one scalar factor
    np.testing.assert_array_equal(tt.buffered_layover_s(1.25, one), got[one])
    np.testing.assert_array_equal(tt.layover_extension_s(1.25, one), ext[one])
