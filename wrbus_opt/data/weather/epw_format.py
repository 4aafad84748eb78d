"""The EPW weather-file format as used by the EnergyPlus reference
(:mod:`wrbus_opt.energy.energyplus.epw`): header keys, the 35 data fields and which of them
come from the record, are derived or come from the template, the LOCATION header
(:class:`EpwLocation`), reading a template (:func:`read_epw_template`) and the 8,760 hour keys
and observation instants of a year (local *standard* time, hour ``h`` = 1..24 ending at
``h``:00, Feb 29 dropped).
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
    """A parsed EPW: its 8 header lines and data rows as lists of strings."""

    path: Path
    header: tuple[str, ...]
    rows: tuple[tuple[str, ...], ...]
    location: EpwLocation


def read_epw_template(path: Path) -> EpwTemplate:
    """Read an EPW file: 8 header lines, then data rows of 35 fields.

    Raises
    ------
    InputError
        When a header line is missing or out of order, a row has the wrong
        number of fields or the LOCATION header cannot be parsed.
    """
    path = Path(path)
    try:
        raw = path.read_bytes()
        if path.suffix == ".gz":
            raw = gzip.decompress(raw)
        lines = raw.decode("latin-1").splitlines()
    except (OSError, EOFError) as exc:
        raise InputError(path, None, f"cannot read EPW template ({exc})") from exc
    if len(lines) < len(EPW_HEADER_KEYS):
        raise InputError(path, None, "expected 8 EPW header lines")
    header = tuple(lines[: len(EPW_HEADER_KEYS)])
    for i, (line, key) in enumerate(zip(header, EPW_HEADER_KEYS, strict=True)):
        if not line.upper().startswith(key + ","):
            raise InputError(path, f"line {i + 1}", f"expected an EPW '{key},' header line")
    rows = []
    for lineno, line in enumerate(lines[len(EPW_HEADER_KEYS) :], start=len(EPW_HEADER_KEYS) + 1):
        if not line.strip():
            continue
        parts = tuple(line.split(","))
        if len(parts) < EPW_N_FIELDS:
            raise InputError(
                path, f"line {lineno}", f"expected {EPW_N_FIELDS} fields, got {len(parts)}"
            )
        rows.append(parts[:EPW_N_FIELDS])
    return EpwTemplate(path, header, tuple(rows), _parse_location(path, header[0]))


def _parse_location(path: Path, line: str) -> EpwLocation:
    parts = line.split(",")
    if len(parts) < 10:
        raise InputError(path, "line 1 (LOCATION)", "expected 10 comma-separated fields")
    try:
        lat, lon, tz, elev = (float(p) for p in parts[6:10])
    except ValueError as exc:
        raise InputError(
            path, "line 1 (LOCATION)", f"non-numeric lat/lon/tz/elevation: {exc}"
        ) from exc
    if not -12 <= tz <= 14:
        raise InputError(path, "line 1 (LOCATION)", f"time zone {tz} h outside -12..14")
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


def epw_instants_lst(year: int) -> pd.DatetimeIndex:
    """Observation instant (naive local standard time) of each EPW row of ``year``.

    Row ``(month, day, h)`` is the instant ``date + h`` hours.
    """
    return pd.DatetimeIndex(
        [dt.datetime(year, m, d) + dt.timedelta(hours=h) for m, d, h in epw_hour_keys(year)]
    )


def to_local_standard(index_utc: pd.DatetimeIndex, utc_offset_h: float) -> pd.DatetimeIndex:
    """UTC instants to naive local standard time (fixed offset, no DST)."""
    return index_utc.tz_convert("UTC").tz_localize(None) + pd.Timedelta(hours=utc_offset_h)
