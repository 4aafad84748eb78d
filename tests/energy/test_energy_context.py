"""The energy context (wrbus_opt.energy.context): references, not copies; tables dropped
whenever what they depend on changes; the scoring tasks carry one per day and the light tasks
of a cluster none."""

from __future__ import annotations

import dataclasses
import pickle
from datetime import date

import numpy as np
from synthetic import ThreeMembers, fleet_tables
from synthetic import sine_weather as weather

from wrbus_opt.energy.context import EnergyContext
from wrbus_opt.energy.physics.legs import timetable_from_tables
from wrbus_opt.energy.timetable import timetable_blocks
from wrbus_opt.parameters import make_parameters
from wrbus_opt.scenarios.spec import ScenarioSpec
from wrbus_opt.scenarios.trip_draws import spec_day_tables, spec_tables
from wrbus_opt.simulate.options import OptionSpace, menu_layout, scoring_tasks
from wrbus_opt.simulate.scoring import _light, _shared_context, score_light_task, score_task

DAY1, DAY2 = date(2019, 1, 21), date(2019, 2, 3)
WEATHER = {DAY1: weather(DAY1), DAY2: weather(DAY2, -20.0)}
PARAMS = make_parameters({"ffh_thermal_kw": 12.0})
SPEC = ScenarioSpec((DAY1, DAY2), 5, 11, 1.5, 1.2, False)


def _ctx() -> EnergyContext:
    tt = timetable_from_tables(*fleet_tables(4, 2, 2))
    return EnergyContext(tt, WEATHER, PARAMS, ThreeMembers())


def test_restrictions_share_the_objects_and_drop_stale_tables() -> None:
    ctx = _ctx()
    tables = spec_day_tables(SPEC, WEATHER, PARAMS, ctx.model)
    full = ctx.with_tables(tables)
    one = full.for_days((DAY2,))
    assert list(one.weather_by_day) == [DAY2] and one.weather_by_day[DAY2] is WEATHER[DAY2]
    assert one.tables is not None and one.tables[DAY2] is tables[DAY2] and DAY1 not in one.tables
    assert one.tt is ctx.tt and one.params is ctx.params and one.model is ctx.model
    assert spec_tables(full, SPEC) is tables  # its own tables, not made again
    # the tables depend on the parameters and the weather: both changes drop them
    hotter = dataclasses.replace(PARAMS, cabin_setpoint_c=PARAMS.cabin_setpoint_c + 3.0)
    assert full.with_params(hotter).tables is None and full.with_weather(WEATHER).tables is None
    remade = spec_tables(full.with_params(hotter), SPEC)
    assert not np.array_equal(remade[DAY1].tabs["a"], tables[DAY1].tabs["a"])
    # ... not on the timetable (per realisation and hour): a block chunk keeps them
    chunk = full.with_timetable(timetable_blocks(ctx.tt, 1, 3))
    assert chunk.tables is tables and chunk.tt.n_blocks == 2


def test_tasks_carry_one_day_of_the_context_and_light_tasks_none() -> None:
    ctx = _ctx()
    layout = menu_layout(ctx.tt, PARAMS, OptionSpace(buffer_levels=(1.0, 1.1)))
    tasks = scoring_tasks(ctx, SPEC, layout, None, False, 1)
    for t in tasks:
        (day,) = t.spec.days
        assert t.ctx is not None and list(t.ctx.weather_by_day) == [day]
        assert t.ctx.tables is not None and list(t.ctx.tables) == [day]
        assert t.ctx.tt is ctx.tt and t.ctx.weather_by_day[day] is WEATHER[day]
    shared = _shared_context(tasks)
    assert shared is not None and set(shared.energy.weather_by_day) == {DAY1, DAY2}
    for t in tasks[:3]:
        light = pickle.loads(pickle.dumps(_light(t)))
        assert light.ctx is None
        a, b = score_task(t), score_light_task(light, shared)
        assert all(np.array_equal(x, y) for x, y in zip(a.fail_bits, b.fail_bits, strict=True))
