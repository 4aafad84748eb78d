"""Instance: one folder of pure data under ``instances/``.

Layout of an instance folder::

    instance.toml        [instance] metadata and [parameters.<group>] tables (parameters.csv)
    blocks.parquet       one row per vehicle block
    trips.parquet        one row per trip, ``trip_seq`` = order within its block
    legs.parquet         stop-to-stop legs (``kind`` revenue | deadhead), ``leg_seq`` per block
    layovers.parquet     waits between consecutive trips of a block, at a terminal
    terminals.parquet    merged layover stops: the candidate charger sites
    weather.parquet      merged hourly weather (UTC and local civil time)
    rejected_blocks.csv  blocks of the service day that could not be used, with the reason
    build_report.json    what the build did: blocks built and rejected (counts per reason),
                         orphan stop_times rows and dangling references (built instances only)
    SOURCE.md            attribution of the real data the instance was built from
    calibration.toml     parameters fitted by ``wrbus energy calibrate --install`` (optional;
                         applied over instance.toml, part of the instance hash)
    energyplus/          cached EnergyPlus cabin reference (optional)

Times in the timetable tables are integer seconds after the service day's midnight (GTFS
convention: values past 86,400 are after midnight of the next calendar day).
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import os
import shutil
import tempfile
import tomllib
from collections.abc import Mapping
from datetime import date
from pathlib import Path
from typing import TYPE_CHECKING, Any
from zoneinfo import ZoneInfo, ZoneInfoNotFoundError

import pandas as pd

from wrbus_opt.errors import InputError
from wrbus_opt.parameters import parameters_from_toml, parameters_to_toml

if TYPE_CHECKING:
    from wrbus_opt.parameters import Parameters

TABLE_COLUMNS: dict[str, tuple[str, ...]] = {
    "blocks": ("block_id", "n_trips", "n_legs", "distance_km", "start_s", "end_s", "service_hours"),
    "trips": (
        "block_id", "trip_id", "trip_seq", "route_id", "service_id", "start_s", "end_s",
        "first_stop_id", "last_stop_id", "n_legs", "distance_km",
    ),
    "legs": (
        "block_id", "leg_seq", "trip_id", "trip_seq", "kind", "from_stop_id", "to_stop_id",
        "depart_s", "arrive_s", "duration_s", "dwell_s", "distance_km", "distance_method",
    ),
    "layovers": (
        "block_id", "after_trip_seq", "stop_id", "terminal_id", "start_s", "end_s",
        "duration_s", "deadhead_km", "deadhead",
    ),
    "terminals": ("terminal_id", "name", "lat", "lon", "stop_ids", "n_layovers"),
    "weather": ("time_utc", "time_local", "temp_c", "rh_pct", "wind_ms"),
}  # fmt: skip
TABLE_FILES = {name: f"{name}.parquet" for name in TABLE_COLUMNS}
REJECTED_FILE = "rejected_blocks.csv"
CALIBRATION_FILE = "calibration.toml"
"""Optional ``[parameters.<group>]`` overrides and a ``[calibration]`` provenance table written by
``wrbus energy calibrate --install``; hashed like every data file."""
CALIBRATION_TABLES = ("calibration", "parameters")
"""The top-level tables of ``calibration.toml``; any other key is an error (a misspelt table
would otherwise be ignored)."""
HASH_EXCLUDED_DIRS = ("energyplus_out", "__pycache__")
"""Scratch folders inside an instance that are not part of its data (not hashed, not shipped)."""
ENERGY_CACHE_DIRS = ("energyplus", "energy_model")
"""Top-level folders holding the energy models' derived data (the EnergyPlus reference and the
Sci-ML ensemble; :mod:`wrbus_opt.energy.ensure`). Shipped with the shipped instances but made on
first use for a fresh one, so :func:`instance_hash` leaves them out: a plan solved before the cache
existed replays after it is made. Plans record the caches' own hashes in their provenance."""
DERIVED_FILES = ("known_optima.csv", "known_optima.json")
"""Top-level files derived from an instance's data by ``wrbus instance known-optima`` (validation
instances): not hashed, so deriving them does not change the hash they record."""


@dataclasses.dataclass(frozen=True)
class Instance:
    """A loaded, validated instance.

    Attributes
    ----------
    path : Path or None
        Folder it was loaded from.
    name, service_date, timezone : str, date, str
        Metadata from ``[instance]``.
    params : Parameters
        Catalogue parameters (defaults filled in).
    blocks, trips, legs, layovers, terminals, weather, rejected : pandas.DataFrame
        The tables (columns in :data:`TABLE_COLUMNS`); legs sorted by (block_id, leg_seq).
    meta : Mapping
        The whole ``[instance]`` table (sources, builder version, notes).
    """

    path: Path | None
    name: str
    service_date: date
    timezone: str
    params: Parameters
    blocks: pd.DataFrame
    trips: pd.DataFrame
    legs: pd.DataFrame
    layovers: pd.DataFrame
    terminals: pd.DataFrame
    weather: pd.DataFrame
    rejected: pd.DataFrame
    meta: Mapping[str, Any]

    @functools.cached_property
    def model_weather(self) -> pd.DataFrame:
        """Hourly energy-model inputs: ``weather`` with RH and wind completed from the template.

        Hours whose RH or wind the record lacks take the instance's typical-year EPW value of the
        same hour of the year (flagged ``<var>_from_template``; see
        :func:`wrbus_opt.data.weather.complete.model_weather`). Without a template, hours lacking
        RH or wind take the record's own climatology (flagged ``<var>_from_climatology``;
        :func:`wrbus_opt.data.weather.complete.fill_from_climatology`), as the pvlib EPW does.
        """
        name = self.meta.get("epw_template")
        if not name or self.path is None:
            from wrbus_opt.data.weather.complete import fill_from_climatology

            return fill_from_climatology(self.weather, self.timezone)
        from wrbus_opt.data.weather.complete import model_weather

        return model_weather(self.weather, Path(self.path) / str(name), self.timezone)


def _require_columns(df: pd.DataFrame, table: str, file: Path) -> None:
    missing = [c for c in TABLE_COLUMNS[table] if c not in df.columns]
    if missing:
        raise InputError(
            file, f"column {missing[0]!r}", f"missing; {table} needs {TABLE_COLUMNS[table]}"
        )


def _first_bad_row(mask: pd.Series) -> int:
    return int(mask.to_numpy().nonzero()[0][0])


def validate_tables(tables: Mapping[str, pd.DataFrame], folder: Path) -> None:
    """Check columns, keys and timetable consistency; raise :class:`InputError` on the first fault."""
    for name, df in tables.items():
        if name in TABLE_COLUMNS:
            _require_columns(df, name, folder / TABLE_FILES[name])
    blocks, legs, trips, lay = tables["blocks"], tables["legs"], tables["trips"], tables["layovers"]
    lf = folder / TABLE_FILES["legs"]
    if blocks["block_id"].duplicated().any():
        raise InputError(folder / TABLE_FILES["blocks"], "block_id", "duplicate block ids")
    unknown = ~legs["block_id"].isin(blocks["block_id"])
    if unknown.any():
        row = _first_bad_row(unknown)
        raise InputError(lf, f"row {row}, block_id", "block not in blocks.parquet")
    for col in ("distance_km", "duration_s", "dwell_s"):
        bad = ~(legs[col].astype(float) >= 0)
        if bad.any():
            raise InputError(lf, f"row {_first_bad_row(bad)}, {col}", "expected a value >= 0")
    seq = legs.groupby("block_id", sort=False)["leg_seq"].transform(lambda s: s.diff().fillna(1))
    bad = seq != 1
    if bad.any():
        raise InputError(lf, f"row {_first_bad_row(bad)}, leg_seq", "expected 0,1,2,... per block")
    dep = legs.groupby("block_id", sort=False)["depart_s"].diff().fillna(0)
    bad = dep < 0
    if bad.any():
        raise InputError(
            lf, f"row {_first_bad_row(bad)}, depart_s", "expected non-decreasing times"
        )
    if not lay.empty:
        bad = ~lay["terminal_id"].isin(tables["terminals"]["terminal_id"])
        if bad.any():
            raise InputError(
                folder / TABLE_FILES["layovers"],
                f"row {_first_bad_row(bad)}, terminal_id",
                "terminal not in terminals.parquet",
            )
    if not trips["block_id"].isin(blocks["block_id"]).all():
        raise InputError(folder / TABLE_FILES["trips"], "block_id", "block not in blocks.parquet")


def load_instance(folder: str | Path) -> Instance:
    """Load and validate the instance in ``folder``."""
    folder = Path(folder)
    toml_path = folder / "instance.toml"
    if not toml_path.is_file():
        raise InputError(folder, None, "not an instance folder (no instance.toml)")
    try:
        doc = tomllib.loads(toml_path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise InputError(toml_path, None, f"invalid TOML: {exc}") from None
    meta, service_date = _instance_table(doc, toml_path)
    params = parameters_from_toml(doc.get("parameters", {}), toml_path)
    calib_path = folder / CALIBRATION_FILE
    if calib_path.is_file():
        params, meta = _apply_calibration(calib_path, params, meta)
    tables: dict[str, pd.DataFrame] = {}
    for name, file in TABLE_FILES.items():
        path = folder / file
        if not path.is_file():
            raise InputError(path, None, f"missing table {name}")
        try:
            tables[name] = pd.read_parquet(path)
        except Exception as exc:  # noqa: BLE001 - any parquet failure is bad input
            raise InputError(path, None, f"unreadable Parquet: {exc}") from None
    rej_path = folder / REJECTED_FILE
    rejected = (
        pd.read_csv(rej_path, dtype=str, keep_default_na=False)
        if rej_path.is_file()
        else pd.DataFrame(columns=["block_id", "reason"])
    )
    tables["legs"] = tables["legs"].sort_values(["block_id", "leg_seq"], kind="stable")
    tables["legs"] = tables["legs"].reset_index(drop=True)
    validate_tables(tables, folder)
    return Instance(
        path=folder,
        name=str(meta["name"]),
        service_date=service_date,
        timezone=str(meta["timezone"]),
        params=params,
        rejected=rejected,
        meta=meta,
        **tables,
    )


INSTANCE_KEYS = ("name", "service_date", "timezone")
"""The keys ``[instance]`` must hold (the builder adds sources, versions and notes)."""


def _instance_table(doc: Mapping[str, Any], toml_path: Path) -> tuple[dict[str, Any], date]:
    """The checked ``[instance]`` table of an ``instance.toml`` and its service date."""
    other = sorted(set(doc) - {"instance", "parameters"})
    if other:
        raise InputError(toml_path, other[0], "unknown top-level key; expected the [instance] "
                         "table and [parameters.<group>] tables")  # fmt: skip
    meta = doc.get("instance")
    if not isinstance(meta, dict):
        raise InputError(toml_path, "[instance]", f"missing table; expected [instance] with "
                         f"{', '.join(INSTANCE_KEYS)}")  # fmt: skip
    if not isinstance(doc.get("parameters", {}), dict):
        raise InputError(toml_path, "parameters", "expected [parameters.<group>] tables")
    for key in INSTANCE_KEYS:
        if key not in meta:
            raise InputError(toml_path, f"instance.{key}", "missing")
    for key in ("name", "timezone"):
        if not isinstance(meta[key], str) or not meta[key]:
            raise InputError(toml_path, f"instance.{key}",
                             f"expected a non-empty string, got {meta[key]!r}")  # fmt: skip
    try:
        service_date = date.fromisoformat(str(meta["service_date"]))
    except ValueError:
        raise InputError(toml_path, "instance.service_date", "expected YYYY-MM-DD") from None
    try:
        ZoneInfo(meta["timezone"])
    except (ZoneInfoNotFoundError, ValueError):
        raise InputError(toml_path, "instance.timezone", f"unknown time zone "
                         f"{meta['timezone']!r}; expected an IANA zone name such as "
                         "'America/Toronto'") from None  # fmt: skip
    return dict(meta), service_date


def _apply_calibration(path: Path, params: Parameters, meta: Mapping[str, Any]) -> tuple[Any, dict]:
    """``params`` with ``calibration.toml``'s parameters over them; its ``[calibration]`` table
    as ``meta["calibration"]``."""
    from wrbus_opt.parameters import make_parameters

    try:
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise InputError(path, None, f"invalid TOML: {exc}") from None
    except UnicodeDecodeError as exc:
        raise InputError(path, f"byte offset {exc.start}",
                         "not UTF-8 text; re-save it as UTF-8") from None  # fmt: skip
    unknown = sorted(set(doc) - set(CALIBRATION_TABLES))
    if unknown:
        raise InputError(path, unknown[0], f"unknown key; expected the tables {CALIBRATION_TABLES}")
    for key in CALIBRATION_TABLES:
        if not isinstance(doc.get(key, {}), Mapping):
            raise InputError(path, key, f"expected a table [{key}]")
    tables = doc.get("parameters", {})
    parameters_from_toml(tables, path)  # names, groups, types and ranges, one by one
    merged = dataclasses.asdict(params) | {n: tables[g][n] for g in tables for n in tables[g]}
    params = make_parameters(merged, path)  # and together with instance.toml's values
    return params, {**meta, "calibration": dict(doc.get("calibration", {}))}


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int | float):
        return repr(value)
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    return '"' + str(value).replace("\\", "\\\\").replace('"', '\\"') + '"'


def render_instance_toml(meta: Mapping[str, Any], params: Parameters) -> str:
    """TOML text of ``[instance]`` and the grouped ``[parameters.*]`` tables, with units."""
    from wrbus_opt.parameters import CATALOGUE

    lines = ["# wrbus_opt instance; parameter units and ranges: wrbus_opt/parameters.csv", ""]
    lines.append("[instance]")
    for key, value in meta.items():
        if not isinstance(value, Mapping):
            lines.append(f"{key} = {_toml_value(value)}")
    for key, value in meta.items():
        if isinstance(value, Mapping):
            lines += ["", f"[instance.{key}]"]
            lines += [f"{k} = {_toml_value(v)}" for k, v in value.items()]
    for group, table in parameters_to_toml(params).items():
        lines += ["", f"[parameters.{group}]"]
        for name, value in table.items():
            spec = CATALOGUE[name]
            lines.append(f"{name} = {_toml_value(value)}  # [{spec.unit}] {spec.description}")
    return "\n".join(lines) + "\n"


def write_instance(
    folder: str | Path,
    meta: Mapping[str, Any],
    params: Parameters,
    tables: Mapping[str, pd.DataFrame],
    rejected: pd.DataFrame,
    source_md: str,
    extra_files: Mapping[str, bytes] | None = None,
) -> Path:
    """Write an instance folder atomically (staged beside ``folder``, then renamed into place)."""
    folder = Path(folder)
    folder.parent.mkdir(parents=True, exist_ok=True)
    stage = Path(tempfile.mkdtemp(prefix=f".{folder.name}.", dir=folder.parent))
    try:
        (stage / "instance.toml").write_text(render_instance_toml(meta, params), encoding="utf-8")
        for name, file in TABLE_FILES.items():
            tables[name].to_parquet(stage / file, index=False, compression="zstd")
        rejected.to_csv(stage / REJECTED_FILE, index=False)
        (stage / "SOURCE.md").write_text(source_md, encoding="utf-8")
        for rel, data in (extra_files or {}).items():
            target = stage / rel
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_bytes(data)
        validate_tables(dict(tables), stage)
        replace_dir(stage, folder)
    finally:
        if stage.exists():
            shutil.rmtree(stage, ignore_errors=True)
    return folder


def replace_dir(stage: Path, folder: Path) -> None:
    """Move ``stage`` to ``folder``, replacing an existing folder with two renames."""
    old = None
    if folder.exists():
        old = folder.with_name(f".{folder.name}.old-{os.getpid()}")
        os.replace(folder, old)
    os.replace(stage, folder)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def instance_hash(folder: str | Path) -> str:
    """SHA-256 over every data file of the instance (relative path and bytes), in sorted order.

    Left out: hidden files and folders, the scratch folders :data:`HASH_EXCLUDED_DIRS` and the
    energy caches :data:`ENERGY_CACHE_DIRS` and the files :data:`DERIVED_FILES` at the top level
    (derived from the data hashed here).
    """
    folder = Path(folder)
    digest = hashlib.sha256()
    for path in sorted(p for p in folder.rglob("*") if p.is_file()):
        rel = path.relative_to(folder)
        if any(part.startswith(".") or part in HASH_EXCLUDED_DIRS for part in rel.parts):
            continue
        if len(rel.parts) > 1 and rel.parts[0] in ENERGY_CACHE_DIRS:
            continue
        if len(rel.parts) == 1 and rel.name in DERIVED_FILES:
            continue
        digest.update(rel.as_posix().encode())
        digest.update(hashlib.sha256(path.read_bytes()).digest())
    return digest.hexdigest()
