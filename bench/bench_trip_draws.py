"""Trip-level scoring draws vs the leg-level draws they replace (formulations/trips.md).

On a real instance (Durham by default, its default energy model, the coldest complete
cold-wave days, forecast offsets on) this script measures

- ``trip_draws_scoring_s``: scoring every (heater, buffer) policy of the default option space
  (both charging variants) on ``days x draws`` scenarios with the streamed trip-level tasks
  (:func:`wrbus_opt.simulate.scoring.score_task`, in process, one thread); baseline: the
  leg-level path on the same scenarios -- ``draw_scenarios`` per policy (legs ``(L, S)``), the
  kernel's trip sums and ``simulate`` per charging variant;
- ``trip_draws_failure_difference``: fleet failure probability of each policy from the two
  generators (same offsets and members per scenario, independent per-leg/per-trip noise),
  the largest absolute difference and its two-sided 95 % bound from the paired per-scenario
  differences (the claim: equal in distribution);
- ``trip_draws_truncation_mass_kwh``: the largest over trips and realisations of
  ``sum_i E[max(0, -X_i)]`` (``truncation_mass_kwh``), the only difference between the two
  models, against the mean trip energy.

Writes ``bench/results_trip_draws.json``. Usage: ``python bench/bench_trip_draws.py
[INSTANCE_DIR] [--days 2] [--draws 100] [--quick] [--out FILE]``.
"""

from __future__ import annotations

import argparse
import time
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
from _common import machine, write_results

from wrbus_opt.energy.context import EnergyContext
from wrbus_opt.energy.physics.batch import leg_energy_batch
from wrbus_opt.energy.physics.moments import truncation_mass_kwh
from wrbus_opt.energy.registry import load_energy_model
from wrbus_opt.energy.timetable import timetable_from_instance
from wrbus_opt.instance import load_instance
from wrbus_opt.scenarios.leg_draws import draw_scenarios
from wrbus_opt.scenarios.spec import ScenarioSpec, scenario_realisations, traction_cv
from wrbus_opt.scenarios.winters import complete_cold_days
from wrbus_opt.simulate.kernel import ChargePlan, simulate
from wrbus_opt.simulate.options import OptionSpace, menu_layout, scoring_tasks
from wrbus_opt.simulate.scoring import reduce_parts, score_task

REPO = Path(__file__).resolve().parents[1]


def _record(name: str, value: float, unit: str, baseline: float | None, **extra) -> dict:
    return {
        "name": name, "value": value, "unit": unit, "baseline": baseline,
        "ratio": (baseline / value) if baseline and value else None, **extra,
        "machine": machine(), "date": datetime.now(UTC).isoformat(timespec="seconds"),
    }  # fmt: skip


def _truncation(tt, weather, p, model, spec, layout) -> tuple[float, float]:
    """Largest trip truncation mass [kWh] over the spec's first day's realisations and both
    heater states, and the mean trip energy [kWh]."""
    day = spec.days[0]
    offs, mems = scenario_realisations(spec, int(model.n_members), 0)
    n_b = len(tt.block_ids)
    worst, mean_trip = 0.0, []
    k, cv = float(spec.leg_noise_scale), traction_cv(p)
    for heater in sorted({h for h, _ in layout.policies}):
        be = leg_energy_batch(tt, weather[day], p, model, np.full(n_b, heater), np.ones(n_b),
                              offs, mems)  # fmt: skip
        mu = be.total_kwh.astype(float)
        sd = np.sqrt((k * be.cabin_sd_kwh.astype(float)) ** 2
                     + (cv * be.traction_kwh.astype(float)) ** 2)  # fmt: skip
        mass = np.add.reduceat(truncation_mass_kwh(mu, sd), tt.trip_first_leg, axis=1)
        worst = max(worst, float(mass.max()))
        mean_trip.append(float(np.add.reduceat(mu, tt.trip_first_leg, axis=1).mean()))
    return worst, float(np.mean(mean_trip))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("instance", nargs="?", default=str(REPO / "instances" / "durham"))
    ap.add_argument("--days", type=int, default=2)
    ap.add_argument("--draws", type=int, default=100)
    ap.add_argument("--quick", action="store_true", help="1 day x 30 draws")
    ap.add_argument("--out", default=str(REPO / "bench" / "results_trip_draws.json"))
    args = ap.parse_args(argv)
    n_days, n_draws = (1, 30) if args.quick else (args.days, args.draws)

    inst = load_instance(args.instance)
    p, tt = inst.params, timetable_from_instance(inst)
    model = load_energy_model(inst)
    days, weather, _ = complete_cold_days(inst, n_days)
    spec = ScenarioSpec.from_params(p, days, n_draws)
    layout = menu_layout(tt, p, OptionSpace())
    n_b = len(tt.block_ids)

    t0 = time.perf_counter()
    tasks = scoring_tasks(EnergyContext(tt, weather, p, model), spec, layout)
    trip = reduce_parts([score_task(t) for t in tasks])
    trip_s = time.perf_counter() - t0

    t0 = time.perf_counter()
    leg_fail = {}
    for i, (h, buf) in enumerate(layout.policies):
        d = draw_scenarios(EnergyContext(tt, weather, p, model), spec, np.full(n_b, h),
                           np.full(n_b, buf))  # fmt: skip
        leg_fail[(h, buf)] = np.stack([simulate(tt, d, ChargePlan(row), p).failed
                                       for row in layout.charge_kwh[i]])  # fmt: skip
        del d
    leg_s = time.perf_counter() - t0

    diffs = []
    for key, lf in leg_fail.items():
        for v in range(lf.shape[0]):
            a = lf[v].mean(axis=0)  # per-scenario fleet failure fraction, leg-level
            b = trip.fail[key][v].mean(axis=0)
            dd = b - a
            half = 1.96 * dd.std(ddof=1) / np.sqrt(len(dd))
            diffs.append({"policy": [bool(key[0]), float(key[1])], "charging": bool(v),
                          "leg_level": float(a.mean()), "trip_level": float(b.mean()),
                          "difference": float(dd.mean()), "ci95_half_width": float(half)})  # fmt: skip
    worst = max(diffs, key=lambda r: abs(r["difference"]))
    mass, mean_trip = _truncation(tt, weather, p, model, spec, layout)
    n_s = spec.n_scenarios
    rows = [
        _record("trip_draws_scoring_s", trip_s, "s", leg_s, policies=len(layout.policies),
                scenarios=n_s, legs=len(tt.leg_block), trips=len(tt.trip_block),
                tasks=len(tasks), baseline_is="leg-level draw_scenarios + simulate per policy "
                "and charging variant on the same scenarios", instance=str(args.instance)),
        _record("trip_draws_failure_difference", abs(worst["difference"]), "1", None,
                n_outside_ci95=sum(abs(r["difference"]) > r["ci95_half_width"] for r in diffs),
                n_compared=len(diffs), worst=worst, per_policy=diffs, scenarios=n_s),
        _record("trip_draws_truncation_mass_kwh", mass, "kWh", None, mean_trip_kwh=mean_trip,
                relative=mass / mean_trip, realisations=n_draws, day=str(days[0])),
    ]  # fmt: skip
    for r in rows:
        print(f"{r['name']}: {r['value']:.4g} {r['unit']}"
              + (f" (baseline {r['baseline']:.4g}, {r['ratio']:.1f}x)" if r["baseline"] else ""))
    print(f"largest failure difference {worst}")
    write_results(args.out, rows)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
