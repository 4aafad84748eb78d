"""``wrbus instance``, ``wrbus weather`` and ``wrbus gtfs``: build, check, replicate and slice
instances; cold waves; downloads.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

from wrbus_opt.cli.common import (
    Parser,
    alpha_list,
    iso_date,
    path_arg,
)


def cmd_instance_build(args: argparse.Namespace) -> int:
    from wrbus_opt.data.build import build_instance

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
    from wrbus_opt.data.check import format_summary, instance_summary
    from wrbus_opt.instance import load_instance

    summary = instance_summary(load_instance(args.dir))
    print(json.dumps(summary, indent=2) if args.json else format_summary(summary))
    return 0

def cmd_instance_replicate(args: argparse.Namespace) -> int:
    from wrbus_opt.data.replicate import replicate_instance

    out = replicate_instance(args.dir, args.blocks, args.seed, args.out)
    print(f"wrote scale-benchmark instance {out}")
    return 0

def cmd_instance_slice(args: argparse.Namespace) -> int:
    from wrbus_opt.data.slice import SliceSpec, parse_block_ids, slice_instance
    from wrbus_opt.energy.ensure import ensure_sciml
    from wrbus_opt.instance import load_instance

    spec = SliceSpec(parse_block_ids(args.blocks), args.weather_from, args.weather_to,
                     args.draws_per_day, args.oos_draws_per_day, args.n_cold_days)  # fmt: skip
    ensure_sciml(load_instance(args.dir))  # the slice carries the source's trained caches
    print(f"wrote instance slice {slice_instance(args.dir, spec, args.out, args.name)}")
    return 0

def cmd_instance_known_optima(args: argparse.Namespace) -> int:
    from wrbus_opt.validation.known_optima import ALPHAS, write_known_optima

    table = write_known_optima(args.dir, args.model, tuple(args.alphas or ALPHAS))
    print(table.drop(columns=["derived_by"]).to_string(index=False))
    print(f"wrote {Path(args.dir) / 'known_optima.csv'} and known_optima.json")
    return 0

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


def register_instance(sub: argparse._SubParsersAction) -> None:
    """The ``instance`` subcommands."""
    inst = sub.add_parser("instance", help="build and check instances")
    isub = inst.add_subparsers(dest="instance_command", required=True, parser_class=Parser)
    b = isub.add_parser("build", help="build an instance from a GTFS feed and weather files")
    b.add_argument("--gtfs", required=True, help="GTFS feed (.zip or folder)")
    b.add_argument("--weather", required=True, action="extend", nargs="+", metavar="FILE",
                   help="hourly weather file(s): repeat the flag or list several after it "
                        "(a shell glob of monthly files works)")  # fmt: skip
    b.add_argument("--service-date", required=True, type=iso_date, help="YYYY-MM-DD")
    b.add_argument("--blocks", type=int, help="sample N usable blocks (default: all)")
    b.add_argument("--seed", type=int, help="seed of the block sample")
    b.add_argument("--name", help="instance name (default: the --out folder name)")
    b.add_argument("--attribution", action="append", help="SOURCE.md to copy into the instance")
    b.add_argument("--epw-template", help="typical-year EPW of the place (copied in)")
    b.add_argument("--infer-blocks", action="store_true",
                   help="chain the trips into blocks (fewest vehicles, then least deadhead); "
                   "for feeds without block_id, ignores a published one")  # fmt: skip
    b.add_argument("--out", required=True, type=path_arg, help="instance folder to write")
    b.set_defaults(func=cmd_instance_build)
    c = isub.add_parser("check", help="validate an instance and print its summary")
    c.add_argument("dir", type=path_arg)
    c.add_argument("--json", action="store_true", help="print one JSON object")
    c.set_defaults(func=cmd_instance_check)

    rp = isub.add_parser(
        "replicate", help="scale-test instance: N blocks resampled from DIR (SCALE BENCHMARK)"
    )
    rp.add_argument("dir", type=path_arg)
    rp.add_argument("--blocks", type=int, required=True, help="number of blocks N")
    rp.add_argument("--seed", type=int, required=True, help="seed of the resample (same seed, "
                    "same instance)")
    rp.add_argument("--out", required=True, type=path_arg, help="instance folder to write")
    rp.set_defaults(func=cmd_instance_replicate)

    sl = isub.add_parser("slice", help="a few real blocks of DIR with its weather and energy "
                         "model (validation instances)")  # fmt: skip
    sl.add_argument("dir", type=path_arg)
    sl.add_argument("--blocks", required=True, help="comma-separated block ids")
    sl.add_argument("--weather-from", type=iso_date, help="first local date of weather kept")
    sl.add_argument("--weather-to", type=iso_date, help="last local date of weather kept")
    sl.add_argument("--draws-per-day", type=int)
    sl.add_argument("--oos-draws-per-day", type=int)
    sl.add_argument("--n-cold-days", type=int)
    sl.add_argument("--name", help="instance name (default: the --out folder name)")
    sl.add_argument("--out", required=True, type=path_arg)
    sl.set_defaults(func=cmd_instance_slice)
    ko = isub.add_parser("known-optima", help="DIR/known_optima.csv by brute force over the raw "
                         "levers, scored by the simulator")  # fmt: skip
    ko.add_argument("dir", type=path_arg)
    ko.add_argument("--model", help="energy model (default sciml)")
    ko.add_argument("--alphas", type=alpha_list, help="comma-separated (default 0,0.05,0.1,0.2,0.3,0.5)")
    ko.set_defaults(func=cmd_instance_known_optima)


def register_weather(sub: argparse._SubParsersAction) -> None:
    """The ``weather`` subcommands."""
    wea = sub.add_parser("weather", help="weather tools")
    wsub = wea.add_subparsers(dest="weather_command", required=True, parser_class=Parser)
    cw = wsub.add_parser("coldwaves", help="list the cold-wave windows of an instance")
    cw.add_argument("dir", type=path_arg)
    cw.add_argument("--percentile", type=float, default=10.0,
                    help="threshold: this percentile of all daily minima (default 10)")
    cw.add_argument("--json", action="store_true")
    cw.set_defaults(func=cmd_weather_coldwaves)
    wf = wsub.add_parser("fetch", help="download hourly weather (needs internet)")
    wf.add_argument("source", choices=["nasa-power"])
    wf.add_argument("--lat", type=float, required=True)
    wf.add_argument("--lon", type=float, required=True)
    wf.add_argument("--start", type=iso_date, required=True)
    wf.add_argument("--end", type=iso_date, required=True)
    wf.add_argument("--format", choices=["csv", "json"], default="csv",
                    help="NASA POWER response format to save (default csv)")
    wf.add_argument("--out", help="file to write (default nasa_power_LAT_LON_START_END.FORMAT)")
    wf.set_defaults(func=cmd_weather_fetch)


def register_gtfs(sub: argparse._SubParsersAction) -> None:
    """The ``gtfs`` subcommands."""
    gt = sub.add_parser("gtfs", help="GTFS tools")
    gsub = gt.add_subparsers(dest="gtfs_command", required=True, parser_class=Parser)
    gf = gsub.add_parser("fetch", help="download a GTFS zip (needs internet)")
    gf.add_argument("url")
    gf.add_argument("--out", help="file to write (default: the URL's file name)")
    gf.set_defaults(func=cmd_gtfs_fetch)
