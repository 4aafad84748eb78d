"""One policy scored on the full Durham weekday x 8 cold days x 1,000 draws (issue 4's figure).

Times :func:`wrbus_opt.simulate.results.simulate_policy` (scenario generation + kernel +
summaries, streamed day by day) for the seed's four fixed policies under the realised plant,
Sci-ML model. Baseline in the same run: the per-draw scenario path (``batched=False``, one
``leg_energy`` per scenario) plus the kernel, timed on one day x ``--baseline-draws`` and scaled
linearly to 8 x 1,000. Writes ``bench/results_policy.json``.

Usage: ``python bench/bench_policy.py [INSTANCE_DIR] [--draws 1000] [--quick]``
"""

from __future__ import annotations

import argparse
import time
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
from _common import machine, write_results

from wrbus_opt.energy.context import EnergyContext
from wrbus_opt.energy.physics.legs import timetable_from_instance
from wrbus_opt.energy.registry import load_energy_model
from wrbus_opt.instance import load_instance
from wrbus_opt.scenarios.leg_draws import draw_scenarios
from wrbus_opt.scenarios.spec import ScenarioSpec
from wrbus_opt.scenarios.winters import complete_cold_days
from wrbus_opt.simulate.kernel import charge_plan, simulate
from wrbus_opt.simulate.policies import SEED_POLICIES
from wrbus_opt.simulate.results import simulate_policy

OUT = Path(__file__).with_name("results_policy.json")


def main(argv: list[str] | None = None) -> list[dict]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("instance", nargs="?", default="instances/durham")
    ap.add_argument("--draws", type=int, default=1000)
    ap.add_argument("--baseline-draws", type=int, default=10)
    ap.add_argument("--quick", action="store_true", help="one policy, 100 draws")
    ap.add_argument("--out", default=str(OUT), help="results JSON (default: %(default)s)")
    args = ap.parse_args(argv)
    draws = 100 if args.quick else args.draws
    inst = load_instance(args.instance)
    tt = timetable_from_instance(inst)
    p = inst.params
    days, weather, _ = complete_cold_days(inst, int(p.n_cold_days))
    model = load_energy_model(inst)
    policies = SEED_POLICIES[:1] if args.quick else SEED_POLICIES
    rows = []
    machine_info = machine()
    n_b = len(tt.block_ids)
    # baseline: per-draw path on one day, scaled
    spec_b = ScenarioSpec.from_params(p, days[:1], args.baseline_draws, realised=True)
    t0 = time.perf_counter()
    d = draw_scenarios(
        EnergyContext(tt, {days[0]: weather[days[0]]}, p, model),
        spec_b,
        np.zeros(n_b, bool),
        np.ones(n_b),
        batched=False,
    )
    simulate(tt, d, charge_plan(tt, p, np.zeros(n_b, bool), np.ones(n_b)), p)
    per_scenario = (time.perf_counter() - t0) / args.baseline_draws
    n_scen = len(days) * draws
    for pol in policies:
        t0 = time.perf_counter()
        res = simulate_policy(inst, pol, days, draws, int(p.seed), model, realised=True, tt=tt)
        sec = time.perf_counter() - t0
        baseline = per_scenario * n_scen
        rows.append({
            "name": f"policy_{pol.name.replace(' ', '_')}_{len(days)}d_x_{draws}",
            "value": sec, "unit": "s", "baseline": baseline, "ratio": baseline / sec,
            "failure_probability": float(res.fleet["failure_probability"]),
            "input": f"{inst.name}: {len(tt.leg_block)} legs x {len(days)} days x {draws} draws, "
                     f"model {model.name}; baseline: per-draw path scaled from "
                     f"{args.baseline_draws} draws",
            "machine": machine_info, "date": datetime.now(UTC).isoformat(timespec="seconds"),
        })  # fmt: skip
        print(f"{rows[-1]['name']}: {sec:.1f} s (per-draw path ~{baseline:.0f} s, "
              f"x{baseline / sec:.1f}); failure {rows[-1]['failure_probability']:.3f}")  # fmt: skip
    write_results(args.out, rows)
    return rows


if __name__ == "__main__":
    main()
