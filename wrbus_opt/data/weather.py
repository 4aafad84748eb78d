"""Hourly weather: real-format readers, merging onto one hourly grid, Parquet I/O.

Supported formats (``detect_format`` tells them apart from content):

``eccc_legacy``
    ECCC hourly bulk CSV, legacy layout: metadata lines, then a header row starting
    ``"Date/Time"``. Times are Local Standard Time (LST, no DST).
``eccc_current``
    ECCC hourly bulk CSV, current layout: one header row starting ``"Longitude (x)"``;
    time column ``"Date/Time (LST)"`` (older exports: ``"Date/Time"``), LST.
``weatherstats``
    weatherstats.ca hourly CSV: ``date_time_local`` in local civil time with DST, either
    ``"2019-10-29 08:00:00 EDT"`` (zone abbreviation given) or ``"7/2/2021 8:00"``
    (no abbreviation; newest first, fall-back hours duplicated).
``epw``
    EnergyPlus weather file: 8 header lines, 35 fields a row, hour 1-24 in LST with the
    offset of the ``LOCATION`` header.
``nasa_power_csv`` / ``nasa_power_json``
    NASA POWER hourly point API output (``-BEGIN HEADER-`` ... ``-END HEADER-`` then
    ``YEAR,MO,DY,HR,...``; or GeoJSON with ``properties.parameter``), UTC or Local Solar
    Time (offset = longitude / 15 deg rounded to whole hours).

Every reader returns a :class:`WeatherRecord` whose ``frame`` has the columns of
:data:`RECORD_COLUMNS`; :func:`merge_weather` puts several records on one hourly UTC grid.
"""

from __future__ import annotations

import csv
import gzip
import json
import math
import re
from dataclasses import dataclass, field
from datetime import UTC, datetime, timedelta
from pathlib import Path
from zoneinfo import ZoneInfo, ZoneInfoNotFoundError

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from wrbus_opt.errors import InputError
from wrbus_opt.io import write_with

VARIABLES: tuple[str, ...] = ("temp_c", "rh_pct", "wind_ms")
"""Weather variables every frame carries: air temperature [degC], relative humidity [%],
wind speed [m/s]."""

RECORD_COLUMNS: tuple[str, ...] = ("time_utc", *VARIABLES)
"""Columns of :attr:`WeatherRecord.frame`."""

SERIES_COLUMNS: tuple[str, ...] = (
    "time_utc",
    "time_local",
    *VARIABLES,
    "source",
    *(f"{v}_interpolated" for v in VARIABLES),
)
"""Columns of :attr:`WeatherSeries.frame` and of ``weather.parquet``."""

FORMATS: tuple[str, ...] = (
    "eccc_legacy",
    "eccc_current",
    "weatherstats",
    "epw",
    "nasa_power_csv",
    "nasa_power_json",
)

KMH_TO_MS = 1.0 / 3.6
"""Wind speed conversion factor, km/h -> m/s."""

_PARQUET_META_KEY = b"wrbus_opt.weather"


# --------------------------------------------------------------------------- data types


@dataclass(frozen=True, eq=False)
class WeatherRecord:
    """One weather file read into hourly UTC rows.

    Attributes
    ----------
    source : str
        The file read.
    fmt : str
        One of :data:`FORMATS`.
    frame : pandas.DataFrame
        Columns ``time_utc`` (datetime64[ns, UTC], hourly, sorted, unique), ``temp_c``
        [degC], ``rh_pct`` [%], ``wind_ms`` [m/s] (float64, NaN where missing).
    variables_present : tuple of str
        Variables the file provides (column present with at least one valid value).
        Variables not listed are all-NaN in ``frame``.
    duplicates_dropped : int
        Rows dropped because they repeat an hour already read (the first one is kept).
    notes : tuple of str
        Human-readable remarks on choices made while reading (for reports).
    """

    source: str
    fmt: str
    frame: pd.DataFrame
    variables_present: tuple[str, ...]
    duplicates_dropped: int = 0
    notes: tuple[str, ...] = ()


@dataclass(frozen=True)
class Gap:
    """A run of missing hours of one variable that was not interpolated.

    Attributes
    ----------
    start_utc, end_utc : pandas.Timestamp
        First and last missing hour (inclusive, UTC).
    hours : int
        Number of missing hours, ``(end_utc - start_utc) / 1 h + 1``.
    variable : str
        One of :data:`VARIABLES`.
    """

    start_utc: pd.Timestamp
    end_utc: pd.Timestamp
    hours: int
    variable: str


@dataclass(frozen=True, eq=False)
class WeatherSeries:
    """Several weather records merged onto one regular hourly UTC grid.

    Attributes
    ----------
    frame : pandas.DataFrame
        Columns :data:`SERIES_COLUMNS`: ``time_utc`` (datetime64[ns, UTC]), ``time_local``
        (naive wall-clock time in the merge time zone), ``temp_c`` [degC], ``rh_pct`` [%],
        ``wind_ms`` [m/s], ``source`` (record that supplied ``temp_c``; missing where
        ``temp_c`` was interpolated or is missing), ``<var>_interpolated`` (bool).
    interpolated_hours : dict of str to int
        Hours filled by linear interpolation, per variable.
    long_gaps : tuple of Gap
        Missing runs left as NaN (longer than ``max_gap_h`` or at an edge of the grid).
    sources : tuple of str
        Records merged, in priority order.
    variables_present : tuple of str
        Variables provided by at least one record.
    tz : str
        Time zone of ``time_local``.
    """

    frame: pd.DataFrame
    interpolated_hours: dict[str, int]
    long_gaps: tuple[Gap, ...]
    sources: tuple[str, ...]
    variables_present: tuple[str, ...] = VARIABLES
    tz: str = "America/Toronto"


@dataclass
class _Rows:
    """Mutable accumulator used by the readers (not public)."""

    times_utc: list[datetime] = field(default_factory=list)
    lines: list[int] = field(default_factory=list)
    values: dict[str, list[float]] = field(default_factory=lambda: {v: [] for v in VARIABLES})


# --------------------------------------------------------------------------- text helpers


def _read_text(path: Path) -> str:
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


def _norm(name: str) -> str:
    """Column name reduced for matching: ASCII only, lower case, no spaces or quotes."""
    name = name.replace("\u00c2", "")  # mojibake of the degree sign in latin-1 read UTF-8
    return "".join(ch for ch in name.lower() if ch.isascii() and ch not in ' "\t')


def _find_column(
    header: list[str], candidates: tuple[str, ...], path: Path, line: int, required: bool
) -> int | None:
    """Index of the first header field matching one of ``candidates`` (normalised)."""
    normed = [_norm(h) for h in header]
    for cand in candidates:
        if _norm(cand) in normed:
            return normed.index(_norm(cand))
    if required:
        raise InputError(
            path, f"row {line}", f"missing required column {candidates[0]!r}; header is {header}"
        )
    return None


_MISSING_TOKENS = frozenset({"", "M", "NA", "N/A", "NAN", "NULL", "-"})


def _parse_value(text: str, path: Path, line: int, column: str) -> float:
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


def _tz(tz: str) -> ZoneInfo:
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
    zone = _tz(tz)
    probe = datetime(year, 1, 15, 12, tzinfo=zone)
    offset = probe.utcoffset()
    dst = probe.dst()
    assert offset is not None and dst is not None
    return offset - dst


def _check_whole_hour(t: datetime, path: Path, line: int, column: str) -> None:
    if t.minute or t.second or t.microsecond:
        raise InputError(
            path, f"row {line}, column {column!r}", f"expected a whole hour, got {t:%H:%M:%S}"
        )


# --------------------------------------------------------------------------- detection


def detect_format(path: str | Path) -> str:
    """Tell the weather file format from its content.

    Parameters
    ----------
    path : str or Path
        Weather file.

    Returns
    -------
    str
        One of :data:`FORMATS`.

    Raises
    ------
    InputError
        Empty file, ECCC daily (not hourly) file, or unknown layout.
    """
    path = Path(path)
    text = _read_text(path)
    return _detect_from_text(text, path)


def _detect_from_text(text: str, path: Path) -> str:
    stripped = text.lstrip()
    if stripped.startswith("{"):
        return "nasa_power_json"
    lines = stripped.splitlines()
    first = lines[0].strip()
    if first.startswith("-BEGIN HEADER-"):
        return "nasa_power_csv"
    if first.upper().startswith("LOCATION,"):
        return "epw"
    first_fields = [_norm(f) for f in next(csv.reader([first]))]
    if "date_time_local" in first_fields:
        return "weatherstats"
    if "longitude(x)" in first_fields and any(f.startswith("date/time") for f in first_fields):
        if "time" in first_fields or "time(lst)" in first_fields:
            return "eccc_current"
        raise InputError(path, "row 1", "ECCC daily or monthly file; expected an hourly file")
    for line in lines[:60]:
        fields = [_norm(f) for f in next(csv.reader([line]), [])]
        if fields and fields[0].startswith("date/time"):
            if "time" in fields or "time(lst)" in fields:
                return "eccc_legacy"
            raise InputError(
                path, None, "ECCC daily or monthly file (no 'Time' column); expected hourly"
            )
    raise InputError(
        path,
        "row 1",
        "unknown weather format; expected ECCC hourly CSV, weatherstats.ca CSV, EPW or "
        "NASA POWER hourly CSV/JSON",
    )


# --------------------------------------------------------------------------- readers


def read_weather(
    path: str | Path,
    fmt: str | None = None,
    tz: str = "America/Toronto",
    epw_year: int | None = None,
) -> WeatherRecord:
    """Read one hourly weather file into UTC rows.

    Parameters
    ----------
    path : str or Path
        Weather file (never modified).
    fmt : str, optional
        One of :data:`FORMATS`; detected from content when omitted.
    tz : str
        IANA time zone of the station. LST sources use its standard offset
        (UTC = LST + 5 h for Toronto); local-civil-time sources use its DST rules.
        EPW files carry their own offset in the ``LOCATION`` header; NASA POWER LST uses
        the longitude.
    epw_year : int, optional
        Year given to every row of an EPW file. By default the file's own years are kept
        unless they are not non-decreasing (a typical-meteorological-year file mixing
        months of different years), in which case 2001 is used (2000 if Feb 29 occurs).

    Returns
    -------
    WeatherRecord
        ``frame`` columns ``time_utc``, ``temp_c`` [degC], ``rh_pct`` [%], ``wind_ms``
        [m/s]. Wind given in km/h is converted to m/s.

    Raises
    ------
    InputError
        Unknown format, missing required column, unparseable time, empty file,
        non-numeric value, or a nonexistent (spring-forward) local hour; the message names
        the file, row and column.
    """
    path = Path(path)
    text = _read_text(path)
    if fmt is None:
        fmt = _detect_from_text(text, path)
    if fmt not in FORMATS:
        raise InputError("fmt", None, f"unknown weather format {fmt!r}; expected one of {FORMATS}")
    _tz(tz)
    if fmt == "epw":
        rows, present, notes = _read_epw(text, path, epw_year)
    else:
        reader = {
            "eccc_legacy": _read_eccc,
            "eccc_current": _read_eccc,
            "weatherstats": _read_weatherstats,
            "nasa_power_csv": _read_nasa_csv,
            "nasa_power_json": _read_nasa_json,
        }[fmt]
        rows, present, notes = reader(text, path, tz)
    return _finish_record(path, fmt, rows, present, notes)


def _finish_record(
    path: Path, fmt: str, rows: _Rows, present: set[str], notes: list[str]
) -> WeatherRecord:
    if not rows.times_utc:
        raise InputError(path, None, "no data rows; expected hourly weather data")
    frame = pd.DataFrame(
        {
            "time_utc": pd.DatetimeIndex(rows.times_utc).as_unit("ns").tz_convert("UTC"),
            **{v: np.asarray(rows.values[v], dtype="float64") for v in VARIABLES},
        }
    )
    frame = frame.sort_values("time_utc", kind="stable")
    dup = frame["time_utc"].duplicated(keep="first")
    n_dup = int(dup.sum())
    if n_dup:
        notes.append(f"{n_dup} repeated hour(s) dropped, first occurrence in file kept")
    frame = frame.loc[~dup].reset_index(drop=True)
    present_vars = tuple(v for v in VARIABLES if v in present and frame[v].notna().any())
    for v in VARIABLES:
        if v not in present_vars:
            frame[v] = np.nan
    return WeatherRecord(
        source=str(path),
        fmt=fmt,
        frame=frame,
        variables_present=present_vars,
        duplicates_dropped=n_dup,
        notes=tuple(notes),
    )


def _csv_rows(text: str, start_line: int) -> list[tuple[int, list[str]]]:
    """(1-based physical line, fields) for every non-blank CSV line from ``start_line``."""
    out = []
    lines = text.splitlines()
    for idx in range(start_line - 1, len(lines)):
        line = lines[idx]
        if not line.strip():
            continue
        out.append((idx + 1, next(csv.reader([line]))))
    return out


def _field(fields: list[str], i: int | None) -> str:
    if i is None or i >= len(fields):
        return ""
    return fields[i]


# ECCC ---------------------------------------------------------------------------------

_ECCC_VARS = (
    ("temp_c", ("Temp (°C)", "Temp (C)"), ("Temp Flag",), 1.0),
    ("rh_pct", ("Rel Hum (%)",), ("Rel Hum Flag",), 1.0),
    ("wind_ms", ("Wind Spd (km/h)",), ("Wind Spd Flag",), KMH_TO_MS),
)


def _read_eccc(text: str, path: Path, tz: str) -> tuple[_Rows, set[str], list[str]]:
    lines = text.splitlines()
    header_line = None
    for i, line in enumerate(lines[:60]):
        fields = [_norm(f) for f in next(csv.reader([line]), [])]
        if any(f.startswith("date/time") for f in fields):
            header_line = i + 1
            break
    if header_line is None:
        raise InputError(path, None, "missing required column 'Date/Time' (ECCC header row)")
    header = next(csv.reader([lines[header_line - 1]]))
    i_time = _find_column(header, ("Date/Time (LST)", "Date/Time"), path, header_line, True)
    cols = {}
    for var, names, flags, factor in _ECCC_VARS:
        i_val = _find_column(header, names, path, header_line, var == "temp_c")
        i_flag = _find_column(header, flags, path, header_line, False)
        cols[var] = (i_val, i_flag, factor, names[0])
    present = {v for v, (i_val, _, _, _) in cols.items() if i_val is not None}
    rows = _Rows()
    offset: timedelta | None = None
    time_name = header[i_time]
    for line_no, fields in _csv_rows(text, header_line + 1):
        stamp = _field(fields, i_time).strip()
        try:
            local = datetime.strptime(stamp, "%Y-%m-%d %H:%M")
        except ValueError:
            raise InputError(
                path,
                f"row {line_no}, column {time_name!r}",
                f"expected time 'YYYY-MM-DD HH:MM', got {stamp!r}",
            ) from None
        _check_whole_hour(local, path, line_no, time_name)
        if offset is None:
            offset = standard_offset(tz, local.year)
        rows.times_utc.append((local - offset).replace(tzinfo=UTC))
        rows.lines.append(line_no)
        for var, (i_val, i_flag, factor, name) in cols.items():
            if i_val is None:
                rows.values[var].append(math.nan)
                continue
            flag = _field(fields, i_flag).strip().upper()
            value = _parse_value(_field(fields, i_val), path, line_no, name)
            rows.values[var].append(math.nan if flag == "M" else value * factor)
    notes = []
    if offset is not None:
        notes.append(f"Local Standard Time, UTC = LST {0.0 - offset.total_seconds() / 3600:+g} h")
    return rows, present, notes


# weatherstats ---------------------------------------------------------------------------

_WS_ISO = re.compile(r"^(\d{4}-\d{2}-\d{2} \d{1,2}:\d{2}(?::\d{2})?)(?:\s+([A-Za-z]{2,5}))?$")
_WS_US = re.compile(r"^(\d{1,2}/\d{1,2}/\d{4} \d{1,2}:\d{2}(?::\d{2})?)$")


def _zone_abbreviations(tz: str, year: int) -> dict[str, timedelta]:
    """Abbreviation -> UTC offset for the standard and daylight time of ``tz``."""
    zone = _tz(tz)
    out: dict[str, timedelta] = {"UTC": timedelta(0), "GMT": timedelta(0)}
    for month in (1, 7):
        probe = datetime(year, month, 15, 12, tzinfo=zone)
        name, offset = probe.tzname(), probe.utcoffset()
        if name and offset is not None:
            out[name.upper()] = offset
    return out


def _parse_ws_time(stamp: str) -> tuple[datetime, str | None] | None:
    m = _WS_ISO.match(stamp)
    if m:
        fmt = "%Y-%m-%d %H:%M:%S" if m.group(1).count(":") == 2 else "%Y-%m-%d %H:%M"
        return datetime.strptime(m.group(1), fmt), m.group(2)
    m = _WS_US.match(stamp)
    if m:
        fmt = "%m/%d/%Y %H:%M:%S" if m.group(1).count(":") == 2 else "%m/%d/%Y %H:%M"
        return datetime.strptime(m.group(1), fmt), None
    return None


def _is_ambiguous(local: datetime, zone: ZoneInfo) -> bool:
    a = local.replace(tzinfo=zone, fold=0).utcoffset()
    b = local.replace(tzinfo=zone, fold=1).utcoffset()
    return a != b and not _is_nonexistent(local, zone)


def _is_nonexistent(local: datetime, zone: ZoneInfo) -> bool:
    back = local.replace(tzinfo=zone).astimezone(UTC).astimezone(zone)
    return back.replace(tzinfo=None) != local


def _read_weatherstats(text: str, path: Path, tz: str) -> tuple[_Rows, set[str], list[str]]:
    header = next(csv.reader([text.splitlines()[0]]))
    i_time = _find_column(header, ("date_time_local",), path, 1, True)
    i_temp = _find_column(header, ("temperature",), path, 1, True)
    i_rh = _find_column(header, ("relative_humidity",), path, 1, False)
    i_wind = _find_column(header, ("wind_speed",), path, 1, False)
    cols = {"temp_c": (i_temp, 1.0), "rh_pct": (i_rh, 1.0), "wind_ms": (i_wind, KMH_TO_MS)}
    present = {v for v, (i, _) in cols.items() if i is not None}
    zone = _tz(tz)
    parsed: list[tuple[int, datetime, str | None, dict[str, float]]] = []
    for line_no, fields in _csv_rows(text, 2):
        stamp = _field(fields, i_time).strip()
        got = _parse_ws_time(stamp)
        if got is None:
            raise InputError(
                path,
                f"row {line_no}, column 'date_time_local'",
                f"expected time 'YYYY-MM-DD HH:MM:SS ZZZ' or 'M/D/YYYY H:MM', got {stamp!r}",
            )
        local, abbr = got
        _check_whole_hour(local, path, line_no, "date_time_local")
        vals = {}
        for var, (i, factor) in cols.items():
            name = header[i] if i is not None else var
            vals[var] = (
                math.nan if i is None else _parse_value(_field(fields, i), path, line_no, name)
            ) * factor
        parsed.append((line_no, local, abbr, vals))
    if not parsed:
        raise InputError(path, None, "no data rows; expected hourly weather data")
    notes: list[str] = []
    utc = _resolve_local_times(parsed, zone, tz, path, notes)
    rows = _Rows()
    for (line_no, _, _, vals), t in zip(parsed, utc, strict=True):
        if t is None:
            continue
        rows.times_utc.append(t)
        rows.lines.append(line_no)
        for v in VARIABLES:
            rows.values[v].append(vals[v])
    return rows, present, notes


def _resolve_local_times(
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


# EPW ----------------------------------------------------------------------------------

_EPW_FIELDS = 35
_EPW_VARS = (("temp_c", 6, "dry bulb temperature"), ("rh_pct", 8, "relative humidity"),
             ("wind_ms", 21, "wind speed"))  # fmt: skip
_EPW_MISSING = {"temp_c": (99.9,), "rh_pct": (999.0,), "wind_ms": (999.0,)}


def _read_epw(
    text: str, path: Path, epw_year: int | None = None
) -> tuple[_Rows, set[str], list[str]]:
    lines = text.splitlines()
    location = next(csv.reader([lines[0]]))
    if len(location) < 10:
        raise InputError(path, "row 1", "LOCATION header needs 10 fields (time zone is field 9)")
    try:
        offset_h = float(location[8])
    except ValueError:
        raise InputError(
            path, "row 1, field 9", f"expected time zone in hours, got {location[8]!r}"
        ) from None
    if len(lines) <= 8:
        raise InputError(path, None, "no data rows after the 8 EPW header lines")
    stamps: list[tuple[int, int, int, int, int]] = []
    values: list[dict[str, float]] = []
    for line_no in range(9, len(lines) + 1):
        line = lines[line_no - 1]
        if not line.strip():
            continue
        fields = line.split(",")
        if len(fields) < _EPW_FIELDS:
            raise InputError(
                path, f"row {line_no}", f"expected {_EPW_FIELDS} fields, got {len(fields)}"
            )
        try:
            y, mo, d, h = (int(fields[i]) for i in range(4))
        except ValueError:
            raise InputError(
                path, f"row {line_no}, fields 1-4", "expected integer year,month,day,hour"
            ) from None
        if not 1 <= h <= 24:
            raise InputError(path, f"row {line_no}, field 4", f"expected hour 1-24, got {h}")
        stamps.append((line_no, y, mo, d, h))
        vals = {}
        for var, col, name in _EPW_VARS:
            v = _parse_value(fields[col], path, line_no, f"field {col + 1} ({name})")
            vals[var] = math.nan if v in _EPW_MISSING[var] or v >= 9999 else v
        values.append(vals)
    notes = [f"EPW hour N stamped at N:00 local standard time, UTC offset {offset_h:+g} h"]
    years = [s[1] for s in stamps]
    if epw_year is None and any(b < a for a, b in zip(years, years[1:], strict=False)):
        leap = any(mo == 2 and d == 29 for _, _, mo, d, _ in stamps)
        epw_year = 2000 if leap else 2001
        notes.append(f"typical-year EPW (mixed years): rows given year {epw_year}")
    offset = timedelta(hours=offset_h)
    rows = _Rows()
    for (line_no, y, mo, d, h), vals in zip(stamps, values, strict=True):
        try:
            day = datetime(epw_year if epw_year is not None else y, mo, d)
        except ValueError:
            raise InputError(
                path, f"row {line_no}, fields 1-3", f"invalid date {y}-{mo}-{d}"
            ) from None
        local = day + timedelta(hours=h)
        rows.times_utc.append((local - offset).replace(tzinfo=UTC))
        rows.lines.append(line_no)
        for v in VARIABLES:
            rows.values[v].append(vals[v])
    return rows, set(VARIABLES), notes


# NASA POWER -----------------------------------------------------------------------------

_NASA_VARS = {"temp_c": "T2M", "rh_pct": "RH2M", "wind_ms": "WS2M"}


def _lst_offset_from_longitude(lon_deg: float) -> timedelta:
    """NASA POWER Local Solar Time offset: longitude in 15-degree swaths, whole hours."""
    return timedelta(hours=math.floor(lon_deg / 15.0 + 0.5))


def _read_nasa_csv(text: str, path: Path, tz: str) -> tuple[_Rows, set[str], list[str]]:
    lines = text.splitlines()
    try:
        end = next(i for i, ln in enumerate(lines) if ln.strip() == "-END HEADER-")
    except StopIteration:
        raise InputError(path, None, "missing '-END HEADER-' line of the NASA POWER CSV") from None
    head = "\n".join(lines[:end])
    fill = -999.0
    m = re.search(r"(?:fill[_ ]value|availability range)\s*[:=]\s*(-?\d+(?:\.\d+)?)", head, re.I)
    if m:
        fill = float(m.group(1))
    m_std = re.search(r"\bin\s+(UTC|LST)\b", head)
    if m_std is None:
        raise InputError(
            path, "header", "cannot tell the time standard: expected 'in UTC' or 'in LST'"
        )
    offset = timedelta(0)
    if m_std.group(1) == "LST":
        m_lon = re.search(r"Longitude\s+(-?\d+(?:\.\d+)?)", head)
        if m_lon is None:
            raise InputError(path, "header", "LST file without 'Longitude' in the header")
        offset = _lst_offset_from_longitude(float(m_lon.group(1)))
    header_line = end + 2
    if len(lines) < header_line:
        raise InputError(path, None, "no column header after '-END HEADER-'")
    header = next(csv.reader([lines[header_line - 1]]))
    idx = [_find_column(header, (c,), path, header_line, True) for c in ("YEAR", "MO", "DY", "HR")]
    cols = {v: _find_column(header, (p,), path, header_line, False) for v, p in _NASA_VARS.items()}
    if all(i is None for i in cols.values()):
        raise InputError(path, f"row {header_line}", "missing required column 'T2M'")
    rows = _Rows()
    for line_no, fields in _csv_rows(text, header_line + 1):
        try:
            y, mo, d, h = (int(_field(fields, i)) for i in idx)
            local = datetime(y, mo, d) + timedelta(hours=h)
        except ValueError:
            raise InputError(
                path, f"row {line_no}, columns YEAR,MO,DY,HR", f"invalid time {fields[:4]}"
            ) from None
        rows.times_utc.append((local - offset).replace(tzinfo=UTC))
        rows.lines.append(line_no)
        for var, i in cols.items():
            v = math.nan if i is None else _parse_value(_field(fields, i), path, line_no, header[i])
            rows.values[var].append(math.nan if v == fill else v)
    notes = [f"NASA POWER {m_std.group(1)}, UTC = time {0.0 - offset.total_seconds() / 3600:+g} h"]
    return rows, {v for v, i in cols.items() if i is not None}, notes


def _read_nasa_json(text: str, path: Path, tz: str) -> tuple[_Rows, set[str], list[str]]:
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(path, f"row {exc.lineno}", f"invalid JSON: {exc.msg}") from None
    try:
        params = doc["properties"]["parameter"]
    except (KeyError, TypeError):
        msgs = doc.get("messages") if isinstance(doc, dict) else None
        raise InputError(
            path, "properties.parameter", f"missing in NASA POWER JSON (messages: {msgs})"
        ) from None
    header = doc.get("header", {}) or {}
    fill = float(header.get("fill_value", -999.0))
    standard = str(header.get("time_standard", "")).upper()
    if standard not in ("UTC", "LST"):
        raise InputError(path, "header.time_standard", f"expected 'UTC' or 'LST', got {standard!r}")
    offset = timedelta(0)
    if standard == "LST":
        try:
            lon = float(doc["geometry"]["coordinates"][0])
        except (KeyError, IndexError, TypeError, ValueError):
            raise InputError(path, "geometry.coordinates", "LST file needs a longitude") from None
        offset = _lst_offset_from_longitude(lon)
    present = {v for v, p in _NASA_VARS.items() if p in params}
    if not present:
        raise InputError(path, "properties.parameter", "missing required parameter 'T2M'")
    keys = sorted({k for p in _NASA_VARS.values() if p in params for k in params[p]})
    rows = _Rows()
    for key in keys:
        try:
            local = datetime.strptime(key, "%Y%m%d%H")
        except ValueError:
            raise InputError(
                path, "properties.parameter", f"expected time key YYYYMMDDHH, got {key!r}"
            ) from None
        rows.times_utc.append((local - offset).replace(tzinfo=UTC))
        rows.lines.append(0)
        for var, p in _NASA_VARS.items():
            raw = params.get(p, {}).get(key)
            if raw is None:
                v = math.nan
            elif isinstance(raw, (int, float)) and not isinstance(raw, bool):
                v = float(raw)
            else:
                raise InputError(
                    path, f"properties.parameter.{p}.{key}", f"expected a number, got {raw!r}"
                )
            rows.values[var].append(math.nan if v == fill else v)
    notes = [f"NASA POWER {standard}, UTC = time {0.0 - offset.total_seconds() / 3600:+g} h"]
    return rows, present, notes


# --------------------------------------------------------------------------- merging


def merge_weather(
    records: list[WeatherRecord] | tuple[WeatherRecord, ...],
    tz: str = "America/Toronto",
    max_gap_h: int = 3,
) -> WeatherSeries:
    """Merge weather records onto one regular hourly UTC grid.

    Parameters
    ----------
    records : sequence of WeatherRecord
        In priority order: where records overlap, the earlier record's valid value wins
        for each hour and variable; a later record only fills hours the earlier ones leave
        missing.
    tz : str
        Time zone of the ``time_local`` (wall clock) column.
    max_gap_h : int
        Longest run of missing hours [h] filled by linear interpolation in time; longer
        runs, and runs touching either end of the grid, stay NaN and are reported.

    Returns
    -------
    WeatherSeries
        Grid from the first to the last hour with any valid variable in any record.

    Notes
    -----
    Variables that no record provides stay all-NaN and produce no gaps (never invented).
    """
    if not records:
        raise InputError("records", None, "no weather records to merge")
    if max_gap_h < 0:
        raise InputError("max_gap_h", None, f"expected >= 0, got {max_gap_h}")
    zone_name = tz
    _tz(zone_name)
    starts, ends = [], []
    for rec in records:
        valid = rec.frame[list(VARIABLES)].notna().any(axis=1)
        if valid.any():
            starts.append(rec.frame.loc[valid, "time_utc"].min())
            ends.append(rec.frame.loc[valid, "time_utc"].max())
    if not starts:
        raise InputError("records", None, "no valid observation in any weather record")
    grid = pd.date_range(min(starts), max(ends), freq="h", tz="UTC", unit="ns")
    frame = pd.DataFrame({"time_utc": grid})
    frame["time_local"] = grid.tz_convert(zone_name).tz_localize(None)
    source = pd.Series([None] * len(grid), dtype="object")
    present = tuple(v for v in VARIABLES if any(v in r.variables_present for r in records))
    merged = {v: np.full(len(grid), np.nan) for v in VARIABLES}
    for rec in records:
        aligned = rec.frame.set_index("time_utc").reindex(grid)
        for v in rec.variables_present:
            vals = aligned[v].to_numpy(dtype="float64")
            take = np.isnan(merged[v]) & ~np.isnan(vals)
            merged[v][take] = vals[take]
            if v == "temp_c":
                source[take] = rec.source
    gaps: list[Gap] = []
    interpolated: dict[str, int] = {}
    for v in VARIABLES:
        filled, flags, var_gaps = _fill_short_gaps(merged[v], grid, v, max_gap_h)
        if v not in present:
            var_gaps = []
        frame[v] = filled
        frame[f"{v}_interpolated"] = flags
        interpolated[v] = int(flags.sum())
        gaps.extend(var_gaps)
    frame["source"] = source.to_numpy()
    frame = frame[list(SERIES_COLUMNS)]
    gaps.sort(key=lambda g: (g.start_utc, VARIABLES.index(g.variable)))
    return WeatherSeries(
        frame=frame,
        interpolated_hours=interpolated,
        long_gaps=tuple(gaps),
        sources=tuple(r.source for r in records),
        variables_present=present,
        tz=zone_name,
    )


def _nan_runs(values: np.ndarray) -> list[tuple[int, int]]:
    """(first, last) index of every run of NaN, inclusive."""
    isnan = np.isnan(values).astype(np.int8)
    edges = np.diff(np.concatenate(([0], isnan, [0])))
    starts = np.flatnonzero(edges == 1)
    ends = np.flatnonzero(edges == -1) - 1
    return list(zip(starts.tolist(), ends.tolist(), strict=True))


def _fill_short_gaps(
    values: np.ndarray, grid: pd.DatetimeIndex, variable: str, max_gap_h: int
) -> tuple[np.ndarray, np.ndarray, list[Gap]]:
    """Linear interpolation over interior NaN runs of at most ``max_gap_h`` hours."""
    out = values.copy()
    flags = np.zeros(len(values), dtype=bool)
    gaps = []
    n = len(values)
    for a, b in _nan_runs(values):
        length = b - a + 1
        interior = a > 0 and b < n - 1
        if interior and length <= max_gap_h:
            left, right = values[a - 1], values[b + 1]
            frac = np.arange(1, length + 1) / (length + 1)
            out[a : b + 1] = left + (right - left) * frac
            flags[a : b + 1] = True
        else:
            gaps.append(Gap(grid[a], grid[b], length, variable))
    return out, flags, gaps


# --------------------------------------------------------------------------- Parquet I/O


def weather_to_frame(series: WeatherSeries) -> pd.DataFrame:
    """The series' frame (a copy) with the columns :data:`SERIES_COLUMNS`."""
    return series.frame[list(SERIES_COLUMNS)].copy()


def frame_to_weather(
    frame: pd.DataFrame, tz: str = "America/Toronto", sources: tuple[str, ...] = ()
) -> WeatherSeries:
    """Rebuild a :class:`WeatherSeries` from a frame with :data:`SERIES_COLUMNS`.

    Interpolated-hour counts come from the ``*_interpolated`` flags; gaps are the NaN
    runs of every variable with at least one valid value.
    """
    _check_series_frame(frame, "frame")
    grid = pd.DatetimeIndex(frame["time_utc"])
    gaps: list[Gap] = []
    present = tuple(v for v in VARIABLES if frame[v].notna().any())
    for v in present:
        vals = frame[v].to_numpy(dtype="float64")
        gaps.extend(Gap(grid[a], grid[b], b - a + 1, v) for a, b in _nan_runs(vals))
    gaps.sort(key=lambda g: (g.start_utc, VARIABLES.index(g.variable)))
    if not sources:
        sources = tuple(dict.fromkeys(s for s in frame["source"] if isinstance(s, str)))
    return WeatherSeries(
        frame=frame[list(SERIES_COLUMNS)].reset_index(drop=True),
        interpolated_hours={v: int(frame[f"{v}_interpolated"].sum()) for v in VARIABLES},
        long_gaps=tuple(gaps),
        sources=tuple(sources),
        variables_present=present,
        tz=tz,
    )


def _check_series_frame(frame: pd.DataFrame, source: str | Path) -> None:
    missing = [c for c in SERIES_COLUMNS if c not in frame.columns]
    if missing:
        raise InputError(source, None, f"missing weather column(s) {missing}")
    t = frame["time_utc"]
    if not isinstance(t.dtype, pd.DatetimeTZDtype) or str(t.dt.tz) != "UTC":
        raise InputError(source, "column 'time_utc'", "expected UTC timestamps")
    steps = t.diff().dropna()
    if len(steps) and not (steps == pd.Timedelta(hours=1)).all():
        bad = int(np.flatnonzero((steps != pd.Timedelta(hours=1)).to_numpy())[0]) + 1
        raise InputError(source, f"row {bad + 1}, column 'time_utc'", "expected an hourly grid")


def save_weather(series: WeatherSeries, path: str | Path) -> Path:
    """Write the merged series to a Parquet table (atomically: temp file + rename).

    The schema metadata key ``wrbus_opt.weather`` holds JSON with ``tz``, ``sources``,
    ``interpolated_hours`` and ``long_gaps``.
    """
    path = Path(path)
    frame = weather_to_frame(series)
    frame["source"] = frame["source"].astype("object")
    table = pa.Table.from_pandas(frame, preserve_index=False)
    meta = {
        "tz": series.tz,
        "sources": list(series.sources),
        "interpolated_hours": series.interpolated_hours,
        "long_gaps": [
            [g.start_utc.isoformat(), g.end_utc.isoformat(), g.hours, g.variable]
            for g in series.long_gaps
        ],
    }
    table = table.replace_schema_metadata(
        {**(table.schema.metadata or {}), _PARQUET_META_KEY: json.dumps(meta).encode()}
    )
    write_with(path, lambda tmp: pq.write_table(table, tmp))
    return path


def load_weather(path: str | Path) -> pd.DataFrame:
    """Read ``weather.parquet`` written by :func:`save_weather`.

    Returns
    -------
    pandas.DataFrame
        Columns :data:`SERIES_COLUMNS`, validated (UTC hourly grid).
    """
    path = Path(path)
    try:
        table = pq.read_table(path)
    except (OSError, pa.ArrowInvalid) as exc:
        raise InputError(path, None, f"cannot read Parquet weather table: {exc}") from exc
    frame = table.to_pandas()
    _check_series_frame(frame, path)
    for v in VARIABLES:
        frame[v] = frame[v].astype("float64")
        frame[f"{v}_interpolated"] = frame[f"{v}_interpolated"].astype(bool)
    return frame[list(SERIES_COLUMNS)]


def load_weather_series(path: str | Path) -> WeatherSeries:
    """Read ``weather.parquet`` back into a :class:`WeatherSeries` (metadata included)."""
    path = Path(path)
    frame = load_weather(path)
    raw = pq.read_schema(path).metadata or {}
    meta = json.loads(raw.get(_PARQUET_META_KEY, b"{}"))
    series = frame_to_weather(
        frame, tz=meta.get("tz", "America/Toronto"), sources=tuple(meta.get("sources", ()))
    )
    if "long_gaps" in meta:
        gaps = tuple(
            Gap(pd.Timestamp(a), pd.Timestamp(b), int(h), str(v))
            for a, b, h, v in meta["long_gaps"]
        )
        series = WeatherSeries(
            frame=series.frame,
            interpolated_hours=series.interpolated_hours,
            long_gaps=gaps,
            sources=series.sources,
            variables_present=series.variables_present,
            tz=series.tz,
        )
    return series


__all__ = [
    "FORMATS",
    "RECORD_COLUMNS",
    "SERIES_COLUMNS",
    "VARIABLES",
    "Gap",
    "WeatherRecord",
    "WeatherSeries",
    "detect_format",
    "frame_to_weather",
    "load_weather",
    "load_weather_series",
    "merge_weather",
    "read_weather",
    "save_weather",
    "standard_offset",
    "weather_to_frame",
]
