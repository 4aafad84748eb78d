"""Wall time of the full frontier (``wrbus frontier`` defaults) with out-of-sample menus.

Runs ``wrbus_opt.optimise.api.frontier_instance(INSTANCE, out_dir=tmp)`` (10 alphas, default
energy model and scenario settings) and records its wall time and the process's peak RSS. The
scoring tasks are run through a timing ``map_fn`` (builtin :func:`map` inside), so the time of
the in-sample and out-of-sample scoring is reported too.

Baseline (same run): the previous implementation re-drew and re-simulated every checked plan
and fixed policy on the whole out-of-sample set (``simulate_policy`` on ``draw_oos``). One such
direct re-simulation (the plan of the smallest positive alpha) is timed after the frontier and
its bound is checked to equal the frontier's (``out_of_sample_failure`` and ``ci_high``, exact
float equality); the baseline is the frontier's time without its out-of-sample scoring plus one
direct re-simulation per checked plan and fixed policy (the old in-sample scoring, ~3x slower,
is not counted: the baseline is a lower bound).

Writes ``bench/results_frontier.json`` (records ``name, value, unit, baseline, ratio, machine,
date, ...``). Usage: ``python bench/bench_frontier.py [INSTANCE_DIR] [--quick]`` (``--quick``:
two alphas, 0.1 and 0).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import tempfile
import time
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
from _common import machine, write_results

from wrbus_opt.optimise import api
from wrbus_opt.optimise.oos import oos_bound, plan_policy, simulate_policy
from wrbus_opt.optimise.risk import RiskSpec

REPO = Path(__file__).resolve().parents[1]
TARGET_S = 180.0


class TimedMap:
    """``map_fn`` that runs tasks in process and sums their wall time by scenario seed."""

    def __init__(self) -> None:
        self.seconds: dict[int, float] = {}
        self.tasks: dict[int, int] = {}

    def __call__(self, fn, tasks):
        out = []
        for t in tasks:
            t0 = time.perf_counter()
            out.append(fn(t))
            seed = int(t.spec.seed)
            self.seconds[seed] = self.seconds.get(seed, 0.0) + time.perf_counter() - t0
            self.tasks[seed] = self.tasks.get(seed, 0) + 1
        return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("instance", nargs="?", default=str(REPO / "instances" / "durham"))
    ap.add_argument("--quick", action="store_true", help="two alphas (0.1, 0) instead of 10")
    args = ap.parse_args()
    alphas = (0.1, 0.0) if args.quick else api.DEFAULT_ALPHAS
    timed = TimedMap()
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        table, plans, fixed = api.frontier_instance(args.instance, alphas, out_dir=tmp,
                                                    progress=False, map_fn=timed)  # fmt: skip
        total_s = time.perf_counter() - t0
        written = sorted(os.listdir(tmp))
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    seeds = sorted(timed.seconds)
    in_s, oos_s = timed.seconds[seeds[0]], timed.seconds[seeds[-1]]
    n_checked = int(sum(p.choice is not None for p in plans)) + len(fixed)

    # baseline: one direct re-simulation of a plan on the whole out-of-sample set
    prep = api.prepare(args.instance)
    plan = min((p for p in plans if p.choice is not None and p.alpha > 0), key=lambda p: p.alpha)
    t1 = time.perf_counter()
    h, b, oc, terms = plan_policy(prep.menu, plan.choice)
    direct = simulate_policy(prep.tt, prep.draw_oos, prep.inst.params, h, b, oc, terms).failed
    direct_s = time.perf_counter() - t1
    bound = oos_bound(direct, RiskSpec(plan.risk_measure, plan.alpha, plan.joint_k))
    t2 = time.perf_counter()
    streamed = prep.oos.simulate_plan(plan.choice)  # the single-solve path (no lookup)
    streamed_s = time.perf_counter() - t2
    baseline_s = total_s - oos_s + n_checked * direct_s
    common = {"machine": machine(), "date": datetime.now(UTC).isoformat(timespec="seconds")}
    records = [
        {
            "name": f"frontier_wall_s_{Path(args.instance).name}_{len(alphas)}_alphas",
            "value": total_s, "unit": "s",
            "baseline": baseline_s, "ratio": baseline_s / total_s, "target_s": TARGET_S,
            "meets_target": total_s < TARGET_S,
            "in_sample_scoring_s": in_s, "oos_scoring_s": oos_s,
            "scoring_tasks": {"in_sample": timed.tasks[seeds[0]], "oos": timed.tasks[seeds[-1]]},
            "plans_checked_oos": n_checked,
            "n_scenarios_oos": int(prep.oos.n_scenarios), "n_options": int(prep.menu.fail.shape[0]),
            "statuses": list(table["status"]),
            "files_written": len(written),
            "baseline_is": "same run: frontier minus its OOS scoring + one direct OOS "
                           "re-simulation (draw_oos + kernel) per checked plan/fixed policy",
            **common,
        },
        {
            "name": "frontier_peak_rss_mb", "value": peak_mb, "unit": "MB",
            "baseline": None, "ratio": None,
            "note": "ru_maxrss of the process after the frontier (before the baseline run)",
            **common,
        },
        {
            "name": "oos_direct_resimulation_one_plan_s", "value": direct_s, "unit": "s",
            "baseline": None, "ratio": None,
            "frontier_bound_equals_direct": bool(
                bound.failure == plan.out_of_sample_failure
                and bound.ci_high == plan.out_of_sample_ci_high),
            "direct_failure": bound.failure, "frontier_failure": plan.out_of_sample_failure,
            "flags": int(direct.size), "plan_alpha": plan.alpha,
            "streamed_plan_resimulation_s": streamed_s,
            "streamed_equals_direct": bool(np.array_equal(streamed, direct)), **common,
        },
    ]  # fmt: skip
    out = REPO / "bench" / "results_frontier.json"
    write_results(out, records)
    print(json.dumps(records, indent=2))


if __name__ == "__main__":
    main()
