"""What every ``wrbus`` subcommand shares: the parser class, argument types, checkout defaults,
the energy model, solver profile and engine of a run, and the solve arguments.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from datetime import date
from pathlib import Path
from typing import Any

from wrbus_opt.errors import InputError


def checkout_default(relative: str, marker: str) -> Path:
    """``relative`` in the working directory if ``marker`` exists there, else in the checkout this
    package runs from (an editable install), else the relative path itself: an installed package
    has no checkout, and :func:`require_default` then names what is missing."""
    here = Path(relative)
    if any(here.glob(marker)):
        return here
    repo = Path(__file__).resolve().parents[2] / relative  # wrbus_opt/cli/common.py
    return repo if any(repo.glob(marker)) else here

def default_instance() -> Path:
    """``instances/durham`` of the working directory, else of the checkout."""
    return checkout_default("instances/durham", "instance.toml")

DEFAULT_INSTANCE = default_instance()
DEFAULT_CASES = checkout_default("instances/validation", "*/*")


def require_default(value: Path, default: Path, marker: str, what: str, flag: str) -> None:
    """A one-line error when a default folder of the repository (not shipped in the package)
    is used but absent."""
    if value is default and not any(default.glob(marker)):
        raise InputError(default, None, f"{what} not found: the default is the repository's "
                         f"{default.as_posix()}; run from the checkout or pass {flag}")

class Parser(argparse.ArgumentParser):
    """argparse that reports errors as InputError (exit 2, one line)."""

    def error(self, message: str) -> None:  # type: ignore[override]
        raise InputError(self.prog, None, message)

def iso_date(value: str) -> date:
    try:
        return date.fromisoformat(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected YYYY-MM-DD, got {value!r}") from None

def path_arg(value: str) -> Path:
    return Path(value)

def probability(value: str) -> float:
    try:
        a = float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a probability, got {value!r}") from None
    if not 0.0 <= a <= 1.0:
        raise argparse.ArgumentTypeError(f"expected a probability in [0, 1], got {a}")
    return a

def return_years(value: str) -> float:
    try:
        n = float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of years > 1, got {value!r}") from None
    if not n > 1:
        raise argparse.ArgumentTypeError(f"expected a number of years > 1, got {value!r}")
    return n

def day_selection(value: str):
    from wrbus_opt.scenarios.winters import DaySelection

    try:
        return DaySelection.parse(value)
    except InputError as exc:
        raise argparse.ArgumentTypeError(exc.one_line()) from None

def alpha_list(value: str) -> list[float]:
    return [probability(v) for v in value.split(",") if v.strip()]

def solver_arg(value: str):
    """``--solver`` as a loaded, checked profile: a malformed profile is refused while the
    command line is parsed, before any work (one line naming the file and the key)."""
    from wrbus_opt.optimise.solve import load_profile

    try:
        return load_profile(value)
    except InputError as exc:
        raise argparse.ArgumentTypeError(exc.one_line()) from None

def cli_engine(args: argparse.Namespace, config: Any = None):
    """The engine of ``config.engine`` (default: the flags')."""
    from wrbus_opt.engine import make_engine

    if config is None:
        if args.threads is not None and (args.workers is not None or args.scheduler is not None):
            raise InputError("--threads", None, "applies in process only (not with --workers "
                             "or --scheduler)")  # fmt: skip
        return make_engine(workers=args.workers, scheduler=args.scheduler, progress=True,
                           threads=args.threads)
    e = config.engine
    return make_engine(workers=e.workers, scheduler=e.scheduler, progress=True, threads=e.threads)


def given_options(parser: argparse.ArgumentParser, argv: Sequence[str] | None) -> set[str]:
    """The ``dest`` of every option given on the command line (not taken from a default):
    ``argv`` parsed again with every default of every (sub)parser suppressed."""
    saved: list[tuple[argparse.Action, Any]] = []
    stack = [parser]
    while stack:
        p = stack.pop()
        for action in p._actions:
            if isinstance(action, argparse._SubParsersAction):
                stack.extend(action.choices.values())
            elif action.dest != "help":
                saved.append((action, action.default))
                action.default = argparse.SUPPRESS
    try:
        given = vars(parser.parse_args(argv))
    finally:
        for action, default in saved:
            action.default = default
    return set(given)


def solve_config(args: argparse.Namespace, alphas_default: tuple[float, ...] | None = None):
    """The :class:`~wrbus_opt.optimise.config.SolveConfig` of ``wrbus solve`` / ``frontier``:
    ``--config FILE.toml`` (else the defaults), overridden by every flag given on the command
    line, validated."""
    import dataclasses

    from wrbus_opt.optimise.config import EngineConfig, SolveConfig, read_config

    given = getattr(args, "given", None)
    given = set(vars(args)) if given is None else given
    base = read_config(args.config) if getattr(args, "config", None) else None
    if base is None:
        base = SolveConfig(alphas=alphas_default or (0.1,))
    changes: dict[str, Any] = {}
    if "alpha" in given:
        changes["alphas"] = (float(args.alpha),)
    elif getattr(args, "alpha", None) is None and hasattr(args, "alpha") and not args.config:
        raise InputError("--alpha", None, "is required (or give risk.alphas in --config FILE)")
    if "alphas" in given and args.alphas:
        changes["alphas"] = tuple(float(a) for a in args.alphas)
    flags = {"risk": "measure", "k": "k", "joint_formulation": "joint_formulation",
             "formulation": "formulation", "days": "days",
             "design_return_years": "design_return_years", "spare_locations": "spare_locations",
             "bus_types": "bus_types", "model": "model", "solver": "solver"}  # fmt: skip
    for dest, name in flags.items():
        if dest in given:
            changes[name] = getattr(args, dest)
    for dest in ("site_chargers", "spare_buses", "one_bus_type", "calibrate"):
        if dest in given and getattr(args, dest):
            changes[dest] = True
    if "no_winter_cv" in given and args.no_winter_cv:
        changes["winter_cv"] = False
    if "robust" in given:
        changes["robust"] = args.robust == "winters"
    engine = {d: getattr(args, d) for d in ("workers", "scheduler", "threads") if d in given}
    if engine:
        changes["engine"] = dataclasses.replace(base.engine, **engine)
    elif not isinstance(base.engine, EngineConfig):
        changes["engine"] = EngineConfig()
    config = dataclasses.replace(base, **changes)
    if config.model is None:  # written out in full: config.toml names the model it ran
        from wrbus_opt.energy.registry import DEFAULT_MODEL

        config = dataclasses.replace(config, model=DEFAULT_MODEL)
    return config.validate()

def energy_model(inst, name: str, args: argparse.Namespace):
    """The energy model ``name``, its EnergyPlus reference and Sci-ML ensemble made (and cached)
    first when missing."""
    from wrbus_opt.energy.ensure import ensure_model

    return ensure_model(inst, name, args.cache, max_epochs=args.max_epochs)

def plan_energy_model(args: argparse.Namespace):
    """The energy model a plan was checked with (``--model`` when given), made when missing."""
    from wrbus_opt.instance import load_instance
    from wrbus_opt.simulate.plan_schema import read_plan

    plan = read_plan(args.plan)
    rec = plan.out_of_sample or plan.in_sample
    name = args.model or (rec.energy_model if rec is not None else None)
    return args.model if name is None else energy_model(load_instance(args.dir), name, args)

def add_model_arg(p: argparse.ArgumentParser, default: str | None = "") -> None:
    from wrbus_opt.energy.registry import DEFAULT_MODEL, MODEL_NAMES

    if default == "":
        default = DEFAULT_MODEL
    note = f"default {DEFAULT_MODEL}" if default else f"default {DEFAULT_MODEL}, or the plan's"
    p.add_argument("--model", choices=MODEL_NAMES, default=default, help=f"energy model ({note})")
    p.add_argument("--cache", type=path_arg, metavar="DIR",
                   help="where the EnergyPlus reference and Sci-ML ensemble are cached, made on "
                        "first use (default: in the instance, energyplus/ and energy_model/; "
                        "with DIR: DIR/NAME-HASH/, keyed by the instance's data hash)")  # fmt: skip
    p.add_argument("--max-epochs", type=int, metavar="N",
                   help="when the Sci-ML ensemble has to be trained: epoch cap per member (a "
                        "quick, rougher model; default: the full training)")

SOLVER_HELP = ("solver profile: a TOML file, or the name of one shipped with the package: highs "
               "(default), highs-fast (the same files as the repository's solvers/)")


def add_solver_arg(p: argparse.ArgumentParser) -> None:
    """``--solver``, loaded and checked while parsing (:func:`solver_arg`)."""
    p.add_argument("--solver", type=solver_arg, default="highs", metavar="PROFILE",
                   help=SOLVER_HELP)


def add_solve_args(p: argparse.ArgumentParser, default_out: Path | None = None) -> None:
    p.add_argument("dir", type=path_arg, nargs="?", default=DEFAULT_INSTANCE)
    p.add_argument("--config", type=path_arg, metavar="FILE.toml",
                   help="the solve configuration (risk, days, levers, solver, energy model; "
                        "the config.toml a solve writes beside its plan); flags given here "
                        "override it")  # fmt: skip
    from wrbus_opt.simulate.bounds import RISK_MEASURES

    p.add_argument("--risk", choices=RISK_MEASURES, default="fleet-mean", help="risk measure")
    p.add_argument("--k", type=int, help="joint risk: P(more than k blocks fail) <= alpha")
    p.add_argument("--formulation", choices=("menu", "extensive"), default="menu",
                   help="MILP formulation: menu (default) or extensive (same optimum; "
                        "formulations/menu.md, extensive.md)")  # fmt: skip
    p.add_argument("--site-chargers", action="store_true", help="choose terminal chargers too")
    p.add_argument("--days", type=day_selection, default=None,
                   help="in-sample days: coldest:N (default N: the catalogue's n_cold_days) or "
                        "cold-waves (every cold-wave day of the record)")  # fmt: skip
    p.add_argument("--no-winter-cv", action="store_true",
                   help="skip the leave-one-winter-out check (on when the record has >= 3 "
                        "winters with cold-wave days)")  # fmt: skip
    p.add_argument("--design-return-years", type=return_years, metavar="N",
                   help="fit to design days: the in-sample days shifted so that each day's "
                        "minimum reaches the N-year return level of the winter minimum (GEV)")  # fmt: skip
    p.add_argument("--robust", choices=("winters",),
                   help="winters: the risk target holds in every observed winter")
    p.add_argument("--spare-buses", action="store_true",
                   help="spare buses stationed at terminals take over failing blocks at a "
                        "layover (formulations/spares.md)")  # fmt: skip
    p.add_argument("--spare-locations", type=lambda v: tuple(t for t in v.split(",") if t),
                   help="with --spare-buses: comma-separated terminal ids where spares may be "
                        "stationed (default: any layover terminal)")  # fmt: skip
    p.add_argument("--bus-types", nargs="?", const="all", default=None, metavar="IDS",
                   help="choose each block's bus type (battery pack) from the catalogue "
                        "(wrbus_opt/bus_types.csv or DIR/bus_types.csv): every type, or a comma "
                        "list of ids (the reference type is always included)")  # fmt: skip
    p.add_argument("--one-bus-type", action="store_true",
                   help="one bus type for the whole fleet (implies --bus-types)")
    add_solver_arg(p)
    add_model_arg(p)
    p.add_argument("--workers", type=int, help="start a local Dask cluster of N workers")
    p.add_argument("--scheduler", help="join an existing Dask cluster at tcp://HOST:PORT")
    p.add_argument("--threads", type=int,
                   help="in process (no --workers/--scheduler): scoring threads (default: one "
                        "per CPU; results do not depend on it)")  # fmt: skip
    if default_out is None:
        p.add_argument("--out", required=True, type=path_arg)
    else:
        p.add_argument("--out", type=path_arg, default=default_out, help=f"default {default_out}")
