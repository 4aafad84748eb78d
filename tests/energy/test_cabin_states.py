"""Trip moments through the legs' distinct cabin states (energy/physics/cabin_states.py) equal the
per-leg kernel's bit for bit."""

from __future__ import annotations

import numpy as np
import pytest
from synthetic import ToyEnsemble, const_weather, fleet_tables

from wrbus_opt.energy.physics import moments
from wrbus_opt.energy.physics.cabin_states import cabin_states, states_pay
from wrbus_opt.energy.physics.leg_constants import leg_constants
from wrbus_opt.energy.physics.legs import timetable_from_tables
from wrbus_opt.energy.physics.model import PhysicsModel
from wrbus_opt.energy.physics.tables import make_day_tables
from wrbus_opt.parameters import make_parameters

WEATHER = const_weather(-14.0 + 7.0 * np.sin(np.arange(36) / 4.0))
OFFSETS = np.array([-4.0, -1.5, 0.0, 0.7, 2.0, 3.5, 0.0, -0.3])


def _minute_timetable(n_blocks: int = 40):
    """A fleet whose leg times are whole minutes (+ 0 or 30 s dwell), like GTFS times."""
    blocks, trips, legs, lays, terminals = fleet_tables(n_blocks, 5, 7, seed=11)
    legs = legs.copy()
    legs["duration_s"] = (legs["duration_s"] // 60).clip(lower=1) * 60.0
    legs["dwell_s"] = np.where(legs["dwell_s"] > 20, 30.0, 0.0)
    return timetable_from_tables(blocks, trips, legs, lays, terminals)


@pytest.mark.parametrize("model_name", ["physics", "ensemble"])
@pytest.mark.parametrize("thermal_kw", [5.0, 12.0, 60.0])
def test_state_path_equals_the_leg_kernel_bit_for_bit(model_name, thermal_kw, monkeypatch):
    tt = _minute_timetable()
    p = make_parameters({"ffh_thermal_kw": thermal_kw})
    if model_name == "physics":
        model, members = PhysicsModel(gain=1.1), np.zeros(len(OFFSETS), dtype=int)
    else:
        model, members = ToyEnsemble(), np.array([0, 1, 2, -1, 0, 2, 1, 1])
    tables = make_day_tables(WEATHER, p, model, OFFSETS, members)
    rng = np.random.default_rng(4)
    for heater in (np.zeros(tt.n_blocks, bool), np.ones(tt.n_blocks, bool),
                   rng.random(tt.n_blocks) < 0.5):  # fmt: skip
        monkeypatch.setattr(moments, "states_pay", lambda *a: True)
        got = moments.trip_moments(tt, WEATHER, p, heater, tables, 1.3, 0.07)
        monkeypatch.setattr(moments, "states_pay", lambda *a: False)
        ref = moments.trip_moments(tt, WEATHER, p, heater, tables, 1.3, 0.07)
        monkeypatch.undo()
        for a, b in ((got.mean_kwh, ref.mean_kwh), (got.var_kwh2, ref.var_kwh2),
                     (got.fuel_l, ref.fuel_l)):  # fmt: skip
            assert np.array_equal(a, b)
        assert np.all(ref.var_kwh2 > 0) and np.any(ref.fuel_l > 0) == bool(heater.any())


def test_cabin_states_group_exactly_equal_legs():
    tt = _minute_timetable(12)
    p = make_parameters({})
    heater = np.arange(tt.n_blocks) % 3 == 0
    const = leg_constants(tt, WEATHER, p, heater, 1.0)
    pl, lin = const.per_leg, np.asarray(const.drag.linear, bool)
    lin[::17] = False  # legs not used are in no state
    st = cabin_states(const.hour, pl["vol"], pl["c"], const.heater, lin)
    assert np.all(st.leg_state[~lin] == -1)
    used = np.flatnonzero(lin)
    u = st.leg_state[used]
    assert np.array_equal(st.hour[u], const.hour[used])
    assert np.array_equal(st.vol[u], pl["vol"][used])
    assert np.array_equal(st.occ_kw[u], pl["c"][used])
    assert np.array_equal(st.heat[u], const.heater[used])
    keys = {(int(const.hour[i]), float(pl["vol"][i]), float(pl["c"][i]), bool(const.heater[i]))
            for i in used}  # fmt: skip
    assert st.n_states == len(keys) < len(used)
    assert states_pay(st, 4 * st.n_states, 100) and not states_pay(st, 3 * st.n_states, 100)


@pytest.mark.parametrize("thermal_kw", [5.0, 12.0, 60.0])
def test_layover_states_equal_the_layover_kernel_bit_for_bit(thermal_kw, monkeypatch):
    from wrbus_opt.scenarios import trip_draws

    tt = _minute_timetable()
    p = make_parameters({"ffh_thermal_kw": thermal_kw})
    members = np.array([0, 1, 2, -1, 0, 2, 1, 1])
    tables = make_day_tables(WEATHER, p, ToyEnsemble(), OFFSETS, members)
    w = np.random.default_rng(2).standard_normal((tt.n_trips, len(OFFSETS)))
    rng = np.random.default_rng(5)
    for heater in (np.zeros(tt.n_blocks, bool), np.ones(tt.n_blocks, bool),
                   rng.random(tt.n_blocks) < 0.5):  # fmt: skip
        buffer = rng.choice([1.0, 1.1, 1.2], tt.n_blocks)
        out = {}
        for name, min_trips in (("states", 0), ("kernel", 10**9)):
            monkeypatch.setattr(trip_draws, "LAYOVER_STATE_MIN_TRIPS_PER_HOUR", min_trips)
            out[name] = trip_draws.layover_draws(tt, WEATHER, p, heater, buffer, tables, 1.3, w)
        assert np.array_equal(out["states"][0], out["kernel"][0])
        assert np.array_equal(out["states"][1], out["kernel"][1])
        assert np.any(out["kernel"][0] > 0) and np.any(out["kernel"][1] > 0) == bool(heater.any())
