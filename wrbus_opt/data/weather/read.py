"""Reading one weather file: :func:`read_weather` detects or checks the format, calls
the reader of that format and turns its rows into a :class:`WeatherRecord` (sorted,
repeated hours dropped, absent variables all-NaN, rows set aside by the reader carried in
``offhour_rows``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from wrbus_opt.data.weather.detect import detect_from_text
from wrbus_opt.data.weather.eccc import read_eccc
from wrbus_opt.data.weather.epw import read_epw
from wrbus_opt.data.weather.nasa_power import read_nasa_csv, read_nasa_json
from wrbus_opt.data.weather.parsing import read_text
from wrbus_opt.data.weather.records import FORMATS, VARIABLES, ParsedRows, WeatherRecord
from wrbus_opt.data.weather.timezones import zone_info
from wrbus_opt.data.weather.weatherstats import read_weatherstats
from wrbus_opt.errors import InputError


def read_weather(
    path: str | Path,
    fmt: str | None = None,
    tz: str = "America/Toronto",
    epw_year: int | None = None,
) -> WeatherRecord:
    """Read one hourly weather file into UTC rows.

    Parameters
    ----------
    path : str or Path
        Weather file (never modified).
    fmt : str, optional
        One of :data:`FORMATS`; detected from content when omitted.
    tz : str
        IANA time zone of the station. LST sources use its standard offset
        (UTC = LST + 5 h for Toronto); local-civil-time sources use its DST rules.
        EPW files carry their own offset in the ``LOCATION`` header; NASA POWER LST uses
        the longitude.
    epw_year : int, optional
        Year given to every row of an EPW file. By default the file's own years are kept
        unless they are not non-decreasing (a typical-meteorological-year file mixing
        months of different years), in which case 2001 is used (2000 if Feb 29 occurs).

    Returns
    -------
    WeatherRecord
        ``frame`` columns ``time_utc``, ``temp_c`` [degC], ``rh_pct`` [%], ``wind_ms``
        [m/s]. Wind given in km/h is converted to m/s.

    Raises
    ------
    InputError
        Unknown format, missing required column, unparseable time, empty file,
        non-numeric value, a nonexistent (spring-forward) local hour, or an ECCC hour given
        twice; the message names the file, row and column.

    Notes
    -----
    An ECCC row between whole hours (a special observation, e.g. ``21:05``) is set aside,
    not used, and listed in ``WeatherRecord.offhour_rows``; ``wrbus instance build`` counts
    and reports it. Other formats refuse a time that is not a whole hour.
    """
    path = Path(path)
    text = read_text(path)
    if fmt is None:
        fmt = detect_from_text(text, path)
    if fmt not in FORMATS:
        raise InputError("fmt", None, f"unknown weather format {fmt!r}; expected one of {FORMATS}")
    zone_info(tz)
    if fmt == "epw":
        rows, present, notes = read_epw(text, path, epw_year)
    else:
        reader = {
            "eccc_legacy": read_eccc,
            "eccc_current": read_eccc,
            "weatherstats": read_weatherstats,
            "nasa_power_csv": read_nasa_csv,
            "nasa_power_json": read_nasa_json,
        }[fmt]
        rows, present, notes = reader(text, path, tz)
    return _finish_record(path, fmt, rows, present, notes)


def _finish_record(
    path: Path, fmt: str, rows: ParsedRows, present: set[str], notes: list[str]
) -> WeatherRecord:
    if not rows.times_utc:
        raise InputError(path, None, "no data rows; expected hourly weather data")
    frame = pd.DataFrame(
        {
            "time_utc": pd.DatetimeIndex(rows.times_utc).as_unit("ns").tz_convert("UTC"),
            **{v: np.asarray(rows.values[v], dtype="float64") for v in VARIABLES},
        }
    )
    frame = frame.sort_values("time_utc", kind="stable")
    dup = frame["time_utc"].duplicated(keep="first")
    n_dup = int(dup.sum())
    if n_dup:
        notes.append(f"{n_dup} repeated hour(s) dropped, first occurrence in file kept")
    frame = frame.loc[~dup].reset_index(drop=True)
    present_vars = tuple(v for v in VARIABLES if v in present and frame[v].notna().any())
    for v in VARIABLES:
        if v not in present_vars:
            frame[v] = np.nan
    return WeatherRecord(
        source=str(path),
        fmt=fmt,
        frame=frame,
        variables_present=present_vars,
        duplicates_dropped=n_dup,
        notes=tuple(notes),
        offhour_rows=tuple(rows.offhour),
    )
