"""Weather data types and constants: the variables, column lists, format names, the
km/h -> m/s factor, :class:`WeatherRecord` (one file read), :class:`Gap`,
:class:`WeatherSeries` (records merged on one hourly grid) and the readers' row
accumulator ``ParsedRows`` (with :class:`OffHourRow`, a row set aside).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from datetime import datetime

import pandas as pd

VARIABLES: tuple[str, ...] = ("temp_c", "rh_pct", "wind_ms")
"""Weather variables every frame carries: air temperature [degC], relative humidity [%],
wind speed [m/s]."""

RECORD_COLUMNS: tuple[str, ...] = ("time_utc", *VARIABLES)
"""Columns of :attr:`WeatherRecord.frame`."""

SERIES_COLUMNS: tuple[str, ...] = (
    "time_utc",
    "time_local",
    *VARIABLES,
    "source",
    *(f"{v}_interpolated" for v in VARIABLES),
)
"""Columns of :attr:`WeatherSeries.frame` and of ``weather.parquet``."""

FORMATS: tuple[str, ...] = (
    "eccc_legacy",
    "eccc_current",
    "weatherstats",
    "epw",
    "nasa_power_csv",
    "nasa_power_json",
)

KMH_TO_MS = 1.0 / 3.6
"""Wind speed conversion factor, km/h -> m/s."""


@dataclass(frozen=True)
class OffHourRow:
    """A row a reader set aside, not used: an observation between whole hours (ECCC inserts
    special observations, e.g. ``2011-04-17 21:05``, between the hourly ones).

    Attributes
    ----------
    line : int
        1-based physical line of the file.
    time_local : str
        The row's time stamp as in the file (``YYYY-MM-DD HH:MM``, the file's local time).
    """

    line: int
    time_local: str


@dataclass(frozen=True, eq=False)
class WeatherRecord:
    """One weather file read into hourly UTC rows.

    Attributes
    ----------
    source : str
        The file read.
    fmt : str
        One of :data:`FORMATS`.
    frame : pandas.DataFrame
        Columns ``time_utc`` (datetime64[ns, UTC], hourly, sorted, unique), ``temp_c``
        [degC], ``rh_pct`` [%], ``wind_ms`` [m/s] (float64, NaN where missing).
    variables_present : tuple of str
        Variables the file provides (column present with at least one valid value).
        Variables not listed are all-NaN in ``frame``.
    duplicates_dropped : int
        Rows dropped because they repeat an hour already read (the first one is kept).
    notes : tuple of str
        Human-readable remarks on choices made while reading (for reports).
    offhour_rows : tuple of OffHourRow
        Rows set aside because their time is not a whole hour (ECCC special observations),
        in file order; not in ``frame``.
    """

    source: str
    fmt: str
    frame: pd.DataFrame
    variables_present: tuple[str, ...]
    duplicates_dropped: int = 0
    notes: tuple[str, ...] = ()
    offhour_rows: tuple[OffHourRow, ...] = ()


@dataclass(frozen=True)
class Gap:
    """A run of missing hours of one variable that was not interpolated.

    Attributes
    ----------
    start_utc, end_utc : pandas.Timestamp
        First and last missing hour (inclusive, UTC).
    hours : int
        Number of missing hours, ``(end_utc - start_utc) / 1 h + 1``.
    variable : str
        One of :data:`VARIABLES`.
    """

    start_utc: pd.Timestamp
    end_utc: pd.Timestamp
    hours: int
    variable: str


@dataclass(frozen=True, eq=False)
class WeatherSeries:
    """Several weather records merged onto one regular hourly UTC grid.

    Attributes
    ----------
    frame : pandas.DataFrame
        Columns :data:`SERIES_COLUMNS`: ``time_utc`` (datetime64[ns, UTC]), ``time_local``
        (naive wall-clock time in the merge time zone), ``temp_c`` [degC], ``rh_pct`` [%],
        ``wind_ms`` [m/s], ``source`` (record that supplied ``temp_c``; missing where
        ``temp_c`` was interpolated or is missing), ``<var>_interpolated`` (bool).
    interpolated_hours : dict of str to int
        Hours filled by linear interpolation, per variable.
    long_gaps : tuple of Gap
        Missing runs left as NaN (longer than ``max_gap_h`` or at an edge of the grid).
    sources : tuple of str
        Records merged, in priority order.
    variables_present : tuple of str
        Variables provided by at least one record.
    tz : str
        Time zone of ``time_local``.
    """

    frame: pd.DataFrame
    interpolated_hours: dict[str, int]
    long_gaps: tuple[Gap, ...]
    sources: tuple[str, ...]
    variables_present: tuple[str, ...] = VARIABLES
    tz: str = "America/Toronto"


@dataclass
class ParsedRows:
    """Mutable accumulator the format readers fill (times, source lines, values per variable,
    rows set aside)."""

    times_utc: list[datetime] = field(default_factory=list)
    lines: list[int] = field(default_factory=list)
    values: dict[str, list[float]] = field(default_factory=lambda: {v: [] for v in VARIABLES})
    offhour: list[OffHourRow] = field(default_factory=list)
