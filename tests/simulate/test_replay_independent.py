"""``wrbus simulate --plan --replay-oos`` against an independent re-simulation of the plan.

The replay scores the plan with the optimiser's own out-of-sample tasks
(``wrbus_opt.simulate.oos.plan_failures``), the code that made the plan's
``out_of_sample_failure``; agreeing with itself proves little. Here the plan's blocks are
re-simulated on another path, from plan.json as written:

* the scenarios: the plan's recorded out-of-sample set (days, seed, draws per day) redrawn by
  the public reference generator :func:`~wrbus_opt.scenarios.trip_draws.draw_trip_scenarios`
  with the plan's heater and buffer per block (not the streamed scoring tasks);
* the charger energy per layover: eq. soc's charging written out here from the timetable and
  the catalogue (no ``charge_plan``/``masked_plan``), at the block's own terminals, and only at
  the opened terminals of a sited plan;
* the SoC recursion: written out here over trips, vectorised over scenarios, and cross-checked
  on a subset of scenarios against the per-leg reference
  :func:`~wrbus_opt.simulate.kernel_reference.simulate_loop`.

Tolerance: the per-block failure counts must be equal; the fleet failure differs only by the
order its (integer-valued) terms are summed, so it is compared at ``REL_TOL`` relative.

Two plans: a Kingston ``wrbus solve`` plan (unsited, heaters and opportunity charging chosen)
and a Kingston ``wrbus frontier`` plan with terminal siting; plus the solve plan with edited
levers, whose replay must follow the edit (the replay reads the plan's levers).
"""

from __future__ import annotations

import json
import shutil
from datetime import date
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from wrbus_opt.cli import main

REPO = Path(__file__).resolve().parents[2]
KINGSTON = REPO / "instances" / "kingston"
REL_TOL = 1e-12  # the fleet failure summed in another order (terms are k / (B S))
LOOP_EVERY = 97  # per-leg reference on every 97th scenario (pure Python: keep it small)

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def kingston(tmp_path_factory) -> Path:
    dst = tmp_path_factory.mktemp("replay") / "kingston"
    shutil.copytree(KINGSTON, dst)
    return dst


@pytest.fixture(scope="module")
def plans(kingston: Path, tmp_path_factory) -> dict[str, Path]:
    """A solve plan and a sited frontier plan of the Kingston copy (physics model)."""
    root = tmp_path_factory.mktemp("replay_plans")
    assert main(["solve", str(kingston), "--alpha", "0.1", "--model", "physics",
                 "--no-winter-cv", "--out", str(root / "solve")]) == 0  # fmt: skip
    assert main(["frontier", str(kingston), "--alphas", "0.05", "--model", "physics",
                 "--site-chargers", "--no-winter-cv", "--out", str(root / "frontier")]) == 0  # fmt: skip
    return {"solve": root / "solve" / "plan.json",
            "frontier": root / "frontier" / "plan_alpha_0.05.json"}  # fmt: skip


@pytest.fixture(scope="module")
def setup(kingston: Path):
    from wrbus_opt.energy.physics.model import PhysicsModel
    from wrbus_opt.energy.timetable import timetable_from_instance
    from wrbus_opt.instance import load_instance

    inst = load_instance(kingston)
    return inst, timetable_from_instance(inst), PhysicsModel()


def _charge_kwh(tt, params, doc: dict) -> np.ndarray:
    """Charger energy per layover (K,) [kWh] of plan.json ``doc``, eq. soc written out."""
    bindex = {str(b): i for i, b in enumerate(tt.block_ids)}
    tindex = {str(t): i for i, t in enumerate(tt.terminal_ids)}
    n_b = len(bindex)
    buffer, allowed = np.ones(n_b), [set() for _ in range(n_b)]
    for row in doc["blocks"]:
        b = bindex[row["block_id"]]
        buffer[b] = row["buffer"]
        if row["opportunity_charging"]:
            allowed[b] = {tindex[t] for t in row["terminals"].split(";") if t}
    if doc["site_chargers"]:  # a sited plan charges only at the terminals it opens
        opened = {tindex[t["terminal_id"]] for t in doc["terminals"]}
        allowed = [a & opened for a in allowed]
    out = np.zeros(len(tt.trip_block))
    for k in range(len(tt.trip_block)):
        b, term = int(tt.trip_block[k]), int(tt.lay_terminal[k])
        if not tt.lay_after_trip[k] or term not in allowed[b]:
            continue
        dur = float(tt.lay_duration_s[k]) + (buffer[b] - 1.0) * float(tt.trip_running_s[k])
        if dur >= float(params.min_chargeable_layover_s):
            usable_h = max(0.0, dur - float(params.charger_connect_s)) / 3600.0
            out[k] = float(params.charging_efficiency) * float(params.opp_charger_kw) * usable_h
    return out


def _soc_failures(tt, trip_kwh, lay_kwh, charge, params) -> np.ndarray:
    """(B, S) failed: the SoC after some trip below s_min (trip ends suffice: no charging
    inside a trip, energies >= 0), layover SoC capped at s_max; depot start SoC
    min(s_max, s_min + eta P_depot window / C), window = min(depot_window_h, 24 h - span)."""
    cap, s_max, s_min = (float(params.battery_usable_kwh), float(params.soc_max),
                         float(params.soc_min))  # fmt: skip
    n_b, n_s = len(tt.block_ids), trip_kwh.shape[1]
    failed = np.zeros((n_b, n_s), dtype=bool)
    for b in range(n_b):
        k0, n_k = int(tt.block_first_trip[b]), int(tt.block_n_trips[b])
        legs = range(int(tt.trip_first_leg[k0]), int(tt.trip_last_leg[k0 + n_k - 1]) + 1)
        span_h = (max(tt.leg_depart_s[i] + tt.leg_duration_s[i] for i in legs)
                  - tt.leg_depart_s[legs[0]]) / 3600.0  # fmt: skip
        window_h = min(float(params.depot_window_h), max(0.0, 24.0 - span_h))
        s0 = min(s_max, s_min + float(params.charging_efficiency)
                 * float(params.depot_charger_kw) * window_h / cap)  # fmt: skip
        soc = np.full(n_s, s0)
        for k in range(k0, k0 + n_k):
            soc = soc - trip_kwh[k] / cap
            failed[b] |= soc < s_min
            if tt.lay_after_trip[k]:
                soc = np.minimum(s_max, soc - lay_kwh[k] / cap + charge[k] / cap)
    return failed


def resimulate(setup, doc: dict) -> np.ndarray:
    """(B, S) failures of plan.json ``doc`` on its recorded out-of-sample scenarios."""
    from wrbus_opt.energy.context import EnergyContext
    from wrbus_opt.energy.physics.legs import day_weather
    from wrbus_opt.scenarios.design import shifted_weather
    from wrbus_opt.scenarios.spec import ScenarioSpec
    from wrbus_opt.scenarios.trip_draws import draw_trip_scenarios
    from wrbus_opt.simulate.kernel import ChargePlan
    from wrbus_opt.simulate.kernel_reference import simulate_loop
    from wrbus_opt.simulate.trip_view import trip_timetable

    inst, tt, model = setup
    rec = doc["scenarios"]["out_of_sample"]
    assert rec["draws"] == "trip-level" and rec["energy_model"] == "physics"
    days = tuple(date.fromisoformat(d) for d in rec["days"])
    shift = rec["temp_shift_c"] or {}
    weather = {d: shifted_weather(day_weather(inst.model_weather, d), shift.get(d.isoformat(), 0.0))
               for d in days}  # fmt: skip
    spec = ScenarioSpec(days, rec["draws_per_day"], rec["seed"], rec["forecast_error_sd_c"],
                        rec["leg_noise_scale"], rec["realised"])  # fmt: skip
    row = {r["block_id"]: r for r in doc["blocks"]}
    ids = [str(b) for b in tt.block_ids]
    heater = np.array([bool(row[b]["heater"]) for b in ids])
    buffer = np.array([float(row[b]["buffer"]) for b in ids])
    draws = draw_trip_scenarios(EnergyContext(tt, weather, inst.params, model), spec, heater,
                                buffer)  # fmt: skip
    assert draws.trip_kwh.shape == (len(tt.trip_block), spec.n_scenarios)
    charge = _charge_kwh(tt, inst.params, doc)
    failed = _soc_failures(tt, draws.trip_kwh, draws.lay_kwh, charge, inst.params)
    # the per-leg reference kernel on a subset of scenarios (trip view: one "leg" per trip)
    cols = range(0, spec.n_scenarios, LOOP_EVERY)
    ref = simulate_loop(trip_timetable(tt), draws.trip_kwh, draws.lay_kwh, ChargePlan(charge),
                        inst.params, scenarios=cols)  # fmt: skip
    assert np.array_equal(ref["failed"], failed[:, list(cols)])
    return failed


def _replay(folder: Path, plan: Path, out: Path) -> tuple[dict, pd.DataFrame]:
    assert main(["simulate", str(folder), "--plan", str(plan), "--replay-oos",
                 "--out", str(out)]) == 0  # fmt: skip
    fleet = json.loads((out / "fleet.json").read_text())
    return fleet, pd.read_csv(out / "blocks.csv", dtype={"block_id": str})


def _check(failed: np.ndarray, fleet: dict, blocks: pd.DataFrame, ids: list[str]) -> None:
    n_s = failed.shape[1]
    assert fleet["fleet"]["n_scenarios"] == n_s
    assert blocks["block_id"].tolist() == ids
    counts = np.rint(blocks["failure_probability"].to_numpy() * n_s).astype(int)
    assert counts.tolist() == failed.sum(axis=1).tolist()
    want = failed.sum() / failed.size
    assert fleet["failure_probability"] == pytest.approx(want, rel=REL_TOL, abs=0)


@pytest.mark.parametrize("name", ["solve", "frontier"])
def test_replay_equals_an_independent_resimulation(plans, kingston, setup, name, tmp_path):
    doc = json.loads(plans[name].read_text())
    assert doc["status"] == "optimal" and doc["risk_measure"] == "fleet-mean"
    charging = [b for b in doc["blocks"] if b["opportunity_charging"]]
    assert charging and any(b["heater"] for b in doc["blocks"])  # levers in play
    if name == "frontier":
        assert doc["site_chargers"] and doc["terminals"]
    failed = resimulate(setup, doc)
    assert 0 < failed.mean() < 1  # a failure count that could differ
    fleet, blocks = _replay(kingston, plans[name], tmp_path / "r")
    _check(failed, fleet, blocks, [str(b) for b in setup[1].block_ids])
    want = failed.sum() / failed.size
    assert doc["out_of_sample_failure"] == pytest.approx(want, rel=REL_TOL, abs=0)
    assert fleet["failure_probability"] == doc["out_of_sample_failure"]


def test_replay_follows_edited_levers(plans, kingston, setup, tmp_path):
    """The solve plan with its levers edited (heaters off; opportunity charging at every layover
    terminal of every third block, half of them buffered; one charging block stopped): the
    replay equals the re-simulation of the edited plan, not the plan's recorded failure."""
    tt = setup[1]
    doc = json.loads(plans["solve"].read_text())
    rows = doc["blocks"]
    bindex = {str(b): i for i, b in enumerate(tt.block_ids)}
    for r in rows:
        r["heater"] = False
    stopped = next(r for r in rows if r["opportunity_charging"])
    stopped["opportunity_charging"], stopped["terminals"] = False, ""
    for j, r in enumerate(rows[1::3]):
        trips = np.flatnonzero((tt.trip_block == bindex[r["block_id"]]) & tt.lay_after_trip)
        terms = sorted({str(tt.terminal_ids[t]) for t in tt.lay_terminal[trips] if t >= 0})
        r["opportunity_charging"], r["terminals"] = bool(terms), ";".join(terms)
        r["buffer"] = 1.1 if j % 2 else r["buffer"]
    (tmp_path / "edited.json").write_text(json.dumps(doc))
    failed = resimulate(setup, doc)
    fleet, blocks = _replay(kingston, tmp_path / "edited.json", tmp_path / "r")
    _check(failed, fleet, blocks, [str(b) for b in tt.block_ids])
    assert fleet["failure_probability"] != doc["out_of_sample_failure"]
    assert fleet["fleet"]["reproduces_plan"] is False
    assert blocks["opportunity_charging"].sum() == sum(r["opportunity_charging"] for r in rows)
