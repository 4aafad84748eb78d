"""``wrbus solve``, ``wrbus frontier``, ``wrbus validate-solver`` and ``wrbus report``.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from wrbus_opt.cli import common
from wrbus_opt.cli.common import (
    add_solve_args,
    add_solver_arg,
    alpha_list,
    cli_engine,
    energy_model,
    path_arg,
    probability,
    require_default,
    solve_config,
)
from wrbus_opt.cli.data_commands import cmd_instance_known_optima


def checked_model(args: argparse.Namespace, config):
    """The energy model of a solve or frontier, made when missing -- after the cheap checks of
    its inputs (the configuration, the instance, the bus-type catalogue; ``--solver`` is
    checked while parsing), so that bad input is refused before any work."""
    from wrbus_opt.bus_types import select_bus_types
    from wrbus_opt.energy.registry import DEFAULT_MODEL
    from wrbus_opt.instance import load_instance

    inst = load_instance(args.dir)
    if config.bus_type_selection is not None:
        select_bus_types(args.dir, config.bus_type_selection)
    return energy_model(inst, config.model or DEFAULT_MODEL, args)

def cmd_solve(args: argparse.Namespace) -> int:
    from wrbus_opt.optimise.api import prepare, solve_prepared
    from wrbus_opt.optimise.config import CONFIG_TOML
    from wrbus_opt.simulate.scoring import engine_map_fn

    config = solve_config(args)
    model = checked_model(args, config)
    with cli_engine(args, config) as engine:  # open until the out-of-sample scoring is done
        prep = prepare(args.dir, config, model, map_fn=engine_map_fn(engine), cache=args.cache)
        _say_winter_cv(prep)
        plan = solve_prepared(prep)
    from wrbus_opt.optimise.frontier import write_fold_plans

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    plan.to_json(out / "plan.json")
    plan.to_csv(out / "plan.csv")
    config.write(out / CONFIG_TOML)
    write_fold_plans(out, plan)
    doc = plan.to_dict()
    keys = ("status", "objective_usd_per_day", "mip_gap", "in_sample_failure",
            "out_of_sample_failure", "out_of_sample_ci_high", "meets_target",
            "winter_cv_failure_max", "winter_cv_meets_target", "robust",
            "robust_premium_usd_per_day")  # fmt: skip
    print(json.dumps({k: doc.get(k) for k in keys if k in doc}, indent=2, default=str))
    if "design" in plan.provenance:
        d = plan.provenance["design"]
        print(f"design: {d['return_years']:g}-year winter minimum {d['return_level_c']:.1f} degC "
              f"(95 % bootstrap {d['ci_low_c']:.1f} .. {d['ci_high_c']:.1f}; GEV on "
              f"{d['n_winters']} winters)")  # fmt: skip
    kind = "observed" if "design" in plan.provenance else "held-out"
    for c in plan.winter_cv or []:
        verdict = "meets" if c["meets_target"] else "MISSES"
        bound = "no plan" if c["ci_high"] is None else f"bound {c['ci_high']:.4f}"
        print(f"  {kind} winter {c['winter']} ({len(c['days'])} days): {bound} -> {verdict} "
              f"alpha {plan.alpha:g}")  # fmt: skip
    if plan.provenance.get("calibrate_met") is False:
        print(f"wrbus: --calibrate could not meet alpha {plan.alpha:g} on the out-of-sample and "
              f"winter checks (internal alpha {plan.provenance['internal_alpha']:.4g})",
              file=sys.stderr)  # fmt: skip
    from wrbus_opt.optimise.bus_type_menu import bus_type_lines

    for line in bus_type_lines(plan.bus_type_summary, plan.cost_breakdown):
        print(line)
    print(f"wrote {out}/plan.json, plan.csv and {CONFIG_TOML}"
          + (" and winter_cv/" if plan.fold_plans else ""))  # fmt: skip
    return 0

def _say_winter_cv(prep) -> None:
    if prep.folds:
        print(f"leave-one-winter-out check: {len(prep.folds)} winters "
              f"({', '.join(f.winter for f in prep.folds)}); --no-winter-cv turns it off",
              file=sys.stderr)

def cmd_frontier(args: argparse.Namespace) -> int:
    from wrbus_opt.optimise.api import DEFAULT_ALPHAS, frontier_instance
    from wrbus_opt.optimise.config import CONFIG_TOML
    from wrbus_opt.simulate.scoring import engine_map_fn

    config = solve_config(args, DEFAULT_ALPHAS)
    model = checked_model(args, config)
    with cli_engine(args, config) as engine:
        table, _, fixed = frontier_instance(
            args.dir, config, model=model, out_dir=args.out, cache=args.cache,
            map_fn=engine_map_fn(engine),
        )  # fmt: skip
    config.write(Path(args.out) / CONFIG_TOML)
    from wrbus_opt.report.frontier_figure import write_frontier_figure

    write_frontier_figure(Path(args.out))
    print(table.to_string(index=False))
    print(fixed.to_string(index=False))
    print(f"wrote {args.out}/frontier.csv, frontier.png, frontier.json, {CONFIG_TOML} and one "
          "plan per alpha")  # fmt: skip
    return 0

def cmd_validate_solver(args: argparse.Namespace) -> int:
    from wrbus_opt.validation.instances import run_validate_solver

    if args.derive_optima is not None:
        return cmd_instance_known_optima(argparse.Namespace(dir=args.derive_optima,
                                                            model=None, alphas=None))
    require_default(args.cases, common.DEFAULT_CASES, "*/*", "validation cases", "--cases DIR")
    table, summary = run_validate_solver(
        args.cases, args.synthetic, args.site_chargers, args.solver,
        brute=not args.no_brute, scip=not args.no_scip, out=args.out,
    )  # fmt: skip
    print(table.to_string(index=False))
    print(summary + (f"; wrote {args.out}/validate_solver.csv and .json" if args.out else ""))
    return 0 if bool(table["agree"].all()) else 1

def cmd_report(args: argparse.Namespace) -> int:
    from wrbus_opt.report.html_report import write_report

    outcome = write_report(args.out, instance=args.instance,
                           energy_validation=args.energy_validation)  # fmt: skip
    for note in outcome.notes:
        print(f"wrbus: report: {note}", file=sys.stderr)
    print(f"wrote {outcome.path}")
    return 0


def register_optimise(sub: argparse._SubParsersAction) -> None:
    """The ``solve``, ``frontier``, ``validate-solver`` and ``report`` subcommands."""
    so = sub.add_parser("solve", help="least-cost interventions under a failure-risk target")
    so.add_argument("--alpha", type=probability,
                    help="risk target in [0, 1] (required unless --config gives it)")
    so.add_argument("--calibrate", action="store_true", help="tighten until out-of-sample meets")
    add_solve_args(so)
    from wrbus_opt.simulate.risk import JOINT_FORMULATIONS

    so.add_argument("--joint-formulation", choices=JOINT_FORMULATIONS, default="strengthened",
                    help="--risk joint rows: strengthened (default) or bigm (the aggregated "
                         "big-M rows; same optimum, slower; formulations/risk.md)")  # fmt: skip
    so.set_defaults(func=cmd_solve)

    fr = sub.add_parser("frontier", help="sweep alpha into the cost-risk Pareto frontier")
    fr.add_argument("--alphas", type=alpha_list, help="comma-separated, e.g. 0.5,0.4,0.3")
    add_solve_args(fr, default_out=Path("out/frontier"))
    fr.set_defaults(func=cmd_frontier)

    vs = sub.add_parser("validate-solver", help="known optima vs menu, extensive, brute force "
                        "and SCIP on the validation instances")  # fmt: skip
    vs.add_argument("--cases", type=path_arg, default=common.DEFAULT_CASES,
                    help="folder of validation instances (*/instance.toml) or tiny-*/case.json "
                         "(default: the repository's instances/validation)")  # fmt: skip
    vs.add_argument("--site-chargers", action="store_true",
                    help="the synthetic tiny-* cases with terminal siting")
    vs.add_argument("--synthetic", action="store_true", help="the synthetic tiny-* cases only")
    vs.add_argument("--no-brute", action="store_true",
                    help="compare with known_optima.csv without re-deriving it")
    vs.add_argument("--no-scip", action="store_true", help="skip the SCIP cross-check")
    vs.add_argument("--out", type=path_arg, help="write validate_solver.csv and .json here")
    vs.add_argument("--derive-optima", type=path_arg, metavar="DIR",
                    help="(re)write DIR/known_optima.csv by brute force and exit")
    add_solver_arg(vs)
    vs.set_defaults(func=cmd_validate_solver)

    rep = sub.add_parser("report", help="the analyst's report OUT/report.html of a solve or "
                         "frontier OUT (one self-contained file)")  # fmt: skip
    rep.add_argument("out", type=path_arg, help="--out folder of wrbus solve or wrbus frontier")
    rep.add_argument("--instance", type=path_arg,
                     help="instance folder (default: the plans' provenance.instance; used only "
                          "if its hash matches)")  # fmt: skip
    rep.add_argument("--energy-validation", type=path_arg, metavar="DIR",
                     help="a wrbus energy validate --out folder (default: looked for in the "
                          "instance's energy_validation/, the instance and OUT)")  # fmt: skip
    rep.set_defaults(func=cmd_report)
