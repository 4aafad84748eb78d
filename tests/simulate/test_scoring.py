"""Streamed option scoring: tasks chunked by day and block equal the unchunked draws.

Expected values come from the unchunked path: ``draw_trip_scenarios`` (the same per-day step,
``day_trip_draws``, one policy at a time) on the whole scenario set and the whole timetable (no
chunks, weather tables computed inside) and the simulator kernel on those draws, per (heater,
buffer) policy and charging variant.
"""

from __future__ import annotations

import dataclasses
import pickle
from concurrent.futures import ThreadPoolExecutor
from datetime import date

import numpy as np
import pytest
from tiny_instance import write_tiny_instance

from wrbus_opt.energy.context import EnergyContext
from wrbus_opt.energy.physics.legs import day_weather
from wrbus_opt.energy.physics.model import PhysicsModel
from wrbus_opt.energy.timetable import timetable_from_instance
from wrbus_opt.instance import load_instance
from wrbus_opt.optimise.options import build_menu, build_menu_streamed
from wrbus_opt.scenarios.spec import ScenarioSpec
from wrbus_opt.scenarios.trip_draws import draw_trip_scenarios
from wrbus_opt.simulate.kernel import ChargePlan, simulate
from wrbus_opt.simulate.options import OptionSpace, menu_layout, scoring_tasks
from wrbus_opt.simulate.results import buffer_base_hours
from wrbus_opt.simulate.scoring import (
    as_trip_draws,
    block_chunks,
    reduce_parts,
    score_policies,
    score_task,
)
from wrbus_opt.simulate.trip_view import trip_timetable

DAYS = (date(2017, 1, 9), date(2017, 1, 10), date(2017, 1, 11))
SPACE = OptionSpace(buffer_levels=(1.0, 1.2))


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    folder = write_tiny_instance(tmp_path_factory.mktemp("inst") / "tiny", battery_usable_kwh=20.0)
    inst = load_instance(folder)
    p = inst.params
    weather = {d: day_weather(inst.model_weather, d) for d in DAYS}
    spec = ScenarioSpec(DAYS, 40, 7, p.forecast_error_sd_c, 1.0, realised=False)
    tt = timetable_from_instance(inst)
    return tt, weather, p, PhysicsModel(), spec


def _direct(tt, weather, p, model, spec, layout):
    """Per policy: kernel failures (V, B, S) and fuel (B, S) on unchunked trip draws."""
    n_b = len(tt.block_ids)
    ttrip = trip_timetable(tt)
    ctx = EnergyContext(tt, weather, p, model)
    out = {}
    for i, (h, buf) in enumerate(layout.policies):
        d = draw_trip_scenarios(ctx, spec, np.full(n_b, h), np.full(n_b, buf))
        td = as_trip_draws(tt, d)
        fails = [simulate(ttrip, td, ChargePlan(row), p).failed for row in layout.charge_kwh[i]]
        out[(h, buf)] = (np.stack(fails), d.leg_fuel_l + d.lay_fuel_l, d)
    return out


@pytest.mark.parametrize("task_bytes", [1, 1 << 40])  # one block per task / all blocks in one
def test_chunked_scores_equal_kernel_on_unchunked_draws(setup, task_bytes) -> None:
    tt, weather, p, model, spec = setup
    ctx = EnergyContext(tt, weather, p, model)
    layout = menu_layout(tt, p, SPACE)
    tasks = scoring_tasks(ctx, spec, layout, None, True, task_bytes)
    n_chunks = len(tt.block_ids) if task_bytes == 1 else 1
    assert len(block_chunks(tt, spec.draws_per_day, task_bytes)) == n_chunks
    assert len(tasks) == len(DAYS) * n_chunks
    scores = score_policies(tasks)
    ref = _direct(tt, weather, p, model, spec, layout)
    n_fail = 0
    for key, (fail, fuel, d) in ref.items():
        assert np.array_equal(scores.fail[key], fail)
        assert np.array_equal(scores.fuel_l[key], fuel)
        assert np.array_equal(scores.trip_kwh[key], d.trip_kwh)
        assert np.array_equal(scores.lay_kwh[key], d.lay_kwh)
        n_fail += int(fail.sum())
    assert 0 < n_fail < sum(f.size for f, _, _ in ref.values())  # failures and successes


def test_executors_and_pickled_tasks_give_identical_results(setup) -> None:
    tt, weather, p, model, spec = setup
    ctx = EnergyContext(tt, weather, p, model)
    layout = menu_layout(tt, p, SPACE)
    tasks = scoring_tasks(ctx, spec, layout, [0, 3], False, 1)
    base = score_policies(tasks)
    with ThreadPoolExecutor(2) as ex:
        threaded = score_policies(tasks, ex.map)
    remote = [score_task(pickle.loads(pickle.dumps(t))) for t in tasks]
    for other in (threaded, reduce_parts(list(reversed(remote)))):
        assert other.fail.keys() == base.fail.keys() == {layout.policies[0], layout.policies[3]}
        for k in base.fail:
            assert np.array_equal(other.fail[k], base.fail[k])
            assert np.array_equal(other.fuel_l[k], base.fuel_l[k])
    with pytest.raises(ValueError):
        reduce_parts(remote[1:])  # a gap in the blocks of the first day
    with pytest.raises(ValueError):
        reduce_parts(remote[len(tt.block_ids):])  # a gap in the scenario columns


def test_streamed_menu_equals_build_menu_on_whole_draws(setup) -> None:
    tt, weather, p, model, spec = setup
    ctx = EnergyContext(tt, weather, p, model)
    space = dataclasses.replace(SPACE, site_chargers=True)
    menu, en, layout = build_menu_streamed(ctx, spec, buffer_base_hours(tt), space, task_bytes=1)
    old, old_en = build_menu(
        tt, lambda h, b: draw_trip_scenarios(ctx, spec, h, b), p,
        buffer_base_hours(tt), space,
    )  # fmt: skip
    for f in ("option_block", "opportunity_charging", "heater", "buffer", "fail", "fuel_l",
              "cost_usd_per_day", "interval_start_s", "interval_end_s"):  # fmt: skip
        assert np.array_equal(getattr(menu, f), getattr(old, f)), f
    assert menu.option_terminals == old.option_terminals
    for f in ("trip_kwh", "lay_kwh", "charge_kwh"):
        assert np.array_equal(getattr(en, f), getattr(old_en, f)), f
    assert np.array_equal(menu.day_index, np.repeat(np.arange(len(DAYS)), spec.draws_per_day))
    # every option's row is its block under its policy and charging variant
    for o in range(layout.n_options):
        h, buf = layout.policies[layout.option_policy[o]]
        assert (h, buf) == (bool(menu.heater[o]), float(menu.buffer[o]))
        assert (layout.option_variant[o] > 0) == bool(menu.opportunity_charging[o])


def test_light_tasks_carry_no_shared_data_and_score_the_same(setup) -> None:
    from wrbus_opt.simulate.scoring import _light, _shared_context, score_light_task

    tt, weather, p, model, spec = setup
    ctx = EnergyContext(tt, weather, p, model)
    layout = menu_layout(tt, p, SPACE)
    tasks = scoring_tasks(ctx, spec, layout, None, False, 1)
    shared = _shared_context(tasks)
    assert shared is not None and set(shared.energy.tables) == set(DAYS)
    for t in tasks:
        light = _light(t)
        assert light.ctx is None and light.charge_kwh == ()
        assert len(pickle.dumps(light)) < 4096  # day, block chunk and policies only
        a, b = score_task(t), score_light_task(light, shared)
        for i in range(len(layout.policies)):
            assert np.array_equal(a.fail_bits[i], b.fail_bits[i])
            assert np.array_equal(a.fuel_l[i], b.fuel_l[i])
    # out-of-sample style tasks keep no fuel
    lean = scoring_tasks(ctx, spec, layout, [0], False, 1 << 40, keep_fuel=False)
    scores = score_policies(lean)
    assert scores.fuel_l is None and scores.fail[layout.policies[0]].shape[1] == len(tt.block_ids)


def test_extensive_energies_too_large_is_a_clear_error(setup, monkeypatch) -> None:
    import wrbus_opt.optimise.options as options
    from wrbus_opt.errors import InputError

    tt, weather, p, model, spec = setup
    ctx = EnergyContext(tt, weather, p, model)
    monkeypatch.setattr(options, "EXTENSIVE_MAX_BYTES", 1000)
    with pytest.raises(InputError, match="use `--formulation menu`"):
        build_menu_streamed(ctx, spec, buffer_base_hours(tt), SPACE)
    menu, en, _ = build_menu_streamed(ctx, spec, buffer_base_hours(tt), SPACE, keep_energies=False)
    assert en.trip_kwh.shape[1] == 0 and menu.fail.shape[1] == spec.n_scenarios
