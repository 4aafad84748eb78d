"""Read operator telemetry for :mod:`wrbus_opt.energy.calibration.fit`: one row per vehicle and day.

Columns (CSV with a header; order free):

=============== ======== ===================================================================
column          required meaning
=============== ======== ===================================================================
``date``        yes      service date ``YYYY-MM-DD`` (must lie in the instance's weather)
``vehicle_id``  yes      vehicle identifier (text)
``km``          yes      distance driven that day [km] (> 0)
``kwh``         yes*     energy out of the battery that day [kWh] (>= 0)
``block_id``    no       the instance block the vehicle ran (must exist in ``blocks.parquet``);
                         empty = a fleet-level row (modelled at the fleet's mean kWh/km)
``ambient_c``   no       the day's mean ambient temperature [degC] (default: the instance
                         weather over the service hours)
``soc_start_pct``, ``soc_end_pct`` no  state of charge at pull-out / pull-in [%] (0..100)
``battery_kwh`` no       usable battery capacity [kWh] for the SoC columns (default: the
                         catalogue's ``battery_usable_kwh``)
=============== ======== ===================================================================

(*) ``kwh`` may be empty on a row that gives ``soc_start_pct`` and ``soc_end_pct``: then
``kwh = (soc_start_pct - soc_end_pct) / 100 * battery_kwh`` (``kwh_source = "soc"``). The column
must exist. The file must be UTF-8 text (a byte-order mark is allowed).

By default no row is dropped: the first bad value raises a one-line
:class:`~wrbus_opt.errors.InputError` naming the file, the row (1-based data row, the header
is row 0) and the column. With ``drop_invalid`` a row that fails a check is set aside instead
(:class:`RejectedRow`: its fields, row number and reason) and the others are returned; what is
wrong with the file itself (not UTF-8, empty, a missing, unknown or repeated column) is still
an error.
"""

from __future__ import annotations

import csv
import io
import math
from collections import Counter
from collections.abc import Iterable
from dataclasses import dataclass
from datetime import date
from pathlib import Path

import numpy as np

from wrbus_opt.errors import InputError
from wrbus_opt.io import write_text_atomic

REQUIRED_COLUMNS: tuple[str, ...] = ("date", "vehicle_id", "km", "kwh")
OPTIONAL_COLUMNS: tuple[str, ...] = (
    "block_id", "ambient_c", "soc_start_pct", "soc_end_pct", "battery_kwh",
)  # fmt: skip
#: Plausible bounds on a telemetry row's energy intensity [kWh/km]: outside is a unit error.
MAX_KWH_PER_KM = 10.0
#: Plausible ambient range [degC].
AMBIENT_RANGE_C = (-60.0, 60.0)
_BOM = b"\xef\xbb\xbf"


@dataclass(frozen=True)
class RejectedRow:
    """A telemetry row set aside by ``drop_invalid``.

    Attributes
    ----------
    row : int
        1-based data row in the file (the header is row 0).
    fields : tuple of str
        The row's text, one per header column (``""`` where the row is short).
    reason : str
        The check it failed, short (``"zero km"``, ``"duplicate"``, ...): the key it is counted
        under.
    detail : str
        The one-line error the row gives without ``drop_invalid`` (without the file name).
    """

    row: int
    fields: tuple[str, ...]
    reason: str
    detail: str


class RowError(InputError):
    """A bad telemetry row: :class:`~wrbus_opt.errors.InputError` with the check's ``reason``."""

    def __init__(self, path: Path, row: int, column: str | None, reason: str,
                 message: str) -> None:  # fmt: skip
        where = f"row {row}" + ("" if column is None else f", column {column!r}")
        super().__init__(path, where, message)
        self.reason = reason


@dataclass(frozen=True)
class Telemetry:
    """Validated telemetry rows (arrays of shape (N,), in file order).

    Attributes
    ----------
    path : Path
    day : numpy.ndarray of datetime.date
    vehicle_id : numpy.ndarray of str
    km : numpy.ndarray [km]
    kwh : numpy.ndarray [kWh]
        Energy out of the battery.
    kwh_source : numpy.ndarray of str
        ``"kwh"`` (given) or ``"soc"`` (from the SoC delta).
    block_id : numpy.ndarray of str
        ``""`` on fleet-level rows.
    ambient_c : numpy.ndarray [degC]
        NaN where not given.
    row : numpy.ndarray of int
        1-based data row in the file.
    header : tuple of str
        The file's columns, in file order.
    rejected : tuple of RejectedRow
        Rows set aside (only with ``drop_invalid``; else always empty).
    """

    path: Path
    day: np.ndarray
    vehicle_id: np.ndarray
    km: np.ndarray
    kwh: np.ndarray
    kwh_source: np.ndarray
    block_id: np.ndarray
    ambient_c: np.ndarray
    row: np.ndarray
    header: tuple[str, ...] = ()
    rejected: tuple[RejectedRow, ...] = ()

    @property
    def n_rows(self) -> int:
        """``N`` (rows kept)."""
        return len(self.km)

    @property
    def n_rows_read(self) -> int:
        """Data rows in the file: kept + rejected."""
        return self.n_rows + len(self.rejected)

    @property
    def rejected_by_reason(self) -> dict[str, int]:
        """Rejected rows per reason, most frequent first (ties: first seen first)."""
        return dict(Counter(r.reason for r in self.rejected).most_common())

    def rejected_summary(self) -> str:
        """``"zero km: 10, duplicate: 2"`` (:attr:`rejected_by_reason`)."""
        return ", ".join(f"{k}: {v:,}" for k, v in self.rejected_by_reason.items())

    @property
    def is_block_level(self) -> np.ndarray:
        """Rows naming a block."""
        return self.block_id != ""

    @property
    def dates(self) -> list[date]:
        """Distinct dates, ascending."""
        return sorted(set(self.day.tolist()))


def _number(text: str, path: Path, row: int, field: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise RowError(path, row, field, f"non-numeric {field}",
                       f"expected a number, got {text!r}") from None  # fmt: skip
    if not math.isfinite(value):
        raise RowError(path, row, field, f"non-finite {field}",
                       f"expected a finite number, got {text!r}")  # fmt: skip
    return value


def _optional(rec: dict, name: str, path: Path, row: int) -> float:
    text = (rec.get(name) or "").strip()
    return math.nan if text == "" else _number(text, path, row, name)


def _decode(path: Path) -> str:
    """The file's text; a one-line error where it is not UTF-8 (its line and byte offset)."""
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise InputError(path, None, f"cannot read the telemetry file: {exc.strerror}") from None
    skip = len(_BOM) if data.startswith(_BOM) else 0
    try:
        return data[skip:].decode("utf-8")
    except UnicodeDecodeError as exc:
        at = skip + exc.start
        line = data.count(b"\n", 0, at) + 1
        raise InputError(path, f"line {line}, byte offset {at}",
                         f"byte 0x{data[at]:02x} is not UTF-8: the telemetry file must be "
                         "UTF-8 text; re-save it as UTF-8 (e.g. 'CSV UTF-8' in a spreadsheet's "
                         "Save As, or iconv -f WINDOWS-1252 -t UTF-8)") from None  # fmt: skip


def _read_rows(path: Path) -> tuple[list[str], list[list[str]]]:
    """Header (stripped) and the non-blank data rows of the CSV, with the file-level checks."""
    reader = csv.reader(io.StringIO(_decode(path), newline=""))
    try:
        rows = [r for r in reader if r]
    except csv.Error as exc:
        raise InputError(path, f"line {reader.line_num}", f"not readable as CSV: {exc}") from None
    if not rows:
        raise InputError(path, None, "empty file: expected a header line "
                         f"{','.join(REQUIRED_COLUMNS)}[,...] and one row per vehicle and day")  # fmt: skip
    header = [h.strip() for h in rows[0]]
    for col in REQUIRED_COLUMNS:
        if col not in header:
            raise InputError(path, f"column {col!r}", f"missing; telemetry needs {REQUIRED_COLUMNS}")
    unknown = [h for h in header if h not in REQUIRED_COLUMNS + OPTIONAL_COLUMNS]
    if unknown:
        raise InputError(path, f"column {unknown[0]!r}",
                         f"unknown; expected {REQUIRED_COLUMNS + OPTIONAL_COLUMNS}")  # fmt: skip
    repeated = [h for i, h in enumerate(header) if h in header[:i]]
    if repeated:
        raise InputError(path, f"column {repeated[0]!r}", "appears twice in the header")
    if len(rows) == 1:
        raise InputError(path, None, "no telemetry rows (only the header)")
    return header, rows[1:]


@dataclass(frozen=True)
class _RowChecks:
    """What a row is checked against (see :func:`read_telemetry`)."""

    path: Path
    blocks: frozenset[str]
    covered: frozenset[date]
    default_battery_kwh: float

    def check(self, rec: dict[str, str], i: int) -> tuple[date, str, float, float, str, str, float]:
        """``(day, vehicle, km, kwh, kwh_source, block, ambient)`` of row ``i``, or
        :class:`RowError`."""
        path = self.path
        text = (rec.get("date") or "").strip()
        try:
            day = date.fromisoformat(text)
        except ValueError:
            raise RowError(path, i, "date", "not a date",
                           f"expected YYYY-MM-DD, got {text!r}") from None  # fmt: skip
        if day not in self.covered:
            span = (f"{min(self.covered)} .. {max(self.covered)}, complete days only"
                    if self.covered else "no complete day")  # fmt: skip
            raise RowError(path, i, "date", "date outside the weather record",
                           f"{day} is outside the instance's weather record ({span})")  # fmt: skip
        vehicle = (rec.get("vehicle_id") or "").strip()
        if not vehicle:
            raise RowError(path, i, "vehicle_id", "no vehicle_id", "empty")
        km = _number((rec.get("km") or "").strip(), path, i, "km")
        if km <= 0.0:
            raise RowError(path, i, "km", "zero km" if km == 0.0 else "negative km",
                           f"expected a distance > 0 km, got {km:g}")  # fmt: skip
        block = (rec.get("block_id") or "").strip()
        if block and block not in self.blocks:
            raise RowError(path, i, "block_id", "unknown block",
                           f"{block!r} is not a block of the instance (blocks.parquet)")  # fmt: skip
        ambient = _optional(rec, "ambient_c", path, i)
        if not (math.isnan(ambient) or AMBIENT_RANGE_C[0] <= ambient <= AMBIENT_RANGE_C[1]):
            raise RowError(path, i, "ambient_c", "ambient_c out of range",
                           f"{ambient:g} degC is outside {AMBIENT_RANGE_C}")  # fmt: skip
        kwh, source = _row_energy(rec, path, i, self.default_battery_kwh)
        if kwh / km > MAX_KWH_PER_KM:
            raise RowError(path, i, "kwh", "kWh/km too high",
                           f"{kwh / km:.2f} kWh/km exceeds {MAX_KWH_PER_KM:g} kWh/km "
                           "(kWh and km in the right units?)")  # fmt: skip
        return day, vehicle, km, kwh, source, block, ambient


def read_telemetry(
    path: str | Path,
    block_ids: Iterable[str],
    weather_dates: Iterable[date],
    default_battery_kwh: float,
    drop_invalid: bool = False,
) -> Telemetry:
    """Read and validate a telemetry CSV.

    Parameters
    ----------
    path : path
    block_ids : iterable of str
        The instance's blocks (``block_id`` values must be among them).
    weather_dates : iterable of datetime.date
        Dates the instance weather covers completely (a row's date must be one of them).
    default_battery_kwh : float [kWh]
        Battery capacity for SoC-derived energy when the row has no ``battery_kwh``.
    drop_invalid : bool
        Set a row that fails a check aside (``Telemetry.rejected``) instead of raising. Every
        row may be set aside: the result then has no rows, and the caller decides.

    Returns
    -------
    Telemetry

    Raises
    ------
    InputError
        A missing or non-UTF-8 file, an empty file, a missing, unknown or repeated column;
        without ``drop_invalid`` also the first bad row (:class:`RowError`): non-numeric /
        negative / zero / out-of-range values, an unparseable date or one outside the weather
        record, an unknown block, a row without energy, a duplicate (date, vehicle_id,
        block_id) row, more fields than the header.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(path, None, "telemetry file not found")
    header, rows = _read_rows(path)
    checks = _RowChecks(path, frozenset(str(b) for b in block_ids), frozenset(weather_dates),
                        float(default_battery_kwh))  # fmt: skip
    names = ("day", "vehicle_id", "km", "kwh", "kwh_source", "block_id", "ambient_c")
    out: dict[str, list] = {k: [] for k in (*names, "row")}
    rejected: list[RejectedRow] = []
    seen: dict[tuple, int] = {}
    for i, fields in enumerate(rows, start=1):
        try:
            if len(fields) > len(header):
                raise RowError(path, i, None, "more fields than the header",
                               f"{len(fields)} fields, more than the header's {len(header)}")  # fmt: skip
            values = checks.check(dict(zip(header, fields, strict=False)), i)
            key = (values[0], values[1], values[5])
            if key in seen:
                raise RowError(path, i, None, "duplicate",
                               f"duplicate of row {seen[key]} (same date, vehicle_id, block_id)")  # fmt: skip
        except RowError as exc:
            if not drop_invalid:
                raise
            padded = tuple(fields[: len(header)]) + ("",) * max(len(header) - len(fields), 0)
            detail = ": ".join(p for p in (exc.where, exc.message) if p)
            rejected.append(RejectedRow(i, padded, exc.reason, detail))
            continue
        seen[key] = i
        for name, value in zip(names, values, strict=True):
            out[name].append(value)
        out["row"].append(i)
    return Telemetry(
        path=path,
        day=np.array(out["day"], dtype=object),
        vehicle_id=np.array(out["vehicle_id"], dtype=str),
        km=np.array(out["km"], dtype=float),
        kwh=np.array(out["kwh"], dtype=float),
        kwh_source=np.array(out["kwh_source"], dtype=str),
        block_id=np.array(out["block_id"], dtype=object).astype(str),
        ambient_c=np.array(out["ambient_c"], dtype=float),
        row=np.array(out["row"], dtype=np.int64),
        header=tuple(header),
        rejected=tuple(rejected),
    )


def write_rejected_rows(tel: Telemetry, path: str | Path) -> Path:
    """Write ``tel.rejected`` as CSV: ``row``, the file's columns as they were, ``reason``,
    ``detail`` (a header only when nothing was set aside)."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(["row", *tel.header, "reason", "detail"])
    for r in tel.rejected:
        writer.writerow([r.row, *r.fields, r.reason, r.detail])
    path = Path(path)
    write_text_atomic(path, buf.getvalue())
    return path


def _row_energy(rec: dict, path: Path, i: int, default_battery_kwh: float) -> tuple[float, str]:
    """The row's kWh out of the battery: the ``kwh`` field, else the SoC delta."""
    kwh = _optional(rec, "kwh", path, i)
    s0 = _optional(rec, "soc_start_pct", path, i)
    s1 = _optional(rec, "soc_end_pct", path, i)
    cap = _optional(rec, "battery_kwh", path, i)
    for name, val in (("soc_start_pct", s0), ("soc_end_pct", s1)):
        if not (math.isnan(val) or 0.0 <= val <= 100.0):
            raise RowError(path, i, name, f"{name} out of range", f"expected 0..100 %, got {val:g}")
    if not (math.isnan(cap) or cap > 0.0):
        raise RowError(path, i, "battery_kwh", "battery_kwh not > 0",
                       f"expected > 0 kWh, got {cap:g}")  # fmt: skip
    if not math.isnan(kwh):
        if kwh < 0.0:
            raise RowError(path, i, "kwh", "negative kwh",
                           f"expected >= 0 kWh out of the battery, got {kwh:g}")  # fmt: skip
        return kwh, "kwh"
    if math.isnan(s0) or math.isnan(s1):
        raise RowError(path, i, "kwh", "no energy",
                       "empty; give kwh or both soc_start_pct and soc_end_pct")  # fmt: skip
    if s1 > s0:
        raise RowError(path, i, "soc_end_pct", "charged in service",
                       f"{s1:g} % above soc_start_pct {s0:g} % (charged in service: give kwh)")  # fmt: skip
    cap = default_battery_kwh if math.isnan(cap) else cap
    return (s0 - s1) / 100.0 * cap, "soc"
