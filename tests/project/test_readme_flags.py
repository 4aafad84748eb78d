"""The README's "## Commands" table against the real parser (``wrbus_opt.cli.build_parser``).

Every ``--flag`` a row gives for a command is an option of that subcommand's parser (flags are a
contract: a documented flag that no longer parses is a break), and every option a subcommand's
parser has is documented: in the README row of that command, or in its ``--help`` (a non-empty
help string). What each flag changes is tested where its job is (tests/cli/test_cli_flags.py and
the module tests); here only the contract between the text and the parser. The same contract
holds for the commands a ``docs/results`` page names as printing its figures, and every relative
link of the README and ``docs/`` resolves.
"""

from __future__ import annotations

import argparse
import re
from pathlib import Path

import pytest

from wrbus_opt.cli import build_parser

README = Path(__file__).resolve().parents[2] / "README.md"
FLAG = re.compile(r"--[a-z][a-z0-9-]*")
SPAN = re.compile(r"`(wrbus [^`]+)`")


def commands_table(text: str) -> list[str]:
    """The first cell of every row of the table under ``## Commands``."""
    section = text.split("\n## Commands\n", 1)[1].split("\n## ", 1)[0]
    rows = [ln for ln in section.splitlines() if ln.startswith("| `wrbus")]
    assert rows, "no command rows found under ## Commands"
    # a cell ends at the first unescaped "|" after the first one
    return [re.split(r"(?<!\\)\|", row[1:], maxsplit=1)[0] for row in rows]


def subparsers(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    return {}


def resolve(span: str) -> list[tuple[str, argparse.ArgumentParser]]:
    """``[(command path, parser)]`` named by a code span ``wrbus a\\|b sub ...``."""
    found = [("", build_parser())]
    for token in span.split()[1:]:
        alternatives = token.split("\\|")
        nxt = []
        for path, p in found:
            subs = subparsers(p)
            nxt += [(f"{path} {a}".strip(), subs[a]) for a in alternatives if a in subs]
        if not nxt:
            break
        found = nxt
    return found


def documented(text: str) -> list[tuple[str, argparse.ArgumentParser, set[str]]]:
    """``(command, parser, flags of its README rows)`` of every command the table names."""
    out: dict[str, tuple[argparse.ArgumentParser, set[str]]] = {}
    for cell in commands_table(text):
        for span in SPAN.findall(cell):
            flags = set(FLAG.findall(span))
            for path, parser in resolve(span):
                assert path, f"README names no known command: {span!r}"
                out.setdefault(path, (parser, set()))[1].update(flags)
    return [(path, p, flags) for path, (p, flags) in sorted(out.items())]


def options(parser: argparse.ArgumentParser) -> dict[str, argparse.Action]:
    return {s: a for a in parser._actions for s in a.option_strings if s.startswith("--")}


def leaves(parser: argparse.ArgumentParser, path: str = "") -> list[tuple[str, argparse.ArgumentParser]]:
    subs = subparsers(parser)
    if not subs:
        return [(path, parser)]
    return [leaf for name, p in subs.items() for leaf in leaves(p, f"{path} {name}".strip())]


DOCUMENTED = documented(README.read_text(encoding="utf-8"))


def test_the_table_is_read():
    names = {path for path, _, _ in DOCUMENTED}
    assert {"instance build", "solve", "frontier", "simulate", "benchmark", "validate-solver",
            "energy calibrate", "instance slice", "instance known-optima", "report"} <= names
    flags = {path: f for path, _, f in DOCUMENTED}
    assert {"--joint-formulation", "--solver", "--days", "--one-bus-type", "--scheduler",
            "--cache"} <= flags["solve"]  # rows naming several commands reach each
    assert "--cache" in flags["benchmark"] and "--derive-optima" in flags["validate-solver"]


@pytest.mark.parametrize("path,parser,flags", DOCUMENTED, ids=[d[0] for d in DOCUMENTED])
def test_every_readme_flag_is_parsed(path, parser, flags):
    known = options(parser)
    missing = sorted(f for f in flags if f not in known)
    assert not missing, f"README gives `wrbus {path}` flags its parser does not know: {missing}"


def test_the_checker_can_fail():
    """A row with a flag the parser lacks, and one naming two commands, read as such."""
    text = ("# x\n\n## Commands\n\n| command | does |\n|---|---|\n"
            "| `wrbus solve\\|frontier [DIR] --alpha A [--no-such-flag N]` | x \\| y |\n"
            "| `wrbus instance slice SRC --blocks B` (= `wrbus validate-solver --cases C`) | z |\n"
            "\n## Next\n")  # fmt: skip
    got = {path: (p, flags) for path, p, flags in documented(text)}
    assert set(got) == {"solve", "frontier", "instance slice", "validate-solver"}
    assert got["solve"][1] == got["frontier"][1] == {"--alpha", "--no-such-flag"}
    assert "--no-such-flag" not in options(got["solve"][0])
    assert "--alpha" not in options(got["frontier"][0])  # frontier has --alphas only
    assert got["validate-solver"][1] == {"--cases"} and got["instance slice"][1] == {"--blocks"}


@pytest.mark.parametrize("path,parser", leaves(build_parser()),
                         ids=[p for p, _ in leaves(build_parser())])  # fmt: skip
def test_every_parsed_flag_is_documented(path, parser):
    readme = next((f for p, _, f in DOCUMENTED if p == path), set())
    undocumented = sorted(
        flag for flag, a in options(parser).items()
        if flag not in readme and a.help in (None, "", argparse.SUPPRESS)
        and flag not in ("--help",)
    )  # fmt: skip
    assert not undocumented, f"`wrbus {path}` flags in neither the README nor --help: {undocumented}"


DOCS = README.parent / "docs"
MARKER = re.compile(r"<!-- figures: (?P<figures>.+?) -->")


def results_page_commands() -> list[tuple[str, str]]:
    """``(page, command)`` of every ``wrbus`` command a docs/results page's first line names as
    printing its figures (``<!-- figures: wrbus A ...; wrbus B ... -->``); bench pages
    (``<!-- figures: bench ... -->``) are checked by tests/project/test_bench_results.py."""
    out = []
    for page in sorted((DOCS / "results").glob("*.md")):
        m = MARKER.fullmatch(page.read_text(encoding="utf-8").split("\n", 1)[0])
        figures = m.group("figures") if m else ""
        if figures.split()[:1] != ["bench"]:
            out += [(page.name, c.strip()) for c in figures.split(";")]
    return out


@pytest.mark.parametrize("page,command", results_page_commands(),
                         ids=[f"{p}:{c}" for p, c in results_page_commands()])  # fmt: skip
def test_results_pages_name_commands_that_exist(page, command):
    """A page's figures come from a command that is there, with the flags it gives."""
    assert command.startswith("wrbus "), f"docs/results/{page}: {command!r} is no wrbus command"
    found = resolve(command)
    assert all(path for path, _ in found), f"docs/results/{page}: no such command: {command!r}"
    for path, parser in found:
        missing = sorted(f for f in FLAG.findall(command) if f not in options(parser))
        assert not missing, f"docs/results/{page}: `wrbus {path}` has no {missing}"


LINK = re.compile(r"\]\(([^)#\s]+)(?:#[^)]*)?\)")


@pytest.mark.parametrize("doc", [README, *sorted(DOCS.rglob("*.md"))],
                         ids=lambda p: str(p.relative_to(README.parent)))  # fmt: skip
def test_documentation_links_resolve(doc):
    """Every relative link of the README and docs/ points at a file or folder of the checkout."""
    text = doc.read_text(encoding="utf-8")
    broken = [t for t in LINK.findall(text)
              if "://" not in t and not (doc.parent / t).exists()]  # fmt: skip
    assert not broken, f"{doc.name}: links to nothing: {broken}"
