"""Pyomo build + HiGHS hand-off time of the menu formulation vs model size.

Synthetic menus of growing size (:func:`wrbus_opt.validation.ladder.random_case` scored by
:func:`~wrbus_opt.validation.ladder.case_menu`: blocks x scenarios grow, 4 buffer levels x
heater on/off x opportunity charging on/off per block). For each size:

- ``build_s``: :func:`wrbus_opt.optimise.model.menu_model.build_model` (joint risk measure, the largest
  model: one row per scenario);
- ``handoff_s``: Pyomo's APPSI HiGHS interface loading the model into HiGHS
  (``Highs().set_instance``), without solving;
- ``solve_s``: the HiGHS solve of the same model through the project's ``solve_model``.

One record per size: ``value`` = build + hand-off seconds, ``baseline`` = HiGHS solve seconds
(ratio < 1: Pyomo's overhead is smaller than the solve); and ``pyomo_build_us_per_nonzero``:
build + hand-off per matrix nonzero at the largest size against the smallest (ratio ~1 =
linear scaling).

Usage: ``python bench/bench_build.py [--quick]``
"""

from __future__ import annotations

import argparse
import json
import time
from datetime import UTC, datetime
from pathlib import Path

from _common import machine, write_results

OUT = Path(__file__).with_name("results_build.json")
SIZES = ((10, 50), (20, 100), (40, 200), (80, 400), (160, 800))
QUICK_SIZES = ((10, 50), (20, 100), (40, 200))


def _nonzeros(m) -> int:
    from pyomo.core.expr.visitor import identify_variables
    from pyomo.environ import Constraint

    return sum(
        sum(1 for _ in identify_variables(c.body, include_fixed=False))
        for c in m.component_data_objects(Constraint, active=True)
    )


def measure_size(n_blocks: int, n_scenarios: int, seed: int = 0) -> dict:
    from pyomo.contrib.appsi.solvers import Highs

    from wrbus_opt.optimise.menu import ModelOptions
    from wrbus_opt.optimise.model.menu_model import build_model
    from wrbus_opt.optimise.solve import SolverProfile, solve_model
    from wrbus_opt.simulate.options import OptionSpace
    from wrbus_opt.simulate.risk import RiskSpec
    from wrbus_opt.validation.ladder import case_menu, random_case

    case = random_case(seed, n_blocks=n_blocks, n_trips=4, n_terminals=3,
                       n_scenarios=n_scenarios)  # fmt: skip
    space = OptionSpace(buffer_levels=(1.0, 1.05, 1.1, 1.2))
    t0 = time.perf_counter()
    menu, _ = case_menu(case, space)
    score_s = time.perf_counter() - t0
    opts = ModelOptions(risk=RiskSpec("joint", 0.1, max(1, n_blocks // 10)))
    t0 = time.perf_counter()
    m = build_model(menu, opts)
    build_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    Highs().set_instance(m)
    handoff_s = time.perf_counter() - t0
    prof = SolverProfile(time_limit_s=120.0, mip_rel_gap=1e-4)
    m2 = build_model(menu, opts)
    out = solve_model(m2, prof)
    return {
        "n_blocks": n_blocks,
        "n_scenarios": n_scenarios,
        "n_options": int(len(menu.option_block)),
        "n_vars": int(m.nvariables()),
        "n_cons": int(m.nconstraints()),
        "nnz": _nonzeros(m),
        "score_s": score_s,
        "build_s": build_s,
        "handoff_s": handoff_s,
        "solve_s": out.solve_seconds,
        "solve_status": out.status,
    }


def main(argv: list[str] | None = None) -> list[dict]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--out", default=str(OUT))
    args = ap.parse_args(argv)
    machine_info = machine()
    rows = []
    for nb, ns in QUICK_SIZES if args.quick else SIZES:
        r = measure_size(nb, ns)
        rows.append(r)
        print(json.dumps(r), flush=True)
    date = datetime.now(UTC).isoformat(timespec="seconds")
    out = []
    for r in rows:
        total = r["build_s"] + r["handoff_s"]
        out.append({
            "name": f"pyomo_build_handoff_s_{r['n_blocks']}b_{r['n_scenarios']}s",
            "value": total, "unit": "s", "baseline": r["solve_s"],
            "ratio": total / r["solve_s"] if r["solve_s"] > 0 else None,
            "baseline_is": "HiGHS solve of the same model (gap 1e-4, 1 thread)",
            **r, "machine": machine_info, "date": date,
        })  # fmt: skip
    lo, hi = rows[0], rows[-1]
    per_lo = (lo["build_s"] + lo["handoff_s"]) / lo["nnz"] * 1e6
    per_hi = (hi["build_s"] + hi["handoff_s"]) / hi["nnz"] * 1e6
    out.append({
        "name": "pyomo_build_us_per_nonzero", "value": per_hi, "unit": "us/nonzero",
        "baseline": per_lo, "ratio": per_hi / per_lo,
        "baseline_is": f"the same at the smallest size ({lo['nnz']} nonzeros); "
        f"value at {hi['nnz']} nonzeros; ratio ~1 = linear scaling",
        "machine": machine_info, "date": date,
    })  # fmt: skip
    text = json.dumps(out, indent=2)
    write_results(args.out, out)
    print(text)
    return out


if __name__ == "__main__":
    main()
