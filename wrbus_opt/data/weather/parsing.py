"""Text-level helpers shared by the weather readers: reading a (possibly gzipped) file
as text, splitting CSV lines, matching column names, parsing numeric fields with
missing-value tokens, and checking that a time stamp is a whole hour.
"""

from __future__ import annotations

import csv
import gzip
import math
from datetime import datetime
from pathlib import Path

from wrbus_opt.errors import InputError


def read_text(path: Path) -> str:
    """File content as text (gunzipped if ``.gz``): UTF-8 (BOM stripped) or, failing that, latin-1."""
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise InputError(path, None, f"cannot read weather file: {exc.strerror}") from exc
    if path.suffix == ".gz":
        try:
            raw = gzip.decompress(raw)
        except (OSError, EOFError) as exc:
            raise InputError(path, None, f"not a valid gzip file: {exc}") from exc
    if not raw.strip():
        raise InputError(path, None, "empty file; expected hourly weather data")
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError:
        text = raw.decode("latin-1")
    return text.lstrip("\ufeff")


def normalise_name(name: str) -> str:
    """Column name reduced for matching: ASCII only, lower case, no spaces or quotes."""
    name = name.replace("\u00c2", "")  # mojibake of the degree sign in latin-1 read UTF-8
    return "".join(ch for ch in name.lower() if ch.isascii() and ch not in ' "\t')


def find_column(
    header: list[str], candidates: tuple[str, ...], path: Path, line: int, required: bool
) -> int | None:
    """Index of the first header field matching one of ``candidates`` (normalised)."""
    normed = [normalise_name(h) for h in header]
    for cand in candidates:
        if normalise_name(cand) in normed:
            return normed.index(normalise_name(cand))
    if required:
        raise InputError(
            path, f"row {line}", f"missing required column {candidates[0]!r}; header is {header}"
        )
    return None


_MISSING_TOKENS = frozenset({"", "M", "NA", "N/A", "NAN", "NULL", "-"})


def parse_value(text: str, path: Path, line: int, column: str) -> float:
    """A numeric field; blanks and missing tokens give NaN, other text is an error."""
    token = text.strip()
    if token.upper() in _MISSING_TOKENS:
        return math.nan
    try:
        return float(token)
    except ValueError:
        raise InputError(
            path, f"row {line}, column {column!r}", f"expected a number, got {token!r}"
        ) from None


def check_whole_hour(t: datetime, path: Path, line: int, column: str) -> None:
    """InputError naming the row and column unless ``t`` is a whole hour."""
    if t.minute or t.second or t.microsecond:
        raise InputError(
            path, f"row {line}, column {column!r}", f"expected a whole hour, got {t:%H:%M:%S}"
        )


def csv_rows(text: str, start_line: int) -> list[tuple[int, list[str]]]:
    """(1-based physical line, fields) for every non-blank CSV line from ``start_line``."""
    out = []
    lines = text.splitlines()
    for idx in range(start_line - 1, len(lines)):
        line = lines[idx]
        if not line.strip():
            continue
        out.append((idx + 1, next(csv.reader([line]))))
    return out


def field_at(fields: list[str], i: int | None) -> str:
    """Field ``i`` of a CSV row; ``""`` when ``i`` is None or past the end."""
    if i is None or i >= len(fields):
        return ""
    return fields[i]
