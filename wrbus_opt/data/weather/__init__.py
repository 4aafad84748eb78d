"""Hourly weather: real-format readers, merging onto one hourly grid, Parquet I/O.

Supported formats (``detect_format`` tells them apart from content):

``eccc_legacy``
    ECCC hourly bulk CSV, legacy layout: metadata lines, then a header row starting
    ``"Date/Time"``. Times are Local Standard Time (LST, no DST).
``eccc_current``
    ECCC hourly bulk CSV, current layout: one header row starting ``"Longitude (x)"``;
    time column ``"Date/Time (LST)"`` (older exports: ``"Date/Time"``), LST.
``weatherstats``
    weatherstats.ca hourly CSV: ``date_time_local`` in local civil time with DST, either
    ``"2019-10-29 08:00:00 EDT"`` (zone abbreviation given) or ``"7/2/2021 8:00"``
    (no abbreviation; newest first, fall-back hours duplicated).
``epw``
    EnergyPlus weather file: 8 header lines, 35 fields a row, hour 1-24 in LST with the
    offset of the ``LOCATION`` header.
``nasa_power_csv`` / ``nasa_power_json``
    NASA POWER hourly point API output (``-BEGIN HEADER-`` ... ``-END HEADER-`` then
    ``YEAR,MO,DY,HR,...``; or GeoJSON with ``properties.parameter``), UTC or Local Solar
    Time (offset = longitude / 15 deg rounded to whole hours).

Every reader returns a :class:`WeatherRecord` whose ``frame`` has the columns of
:data:`RECORD_COLUMNS`; :func:`merge_weather` puts several records on one hourly UTC grid;
:func:`save_weather` / :func:`load_weather_series` store the merged series as Parquet.

Modules of this package, one concern each: ``records`` (data types and constants),
``parsing`` (text, CSV and value helpers), ``timezones`` (zone offsets, DST ambiguity,
local-to-UTC resolution), ``detect`` (format detection), one reader module per source
(``eccc``, ``weatherstats``, ``epw``, ``nasa_power``), ``read`` (:func:`read_weather`),
``merge`` (:func:`merge_weather`) and ``store`` (Parquet I/O). This module re-exports the
public API.
"""

from __future__ import annotations

from wrbus_opt.data.weather.detect import detect_format
from wrbus_opt.data.weather.merge import merge_weather
from wrbus_opt.data.weather.read import read_weather
from wrbus_opt.data.weather.records import (
    FORMATS,
    RECORD_COLUMNS,
    SERIES_COLUMNS,
    VARIABLES,
    Gap,
    WeatherRecord,
    WeatherSeries,
)
from wrbus_opt.data.weather.records import KMH_TO_MS as KMH_TO_MS
from wrbus_opt.data.weather.store import (
    frame_to_weather,
    load_weather,
    load_weather_series,
    save_weather,
    weather_to_frame,
)
from wrbus_opt.data.weather.timezones import standard_offset

__all__ = [
    "FORMATS",
    "RECORD_COLUMNS",
    "SERIES_COLUMNS",
    "VARIABLES",
    "Gap",
    "WeatherRecord",
    "WeatherSeries",
    "detect_format",
    "frame_to_weather",
    "load_weather",
    "load_weather_series",
    "merge_weather",
    "read_weather",
    "save_weather",
    "standard_offset",
    "weather_to_frame",
]
