"""Readers of NASA POWER hourly point API output, CSV (``-BEGIN HEADER-`` ...
``-END HEADER-``) and GeoJSON; UTC or Local Solar Time (offset from the longitude in
whole hours); fill values are missing.
"""

from __future__ import annotations

import csv
import json
import math
import re
from datetime import UTC, datetime, timedelta
from pathlib import Path

from wrbus_opt.data.weather.parsing import csv_rows, field_at, find_column, parse_value
from wrbus_opt.data.weather.records import ParsedRows
from wrbus_opt.errors import InputError

_NASA_VARS = {"temp_c": "T2M", "rh_pct": "RH2M", "wind_ms": "WS2M"}


def _lst_offset_from_longitude(lon_deg: float) -> timedelta:
    """NASA POWER Local Solar Time offset: longitude in 15-degree swaths, whole hours."""
    return timedelta(hours=math.floor(lon_deg / 15.0 + 0.5))


def read_nasa_csv(text: str, path: Path, tz: str) -> tuple[ParsedRows, set[str], list[str]]:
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
    idx = [find_column(header, (c,), path, header_line, True) for c in ("YEAR", "MO", "DY", "HR")]
    cols = {v: find_column(header, (p,), path, header_line, False) for v, p in _NASA_VARS.items()}
    if cols["temp_c"] is None:  # temperature drives every energy model, as in the other formats
        raise InputError(
            path, f"row {header_line}", f"missing required column 'T2M'; header is {header}"
        )
    rows = ParsedRows()
    for line_no, fields in csv_rows(text, header_line + 1):
        try:
            y, mo, d, h = (int(field_at(fields, i)) for i in idx)
            local = datetime(y, mo, d) + timedelta(hours=h)
        except ValueError:
            raise InputError(
                path, f"row {line_no}, columns YEAR,MO,DY,HR", f"invalid time {fields[:4]}"
            ) from None
        rows.times_utc.append((local - offset).replace(tzinfo=UTC))
        rows.lines.append(line_no)
        for var, i in cols.items():
            v = (
                math.nan
                if i is None
                else parse_value(field_at(fields, i), path, line_no, header[i])
            )
            rows.values[var].append(math.nan if v == fill else v)
    notes = [f"NASA POWER {m_std.group(1)}, UTC = time {0.0 - offset.total_seconds() / 3600:+g} h"]
    return rows, {v for v, i in cols.items() if i is not None}, notes


def read_nasa_json(text: str, path: Path, tz: str) -> tuple[ParsedRows, set[str], list[str]]:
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
    if not isinstance(header, dict):
        raise InputError(path, "header", f"expected an object, got {type(header).__name__}")
    try:
        fill = float(header.get("fill_value", -999.0))
    except (TypeError, ValueError):
        raise InputError(
            path, "header.fill_value", f"expected a number, got {header.get('fill_value')!r}"
        ) from None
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
    if not isinstance(params, dict) or "T2M" not in params:
        found = sorted(params) if isinstance(params, dict) else type(params).__name__
        raise InputError(
            path, "properties.parameter", f"missing required parameter 'T2M' (found: {found})"
        )
    for p in _NASA_VARS.values():
        if p in params and not isinstance(params[p], dict):
            raise InputError(
                path, f"properties.parameter.{p}",
                f"expected an object of YYYYMMDDHH: value, got {type(params[p]).__name__}",
            )  # fmt: skip
    present = {v for v, p in _NASA_VARS.items() if p in params}
    keys = sorted({k for p in _NASA_VARS.values() if p in params for k in params[p]})
    rows = ParsedRows()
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
