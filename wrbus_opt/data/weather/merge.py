"""Merging weather records onto one regular hourly UTC grid in priority order, with
linear interpolation of short interior gaps and reporting of the long ones.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from wrbus_opt.data.weather.records import (
    SERIES_COLUMNS,
    VARIABLES,
    Gap,
    WeatherRecord,
    WeatherSeries,
)
from wrbus_opt.data.weather.timezones import zone_info
from wrbus_opt.errors import InputError


def merge_weather(
    records: list[WeatherRecord] | tuple[WeatherRecord, ...],
    tz: str = "America/Toronto",
    max_gap_h: int = 3,
) -> WeatherSeries:
    """Merge weather records onto one regular hourly UTC grid.

    Parameters
    ----------
    records : sequence of WeatherRecord
        In priority order: where records overlap, the earlier record's valid value wins
        for each hour and variable; a later record only fills hours the earlier ones leave
        missing.
    tz : str
        Time zone of the ``time_local`` (wall clock) column.
    max_gap_h : int
        Longest run of missing hours [h] filled by linear interpolation in time; longer
        runs, and runs touching either end of the grid, stay NaN and are reported.

    Returns
    -------
    WeatherSeries
        Grid from the first to the last hour with any valid variable in any record.

    Notes
    -----
    Variables that no record provides stay all-NaN and produce no gaps (never invented).
    """
    if not records:
        raise InputError("records", None, "no weather records to merge")
    if max_gap_h < 0:
        raise InputError("max_gap_h", None, f"expected >= 0, got {max_gap_h}")
    zone_name = tz
    zone_info(zone_name)
    starts, ends = [], []
    for rec in records:
        valid = rec.frame[list(VARIABLES)].notna().any(axis=1)
        if valid.any():
            starts.append(rec.frame.loc[valid, "time_utc"].min())
            ends.append(rec.frame.loc[valid, "time_utc"].max())
    if not starts:
        raise InputError("records", None, "no valid observation in any weather record")
    grid = pd.date_range(min(starts), max(ends), freq="h", tz="UTC", unit="ns")
    frame = pd.DataFrame({"time_utc": grid})
    frame["time_local"] = grid.tz_convert(zone_name).tz_localize(None)
    source = pd.Series([None] * len(grid), dtype="object")
    present = tuple(v for v in VARIABLES if any(v in r.variables_present for r in records))
    merged = {v: np.full(len(grid), np.nan) for v in VARIABLES}
    for rec in records:
        aligned = rec.frame.set_index("time_utc").reindex(grid)
        for v in rec.variables_present:
            vals = aligned[v].to_numpy(dtype="float64")
            take = np.isnan(merged[v]) & ~np.isnan(vals)
            merged[v][take] = vals[take]
            if v == "temp_c":
                source[take] = rec.source
    gaps: list[Gap] = []
    interpolated: dict[str, int] = {}
    for v in VARIABLES:
        filled, flags, var_gaps = _fill_short_gaps(merged[v], grid, v, max_gap_h)
        if v not in present:
            var_gaps = []
        frame[v] = filled
        frame[f"{v}_interpolated"] = flags
        interpolated[v] = int(flags.sum())
        gaps.extend(var_gaps)
    frame["source"] = source.to_numpy()
    frame = frame[list(SERIES_COLUMNS)]
    gaps.sort(key=lambda g: (g.start_utc, VARIABLES.index(g.variable)))
    return WeatherSeries(
        frame=frame,
        interpolated_hours=interpolated,
        long_gaps=tuple(gaps),
        sources=tuple(r.source for r in records),
        variables_present=present,
        tz=zone_name,
    )


def nan_runs(values: np.ndarray) -> list[tuple[int, int]]:
    """(first, last) index of every run of NaN, inclusive."""
    isnan = np.isnan(values).astype(np.int8)
    edges = np.diff(np.concatenate(([0], isnan, [0])))
    starts = np.flatnonzero(edges == 1)
    ends = np.flatnonzero(edges == -1) - 1
    return list(zip(starts.tolist(), ends.tolist(), strict=True))


def _fill_short_gaps(
    values: np.ndarray, grid: pd.DatetimeIndex, variable: str, max_gap_h: int
) -> tuple[np.ndarray, np.ndarray, list[Gap]]:
    """Linear interpolation over interior NaN runs of at most ``max_gap_h`` hours."""
    out = values.copy()
    flags = np.zeros(len(values), dtype=bool)
    gaps = []
    n = len(values)
    for a, b in nan_runs(values):
        length = b - a + 1
        interior = a > 0 and b < n - 1
        if interior and length <= max_gap_h:
            left, right = values[a - 1], values[b + 1]
            frac = np.arange(1, length + 1) / (length + 1)
            out[a : b + 1] = left + (right - left) * frac
            flags[a : b + 1] = True
        else:
            gaps.append(Gap(grid[a], grid[b], length, variable))
    return out, flags, gaps
