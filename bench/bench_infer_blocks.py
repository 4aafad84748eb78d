"""Inferred vs published blocks on the shipped feeds (issue 12, docs/results/blocks.md).

For Kingston and Durham on 2026-03-18:

- the published blocking: ``build_block_tables`` of the raw feed;
- the inferred blocking: the same feed copied into a temporary folder with the ``block_id``
  column dropped from ``trips.txt``, built with ``infer`` (the catalogue's blocking rules);
  the inference on the feed *with* its block_id (``--infer-blocks`` ignores it) must give the
  same blocks;
- block counts, the most blocks out at once (peak), block-km (revenue + deadhead legs) min/median/p90/max, deadhead km, the
  connections (arcs) kept, wall time of the block tables and of the inference alone (scipy
  matching, and the networkx network simplex on the same network for comparison), peak Python
  memory of the inference (tracemalloc, in an untimed second run), and ``wrbus instance build --infer-blocks`` wall time
  (one small weather file, so the time is the GTFS side);
- whether the published blocking is feasible under the rules: consecutive published trips
  whose connection breaks a rule (gap above ``inferred_max_wait_s``, or slack after the
  deadhead below ``inferred_min_layover_s``). Splitting each such connection gives a feasible
  schedule with ``published + violations`` blocks, so inferred <= published + violations.

One record per feed: ``value`` = inferred blocks, ``baseline`` = published blocks.

Usage: ``python bench/bench_infer_blocks.py [--quick] [--no-networkx]`` (quick: Kingston only).
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import tempfile
import time
import tracemalloc
import zipfile
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
import pandas as pd
from _common import machine, write_results

REPO = Path(__file__).resolve().parents[1]
OUT = Path(__file__).with_name("results_infer_blocks.json")
SOURCES = REPO / "instances" / "sources"
FEEDS = {
    "kingston": SOURCES / "gtfs_kingston_transit" / "kingston_transit_gtfs_20251230.zip",
    "durham": SOURCES / "gtfs_durham_region_transit" / "drt_google_transit_20260317.zip",
}
DAY = dt.date(2026, 3, 18)
WEATHER = REPO / "tests" / "data" / "weather" / "eccc_legacy_2017-01_cut.csv"


def without_block_id(zip_path: Path, folder: Path) -> Path:
    """The feed unzipped into ``folder`` with the block_id column dropped from trips.txt."""
    with zipfile.ZipFile(zip_path) as zf:
        zf.extractall(folder)
    trips_path = next(folder.rglob("trips.txt"))
    trips = pd.read_csv(trips_path, dtype=str, keep_default_na=False, encoding="utf-8-sig")
    trips.drop(columns="block_id").to_csv(trips_path, index=False)
    return trips_path.parent


def km_stats(blocks: pd.DataFrame) -> dict:
    km = blocks["distance_km"].to_numpy(float)
    q = np.percentile(km, [0, 50, 90, 100])
    return dict(zip(("km_min", "km_median", "km_p90", "km_max"), (round(float(v), 1) for v in q),
                    strict=True))  # fmt: skip


def peak_blocks(blocks: pd.DataFrame) -> int:
    """Most blocks out at once (between a block's first departure and last arrival)."""
    t = np.concatenate([blocks["start_s"].to_numpy(), blocks["end_s"].to_numpy()])
    step = np.concatenate([np.ones(len(blocks), int), -np.ones(len(blocks), int)])
    order = np.lexsort((step, t))  # at equal times an end comes before a start
    return int(np.max(np.cumsum(step[order])))


def published_violations(tables, feed, rules) -> dict:
    """Consecutive published trips whose connection breaks the rules, by rule."""
    from wrbus_opt.data.gtfs_block_trips import stop_coordinates
    from wrbus_opt.data.gtfs_infer import connection_slack_s, deadhead_km, trip_ends_from_table

    tt = tables.trips.sort_values(["block_id", "trip_seq"]).set_index("trip_id")
    ends = trip_ends_from_table(tt, stop_coordinates(feed))
    pos = np.arange(len(tt))
    same = tt["block_id"].to_numpy()[1:] == tt["block_id"].to_numpy()[:-1]
    i, j = pos[:-1][same], pos[1:][same]
    km = deadhead_km(ends, i, j, rules)
    gap = ends.start_s[j] - ends.end_s[i]
    slack = connection_slack_s(ends, i, j, km, rules)
    too_long = gap > rules.max_wait_s
    too_short = ~too_long & (slack < rules.min_layover_s)
    return {
        "published_connections": int(len(i)),
        "published_zero_gap_connections": int((gap == 0).sum()),
        "published_over_max_wait": int(too_long.sum()),
        "published_deadhead_slack_short": int(too_short.sum()),
    }


def measure_feed(name: str, zip_path: Path, networkx: bool) -> dict:
    from wrbus_opt.data.build import build_instance
    from wrbus_opt.data.gtfs import build_block_tables, read_feed
    from wrbus_opt.data.gtfs_block_trips import stop_coordinates
    from wrbus_opt.data.gtfs_infer import (
        default_rules,
        feasible_connections,
        infer_blocks,
        trip_ends_from_table,
    )

    rules = default_rules()
    feed = read_feed(zip_path)
    t0 = time.perf_counter()
    pub = build_block_tables(feed, DAY)
    pub_s = time.perf_counter() - t0
    with tempfile.TemporaryDirectory() as tmp:
        folder = without_block_id(zip_path, Path(tmp) / "feed")
        bare = read_feed(folder, require_block_id=False)
        t0 = time.perf_counter()
        inf = build_block_tables(bare, DAY, infer=rules)
        inf_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        build_instance(folder, [WEATHER], DAY, Path(tmp) / "inst", infer_blocks=True)
        cli_s = time.perf_counter() - t0
    ignored = build_block_tables(feed, DAY, infer=rules)
    same = ignored.inferred.block_of.sort_index().equals(inf.inferred.block_of.sort_index())

    usable = inf.trips.set_index("trip_id")  # every trip of the day is usable in these feeds
    ends = trip_ends_from_table(usable, stop_coordinates(bare))
    t0 = time.perf_counter()
    res = infer_blocks(ends, rules)
    solve_s = time.perf_counter() - t0
    tracemalloc.start()  # a second run: tracemalloc slows Python code, so not the timed one
    infer_blocks(ends, rules)
    peak_mb = tracemalloc.get_traced_memory()[1] / 1e6
    tracemalloc.stop()
    t0 = time.perf_counter()
    conn = feasible_connections(ends, rules)
    arcs_s = time.perf_counter() - t0
    rec = {
        "feed": name,
        "service_date": DAY.isoformat(),
        "trips": int(pub.n_active_trips),
        "published_blocks": int(len(pub.blocks)),
        "published": km_stats(pub.blocks),
        "published_deadhead_km": round(float(pub.layovers["deadhead_km"].sum()), 1),
        "published_peak_blocks": peak_blocks(pub.blocks),
        "inferred_peak_blocks": peak_blocks(inf.blocks),
        "inferred_vehicles": int(res.n_blocks),
        "inferred_blocks_built": int(len(inf.blocks)),
        "inferred_single_trip_rejected": int((inf.rejected["kind"] == "single trip").sum()),
        "inferred": km_stats(inf.blocks),
        "inferred_deadhead_km": round(float(res.deadhead_km), 1),
        "inferred_deadhead_km_in_legs": round(float(inf.layovers["deadhead_km"].sum()), 1),
        "connections": int(len(conn)),
        "all_pairs": int(len(ends) * (len(ends) - 1)),
        "connections_s": arcs_s,
        "inference_s": solve_s,
        "inference_peak_mb": round(peak_mb, 1),
        "published_tables_s": pub_s,
        "inferred_tables_s": inf_s,
        "build_instance_s": cli_s,
        "block_id_ignored_gives_same_blocks": bool(same),
        **published_violations(pub, feed, rules),
        "rules": {k: getattr(rules, k) for k in rules.__dataclass_fields__},
    }
    rec["inferred_le_published_plus_violations"] = bool(
        rec["inferred_vehicles"]
        <= rec["published_blocks"] + rec["published_over_max_wait"]
        + rec["published_deadhead_slack_short"]
    )  # fmt: skip
    if networkx:
        t0 = time.perf_counter()
        nx_res = infer_blocks(ends, rules, solver="networkx")
        rec["networkx_inference_s"] = time.perf_counter() - t0
        rec["networkx_same_optimum"] = bool(
            nx_res.n_blocks == res.n_blocks and round(nx_res.deadhead_km, 3)
            == round(res.deadhead_km, 3)
        )  # fmt: skip
    return rec


def main(argv: list[str] | None = None) -> list[dict]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="Kingston only, no networkx")
    ap.add_argument("--no-networkx", action="store_true")
    ap.add_argument("--out", default=str(OUT))
    args = ap.parse_args(argv)
    machine_info = machine()
    date = datetime.now(UTC).isoformat(timespec="seconds")
    names = ("kingston",) if args.quick else tuple(FEEDS)
    out = []
    for name in names:
        r = measure_feed(name, FEEDS[name], networkx=not (args.quick or args.no_networkx))
        print(json.dumps(r), flush=True)
        out.append({
            "name": f"inferred_blocks_{name}", "value": r["inferred_vehicles"], "unit": "blocks",
            "baseline": r["published_blocks"],
            "ratio": r["inferred_vehicles"] / r["published_blocks"],
            "baseline_is": "the feed's published block_id blocking of the same day",
            **r, "machine": machine_info, "date": date,
        })  # fmt: skip
    write_results(args.out, out)
    return out


if __name__ == "__main__":
    main()
