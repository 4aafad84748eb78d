"""Dask speed-up from 1 to 2 workers on a menu-scoring-like embarrassingly parallel workload.

Workload: a scale-test instance replicated from ``instances/durham``
(:func:`~wrbus_opt.data.replicate.replicate_instance`, built in a temporary folder), gamma
scenario draws on its timetable (``bench_kernel.gamma_draws``: the kernel's work does not
depend on where the energies come from), and a set of charge-plan options (opportunity
charging on/off x buffer levels). A task = (option, scenario chunk): the simulator kernel
(:func:`wrbus_opt.simulate.kernel.simulate`) on that slice of the draws; it returns per-block
failure counts. The reducer adds the counts in task order; every engine must give identical
counts. The draws are uploaded to each worker once (:meth:`Engine.share`) before timing.

Figures: ``dask_speedup_1_to_2_workers`` (value = speed-up, baseline = 1-worker seconds),
plus the in-process seconds and the upload seconds for reference. Target >= 1.6x.

Usage: ``python bench/bench_dask.py [--blocks 1650] [--draws 200] [--options 24] [--chunks 8]``
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
from _common import machine, write_results

REPO = Path(__file__).resolve().parents[1]
OUT = Path(__file__).with_name("results_dask.json")


@dataclass(frozen=True)
class Workload:
    """Everything the tasks read (uploaded once per worker)."""

    tt: Any
    leg_kwh: tuple[np.ndarray, ...]  # per scenario chunk c: (L, S_c) float32, contiguous
    lay_kwh: tuple[np.ndarray, ...]  # per scenario chunk c: (K, S_c) float32
    charges: tuple[np.ndarray, ...]  # per option: (K,) kWh
    params: Any


def score_task(task: tuple[int, int], w: Workload) -> np.ndarray:
    """Per-block failure counts of option ``o`` on scenario chunk ``c`` (pure)."""
    from wrbus_opt.scenarios import ScenarioDraws
    from wrbus_opt.simulate.kernel import ChargePlan, simulate

    o, c = task
    n_s = w.leg_kwh[c].shape[1]
    draws = ScenarioDraws(
        w.leg_kwh[c],
        w.lay_kwh[c],
        np.zeros((0, 0)),
        np.zeros((0, 0)),
        np.zeros(n_s, dtype=np.int64),
    )
    res = simulate(w.tt, draws, ChargePlan(w.charges[o]), w.params)
    return res.failed.sum(axis=1).astype(np.int64)


def build_workload(
    n_blocks: int, n_draws: int, n_options: int, n_chunks: int, seed: int = 0
) -> Workload:
    """Replicate Durham to ``n_blocks`` blocks, draw gamma energies, enumerate the options."""
    sys.path.insert(0, str(REPO / "bench"))
    from bench_kernel import gamma_draws

    from wrbus_opt.data.replicate import replicate_instance
    from wrbus_opt.energy.legs import timetable_from_instance
    from wrbus_opt.instance import load_instance
    from wrbus_opt.simulate.kernel import charge_plan

    with tempfile.TemporaryDirectory(prefix="wrbus-bench-") as tmp:
        folder = replicate_instance(REPO / "instances" / "durham", n_blocks, seed, Path(tmp) / "r")
        inst = load_instance(folder)
        tt = timetable_from_instance(inst)
    params = inst.params
    draws = gamma_draws(tt, params, n_draws, seed=seed)
    n_b = len(tt.block_ids)
    buffers = np.linspace(1.0, 1.3, max(1, n_options // 2))
    charges = []
    for oc in (False, True):
        for buf in buffers:
            plan = charge_plan(tt, params, np.full(n_b, oc), np.full(n_b, float(buf)))
            charges.append(np.asarray(plan.charge_kwh, dtype=np.float64))
    edges = np.linspace(0, n_draws, n_chunks + 1).astype(int)
    cuts = list(zip(edges[:-1], edges[1:], strict=True))
    legs = tuple(np.ascontiguousarray(draws.leg_kwh[:, a:b]) for a, b in cuts)
    lays = tuple(np.ascontiguousarray(draws.lay_kwh[:, a:b]) for a, b in cuts)
    return Workload(tt, legs, lays, tuple(charges[:n_options]), params)


def tasks_of(w: Workload) -> list[tuple[int, int]]:
    return [(o, c) for o in range(len(w.charges)) for c in range(len(w.leg_kwh))]


def run_on(engine: Any, w: Workload, tasks: list) -> tuple[np.ndarray, float, float]:
    """(counts (options, B), map seconds, upload seconds)."""
    t0 = time.perf_counter()
    handle = engine.share(w)
    upload = time.perf_counter() - t0
    engine.map(score_task, [(0, 0)] * engine.n_workers, shared=handle)  # warm-up
    t0 = time.perf_counter()
    parts = engine.map(score_task, tasks, shared=handle)
    seconds = time.perf_counter() - t0
    counts = np.zeros((len(w.charges), len(w.tt.block_ids)), dtype=np.int64)
    for (o, _), part in zip(tasks, parts, strict=True):
        counts[o] += part
    return counts, seconds, upload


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


def main(argv: list[str] | None = None) -> list[dict]:
    from wrbus_opt.engine import make_engine

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--blocks", type=int, default=1650)
    ap.add_argument("--draws", type=int, default=200)
    ap.add_argument("--options", type=int, default=24)
    ap.add_argument("--chunks", type=int, default=8)
    ap.add_argument("--no-in-process", action="store_true", help="skip the in-process run")
    ap.add_argument("--out", default=str(OUT))
    args = ap.parse_args(argv)
    capacity = parallel_capacity()
    print(f"free cores measured: {capacity:.2f} (load average {os.getloadavg()})", flush=True)
    t0 = time.perf_counter()
    w = build_workload(args.blocks, args.draws, args.options, args.chunks)
    setup_s = time.perf_counter() - t0
    tasks = tasks_of(w)
    mb = sum(a.nbytes for a in (*w.leg_kwh, *w.lay_kwh)) / 1e6
    print(f"workload: {len(w.tt.block_ids)} blocks, L={w.leg_kwh[0].shape[0]}, S={args.draws}, "
          f"{len(w.charges)} options, {len(tasks)} tasks, draws {mb:.0f} MB, "
          f"built in {setup_s:.1f} s", flush=True)  # fmt: skip
    timings: dict[str, tuple[float, float]] = {}
    ref = None
    runs = [("in-process", None)] if not args.no_in_process else []
    runs += [("1 worker", 1), ("2 workers", 2)]
    for label, n in runs:
        with make_engine(workers=n) as eng:
            counts, secs, up = run_on(eng, w, tasks)
        timings[label] = (secs, up)
        if ref is None:
            ref = counts
        identical = bool(np.array_equal(ref, counts))
        print(f"{label}: {secs:.2f} s (upload {up:.2f} s), identical={identical}", flush=True)
        if not identical:
            raise SystemExit(f"{label}: failure counts differ from the first run")
    one, two = timings["1 worker"][0], timings["2 workers"][0]
    date = datetime.now(UTC).isoformat(timespec="seconds")
    common = {
        "input": f"durham replicated to {len(w.tt.block_ids)} blocks, L={w.leg_kwh[0].shape[0]}, "
        f"S={args.draws}, {len(w.charges)} options x {args.chunks} scenario chunks, "
        f"draws {mb:.0f} MB",
        "machine": machine(),
        "free_cores_measured": capacity,
        "load_average_at_start": list(os.getloadavg()),
        "date": date,
    }
    out = [
        {
            "name": "dask_speedup_1_to_2_workers",
            "value": one / two,
            "unit": "x",
            "baseline": one,
            "ratio": one / two,
            "target": 1.6,
            "meets_target": one / two >= 1.6,
            "seconds_1_worker": one,
            "seconds_2_workers": two,
            "upload_s_1_worker": timings["1 worker"][1],
            "upload_s_2_workers": timings["2 workers"][1],
            "baseline_is": "the same tasks on a 1-worker LocalCluster (map time, draws uploaded)",
            "results_identical": True,
            **common,
        }
    ]
    if "in-process" in timings:
        inproc = timings["in-process"][0]
        out.append({
            "name": "dask_2_workers_vs_in_process",
            "value": two,
            "unit": "s",
            "baseline": inproc,
            "ratio": inproc / two,
            "baseline_is": "the same tasks in-process (builtin map)",
            **common,
        })  # fmt: skip
    text = json.dumps(out, indent=2)
    print(text)
    write_results(args.out, out)
    return out


if __name__ == "__main__":
    main()
