"""Read operator telemetry for :mod:`wrbus_opt.energy.calibrate`: one row per vehicle and day.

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
must exist. A row is never dropped: any bad value raises a one-line
:class:`~wrbus_opt.errors.InputError` naming the file, the row (1-based data row, the header
is row 0) and the field.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Iterable
from dataclasses import dataclass
from datetime import date
from pathlib import Path

import numpy as np

from wrbus_opt.errors import InputError

REQUIRED_COLUMNS: tuple[str, ...] = ("date", "vehicle_id", "km", "kwh")
OPTIONAL_COLUMNS: tuple[str, ...] = (
    "block_id", "ambient_c", "soc_start_pct", "soc_end_pct", "battery_kwh",
)  # fmt: skip
#: Plausible bounds on a telemetry row's energy intensity [kWh/km]: outside is a unit error.
MAX_KWH_PER_KM = 10.0
#: Plausible ambient range [degC].
AMBIENT_RANGE_C = (-60.0, 60.0)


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

    @property
    def n_rows(self) -> int:
        """``N``."""
        return len(self.km)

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
        raise InputError(path, f"row {row}, {field}", f"expected a number, got {text!r}") from None
    if not math.isfinite(value):
        raise InputError(path, f"row {row}, {field}", f"expected a finite number, got {text!r}")
    return value


def _optional(rec: dict, name: str, path: Path, row: int) -> float:
    text = (rec.get(name) or "").strip()
    return math.nan if text == "" else _number(text, path, row, name)


def read_telemetry(
    path: str | Path,
    block_ids: Iterable[str],
    weather_dates: Iterable[date],
    default_battery_kwh: float,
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

    Returns
    -------
    Telemetry

    Raises
    ------
    InputError
        Missing file or column, an empty file, non-numeric / negative / out-of-range values,
        an unparseable date or one outside the weather record, an unknown block, a row without
        energy, or a duplicate (date, vehicle_id, block_id) row.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(path, None, "telemetry file not found")
    blocks = {str(b) for b in block_ids}
    covered = set(weather_dates)
    first, last = (min(covered), max(covered)) if covered else (None, None)
    with path.open(newline="", encoding="utf-8-sig") as fh:
        reader = csv.DictReader(fh)
        header = [h.strip() for h in (reader.fieldnames or [])]
        reader.fieldnames = header
        for col in REQUIRED_COLUMNS:
            if col not in header:
                raise InputError(path, f"column {col!r}",
                                 f"missing; telemetry needs {REQUIRED_COLUMNS}")  # fmt: skip
        unknown = [h for h in header if h not in REQUIRED_COLUMNS + OPTIONAL_COLUMNS]
        if unknown:
            raise InputError(path, f"column {unknown[0]!r}",
                             f"unknown; expected {REQUIRED_COLUMNS + OPTIONAL_COLUMNS}")  # fmt: skip
        recs = list(reader)
    if not recs:
        raise InputError(path, None, "no telemetry rows")
    out: dict[str, list] = {k: [] for k in Telemetry.__dataclass_fields__ if k != "path"}
    seen: dict[tuple, int] = {}
    for i, rec in enumerate(recs, start=1):
        if None in rec:
            raise InputError(path, f"row {i}", "more fields than the header has")
        text = (rec.get("date") or "").strip()
        try:
            day = date.fromisoformat(text)
        except ValueError:
            raise InputError(path, f"row {i}, date", f"expected YYYY-MM-DD, got {text!r}") from None
        if day not in covered:
            raise InputError(path, f"row {i}, date",
                             f"{day} is outside the instance's weather record "
                             f"({first} .. {last}, complete days only)")  # fmt: skip
        vehicle = (rec.get("vehicle_id") or "").strip()
        if not vehicle:
            raise InputError(path, f"row {i}, vehicle_id", "empty")
        km = _number((rec.get("km") or "").strip(), path, i, "km")
        if km <= 0.0:
            raise InputError(path, f"row {i}, km", f"expected a distance > 0 km, got {km:g}")
        block = (rec.get("block_id") or "").strip()
        if block and block not in blocks:
            raise InputError(path, f"row {i}, block_id",
                             f"{block!r} is not a block of the instance (blocks.parquet)")  # fmt: skip
        ambient = _optional(rec, "ambient_c", path, i)
        if not (math.isnan(ambient) or AMBIENT_RANGE_C[0] <= ambient <= AMBIENT_RANGE_C[1]):
            raise InputError(path, f"row {i}, ambient_c",
                             f"{ambient:g} degC is outside {AMBIENT_RANGE_C}")  # fmt: skip
        kwh, source = _row_energy(rec, path, i, default_battery_kwh)
        if kwh / km > MAX_KWH_PER_KM:
            raise InputError(path, f"row {i}, kwh",
                             f"{kwh / km:.2f} kWh/km exceeds {MAX_KWH_PER_KM:g} kWh/km "
                             "(kWh and km in the right units?)")  # fmt: skip
        key = (day, vehicle, block)
        if key in seen:
            raise InputError(path, f"row {i}",
                             f"duplicate of row {seen[key]} (same date, vehicle_id, block_id)")  # fmt: skip
        seen[key] = i
        for name, value in (("day", day), ("vehicle_id", vehicle), ("km", km), ("kwh", kwh),
                            ("kwh_source", source), ("block_id", block), ("ambient_c", ambient),
                            ("row", i)):  # fmt: skip
            out[name].append(value)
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
    )


def _row_energy(rec: dict, path: Path, i: int, default_battery_kwh: float) -> tuple[float, str]:
    """The row's kWh out of the battery: the ``kwh`` field, else the SoC delta."""
    kwh = _optional(rec, "kwh", path, i)
    s0 = _optional(rec, "soc_start_pct", path, i)
    s1 = _optional(rec, "soc_end_pct", path, i)
    cap = _optional(rec, "battery_kwh", path, i)
    for name, val in (("soc_start_pct", s0), ("soc_end_pct", s1)):
        if not (math.isnan(val) or 0.0 <= val <= 100.0):
            raise InputError(path, f"row {i}, {name}", f"expected 0..100 %, got {val:g}")
    if not (math.isnan(cap) or cap > 0.0):
        raise InputError(path, f"row {i}, battery_kwh", f"expected > 0 kWh, got {cap:g}")
    if not math.isnan(kwh):
        if kwh < 0.0:
            raise InputError(path, f"row {i}, kwh", f"expected >= 0 kWh out of the battery, "
                             f"got {kwh:g}")  # fmt: skip
        return kwh, "kwh"
    if math.isnan(s0) or math.isnan(s1):
        raise InputError(path, f"row {i}, kwh",
                         "empty; give kwh or both soc_start_pct and soc_end_pct")  # fmt: skip
    if s1 > s0:
        raise InputError(path, f"row {i}, soc_end_pct",
                         f"{s1:g} % above soc_start_pct {s0:g} % (charged in service: give kwh)")  # fmt: skip
    cap = default_battery_kwh if math.isnan(cap) else cap
    return (s0 - s1) / 100.0 * cap, "soc"
