"""One truth per benchmark figure (issue 22): each script's own ``bench/results_<script>.json``
is the record, ``bench/results.json`` is the aggregate ``python -m bench --aggregate`` rebuilds
from them, and every figure the README's speed table quotes is one those files hold.
"""

from __future__ import annotations

import importlib.util
import json
import math
import re
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
BENCH = REPO / "bench"


def _bench_main():
    spec = importlib.util.spec_from_file_location("bench_main", BENCH / "__main__.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules["bench_main"] = module  # dataclasses look their module up
    spec.loader.exec_module(module)
    return module


def test_results_json_is_the_aggregate_of_the_per_script_files():
    bench = _bench_main()
    shipped = json.loads((BENCH / "results.json").read_text(encoding="utf-8"))
    rebuilt = json.loads(json.dumps(bench.aggregate(), default=str))
    assert [e["name"] for e in shipped] == [e["name"] for e in rebuilt], (
        "bench/results.json is stale: run `python -m bench --aggregate`"
    )
    assert shipped == rebuilt


def test_every_script_is_registered_and_writes_where_it_is_told():
    bench = _bench_main()
    registered = {s.file for s in bench.SCRIPTS}
    on_disk = {p.name for p in BENCH.glob("bench_*.py")}
    assert on_disk <= registered, f"not run by python -m bench: {sorted(on_disk - registered)}"
    for s in bench.SCRIPTS:
        source = (BENCH / s.file).read_text(encoding="utf-8")
        assert '"--out"' in source, f"{s.file} has no --out (a quick run would overwrite its record)"
    results = [s.results for s in bench.SCRIPTS]
    assert len(results) == len(set(results)), "two scripts share a results file"
    orphans = {p.name for p in BENCH.glob("results_*.json")} - set(results) - {"results_quick.json"}
    assert not orphans, f"results files no script writes: {sorted(orphans)}"


def test_a_figure_in_two_files_is_refused(tmp_path):
    bench = _bench_main()
    first, second = bench.SCRIPTS[0], bench.SCRIPTS[1]
    record = {"name": "same_figure", "value": 1.0, "unit": "s", "baseline": None, "ratio": None,
              "machine": {"platform": "p", "cpu_count": 2}, "date": "2026-01-01"}  # fmt: skip
    (tmp_path / first.results).write_text(json.dumps([record]), encoding="utf-8")
    (tmp_path / second.results).write_text(json.dumps([record]), encoding="utf-8")
    try:
        bench.aggregate(tmp_path)
    except ValueError as exc:
        assert "same_figure" in str(exc) and first.results in str(exc)
    else:
        raise AssertionError("a figure held by two results files was aggregated")


NUMBER = re.compile(r"(?<![\w.])(\d[\d,]*(?:\.\d+)?(?:e\d+)?)\s*(x|s|GB|MB|us|leg-draws/s)?(?![\w])")


def _numbers(obj) -> list[float]:
    if isinstance(obj, bool):
        return []
    if isinstance(obj, int | float):
        return [float(obj)]
    if isinstance(obj, dict):
        return [x for v in obj.values() for x in _numbers(v)]
    if isinstance(obj, list):
        return [x for v in obj for x in _numbers(v)]
    return []


def _matches(token: str, unit: str | None, values: list[float]) -> bool:
    text = token.replace(",", "")
    quoted = float(text)
    if "e" in text:
        mantissa = text.split("e")[0]
        decimals = len(mantissa.split(".")[1]) if "." in mantissa else 0
        tol = 0.5 * 10 ** (int(text.split("e")[1]) - decimals)
    else:
        decimals = len(text.split(".")[1]) if "." in text else 0
        tol = 0.5 * 10**-decimals
    scales = {"GB": (1e-3, 1 / 1024), "MB": (1.0,), "us": (1.0, 1e6)}.get(unit or "", (1.0,))
    return any(math.isclose(v * k, quoted, abs_tol=tol * 1.0001) for v in values for k in scales)


def test_readme_speed_table_quotes_only_figures_the_results_hold():
    """Each figure with a unit in the README's "## Speed" table is a value of the aggregate
    (at the precision quoted; GB from MB), so a stale or hand-typed number fails here."""
    text = (REPO / "README.md").read_text(encoding="utf-8")
    section = text.split("\n## Speed", 1)[1].split("\n## ", 1)[0]
    rows = [line for line in section.splitlines() if line.startswith("| ") and "---" not in line]
    values = _numbers(json.loads((BENCH / "results.json").read_text(encoding="utf-8")))
    unmatched = []
    for row in rows[1:]:  # the header names no figure
        cells = row.strip("|").split("|")
        for cell in cells[1:4]:  # value, baseline, ratio (the first cell describes the run)
            for token, unit in NUMBER.findall(re.sub(r"\([^)]*\d{4}-\d\d-\d\d[^)]*\)", "", cell)):
                if unit and not _matches(token, unit, values):
                    unmatched.append(f"{token} {unit} in: {cells[0].strip()[:60]}")
    assert not unmatched, "README speed figures no results file holds:\n" + "\n".join(unmatched)
