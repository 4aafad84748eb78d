"""The known-optima oracle (``wrbus_opt.validation.oracle``, ``wrbus_opt.validation.known_optima``)
shares no code with the optimiser: nothing it runs imports ``wrbus_opt.optimise``
(formulations/validation.md). Checked two ways:

* statically: every import the oracle's modules may run, followed transitively through the
  package (function-local imports and ``TYPE_CHECKING`` blocks included, with every package
  ``__init__`` an import runs), at the granularity of top-level names: ``from M import f``
  follows M's top level and ``f``'s body (and the names of M that ``f`` refers to), not the
  bodies of M's other functions;
* at run time: a fresh interpreter imports the oracle and derives the known optima of a
  3-block validation instance (kingston-3 copy) with the physics model, then lists
  ``sys.modules``.
"""

from __future__ import annotations

import ast
import os
import shutil
import subprocess
import sys
from pathlib import Path

import wrbus_opt

PACKAGE = Path(wrbus_opt.__file__).parent
REPO = PACKAGE.parent
ORACLE = ("wrbus_opt.validation.oracle", "wrbus_opt.validation.known_optima")
FORBIDDEN = "wrbus_opt.optimise"


def module_file(name: str) -> Path | None:
    """The source file of package module ``name`` (None: not a module of the package)."""
    parts = name.split(".")
    if parts[0] != "wrbus_opt":
        return None
    base = PACKAGE.joinpath(*parts[1:])
    for p in (base.with_suffix(".py"), base / "__init__.py"):
        if p.is_file():
            return p
    return None


Use = tuple[str, str | None]
"""``(module, top-level name)`` of the package reached; name None: the whole module."""


class Module:
    """One parsed module: its top-level names and what each of them (and its top level) uses."""

    def __init__(self, name: str, path: Path) -> None:
        self.name, self.path = name, path
        self.package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        self.tree = ast.parse(path.read_text())
        self.symbols: dict[str, ast.AST] = {}
        for node in self.tree.body:
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
                self.symbols[node.name] = node

    def _resolve(self, node: ast.ImportFrom) -> str:
        if not node.level:
            return node.module or ""
        parts = self.package.split(".")
        base = parts[: len(parts) - node.level + 1]
        return ".".join([*base, node.module] if node.module else base)

    def _imports(self, nodes: list[ast.AST]) -> set[Use]:
        out: set[Use] = set()
        for node in nodes:
            if isinstance(node, ast.Import):
                out |= {(a.name, None) for a in node.names}
            elif isinstance(node, ast.ImportFrom):
                mod = self._resolve(node)
                for a in node.names:
                    sub = f"{mod}.{a.name}"
                    out.add((sub, None) if module_file(sub) else (mod, a.name))
        return out

    def top_level(self) -> set[Use]:
        """What importing the module runs: imports outside function bodies (``TYPE_CHECKING``
        blocks and class bodies included)."""
        nodes: list[ast.AST] = []
        todo = list(self.tree.body)
        while todo:
            node = todo.pop()
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                continue
            nodes.append(node)
            todo.extend(ast.iter_child_nodes(node))
        return self._imports(nodes)

    def uses_of(self, symbol: str | None) -> set[Use]:
        """What calling or using ``symbol`` (None: every name) may import: every import in its
        body (function-local ones included) and the same-module names it refers to."""
        names = list(self.symbols) if symbol is None else [symbol]
        out: set[Use] = set()
        for name in names:
            node = self.symbols.get(name)
            if node is None:  # a constant, or a name the module imported (its top level)
                continue
            body = list(ast.walk(node))
            out |= self._imports(body)
            out |= {(self.name, n.id) for n in body
                    if isinstance(n, ast.Name) and n.id in self.symbols and n.id != name}  # fmt: skip
        return out


def closure(roots: tuple[str, ...]) -> dict[str, Use]:
    """``{module: the use that first reached it}`` of every package module that running any
    name of ``roots`` may import: each reached module's top level and its parent packages'
    ``__init__``, and the bodies of the names used (``from M import f`` reaches ``f``'s body,
    ``import M`` every name of M)."""
    parsed: dict[str, Module] = {}
    reached: dict[str, Use] = {}
    done: set[Use] = set()
    todo: list[tuple[Use, Use]] = [((r, None), ("<root>", None)) for r in roots]
    while todo:
        use, by = todo.pop()
        if use in done:
            continue
        done.add(use)
        mod, symbol = use
        parts = mod.split(".")
        for i in range(1, len(parts) + 1):  # importing a.b.c runs a, a.b and a.b.c
            name = ".".join(parts[:i])
            path = module_file(name)
            if path is None:
                continue
            if name not in parsed:
                parsed[name] = Module(name, path)
                reached[name] = by
                todo += [(u, (name, None)) for u in parsed[name].top_level()]
        if module_file(mod) is not None:
            todo += [(u, use) for u in parsed[mod].uses_of(symbol)]
    return reached


def test_the_static_walk_finds_function_local_and_transitive_imports():
    """The walker can fail: it follows imports inside functions, transitively (the replay
    reaches the optimiser's scorer only through function-local imports), and the CLI reaches
    both the optimiser and the oracle."""
    reach = closure(("wrbus_opt.simulate.plan_check",))
    assert "wrbus_opt.simulate.oos" in reach  # imported inside replay_out_of_sample only
    assert "wrbus_opt.simulate.scoring" in reach  # and oos imports it inside functions
    reach = closure(("wrbus_opt.cli",))
    assert {"wrbus_opt.optimise.api", "wrbus_opt.validation.oracle"} <= set(reach)


def test_oracle_imports_nothing_from_optimise_statically():
    reach = closure(ORACLE)
    assert "wrbus_opt.simulate.kernel" in reach and "wrbus_opt.scenarios.trip_draws" in reach
    bad = {m: by for m, by in reach.items() if m == FORBIDDEN or m.startswith(FORBIDDEN + ".")}
    assert not bad, f"oracle reaches the optimiser: {bad}"


def test_oracle_run_loads_no_optimise_module(tmp_path):
    inst = tmp_path / "kingston-3"
    shutil.copytree(REPO / "instances" / "validation" / "kingston-3", inst)
    code = (
        "import sys\n"
        "import wrbus_opt.validation.oracle, wrbus_opt.validation.known_optima as ko\n"
        "after_import = sorted(m for m in sys.modules if m.startswith('wrbus_opt.optimise'))\n"
        f"table = ko.write_known_optima({str(inst)!r}, 'physics', (0.0, 0.2))\n"
        "assert len(table) == 6, table\n"
        "after_run = sorted(m for m in sys.modules if m.startswith('wrbus_opt.optimise'))\n"
        "print(after_import, after_run, 'wrbus_opt.simulate.kernel' in sys.modules)\n"
    )
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                         cwd=tmp_path, timeout=600)  # fmt: skip
    assert run.returncode == 0, run.stderr
    assert run.stdout.split() == ["[]", "[]", "True"], run.stdout
    assert (inst / "known_optima.csv").is_file()
