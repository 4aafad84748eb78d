"""Wall time of the hard risk measures' solves on Durham against the fleet-mean solve
(issue 14's targets: joint and sited solves within 2x the fleet-mean one).

Figures (each the wall clock of one ``wrbus solve instances/durham --alpha 0.1
--no-winter-cv`` in a fresh process, whole command: load, scoring, model, HiGHS, out-of-sample
check, files): ``fleet_mean_solve_s_durham``; ``joint_k5_solve_s_durham`` (``--risk joint --k
5``, the strengthened rows, formulations/risk.md) against ``joint_k5_solve_s_durham_baseline``
(the same with ``--joint-formulation bigm``, the aggregated big-M rows) -- same optimum
required (objective within 1e-6 relative, both proven optimal); ``site_chargers_solve_s_durham``
(``--site-chargers``). The winter cross-validation is off (``--no-winter-cv``) so that each
figure is one solve. Targets: joint and sited within ``TARGET_RATIO`` x fleet-mean.

Sited baseline (same run, in process): the charger-clique rows of the sited menu built by the
old path (the explicit interval graph and ``networkx.find_cliques``, kept here as the
reference) against ``chargers.terminal_cliques`` (event sweep): ``site_cliques_s_durham`` and
``site_cliques_s_durham_baseline``; the cliques must be equal.

Sited phases (same run, in process, on the sited Durham menu): wall clock of preparation
(scoring), dominance, cliques, model build and HiGHS with the sited options
(``chargers.SITED_HIGHS_OPTIONS``: RINS/RENS off) against HiGHS with the profile alone --
``site_highs_s_durham`` and ``site_highs_s_durham_baseline``, HiGHS CPU seconds beside them
(less sensitive to a loaded machine); same proven optimum required.

Writes ``bench/results_hard_risk.json``. Usage:
``python bench/bench_hard_risk.py [INSTANCE_DIR] [--out FILE] [--note TEXT]``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
from _common import machine, write_results

REPO = Path(__file__).resolve().parents[1]
OUT = Path(__file__).with_name("results_hard_risk.json")
TARGET_RATIO = 2.0
ALPHA = "0.1"
LEGS = {
    "fleet_mean": [],
    "joint_k5": ["--risk", "joint", "--k", "5"],
    "joint_k5_baseline": ["--risk", "joint", "--k", "5", "--joint-formulation", "bigm"],
    "site_chargers": ["--site-chargers"],
}


def run_leg(instance: Path, extra: list[str], out: Path) -> dict[str, Any]:
    """One ``wrbus solve`` in a fresh process: wall clock and the plan's figures."""
    env = dict(
        os.environ, PYTHONPATH=os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")])
    )
    cmd = [sys.executable, "-m", "wrbus_opt.cli", "solve", str(instance), "--alpha", ALPHA,
           "--no-winter-cv", "--out", str(out), *extra]  # fmt: skip
    t0 = time.perf_counter()
    res = subprocess.run(cmd, cwd=REPO, env=env, capture_output=True, text=True, check=False)
    wall = time.perf_counter() - t0
    if res.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed:\n{res.stderr[-2000:]}")
    plan = json.loads((out / "plan.json").read_text(encoding="utf-8"))
    return {"wall_s": wall, "status": plan["status"], "mip_gap": plan["mip_gap"],
            "objective_usd_per_day": plan["objective_usd_per_day"],
            "highs_solve_s": plan["solve_seconds"], "command": " ".join(cmd[2:])}  # fmt: skip


def networkx_terminal_cliques(menu: Any) -> dict[int, list[tuple[int, ...]]]:
    """The old clique path (reference and baseline): explicit interval graph per terminal,
    ``networkx.find_cliques``, option sets, sets inside another dropped."""
    import networkx as nx

    out: dict[int, list[tuple[int, ...]]] = {}
    term = np.asarray(menu.interval_terminal)
    for t in range(len(menu.terminal_ids)):
        idx = np.nonzero(term == t)[0]
        if idx.size == 0:
            continue
        a, z = np.asarray(menu.interval_start_s)[idx], np.asarray(menu.interval_end_s)[idx]
        keep = np.nonzero(z > a)[0]
        g = nx.Graph()
        g.add_nodes_from(int(i) for i in keep)
        order = keep[np.argsort(a[keep], kind="stable")]
        active: list[int] = []
        for i in order:
            active = [j for j in active if z[j] > a[i]]
            g.add_edges_from((int(i), int(j)) for j in active)
            active.append(int(i))
        opts = {tuple(sorted({int(menu.interval_option[idx[i]]) for i in c}))
                for c in nx.find_cliques(g)}  # fmt: skip
        kept: list[tuple[int, ...]] = []
        for c in sorted(opts, key=len, reverse=True):
            if not any(set(c) <= set(k) for k in kept):
                kept.append(c)
        out[t] = sorted(kept)
    return out


def cliques_leg(instance: Path) -> dict[str, Any]:
    from wrbus_opt.optimise.config import SolveConfig
    from wrbus_opt.optimise.model.chargers import terminal_cliques
    from wrbus_opt.optimise.prepare import prepare

    menu = prepare(instance, SolveConfig(site_chargers=True, winter_cv=False), keep_energies=False).menu
    t0 = time.perf_counter()
    new = terminal_cliques(menu.interval_option, menu.interval_terminal, menu.interval_start_s,
                           menu.interval_end_s, len(menu.terminal_ids))  # fmt: skip
    t_new = time.perf_counter() - t0
    t0 = time.perf_counter()
    old = networkx_terminal_cliques(menu)
    t_old = time.perf_counter() - t0
    return {"new_s": t_new, "old_s": t_old, "equal": new == old,
            "n_rows": sum(len(v) for v in new.values()), "n_options": len(menu.option_block)}  # fmt: skip


def sited_phases(instance: Path) -> dict[str, Any]:
    """Phase walls of one sited solve in process; HiGHS with and without the sited options."""
    import dataclasses as dc

    from wrbus_opt.optimise.config import SolveConfig
    from wrbus_opt.optimise.dominance import dominators, prune_menu
    from wrbus_opt.optimise.menu import ModelOptions
    from wrbus_opt.optimise.model.chargers import SITED_HIGHS_OPTIONS, terminal_cliques
    from wrbus_opt.optimise.model.menu_model import build_model
    from wrbus_opt.optimise.prepare import prepare
    from wrbus_opt.optimise.solve import load_profile, solve_model
    from wrbus_opt.simulate.risk import RiskSpec

    out: dict[str, Any] = {}
    t0 = time.perf_counter()
    menu = prepare(instance, SolveConfig(site_chargers=True, winter_cv=False), keep_energies=False).menu
    out["prepare_s"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    pruned = prune_menu(menu, np.nonzero(dominators(menu, True) < 0)[0])
    out["dominance_s"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    terminal_cliques(pruned.interval_option, pruned.interval_terminal, pruned.interval_start_s,
                     pruned.interval_end_s, len(pruned.terminal_ids))  # fmt: skip
    out["cliques_s"] = time.perf_counter() - t0
    opts = ModelOptions(RiskSpec("fleet-mean", float(ALPHA)), site_chargers=True)
    prof = load_profile("highs")
    for name, extra in (("highs", SITED_HIGHS_OPTIONS), ("highs_baseline", {})):
        t0 = time.perf_counter()
        m = build_model(pruned, opts)
        out["build_s"] = time.perf_counter() - t0
        c0 = time.process_time()
        res = solve_model(m, prof, highs_options=extra)
        out[f"{name}_cpu_s"] = time.process_time() - c0
        out[name] = dc.asdict(res)
    out["n_options"], out["n_options_kept"] = len(menu.option_block), len(pruned.option_block)
    a, b = out["highs"], out["highs_baseline"]
    out["same_optimum"] = (a["status"] == b["status"] == "optimal" and abs(
        a["objective"] - b["objective"]) <= 1e-6 * max(1.0, abs(b["objective"])))  # fmt: skip
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("instance", nargs="?", default=str(REPO / "instances" / "durham"))
    ap.add_argument("--out", default=str(OUT))
    ap.add_argument("--note", default="", help="free text recorded in every entry (load, ...)")
    args = ap.parse_args(argv)
    instance = Path(args.instance)
    load_start = os.getloadavg()
    legs: dict[str, dict[str, Any]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name, extra in LEGS.items():
            legs[name] = run_leg(instance, extra, Path(tmp) / name)
            print(f"{name}: {legs[name]['wall_s']:.1f} s wall, HiGHS "
                  f"{legs[name]['highs_solve_s']:.1f} s, {legs[name]['status']}, "
                  f"{legs[name]['objective_usd_per_day']:.6f} USD/day", flush=True)  # fmt: skip
    cl = cliques_leg(instance)
    ph = sited_phases(instance)
    print(f"sited phases: prepare {ph['prepare_s']:.1f} s, dominance {ph['dominance_s']:.2f} s, "
          f"cliques {ph['cliques_s']:.2f} s, build {ph['build_s']:.2f} s, HiGHS "
          f"{ph['highs']['solve_seconds']:.1f} s (cpu {ph['highs_cpu_s']:.1f}) vs profile alone "
          f"{ph['highs_baseline']['solve_seconds']:.1f} s (cpu {ph['highs_baseline_cpu_s']:.1f}), "
          f"same optimum={ph['same_optimum']}", flush=True)  # fmt: skip
    print(f"cliques: sweep {cl['new_s']:.2f} s, networkx {cl['old_s']:.2f} s, "
          f"equal={cl['equal']}", flush=True)  # fmt: skip
    fm = legs["fleet_mean"]["wall_s"]
    jn, jo = legs["joint_k5"], legs["joint_k5_baseline"]
    same = (jn["status"] == jo["status"] == "optimal" and abs(
        jn["objective_usd_per_day"] - jo["objective_usd_per_day"]
    ) <= 1e-6 * max(1.0, abs(jo["objective_usd_per_day"])))  # fmt: skip
    common = {"machine": machine(), "date": datetime.now(UTC).isoformat(timespec="seconds"),
              "instance": str(instance), "alpha": float(ALPHA), "winter_cv": "off (--no-winter-cv)",
              "note": args.note, "loadavg_1_5_15_start": load_start,
              "loadavg_1_5_15_end": os.getloadavg()}  # fmt: skip
    rows = [
        {"name": "fleet_mean_solve_s_durham", "value": fm, "unit": "s", "baseline": None,
         "ratio": None, **common, "leg": legs["fleet_mean"]},
        {"name": "joint_k5_solve_s_durham", "value": jn["wall_s"], "unit": "s",
         "baseline": jo["wall_s"], "ratio": jo["wall_s"] / jn["wall_s"], **common,
         "leg": jn, "baseline_leg": jo, "same_optimum": same,
         "ratio_to_fleet_mean": jn["wall_s"] / fm, "target_ratio_to_fleet_mean": TARGET_RATIO,
         "meets_target": jn["wall_s"] <= TARGET_RATIO * fm},
        {"name": "joint_k5_solve_s_durham_baseline", "value": jo["wall_s"], "unit": "s",
         "baseline": None, "ratio": None, **common, "leg": jo},
        {"name": "site_chargers_solve_s_durham", "value": legs["site_chargers"]["wall_s"],
         "unit": "s", "baseline": None, "ratio": None, **common, "leg": legs["site_chargers"],
         "ratio_to_fleet_mean": legs["site_chargers"]["wall_s"] / fm,
         "target_ratio_to_fleet_mean": TARGET_RATIO,
         "meets_target": legs["site_chargers"]["wall_s"] <= TARGET_RATIO * fm},
        {"name": "site_cliques_s_durham", "value": cl["new_s"], "unit": "s",
         "baseline": cl["old_s"], "ratio": cl["old_s"] / max(cl["new_s"], 1e-9), **common,
         "cliques_equal": cl["equal"], "n_rows": cl["n_rows"], "n_options": cl["n_options"]},
        {"name": "site_cliques_s_durham_baseline", "value": cl["old_s"], "unit": "s",
         "baseline": None, "ratio": None, **common},
        {"name": "site_highs_s_durham", "value": ph["highs"]["solve_seconds"], "unit": "s",
         "baseline": ph["highs_baseline"]["solve_seconds"],
         "ratio": ph["highs_baseline"]["solve_seconds"] / ph["highs"]["solve_seconds"],
         **common, "cpu_s": ph["highs_cpu_s"], "baseline_cpu_s": ph["highs_baseline_cpu_s"],
         "same_optimum": ph["same_optimum"], "phases": ph},
        {"name": "site_highs_s_durham_baseline", "value": ph["highs_baseline"]["solve_seconds"],
         "unit": "s", "baseline": None, "ratio": None, **common,
         "cpu_s": ph["highs_baseline_cpu_s"]},
    ]  # fmt: skip
    write_results(args.out, rows)
    print(f"wrote {args.out}")
    return 0 if same and cl["equal"] and ph["same_optimum"] else 1


if __name__ == "__main__":
    sys.exit(main())
