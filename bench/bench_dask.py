"""Dask speed-up from 1 to 2 workers on the optimiser's real scoring workload.

Workload: a scale-test instance replicated from ``instances/durham``
(:func:`~wrbus_opt.data.replicate.replicate_instance`, built in a temporary folder), its
default energy model, the coldest complete cold-wave days and the out-of-sample scenario
settings (seed + 1, ``--draws`` per day); the tasks are exactly those of an out-of-sample
scoring pass (:func:`wrbus_opt.simulate.options.scoring_tasks`: one per day x block chunk,
every (heater, buffer) policy, both charging variants), run through
:func:`wrbus_opt.simulate.scoring.engine_map_fn` -- the timetable, weather, parameters and
model are uploaded to each worker once per call, as in ``wrbus frontier --workers N``. The
weather tables are computed once before timing (they are the caller's work in every mode).

Each engine runs the same tasks twice: a warm-up (imports, compiled-kernel cache loads on every
worker) and the timed run. Every run must give bit-identical failure bits and fuel.

Figures: ``dask_speedup_1_to_2_workers`` (value = 1-worker seconds / 2-worker seconds,
baseline = 1-worker seconds; target >= 1.6x) and ``in_process_threads_speedup_1_to_2`` (the
default in-process path on 1 vs 2 threads, for reference).

Usage: ``python bench/bench_dask.py [--blocks 1650] [--days 4] [--draws 250] [--out FILE]``
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
from _common import machine, write_results

from wrbus_opt.energy.context import EnergyContext

REPO = Path(__file__).resolve().parents[1]
OUT = Path(__file__).with_name("results_dask.json")


def _spin(n: int) -> float:
    t0 = time.perf_counter()
    acc = 0
    for i in range(n):
        acc += i * i
    return time.perf_counter() - t0


def parallel_capacity(n: int = 5_000_000) -> float:
    """Cores free right now: 2 x (one spin alone) / (two spins at once, slowest) (~2 idle)."""
    import multiprocessing as mp

    alone = _spin(n)
    with mp.get_context("spawn").Pool(2) as pool:
        pool.map(_spin, [1000, 1000])  # start-up
        both = max(pool.map(_spin, [n, n]))
    return 2.0 * alone / both


def build_tasks(folder: Path, n_days: int, n_draws: int) -> tuple[list, Any]:
    """The out-of-sample scoring tasks of ``folder`` (tables computed here) and the layout."""
    from wrbus_opt.energy.registry import load_energy_model
    from wrbus_opt.energy.timetable import timetable_from_instance
    from wrbus_opt.instance import load_instance
    from wrbus_opt.scenarios.spec import ScenarioSpec
    from wrbus_opt.scenarios.winters import complete_cold_days
    from wrbus_opt.simulate.options import OptionSpace, menu_layout, scoring_tasks

    inst = load_instance(folder)
    p, tt = inst.params, timetable_from_instance(inst)
    model = load_energy_model(inst)
    days, weather, _ = complete_cold_days(inst, n_days)
    spec = ScenarioSpec.from_params(p, days, n_draws, int(p.seed) + 1)
    layout = menu_layout(tt, p, OptionSpace())
    return scoring_tasks(EnergyContext(tt, weather, p, model), spec, layout), layout


def run_on(engine: Any, tasks: list) -> tuple[Any, float]:
    """(reduced scores, seconds of the timed run) after a warm-up run of the same tasks."""
    from wrbus_opt.simulate.scoring import engine_map_fn, score_policies

    map_fn = engine_map_fn(engine)
    score_policies(tasks[: max(1, engine.n_workers)], map_fn)  # warm-up on every worker
    t0 = time.perf_counter()
    scores = score_policies(tasks, map_fn)
    return scores, time.perf_counter() - t0


def identical(a: Any, b: Any) -> bool:
    return all(np.array_equal(a.fail[k], b.fail[k]) and np.array_equal(a.fuel_l[k], b.fuel_l[k])
               for k in a.fail)  # fmt: skip


def main(argv: list[str] | None = None) -> list[dict]:
    from wrbus_opt.data.replicate import replicate_instance
    from wrbus_opt.engine import make_engine

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--blocks", type=int, default=1650)
    ap.add_argument("--days", type=int, default=4)
    ap.add_argument("--draws", type=int, default=250)
    ap.add_argument("--out", default=str(OUT))
    args = ap.parse_args(argv)
    capacity = parallel_capacity()
    print(f"free cores measured: {capacity:.2f} (load average {os.getloadavg()})", flush=True)
    with tempfile.TemporaryDirectory(prefix="wrbus-bench-") as tmp:
        folder = replicate_instance(REPO / "instances" / "durham", args.blocks, 7,
                                    Path(tmp) / "r")  # fmt: skip
        t0 = time.perf_counter()
        tasks, layout = build_tasks(folder, args.days, args.draws)
        setup_s = time.perf_counter() - t0
        tt = tasks[0].energy.tt
        print(f"workload: {len(tt.block_ids)} blocks, {len(tt.leg_block)} legs, "
              f"{args.days} days x {args.draws} draws, {len(layout.policies)} policies, "
              f"{len(tasks)} tasks, set up in {setup_s:.1f} s", flush=True)  # fmt: skip
        runs = [("in-process 1 thread", {"threads": 1}), ("in-process 2 threads", {"threads": 2}),
                ("1 worker", {"workers": 1}), ("2 workers", {"workers": 2})]  # fmt: skip
        timings: dict[str, float] = {}
        ref = None
        for label, kw in runs:
            with make_engine(**kw) as eng:
                scores, secs = run_on(eng, tasks)
            timings[label] = secs
            ref = scores if ref is None else ref
            same = identical(ref, scores)
            print(f"{label}: {secs:.2f} s, identical={same}", flush=True)
            if not same:
                raise SystemExit(f"{label}: scores differ from the first run")
    one, two = timings["1 worker"], timings["2 workers"]
    t1, t2 = timings["in-process 1 thread"], timings["in-process 2 threads"]
    common = {
        "input": f"durham replicated to {len(tt.block_ids)} blocks ({len(tt.leg_block)} legs), "
        f"{args.days} days x {args.draws} out-of-sample draws, {len(layout.policies)} policies, "
        f"{len(tasks)} scoring tasks",
        "machine": machine(),
        "free_cores_measured": capacity,
        "load_average_at_start": list(os.getloadavg()),
        "date": datetime.now(UTC).isoformat(timespec="seconds"),
        "results_identical": True,
    }
    out = [
        {
            "name": "dask_speedup_1_to_2_workers", "value": one / two, "unit": "x",
            "baseline": one, "ratio": one / two, "target": 1.6, "meets_target": one / two >= 1.6,
            "seconds_1_worker": one, "seconds_2_workers": two,
            "baseline_is": "the same scoring tasks on a 1-worker LocalCluster (context uploaded "
                           "once per call)", **common,
        },
        {
            "name": "in_process_threads_speedup_1_to_2", "value": t1 / t2, "unit": "x",
            "baseline": t1, "ratio": t1 / t2, "seconds_1_thread": t1, "seconds_2_threads": t2,
            "baseline_is": "the same tasks in process on one thread", **common,
        },
    ]  # fmt: skip
    write_results(args.out, out)
    for r in out:
        print(f"{r['name']}: {r['value']:.2f}x (baseline {r['baseline']:.1f} s)")
    return out


if __name__ == "__main__":
    main()
