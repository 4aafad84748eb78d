"""Instance slices: a few real blocks of a real instance, its real weather and energy model.

``wrbus instance slice SRC --blocks B1,B2,B3 --out DIR`` keeps, of the instance ``SRC``:

- the named blocks with their trips, legs and layovers, unchanged (ids, times, distances);
- the terminals their layovers use (``n_layovers`` recounted on the kept layovers);
- the weather rows whose local date lies in ``--weather-from .. --weather-to`` (default: the
  whole record), byte-identical values;
- the energy-model caches the models read: the trained Sci-ML ensemble
  (``energy_model/sciml/``) and the EnergyPlus hourly reference with its run record and IDF
  (``energyplus/``; ``physics_calibrated`` fits on it); the reference EPW is left out (only
  ``wrbus energyplus run``/``energy validate`` read it). ``ensure`` finds both caches, so no
  solve retrains or reruns EnergyPlus;
- the EPW template only when the kept weather lacks RH or wind in some hour (the template fills
  those; with complete hours it changes nothing and is left out);
- the parameters, with ``draws_per_day``, ``oos_draws_per_day`` and ``n_cold_days`` replaced
  when given (small scenario sets for validation instances).

The slice is written atomically (:func:`~wrbus_opt.instance.write_instance`) with the parent's
attribution in ``SOURCE.md``; the same arguments give the same tables.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from datetime import date
from pathlib import Path
from typing import Any

import pandas as pd

from wrbus_opt import __version__
from wrbus_opt.data.replicate import copied_files, source_attribution
from wrbus_opt.errors import InputError
from wrbus_opt.instance import (
    TABLE_COLUMNS,
    Instance,
    instance_hash,
    load_instance,
    write_instance,
)

COPIED_FILES = (
    "energy_model/sciml",
    "energyplus/heating_hourly.csv.gz",
    "energyplus/energyplus_run.json",
    "energyplus/bus_cabin.idf",
)
"""Energy-cache files and folders copied byte for byte (relative to the instance)."""
SCENARIO_OVERRIDES = ("draws_per_day", "oos_draws_per_day", "n_cold_days")


@dataclasses.dataclass(frozen=True)
class SliceSpec:
    """What to keep of the source instance.

    Attributes
    ----------
    blocks : tuple of str
        Block ids, in the order given (the slice's blocks keep the source's table order).
    weather_from, weather_to : datetime.date or None
        Inclusive local dates of the kept weather rows (None: open end).
    draws_per_day, oos_draws_per_day, n_cold_days : int or None
        Scenario parameters of the slice (None: the source's).
    """

    blocks: tuple[str, ...]
    weather_from: date | None = None
    weather_to: date | None = None
    draws_per_day: int | None = None
    oos_draws_per_day: int | None = None
    n_cold_days: int | None = None


def parse_block_ids(text: str) -> tuple[str, ...]:
    """``B1,B2,B3`` -> ``("B1", "B2", "B3")``; empty or repeated ids are an error."""
    ids = tuple(s.strip() for s in str(text).split(","))
    if not ids or any(not s for s in ids):
        raise InputError("--blocks", None, f"expected comma-separated block ids, got {text!r}")
    dup = sorted({s for s in ids if ids.count(s) > 1})
    if dup:
        raise InputError("--blocks", None, f"block id {dup[0]!r} given twice")
    return ids


def slice_tables(inst: Instance, spec: SliceSpec) -> dict[str, pd.DataFrame]:
    """The slice's tables (columns of the source kept, rows in the source's order)."""
    src = Path(inst.path) if inst.path is not None else Path("instance")
    known = set(inst.blocks["block_id"].astype(str))
    for b in spec.blocks:
        if b not in known:
            raise InputError(src / "blocks.parquet", f"block_id {b!r}",
                             "unknown block id given to --blocks")  # fmt: skip
    keep = set(spec.blocks)
    out: dict[str, pd.DataFrame] = {}
    for name in ("blocks", "trips", "legs", "layovers"):
        df = getattr(inst, name)
        out[name] = df[df["block_id"].astype(str).isin(keep)].reset_index(drop=True)
    lay = out["layovers"]
    counts = lay.groupby("terminal_id", sort=False).size()
    terms = inst.terminals[inst.terminals["terminal_id"].isin(counts.index)].copy()
    terms["n_layovers"] = terms["terminal_id"].map(counts).astype(inst.terminals["n_layovers"].dtype)
    out["terminals"] = terms.reset_index(drop=True)
    w = inst.weather
    day = pd.to_datetime(w["time_local"]).dt.date
    mask = pd.Series(True, index=w.index)
    if spec.weather_from is not None:
        mask &= day >= spec.weather_from
    if spec.weather_to is not None:
        mask &= day <= spec.weather_to
    if not mask.any():
        raise InputError("--weather-from/--weather-to", None,
                         f"no weather rows of {src} in that date range")  # fmt: skip
    out["weather"] = w[mask].reset_index(drop=True)
    for name, df in out.items():
        missing = [c for c in TABLE_COLUMNS[name] if c not in df.columns]
        if missing:  # pragma: no cover - load_instance already checked
            raise InputError(src, name, f"missing column {missing[0]!r}")
    return out


def _extra_files(src: Path, meta: Mapping[str, Any], weather: pd.DataFrame) -> dict[str, bytes]:
    files = copied_files(src, COPIED_FILES)
    if needs_template(weather) and meta.get("epw_template"):
        files[str(meta["epw_template"])] = (src / str(meta["epw_template"])).read_bytes()
    return files


def check_energy_caches(src: Path) -> None:
    """Refuse a source without the energy-model caches the slice must carry (its short weather
    window could not train them): one line naming the missing file and the fix."""
    for rel in COPIED_FILES:
        if not (src / rel).exists():
            raise InputError(
                src / rel, None,
                "missing: the slice copies the source's trained Sci-ML ensemble and EnergyPlus "
                f"reference; make them first (`wrbus solve {src} --alpha 0.1` trains them once, "
                "or `wrbus instance slice` does when run from the command line)",
            )  # fmt: skip


def needs_template(weather: pd.DataFrame) -> bool:
    """Whether some kept hour lacks RH or wind (then the EPW template fills it)."""
    return bool(weather[["rh_pct", "wind_ms"]].isna().any().any())


def _source_markdown(meta: Mapping[str, Any], src: Path) -> str:
    lines = [
        f"# Instance `{meta['name']}`: a slice of `{meta['sliced_from']}`",
        "",
        f"Blocks {', '.join(f'`{b}`' for b in meta['slice_blocks'])} of the real instance "
        f"`{meta['sliced_from']}` (sha256 `{meta['source_sha256']}`), cut by "
        f"`wrbus instance slice` ({meta['built_with']}): their trips, legs and layovers "
        "unchanged, the terminals they lay over at, the real weather record "
        f"({meta.get('weather_from', 'start')} .. {meta.get('weather_to', 'end')}, local dates) "
        "and the source's energy-model data (trained Sci-ML ensemble, EnergyPlus reference).",
    ]
    return "\n".join(lines) + "\n" + source_attribution(src)


def slice_instance(src_dir: str | Path, spec: SliceSpec, out: str | Path,
                   name: str | None = None) -> Path:  # fmt: skip
    """Write the slice ``spec`` of the instance ``src_dir`` to ``out`` (replaced atomically)."""
    src = Path(src_dir)
    out = Path(out)
    if out.resolve() == src.resolve():
        raise InputError("--out", None, f"{out} is the source instance; choose another folder")
    for key in SCENARIO_OVERRIDES:
        v = getattr(spec, key)
        if v is not None and (isinstance(v, bool) or int(v) < 1):
            raise InputError(f"--{key.replace('_', '-')}", None, f"expected an integer >= 1, got {v!r}")
    inst = load_instance(src)
    check_energy_caches(src)
    tables = slice_tables(inst, spec)
    params = dataclasses.replace(
        inst.params, **{k: int(getattr(spec, k)) for k in SCENARIO_OVERRIDES
                        if getattr(spec, k) is not None})  # fmt: skip
    drop: tuple[str, ...] = ("built_utc", "name", "sampled_blocks", "sample_seed")
    if not needs_template(tables["weather"]):
        drop += ("epw_template", "epw_template_source")
    meta: dict[str, Any] = {k: v for k, v in inst.meta.items()
                            if not isinstance(v, Mapping) and k not in drop}  # fmt: skip
    meta = {
        "name": name or out.name, **meta, "built_with": f"wrbus_opt {__version__}",
        "sliced_from": src.resolve().name, "source_sha256": instance_hash(src),
        "slice_blocks": list(spec.blocks),
    }  # fmt: skip
    if spec.weather_from is not None:
        meta["weather_from"] = spec.weather_from.isoformat()
    if spec.weather_to is not None:
        meta["weather_to"] = spec.weather_to.isoformat()
    rejected = pd.DataFrame({"block_id": pd.Series([], dtype=str), "reason": []})
    return write_instance(out, meta, params, tables, rejected, _source_markdown(meta, src),
                          extra_files=_extra_files(src, inst.meta, tables["weather"]))  # fmt: skip


def table_digests(folder: str | Path, names: Sequence[str] = tuple(TABLE_COLUMNS)) -> dict[str, str]:
    """SHA-256 of each table's contents (values and column names, not the Parquet bytes)."""
    import hashlib

    out = {}
    for name in names:
        df = pd.read_parquet(Path(folder) / f"{name}.parquet")
        h = hashlib.sha256(",".join(map(str, df.columns)).encode())
        h.update(pd.util.hash_pandas_object(df, index=False).to_numpy().tobytes())
        out[name] = h.hexdigest()
    return out
