"""The EPW weather-file format, read once for every use: the weather input files
(:mod:`wrbus_opt.data.weather.epw`) and the EnergyPlus reference's template
(:mod:`wrbus_opt.energy.energyplus.epw`).

Header keys, the 35 data fields and which of them come from the record, are derived or come
from the template, the record fields' missing-value codes, the LOCATION header
(:class:`EpwLocation`), the reader of an EPW's text (:func:`parse_epw`: the 8 header lines in
order, LOCATION, 35 fields a row, integer year/month/day/hour with hour 1-24) and of an EPW file
(:func:`read_epw_template`), and the hour keys and observation instants (local *standard*
time, hour ``h`` = 1..24 ending at ``h``:00: :func:`epw_instant`; a year's 8,760 keys with
Feb 29 dropped: :func:`epw_hour_keys`).
"""

from __future__ import annotations

import calendar
import datetime as dt
import gzip
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from wrbus_opt.errors import InputError

EPW_HEADER_KEYS = (
    "LOCATION",
    "DESIGN CONDITIONS",
    "TYPICAL/EXTREME PERIODS",
    "GROUND TEMPERATURES",
    "HOLIDAYS/DAYLIGHT SAVINGS",
    "COMMENTS 1",
    "COMMENTS 2",
    "DATA PERIODS",
)
EPW_N_FIELDS = 35
HOURS_PER_YEAR = 8760

#: EPW data-row field names, in file order (EnergyPlus Auxiliary Programs, "EPW format").
EPW_FIELDS = (
    "year",
    "month",
    "day",
    "hour",
    "minute",
    "data_source_flags",
    "dry_bulb_temperature",
    "dew_point_temperature",
    "relative_humidity",
    "atmospheric_station_pressure",
    "extraterrestrial_horizontal_radiation",
    "extraterrestrial_direct_normal_radiation",
    "horizontal_infrared_radiation_intensity",
    "global_horizontal_radiation",
    "direct_normal_radiation",
    "diffuse_horizontal_radiation",
    "global_horizontal_illuminance",
    "direct_normal_illuminance",
    "diffuse_horizontal_illuminance",
    "zenith_luminance",
    "wind_direction",
    "wind_speed",
    "total_sky_cover",
    "opaque_sky_cover",
    "visibility",
    "ceiling_height",
    "present_weather_observation",
    "present_weather_codes",
    "precipitable_water",
    "aerosol_optical_depth",
    "snow_depth",
    "days_since_last_snowfall",
    "albedo",
    "liquid_precipitation_depth",
    "liquid_precipitation_quantity",
)
EPW_FIELD_INDEX = {name: i for i, name in enumerate(EPW_FIELDS)}

#: Record column -> EPW field, with the plausible range accepted from the record.
RECORD_FIELDS = {
    "temp_c": ("dry_bulb_temperature", -70.0, 70.0),
    "rh_pct": ("relative_humidity", 0.0, 110.0),
    "wind_ms": ("wind_speed", 0.0, 40.0),
}
FIELDS_FROM_RECORD = tuple(v[0] for v in RECORD_FIELDS.values())
FIELDS_DERIVED = ("year", "dew_point_temperature", "horizontal_infrared_radiation_intensity")
FIELDS_KEPT_AS_KEYS = ("month", "day", "hour", "minute")
FIELDS_FROM_TEMPLATE = tuple(
    f for f in EPW_FIELDS if f not in FIELDS_FROM_RECORD + FIELDS_DERIVED + FIELDS_KEPT_AS_KEYS
)
#: Record column -> the EPW's missing-value code of its field (any value >= 9999 is missing too).
RECORD_MISSING = {"temp_c": 99.9, "rh_pct": 999.0, "wind_ms": 999.0}


@dataclass(frozen=True)
class EpwLocation:
    """The EPW LOCATION header.

    Parameters
    ----------
    city, state, country, source, wmo : str
    latitude_deg : float [deg, north positive]
    longitude_deg : float [deg, east positive]
    utc_offset_h : float [h]
        Local standard time minus UTC (-5 for Toronto).
    elevation_m : float [m]
    """

    city: str
    state: str
    country: str
    source: str
    wmo: str
    latitude_deg: float
    longitude_deg: float
    utc_offset_h: float
    elevation_m: float

    def header_line(self) -> str:
        """The ``LOCATION,...`` line."""
        return (
            f"LOCATION,{self.city},{self.state},{self.country},{self.source},{self.wmo},"
            f"{self.latitude_deg:g},{self.longitude_deg:g},{self.utc_offset_h:.1f},"
            f"{self.elevation_m:g}"
        )


@dataclass(frozen=True)
class EpwTemplate:
    """A parsed EPW: its 8 header lines, LOCATION and data rows.

    Attributes
    ----------
    path : Path
    header : tuple of str
        The 8 header lines, as read.
    rows : tuple of tuple of str
        The data rows' first 35 fields, as read.
    location : EpwLocation
    lines : tuple of int
        The file line (1-based) of each row.
    keys : tuple of (int, int, int, int)
        ``(year, month, day, hour)`` of each row, hour 1..24 (:func:`epw_instant`).
    """

    path: Path
    header: tuple[str, ...]
    rows: tuple[tuple[str, ...], ...]
    location: EpwLocation
    lines: tuple[int, ...]
    keys: tuple[tuple[int, int, int, int], ...]


def read_epw_template(path: Path) -> EpwTemplate:
    """Read an EPW file (``.epw`` or ``.epw.gz``, latin-1) with :func:`parse_epw`.

    Raises
    ------
    InputError
        When the file cannot be read, or as :func:`parse_epw`.
    """
    path = Path(path)
    try:
        raw = path.read_bytes()
        if path.suffix == ".gz":
            raw = gzip.decompress(raw)
        text = raw.decode("latin-1")
    except (OSError, EOFError) as exc:
        raise InputError(path, None, f"cannot read EPW template ({exc})") from exc
    return parse_epw(text, path)


def parse_epw(text: str, path: Path) -> EpwTemplate:
    """The EPW of ``text``: 8 header lines, then data rows of 35 fields (blank lines skipped).

    Raises
    ------
    InputError
        Naming ``path`` and the row (file line) when a header line is missing or out of
        order, the LOCATION header cannot be parsed, a row has fewer than 35 fields or its
        year, month, day and hour are not integers, or the hour is not 1-24.
    """
    lines = text.splitlines()
    if len(lines) < len(EPW_HEADER_KEYS):
        raise InputError(path, None, "expected 8 EPW header lines")
    header = tuple(lines[: len(EPW_HEADER_KEYS)])
    for i, (line, key) in enumerate(zip(header, EPW_HEADER_KEYS, strict=True)):
        if not line.upper().startswith(key + ","):
            raise InputError(path, f"row {i + 1}", f"expected an EPW '{key},' header line")
    location = parse_location(path, header[0])
    rows, row_lines, keys = [], [], []
    for lineno, line in enumerate(lines[len(EPW_HEADER_KEYS) :], start=len(EPW_HEADER_KEYS) + 1):
        if not line.strip():
            continue
        parts = tuple(line.split(","))
        if len(parts) < EPW_N_FIELDS:
            raise InputError(
                path, f"row {lineno}", f"expected {EPW_N_FIELDS} fields, got {len(parts)}"
            )
        try:
            y, mo, d, h = (int(parts[i]) for i in range(4))
        except ValueError:
            raise InputError(
                path, f"row {lineno}, fields 1-4", "expected integer year,month,day,hour"
            ) from None
        if not 1 <= h <= 24:
            raise InputError(path, f"row {lineno}, field 4", f"expected hour 1-24, got {h}")
        rows.append(parts[:EPW_N_FIELDS])
        row_lines.append(lineno)
        keys.append((y, mo, d, h))
    return EpwTemplate(path, header, tuple(rows), location, tuple(row_lines), tuple(keys))


_LOCATION_NUMBERS = (("latitude", "degrees"), ("longitude", "degrees"), ("time zone", "hours"),
                     ("elevation", "metres"))  # fmt: skip


def parse_location(path: Path, line: str) -> EpwLocation:
    """The LOCATION header line: city, state, country, source, WMO, then latitude,
    longitude, time zone (-12..14 h) and elevation (fields 7-10)."""
    parts = line.split(",")
    if len(parts) < 10:
        raise InputError(path, "row 1", "LOCATION header needs 10 fields (time zone is field 9)")
    numbers = []
    for i, (name, unit) in enumerate(_LOCATION_NUMBERS, start=6):
        try:
            numbers.append(float(parts[i]))
        except ValueError:
            raise InputError(
                path, f"row 1, field {i + 1}", f"expected {name} in {unit}, got {parts[i]!r}"
            ) from None
    lat, lon, tz, elev = numbers
    if not -12 <= tz <= 14:
        raise InputError(path, "row 1, field 9", f"time zone {tz} h outside -12..14")
    city, state, country, source, wmo = parts[1:6]
    return EpwLocation(city, state, country, source, wmo, lat, lon, tz, elev)


def epw_hour_keys(year: int) -> list[tuple[int, int, int]]:
    """The 8,760 ``(month, day, hour_ending)`` EPW keys of ``year`` (Feb 29 dropped)."""
    keys: list[tuple[int, int, int]] = []
    for month in range(1, 13):
        n_days = 28 if month == 2 else calendar.monthrange(year, month)[1]
        for day in range(1, n_days + 1):
            keys.extend((month, day, hour) for hour in range(1, 25))
    return keys


def epw_instant(year: int, month: int, day: int, hour: int) -> dt.datetime:
    """Observation instant (naive local standard time) of EPW row ``(month, day, hour)`` of
    ``year``: ``date + hour`` hours (hour 24 is the next day's 00:00).

    Raises
    ------
    ValueError
        When ``year-month-day`` is not a date.
    """
    return dt.datetime(year, month, day) + dt.timedelta(hours=hour)


def epw_instants_lst(year: int) -> pd.DatetimeIndex:
    """Observation instant (naive local standard time) of each EPW row of ``year``
    (:func:`epw_instant` of :func:`epw_hour_keys`)."""
    return pd.DatetimeIndex([epw_instant(year, m, d, h) for m, d, h in epw_hour_keys(year)])


def to_local_standard(index_utc: pd.DatetimeIndex, utc_offset_h: float) -> pd.DatetimeIndex:
    """UTC instants to naive local standard time (fixed offset, no DST)."""
    return index_utc.tz_convert("UTC").tz_localize(None) + pd.Timedelta(hours=utc_offset_h)
