"""The one realisation stream (wrbus_opt.scenarios.spec): every generator and the scoring tasks
read the forecast offset and ensemble member of a draw from it; the package re-exports the
public API (no underscore imports across modules: tests/project/test_module_boundaries.py)."""

from __future__ import annotations

from datetime import date

import numpy as np
import pytest
from synthetic import ThreeMembers, fleet_tables
from synthetic import sine_weather as weather

import wrbus_opt.scenarios as scenarios
from wrbus_opt.energy.context import EnergyContext
from wrbus_opt.energy.physics.legs import timetable_from_tables
from wrbus_opt.parameters import make_parameters
from wrbus_opt.scenarios.leg_draws import draw_scenarios
from wrbus_opt.scenarios.leg_noise import scenario_noise, scenario_normals
from wrbus_opt.scenarios.spec import (
    ScenarioSpec,
    day_realisations,
    draw_seed,
    member_index,
    trip_group_seed,
)
from wrbus_opt.scenarios.trip_draws import spec_day_tables
from wrbus_opt.simulate.options import OptionSpace, menu_layout, scoring_tasks

DAY1, DAY2 = date(2019, 1, 21), date(2019, 2, 3)
WEATHER = {DAY1: weather(DAY1), DAY2: weather(DAY2, -20.0)}
PARAMS = make_parameters({"ffh_thermal_kw": 12.0})


def spec(realised=False, draws=7, seed=11):
    return ScenarioSpec((DAY1, DAY2), draws, seed, 1.5, 1.2, realised)


@pytest.mark.parametrize("realised", [False, True])
def test_day_realisations_are_the_first_two_numbers_of_each_draw_stream(realised):
    sp = spec(realised)
    for d, day in enumerate(sp.days):
        real = day_realisations(sp, d, 3)
        assert real.day == day and real.n_draws == sp.draws_per_day
        for r in range(sp.draws_per_day):
            rng = np.random.default_rng(draw_seed(sp.seed, day, r))
            z0, u = rng.standard_normal(), rng.random()
            assert real.temp_offset_c[r] == (0.0 if realised else 1.5 * z0)
            assert real.member[r] == min(int(u * 3), 2)
            n = scenario_normals(sp.seed, day, r, 4, 2)  # the leg-level stream, same numbers
            assert (n.offset_z, n.member_u) == (z0, u)


def test_every_consumer_reads_the_same_realisations():
    """Leg-level draws (generated noise), trip-level day tables (used by scoring tasks) and
    the scoring tasks' own tables all carry ``day_realisations``."""
    tt = timetable_from_tables(*fleet_tables(3, 2, 2))
    sp = spec(draws=9)
    model = ThreeMembers()
    n_b = tt.n_blocks
    legs = draw_scenarios(
        EnergyContext(tt, WEATHER, PARAMS, model), sp, np.zeros(n_b, bool), np.ones(n_b)
    )
    noise = scenario_noise(sp, len(tt.leg_block), len(tt.trip_block))
    tables = spec_day_tables(sp, WEATHER, PARAMS, model)
    tasks = scoring_tasks(
        EnergyContext(tt, WEATHER, PARAMS, model), sp, menu_layout(tt, PARAMS, OptionSpace())
    )
    for d, day in enumerate(sp.days):
        real = day_realisations(sp, d, model.n_members)
        cols = slice(d * sp.draws_per_day, (d + 1) * sp.draws_per_day)
        np.testing.assert_array_equal(legs.temp_offset_c[cols], real.temp_offset_c)
        np.testing.assert_array_equal(legs.member[cols], real.member)
        np.testing.assert_array_equal(noise.offset_z[cols] * 1.5, real.temp_offset_c)
        np.testing.assert_array_equal(tables[day].temp_offset_c, real.temp_offset_c)
        np.testing.assert_array_equal(tables[day].member, real.member)
        for t in (t for t in tasks if t.spec.days == (day,)):
            np.testing.assert_array_equal(t.energy.tables[day].temp_offset_c, real.temp_offset_c)
            np.testing.assert_array_equal(t.energy.tables[day].member, real.member)
    assert set(np.unique(legs.member)) == {0, 1, 2}


def test_member_index_bounds_and_trip_streams_distinct():
    u = np.array([0.0, 0.3333, 0.34, 0.999999, np.nextafter(1.0, 0.0)])
    np.testing.assert_array_equal(member_index(u, 3), [0, 0, 1, 2, 2])
    assert member_index(u, 3).dtype == np.int64
    a = np.random.default_rng(draw_seed(5, DAY1, 0)).standard_normal(4)
    b = np.random.default_rng(trip_group_seed(5, DAY1, 0, 0)).standard_normal(4)
    c = np.random.default_rng(trip_group_seed(5, DAY1, 0, 1)).standard_normal(4)
    assert not np.array_equal(a, b) and not np.array_equal(b, c)


def test_package_reexports_the_modules_objects():
    from wrbus_opt.scenarios import leg_draws, leg_noise, spec, trip_draws

    for name in scenarios.__all__:
        owners = [m for m in (spec, leg_draws, leg_noise, trip_draws) if name in vars(m)]
        assert owners, name
        assert getattr(scenarios, name) is getattr(owners[0], name), name


def test_from_params_takes_the_catalogue_noise_and_defaults():
    """ScenarioSpec.from_params: the catalogue's forecast error and leg noise; draws and seed
    default to the catalogue's, given ones are used as given; a forecast unless realised."""
    p = make_parameters({"forecast_error_sd_c": 2.5, "leg_noise_scale": 0.8})
    s = ScenarioSpec.from_params(p, [DAY1, DAY2])
    assert s == ScenarioSpec((DAY1, DAY2), int(p.draws_per_day), int(p.seed), 2.5, 0.8, False)
    r = ScenarioSpec.from_params(p, (DAY2,), 3, 9, realised=True)
    assert r == ScenarioSpec((DAY2,), 3, 9, 2.5, 0.8, True)
