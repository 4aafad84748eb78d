"""Scenario-generation speed on a real instance: batched path vs the per-draw path.

Cases (Durham by default; observed weather of the coldest complete cold-wave days, physics
cabin model; policy: heater on every other block, buffer 1.1 there):

- ``offsets_first``: forecast offsets (``realised=False``), ``days x draws`` in-sample,
  random numbers generated (cache cleared) -- the optimiser's first policy;
- ``offsets_next_policy``: the same spec for a second policy (random numbers reused:
  common random numbers, the optimiser's other policies);
- ``realised``: observed weather, ``days x oos_draws`` (random numbers generated chunk by chunk;
  too large for the cache).

Baseline = the per-draw path (``batched=False``, one ``leg_energy`` per scenario) in the same
run, timed on a subset of draws and scaled linearly to the case's scenario count. The batched
results are checked against the per-draw ones on that subset. Writes
``bench/results_scenarios.json`` (a list of records ``name, value, unit, baseline, ratio,
machine, date, ...``).

Usage: ``python bench/bench_scenarios.py [INSTANCE_DIR] [--days 8] [--draws 50]
[--oos-draws 500] [--workers N]``
"""

from __future__ import annotations

import argparse
import json
import time
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
from _common import machine, write_results

from wrbus_opt.energy.context import EnergyContext
from wrbus_opt.energy.physics.legs import timetable_from_instance
from wrbus_opt.energy.physics.model import PhysicsModel
from wrbus_opt.instance import load_instance
from wrbus_opt.scenarios.leg_draws import draw_scenarios
from wrbus_opt.scenarios.leg_noise import clear_noise_cache
from wrbus_opt.scenarios.spec import ScenarioSpec
from wrbus_opt.scenarios.winters import complete_cold_days

REPO = Path(__file__).resolve().parents[1]


def _record(name: str, seconds: float, baseline_s: float, n_scen: int, extra: dict) -> dict:
    return {
        "name": f"scenarios_{name}",
        "value": seconds,
        "unit": "s",
        "baseline": baseline_s,
        "ratio": baseline_s / seconds,
        "scenarios": n_scen,
        **extra,
        "machine": machine(),
        "date": datetime.now(UTC).isoformat(timespec="seconds"),
    }


def _per_draw_seconds(tt, weather, p, model, spec_full, policy, n_sub: int) -> tuple:
    """Per-draw path on the first ``n_sub`` draws of the first two days; (s/scenario, draws)."""
    days = spec_full.days[: min(2, len(spec_full.days))]
    sub = ScenarioSpec(days, n_sub, spec_full.seed, spec_full.forecast_error_sd_c,
                       spec_full.leg_noise_scale, spec_full.realised)  # fmt: skip
    t0 = time.perf_counter()
    ref = draw_scenarios(EnergyContext(tt, weather, p, model), sub, *policy, batched=False)
    return (time.perf_counter() - t0) / sub.n_scenarios, sub, ref


def _agreement(tt, weather, p, model, sub, policy, ref) -> dict:
    """Batched vs per-draw on the subset: leg draws and the kernel's failure flags."""
    from wrbus_opt.simulate.kernel import charge_plan, simulate

    got = draw_scenarios(EnergyContext(tt, weather, p, model), sub, *policy, noise=None)
    n_b = len(tt.block_ids)
    charge = charge_plan(tt, p, np.zeros(n_b, bool), policy[1])
    f_got = simulate(tt, got, charge, p).failed
    f_ref = simulate(tt, ref, charge, p).failed
    return {
        "max_rel_diff_vs_per_draw": float(
            np.max(np.abs(got.leg_kwh - ref.leg_kwh) / np.maximum(ref.leg_kwh, 1e-3))
        ),
        "failed_flags_differing": int(np.sum(f_got != f_ref)),
        "failed_flags_compared": int(f_ref.size),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("instance", nargs="?", default=str(REPO / "instances" / "durham"))
    ap.add_argument("--days", type=int, default=8)
    ap.add_argument("--draws", type=int, default=50)
    ap.add_argument("--oos-draws", type=int, default=500)
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--out", default=str(Path(__file__).with_name("results_scenarios.json")))
    args = ap.parse_args()
    inst = load_instance(args.instance)
    tt = timetable_from_instance(inst)
    p = inst.params
    days, weather, _ = complete_cold_days(inst, args.days)
    model = PhysicsModel()
    n_b = len(tt.block_ids)
    heater = np.arange(n_b) % 2 == 0
    policy = (heater, np.where(heater, 1.1, 1.0))
    other = (~heater, np.where(heater, 1.0, 1.1))
    common = {"input": f"instance {Path(args.instance).name}, L={len(tt.leg_block)}, "
              f"K={len(tt.trip_block)}, {len(days)} days", "workers": args.workers}  # fmt: skip
    out = []

    spec = ScenarioSpec.from_params(p, days, args.draws, 1)
    per_s, sub, ref = _per_draw_seconds(tt, weather, p, model, spec, policy, 10)
    clear_noise_cache()
    t0 = time.perf_counter()
    draw_scenarios(EnergyContext(tt, weather, p, model), spec, *policy, workers=args.workers)
    first = time.perf_counter() - t0
    t0 = time.perf_counter()
    draw_scenarios(EnergyContext(tt, weather, p, model), spec, *other, workers=args.workers)
    nxt = time.perf_counter() - t0
    clear_noise_cache()
    agree = _agreement(tt, weather, p, model, sub, policy, ref)
    extra = {**common, "target_s": 3.0, **agree,
             "baseline_is": f"per-draw path, {sub.n_scenarios} draws timed, scaled"}  # fmt: skip
    out.append(_record("offsets_first", first, per_s * spec.n_scenarios, spec.n_scenarios, extra))
    out.append(_record("offsets_next_policy", nxt, per_s * spec.n_scenarios, spec.n_scenarios,
                       extra))  # fmt: skip

    spec = ScenarioSpec.from_params(p, days, args.oos_draws, 2, realised=True)
    per_s, sub, ref = _per_draw_seconds(tt, weather, p, model, spec, policy, 25)
    clear_noise_cache()
    t0 = time.perf_counter()
    draw_scenarios(EnergyContext(tt, weather, p, model), spec, *policy, workers=args.workers)
    real = time.perf_counter() - t0
    agree = _agreement(tt, weather, p, model, sub, policy, ref)
    clear_noise_cache()
    extra = {**common, "target_s": 5.0, **agree,
             "baseline_is": f"per-draw path, {sub.n_scenarios} draws timed, scaled"}  # fmt: skip
    out.append(_record("realised", real, per_s * spec.n_scenarios, spec.n_scenarios, extra))
    text = json.dumps(out, indent=2)
    print(text)
    write_results(args.out, out)


if __name__ == "__main__":
    main()
