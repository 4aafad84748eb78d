"""End to end on a real instance folder: the planner against brute force through the simulator.

The brute force enumerates every per-block combination of (heater, buffer, opportunity charging)
on the tiny two-block instance, draws its scenarios with the scenario generator, scores it with
the simulator's kernel and prices it with the simulator's cost function
(``wrbus_opt.simulate.results.daily_cost_usd``) -- none of the optimiser's own code. The planner
must find the same least cost for every alpha.
"""

from __future__ import annotations

import dataclasses
import itertools
import json

import numpy as np
import pytest
from contracts import PLAN_JSON_KEYS
from tiny_instance import write_tiny_instance

from wrbus_opt.cli import main
from wrbus_opt.energy.context import EnergyContext
from wrbus_opt.energy.physics.legs import day_weather
from wrbus_opt.energy.physics.model import PhysicsModel
from wrbus_opt.optimise.api import prepare, solve_prepared
from wrbus_opt.optimise.config import SolveConfig
from wrbus_opt.scenarios.spec import ScenarioSpec
from wrbus_opt.scenarios.trip_draws import draw_trip_scenarios
from wrbus_opt.simulate.kernel import charge_plan, simulate
from wrbus_opt.simulate.policies import BlockPlan
from wrbus_opt.simulate.results import daily_cost_usd
from wrbus_opt.simulate.scoring import as_trip_draws
from wrbus_opt.simulate.trip_view import trip_timetable

LEVELS = (1.0, 1.1)
TOL_USD = 1e-6


@pytest.fixture(scope="module")
def prepared(tmp_path_factory):
    folder = write_tiny_instance(
        tmp_path_factory.mktemp("inst") / "tiny",
        battery_usable_kwh=25.0, draws_per_day=12, oos_draws_per_day=120,
    )  # fmt: skip
    return prepare(folder, SolveConfig(buffer_levels=LEVELS, winter_cv=False), PhysicsModel(), keep_energies=True)


def brute_force(prep, alpha: float) -> float:
    """Least daily cost over all combinations with fleet-mean failure <= alpha (inf if none)."""
    tt, p = prep.tt, prep.inst.params
    weather = {d: day_weather(prep.inst.model_weather, d) for d in prep.days}
    spec = ScenarioSpec(prep.days, int(p.draws_per_day), prep.seed, p.forecast_error_sd_c,
                        p.leg_noise_scale, realised=False)  # fmt: skip

    def draw_fn(heater, buffer):  # the optimiser's scenarios: trip-level draws
        return draw_trip_scenarios(EnergyContext(tt, weather, p, prep.model), spec, heater, buffer)

    ttrip = trip_timetable(tt)

    n_b = len(tt.block_ids)
    best = np.inf
    per_block = list(itertools.product((False, True), LEVELS, (False, True)))
    for combo in itertools.product(per_block, repeat=n_b):
        heater = np.array([c[0] for c in combo])
        buffer = np.array([c[1] for c in combo])
        oc = np.array([c[2] for c in combo])
        draws = as_trip_draws(tt, draw_fn(heater, buffer))
        res = simulate(ttrip, draws, charge_plan(tt, p, oc, buffer, None), p)
        fail = float(res.failed.mean())
        fuel = float(res.fuel_l.sum(axis=0).mean())
        cost = daily_cost_usd(tt, BlockPlan("bf", heater, buffer, oc), fuel, p)
        if fail <= alpha + 1e-12:
            best = min(best, cost["cost_usd_per_day"])
    return best


@pytest.mark.parametrize("alpha", [0.0, 0.25, 0.5, 1.0])
def test_planner_matches_brute_force_through_the_simulator(prepared, alpha):
    plan = solve_prepared(prepared, alpha=alpha)
    expected = brute_force(prepared, alpha)
    if np.isinf(expected):
        assert plan.status == "infeasible"
    else:
        assert plan.status == "optimal"
        assert plan.objective_usd_per_day == pytest.approx(expected, abs=TOL_USD)
        assert plan.in_sample_failure <= alpha + 1e-12


def test_alpha_one_is_do_nothing(prepared):
    plan = solve_prepared(prepared, alpha=1.0)
    assert plan.objective_usd_per_day == pytest.approx(0.0, abs=TOL_USD)
    assert not any(b["heater"] or b["opportunity_charging"] for b in plan.blocks)


def test_extensive_equals_menu_on_the_instance(prepared):
    for alpha in (0.0, 0.5):
        a = solve_prepared(prepared, alpha=alpha)
        b = solve_prepared(prepared, dataclasses.replace(prepared.config, formulation="extensive"), alpha=alpha)
        assert a.objective_usd_per_day == pytest.approx(b.objective_usd_per_day, abs=1e-5)


def test_oos_check_equals_direct_resimulation(prepared):
    """plan.json's out-of-sample numbers: the bound of a direct kernel re-simulation of the
    plan on fresh draws (seed + 1, oos_draws_per_day), not of the in-sample scenarios."""
    from wrbus_opt.simulate.oos import oos_bound, plan_policy, simulate_on_draws
    from wrbus_opt.simulate.risk import RiskSpec

    plan = solve_prepared(prepared, alpha=0.25)
    h, b, oc, terms = plan_policy(prepared.menu, plan.choice)
    res = simulate_on_draws(prepared.tt, prepared.draw_oos, prepared.inst.params, h, b, oc, terms)
    assert res.failed.shape[1] == 120 * len(prepared.days)
    want = oos_bound(res.failed, RiskSpec("fleet-mean", 0.25))
    assert plan.out_of_sample_failure == want.failure
    assert plan.out_of_sample_ci_high == want.ci_high
    assert plan.meets_target == want.meets_target


def test_solve_cli_writes_contract_keys(tmp_path, capsys):
    folder = write_tiny_instance(
        tmp_path / "tiny", battery_usable_kwh=25.0, draws_per_day=8, oos_draws_per_day=80
    )
    out = tmp_path / "out"
    code = main(["solve", str(folder), "--alpha", "0.2", "--model", "physics", "--out", str(out)])
    assert code == 0, capsys.readouterr().err
    doc = json.loads((out / "plan.json").read_text())
    for key in PLAN_JSON_KEYS:
        assert key in doc, key
    assert {"block_id", "opportunity_charging", "heater", "buffer"} <= set(doc["blocks"][0])
    assert doc["provenance"]["instance_hash"] and doc["provenance"]["oos_seed"] != doc[
        "provenance"]["seed"]  # fmt: skip
    assert (out / "plan.csv").is_file()
    # same seed, same result
    out2 = tmp_path / "out2"
    assert main(["solve", str(folder), "--alpha", "0.2", "--model", "physics", "--out",
                 str(out2)]) == 0  # fmt: skip
    doc2 = json.loads((out2 / "plan.json").read_text())
    strip = ("solve_seconds", "provenance")
    assert {k: v for k, v in doc.items() if k not in strip} == {
        k: v for k, v in doc2.items() if k not in strip
    }


def test_bad_alpha_rejected(tmp_path, capsys):
    code = main(["solve", str(tmp_path), "--alpha", "1.5", "--out", str(tmp_path / "o")])
    assert code == 2 and "probability" in capsys.readouterr().err


def test_frontier_cli_writes_contract_and_cost_never_falls_as_alpha_tightens(tmp_path, capsys):
    import pandas as pd
    from contracts import FRONTIER_COLUMNS

    folder = write_tiny_instance(
        tmp_path / "tiny", battery_usable_kwh=25.0, draws_per_day=10, oos_draws_per_day=100
    )
    out = tmp_path / "fr"
    code = main(["frontier", str(folder), "--alphas", "0.6,0.3,0.1,0", "--model", "physics",
                 "--out", str(out)])  # fmt: skip
    assert code == 0, capsys.readouterr().err
    table = pd.read_csv(out / "frontier.csv")
    assert set(FRONTIER_COLUMNS) <= set(table.columns)
    assert sorted(table["alpha"]) == [0.0, 0.1, 0.3, 0.6]
    ok = table[table["status"] == "optimal"].sort_values("alpha")
    assert (ok["cost_usd_per_day"].diff().dropna() <= 1e-9).all()  # tighter alpha, higher cost
    assert (ok["in_sample_failure"] <= ok["alpha"] + 1e-12).all()
    for a in ("0.6", "0.3", "0.1", "0"):
        assert (out / f"plan_alpha_{a}.json").is_file()
    assert (out / "frontier.png").stat().st_size > 1000
