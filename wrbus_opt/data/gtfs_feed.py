"""Read a static GTFS feed (zip or directory), parse its times and its service calendar.

Only the files the block builder needs are read: ``trips.txt``, ``stop_times.txt``,
``stops.txt``, ``calendar.txt`` and/or ``calendar_dates.txt`` and, when present,
``routes.txt`` and ``shapes.txt`` (their keys are checked by
:mod:`wrbus_opt.data.gtfs_integrity`). Every value is read as text (``dtype=str``) with encoding ``utf-8-sig`` (a
UTF-8 byte-order mark is accepted); empty fields stay empty strings, so identifiers such as
``"NA"`` are never turned into missing values. A control character (NUL or another C0 control
other than tab, LF and CR) anywhere in a file is an error naming the file, line and column: a
NUL inside a ``trip_id`` would otherwise make its rows orphans and the trip silently shorter.
"""

from __future__ import annotations

import csv
import datetime as dt
import io
import re
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from wrbus_opt.errors import InputError

#: Columns each file must have (GTFS required fields plus ``block_id``, which blocks need).
REQUIRED_COLUMNS: dict[str, tuple[str, ...]] = {
    "trips.txt": ("route_id", "service_id", "trip_id", "block_id"),
    "stop_times.txt": ("trip_id", "arrival_time", "departure_time", "stop_id", "stop_sequence"),
    "stops.txt": ("stop_id", "stop_lat", "stop_lon"),
    "calendar.txt": (
        "service_id",
        "monday",
        "tuesday",
        "wednesday",
        "thursday",
        "friday",
        "saturday",
        "sunday",
        "start_date",
        "end_date",
    ),
    "calendar_dates.txt": ("service_id", "date", "exception_type"),
    "shapes.txt": ("shape_id", "shape_pt_lat", "shape_pt_lon", "shape_pt_sequence"),
    "routes.txt": ("route_id",),
}

#: Why a feed without ``block_id`` cannot be built (one line, the end of an InputError).
NO_BLOCK_ID = (
    "this feed publishes no block_id, so vehicle blocks cannot be read; "
    "use `wrbus instance build --infer-blocks` to chain the trips into blocks"
)

_WEEKDAYS = ("monday", "tuesday", "wednesday", "thursday", "friday", "saturday", "sunday")
_TIME_PATTERN = r"^\s*(\d{1,3}):([0-5]\d):([0-5]\d)\s*$"
_TIME_RE = re.compile(_TIME_PATTERN)
#: C0 control bytes other than tab, LF and CR (UTF-8 never uses bytes below 0x80 inside a
#: multi-byte character, so a byte search finds exactly the control characters).
_CONTROL_RE = re.compile(rb"[\x00-\x08\x0b\x0c\x0e-\x1f]")
_CONTROL_NAMES = {0x00: "NUL", 0x1A: "SUB", 0x1B: "ESC"}


@dataclass(frozen=True, eq=False)
class GtfsFeed:
    """The parts of a GTFS feed wrbus_opt uses, every column as text.

    Attributes
    ----------
    path : Path
        The zip file or directory the feed was read from.
    trips, stop_times, stops : pandas.DataFrame
        The files of the same name (all columns, ``dtype=str``; index = data row, 0-based).
    calendar, calendar_dates, shapes, routes : pandas.DataFrame or None
        The files of the same name, or None when the feed has no such file.
    """

    path: Path
    trips: pd.DataFrame
    stop_times: pd.DataFrame
    stops: pd.DataFrame
    calendar: pd.DataFrame | None
    calendar_dates: pd.DataFrame | None
    shapes: pd.DataFrame | None
    routes: pd.DataFrame | None = None

    def source(self, file_name: str) -> str:
        """The name of ``file_name`` inside this feed, for error messages."""
        return f"{self.path}/{file_name}" if self.path.is_dir() else f"{self.path}!{file_name}"


def check_control_characters(raw: bytes, source: str) -> None:
    """Raise a one-line :class:`InputError` at the first control character of a GTFS file.

    Parameters
    ----------
    raw : bytes
        The file's content (UTF-8, optional byte-order mark).
    source : str
        The file, for the message.

    Raises
    ------
    InputError
        Naming the physical line (1-based, the header is line 1), the column (from the header
        and the fields before the character on that line) and the character.
    """
    if raw[:2] in (b"\xff\xfe", b"\xfe\xff"):  # its NUL bytes are the encoding's, not the text's
        raise InputError(source, None, "UTF-16 text; GTFS files must be UTF-8 (save it as UTF-8)")
    m = _CONTROL_RE.search(raw)
    if m is None:
        return
    at = m.start()
    line_start = raw.rfind(b"\n", 0, at) + 1
    line_no = raw.count(b"\n", 0, at) + 1
    header_end = raw.find(b"\n")
    header_text = raw[: header_end if header_end >= 0 else len(raw)]
    header = next(csv.reader([header_text.decode("utf-8-sig", "replace").strip("\r")]), [])
    before = raw[line_start:at].decode("utf-8", "replace")
    index = max(len(next(csv.reader([before]), [""])) - 1, 0)
    column = header[index].strip() if line_no > 1 and index < len(header) else None
    code = raw[at]
    name = _CONTROL_NAMES.get(code, "control character")
    where = f"line {line_no}" + (f", column '{column}'" if column else " (header)" * (line_no == 1))
    raise InputError(
        source,
        where,
        f"{name} (U+{code:04X}) in the text; GTFS fields may not hold control characters "
        "(tab, CR and LF only as whitespace and line ends)",
    )


def _read_table(raw: bytes, source: str) -> pd.DataFrame:
    check_control_characters(raw, source)
    try:
        df = pd.read_csv(
            io.BytesIO(raw),
            dtype=str,
            encoding="utf-8-sig",
            keep_default_na=False,
        )
    except (UnicodeDecodeError, pd.errors.ParserError, pd.errors.EmptyDataError) as exc:
        raise InputError(source, None, f"cannot be read as a UTF-8 CSV table ({exc})") from exc
    df.columns = [str(c).strip() for c in df.columns]
    return df


def _check_columns(
    df: pd.DataFrame, file_name: str, source: str, require_block_id: bool = True
) -> None:
    for column in REQUIRED_COLUMNS[file_name]:
        if column not in df.columns and (file_name, column) == ("trips.txt", "block_id"):
            if not require_block_id:
                df["block_id"] = ""
                continue
            raise InputError(source, "column 'block_id'", f"missing: {NO_BLOCK_ID}")
        if column not in df.columns:
            raise InputError(
                source,
                f"column '{column}'",
                f"missing; {file_name} must have the columns "
                f"{', '.join(REQUIRED_COLUMNS[file_name])} (found: {', '.join(df.columns)})",
            )


def _raw_files(path: Path) -> dict[str, bytes]:
    wanted = set(REQUIRED_COLUMNS)
    out: dict[str, bytes] = {}
    if path.is_dir():
        for name in wanted:
            p = path / name
            if p.is_file():
                out[name] = p.read_bytes()
        return out
    try:
        zf = zipfile.ZipFile(path)
    except zipfile.BadZipFile as exc:
        raise InputError(path, None, "is neither a GTFS directory nor a zip file") from exc
    with zf:
        for info in zf.infolist():
            base = info.filename.rsplit("/", 1)[-1]
            if base in wanted and base not in out:
                try:
                    out[base] = zf.read(info)
                except (zipfile.BadZipFile, OSError, EOFError, NotImplementedError) as exc:
                    raise InputError(
                        f"{path}!{info.filename}", None, f"cannot be read from the zip ({exc})"
                    ) from exc
    return out


def read_feed(path: str | Path, require_block_id: bool = True) -> GtfsFeed:
    """Read a GTFS feed from a zip file or a directory of ``.txt`` files.

    Parameters
    ----------
    path : str or Path
        Zip file or directory. Files may sit in one sub-folder of the zip.
    require_block_id : bool
        False (``--infer-blocks``): a ``trips.txt`` without ``block_id`` is read with an
        empty ``block_id`` column.

    Returns
    -------
    GtfsFeed

    Raises
    ------
    InputError
        The path does not exist, a required file is missing (``trips.txt``,
        ``stop_times.txt``, ``stops.txt`` and at least one of ``calendar.txt`` /
        ``calendar_dates.txt``) or a required column is missing (``trips.txt`` without
        ``block_id`` while ``require_block_id``: the message says the feed publishes no
        block_id and names ``--infer-blocks``).
    """
    path = Path(path)
    if not path.exists():
        raise InputError(path, None, "GTFS feed not found (expected a zip file or a directory)")
    raw = _raw_files(path)

    def src(name: str) -> str:
        return f"{path}/{name}" if path.is_dir() else f"{path}!{name}"

    for name in ("trips.txt", "stop_times.txt", "stops.txt"):
        if name not in raw:
            raise InputError(src(name), None, "required GTFS file is missing from the feed")
    if "calendar.txt" not in raw and "calendar_dates.txt" not in raw:
        raise InputError(
            src("calendar.txt"),
            None,
            "the feed has neither calendar.txt nor calendar_dates.txt; one is required",
        )
    tables: dict[str, pd.DataFrame | None] = {}
    for name in REQUIRED_COLUMNS:
        if name in raw:
            df = _read_table(raw[name], src(name))
            _check_columns(df, name, src(name), require_block_id)
            tables[name] = df
        else:
            tables[name] = None
    return GtfsFeed(
        path=path,
        trips=tables["trips.txt"],
        stop_times=tables["stop_times.txt"],
        stops=tables["stops.txt"],
        calendar=tables["calendar.txt"],
        calendar_dates=tables["calendar_dates.txt"],
        shapes=tables["shapes.txt"],
        routes=tables["routes.txt"],
    )


def parse_gtfs_time(
    value: str, source: str | None = None, row: int | None = None, column: str | None = None
) -> int:
    """Parse a GTFS ``HH:MM:SS`` time into seconds after service-day midnight.

    Hours may exceed 23 (trips running past midnight): ``"25:10:00"`` -> 90600.

    Parameters
    ----------
    value : str
        The time text.
    source, row, column : optional
        File, 0-based data row and column, used in the error message.

    Returns
    -------
    int [s]

    Raises
    ------
    InputError
        ``value`` is not ``H:MM:SS`` / ``HH:MM:SS`` with minutes and seconds below 60.
    """
    m = _TIME_RE.match(value) if isinstance(value, str) else None
    if m is None:
        raise InputError(
            source,
            _where(row, column),
            f"bad GTFS time {value!r}; expected HH:MM:SS (hours may exceed 23, e.g. 25:10:00)",
        )
    return int(m.group(1)) * 3600 + int(m.group(2)) * 60 + int(m.group(3))


def _where(row: int | None, column: str | None) -> str | None:
    parts = []
    if row is not None:
        parts.append(f"row {row + 1} (line {row + 2})")
    if column is not None:
        parts.append(f"column '{column}'")
    return ", ".join(parts) or None


def parse_gtfs_times(
    values: pd.Series, source: str | None = None, column: str | None = None
) -> np.ndarray:
    """Vectorised :func:`parse_gtfs_time` for a Series of time texts.

    Parameters
    ----------
    values : pandas.Series of str
        Time texts; the index is taken as the 0-based data row of the file.
    source, column : optional
        File and column for the error message.

    Returns
    -------
    numpy.ndarray of int64 [s]

    Raises
    ------
    InputError
        Naming the row (from the index) and value of the first bad time.
    """
    parts = values.astype(str).str.extract(_TIME_PATTERN)
    bad = parts[0].isna().to_numpy()
    if bad.any():
        i = int(np.argmax(bad))
        label = values.index[i]
        row = int(label) if isinstance(label, (int, np.integer)) else None
        parse_gtfs_time(str(values.iloc[i]), source, row, column)  # raises
    p = parts.to_numpy(dtype=np.int64)
    return p[:, 0] * 3600 + p[:, 1] * 60 + p[:, 2]


def _parse_date(text: str, source: str, row: int, column: str) -> dt.date:
    try:
        return dt.datetime.strptime(text.strip(), "%Y%m%d").date()
    except ValueError as exc:
        raise InputError(
            source, _where(row, column), f"bad date {text!r}; expected YYYYMMDD"
        ) from exc


def active_service_ids(feed: GtfsFeed, service_date: dt.date) -> frozenset[str]:
    """Service ids running on ``service_date``.

    A service from ``calendar.txt`` runs when ``start_date <= service_date <= end_date`` and
    the weekday flag is 1; ``calendar_dates.txt`` then adds (``exception_type`` 1) or removes
    (``exception_type`` 2) services on that date.

    Parameters
    ----------
    feed : GtfsFeed
    service_date : datetime.date

    Returns
    -------
    frozenset of str

    Raises
    ------
    InputError
        A bad date, weekday flag or exception_type.
    """
    active: set[str] = set()
    weekday = _WEEKDAYS[service_date.weekday()]
    if feed.calendar is not None:
        src = feed.source("calendar.txt")
        for row, rec in enumerate(feed.calendar.itertuples(index=False)):
            rec_d = rec._asdict()
            flag = str(rec_d[weekday]).strip()
            if flag not in ("0", "1"):
                raise InputError(src, _where(row, weekday), f"bad flag {flag!r}; expected 0 or 1")
            start = _parse_date(str(rec_d["start_date"]), src, row, "start_date")
            end = _parse_date(str(rec_d["end_date"]), src, row, "end_date")
            if flag == "1" and start <= service_date <= end:
                active.add(str(rec_d["service_id"]))
    if feed.calendar_dates is not None:
        src = feed.source("calendar_dates.txt")
        cd = feed.calendar_dates
        for row, (sid, day, kind) in enumerate(
            zip(cd["service_id"], cd["date"], cd["exception_type"], strict=True)
        ):
            if _parse_date(str(day), src, row, "date") != service_date:
                continue
            kind = str(kind).strip()
            if kind == "1":
                active.add(str(sid))
            elif kind == "2":
                active.discard(str(sid))
            else:
                raise InputError(
                    src, _where(row, "exception_type"), f"bad value {kind!r}; expected 1 or 2"
                )
    return frozenset(active)
