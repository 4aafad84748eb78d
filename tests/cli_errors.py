"""The contract of bad input through the command line (issue 22): no traceback, exit status 2,
exactly one line on stderr, and that line names what it must (the file, the row or field).

Used by every malformed-input test: ``assert_one_line_error(argv, capsys, "stops.txt", "line 3")``.
"""

from __future__ import annotations

from collections.abc import Sequence

from wrbus_opt import cli


def assert_one_line_error(argv: Sequence[str], capsys, *names: str) -> str:
    """Run ``wrbus argv`` in process; return its one error line.

    Fails on any exception escaping ``main`` (a traceback for the user), an exit status other
    than 2, stderr that is not exactly one ``wrbus: error: ...`` line, or a line missing one of
    ``names`` (compared case-sensitively).
    """
    capsys.readouterr()  # what earlier steps printed is not this command's
    code = cli.main([str(a) for a in argv])
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert code == 2, f"exit {code}, expected 2; stderr: {err!r}"
    assert len(lines) == 1, f"expected one error line, got {len(lines)}: {err!r}"
    line = lines[0]
    assert line.startswith("wrbus: error: "), line
    for name in names:
        assert name in line, f"error line does not name {name!r}: {line}"
    return line
