"""The ``wrbus`` command: one entry point, one subcommand per job.

Every subcommand is a thin layer over a library function; ``main(argv)`` is testable and returns
the exit status. Bad input (:class:`~wrbus_opt.errors.InputError`) prints one line to stderr and
returns 2, without a traceback.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable, Sequence
from datetime import date
from pathlib import Path

from wrbus_opt import __version__
from wrbus_opt.errors import InputError


def _checkout_default(relative: str, marker: str) -> Path:
    """``relative`` in the working directory if ``marker`` exists there, else in the checkout this
    package runs from (an editable install), else the relative path itself: an installed package
    has no checkout, and :func:`_require_default` then names what is missing."""
    here = Path(relative)
    if any(here.glob(marker)):
        return here
    repo = Path(__file__).resolve().parents[1] / relative
    return repo if any(repo.glob(marker)) else here


def _default_instance() -> Path:
    """``instances/durham`` of the working directory, else of the checkout."""
    return _checkout_default("instances/durham", "instance.toml")


DEFAULT_INSTANCE = _default_instance()
DEFAULT_CASES = _checkout_default("instances/validation", "tiny-*/case.json")


def _require_default(value: Path, default: Path, marker: str, what: str, flag: str) -> None:
    """A one-line error when a default folder of the repository (not shipped in the package)
    is used but absent."""
    if value is default and not any(default.glob(marker)):
        raise InputError(default, None, f"{what} not found: the default is the repository's "
                         f"{default.as_posix()}; run from the checkout or pass {flag}")  # fmt: skip


class _Parser(argparse.ArgumentParser):
    """argparse that reports errors as InputError (exit 2, one line)."""

    def error(self, message: str) -> None:  # type: ignore[override]
        raise InputError(self.prog, None, message)


def _date(value: str) -> date:
    try:
        return date.fromisoformat(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected YYYY-MM-DD, got {value!r}") from None


def _dir(value: str) -> Path:
    return Path(value)


# --- instance --------------------------------------------------------------------------------


def cmd_instance_build(args: argparse.Namespace) -> int:
    from wrbus_opt.build import build_instance

    report = build_instance(
        gtfs=args.gtfs,
        weather_files=args.weather,
        service_date=args.service_date,
        out=args.out,
        n_blocks=args.blocks,
        seed=args.seed,
        name=args.name,
        attribution=args.attribution or (),
        epw_template=args.epw_template,
        infer_blocks=args.infer_blocks,
    )
    print("\n".join(report.summary_lines()))
    return 0


def cmd_instance_check(args: argparse.Namespace) -> int:
    from wrbus_opt.check import format_summary, instance_summary
    from wrbus_opt.instance import load_instance

    summary = instance_summary(load_instance(args.dir))
    print(json.dumps(summary, indent=2) if args.json else format_summary(summary))
    return 0


def cmd_instance_replicate(args: argparse.Namespace) -> int:
    from wrbus_opt.data.replicate import replicate_instance

    out = replicate_instance(args.dir, args.blocks, args.seed, args.out)
    print(f"wrote scale-benchmark instance {out}")
    return 0


# --- weather and gtfs ---------------------------------------------------------------------


def cmd_weather_coldwaves(args: argparse.Namespace) -> int:
    from wrbus_opt.data.coldwaves import daily_minima, detect_cold_waves
    from wrbus_opt.instance import load_instance

    inst = load_instance(args.dir)
    result = detect_cold_waves(daily_minima(inst.weather), percentile=args.percentile)
    rows = [
        {
            "start": w.start.isoformat(),
            "end": w.end.isoformat(),
            "days": w.days,
            "min_c": round(w.min_c, 2),
            "coldest_date": w.coldest_date.isoformat(),
        }
        for w in result.windows
    ]
    if args.json:
        doc = {
            "threshold_c": round(result.threshold_c, 3),
            "windows": rows,
            "coldest_day": result.coldest_day.isoformat(),
            "coldest_day_min_c": round(result.coldest_day_min_c, 2),
        }
        print(json.dumps(doc, indent=2))
        return 0
    print(f"threshold (p{args.percentile:g} of daily minima): {result.threshold_c:.2f} degC")
    print(f"{'start':<12}{'end':<12}{'days':>5}{'min_c':>8}  coldest")
    for r in rows:
        print(
            f"{r['start']:<12}{r['end']:<12}{r['days']:>5}{r['min_c']:>8.2f}  {r['coldest_date']}"
        )
    print(
        f"{len(rows)} windows; coldest day {result.coldest_day} at {result.coldest_day_min_c:.2f} degC"
    )
    return 0


def cmd_weather_fetch(args: argparse.Namespace) -> int:
    from wrbus_opt.data.fetch import fetch_nasa_power

    out = args.out or (
        f"nasa_power_{args.lat:g}_{args.lon:g}_{args.start:%Y%m%d}_{args.end:%Y%m%d}.{args.format}"
    )
    path = fetch_nasa_power(args.lat, args.lon, args.start, args.end, Path(out), fmt=args.format)
    print(f"wrote {path}")
    return 0


def cmd_gtfs_fetch(args: argparse.Namespace) -> int:
    from urllib.parse import urlparse

    from wrbus_opt.data.fetch import fetch_gtfs

    out = args.out or (Path(urlparse(args.url).path).name or "gtfs.zip")
    path = fetch_gtfs(args.url, Path(out))
    print(f"wrote {path}")
    return 0


# --- energy ----------------------------------------------------------------------------------


def cmd_energyplus_run(args: argparse.Namespace) -> int:
    from wrbus_opt.energy.ensure import epw_source, run_reference
    from wrbus_opt.instance import load_instance

    inst = load_instance(args.dir)
    outdir = Path(args.dir) / "energyplus"
    result = run_reference(inst, outdir, year=args.year)
    hourly = result.hourly
    print(
        f"EnergyPlus {result.energyplus_version}: {len(hourly)} h in {result.elapsed_s:.1f} s, "
        f"annual heating {hourly['heating_kwh'].sum():,.0f} kWh -> {outdir} "
        f"(weather: {epw_source(outdir)})"
    )
    return 0


SCIML_OUT_DIR = "sciml_model"
"""Sub-folder of ``wrbus energy validate --out`` receiving the trained Sci-ML ensemble."""


def cmd_energy_validate(args: argparse.Namespace) -> int:
    """Validate every energy model; the ensemble goes to OUT, into the instance only with
    ``--install``."""
    from wrbus_opt.energy.ensure import energy_dirs, replace_tree, train_sciml
    from wrbus_opt.instance import load_instance

    inst = load_instance(args.dir)
    dirs = energy_dirs(inst)
    out = Path(args.out)
    result = train_sciml(inst, dirs.reference, out, max_epochs=args.max_epochs,
                         model_dir=SCIML_OUT_DIR)  # fmt: skip
    cols = ["model", "split", "rmse_kwh", "mae_kwh", "mape_pct", "n", "rmse_ci_low",
            "rmse_ci_high"]  # fmt: skip
    print(result.table[cols].round(3).to_string(index=False))
    cache = dirs.sciml
    if args.install:
        replace_tree(out / SCIML_OUT_DIR, cache)
        where = f"installed as the instance's cached ensemble {cache}"
    else:
        where = f"{cache} left unchanged (--install replaces it)"
    print(f"wrote {out}/energy_validation.csv, .json and the cold-tail figure; "
          f"Sci-ML ensemble in {out / SCIML_OUT_DIR}, {where}")  # fmt: skip
    return 0


# --- simulation ----------------------------------------------------------------------------


def _model(inst, name: str, args: argparse.Namespace):
    """The energy model ``name``, its EnergyPlus reference and Sci-ML ensemble made (and cached)
    first when missing."""
    from wrbus_opt.energy.ensure import ensure_model

    return ensure_model(inst, name, args.cache, max_epochs=args.max_epochs)


def _plan_model(args: argparse.Namespace):
    """The energy model a plan was checked with (``--model`` when given), made when missing."""
    from wrbus_opt.instance import load_instance
    from wrbus_opt.plan_schema import read_plan

    plan = read_plan(args.plan)
    rec = plan.out_of_sample or plan.in_sample
    name = args.model or (rec.energy_model if rec is not None else None)
    return args.model if name is None else _model(load_instance(args.dir), name, args)


def cmd_simulate(args: argparse.Namespace) -> int:
    from wrbus_opt.energy.registry import DEFAULT_MODEL
    from wrbus_opt.instance import load_instance
    from wrbus_opt.simulate.experiments import run_simulate

    if (args.replay_oos or args.forecast_error) and args.plan is None:
        raise InputError("--replay-oos/--forecast-error", None, "needs --plan PLAN.json")
    if args.replay_oos and args.forecast_error:
        raise InputError("--replay-oos", None, "choose one of --replay-oos and --forecast-error")
    if args.replay_oos or args.forecast_error:
        if args.day is not None or args.ffh or args.buffer != 1.0 or args.opportunity_charging:
            raise InputError("--day/--ffh/--buffer/--opportunity-charging", None,
                             "the plan's own days and levers are simulated; drop these flags")  # fmt: skip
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
        model=_model(inst, args.model or DEFAULT_MODEL, args),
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
        fleet = replay_out_of_sample(args.dir, args.plan, args.out, model=_plan_model(args),
                                     cache=args.cache)
    else:
        fleet = simulate_forecast_error(args.dir, args.plan, args.out, draws=args.draws,
                                        seed=args.seed, model=_plan_model(args), cache=args.cache)  # fmt: skip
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
        inst, _model(inst, args.model, args), Path(args.out), draws=args.draws, seed=args.seed
    )
    print(tables["policies"].to_string(index=False))
    print(f"wrote {args.out}/policies.csv, ablation.csv, envelope.csv, figures, summary.md")
    return 0


def _add_model_arg(p: argparse.ArgumentParser, default: str | None = "") -> None:
    from wrbus_opt.energy.registry import DEFAULT_MODEL, MODEL_NAMES

    if default == "":
        default = DEFAULT_MODEL
    note = f"default {DEFAULT_MODEL}" if default else f"default {DEFAULT_MODEL}, or the plan's"
    p.add_argument("--model", choices=MODEL_NAMES, default=default, help=f"energy model ({note})")
    p.add_argument("--cache", type=_dir, metavar="DIR",
                   help="where the EnergyPlus reference and Sci-ML ensemble are cached, made on "
                        "first use (default: in the instance, energyplus/ and energy_model/; "
                        "with DIR: DIR/NAME-HASH/, keyed by the instance's data hash)")  # fmt: skip
    p.add_argument("--max-epochs", type=int, metavar="N",
                   help="when the Sci-ML ensemble has to be trained: epoch cap per member (a "
                        "quick, rougher model; default: the full training)")  # fmt: skip


# --- optimisation --------------------------------------------------------------------------

def _alpha(value: str) -> float:
    try:
        a = float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a probability, got {value!r}") from None
    if not 0.0 <= a <= 1.0:
        raise argparse.ArgumentTypeError(f"expected a probability in [0, 1], got {a}")
    return a


def _return_years(value: str) -> float:
    try:
        n = float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of years > 1, got {value!r}") from None
    if not n > 1:
        raise argparse.ArgumentTypeError(f"expected a number of years > 1, got {value!r}")
    return n


def _days(value: str):
    from wrbus_opt.data.winters import DaySelection

    try:
        return DaySelection.parse(value)
    except InputError as exc:
        raise argparse.ArgumentTypeError(exc.one_line()) from None


def _alphas(value: str) -> list[float]:
    return [_alpha(v) for v in value.split(",") if v.strip()]


def _profile(value: str | None):
    from wrbus_opt.optimise.solve import load_profile

    return load_profile(value or "highs")


def _engine(args: argparse.Namespace):
    from wrbus_opt.engine import make_engine

    if args.threads is not None and (args.workers is not None or args.scheduler is not None):
        raise InputError("--threads", None, "applies in process only (not with --workers or "
                         "--scheduler)")  # fmt: skip
    return make_engine(workers=args.workers, scheduler=args.scheduler, progress=True,
                       threads=args.threads)


def cmd_solve(args: argparse.Namespace) -> int:
    from wrbus_opt.instance import load_instance
    from wrbus_opt.optimise.api import prepare, solve_prepared
    from wrbus_opt.optimise.scoring import engine_map_fn

    model = _model(load_instance(args.dir), args.model, args)
    with _engine(args) as engine:  # open until the out-of-sample scoring is done
        prep = prepare(
            args.dir, model, cache=args.cache, site_chargers=args.site_chargers,
            map_fn=engine_map_fn(engine), keep_energies=args.formulation == "extensive",
            selection=args.days,
            winter_cv=False if args.no_winter_cv or args.design_return_years else None,
            design_return_years=args.design_return_years,
        )
        _say_winter_cv(prep)
        k = args.k if args.k is not None else prep.inst.params.joint_k
        plan = solve_prepared(
            prep, args.alpha, args.risk, k, args.formulation, args.site_chargers,
            _profile(args.solver), calibrate=args.calibrate, robust=args.robust == "winters",
            joint_formulation=args.joint_formulation,
        )  # fmt: skip
    from wrbus_opt.optimise.frontier import write_fold_plans

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    plan.to_json(out / "plan.json")
    plan.to_csv(out / "plan.csv")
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
    print(f"wrote {out}/plan.json and plan.csv" + (" and winter_cv/" if plan.fold_plans else ""))
    return 0


def _say_winter_cv(prep) -> None:
    if prep.folds:
        print(f"leave-one-winter-out check: {len(prep.folds)} winters "
              f"({', '.join(f.winter for f in prep.folds)}); --no-winter-cv turns it off",
              file=sys.stderr)  # fmt: skip


def cmd_frontier(args: argparse.Namespace) -> int:
    from wrbus_opt.instance import load_instance
    from wrbus_opt.optimise.api import DEFAULT_ALPHAS, frontier_instance
    from wrbus_opt.optimise.scoring import engine_map_fn

    model = _model(load_instance(args.dir), args.model, args)
    with _engine(args) as engine:
        table, _, fixed = frontier_instance(
            args.dir, args.alphas or DEFAULT_ALPHAS, args.risk, args.k, args.formulation,
            args.site_chargers, _profile(args.solver), out_dir=args.out, model=model,
            cache=args.cache,
            map_fn=engine_map_fn(engine), selection=args.days,
            winter_cv=False if args.no_winter_cv or args.design_return_years else None,
            robust=args.robust == "winters", design_return_years=args.design_return_years,
        )  # fmt: skip
    print(table.to_string(index=False))
    print(fixed.to_string(index=False))
    print(f"wrote {args.out}/frontier.csv, frontier.png, frontier.json and one plan per alpha")
    return 0


def cmd_validate_solver(args: argparse.Namespace) -> int:
    from wrbus_opt.optimise.validation import validate_solver

    _require_default(args.cases, DEFAULT_CASES, "tiny-*/case.json", "validation cases",
                     "--cases DIR")  # fmt: skip
    folders = sorted(Path(args.cases).glob("tiny-*"))
    if not folders:
        raise InputError(args.cases, None, "no tiny-* validation cases found")
    table = validate_solver(
        folders, site_chargers=args.site_chargers, profile=_profile(args.solver)
    )
    print(table.to_string(index=False))
    n_ok = int(table["agree"].sum())
    print(f"brute force, menu and extensive agree on {n_ok}/{len(table)} cases")
    return 0 if n_ok == len(table) else 1


def cmd_report(args: argparse.Namespace) -> int:
    from wrbus_opt.report.html_report import write_report

    outcome = write_report(args.out, instance=args.instance,
                           energy_validation=args.energy_validation)  # fmt: skip
    for note in outcome.notes:
        print(f"wrbus: report: {note}", file=sys.stderr)
    print(f"wrote {outcome.path}")
    return 0


SOLVER_HELP = ("solver profile: a TOML file, or the name of one shipped with the package: highs "
               "(default), highs-fast (the same files as the repository's solvers/)")


def _add_solve_args(p: argparse.ArgumentParser, default_out: Path | None = None) -> None:
    p.add_argument("dir", type=_dir, nargs="?", default=DEFAULT_INSTANCE)
    from wrbus_opt.simulate.bounds import RISK_MEASURES

    p.add_argument("--risk", choices=RISK_MEASURES, default="fleet-mean", help="risk measure")
    p.add_argument("--k", type=int, help="joint risk: P(more than k blocks fail) <= alpha")
    p.add_argument("--formulation", choices=("menu", "extensive"), default="menu")
    p.add_argument("--site-chargers", action="store_true", help="choose terminal chargers too")
    p.add_argument("--days", type=_days, default=None,
                   help="in-sample days: coldest:N (default N: the catalogue's n_cold_days) or "
                        "cold-waves (every cold-wave day of the record)")  # fmt: skip
    p.add_argument("--no-winter-cv", action="store_true",
                   help="skip the leave-one-winter-out check (on when the record has >= 3 "
                        "winters with cold-wave days)")  # fmt: skip
    p.add_argument("--design-return-years", type=_return_years, metavar="N",
                   help="fit to design days: the in-sample days shifted so that each day's "
                        "minimum reaches the N-year return level of the winter minimum (GEV)")  # fmt: skip
    p.add_argument("--robust", choices=("winters",),
                   help="winters: the risk target holds in every observed winter")
    p.add_argument("--solver", help=SOLVER_HELP)
    _add_model_arg(p)
    p.add_argument("--workers", type=int, help="start a local Dask cluster of N workers")
    p.add_argument("--scheduler", help="join an existing Dask cluster at tcp://HOST:PORT")
    p.add_argument("--threads", type=int,
                   help="in process (no --workers/--scheduler): scoring threads (default: one "
                        "per CPU; results do not depend on it)")  # fmt: skip
    if default_out is None:
        p.add_argument("--out", required=True, type=_dir)
    else:
        p.add_argument("--out", type=_dir, default=default_out, help=f"default {default_out}")


# --- parser ---------------------------------------------------------------------------------


def build_parser() -> argparse.ArgumentParser:
    """The full ``wrbus`` argument parser."""
    parser = _Parser(prog="wrbus", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"wrbus_opt {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    inst = sub.add_parser("instance", help="build and check instances")
    isub = inst.add_subparsers(dest="instance_command", required=True, parser_class=_Parser)
    b = isub.add_parser("build", help="build an instance from a GTFS feed and weather files")
    b.add_argument("--gtfs", required=True, help="GTFS feed (.zip or folder)")
    b.add_argument("--weather", required=True, action="append", help="hourly weather file (repeat)")
    b.add_argument("--service-date", required=True, type=_date, help="YYYY-MM-DD")
    b.add_argument("--blocks", type=int, help="sample N multi-trip blocks (default: all)")
    b.add_argument("--seed", type=int, help="seed of the block sample")
    b.add_argument("--name", help="instance name (default: the --out folder name)")
    b.add_argument("--attribution", action="append", help="SOURCE.md to copy into the instance")
    b.add_argument("--epw-template", help="typical-year EPW of the place (copied in)")
    b.add_argument("--infer-blocks", action="store_true",
                   help="chain the trips into blocks (fewest vehicles, then least deadhead); "
                   "for feeds without block_id, ignores a published one")  # fmt: skip
    b.add_argument("--out", required=True, type=_dir, help="instance folder to write")
    b.set_defaults(func=cmd_instance_build)
    c = isub.add_parser("check", help="validate an instance and print its summary")
    c.add_argument("dir", type=_dir)
    c.add_argument("--json", action="store_true", help="print one JSON object")
    c.set_defaults(func=cmd_instance_check)

    rp = isub.add_parser(
        "replicate", help="scale-test instance: N blocks resampled from DIR (SCALE BENCHMARK)"
    )
    rp.add_argument("dir", type=_dir)
    rp.add_argument("--blocks", type=int, required=True, help="number of blocks N")
    rp.add_argument("--seed", type=int, required=True)
    rp.add_argument("--out", required=True, type=_dir)
    rp.set_defaults(func=cmd_instance_replicate)

    wea = sub.add_parser("weather", help="weather tools")
    wsub = wea.add_subparsers(dest="weather_command", required=True, parser_class=_Parser)
    cw = wsub.add_parser("coldwaves", help="list the cold-wave windows of an instance")
    cw.add_argument("dir", type=_dir)
    cw.add_argument("--percentile", type=float, default=10.0)
    cw.add_argument("--json", action="store_true")
    cw.set_defaults(func=cmd_weather_coldwaves)
    wf = wsub.add_parser("fetch", help="download hourly weather (needs internet)")
    wf.add_argument("source", choices=["nasa-power"])
    wf.add_argument("--lat", type=float, required=True)
    wf.add_argument("--lon", type=float, required=True)
    wf.add_argument("--start", type=_date, required=True)
    wf.add_argument("--end", type=_date, required=True)
    wf.add_argument("--format", choices=["csv", "json"], default="csv")
    wf.add_argument("--out", help="file to write (default nasa_power_LAT_LON_START_END.FORMAT)")
    wf.set_defaults(func=cmd_weather_fetch)

    gt = sub.add_parser("gtfs", help="GTFS tools")
    gsub = gt.add_subparsers(dest="gtfs_command", required=True, parser_class=_Parser)
    gf = gsub.add_parser("fetch", help="download a GTFS zip (needs internet)")
    gf.add_argument("url")
    gf.add_argument("--out", help="file to write (default: the URL's file name)")
    gf.set_defaults(func=cmd_gtfs_fetch)

    ep = sub.add_parser("energyplus", help="EnergyPlus bus-cabin reference")
    esub = ep.add_subparsers(dest="energyplus_command", required=True, parser_class=_Parser)
    er = esub.add_parser("run", help="regenerate the cached 8,760 h reference of an instance")
    er.add_argument("dir", type=_dir)
    er.add_argument("--year", type=int, help="reference year (default: coldest full year)")
    er.set_defaults(func=cmd_energyplus_run)

    en = sub.add_parser("energy", help="energy models")
    ensub = en.add_subparsers(dest="energy_command", required=True, parser_class=_Parser)
    ev = ensub.add_parser("validate", help="all models against the EnergyPlus reference")
    ev.add_argument("dir", type=_dir, nargs="?", default=DEFAULT_INSTANCE)
    ev.add_argument("--out", required=True, type=_dir)
    ev.add_argument("--install", action="store_true",
                    help="replace the instance's cached Sci-ML ensemble (energy_model/sciml) "
                         "by the one trained here")  # fmt: skip
    ev.add_argument("--max-epochs", type=int, metavar="N",
                    help="Sci-ML epoch cap per member, for a quick check (default: the full "
                         "training; early stopping may end sooner)")  # fmt: skip
    ev.set_defaults(func=cmd_energy_validate)

    sim = sub.add_parser("simulate", help="Monte Carlo block feasibility of one policy or plan")
    sim.add_argument("dir", type=_dir, nargs="?", default=DEFAULT_INSTANCE)
    sim.add_argument("--day", type=_date, help="service day's weather (default: coldest)")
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
    sim.add_argument("--seed", type=int)
    _add_model_arg(sim, default=None)
    sim.add_argument("--out", required=True, type=_dir)
    sim.set_defaults(func=cmd_simulate)

    bm = sub.add_parser("benchmark", help="the seed's policy benchmark, ablation and envelope")
    bm.add_argument("dir", type=_dir, nargs="?", default=DEFAULT_INSTANCE)
    bm.add_argument("--draws", type=int)
    bm.add_argument("--seed", type=int)
    _add_model_arg(bm)
    bm.add_argument("--out", required=True, type=_dir)
    bm.set_defaults(func=cmd_benchmark)

    so = sub.add_parser("solve", help="least-cost interventions under a failure-risk target")
    so.add_argument("--alpha", type=_alpha, required=True, help="risk target in [0, 1]")
    so.add_argument("--calibrate", action="store_true", help="tighten until out-of-sample meets")
    _add_solve_args(so)
    from wrbus_opt.optimise.joint import JOINT_FORMULATIONS

    so.add_argument("--joint-formulation", choices=JOINT_FORMULATIONS, default="strengthened",
                    help="--risk joint rows: strengthened (default) or bigm (the aggregated "
                         "big-M rows; same optimum, slower; formulations/risk.md)")  # fmt: skip
    so.set_defaults(func=cmd_solve)

    fr = sub.add_parser("frontier", help="sweep alpha into the cost-risk Pareto frontier")
    fr.add_argument("--alphas", type=_alphas, help="comma-separated, e.g. 0.5,0.4,0.3")
    _add_solve_args(fr, default_out=Path("out/frontier"))
    fr.set_defaults(func=cmd_frontier)

    vs = sub.add_parser("validate-solver", help="brute force vs menu vs extensive on tiny cases")
    vs.add_argument("--cases", type=_dir, default=DEFAULT_CASES,
                    help="folder of tiny-*/case.json (default: the repository's "
                         "instances/validation)")  # fmt: skip
    vs.add_argument("--site-chargers", action="store_true")
    vs.add_argument("--solver", help=SOLVER_HELP)
    vs.set_defaults(func=cmd_validate_solver)

    rep = sub.add_parser("report", help="the analyst's report OUT/report.html of a solve or "
                         "frontier OUT (one self-contained file)")  # fmt: skip
    rep.add_argument("out", type=_dir, help="--out folder of wrbus solve or wrbus frontier")
    rep.add_argument("--instance", type=_dir,
                     help="instance folder (default: the plans' provenance.instance; used only "
                          "if its hash matches)")  # fmt: skip
    rep.add_argument("--energy-validation", type=_dir, metavar="DIR",
                     help="a wrbus energy validate --out folder (default: looked for in the "
                          "instance's energy_validation/, the instance and OUT)")  # fmt: skip
    rep.set_defaults(func=cmd_report)

    for register in EXTRA_COMMANDS:
        register(sub)
    return parser


EXTRA_COMMANDS: list[Callable[[argparse._SubParsersAction], None]] = []


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``wrbus`` with ``argv``; return the exit status (2 on bad input)."""
    try:
        args = build_parser().parse_args(argv)
        if hasattr(args, "dir"):
            _require_default(args.dir, DEFAULT_INSTANCE, "instance.toml", "default instance", "DIR")
        return int(args.func(args) or 0)
    except InputError as exc:
        print(f"wrbus: error: {exc.one_line()}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("wrbus: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # e.g. `wrbus instance check DIR --json | head`
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0


if __name__ == "__main__":
    sys.exit(main())
