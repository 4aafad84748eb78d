"""Wall time of the Durham frontier with the leave-one-winter-out check (issue 11's target).

Figure: ``frontier_wall_s_durham_winter_cv``, the wall time of
``api.frontier_instance(INSTANCE, SolveConfig(winter_cv=True), out_dir=tmp)`` (10 alphas, default energy
model and scenario settings; the winter check runs each fold's 10-alpha sweep on the other
winters' days and checks it on the held-out winter's). Target < 60 s on 2 cores. Its options
are scored once on the union of every day a fold reads; a fold's menu takes their scenario
columns (:meth:`~wrbus_opt.optimise.api.Prepared.menu_for`).

Baseline (same run): the folds as separate solves -- for each winter fold,
``api.prepare(INSTANCE, days=fold.train_days)`` (its own in-sample scoring), an out-of-sample
scorer on the fold's test days alone (fresh draws, seed + 1, every option scored once up front
as ``frontier_instance`` does), and the 10-alpha sweep (``run_frontier``, warm-started,
each plan checked on the test days; ``frontier_instance``'s settings: menu formulation,
solver profile ``highs``) -- plus the plain frontier without the check
(``winter_cv=False``, also reported alone as ``frontier_wall_s_durham_no_cv``). Ratio =
baseline / with-check. The baseline scores no option on the test days in sample (a
``prepare(days=fold.test_days)`` would): it is a lower bound of the separate-solve path.

Equality: streams are keyed by day, so each fold's plan and check must be the separate
solve's exactly (every (alpha, winter): status, choice, failure and bound, float equality);
and the with-check run's main plans must equal the plain frontier's. The folds' costs are
compared apart (``cost_mismatches``, largest relative difference): a fold menu's per-scenario
fuel is the separate solve's bit for bit, but ``slice_scores`` returns the column slice in
Fortran order and the expected fuel (``fuel @ weights`` in ``assemble_menu``) of a strided row
can differ from the contiguous one's in the last bit (seen: one fold cost in 50, relative
1e-16; an ``np.ascontiguousarray`` of the slice makes every fold menu bit-identical).

Each of the three legs runs in its own fresh process (``--leg``; same import and compiled-
kernel cache costs, and the peak RSS, ``ru_maxrss``, is that leg's alone), one after another.
The first leg after a fresh checkout also compiles the kernels into numba's cache (the suite
runs ``bench_kernel.py`` first).

Writes ``bench/results_winter_cv.json``. Usage:
``python bench/bench_winter_cv.py [INSTANCE_DIR] [--quick] [--out FILE]`` (``--quick``: two
alphas, 0.1 and 0).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from _common import machine, write_results
from _timing import TimedMap

from wrbus_opt.energy.context import EnergyContext
from wrbus_opt.optimise.config import SolveConfig

REPO = Path(__file__).resolve().parents[1]
OUT = Path(__file__).with_name("results_winter_cv.json")
TARGET_S = 60.0
QUICK_ALPHAS = (0.1, 0.0)
LEGS = ("no_cv", "winter_cv", "folds")


def _plan_row(p: Any) -> dict[str, Any]:
    return {
        "alpha": p.alpha, "status": p.status, "cost_usd_per_day": p.objective_usd_per_day,
        "choice": None if p.choice is None else [int(o) for o in p.choice],
        "out_of_sample_failure": p.out_of_sample_failure,
        "out_of_sample_ci_high": p.out_of_sample_ci_high,
    }  # fmt: skip


def _peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def leg_frontier(instance: Path, alphas: tuple[float, ...], winter_cv: bool) -> dict[str, Any]:
    """``frontier_instance`` with or without the winter check: wall time and every plan."""
    from wrbus_opt.optimise import api

    timed = TimedMap()
    with tempfile.TemporaryDirectory(prefix="wrbus-bench-cv-") as tmp:
        t0 = time.perf_counter()
        config = SolveConfig(alphas=tuple(alphas), winter_cv=winter_cv)
        table, plans, fixed = api.frontier_instance(instance, config, out_dir=Path(tmp),
                                                    progress=False, map_fn=timed)  # fmt: skip
        wall = time.perf_counter() - t0
        n_files = sum(len(f) for _, _, f in os.walk(tmp))
    rows = []
    for p in sorted(plans, key=lambda q: q.alpha):
        row = _plan_row(p)
        if winter_cv:
            row["folds"] = {
                fp.provenance["winter_cv_fold"]: {**_plan_row(fp), "winter": c["winter"]}
                for fp, c in zip(p.fold_plans, p.winter_cv, strict=True)
            }  # fmt: skip
            row["winter_cv_failure_max"] = p.winter_cv_failure_max
        rows.append(row)
    return {"wall_s": wall, "scoring_s": timed.total_s, "scoring_calls": timed.calls,
            "plans": rows, "statuses": list(table["status"]), "files_written": n_files,
            "fixed_policies": len(fixed)}  # fmt: skip


def leg_folds(instance: Path, alphas: tuple[float, ...]) -> dict[str, Any]:
    """Every winter fold as a separate solve: its own preparation, test-day scorer and sweep."""
    from wrbus_opt.energy.physics.legs import day_weather
    from wrbus_opt.instance import load_instance
    from wrbus_opt.optimise import api
    from wrbus_opt.optimise.frontier import run_frontier
    from wrbus_opt.optimise.settings import SolveSettings
    from wrbus_opt.scenarios.spec import ScenarioSpec
    from wrbus_opt.scenarios.winters import DaySelection, design_days, winter_folds
    from wrbus_opt.simulate.oos import OosScorer, oos_bound
    from wrbus_opt.simulate.risk import RiskSpec

    timed = TimedMap()
    t0 = time.perf_counter()
    inst = load_instance(instance)
    params = inst.params
    folds = winter_folds(design_days(inst), DaySelection.parse("coldest"), int(params.n_cold_days))
    measure, k = "fleet-mean", int(params.joint_k)
    out: dict[str, Any] = {"folds": {}, "fold_wall_s": {}}
    for fold in folds:
        t1 = time.perf_counter()
        prep = api.prepare(instance, SolveConfig(winter_cv=False), days=fold.train_days, map_fn=timed, keep_energies=False)  # fmt: skip
        weather = {d: day_weather(inst.model_weather, d) for d in fold.test_days}
        test = OosScorer(prep.layout, EnergyContext(prep.tt, weather, params, prep.model),
                         ScenarioSpec.from_params(params, fold.test_days,
                                                  int(params.oos_draws_per_day), prep.oos_seed),
                         timed)  # fmt: skip
        test.ensure()

        def check(plan, test=test):
            r = oos_bound(test.failed(plan.choice), RiskSpec(measure, plan.alpha, k))
            return plan.with_oos(r.failure, r.ci_high, r.meets_target)

        _, plans, _ = run_frontier(prep.menu, alphas, RiskSpec(measure, 1.0, k),
                                   SolveSettings("menu", False, "highs"), oos=check)  # fmt: skip
        out["fold_wall_s"][fold.winter] = time.perf_counter() - t1
        out["folds"][fold.winter] = {
            "train_days": [d.isoformat() for d in fold.train_days],
            "test_days": [d.isoformat() for d in fold.test_days],
            "plans": [_plan_row(p) for p in sorted(plans, key=lambda q: q.alpha)],
        }  # fmt: skip
    out["wall_s"] = time.perf_counter() - t0
    out["scoring_s"] = timed.total_s
    return out


def run_leg(leg: str, instance: Path, alphas: tuple[float, ...]) -> dict[str, Any]:
    load0 = os.getloadavg()
    if leg == "folds":
        res = leg_folds(instance, alphas)
    else:
        res = leg_frontier(instance, alphas, winter_cv=leg == "winter_cv")
    return {**res, "leg": leg, "peak_rss_mb": _peak_rss_mb(), "loadavg_before": load0,
            "loadavg_after": os.getloadavg()}  # fmt: skip


def spawn(leg: str, instance: Path, alphas: tuple[float, ...], tmp: Path) -> dict[str, Any]:
    """One leg in a fresh process (its JSON back through a file)."""
    out = tmp / f"{leg}.json"
    cmd = [sys.executable, __file__, str(instance), "--leg", leg, "--leg-out", str(out),
           "--alphas", ",".join(repr(a) for a in alphas)]  # fmt: skip
    print(f"-- leg {leg} (load {os.getloadavg()[0]:.2f})", flush=True)
    subprocess.run(cmd, check=True, cwd=REPO)
    res = json.loads(out.read_text(encoding="utf-8"))
    print(f"   {res['wall_s']:.1f} s, peak RSS {res['peak_rss_mb']:.0f} MB", flush=True)
    return res


def compare(cv: dict[str, Any], folds: dict[str, Any], no_cv: dict[str, Any]) -> dict[str, Any]:
    """Each (alpha, winter) of the check against the separate solve; main plans vs no check.

    The check's fields (status, choice, held-out failure and bound) must be equal exactly;
    the fold's cost (HiGHS's objective) is compared apart, with its largest relative
    difference."""
    keys = ("status", "choice", "out_of_sample_failure", "out_of_sample_ci_high")
    mismatches, costs, n, rel = [], [], 0, 0.0
    for i, row in enumerate(cv["plans"]):
        for winter, got in row["folds"].items():
            ref = folds["folds"][winter]["plans"][i]
            n += 1
            bad = [key for key in keys + ("alpha",) if got[key] != ref[key]]
            if bad:
                mismatches.append({"alpha": row["alpha"], "winter": winter, "fields": bad,
                                   "with_cv": {key: got[key] for key in bad if key != "choice"},
                                   "separate": {key: ref[key] for key in bad if key != "choice"}})
            a, b = got["cost_usd_per_day"], ref["cost_usd_per_day"]
            if a != b:
                d = abs(a - b) / max(abs(a), abs(b))
                rel = max(rel, d)
                costs.append({"alpha": row["alpha"], "winter": winter, "with_cv": a,
                              "separate": b, "rel_diff": d})
    main_bad = [
        r["alpha"] for r, s in zip(cv["plans"], no_cv["plans"], strict=True)
        if any(r[key] != s[key] for key in keys + ("cost_usd_per_day",))
    ]  # fmt: skip
    return {"checks_compared": n, "mismatches": mismatches, "cost_mismatches": costs,
            "cost_max_rel_diff": rel, "main_plans_equal_no_cv": not main_bad,
            "main_plans_differing_alphas": main_bad}  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("instance", nargs="?", default=str(REPO / "instances" / "durham"))
    ap.add_argument("--quick", action="store_true", help="two alphas (0.1, 0) instead of 10")
    ap.add_argument("--out", default=None, help=f"results JSON (default {OUT})")
    ap.add_argument("--leg", choices=LEGS, help=argparse.SUPPRESS)
    ap.add_argument("--leg-out", help=argparse.SUPPRESS)
    ap.add_argument("--alphas", help=argparse.SUPPRESS)
    args = ap.parse_args()
    instance = Path(args.instance)
    if args.leg:
        alphas = tuple(float(a) for a in args.alphas.split(","))
        res = run_leg(args.leg, instance, alphas)
        Path(args.leg_out).write_text(json.dumps(res, default=str), encoding="utf-8")
        return
    from wrbus_opt.optimise.api import DEFAULT_ALPHAS

    alphas = QUICK_ALPHAS if args.quick else tuple(DEFAULT_ALPHAS)
    load0 = os.getloadavg()
    with tempfile.TemporaryDirectory(prefix="wrbus-bench-cv-") as tmp:
        legs = {leg: spawn(leg, instance, alphas, Path(tmp)) for leg in LEGS}
    cv, folds, no_cv = legs["winter_cv"], legs["folds"], legs["no_cv"]
    eq = compare(cv, folds, no_cv)
    label = instance.name
    baseline_s = folds["wall_s"] + no_cv["wall_s"]
    common = {"machine": machine(), "date": datetime.now(UTC).isoformat(timespec="seconds"),
              "alphas": list(alphas), "loadavg_start": load0, "loadavg_end": os.getloadavg()}
    load = {leg: {"before": legs[leg]["loadavg_before"], "after": legs[leg]["loadavg_after"]}
            for leg in LEGS}  # fmt: skip
    equal = not eq["mismatches"]
    records = [
        {
            "name": f"frontier_wall_s_{label}_winter_cv", "value": cv["wall_s"], "unit": "s",
            "baseline": baseline_s, "ratio": baseline_s / cv["wall_s"], "target_s": TARGET_S,
            "meets_target": cv["wall_s"] < TARGET_S,
            "scoring_s": cv["scoring_s"], "solve_and_rest_s": cv["wall_s"] - cv["scoring_s"],
            "winters": sorted(folds["folds"]), "statuses": cv["statuses"],
            "files_written": cv["files_written"],
            "baseline_folds_s": folds["wall_s"], "baseline_fold_wall_s": folds["fold_wall_s"],
            "baseline_folds_scoring_s": folds["scoring_s"], "baseline_no_cv_s": no_cv["wall_s"],
            "fold_checks_equal_separate_solves": equal,
            "checks_compared": eq["checks_compared"], "mismatches": eq["mismatches"],
            "fold_costs_equal_separate_solves": not eq["cost_mismatches"],
            "cost_mismatches": eq["cost_mismatches"], "cost_max_rel_diff": eq["cost_max_rel_diff"],
            "main_plans_equal_no_cv": eq["main_plans_equal_no_cv"],
            "loadavg_by_leg": load,
            "baseline_is": "same run: each winter fold as a separate solve (prepare on its "
                           "training days + out-of-sample scorer on its test days + the alpha "
                           "sweep checked there) plus the plain frontier without the check; "
                           "each leg in its own process",
            **common,
        },
        {
            "name": f"frontier_peak_rss_mb_{label}_winter_cv", "value": cv["peak_rss_mb"],
            "unit": "MB", "baseline": None, "ratio": None,
            "no_cv_peak_rss_mb": no_cv["peak_rss_mb"],
            "separate_folds_peak_rss_mb": folds["peak_rss_mb"],
            "note": "ru_maxrss of the with-check leg's own process (imports included)",
            **common,
        },
        {
            "name": f"frontier_wall_s_{label}_no_cv", "value": no_cv["wall_s"], "unit": "s",
            "baseline": None, "ratio": None, "scoring_s": no_cv["scoring_s"],
            "peak_rss_mb": no_cv["peak_rss_mb"], "statuses": no_cv["statuses"],
            "note": "reference: the same frontier with winter_cv=False, same run",
            **common,
        },
        {
            "name": f"winter_cv_fold_check_mismatches_{label}", "value": len(eq["mismatches"]),
            "unit": "checks", "baseline": None, "ratio": None,
            "checks_compared": eq["checks_compared"],
            "compared": "per (alpha, winter): status, choice, out-of-sample failure and bound, "
                        "exact equality, with-check fold vs separate solve",
            "cost_mismatches": len(eq["cost_mismatches"]),
            "cost_max_rel_diff": eq["cost_max_rel_diff"],
            "main_plans_equal_no_cv": eq["main_plans_equal_no_cv"],
            "main_plans_differing_alphas": eq["main_plans_differing_alphas"],
            **common,
        },
    ]  # fmt: skip
    out = Path(args.out) if args.out else OUT
    write_results(out, records)
    print(json.dumps([{k: r[k] for k in ("name", "value", "unit", "baseline", "ratio")}
                      for r in records], indent=2))  # fmt: skip
    print(f"fold checks equal separate solves: {equal} ({eq['checks_compared']} compared); "
          f"fold costs differing: {len(eq['cost_mismatches'])} (max rel "
          f"{eq['cost_max_rel_diff']:.1e}); main plans equal no-CV: "
          f"{eq['main_plans_equal_no_cv']}; wrote {out}")


if __name__ == "__main__":
    main()
