"""Reader of EnergyPlus weather (EPW) files: 8 header lines, 35 fields a row, hour 1-24
in local standard time with the offset of the ``LOCATION`` header; typical-year files
with mixed years get one common year.
"""

from __future__ import annotations

import csv
import math
from datetime import UTC, datetime, timedelta
from pathlib import Path

from wrbus_opt.data.weather.parsing import parse_value
from wrbus_opt.data.weather.records import VARIABLES, ParsedRows
from wrbus_opt.errors import InputError

_EPW_FIELDS = 35
_EPW_VARS = (("temp_c", 6, "dry bulb temperature"), ("rh_pct", 8, "relative humidity"),
             ("wind_ms", 21, "wind speed"))  # fmt: skip
_EPW_MISSING = {"temp_c": (99.9,), "rh_pct": (999.0,), "wind_ms": (999.0,)}


def read_epw(
    text: str, path: Path, epw_year: int | None = None
) -> tuple[ParsedRows, set[str], list[str]]:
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
            v = parse_value(fields[col], path, line_no, f"field {col + 1} ({name})")
            vals[var] = math.nan if v in _EPW_MISSING[var] or v >= 9999 else v
        values.append(vals)
    notes = [f"EPW hour N stamped at N:00 local standard time, UTC offset {offset_h:+g} h"]
    years = [s[1] for s in stamps]
    if epw_year is None and any(b < a for a, b in zip(years, years[1:], strict=False)):
        leap = any(mo == 2 and d == 29 for _, _, mo, d, _ in stamps)
        epw_year = 2000 if leap else 2001
        notes.append(f"typical-year EPW (mixed years): rows given year {epw_year}")
    offset = timedelta(hours=offset_h)
    rows = ParsedRows()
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
        for name in VARIABLES:
            rows.values[name].append(vals[name])
    return rows, set(VARIABLES), notes
