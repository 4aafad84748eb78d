"""Time-zone helpers of the weather readers: validating an IANA zone name, its standard
(non-DST) offset, zone abbreviations, ambiguous and nonexistent local hours around
DST changes, and resolving local civil time stamps to UTC instants.
"""

from __future__ import annotations

from datetime import UTC, datetime, timedelta
from pathlib import Path
from zoneinfo import ZoneInfo, ZoneInfoNotFoundError

import numpy as np

from wrbus_opt.errors import InputError


def zone_info(tz: str) -> ZoneInfo:
    """The IANA zone ``tz``; InputError naming ``tz`` when it is unknown."""
    try:
        return ZoneInfo(tz)
    except (ZoneInfoNotFoundError, ValueError) as exc:
        raise InputError("tz", None, f"unknown time zone {tz!r}") from exc


def standard_offset(tz: str, year: int = 2020) -> timedelta:
    """Standard-time (non-DST) UTC offset of ``tz``.

    Parameters
    ----------
    tz : str
        IANA time-zone name, e.g. ``"America/Toronto"``.
    year : int
        Year at which the offset is taken.

    Returns
    -------
    datetime.timedelta
        ``local standard time - UTC`` (``-5 h`` for Toronto).
    """
    zone = zone_info(tz)
    probe = datetime(year, 1, 15, 12, tzinfo=zone)
    offset = probe.utcoffset()
    dst = probe.dst()
    assert offset is not None and dst is not None
    return offset - dst


def _zone_abbreviations(tz: str, year: int) -> dict[str, timedelta]:
    """Abbreviation -> UTC offset for the standard and daylight time of ``tz``."""
    zone = zone_info(tz)
    out: dict[str, timedelta] = {"UTC": timedelta(0), "GMT": timedelta(0)}
    for month in (1, 7):
        probe = datetime(year, month, 15, 12, tzinfo=zone)
        name, offset = probe.tzname(), probe.utcoffset()
        if name and offset is not None:
            out[name.upper()] = offset
    return out


def _is_ambiguous(local: datetime, zone: ZoneInfo) -> bool:
    a = local.replace(tzinfo=zone, fold=0).utcoffset()
    b = local.replace(tzinfo=zone, fold=1).utcoffset()
    return a != b and not _is_nonexistent(local, zone)


def _is_nonexistent(local: datetime, zone: ZoneInfo) -> bool:
    back = local.replace(tzinfo=zone).astimezone(UTC).astimezone(zone)
    return back.replace(tzinfo=None) != local


def resolve_local_times(
    parsed: list[tuple[int, datetime, str | None, dict[str, float]]],
    zone: ZoneInfo,
    tz: str,
    path: Path,
    notes: list[str],
) -> list[datetime | None]:
    """UTC instant of each row (None for a dropped duplicate).

    Rows with a zone abbreviation use its offset. Rows without one are local civil time:
    a fall-back hour that occurs twice is resolved by the file order (newest first: the
    first occurrence is the later, standard-time hour; oldest first: the reverse); when the
    order is undecidable, or a wall-clock hour occurs more than twice, the first occurrence
    is kept and the others are dropped as duplicates. A single occurrence of an ambiguous
    hour is taken as daylight time (noted). A nonexistent spring-forward hour is an error.
    """
    out: list[datetime | None] = [None] * len(parsed)
    plain: dict[datetime, list[int]] = {}
    abbreviations: dict[int, dict[str, timedelta]] = {}
    for k, (line_no, local, abbr, _) in enumerate(parsed):
        if abbr is not None:
            table = abbreviations.setdefault(local.year, _zone_abbreviations(tz, local.year))
            if abbr.upper() not in table:
                raise InputError(
                    path,
                    f"row {line_no}, column 'date_time_local'",
                    f"time-zone abbreviation {abbr!r} is not one of {sorted(table)} of {tz}",
                )
            out[k] = (local - table[abbr.upper()]).replace(tzinfo=UTC)
        else:
            plain.setdefault(local, []).append(k)
    if not plain:
        return out
    order = [parsed[k][1] for k in sorted(k for ks in plain.values() for k in ks)]
    steps = np.diff(np.array(order, dtype="datetime64[s]")).astype("int64")
    newer_first = int((steps < 0).sum())
    older_first = int((steps > 0).sum())
    direction = "newest" if newer_first > older_first else "oldest"
    if newer_first == older_first:
        direction = "unknown"
    guessed = dropped = 0
    for local, ks in plain.items():
        line_no = parsed[ks[0]][0]
        if _is_nonexistent(local, zone):
            raise InputError(
                path,
                f"row {line_no}, column 'date_time_local'",
                f"local time {local:%Y-%m-%d %H:%M} does not exist in {tz} (spring-forward hour)",
            )
        ambiguous = _is_ambiguous(local, zone)
        if ambiguous and len(ks) == 2 and direction != "unknown":
            folds = (1, 0) if direction == "newest" else (0, 1)
            for k, fold in zip(ks, folds, strict=True):
                out[k] = local.replace(tzinfo=zone, fold=fold).astimezone(UTC)
            continue
        if ambiguous and len(ks) == 1:
            guessed += 1
        out[ks[0]] = local.replace(tzinfo=zone, fold=0).astimezone(UTC)
        dropped += len(ks) - 1
    if guessed:
        notes.append(f"{guessed} lone ambiguous fall-back hour(s) taken as daylight time")
    if dropped:
        notes.append(f"{dropped} duplicated local hour(s) dropped, first occurrence kept")
    notes.append(f"local civil time in {tz}; file order {direction} first")
    return out
