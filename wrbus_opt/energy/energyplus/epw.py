"""EPW weather file of a reference year from an observed hourly record.

EPW conventions used here: rows are local *standard* time (no DST), hour
``h`` = 1..24 of a day is the hour *ending* at ``h``:00, and the instantaneous
fields (dry bulb, RH, wind) of row ``(month, day, h)`` are the observation at
``date + h`` hours LST (so hour 24 of Dec 31 is Jan 1 00:00 of the next year).
The UTC offset comes from the template's LOCATION header (-5 for Toronto).

Field provenance (reported in :class:`EpwReport`):

- from the record: dry bulb temperature, relative humidity, wind speed;
- derived: dew point from the written T and RH (Magnus formula, not copied
  from the record); horizontal infrared sky radiation is set to 9999
  ("missing") so EnergyPlus derives it from the written T, dew point and the
  template's opaque sky cover instead of pairing the template's IR with a
  different temperature; the year column is the reference year;
- from the template, by hour of year: every other field (solar and
  illuminance, pressure, sky cover, wind direction, visibility, precipitation,
  snow, albedo, data-source flags), plus T/RH/wind in hours the record lacks.

Leap years: the 24 EPW rows of Feb 29 are dropped (8,760 rows always).

The format (fields, LOCATION header, template reader, hour keys) is in
:mod:`wrbus_opt.data.weather.epw_format`.
"""

from __future__ import annotations

import calendar
import datetime as dt
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from wrbus_opt.data.weather.epw_format import (
    EPW_FIELD_INDEX,
    FIELDS_DERIVED,
    FIELDS_FROM_RECORD,
    FIELDS_FROM_TEMPLATE,
    RECORD_FIELDS,
    EpwLocation,
    EpwTemplate,
    epw_hour_keys,
    epw_instants_lst,
    read_epw_template,
    to_local_standard,
)
from wrbus_opt.errors import InputError
from wrbus_opt.io import write_text_atomic


@dataclass(frozen=True)
class EpwReport:
    """What :func:`write_epw` wrote and where each field came from.

    Parameters
    ----------
    path : Path
        The EPW written.
    year : int
        Reference year (local standard time).
    fields_from_record, fields_derived, fields_from_template : tuple[str, ...]
        EPW field names by provenance (see the module docstring).
    hours_filled_from_template : dict[str, int]
        Per record field, the number of the 8,760 rows where the record had no
        value and the template's value was written instead.
    leap_day_dropped : bool
        True when ``year`` is a leap year and the rows of Feb 29 were dropped.
    notes : tuple[str, ...]
        Human-readable statements of the conventions used.
    """

    path: Path
    year: int
    fields_from_record: tuple[str, ...]
    fields_derived: tuple[str, ...]
    fields_from_template: tuple[str, ...]
    hours_filled_from_template: dict[str, int] = field(default_factory=dict)
    leap_day_dropped: bool = False
    notes: tuple[str, ...] = ()

    def to_dict(self) -> dict:
        """JSON-ready dictionary."""
        return {
            "path": str(self.path),
            "year": self.year,
            "fields_from_record": list(self.fields_from_record),
            "fields_derived": list(self.fields_derived),
            "fields_from_template": list(self.fields_from_template),
            "hours_filled_from_template": dict(self.hours_filled_from_template),
            "leap_day_dropped": self.leap_day_dropped,
            "notes": list(self.notes),
        }


def validate_weather(weather: pd.DataFrame, source: str = "weather") -> pd.DataFrame:
    """Check the hourly weather frame and return it indexed by UTC time.

    Parameters
    ----------
    weather : pandas.DataFrame
        Columns ``time_utc`` (tz-aware), ``temp_c`` [degC], ``rh_pct`` [%],
        ``wind_ms`` [m/s]; NaN marks a missing value.

    Returns
    -------
    pandas.DataFrame
        ``temp_c, rh_pct, wind_ms`` as float, indexed by ``time_utc`` (UTC).

    Raises
    ------
    InputError
        On a missing column, naive or missing times, duplicate times, times
        not on the hour, non-numeric values or values outside plausible ranges.
    """
    needed = ["time_utc", *RECORD_FIELDS]
    missing = [c for c in needed if c not in weather.columns]
    if missing:
        raise InputError(source, None, f"missing column(s) {missing}; need {needed}")
    times = weather["time_utc"]
    if not isinstance(times.dtype, pd.DatetimeTZDtype):
        raise InputError(source, "column 'time_utc'", "expected tz-aware datetimes (UTC)")
    if times.isna().any():
        row = int(np.flatnonzero(times.isna().to_numpy())[0])
        raise InputError(source, f"row {row}, column 'time_utc'", "missing time")
    times = pd.DatetimeIndex(times).tz_convert("UTC")
    dup = times.duplicated()
    if dup.any():
        row = int(np.flatnonzero(dup)[0])
        raise InputError(source, f"row {row}, column 'time_utc'", f"duplicate time {times[row]}")
    off_hour = np.asarray(times != times.floor("h"))
    if off_hour.any():
        row = int(np.flatnonzero(off_hour)[0])
        raise InputError(
            source,
            f"row {row}, column 'time_utc'",
            f"{times[row]} is not on the hour; expected hourly observations",
        )
    out = pd.DataFrame(index=pd.DatetimeIndex(times, name="time_utc"))
    for column, (_, low, high) in RECORD_FIELDS.items():
        try:
            values = pd.to_numeric(weather[column], errors="raise").to_numpy(dtype=float)
        except (ValueError, TypeError) as exc:
            raise InputError(source, f"column '{column}'", f"non-numeric value ({exc})") from exc
        bad = ~np.isnan(values) & ((values < low) | (values > high))
        if bad.any():
            row = int(np.flatnonzero(bad)[0])
            raise InputError(
                source,
                f"row {row}, column '{column}'",
                f"{values[row]} outside the plausible range [{low}, {high}]",
            )
        out[column] = values
    return out.sort_index()


def dew_point_c(temp_c: np.ndarray, rh_pct: np.ndarray) -> np.ndarray:
    """Dew point from dry bulb and relative humidity (Magnus formula).

    Parameters
    ----------
    temp_c : numpy.ndarray [degC]
    rh_pct : numpy.ndarray [%]
        Values are clipped to [1, 100] before use.

    Returns
    -------
    numpy.ndarray [degC]

    Notes
    -----
    ``gamma = ln(RH/100) + a T / (b + T)``, ``Td = b gamma / (a - gamma)`` with
    ``a = 17.625``, ``b = 243.04 degC`` (Alduchov and Eskridge 1996, over water).
    """
    temp_c = np.asarray(temp_c, dtype=float)
    rh = np.clip(np.asarray(rh_pct, dtype=float), 1.0, 100.0)
    a, b = 17.625, 243.04
    gamma = np.log(rh / 100.0) + a * temp_c / (b + temp_c)
    return b * gamma / (a - gamma)


def _template_by_key(template: EpwTemplate) -> dict[tuple[int, int, int], tuple[str, ...]]:
    table: dict[tuple[int, int, int], tuple[str, ...]] = {}
    for (_, month, day, hour), row in zip(template.keys, template.rows, strict=True):
        table.setdefault((month, day, hour), row)
    missing = [k for k in epw_hour_keys(2001) if k not in table]
    if missing:
        raise InputError(
            template.path,
            None,
            f"template lacks {len(missing)} of the 8760 hours of a non-leap year "
            f"(first missing month/day/hour {missing[0]}); a full-year EPW is needed",
        )
    return table


def build_epw_text(
    weather: pd.DataFrame,
    year: int,
    template: EpwTemplate,
    location: EpwLocation | None = None,
) -> tuple[str, dict[str, int]]:
    """EPW text for ``year`` and the per-field count of hours filled from the template."""
    loc = template.location if location is None else location
    record = validate_weather(weather)
    table = _template_by_key(template)
    keys = epw_hour_keys(year)
    instants = epw_instants_lst(year)
    local = record.copy()
    local.index = to_local_standard(record.index, loc.utc_offset_h)
    aligned = local.reindex(instants)

    rows = [list(table[k]) for k in keys]
    filled: dict[str, int] = {}
    values: dict[str, np.ndarray] = {}
    for column, (epw_field, _, _) in RECORD_FIELDS.items():
        idx = EPW_FIELD_INDEX[epw_field]
        from_template = np.array([float(r[idx]) for r in rows])
        observed = aligned[column].to_numpy(dtype=float)
        missing = np.isnan(observed)
        filled[epw_field] = int(missing.sum())
        values[epw_field] = np.where(missing, from_template, observed)
    dew = dew_point_c(values["dry_bulb_temperature"], values["relative_humidity"])
    for i, row in enumerate(rows):
        row[EPW_FIELD_INDEX["year"]] = str(year)
        row[EPW_FIELD_INDEX["dry_bulb_temperature"]] = f"{values['dry_bulb_temperature'][i]:.1f}"
        row[EPW_FIELD_INDEX["dew_point_temperature"]] = f"{dew[i]:.1f}"
        row[EPW_FIELD_INDEX["relative_humidity"]] = f"{values['relative_humidity'][i]:.0f}"
        row[EPW_FIELD_INDEX["wind_speed"]] = f"{values['wind_speed'][i]:.1f}"
        row[EPW_FIELD_INDEX["horizontal_infrared_radiation_intensity"]] = "9999"
    weekday = calendar.day_name[dt.date(year, 1, 1).weekday()]
    header = list(template.header)
    header[0] = loc.header_line()
    header[4] = "HOLIDAYS/DAYLIGHT SAVINGS,No,0,0,0"
    header[5] = (
        f"COMMENTS 1,wrbus_opt reference year {year}: dry bulb/RH/wind from the observed record "
        f"(LST); dew point derived; other fields from template {template.path.name}"
    )
    header[7] = f"DATA PERIODS,1,1,Data,{weekday}, 1/ 1,12/31"
    lines = header + [",".join(r) for r in rows]
    return "\n".join(lines) + "\n", filled


def write_epw(
    path: Path,
    weather: pd.DataFrame,
    year: int,
    template_epw: Path,
    location: EpwLocation | None = None,
) -> EpwReport:
    """Write the 8,760-row EPW of ``year`` from an observed hourly record.

    Parameters
    ----------
    path : Path
        EPW to write (atomically).
    weather : pandas.DataFrame
        ``time_utc`` (tz-aware), ``temp_c`` [degC], ``rh_pct`` [%],
        ``wind_ms`` [m/s]; NaN = missing.
    year : int
        Reference calendar year in local standard time.
    template_epw : Path
        Full-year EPW supplying every field the record lacks, by hour of year
        (matched on the template's month/day/hour, never on its year).
    location : EpwLocation, optional
        Replaces the template's LOCATION header (and its UTC offset).

    Returns
    -------
    EpwReport
    """
    template = read_epw_template(Path(template_epw))
    text, filled = build_epw_text(weather, year, template, location)
    path = write_text_atomic(Path(path), text)
    leap = calendar.isleap(year)
    notes = [
        "rows are local standard time, hour 1..24 ending; instantaneous fields of row "
        "(month, day, h) are the observation at date + h hours",
        f"UTC offset {(template.location if location is None else location).utc_offset_h:+.1f} h "
        "from the LOCATION header",
        "dew point derived from the written dry bulb and RH (Magnus), not copied",
        "horizontal IR set to 9999 so EnergyPlus derives it from T, dew point and sky cover",
        "template fields matched by month/day/hour (hour of a non-leap year)",
    ]
    if leap:
        notes.append(f"{year} is a leap year: the 24 rows of Feb 29 were dropped")
    return EpwReport(
        path=path,
        year=int(year),
        fields_from_record=FIELDS_FROM_RECORD,
        fields_derived=FIELDS_DERIVED,
        fields_from_template=FIELDS_FROM_TEMPLATE,
        hours_filled_from_template=filled,
        leap_day_dropped=leap,
        notes=tuple(notes),
    )


def choose_reference_year(
    weather: pd.DataFrame,
    utc_offset_h: float = -5.0,
    min_coverage: float = 0.95,
    base_temp_c: float = 19.0,
) -> int:
    """The coldest full calendar year of the record.

    Parameters
    ----------
    weather : pandas.DataFrame
        As for :func:`write_epw`.
    utc_offset_h : float [h]
        Local standard time minus UTC; calendar years are taken in LST.
    min_coverage : float [-]
        Minimum fraction of the year's hours that must have each of T, RH and
        wind (default 0.95).
    base_temp_c : float [degC]
        Base of the heating degree-hours (default 19, the cabin setpoint).

    Returns
    -------
    int
        The qualifying year with the largest heating degree-hours; ties go to
        the earlier year.

    Notes
    -----
    ``HDH = N_year * mean over observed hours of max(base - T, 0)``, i.e. the
    degree-hours scaled to the full year so a few missing hours do not make a
    year look warmer.

    Raises
    ------
    InputError
        If no calendar year qualifies; the message gives each year's coverage.
    """
    record = validate_weather(weather)
    local_years = to_local_standard(record.index, utc_offset_h).year
    coverage_text = []
    best: tuple[float, int] | None = None
    for year in sorted(set(local_years)):
        in_year = record[local_years == year]
        n_hours = 8784 if calendar.isleap(year) else 8760
        cover = {c: float(in_year[c].notna().sum()) / n_hours for c in RECORD_FIELDS}
        coverage_text.append(
            f"{year}: " + ", ".join(f"{c} {100 * v:.1f}%" for c, v in cover.items())
        )
        if min(cover.values()) < min_coverage:
            continue
        temp = in_year["temp_c"].dropna().to_numpy()
        hdh = n_hours * float(np.mean(np.maximum(base_temp_c - temp, 0.0)))
        if best is None or hdh > best[0]:
            best = (hdh, int(year))
    if best is None:
        raise InputError(
            "weather",
            None,
            f"no calendar year (LST, UTC{utc_offset_h:+g} h) has temp_c, rh_pct and wind_ms "
            f"in at least {100 * min_coverage:g}% of its hours; coverage: "
            + "; ".join(coverage_text),
        )
    return best[1]
