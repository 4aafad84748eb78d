"""Wall time of the full frontier (``wrbus frontier`` defaults) with out-of-sample menus.

Runs ``wrbus_opt.optimise.api.frontier_instance(INSTANCE, SolveConfig(winter_cv=False), out_dir=tmp)``
(10 alphas, default energy model and scenario settings) and records its wall time and the
process's peak RSS. ``winter_cv=False``: these figures (and issue 14's baseline) were defined
before the leave-one-winter-out check, which is on by default for a record of >= 3 winters
(Durham and its replicas: 5) and scores every fold's days too; the frontier with the check is
``bench_winter_cv.py``'s figure. The
scoring tasks are run through a timing ``map_fn`` (the default in-process path inside: one
thread per CPU; or ``--workers N``: a LocalCluster), so the time of the in-sample and
out-of-sample scoring is reported too.

``--replicate N``: the frontier of a scale-test instance of ``N`` blocks resampled from
INSTANCE (``wrbus instance replicate INSTANCE --blocks N --seed 7``, built in a temporary
folder; issue 6's 6,600-block figure, target < 15 min and peak memory < 8 GB). Its baseline is
the streamed re-simulation of one plan (the whole-fleet direct re-draw would hold every
scenario's trips at once), checked equal to the frontier's lookup.

Baseline (same run): the previous implementation re-drew and re-simulated every checked plan
and fixed policy on the whole out-of-sample set (``simulate_on_draws`` on ``draw_oos``). One such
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

from _common import machine, write_results
from _timing import TimedMap

from wrbus_opt.optimise import api
from wrbus_opt.optimise.config import SolveConfig
from wrbus_opt.simulate.oos import oos_bound, plan_policy, simulate_on_draws
from wrbus_opt.simulate.risk import RiskSpec

REPO = Path(__file__).resolve().parents[1]
TARGET_S = 180.0


def _peak_rss_mb(engine) -> tuple[float, float]:
    """(this process's peak RSS, the sum of the workers' peak RSS) [MB] (ru_maxrss)."""
    own = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    if getattr(engine, "client", None) is None:
        return own, 0.0
    peaks = engine.client.run(
        lambda: __import__("resource").getrusage(__import__("resource").RUSAGE_SELF).ru_maxrss)
    return own, sum(peaks.values()) / 1024.0


def main() -> None:
    from wrbus_opt.data.replicate import replicate_instance

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("instance", nargs="?", default=str(REPO / "instances" / "durham"))
    ap.add_argument("--quick", action="store_true", help="two alphas (0.1, 0) instead of 10")
    ap.add_argument("--replicate", type=int, default=None, metavar="N",
                    help="frontier of INSTANCE replicated to N blocks (seed 7)")
    ap.add_argument("--workers", type=int, default=None, help="LocalCluster of N workers")
    ap.add_argument("--out", default=None, help="results JSON (default bench/results_frontier"
                    ".json, with --replicate bench/results_frontier_replicate.json; issue "
                    "14's 6,600-block figures: bench_frontier_scale.py)")
    args = ap.parse_args()
    alphas = (0.1, 0.0) if args.quick else api.DEFAULT_ALPHAS
    default_out = "results_frontier_replicate.json" if args.replicate else "results_frontier.json"
    out = Path(args.out) if args.out else REPO / "bench" / default_out
    with tempfile.TemporaryDirectory(prefix="wrbus-bench-") as tmp:
        instance = Path(args.instance)
        if args.replicate:
            t0 = time.perf_counter()
            instance = replicate_instance(instance, args.replicate, 7, Path(tmp) / "replica")
            print(f"replicated to {args.replicate} blocks in {time.perf_counter() - t0:.1f} s",
                  flush=True)  # fmt: skip
        records = run(instance, alphas, args, Path(tmp) / "out")
    write_results(out, records)
    print(json.dumps(records, indent=2))


def run(instance: Path, alphas, args, out_dir: Path) -> list[dict]:
    from wrbus_opt.engine import make_engine
    from wrbus_opt.simulate.scoring import engine_map_fn

    label = f"rep{args.replicate}" if args.replicate else instance.name
    if args.workers:  # a figure of its own: names stay unique across results files
        label += f"_workers{args.workers}"
    with make_engine(workers=args.workers) as engine:
        timed = TimedMap(engine_map_fn(engine))
        t0 = time.perf_counter()
        config = SolveConfig(alphas=tuple(alphas), winter_cv=False)
        table, plans, fixed = api.frontier_instance(instance, config, out_dir=out_dir,
                                                    progress=False, map_fn=timed)  # fmt: skip
        total_s = time.perf_counter() - t0
        own_mb, workers_mb = _peak_rss_mb(engine)
    written = sorted(os.listdir(out_dir))
    seeds = sorted(timed.seconds)
    in_s, oos_s = timed.seconds[seeds[0]], timed.seconds[seeds[-1]]
    n_checked = int(sum(p.choice is not None for p in plans)) + len(fixed)
    common = {"machine": machine(), "date": datetime.now(UTC).isoformat(timespec="seconds")}
    target_s, target_mb = (900.0, 8192.0) if args.replicate else (TARGET_S, None)

    # baseline: one re-simulation of a plan on the whole out-of-sample set
    prep = api.prepare(instance, SolveConfig(winter_cv=False), keep_energies=False)
    plan = min((p for p in plans if p.choice is not None and p.alpha > 0), key=lambda p: p.alpha)
    spec = RiskSpec(plan.risk_measure, plan.alpha, plan.joint_k)
    t1 = time.perf_counter()
    if args.replicate:
        direct = prep.oos.simulate_plan(plan.choice)  # streamed, chunked by day x block
    else:
        h, b, oc, terms = plan_policy(prep.menu, plan.choice)
        direct = simulate_on_draws(prep.tt, prep.draw_oos, prep.inst.params, h, b, oc, terms).failed
    direct_s = time.perf_counter() - t1
    bound = oos_bound(direct, spec)
    baseline_s = total_s - oos_s + n_checked * direct_s
    peak_mb = own_mb + workers_mb
    return [
        {
            "name": f"frontier_wall_s_{label}_{len(alphas)}_alphas",
            "value": total_s, "unit": "s",
            "baseline": baseline_s, "ratio": baseline_s / total_s, "target_s": target_s,
            "meets_target": total_s < target_s,
            "in_sample_scoring_s": in_s, "oos_scoring_s": oos_s,
            "scoring_tasks": {"in_sample": timed.tasks[seeds[0]], "oos": timed.tasks[seeds[-1]]},
            "plans_checked_oos": n_checked, "engine": engine.kind, "workers": args.workers,
            "winter_cv": False,
            "blocks": len(prep.tt.block_ids), "legs": len(prep.tt.leg_block),
            "n_scenarios_oos": int(prep.oos.n_scenarios), "n_options": int(prep.menu.fail.shape[0]),
            "statuses": list(table["status"]),
            "files_written": len(written),
            # the quantile-padding baseline (baselines.csv), part of the wall time above
            "quantile_baseline_s": json.loads((out_dir / "frontier.json").read_text())
            ["provenance"].get("quantile_baseline_seconds"),
            "baseline_is": "same run: frontier minus its OOS scoring + one re-simulation of a plan "
                           "on the whole OOS set per checked plan/fixed policy",
            **common,
        },
        {
            "name": f"frontier_peak_rss_mb_{label}", "value": peak_mb, "unit": "MB",
            "baseline": None, "ratio": None, "target_mb": target_mb,
            "meets_target": None if target_mb is None else peak_mb < target_mb,
            "process_mb": own_mb, "workers_mb": workers_mb,
            "note": "ru_maxrss of the process (plus its Dask workers) after the frontier",
            **common,
        },
        {
            "name": f"oos_resimulation_one_plan_s_{label}", "value": direct_s, "unit": "s",
            "baseline": None, "ratio": None,
            "frontier_bound_equals_resimulation": bool(
                bound.failure == plan.out_of_sample_failure
                and bound.ci_high == plan.out_of_sample_ci_high),
            "resimulated_failure": bound.failure, "frontier_failure": plan.out_of_sample_failure,
            "flags": int(direct.size), "plan_alpha": plan.alpha,
            "resimulation": "streamed" if args.replicate else "direct draw_oos + kernel",
            **common,
        },
    ]  # fmt: skip


if __name__ == "__main__":
    main()
