"""``python -m bench``: every figure the project promises, each against its baseline in the run.

Runs the benchmark scripts one after another, each in its own process (so one's memory and
threads never disturb the next one's timing). Each script writes its own file,
``bench/results_<script>.json``: that file is the figure's one record. ``bench/results.json`` is
only an aggregate, rebuilt from those files after every run (``--aggregate`` rebuilds it without
running anything): a list of entries with ``name, value, unit, baseline, ratio, machine
{platform, cpu_count}, date`` (plus each script's own details, ``source`` and ``script``). A figure
name held by two files is an error. ``--quick`` runs a fast subset (smaller sizes) into
``bench/results_quick.json`` and leaves every per-script file alone; ``--only`` picks scripts by
name. A script that fails gets an entry ``<script>_failed`` in the aggregate and the exit status
is 1.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

BENCH = Path(__file__).resolve().parent
REPO = BENCH.parent
KEYS = ("name", "value", "unit", "baseline", "ratio", "machine", "date")


@dataclass(frozen=True)
class Script:
    """One benchmark script: file, the JSON it writes, and its full / quick arguments."""

    name: str
    file: str
    results: str
    full: tuple[str, ...] = ()
    quick: tuple[str, ...] | None = ()
    """Arguments of the quick run; None = not part of ``--quick``."""


SCRIPTS = (
    Script("kernel", "bench_kernel.py", "results_kernel.json", (), ("--draws", "40", "--repeat", "2")),
    Script("leg_energy", "bench_leg_energy.py", "results_leg_energy.json", (), ("--repeat", "1")),
    Script("scenarios", "bench_scenarios.py", "results_scenarios.json", (),
           ("--days", "2", "--draws", "20", "--oos-draws", "100")),
    Script("build", "bench_build.py", "results_build.json", (), ("--quick",)),
    Script("menu_vs_extensive", "bench_menu_vs_extensive.py", "results_menu_vs_extensive.json",
           (), ("--quick",)),
    Script("dask", "bench_dask.py", "results_dask.json", (),
           ("--blocks", "300", "--days", "4", "--draws", "60")),
    Script("frontier", "bench_frontier.py", "results_frontier.json", (), ("--quick",)),
    Script("frontier_scale", "bench_frontier_scale.py", "results_frontier_scale.json", (),
           None),
    Script("winter_cv", "bench_winter_cv.py", "results_winter_cv.json", (), ("--quick",)),
    Script("hard_risk", "bench_hard_risk.py", "results_hard_risk.json", (), None),
    Script("policy", "bench_policy.py", "results_policy.json", (), ("--quick",)),
    Script("trip_draws", "bench_trip_draws.py", "results_trip_draws.json", (), ("--quick",)),
    Script("infer_blocks", "bench_infer_blocks.py", "results_infer_blocks.json", (), ("--quick",)),
    Script("spares", "bench_spares.py", "results_spares.json", ("--time-limit", "300"), None),
    Script("frontier_workers2", "bench_frontier.py", "results_frontier_scale_workers2.json",
           ("--replicate", "6600", "--workers", "2"), None),
)  # fmt: skip


def machine() -> dict:
    """The machine record shared by every script (``bench/_common.py``)."""
    sys.path.insert(0, str(BENCH))
    from _common import machine as common_machine

    return common_machine()


def _accepts(path: Path, flag: str) -> bool:
    """Whether the script's ``--help`` lists ``flag`` (bench_frontier.py may not have --quick)."""
    res = subprocess.run(
        [sys.executable, str(path), "--help"], capture_output=True, text=True, cwd=REPO,
        timeout=120, check=False,
    )  # fmt: skip
    return flag in res.stdout


def normalise(rec: dict, source: str) -> dict:
    """An entry with the common keys first (``machine`` as {platform, cpu_count})."""
    out = {k: rec.get(k) for k in KEYS}
    if out["ratio"] is None and out["baseline"] and out["value"] is not None:
        out["ratio"] = out["value"] / out["baseline"]
    if not isinstance(rec.get("machine"), dict):
        out["machine"] = machine()
        if rec.get("machine") is not None:
            out["machine_detail"] = rec["machine"]
    out["date"] = rec.get("date") or datetime.now(UTC).isoformat(timespec="seconds")
    out["source"] = source
    out.update({k: v for k, v in rec.items() if k not in out})
    return out


def run_script(s: Script, quick: bool, out_dir: Path) -> list[dict]:
    """Run one script in a subprocess; its records (a ``_failed`` entry when it fails)."""
    path = BENCH / s.file
    args = list(s.quick if quick else s.full)
    if quick and "--quick" in args and not _accepts(path, "--quick"):
        print(f"== {s.name}: {s.file} has no --quick, skipped in a quick run", flush=True)
        return []
    target = out_dir / s.results
    args += ["--out", str(target)]  # every script takes --out (tests/project/test_bench_results.py)
    env = dict(
        os.environ, PYTHONPATH=os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")])
    )
    print(f"== {s.name}: {s.file} {' '.join(args)}", flush=True)
    t0 = time.perf_counter()
    res = subprocess.run(
        [sys.executable, str(path), *args], cwd=REPO, env=env, capture_output=True, text=True,
        check=False,
    )  # fmt: skip
    seconds = time.perf_counter() - t0
    if res.returncode != 0 or not target.is_file():
        tail = (res.stderr or res.stdout)[-2000:]
        print(f"   FAILED after {seconds:.0f} s:\n{tail}", flush=True)
        return [{**normalise({"name": f"{s.name}_failed", "value": None, "unit": None,
                              "baseline": None, "ratio": None, "error": tail}, s.file),
                 "script": s.name}]  # fmt: skip
    records = read_records(target)
    print(f"   {len(records)} figures in {seconds:.0f} s", flush=True)
    return [{**normalise(r, s.file), "script": s.name} for r in records]


def read_records(path: Path) -> list[dict]:
    """The records of one script's results file (a list, or one record)."""
    records = json.loads(path.read_text(encoding="utf-8"))
    return [records] if isinstance(records, dict) else list(records)


def aggregate(bench: Path = BENCH) -> list[dict]:
    """``results.json``'s entries: every registered script's own results file, in script order.

    Raises ``ValueError`` when two files hold a figure of the same name (two truths).
    """
    entries: list[dict] = []
    seen: dict[str, str] = {}
    for s in SCRIPTS:
        path = bench / s.results
        if not path.is_file():
            continue
        for rec in read_records(path):
            name = rec["name"]
            if name in seen:
                raise ValueError(f"figure {name!r} is in both {seen[name]} and {s.results}")
            seen[name] = s.results
            entries.append({**normalise(rec, s.file), "script": s.name, "results_file": s.results})
    return entries


def write_json(path: Path, entries: list[dict]) -> None:
    tmp_out = path.with_name(path.name + ".tmp")
    tmp_out.write_text(json.dumps(entries, indent=2, default=str) + "\n", encoding="utf-8")
    os.replace(tmp_out, path)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench", description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fast subset (smaller sizes)")
    ap.add_argument(
        "--only", help="comma-separated script names: " + ",".join(s.name for s in SCRIPTS)
    )
    ap.add_argument(
        "--aggregate", action="store_true",
        help="rebuild bench/results.json from the per-script files; run nothing",
    )  # fmt: skip
    ap.add_argument(
        "--out", help="aggregate file (default bench/results.json, quick: results_quick.json)"
    )
    args = ap.parse_args(argv)
    wanted = set(args.only.split(",")) if args.only else {s.name for s in SCRIPTS}
    unknown = wanted - {s.name for s in SCRIPTS}
    if unknown:
        ap.error(f"unknown benchmark(s) {sorted(unknown)}")
    out_path = (
        Path(args.out)
        if args.out
        else BENCH / ("results_quick.json" if args.quick else "results.json")
    )
    failed: list[dict] = []
    quick_entries: list[dict] = []
    if not args.aggregate:
        with tempfile.TemporaryDirectory(prefix="wrbus-bench-") as tmp:
            for s in SCRIPTS:
                if s.name not in wanted or (args.quick and s.quick is None):
                    continue
                if not (BENCH / s.file).is_file():
                    print(f"== {s.name}: {s.file} not present, skipped", flush=True)
                    continue
                out_dir = Path(tmp) if args.quick else BENCH
                got = run_script(s, args.quick, out_dir)
                failed += [e for e in got if e["name"].endswith("_failed")]
                quick_entries += got
    entries = quick_entries if args.quick else aggregate() + failed
    write_json(out_path, entries)
    print(f"{'name':<48}{'value':>14} {'unit':<12}{'baseline':>14}{'ratio':>10}")
    for e in entries:
        v, b, r = e["value"], e["baseline"], e["ratio"]
        print(f"{e['name']:<48}{_fmt(v):>14} {str(e['unit'] or ''):<12}{_fmt(b):>14}{_fmt(r):>10}")
    print(f"wrote {out_path}")
    return 1 if failed else 0


def _fmt(v: object) -> str:
    if isinstance(v, int | float):
        return f"{v:.4g}"
    return "-" if v is None else str(v)


if __name__ == "__main__":
    sys.exit(main())
