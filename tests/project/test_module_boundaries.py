"""Module boundaries of the package (issue 15): no module of ``wrbus_opt`` or ``bench`` imports
another module's underscore names, and no module of ``wrbus_opt`` is longer than
:data:`MAX_LINES` lines (one concern per module)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import wrbus_opt

PACKAGE = Path(wrbus_opt.__file__).parent
BENCH = PACKAGE.parent / "bench"
MAX_LINES = 500

#: Modules allowed over :data:`MAX_LINES`, ``relative path -> reason``. Empty: every module of
#: the package is under the limit; a new entry needs its reason here.
LONG_MODULE_ALLOW_LIST: dict[str, str] = {}


def _private(name: str) -> bool:
    """An underscore name that is not a dunder (``__future__``, ``__version__`` are public)."""
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def underscore_imports(source: str, label: str) -> list[str]:
    """``label: module.name`` of every import of another module's underscore name in ``source``.

    Flags ``from X import _name``, ``from X._y import name`` and ``import X._y`` (any dotted
    component after the first that is an underscore name). The first component is the
    top-level package or script module (``bench/_common.py`` is imported as ``_common``, a
    module of its own, not a private name of another module).
    """
    bad = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.ImportFrom):
            parts = (node.module or "").split(".")
            if node.level == 0:
                parts = parts[1:]
            if any(_private(p) for p in parts if p):
                bad.append(f"{label}: {node.module}")
            bad += [f"{label}: {node.module}.{a.name}" for a in node.names if _private(a.name)]
        elif isinstance(node, ast.Import):
            bad += [
                f"{label}: {a.name}" for a in node.names
                if any(_private(p) for p in a.name.split(".")[1:])
            ]  # fmt: skip
    return bad


def modules(root: Path) -> list[Path]:
    return sorted(p for p in root.rglob("*.py") if "__pycache__" not in p.parts)


def test_checker_flags_underscore_imports():
    src = (
        "from __future__ import annotations\n"
        "import numpy as np\n"
        "from wrbus_opt.io import write_with, _private_helper\n"
        "from wrbus_opt._internal import thing\n"
        "import wrbus_opt.simulate._hidden\n"
        "from . import _sibling\n"
        "from _common import machine\n"
        "from wrbus_opt import __version__\n"
        "def f():\n"
        "    from wrbus_opt.energy.sciml.ensemble import _late\n"
    )
    assert underscore_imports(src, "m") == [
        "m: wrbus_opt.io._private_helper",
        "m: wrbus_opt._internal",
        "m: wrbus_opt.simulate._hidden",
        "m: None._sibling",
        "m: wrbus_opt.energy.sciml.ensemble._late",
    ]


def test_no_module_imports_another_modules_underscore_names():
    files = modules(PACKAGE) + modules(BENCH)
    assert len(files) > 100
    bad = []
    for path in files:
        label = str(path.relative_to(PACKAGE.parent))
        bad += underscore_imports(path.read_text(encoding="utf-8"), label)
    assert bad == []


def test_every_module_is_at_most_500_lines():
    files = modules(PACKAGE)
    assert len(files) > 100
    lengths = {
        str(p.relative_to(PACKAGE.parent)): len(p.read_text(encoding="utf-8").splitlines())
        for p in files
    }
    assert set(LONG_MODULE_ALLOW_LIST) <= set(lengths), "allow-list names a missing module"
    too_long = {p: n for p, n in lengths.items() if n > MAX_LINES}
    assert sorted(too_long) == sorted(LONG_MODULE_ALLOW_LIST), too_long


@pytest.mark.parametrize(
    "module",
    [
        "wrbus_opt/energy/sciml/ensemble.py",
        "wrbus_opt/energy/validation/validate.py",
        "wrbus_opt/data/gtfs_blocks.py",
        "wrbus_opt/energy/energyplus/idf.py",
        "wrbus_opt/simulate/kernel.py",
        "wrbus_opt/energy/energyplus/epw.py",
    ],
)
def test_split_modules_stay_under_450_lines(module):
    """The modules split by issue 15 (each was 540-776 lines) keep their ~450-line target."""
    assert len((PACKAGE.parent / module).read_text(encoding="utf-8").splitlines()) <= 450


def matplotlib_imports(source: str, label: str) -> list[str]:
    """``label`` once per import of matplotlib (any submodule) in ``source``."""
    bad = []
    for node in ast.walk(ast.parse(source)):
        names = [node.module or ""] if isinstance(node, ast.ImportFrom) else (
            [a.name for a in node.names] if isinstance(node, ast.Import) else [])  # fmt: skip
        bad += [f"{label}: {n}" for n in names if n.split(".")[0] == "matplotlib"]
    return bad


def test_checker_flags_matplotlib_imports():
    src = "import numpy\nimport matplotlib.pyplot as plt\nfrom matplotlib import colors\n"
    assert matplotlib_imports(src, "m") == ["m: matplotlib.pyplot", "m: matplotlib"]


def test_report_owns_every_figure():
    """Only ``wrbus_opt/report/`` draws (imports matplotlib); others call its functions."""
    bad = []
    for path in modules(PACKAGE):
        rel = path.relative_to(PACKAGE)
        if rel.parts[0] != "report":
            bad += matplotlib_imports(path.read_text(encoding="utf-8"), str(rel))
    assert not bad, bad


COMPONENTS = {"Var", "Constraint", "Objective", "Expression", "Param", "Set", "RangeSet"}


def component_calls(source: str, label: str) -> list[str]:
    """``label: pyo.<Component>`` for every Pyomo component constructed in ``source``."""
    return [f"{label}: pyo.{n.func.attr}" for n in ast.walk(ast.parse(source))
            if isinstance(n, ast.Call) and isinstance(n.func, ast.Attribute)
            and n.func.attr in COMPONENTS and isinstance(n.func.value, ast.Name)
            and n.func.value.id == "pyo"]  # fmt: skip


def test_checker_flags_component_calls():
    src = "import pyomo.environ as pyo\nm.x = pyo.Var(m.B)\ny = pyo.value(m.x)\n"
    assert component_calls(src, "m") == ["m: pyo.Var"]


def test_formulation_blocks_live_in_optimise_model():
    """Every Pyomo component is added by a block of ``wrbus_opt/optimise/model/`` (the
    formulations/*.md names); solving, plans and data modules build none."""
    bad = []
    for path in modules(PACKAGE):
        rel = path.relative_to(PACKAGE)
        if rel.parts[:2] != ("optimise", "model"):
            bad += component_calls(path.read_text(encoding="utf-8"), str(rel))
    assert not bad, bad
    assert component_calls((PACKAGE / "optimise/model/menu_model.py").read_text(), "m")
