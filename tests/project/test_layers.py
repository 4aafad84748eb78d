"""The package's layers (issue 23; docs/architecture.md): every import of ``wrbus_opt`` and
``bench`` -- module level, function-local and ``TYPE_CHECKING`` ones alike -- runs from a stage
to the same or an earlier one, and no modules import each other in a circle. No exceptions list.
"""

from __future__ import annotations

import ast
from pathlib import Path

import networkx as nx
import pytest

import wrbus_opt

PACKAGE = Path(wrbus_opt.__file__).parent
REPO = PACKAGE.parent

STAGES = (
    "core", "data", "energy", "scenarios", "simulate", "optimise", "validation", "report", "cli",
    "bench",
)  # fmt: skip
"""The stages in order (docs/architecture.md): a module may import its own stage and earlier ones."""

CORE_MODULES = {"wrbus_opt", "wrbus_opt.errors", "wrbus_opt.io", "wrbus_opt.parameters",
                "wrbus_opt.engine", "wrbus_opt.cost", "wrbus_opt.bus_types"}  # fmt: skip
"""Top-level modules of the core stage: errors, atomic output, the parameter and bus-type
catalogues, the cost arithmetic and the execution layer; every stage may use them."""


def stage_of(module: str) -> str:
    """The stage of a dotted module name: its first sub-package, the core modules, or bench."""
    if module.split(".")[0] != "wrbus_opt":
        return "bench"
    if module in CORE_MODULES:
        return "core"
    if module == "wrbus_opt.instance":
        return "data"  # the data model every stage reads: an instance folder
    parts = module.split(".")
    if len(parts) >= 2 and parts[1] in STAGES:
        return parts[1]
    raise AssertionError(f"{module}: in no stage; add it to docs/architecture.md and here")


def module_name(path: Path) -> str:
    if path.parent == REPO / "bench":
        return f"bench.{path.stem}"
    parts = list(path.relative_to(REPO).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def sources() -> dict[str, Path]:
    files = [*PACKAGE.rglob("*.py"), *(REPO / "bench").glob("*.py")]
    return {module_name(p): p for p in files if "__pycache__" not in p.parts}


def imports_of(path: Path, known: set[str]) -> set[str]:
    """Every ``wrbus_opt`` module ``path`` imports, wherever the import statement stands:
    ``from pkg import name`` imports ``pkg.name`` when that is a module, else ``pkg``."""

    def resolve(name: str) -> str | None:
        while name not in known and "." in name:
            name = name.rsplit(".", 1)[0]
        return name if name in known else None

    found: set[str | None] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            if node.module.split(".")[0] == "wrbus_opt":
                found |= {resolve(f"{node.module}.{a.name}") for a in node.names}
        elif isinstance(node, ast.Import):
            found |= {resolve(a.name) for a in node.names if a.name.split(".")[0] == "wrbus_opt"}
    return {m for m in found if m is not None}


def import_graph() -> nx.DiGraph:
    src = sources()
    known = set(src)
    graph = nx.DiGraph()
    graph.add_nodes_from(known)
    for module, path in src.items():
        for target in imports_of(path, known):
            if target != module and not module.startswith(target + "."):
                graph.add_edge(module, target)
    return graph


def test_every_module_has_a_stage():
    for module in sources():
        assert stage_of(module) in STAGES


def test_no_import_runs_from_a_stage_to_a_later_one():
    graph = import_graph()
    upward = sorted(
        f"{a} ({stage_of(a)}) imports {b} ({stage_of(b)})"
        for a, b in graph.edges
        if STAGES.index(stage_of(b)) > STAGES.index(stage_of(a))
    )
    assert not upward, f"{len(upward)} imports run up the stages:\n" + "\n".join(upward)


def test_no_modules_import_each_other_in_a_circle():
    graph = import_graph()
    circles = [sorted(c) for c in nx.strongly_connected_components(graph) if len(c) > 1]
    assert not circles, "circular imports:\n" + "\n".join(" <-> ".join(c) for c in circles)


@pytest.mark.parametrize(
    ("source", "expected"),
    [
        ("from wrbus_opt.simulate.scoring import task_blocks\n", {"wrbus_opt.simulate.scoring"}),
        ("def f():\n    import wrbus_opt.report.sim_figures as s\n", {"wrbus_opt.report.sim_figures"}),
        ("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n"
         "    from wrbus_opt.optimise import frontier\n", {"wrbus_opt.optimise.frontier"}),
        ("import numpy\nfrom wrbus_opt import errors\n", {"wrbus_opt.errors"}),
    ],
)  # fmt: skip
def test_the_walk_sees_every_kind_of_import(tmp_path, source, expected):
    path = tmp_path / "m.py"
    path.write_text(source, encoding="utf-8")
    assert imports_of(path, set(sources())) == expected


def test_tests_mirror_the_stages():
    """tests/ holds one folder per stage (and ``project/`` for repository-wide checks,
    ``fixtures/`` for data); no test module lies outside them, and pytest's ``pythonpath``
    names every one of them (a test module may import another's helpers)."""
    import tomllib

    tests = REPO / "tests"
    folders = {p.name for p in tests.iterdir() if p.is_dir() and p.name != "__pycache__"}
    assert folders - {"project", "fixtures"} <= set(STAGES), folders
    assert not list(tests.glob("test_*.py")), "a test module outside the stage folders"
    ini = tomllib.loads((REPO / "pyproject.toml").read_text(encoding="utf-8"))
    paths = set(ini["tool"]["pytest"]["ini_options"]["pythonpath"])
    assert paths == {"tests"} | {f"tests/{f}" for f in folders - {"fixtures"}}
