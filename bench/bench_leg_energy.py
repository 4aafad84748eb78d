"""Cost of the one leg-energy function on a whole instance x its cold-wave days.

Times :func:`wrbus_opt.energy.physics.legs.leg_energy` for every leg of the instance (Durham: ~94k
legs) on each of the ``n_cold_days`` coldest cold-wave days with complete weather, with and
without heaters, for the default Sci-ML ensemble (ensemble mean and variance, eqs. ens_mean /
ens_var) -- the call the simulator and the optimiser share. Baseline in the same run: the same
calls with the uncalibrated physics model (no network evaluation), so the ratio is the price of
the learned correction. Writes ``bench/results_leg_energy.json`` (name, value, unit, baseline,
ratio, machine, date).

Usage: ``python bench/bench_leg_energy.py [INSTANCE_DIR] [--repeat 3]``
"""

from __future__ import annotations

import argparse
import time
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
from _common import machine, write_results

from wrbus_opt.energy.physics.legs import leg_energy, timetable_from_instance
from wrbus_opt.energy.physics.model import PhysicsModel
from wrbus_opt.energy.registry import load_energy_model
from wrbus_opt.instance import load_instance
from wrbus_opt.scenarios.winters import complete_cold_days

OUT = Path(__file__).with_name("results_leg_energy.json")


def _time_all_days(tt, weather, params, model, repeat: int) -> float:
    """Best-of-``repeat`` wall time [s] of leg_energy over all days x {no heater, heater}."""
    n_b = len(tt.block_ids)
    buffer = np.ones(n_b)
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        for w in weather.values():
            for heater in (np.zeros(n_b, bool), np.ones(n_b, bool)):
                leg_energy(tt, w, params, model, heater, buffer)
        best = min(best, time.perf_counter() - t0)
    return best


def main(argv: list[str] | None = None) -> list[dict]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("instance", nargs="?", default="instances/durham")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--out", default=str(OUT), help="results JSON (default: %(default)s)")
    args = ap.parse_args(argv)
    inst = load_instance(args.instance)
    tt = timetable_from_instance(inst)
    days, weather, _ = complete_cold_days(inst, int(inst.params.n_cold_days))
    model = load_energy_model(inst)
    n_calls = 2 * len(days)
    sciml_s = _time_all_days(tt, weather, inst.params, model, args.repeat)
    physics_s = _time_all_days(tt, weather, inst.params, PhysicsModel(), args.repeat)
    machine_info = machine()
    now = datetime.now(UTC).isoformat(timespec="seconds")
    n_legs = len(tt.leg_block)
    rows = [
        {
            "name": "leg_energy_all_legs_x_cold_days",
            "value": sciml_s,
            "unit": "s",
            "baseline": physics_s,
            "ratio": sciml_s / physics_s,
            "input": f"{inst.name}: {n_legs} legs x {len(days)} days x (no heater, heater) "
            f"= {n_calls} calls, model {model.name}; baseline: physics model",
            "legs_per_s": n_legs * n_calls / sciml_s,
            "machine": machine_info,
            "date": now,
        }
    ]
    for r in rows:
        print(f"{r['name']}: {r['value']:.3f} s (physics {r['baseline']:.3f} s, x{r['ratio']:.2f}); "
              f"{r['legs_per_s']:.3g} legs/s")  # fmt: skip
    write_results(args.out, rows)
    return rows


if __name__ == "__main__":
    main()
