"""Menu vs extensive formulation: same instance, same optimum, wall-clock ratio.

Synthetic cases (:func:`wrbus_opt.validation.ladder.random_case`) of sizes where the
extensive formulation (SoC recursion as MILP rows) still solves in under a minute. Both
formulations go through :func:`wrbus_opt.optimise.solve_plan.solve_menu` (build + HiGHS solve +
read back, 1 thread, gap 1e-6) on the same kernel-scored menu; their optima must agree to
1e-6 relative. ``value`` = extensive seconds / menu seconds (target >= 100x), ``baseline`` =
the menu seconds.

Usage: ``python bench/bench_menu_vs_extensive.py [--quick]``
"""

from __future__ import annotations

import argparse
import json
import time
from datetime import UTC, datetime
from pathlib import Path

from _common import machine, write_results

OUT = Path(__file__).with_name("results_menu_vs_extensive.json")
CASES = (  # (seed, blocks, trips, scenarios)
    (11, 4, 4, 20),
    (12, 6, 5, 30),
    (13, 8, 5, 40),
    (14, 12, 6, 60),
)
QUICK_CASES = CASES[:1]
TARGET = 100.0


def measure_case(seed: int, n_blocks: int, n_trips: int, n_scen: int, alpha: float) -> dict:
    from wrbus_opt.optimise.settings import SolveSettings
    from wrbus_opt.optimise.solve import SolverProfile
    from wrbus_opt.optimise.solve_plan import solve_menu
    from wrbus_opt.simulate.options import OptionSpace
    from wrbus_opt.simulate.risk import RiskSpec
    from wrbus_opt.validation.ladder import case_menu, random_case

    case = random_case(seed, n_blocks=n_blocks, n_trips=n_trips, n_terminals=2,
                       n_scenarios=n_scen)  # fmt: skip
    menu, en = case_menu(case, OptionSpace(buffer_levels=(1.0, 1.1, 1.2)))
    spec = RiskSpec("fleet-mean", alpha, 0)
    prof = SolverProfile(time_limit_s=120.0)
    rec: dict = {"seed": seed, "n_blocks": n_blocks, "n_trips": n_trips, "n_scenarios": n_scen,
                 "n_options": int(len(menu.option_block)), "alpha": alpha}  # fmt: skip
    for form in ("menu", "extensive"):
        t0 = time.perf_counter()
        plan = solve_menu(menu, en, spec, SolveSettings(formulation=form, site_chargers=False, profile=prof))
        rec[f"{form}_s"] = time.perf_counter() - t0
        rec[f"{form}_status"] = plan.status
        rec[f"{form}_usd_per_day"] = plan.objective_usd_per_day
    a, b = rec["menu_usd_per_day"], rec["extensive_usd_per_day"]
    rec["same_optimum"] = bool(
        rec["menu_status"] == rec["extensive_status"] == "optimal"
        and abs(a - b) <= 1e-6 * max(1.0, abs(a))
    )
    return rec


def main(argv: list[str] | None = None) -> list[dict]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--alpha", type=float, default=0.1)
    ap.add_argument("--out", default=str(OUT))
    args = ap.parse_args(argv)
    machine_info = machine()
    out = []
    for seed, nb, nt, ns in QUICK_CASES if args.quick else CASES:
        r = measure_case(seed, nb, nt, ns, args.alpha)
        print(json.dumps(r), flush=True)
        ratio = r["extensive_s"] / r["menu_s"]
        out.append({
            "name": f"menu_vs_extensive_{nb}b_{nt}t_{ns}s", "value": ratio, "unit": "x",
            "baseline": r["menu_s"], "ratio": ratio, "target": TARGET,
            "meets_target": bool(ratio >= TARGET and r["same_optimum"]),
            "baseline_is": "menu formulation seconds (build + solve + read back); "
            "value = extensive seconds / menu seconds",
            **r, "machine": machine_info, "date": datetime.now(UTC).isoformat(timespec="seconds"),
        })  # fmt: skip
    text = json.dumps(out, indent=2)
    write_results(args.out, out)
    print(text)
    return out


if __name__ == "__main__":
    main()
