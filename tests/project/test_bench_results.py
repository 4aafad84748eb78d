"""One truth per benchmark figure (issue 22): each script's own ``bench/results_<script>.json``
is the record, ``bench/results.json`` is the aggregate ``python -m bench --aggregate`` rebuilds
from them, and every figure the tables of a bench page of ``docs/results/`` (among them the speed
table, ``docs/results/speed.md``) quote is one those files hold.
"""

from __future__ import annotations

import importlib.util
import json
import math
import re
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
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


DOCS = REPO / "docs" / "results"
MARKER = re.compile(r"<!-- figures: (?P<figures>.+?) -->")
"""The first line of every ``docs/results/*.md`` page: which commands or bench scripts print its
figures. ``<!-- figures: bench SCRIPT [SCRIPT ...] -->`` makes it a bench page: every number in
its tables is a value of those scripts' results files."""

NUMBER = re.compile(
    r"(?<![\w.])(\d[\d,]*(?:\.\d+)?(?:e-?\d+)?)\s*(x|s|GB|MB|M|us|min|%|leg-draws/s)?(?![\w])"
)
SCALES = {"GB": (1e-3, 1 / 1024), "M": (1e-6,), "us": (1.0, 1e6), "min": (1 / 60,), "%": (100.0, 1.0)}
"""How a quoted unit relates to the JSON's: GB from MB, M(illions) from counts, us from s,
min from s, per cent from a share."""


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
    """``token`` (as quoted, with its precision) is one of ``values`` rounded to that precision,
    in the quoted unit."""
    text = token.replace(",", "")
    quoted = float(text)
    if "e" in text:
        mantissa = text.split("e")[0]
        decimals = len(mantissa.split(".")[1]) if "." in mantissa else 0
        tol = 0.5 * 10 ** (int(text.split("e")[1]) - decimals)
    else:
        decimals = len(text.split(".")[1]) if "." in text else 0
        tol = 0.5 * 10**-decimals
    scales = SCALES.get(unit or "", (1.0,))
    return any(math.isclose(v * k, quoted, abs_tol=tol * 1.0001) for v in values for k in scales)


def _cells(row: str) -> list[str]:
    return [c.strip() for c in re.split(r"(?<!\\)\|", row.strip().strip("|"))]


def unquoted_figures(text: str, values: list[float]) -> list[str]:
    """The numbers of ``text``'s table rows that no value of ``values`` matches. The header row of
    each table names no figure; in the other rows the first cell describes the run and a column
    headed ``target`` holds the promise, not a measurement; every other number, with or without a
    unit, must be a value (a parenthesis holding a date is a date, not a figure)."""
    lines = text.splitlines()
    unmatched = []
    header: list[str] = []
    for i, line in enumerate(lines):
        if not line.startswith("|"):
            header = []
            continue
        if re.fullmatch(r"\|[\s:|-]+\|?", line.strip()):
            continue
        if i + 1 < len(lines) and re.fullmatch(r"\|[\s:|-]+\|?", lines[i + 1].strip()):
            header = [c.lower() for c in _cells(line)]
            continue
        cells = _cells(line)
        for j, cell in enumerate(cells[1:], start=1):
            if j < len(header) and header[j] == "target":
                continue
            for token, unit in NUMBER.findall(re.sub(r"\([^)]*\d{4}-\d\d-\d\d[^)]*\)", "", cell)):
                if not _matches(token, unit, values):
                    unmatched.append(f"{token}{' ' + unit if unit else ''} in: {cells[0][:60]}")
    return unmatched


def _pages() -> dict[str, tuple[str, str]]:
    """``{page name: (its figures marker, its text)}`` of every docs/results page."""
    out = {}
    for page in sorted(DOCS.glob("*.md")):
        text = page.read_text(encoding="utf-8")
        m = MARKER.fullmatch(text.split("\n", 1)[0])
        out[page.name] = (m.group("figures") if m else "", text)
    return out


def bench_pages() -> dict[str, tuple[list[str], str]]:
    """``{page: (bench script names, text)}`` of the pages that declare themselves bench pages."""
    return {name: (figures.split()[1:], text) for name, (figures, text) in _pages().items()
            if figures.split()[:1] == ["bench"]}  # fmt: skip


def test_every_results_page_says_what_prints_its_figures():
    pages = _pages()
    assert "speed.md" in bench_pages(), "docs/results/speed.md is no longer checked as a bench page"
    unmarked = [name for name, (figures, _) in pages.items() if not figures]
    assert not unmarked, f"docs/results pages without a first-line <!-- figures: ... -->: {unmarked}"
    registered = {s.name for s in _bench_main().SCRIPTS}
    for name, (scripts, _) in bench_pages().items():
        assert scripts, f"{name}: a bench page names the scripts whose figures it quotes"
        unknown = sorted(set(scripts) - registered)
        assert not unknown, f"{name}: not scripts of python -m bench: {unknown}"


def test_bench_pages_quote_only_figures_the_results_hold():
    """Each number in the tables of a bench page (docs/results/*.md whose first line is
    ``<!-- figures: bench SCRIPT ... -->``) is a value of those scripts' entries in the aggregate,
    at the precision quoted (GB from MB, % from a share), so a stale or hand-typed number fails."""
    entries = json.loads((BENCH / "results.json").read_text(encoding="utf-8"))
    unmatched = []
    for name, (scripts, text) in bench_pages().items():
        values = _numbers([e for e in entries if e.get("script") in scripts])
        unmatched += [f"docs/results/{name}: {u}" for u in unquoted_figures(text, values)]
    assert not unmatched, "bench figures no results file holds:\n" + "\n".join(unmatched)


def test_the_figure_checker_can_fail():
    page = ("| figure | value | baseline | target |\n|---|---|---|---|\n"
            "| kernel 12 blocks (`bench_x.py`, 2026-12-13) | 1.21e8 leg-draws/s | 4.7e5 | >= 1e8 |\n"
            "| frontier | 20.6 s, 0.88 GB, gap 0.92 % | 2.3 M pairs (run 2026-12-16) | < 3 min |\n")  # fmt: skip
    values = [120565643.8, 467640.4, 20.575, 879.4, 0.009185, 2266530.0]
    assert unquoted_figures(page, values) == []  # first cell, target and dated parentheses skipped
    stale = page.replace("20.6 s", "19.4 s").replace("4.7e5", "4.8e5")
    assert unquoted_figures(stale, values) == ["4.8e5 in: kernel 12 blocks (`bench_x.py`, 2026-12-13)",
                                               "19.4 s in: frontier"]  # fmt: skip
    assert unquoted_figures(page.replace("0.88 GB", "0.9 GB"), values) == []  # rounding is fine
    assert unquoted_figures(page.replace("0.92 %", "0.93 %"), values) == ["0.93 % in: frontier"]
