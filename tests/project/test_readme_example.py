"""The README's worked example is what the commands print (issue 23: a figure in the README
comes from a command that prints it): ``wrbus solve`` on Kingston prints the README's block
line for line, and the replay prints every line the README shows of its output."""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import pytest

from wrbus_opt import cli

REPO = Path(__file__).resolve().parents[2]


def _console_blocks() -> list[tuple[str, list[str]]]:
    """``(command, output lines)`` of each ```console block of the README."""
    text = (REPO / "README.md").read_text(encoding="utf-8")
    blocks = []
    for body in re.findall(r"```console\n(.*?)```", text, re.S):
        lines = body.rstrip("\n").splitlines()
        assert lines[0].startswith("$ wrbus "), lines[0]
        blocks.append((lines[0][len("$ wrbus "):], lines[1:]))
    return blocks


@pytest.mark.slow
def test_the_worked_example_prints_what_the_readme_shows(tmp_path, capsys):
    blocks = _console_blocks()
    assert len(blocks) >= 2
    inst = tmp_path / "kingston"
    shutil.copytree(REPO / "instances" / "kingston", inst)
    for command, shown in blocks:
        argv = [a.replace("instances/kingston", str(inst)).replace("/tmp/ex", str(tmp_path / "ex"))
                for a in command.split()]  # fmt: skip
        capsys.readouterr()
        assert cli.main(argv) == 0, capsys.readouterr().err
        printed = [line.replace(str(tmp_path / "ex"), "/tmp/ex")
                   for line in capsys.readouterr().out.splitlines()]  # fmt: skip
        if "..." in [line.strip() for line in shown]:  # an excerpt: every shown line, in order
            it = iter(printed)
            for line in (s for s in shown if s.strip() != "..."):
                assert any(p == line for p in it), f"{command}: {line!r} not printed (in order)"
        else:
            assert printed == shown, command
