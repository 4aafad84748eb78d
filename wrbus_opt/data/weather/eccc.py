"""Reader of ECCC hourly bulk CSV files (legacy and current layouts); time stamps are
Local Standard Time, converted to UTC with the zone's standard offset; wind km/h ->
m/s; values flagged ``M`` are missing.

ECCC inserts special observations between the hours (e.g. ``2011-04-17 21:05`` at Toronto
Pearson): such a row is set aside, not used, and listed in ``ParsedRows.offhour`` so the
build can count and report it. A whole hour given twice is an error (LST has no repeated
hour).
"""

from __future__ import annotations

import csv
import math
from datetime import UTC, datetime, timedelta
from pathlib import Path

from wrbus_opt.data.weather.parsing import (
    csv_rows,
    field_at,
    find_column,
    normalise_name,
    parse_value,
)
from wrbus_opt.data.weather.records import KMH_TO_MS, OffHourRow, ParsedRows
from wrbus_opt.data.weather.timezones import standard_offset
from wrbus_opt.errors import InputError

_ECCC_VARS = (
    ("temp_c", ("Temp (°C)", "Temp (C)"), ("Temp Flag",), 1.0),
    ("rh_pct", ("Rel Hum (%)",), ("Rel Hum Flag",), 1.0),
    ("wind_ms", ("Wind Spd (km/h)",), ("Wind Spd Flag",), KMH_TO_MS),
)


def read_eccc(text: str, path: Path, tz: str) -> tuple[ParsedRows, set[str], list[str]]:
    lines = text.splitlines()
    header_line = None
    for i, line in enumerate(lines[:60]):
        fields = [normalise_name(f) for f in next(csv.reader([line]), [])]
        if any(f.startswith("date/time") for f in fields):
            header_line = i + 1
            break
    if header_line is None:
        raise InputError(path, None, "missing required column 'Date/Time' (ECCC header row)")
    header = next(csv.reader([lines[header_line - 1]]))
    i_time = find_column(header, ("Date/Time (LST)", "Date/Time"), path, header_line, True)
    if i_time is None:  # find_column raises for a required column; this is for the type checker
        raise InputError(path, f"line {header_line}", "missing required column 'Date/Time'")
    cols = {}
    for var, names, flags, factor in _ECCC_VARS:
        i_val = find_column(header, names, path, header_line, var == "temp_c")
        i_flag = find_column(header, flags, path, header_line, False)
        cols[var] = (i_val, i_flag, factor, names[0])
    present = {v for v, (i_val, _, _, _) in cols.items() if i_val is not None}
    rows = ParsedRows()
    offset: timedelta | None = None
    time_name = header[i_time]
    seen: dict[datetime, int] = {}
    for line_no, fields in csv_rows(text, header_line + 1):
        stamp = field_at(fields, i_time).strip()
        try:
            local = datetime.strptime(stamp, "%Y-%m-%d %H:%M")
        except ValueError:
            raise InputError(
                path,
                f"row {line_no}, column {time_name!r}",
                f"expected time 'YYYY-MM-DD HH:MM', got {stamp!r}",
            ) from None
        if local.minute:
            rows.offhour.append(OffHourRow(line_no, stamp))
            continue
        if local in seen:
            raise InputError(
                path,
                f"row {line_no}, column {time_name!r}",
                f"hour {stamp} repeats row {seen[local]}; expected each hour once",
            )
        seen[local] = line_no
        if offset is None:
            offset = standard_offset(tz, local.year)
        rows.times_utc.append((local - offset).replace(tzinfo=UTC))
        rows.lines.append(line_no)
        for var, (i_val, i_flag, factor, name) in cols.items():
            if i_val is None:
                rows.values[var].append(math.nan)
                continue
            flag = field_at(fields, i_flag).strip().upper()
            value = parse_value(field_at(fields, i_val), path, line_no, name)
            rows.values[var].append(math.nan if flag == "M" else value * factor)
    notes = []
    if offset is not None:
        notes.append(f"Local Standard Time, UTC = LST {0.0 - offset.total_seconds() / 3600:+g} h")
    return rows, present, notes
