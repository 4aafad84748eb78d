"""Out-of-sample bounds by hand and on a synthetic plan."""

from __future__ import annotations

import numpy as np
import pytest

from wrbus_opt.energy.context import EnergyContext
from wrbus_opt.optimise.settings import SolveSettings
from wrbus_opt.optimise.solve_plan import solve_menu
from wrbus_opt.simulate.bounds import clopper_pearson_upper
from wrbus_opt.simulate.oos import oos_bound, plan_policy, simulate_on_draws
from wrbus_opt.simulate.options import OptionSpace
from wrbus_opt.simulate.risk import RiskSpec
from wrbus_opt.validation.ladder import case_menu, random_case, synthetic_draws


def test_clopper_pearson_closed_forms() -> None:
    # k = 0: upper = 1 - (1 - conf)^(1/n); k = n - 1: upper = conf^(1/n)
    assert clopper_pearson_upper(0, 50, 0.95) == pytest.approx(1 - 0.05 ** (1 / 50))
    assert clopper_pearson_upper(49, 50, 0.95) == pytest.approx(0.95 ** (1 / 50))
    assert clopper_pearson_upper(5, 5) == 1.0


def test_fleet_mean_clt_uses_scenario_fractions() -> None:
    # perfectly correlated blocks: every scenario all-fail or all-ok
    failed = np.zeros((4, 100), dtype=bool)
    failed[:, :10] = True
    r = oos_bound(failed, RiskSpec("fleet-mean", 0.2))
    sd = np.std(np.r_[np.ones(10), np.zeros(90)], ddof=1)
    assert r.failure == pytest.approx(0.1)
    assert r.ci_high == pytest.approx(0.1 + 1.6448536269514722 * sd / 10)
    assert r.meets_target


def test_oos_on_fresh_draws() -> None:
    case = random_case(4, n_blocks=3, n_scenarios=10)
    menu, _ = case_menu(case, OptionSpace(buffer_levels=(1.0, 1.1)))
    plan = solve_menu(menu, None, RiskSpec("joint", 0.0), SolveSettings())
    heater, buffer, oc, terms = plan_policy(menu, plan.choice)
    res = simulate_on_draws(case.tt, lambda h, b: synthetic_draws(case, h, b, 100, case.seed + 1),
                          case.params, heater, buffer, oc, terms)  # fmt: skip
    assert res.failed.shape == (3, 100)
    r = oos_bound(res.failed, RiskSpec("joint", 0.0))
    k = int(res.failed.any(axis=0).sum())
    assert r.ci_high == pytest.approx(clopper_pearson_upper(k, 100))
    assert r.meets_target is False  # alpha = 0 is never certified by a finite sample


def _direct_failed(prep, choice):
    """Independent re-simulation: draw the plan's mixed per-block policy on the whole
    out-of-sample set (unchunked, weather tables and random numbers of the trip-level scenario
    module), kernel on the whole timetable."""
    from wrbus_opt.energy.physics.legs import day_weather
    from wrbus_opt.scenarios.spec import ScenarioSpec
    from wrbus_opt.scenarios.trip_draws import draw_trip_scenarios
    from wrbus_opt.simulate.kernel import charge_plan, masked_plan, simulate
    from wrbus_opt.simulate.scoring import as_trip_draws
    from wrbus_opt.simulate.trip_view import trip_timetable

    m, p, tt = prep.menu, prep.inst.params, prep.tt
    o = np.asarray(choice)
    weather = {d: day_weather(prep.inst.model_weather, d) for d in prep.days}
    spec = ScenarioSpec(prep.days, int(p.oos_draws_per_day), prep.oos_seed,
                        p.forecast_error_sd_c, p.leg_noise_scale, realised=False)  # fmt: skip
    draws = draw_trip_scenarios(
        EnergyContext(tt, weather, p, prep.model), spec, m.heater[o], m.buffer[o]
    )
    oc = m.opportunity_charging[o]
    terms = [m.option_terminals[oi] if oc[b] else None for b, oi in enumerate(o)]
    plan = masked_plan(tt, charge_plan(tt, p, oc, m.buffer[o]), terms)
    return simulate(trip_timetable(tt), as_trip_draws(tt, draws), plan, p).failed


@pytest.mark.slow
def test_oos_lookup_equals_direct_resimulation_of_mixed_plans(tiny_prepared) -> None:
    prep = tiny_prepared
    prep.oos.ensure()  # every option scored once on the fresh draws: plans are looked up
    menu = prep.menu
    a, b = (list(menu.block_options(i)) for i in range(menu.n_blocks))
    combos = [(x, y) for x in a for y in b]
    mixed = [c for c in combos if (menu.heater[c[0]], menu.buffer[c[0]], menu.opportunity_charging[c[0]])
             != (menu.heater[c[1]], menu.buffer[c[1]], menu.opportunity_charging[c[1]])]  # fmt: skip
    assert len(mixed) > len(combos) // 2
    n_fail = 0
    for choice in combos:
        got = prep.oos.failed(choice)
        want = _direct_failed(prep, choice)
        assert got.shape == want.shape == (2, prep.oos.n_scenarios)
        assert np.array_equal(got, want), choice
        # the streamed re-simulation of the plan itself (used for a single check)
        assert np.array_equal(prep.oos.simulate_plan(choice), want), choice
        n_fail += int(want.sum())
    assert 0 < n_fail < len(combos) * want.size  # the comparison is not vacuous


def test_oos_scorer_chunks_and_packing_do_not_change_results(tiny_prepared) -> None:
    from wrbus_opt.simulate.oos import OosScorer

    prep = tiny_prepared
    s = prep.oos
    one_day = OosScorer(
        s.layout, EnergyContext(s.tt, s.weather_by_day, s.params, s.model), s.spec, task_bytes=1
    )
    one_day.ensure()
    choice = [int(prep.menu.block_options(b)[-1]) for b in range(prep.menu.n_blocks)]
    assert np.array_equal(one_day.failed(choice), s.failed(choice))
    # packed storage: V x B x ceil(S / 8) bytes per policy
    bits = one_day._bits[0]
    assert bits.dtype == np.uint8 and bits.shape[1:] == (2, -(-s.n_scenarios // 8))
    with pytest.raises(ValueError):
        s.failed(choice[::-1])  # options must belong to blocks 0, 1 in order


def test_verdict_is_exactly_bound_le_alpha() -> None:
    from wrbus_opt.simulate.bounds import MeasureBound

    at = MeasureBound("fleet-mean", 0, 0.05, 0.1, 0.95, 100)
    above = MeasureBound("fleet-mean", 0, 0.05, 0.1 + 1e-13, 0.95, 100)
    assert at.meets(0.1) is True
    assert above.meets(0.1) is False  # no tolerance: a bound above alpha never meets it
