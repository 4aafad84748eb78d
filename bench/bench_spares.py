"""The spare-bus solve on Durham (issue 13): spare-aware dominance and the spare-count bound
against the unpruned spare model, in the same run (formulations/spares.md).

One preparation (``--spare-buses`` scoring, winter check off, fleet-mean ``alpha`` 0.1), then
for each price per spare -- the catalogue's and a tenth of it (spares compete) -- two solves
with the same solver profile and time limit:

* baseline: the spare model on every option and usable candidate (the path before
  spare-aware dominance: ``build_spares_model`` without ``rescues`` / ``max_total``), MIP start
  the plan without spares;
* new: :func:`~wrbus_opt.optimise.spare_plan.solve_with_spares` (plan without spares, bound
  ``N_max``, pruned model with ``spare_total``).

Figures per price: wall clock [s], status, objective, HiGHS bound and gap, spares bought,
columns and rows. Where both are proven optimal the objectives must agree (1e-6 relative);
the new solve's objective is never above the baseline's incumbent beyond its own gap.

Writes ``bench/results_spares.json``. Usage: ``python bench/bench_spares.py [INSTANCE_DIR]
[--time-limit S] [--out FILE] [--note TEXT]``.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import time
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from _common import machine, write_results

REPO = Path(__file__).resolve().parents[1]
OUT = Path(__file__).with_name("results_spares.json")
ALPHA = 0.1
PRICE_FACTORS = (1.0, 0.1)


def baseline_leg(menu: Any, spares: Any, spec: Any, prof: Any) -> dict[str, Any]:
    """The unpruned spare model, MIP start the plan without spares."""
    from wrbus_opt.optimise.menu import ModelOptions
    from wrbus_opt.optimise.model.spares import build_spares_model, spare_counts
    from wrbus_opt.optimise.settings import SolveSettings
    from wrbus_opt.optimise.solve import solve_model
    from wrbus_opt.optimise.solve_plan import solve_menu

    t0 = time.perf_counter()
    plain = solve_menu(menu, None, spec, SolveSettings(profile=prof))
    m = build_spares_model(menu, spares, ModelOptions(risk=spec))
    for b, o in m.BO:
        m.x[b, o].set_value(1.0 if plain.choice is not None and plain.choice[b] == o else 0.0)
    for lo in m.L:
        m.spares[lo].set_value(0)
    for i in m.RESCUE:
        m.rescue[i].set_value(0)
    out = solve_model(m, prof, warm_start=plain.choice is not None)
    return {"wall_s": time.perf_counter() - t0, "status": out.status,
            "objective_usd_per_day": out.objective, "bound_usd_per_day": out.bound,
            "mip_gap": out.mip_gap, "highs_s": out.solve_seconds,
            "spares": sum(spare_counts(m).values()) if out.has_solution else None,
            "options": len(menu.option_block), "rescue_columns": len(m.rescue),
            "spare_capacity_rows": len(m.spare_capacity)}  # fmt: skip


def new_leg(menu: Any, spares: Any, spec: Any, prof: Any) -> dict[str, Any]:
    from wrbus_opt.optimise.settings import SolveSettings
    from wrbus_opt.optimise.solve_plan import solve_menu

    t0 = time.perf_counter()
    plan = solve_menu(menu, None, spec, SolveSettings(profile=prof), spares=spares)
    info = plan.provenance.get("spares", {})
    return {"wall_s": time.perf_counter() - t0, "status": plan.status,
            "objective_usd_per_day": plan.objective_usd_per_day,
            "bound_usd_per_day": info.get("bound_usd_per_day"), "mip_gap": plan.mip_gap,
            "spares": sum(r["count"] for r in plan.spare_buses), "spare_buses": plan.spare_buses,
            **{k: v for k, v in info.items() if k != "bound_usd_per_day"}}  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("instance", nargs="?", default=str(REPO / "instances" / "durham"))
    ap.add_argument("--time-limit", type=float, default=600.0, help="HiGHS limit per solve [s]")
    ap.add_argument("--out", default=str(OUT))
    ap.add_argument("--note", default="", help="free text recorded in every entry (load, ...)")
    args = ap.parse_args(argv)
    from wrbus_opt.optimise.config import SolveConfig
    from wrbus_opt.optimise.prepare import prepare
    from wrbus_opt.optimise.solve import load_profile
    from wrbus_opt.simulate.risk import RiskSpec

    load_start = os.getloadavg()
    t0 = time.perf_counter()
    prep = prepare(args.instance, SolveConfig(spare_buses=True, winter_cv=False), keep_energies=False)
    prepare_s = time.perf_counter() - t0
    prof = dataclasses.replace(load_profile("highs"), time_limit_s=float(args.time_limit))
    spec = RiskSpec("fleet-mean", ALPHA)
    common = {"machine": machine(), "date": datetime.now(UTC).isoformat(timespec="seconds"),
              "instance": str(args.instance), "alpha": ALPHA, "time_limit_s": args.time_limit,
              "prepare_s": prepare_s, "note": args.note,
              "loadavg_1_5_15_start": load_start}  # fmt: skip
    rows = []
    for factor in PRICE_FACTORS:
        spares = dataclasses.replace(prep.spares, usd_per_day=prep.spares.usd_per_day * factor)
        new = new_leg(prep.menu, spares, spec, prof)
        base = baseline_leg(prep.menu, spares, spec, prof)
        both = new["status"] == base["status"] == "optimal"
        tol = 1e-6 * max(1.0, abs(base["objective_usd_per_day"]))
        # equal optima when both are proven (None: not comparable); never a dearer plan
        same = (abs(new["objective_usd_per_day"] - base["objective_usd_per_day"]) <= tol
                if both else None)  # fmt: skip
        never_worse = bool(new["objective_usd_per_day"] <= base["objective_usd_per_day"] + tol)
        name = f"spare_solve_s_durham_usd{spares.usd_per_day:.0f}"
        rows.append({"name": name, "value": new["wall_s"], "unit": "s",
                     "baseline": base["wall_s"], "ratio": base["wall_s"] / new["wall_s"],
                     "usd_per_spare_day": spares.usd_per_day, "same_optimum": same,
                     "never_worse": never_worse,
                     "leg": new, "baseline_leg": base, **common,
                     "loadavg_1_5_15_end": os.getloadavg()})  # fmt: skip
        for tag, leg in (("new", new), ("baseline", base)):
            print(f"{name} {tag}: {leg['wall_s']:.1f} s, {leg['status']}, "
                  f"{leg['objective_usd_per_day']:.4f} USD/day, gap {leg['mip_gap']:.4%}, "
                  f"{leg['spares']} spares, {leg.get('rescue_columns')} rescue columns, "
                  f"{leg.get('spare_capacity_rows')} clique rows", flush=True)  # fmt: skip
        if same is False or not never_worse:
            print(f"{name}: optima differ or the new plan is dearer", flush=True)
    print(f"wrote {write_results(args.out, rows)}")
    return 0 if all(r["same_optimum"] is not False and r["never_worse"] for r in rows) else 1


if __name__ == "__main__":
    raise SystemExit(main())
