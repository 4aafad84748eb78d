"""Reader of weatherstats.ca hourly CSV files: ``date_time_local`` stamps in local civil
time with DST, with or without a zone abbreviation, resolved to UTC by
:func:`~wrbus_opt.data.weather.timezones.resolve_local_times`; wind km/h -> m/s.
"""

from __future__ import annotations

import csv
import math
import re
from datetime import datetime
from pathlib import Path

from wrbus_opt.data.weather.parsing import (
    check_whole_hour,
    csv_rows,
    field_at,
    find_column,
    parse_value,
)
from wrbus_opt.data.weather.records import KMH_TO_MS, VARIABLES, ParsedRows
from wrbus_opt.data.weather.timezones import resolve_local_times, zone_info
from wrbus_opt.errors import InputError

_WS_ISO = re.compile(r"^(\d{4}-\d{2}-\d{2} \d{1,2}:\d{2}(?::\d{2})?)(?:\s+([A-Za-z]{2,5}))?$")
_WS_US = re.compile(r"^(\d{1,2}/\d{1,2}/\d{4} \d{1,2}:\d{2}(?::\d{2})?)$")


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


def read_weatherstats(text: str, path: Path, tz: str) -> tuple[ParsedRows, set[str], list[str]]:
    header = next(csv.reader([text.splitlines()[0]]))
    i_time = find_column(header, ("date_time_local",), path, 1, True)
    i_temp = find_column(header, ("temperature",), path, 1, True)
    i_rh = find_column(header, ("relative_humidity",), path, 1, False)
    i_wind = find_column(header, ("wind_speed",), path, 1, False)
    cols = {"temp_c": (i_temp, 1.0), "rh_pct": (i_rh, 1.0), "wind_ms": (i_wind, KMH_TO_MS)}
    present = {v for v, (i, _) in cols.items() if i is not None}
    zone = zone_info(tz)
    parsed: list[tuple[int, datetime, str | None, dict[str, float]]] = []
    for line_no, fields in csv_rows(text, 2):
        stamp = field_at(fields, i_time).strip()
        got = _parse_ws_time(stamp)
        if got is None:
            raise InputError(
                path,
                f"row {line_no}, column 'date_time_local'",
                f"expected time 'YYYY-MM-DD HH:MM:SS ZZZ' or 'M/D/YYYY H:MM', got {stamp!r}",
            )
        local, abbr = got
        check_whole_hour(local, path, line_no, "date_time_local")
        vals = {}
        for var, (i, factor) in cols.items():
            name = header[i] if i is not None else var
            vals[var] = (
                math.nan if i is None else parse_value(field_at(fields, i), path, line_no, name)
            ) * factor
        parsed.append((line_no, local, abbr, vals))
    if not parsed:
        raise InputError(path, None, "no data rows; expected hourly weather data")
    notes: list[str] = []
    utc = resolve_local_times(parsed, zone, tz, path, notes)
    rows = ParsedRows()
    for (line_no, _, _, vals), t in zip(parsed, utc, strict=True):
        if t is None:
            continue
        rows.times_utc.append(t)
        rows.lines.append(line_no)
        for v in VARIABLES:
            rows.values[v].append(vals[v])
    return rows, present, notes
