"""``wrbus simulate`` (a policy, a plan, its exact out-of-sample replay or a forecast-error check)
and ``wrbus benchmark`` (the seed's experiments).
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

from wrbus_opt.cli import common
from wrbus_opt.cli.common import (
    add_model_arg,
    energy_model,
    iso_date,
    path_arg,
    plan_energy_model,
)
from wrbus_opt.errors import InputError


def cmd_simulate(args: argparse.Namespace) -> int:
    from wrbus_opt.energy.registry import DEFAULT_MODEL
    from wrbus_opt.instance import load_instance
    from wrbus_opt.simulate.experiments import run_simulate

    if (args.replay_oos or args.forecast_error) and args.plan is None:
        raise InputError("--replay-oos/--forecast-error", None, "needs --plan PLAN.json")
    if args.replay_oos and args.forecast_error:
        raise InputError("--replay-oos", None, "choose one of --replay-oos and --forecast-error")
    plan_check = args.replay_oos or args.forecast_error
    if plan_check and (args.day is not None or args.ffh or args.buffer != 1.0
                       or args.opportunity_charging):  # fmt: skip
        raise InputError("--day/--ffh/--buffer/--opportunity-charging", None,
                         "the plan's own days and levers are simulated; drop these flags")
    if args.plan is not None:  # a bad plan is refused before the energy model is made
        from wrbus_opt.simulate.plan_check import load_plan_context

        load_plan_context(args.dir, args.plan)
    if plan_check:
        return _simulate_plan_check(args)
    inst = load_instance(args.dir)
    res = run_simulate(
        args.dir,
        args.out,
        day=args.day,
        draws=args.draws,
        ffh=args.ffh,
        buffer=args.buffer,
        opportunity_charging=args.opportunity_charging,
        plan=args.plan,
        model=energy_model(inst, args.model or DEFAULT_MODEL, args),
        seed=args.seed,
    )
    fleet = res.fleet
    print(json.dumps(fleet, indent=2, default=str) if isinstance(fleet, dict) else fleet)
    print(f"wrote {args.out}/blocks.csv, days.csv, fleet.json")
    return 0

def _simulate_plan_check(args: argparse.Namespace) -> int:
    from wrbus_opt.simulate.plan_check import replay_out_of_sample, simulate_forecast_error

    if args.replay_oos:
        if args.draws is not None or args.seed is not None:
            raise InputError("--replay-oos", None, "replays the plan's own draws and seed; drop "
                             "--draws/--seed (or use --forecast-error for fresh draws)")  # fmt: skip
        fleet = replay_out_of_sample(args.dir, args.plan, args.out, model=plan_energy_model(args),
                                     cache=args.cache)
    else:
        fleet = simulate_forecast_error(args.dir, args.plan, args.out, draws=args.draws,
                                        seed=args.seed, model=plan_energy_model(args), cache=args.cache)  # fmt: skip
    keys = ("mode", "n_scenarios", "failure_probability", "failure_ci_low", "failure_ci_high",
            "risk_measure", "alpha", "risk_value", "risk_ci_high", "meets_target",
            "plan_out_of_sample_failure", "plan_out_of_sample_ci_high", "plan_meets_target",
            "reproduces_plan", "difference_from_plan", "agrees_with_plan")  # fmt: skip
    print(json.dumps({k: fleet[k] for k in keys if k in fleet}, indent=2, default=str))
    print(f"wrote {args.out}/blocks.csv, days.csv, fleet.json")
    return 0

def cmd_benchmark(args: argparse.Namespace) -> int:
    from wrbus_opt.instance import load_instance
    from wrbus_opt.simulate.experiments import run_benchmark

    inst = load_instance(args.dir)
    tables = run_benchmark(
        inst, energy_model(inst, args.model, args), Path(args.out), draws=args.draws, seed=args.seed
    )
    from wrbus_opt.report.sim_figures import write_figures

    write_figures(tables["policies"], tables["ablation"], tables["envelope"], Path(args.out))
    print(tables["policies"].to_string(index=False))
    print(f"wrote {args.out}/policies.csv, ablation.csv, envelope.csv, figures, summary.md")
    return 0


def register_simulate(sub: argparse._SubParsersAction) -> None:
    """The ``simulate`` and ``benchmark`` subcommands."""
    sim = sub.add_parser("simulate", help="Monte Carlo block feasibility of one policy or plan")
    sim.add_argument("dir", type=path_arg, nargs="?", default=common.DEFAULT_INSTANCE)
    sim.add_argument("--day", type=iso_date, help="service day's weather (default: coldest)")
    sim.add_argument("--draws", type=int, help="draws (default: instance draws_per_day)")
    sim.add_argument("--ffh", type=float, default=0.0, help="fraction of buses with a heater")
    sim.add_argument("--buffer", type=float, default=1.0, help="schedule buffer factor >= 1")
    sim.add_argument("--opportunity-charging", action="store_true")
    sim.add_argument("--plan", help="plan.json from wrbus solve (overrides the policy flags)")
    sim.add_argument("--replay-oos", action="store_true",
                     help="with --plan: replay the plan's own out-of-sample scenarios (its "
                          "out_of_sample_failure, exactly)")  # fmt: skip
    sim.add_argument("--forecast-error", action="store_true",
                     help="with --plan: leg-level draws on the plan's days with forecast error, "
                          "fresh seed (--draws N per day, --seed S)")  # fmt: skip
    sim.add_argument("--seed", type=int,
                     help="seed of the draws (default: the instance's seed; --forecast-error: the "
                          "plan's out-of-sample seed + 1000)")  # fmt: skip
    add_model_arg(sim, default=None)
    sim.add_argument("--out", required=True, type=path_arg)
    sim.set_defaults(func=cmd_simulate)

    bm = sub.add_parser("benchmark", help="the seed's policy benchmark, ablation and envelope")
    bm.add_argument("dir", type=path_arg, nargs="?", default=common.DEFAULT_INSTANCE)
    bm.add_argument("--draws", type=int, help="draws per day (default: the instance's "
                    "draws_per_day)")
    bm.add_argument("--seed", type=int, help="seed of the draws (default: the instance's seed)")
    add_model_arg(bm)
    bm.add_argument("--out", required=True, type=path_arg)
    bm.set_defaults(func=cmd_benchmark)
