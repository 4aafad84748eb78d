"""Kernel speed: leg-draws per second of the vectorised kernel vs a per-leg Python loop.

Both run on the SAME input (a real instance's timetable if given, else a synthetic 60-block
timetable with the seed paper's size, ~32k legs); the loop runs on a slice (first blocks,
first scenarios) and is scaled per leg-draw. Writes ``bench/results_kernel.json``.

Usage: ``python bench/bench_kernel.py [INSTANCE_DIR] [--draws S]``
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from wrbus_opt.energy.legs import Timetable
from wrbus_opt.parameters import make_parameters
from wrbus_opt.scenarios import ScenarioDraws
from wrbus_opt.simulate.kernel import ChargePlan, simulate, simulate_loop


def synthetic_timetable(n_blocks: int = 60, trips: int = 18, legs: int = 30) -> Timetable:
    """60 blocks x 18 trips x 30 legs (0.5 km, 60 s), 10-min layovers at one terminal."""
    n_k, n_l = n_blocks * trips, n_blocks * trips * legs
    lay = np.tile(np.r_[np.ones(trips - 1, bool), False], n_blocks)
    return Timetable(
        block_ids=np.array([f"b{i}" for i in range(n_blocks)]),
        leg_block=np.repeat(np.arange(n_blocks), trips * legs),
        leg_trip=np.repeat(np.arange(n_k), legs),
        trip_block=np.repeat(np.arange(n_blocks), trips),
        trip_first_leg=np.arange(n_k) * legs,
        trip_last_leg=np.arange(n_k) * legs + legs - 1,
        block_first_trip=np.arange(n_blocks) * trips,
        block_n_trips=np.full(n_blocks, trips),
        leg_distance_km=np.full(n_l, 0.5),
        leg_duration_s=np.full(n_l, 60.0),
        leg_dwell_s=np.zeros(n_l),
        leg_depart_s=np.zeros(n_l),
        leg_is_deadhead=np.zeros(n_l, bool),
        lay_after_trip=lay,
        lay_duration_s=np.where(lay, 600.0, 0.0),
        lay_start_s=np.zeros(n_k),
        lay_terminal=np.where(lay, 0, -1),
        terminal_ids=np.array(["T0"]),
        trip_running_s=np.full(n_k, 1800.0),
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("instance", nargs="?")
    ap.add_argument("--draws", type=int, default=400)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    if args.instance:
        from wrbus_opt.energy.legs import timetable_from_instance
        from wrbus_opt.instance import load_instance

        tt = timetable_from_instance(load_instance(args.instance))
        label = f"instance {args.instance}"
    else:
        tt = synthetic_timetable()
        label = "synthetic 60 blocks x 18 trips x 30 legs"
    params = make_parameters({})
    rng = np.random.default_rng(0)
    n_l, n_k, n_s = len(tt.leg_block), len(tt.trip_block), args.draws
    # mean leg energy chosen so that about half of the block-draws fail (mixed regime)
    km = np.asarray(tt.leg_distance_km)
    per_block_km = np.bincount(tt.leg_block, km, len(tt.block_ids))
    scale = np.median(per_block_km) / (params.battery_usable_kwh * 0.8)
    leg = (rng.gamma(4.0, 0.25, (n_l, n_s)) * (km / scale)[:, None]).astype(np.float32)
    draws = ScenarioDraws(leg, rng.gamma(2.0, 0.5, (n_k, n_s)).astype(np.float32),
                          np.zeros((0, 0)), np.zeros((0, 0)), np.repeat(0, n_s))  # fmt: skip
    charge = ChargePlan(np.zeros(n_k))
    simulate(tt, draws, charge, params)  # warm-up
    times = []
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        res = simulate(tt, draws, charge, params)
        times.append(time.perf_counter() - t0)
    kernel_rate = n_l * n_s / min(times)
    nb = 3
    loop_legs = int(np.sum(np.isin(tt.leg_block, np.arange(nb))))
    t0 = time.perf_counter()
    simulate_loop(tt, draws.leg_kwh, draws.lay_kwh, charge, params, range(nb), range(20))
    loop_rate = loop_legs * 20 / (time.perf_counter() - t0)
    out = {
        "name": "kernel_leg_draws_per_s",
        "value": kernel_rate,
        "unit": "leg-draws/s",
        "baseline": loop_rate,
        "ratio": kernel_rate / loop_rate,
        "failure_share": float(res.failed.mean()),
        "input": f"{label}; L={n_l}, S={n_s}",
        "threads": "numpy default (single-threaded ufuncs)",
        "machine": f"{platform.processor() or platform.machine()} {platform.system()} "
        f"py{platform.python_version()} numpy{np.__version__}",
        "date": datetime.now(UTC).isoformat(timespec="seconds"),
    }
    print(json.dumps(out, indent=2))
    path = Path(__file__).with_name("results_kernel.json")
    path.write_text(json.dumps(out, indent=2) + "\n", encoding="utf-8")


if __name__ == "__main__":
    main()
