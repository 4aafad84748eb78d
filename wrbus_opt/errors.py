"""Errors raised for bad user input.

Every error a user can cause by handing wrbus_opt a bad file, row, field or
argument is an :class:`InputError`. The CLI prints it as one line and exits
with status 2, without a traceback.
"""

from __future__ import annotations

from pathlib import Path


class InputError(ValueError):
    """Bad input: names the file, the row or field, and what was expected.

    Parameters
    ----------
    source : str or Path or None
        The file (or argument, e.g. ``"--alpha"``) that is wrong.
    where : str or None
        Row, column or field inside ``source`` (e.g. ``"row 17, column 'Temp (°C)'"``).
    message : str
        What is wrong and what is expected instead.
    """

    def __init__(self, source: str | Path | None, where: str | None, message: str) -> None:
        self.source = None if source is None else str(source)
        self.where = where
        self.message = message
        super().__init__(self.one_line())

    def one_line(self) -> str:
        """The error as ``file: where: message`` on one line."""
        parts = [p for p in (self.source, self.where, self.message) if p]
        return ": ".join(parts).replace("\n", " ")
