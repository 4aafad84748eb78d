"""Parquet I/O of a merged :class:`WeatherSeries` (``weather.parquet``): frame
conversion and validation, atomic writing with the series metadata under the schema
metadata key ``wrbus_opt.weather``, and reading back.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from wrbus_opt.data.weather.merge import nan_runs
from wrbus_opt.data.weather.records import SERIES_COLUMNS, VARIABLES, Gap, WeatherSeries
from wrbus_opt.errors import InputError
from wrbus_opt.io import write_with

_PARQUET_META_KEY = b"wrbus_opt.weather"


def weather_to_frame(series: WeatherSeries) -> pd.DataFrame:
    """The series' frame (a copy) with the columns :data:`SERIES_COLUMNS`."""
    return series.frame[list(SERIES_COLUMNS)].copy()


def frame_to_weather(
    frame: pd.DataFrame, tz: str = "America/Toronto", sources: tuple[str, ...] = ()
) -> WeatherSeries:
    """Rebuild a :class:`WeatherSeries` from a frame with :data:`SERIES_COLUMNS`.

    Interpolated-hour counts come from the ``*_interpolated`` flags; gaps are the NaN
    runs of every variable with at least one valid value.
    """
    _check_series_frame(frame, "frame")
    grid = pd.DatetimeIndex(frame["time_utc"])
    gaps: list[Gap] = []
    present = tuple(v for v in VARIABLES if frame[v].notna().any())
    for v in present:
        vals = frame[v].to_numpy(dtype="float64")
        gaps.extend(Gap(grid[a], grid[b], b - a + 1, v) for a, b in nan_runs(vals))
    gaps.sort(key=lambda g: (g.start_utc, VARIABLES.index(g.variable)))
    if not sources:
        sources = tuple(dict.fromkeys(s for s in frame["source"] if isinstance(s, str)))
    return WeatherSeries(
        frame=frame[list(SERIES_COLUMNS)].reset_index(drop=True),
        interpolated_hours={v: int(frame[f"{v}_interpolated"].sum()) for v in VARIABLES},
        long_gaps=tuple(gaps),
        sources=tuple(sources),
        variables_present=present,
        tz=tz,
    )


def _check_series_frame(frame: pd.DataFrame, source: str | Path) -> None:
    missing = [c for c in SERIES_COLUMNS if c not in frame.columns]
    if missing:
        raise InputError(source, None, f"missing weather column(s) {missing}")
    t = frame["time_utc"]
    if not isinstance(t.dtype, pd.DatetimeTZDtype) or str(t.dt.tz) != "UTC":
        raise InputError(source, "column 'time_utc'", "expected UTC timestamps")
    steps = t.diff().dropna()
    if len(steps) and not (steps == pd.Timedelta(hours=1)).all():
        bad = int(np.flatnonzero((steps != pd.Timedelta(hours=1)).to_numpy())[0]) + 1
        raise InputError(source, f"row {bad + 1}, column 'time_utc'", "expected an hourly grid")


def save_weather(series: WeatherSeries, path: str | Path) -> Path:
    """Write the merged series to a Parquet table (atomically: temp file + rename).

    The schema metadata key ``wrbus_opt.weather`` holds JSON with ``tz``, ``sources``,
    ``interpolated_hours`` and ``long_gaps``.
    """
    path = Path(path)
    frame = weather_to_frame(series)
    frame["source"] = frame["source"].astype("object")
    table = pa.Table.from_pandas(frame, preserve_index=False)
    meta = {
        "tz": series.tz,
        "sources": list(series.sources),
        "interpolated_hours": series.interpolated_hours,
        "long_gaps": [
            [g.start_utc.isoformat(), g.end_utc.isoformat(), g.hours, g.variable]
            for g in series.long_gaps
        ],
    }
    table = table.replace_schema_metadata(
        {**(table.schema.metadata or {}), _PARQUET_META_KEY: json.dumps(meta).encode()}
    )
    write_with(path, lambda tmp: pq.write_table(table, tmp))
    return path


def load_weather(path: str | Path) -> pd.DataFrame:
    """Read ``weather.parquet`` written by :func:`save_weather`.

    Returns
    -------
    pandas.DataFrame
        Columns :data:`SERIES_COLUMNS`, validated (UTC hourly grid).
    """
    path = Path(path)
    try:
        table = pq.read_table(path)
    except (OSError, pa.ArrowInvalid) as exc:
        raise InputError(path, None, f"cannot read Parquet weather table: {exc}") from exc
    frame = table.to_pandas()
    _check_series_frame(frame, path)
    for v in VARIABLES:
        frame[v] = frame[v].astype("float64")
        frame[f"{v}_interpolated"] = frame[f"{v}_interpolated"].astype(bool)
    return frame[list(SERIES_COLUMNS)]


def load_weather_series(path: str | Path) -> WeatherSeries:
    """Read ``weather.parquet`` back into a :class:`WeatherSeries` (metadata included)."""
    path = Path(path)
    frame = load_weather(path)
    raw = pq.read_schema(path).metadata or {}
    meta = json.loads(raw.get(_PARQUET_META_KEY, b"{}"))
    series = frame_to_weather(
        frame, tz=meta.get("tz", "America/Toronto"), sources=tuple(meta.get("sources", ()))
    )
    if "long_gaps" in meta:
        gaps = tuple(
            Gap(pd.Timestamp(a), pd.Timestamp(b), int(h), str(v))
            for a, b, h, v in meta["long_gaps"]
        )
        series = WeatherSeries(
            frame=series.frame,
            interpolated_hours=series.interpolated_hours,
            long_gaps=gaps,
            sources=series.sources,
            variables_present=series.variables_present,
            tz=series.tz,
        )
    return series
