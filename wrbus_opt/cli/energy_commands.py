"""``wrbus energyplus run`` and ``wrbus energy validate | calibrate``.
"""
from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from wrbus_opt.cli import common
from wrbus_opt.cli.common import (
    Parser,
    path_arg,
)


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
    from wrbus_opt.energy.ensure import replace_tree, train_sciml
    from wrbus_opt.energy.registry import energy_dirs
    from wrbus_opt.instance import load_instance

    inst = load_instance(args.dir)
    dirs = energy_dirs(inst)
    out = Path(args.out)
    result = train_sciml(inst, dirs.reference, out, max_epochs=args.max_epochs,
                         model_dir=SCIML_OUT_DIR)  # fmt: skip
    cols = ["model", "split", "rmse_kwh", "mae_kwh", "mape_pct", "n", "rmse_ci_low",
            "rmse_ci_high"]  # fmt: skip
    print(result.table[cols].round(3).to_string(index=False))
    if len(result.cold):
        from wrbus_opt.energy.validation.validate import FIGURE_NAME
        from wrbus_opt.report.energy_figures import plot_cold_tail_validation

        plot_cold_tail_validation(result.cold, result.table, out / FIGURE_NAME)
    cache = dirs.sciml
    if args.install:
        replace_tree(out / SCIML_OUT_DIR, cache)
        where = f"installed as the instance's cached ensemble {cache}"
    else:
        where = f"{cache} left unchanged (--install replaces it)"
    print(f"wrote {out}/energy_validation.csv, .json and the cold-tail figure; "
          f"Sci-ML ensemble in {out / SCIML_OUT_DIR}, {where}")  # fmt: skip
    return 0

def cmd_energy_calibrate(args: argparse.Namespace) -> int:
    """Fit the energy level to telemetry or one fleet figure; install only with --install."""
    from wrbus_opt.energy.calibration.run import CALIBRATION_PNG, CalibrateRequest, run_calibration
    from wrbus_opt.report.energy_figures import calibration_figure

    doc = run_calibration(CalibrateRequest(
        folder=Path(args.dir), out=Path(args.out), telemetry=args.telemetry,
        fleet_kwh_per_km=args.fleet_kwh_per_km, period=args.period,
        includes_non_operating=args.includes_non_operating, model=args.model,
        heater_mode=args.heater_mode, holdout_share=args.holdout_share,
        n_bootstrap=args.bootstrap, seed=args.seed, install=args.install, cache=args.cache,
        drop_invalid=args.drop_invalid))  # fmt: skip
    calibration_figure(doc, Path(args.out) / CALIBRATION_PNG)
    if doc.get("rejected_rows") is not None:
        n, total = doc["n_rows_rejected"], doc["n_rows_read"]
        why = ", ".join(f"{k}: {v:,}" for k, v in doc["rows_rejected_by_reason"].items())
        print(f"set aside {n:,} of {total:,} rows" + (f" ({why})" if why else "")
              + f"; see {doc['rejected_rows']}")  # fmt: skip
    for name, e in doc["parameters"].items():
        iv = e["interval"]
        span = (f" [{iv[0]:.4g}, {iv[1]:.4g}]" if iv else
                f" ({'' if e['fitted'] else 'held: '}{e.get('reason', '')})")  # fmt: skip
        print(f"{name} = {e['value']:.4g} {e['unit']} (before {e['before']:.4g}){span}")
    print(f"kWh/km on {doc['evaluated_on']}: observed {doc['kwh_per_km_observed']:.3f}, model "
          f"before {doc['kwh_per_km_model_before']:.3f}, after {doc['kwh_per_km_model_after']:.3f}")
    print(heldout_error_line(doc))
    where = doc.get("installed") or "instance unchanged (--install writes DIR/calibration.toml)"
    print(f"wrote {args.out}/calibration.json and calibration.png; {where}")
    return 0

def heldout_error_line(doc: dict[str, Any]) -> str:
    """The headline error of a ``calibration.json``: the held-out WAPE (km-weighted), with the
    uncalibrated model's and the unweighted MAPE beside it; or why there is none."""
    wape = doc.get("heldout_wape_pct")
    if wape is None:
        fit = (doc.get("fit") or {}).get("wape_after_pct")
        return (f"held-out WAPE: none ({doc.get('heldout_none_reason') or 'no held-out rows'})"
                + ("" if fit is None else f"; WAPE on the fit dates {fit:.1f} % (not a test)"))
    before, mape = doc.get("heldout_wape_before_pct"), doc.get("heldout_mape_pct")
    extra = [f"before calibration {before:.1f} %"] if before is not None else []
    extra += [f"unweighted row MAPE {mape:.1f} %"] if mape is not None else []
    return (f"held-out WAPE {wape:.1f} % (km-weighted |model - observed| kWh / observed kWh"
            + "".join(f"; {x}" for x in extra) + ")")


def add_calibrate_parser(ensub: Any) -> None:
    from wrbus_opt.energy.registry import MODEL_NAMES
    from wrbus_opt.parameters import HEATER_MODES

    ec = ensub.add_parser("calibrate", help="fit the energy level to telemetry or a fleet figure")
    ec.add_argument("dir", type=path_arg, nargs="?", default=common.DEFAULT_INSTANCE)
    ec.add_argument("--out", required=True, type=path_arg)
    ec.add_argument("--telemetry", type=Path, metavar="FILE.csv",
                    help="rows date, vehicle_id, km, kwh [, block_id, ambient_c, soc_start_pct, "
                         "soc_end_pct, battery_kwh]")  # fmt: skip
    ec.add_argument("--fleet-kwh-per-km", type=float, metavar="X",
                    help="one-number mode: the fleet's mean kWh/km over --period")
    ec.add_argument("--period", type=int, metavar="YYYY", help="weather year of the figure")
    ec.add_argument("--includes-non-operating", action="store_true",
                    help="the figure is energy at the charger (model / charging_efficiency)")
    ec.add_argument("--model", choices=MODEL_NAMES, default="physics",
                    help="energy model the scales apply to (default physics)")
    ec.add_argument("--heater-mode", choices=tuple(HEATER_MODES),
                    help="cabin heat source (default: the instance's cabin_heater_mode)")
    ec.add_argument("--holdout-share", type=float, default=0.25,
                    help="share of dates never used in the fit (default 0.25)")
    ec.add_argument("--bootstrap", type=int, default=200, metavar="N",
                    help="bootstrap resamples over fit dates (default 200)")
    ec.add_argument("--seed", type=int, help="default: the instance's seed")
    ec.add_argument("--install", action="store_true",
                    help="write DIR/calibration.toml (changes the instance hash)")
    ec.add_argument("--cache", type=Path, help="energy cache folder (as for wrbus solve)")
    ec.add_argument("--drop-invalid", action="store_true",
                    help="set telemetry rows that fail a check aside (OUT/rejected_rows.csv, "
                         "with the reason) and fit the rest (default: the first is an error)")  # fmt: skip
    ec.set_defaults(func=cmd_energy_calibrate)


def register_energy(sub: argparse._SubParsersAction) -> None:
    """The ``energyplus`` and ``energy`` subcommands."""
    ep = sub.add_parser("energyplus", help="EnergyPlus bus-cabin reference")
    esub = ep.add_subparsers(dest="energyplus_command", required=True, parser_class=Parser)
    er = esub.add_parser("run", help="regenerate the cached 8,760 h reference of an instance")
    er.add_argument("dir", type=path_arg)
    er.add_argument("--year", type=int, help="reference year (default: coldest full year)")
    er.set_defaults(func=cmd_energyplus_run)

    en = sub.add_parser("energy", help="energy models")
    ensub = en.add_subparsers(dest="energy_command", required=True, parser_class=Parser)
    ev = ensub.add_parser("validate", help="all models against the EnergyPlus reference")
    ev.add_argument("dir", type=path_arg, nargs="?", default=common.DEFAULT_INSTANCE)
    ev.add_argument("--out", required=True, type=path_arg)
    ev.add_argument("--install", action="store_true",
                    help="replace the instance's cached Sci-ML ensemble (energy_model/sciml) "
                         "by the one trained here")  # fmt: skip
    ev.add_argument("--max-epochs", type=int, metavar="N",
                    help="Sci-ML epoch cap per member, for a quick check (default: the full "
                         "training; early stopping may end sooner)")  # fmt: skip
    ev.set_defaults(func=cmd_energy_validate)
    add_calibrate_parser(ensub)
