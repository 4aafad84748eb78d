"""Issue 14 "Scale": the 6,600-block frontier (10 alphas, each checked out of sample) in
process, wall time and peak memory, against the previous implementation in the same run.

``wrbus instance replicate INSTANCE --blocks N --seed 7`` (default Durham, 6,600 blocks) is
built in a temporary folder; then ``api.frontier_instance(replica, out_dir=tmp,
winter_cv=False)`` (the defaults of ``wrbus frontier``: 10 alphas, the seed's four fixed
policies and the quantile-padding baseline, all checked on the out-of-sample draws; no winter
check, as issue 6's figure) runs in a fresh process, once with this checkout and once with the
baseline revision (``--baseline-ref``, default :data:`BASELINE_REF`, the commit before this
work, exported with ``git archive``). Each run's wall time and peak RSS (``ru_maxrss`` of its
process) are recorded, with the time in in-sample and out-of-sample scoring tasks (a timing
``map_fn`` around the in-process engine) and the quantile baseline's; ``frontier.csv``,
``fixed_policies.csv`` and ``baselines.csv`` of the two runs are compared byte for byte. The
machine is shared: the 1-minute load average is sampled every 5 s during each run and
recorded (walls grow with it).

Writes ``bench/results_frontier_scale.json`` (``frontier_wall_s_rep<N>_<A>_alphas``,
``frontier_peak_rss_mb_rep<N>``). Usage: ``python bench/bench_frontier_scale.py [--blocks N]
[--no-baseline] [--baseline-ref REV]``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import threading
from datetime import UTC, datetime
from pathlib import Path

from _common import machine, write_results

REPO = Path(__file__).resolve().parents[1]
BASELINE_REF = "3fffa2d46610e9e1eded6e5f6e1788f96f62e417"
"""The revision before issue 14's scale work (main, 2026-12-16)."""
TARGET_S, TARGET_MB = 180.0, 4096.0
COMPARED = ("frontier.csv", "fixed_policies.csv", "baselines.csv")

RUNNER = r"""
import json, resource, sys, time
from pathlib import Path
from wrbus_opt.engine import make_engine
from wrbus_opt.optimise import api
from wrbus_opt.simulate.scoring import engine_map_fn

sys.path.insert(0, sys.argv[3])  # this checkout's bench/: the one TimedMap
from _timing import TimedMap

instance, out = sys.argv[1], Path(sys.argv[2])
with make_engine() as engine:
    timed = TimedMap(engine_map_fn(engine))
    t0 = time.perf_counter()
    try:  # the solve configuration (issue 23)
        from wrbus_opt.optimise.config import SolveConfig
        kwargs = {"config": SolveConfig(alphas=api.DEFAULT_ALPHAS, winter_cv=False)}
    except ImportError:  # a baseline revision from before it
        kwargs = {"winter_cv": False}
    table, plans, fixed = api.frontier_instance(instance, out_dir=out, progress=False,
                                                map_fn=timed, **kwargs)
    wall = time.perf_counter() - t0
seeds = sorted(timed.seconds)
prov = json.loads((out / "frontier.json").read_text())["provenance"]
print("RESULT " + json.dumps({
    "wall_s": wall, "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
    "in_sample_scoring_s": timed.seconds[seeds[0]], "oos_scoring_s": timed.seconds[seeds[-1]],
    "quantile_baseline_s": prov.get("quantile_baseline_seconds"),
    "milp_solve_s": sum(float(p.solve_seconds) for p in plans),
    "statuses": list(table["status"]), "n_alphas": len(plans),
}))
"""


class LoadSampler:
    """The 1-minute load average every ``every_s`` seconds while running (mean, max)."""

    def __init__(self, every_s: float = 5.0) -> None:
        self.every_s, self.samples = every_s, []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        while not self._stop.is_set():
            self.samples.append(os.getloadavg()[0])
            self._stop.wait(self.every_s)

    def __enter__(self) -> LoadSampler:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join()

    def summary(self) -> dict[str, float]:
        s = self.samples or [os.getloadavg()[0]]
        return {"load1_mean": sum(s) / len(s), "load1_max": max(s)}


def run_frontier(code_root: Path, instance: Path, out: Path) -> dict:
    """One frontier in a fresh process importing ``wrbus_opt`` from ``code_root``."""
    env = dict(os.environ, PYTHONPATH=str(code_root))
    with LoadSampler() as load:
        here = str(Path(__file__).resolve().parent)
        res = subprocess.run([sys.executable, "-c", RUNNER, str(instance), str(out), here],
                             cwd=code_root, env=env, capture_output=True, text=True,
                             check=False)  # fmt: skip
    if res.returncode != 0:
        raise RuntimeError(f"frontier run in {code_root} failed:\n{res.stderr[-3000:]}")
    line = next(x for x in res.stdout.splitlines() if x.startswith("RESULT "))
    return {**json.loads(line[len("RESULT ") :]), **load.summary()}


def export_revision(rev: str, dest: Path) -> Path:
    """``git archive`` of ``rev`` unpacked into ``dest`` (its package importable from there)."""
    dest.mkdir(parents=True)
    archive = subprocess.run(["git", "-C", str(REPO), "archive", rev], capture_output=True,
                             check=True).stdout  # fmt: skip
    subprocess.run(["tar", "-x", "-C", str(dest)], input=archive, check=True)
    return dest


def replicate_with(code_root: Path, instance: Path, blocks: int, out: Path) -> Path:
    """``wrbus instance replicate`` (seed 7) run with the ``wrbus_opt`` of ``code_root``."""
    env = dict(os.environ, PYTHONPATH=str(code_root))
    subprocess.run([sys.executable, "-m", "wrbus_opt.cli", "instance", "replicate", str(instance),
                    "--blocks", str(blocks), "--seed", "7", "--out", str(out)], cwd=code_root,
                   env=env, check=True, capture_output=True)  # fmt: skip
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("instance", nargs="?", default=str(REPO / "instances" / "durham"))
    ap.add_argument("--blocks", type=int, default=6600)
    ap.add_argument("--baseline-ref", default=BASELINE_REF)
    ap.add_argument("--no-baseline", action="store_true", help="this checkout only")
    ap.add_argument("--out", default=str(REPO / "bench" / "results_frontier_scale.json"))
    args = ap.parse_args()
    sys.path.insert(0, str(REPO))
    from wrbus_opt.data.replicate import replicate_instance

    with tempfile.TemporaryDirectory(prefix="wrbus-bench-scale-") as tmp:
        t = Path(tmp)
        rep = replicate_instance(Path(args.instance), args.blocks, 7, t / "replica")
        new = run_frontier(REPO, rep, t / "new")
        print(f"this checkout: {new}", flush=True)
        base, same = None, None
        if not args.no_baseline:
            code = export_revision(args.baseline_ref, t / "baseline_code")
            # the baseline writes its own replica (same blocks: the seed fixes the sample), as
            # its catalogue may lack rows this checkout writes into instance.toml
            base_rep = replicate_with(code, Path(args.instance), args.blocks, t / "replica_base")
            base = run_frontier(code, base_rep, t / "base")
            print(f"baseline {args.baseline_ref[:10]}: {base}", flush=True)
            same = {f: (t / "new" / f).read_bytes() == (t / "base" / f).read_bytes()
                    for f in COMPARED}  # fmt: skip
    label = f"rep{args.blocks}"
    common = {"machine": machine(), "date": datetime.now(UTC).isoformat(timespec="seconds"),
              "baseline_is": None if base is None else f"the same frontier with revision "
              f"{args.baseline_ref[:10]} (git archive), same run, fresh process",
              "outputs_identical": same, "engine": "in-process (one thread per CPU)",
              "winter_cv": False}  # fmt: skip
    records = [
        {"name": f"frontier_wall_s_{label}_{new['n_alphas']}_alphas", "value": new["wall_s"],
         "unit": "s", "baseline": None if base is None else base["wall_s"],
         "ratio": None if base is None else base["wall_s"] / new["wall_s"],
         "target_s": TARGET_S, "meets_target": new["wall_s"] < TARGET_S,
         "this": new, "baseline_run": base, **common},
        {"name": f"frontier_peak_rss_mb_{label}", "value": new["peak_rss_mb"], "unit": "MB",
         "baseline": None if base is None else base["peak_rss_mb"],
         "ratio": None if base is None else base["peak_rss_mb"] / new["peak_rss_mb"],
         "target_mb": TARGET_MB, "meets_target": new["peak_rss_mb"] < TARGET_MB,
         "note": "ru_maxrss of the frontier's process", **common},
    ]  # fmt: skip
    write_results(args.out, records)
    print(json.dumps(records, indent=2))


if __name__ == "__main__":
    main()
