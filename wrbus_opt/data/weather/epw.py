"""EnergyPlus weather (EPW) files as weather input: the file is read by the format's one
reader (:func:`wrbus_opt.data.weather.epw_format.parse_epw`: 8 header lines, LOCATION, 35
fields a row, hour 1-24), and each row's dry bulb, humidity and wind are the observation at
:func:`~wrbus_opt.data.weather.epw_format.epw_instant` in local standard time with the offset
of the ``LOCATION`` header; typical-year files with mixed years get one common year.
"""

from __future__ import annotations

import math
from datetime import UTC, timedelta
from pathlib import Path

from wrbus_opt.data.weather.epw_format import (
    EPW_FIELD_INDEX,
    RECORD_FIELDS,
    RECORD_MISSING,
    epw_instant,
    parse_epw,
)
from wrbus_opt.data.weather.parsing import parse_value
from wrbus_opt.data.weather.records import VARIABLES, ParsedRows
from wrbus_opt.errors import InputError


def read_epw(
    text: str, path: Path, epw_year: int | None = None
) -> tuple[ParsedRows, set[str], list[str]]:
    epw = parse_epw(text, path)
    if not epw.rows:
        raise InputError(path, None, "no data rows after the 8 EPW header lines")
    columns = {var: EPW_FIELD_INDEX[field] for var, (field, _, _) in RECORD_FIELDS.items()}
    values: list[dict[str, float]] = []
    for line_no, fields in zip(epw.lines, epw.rows, strict=True):
        vals = {}
        for var, col in columns.items():
            name = RECORD_FIELDS[var][0].replace("_", " ")
            v = parse_value(fields[col], path, line_no, f"field {col + 1} ({name})")
            vals[var] = math.nan if v == RECORD_MISSING[var] or v >= 9999 else v
        values.append(vals)
    offset_h = epw.location.utc_offset_h
    notes = [f"EPW hour N stamped at N:00 local standard time, UTC offset {offset_h:+g} h"]
    years = [k[0] for k in epw.keys]
    if epw_year is None and any(b < a for a, b in zip(years, years[1:], strict=False)):
        leap = any(mo == 2 and d == 29 for _, mo, d, _ in epw.keys)
        epw_year = 2000 if leap else 2001
        notes.append(f"typical-year EPW (mixed years): rows given year {epw_year}")
    offset = timedelta(hours=offset_h)
    rows = ParsedRows()
    for line_no, (y, mo, d, h), vals in zip(epw.lines, epw.keys, values, strict=True):
        try:
            local = epw_instant(epw_year if epw_year is not None else y, mo, d, h)
        except ValueError:
            raise InputError(
                path, f"row {line_no}, fields 1-3", f"invalid date {y}-{mo}-{d}"
            ) from None
        rows.times_utc.append((local - offset).replace(tzinfo=UTC))
        rows.lines.append(line_no)
        for name in VARIABLES:
            rows.values[name].append(vals[name])
    return rows, set(VARIABLES), notes
