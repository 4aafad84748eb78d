"""Scale-test instances: N blocks resampled with replacement from a real instance's blocks.

A replicated instance is a SCALE BENCHMARK, not a real timetable: every copy of a block keeps
the block's real legs, trips and layovers (times, distances, stops), only the identifiers change:

- block ``B`` drawn for the ``k``-th time becomes ``B#k`` (its trips ``<trip_id>#k``);
- copy group ``k`` = the ``k``-th copy of every drawn block; its layovers use terminals
  ``<terminal_id>#g<k>``. Blocks of one group share terminals exactly as the real blocks do,
  and copies of the same block (always in different groups) never share a terminal, so a
  charger's capacity means what it means on the real network.

Weather, parameters and the energy-model data (``energyplus/``, ``energy_model/``, the EPW
template) are copied unchanged: they do not depend on the blocks.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from wrbus_opt import __version__
from wrbus_opt.errors import InputError
from wrbus_opt.instance import (
    HASH_EXCLUDED_DIRS,
    TABLE_COLUMNS,
    Instance,
    instance_hash,
    load_instance,
    write_instance,
)

COPIED_DIRS = ("energyplus", "energy_model")
"""Instance sub-folders copied as they are (scratch folders and dot files excluded)."""
COPY_SEP = "#"
"""Separator between an original identifier and its copy suffix."""


def sample_copies(block_ids: np.ndarray, n_blocks: int, seed: int) -> pd.DataFrame:
    """Draw ``n_blocks`` blocks with replacement; number the copies of each block.

    Returns
    -------
    pandas.DataFrame
        One row per drawn block, in draw order: ``block_id`` (original), ``copy`` (0 for the
        first draw of that block, 1 for the second, ...), ``new_block_id`` (``<orig>#<copy>``)
        and ``order`` (draw index).
    """
    rng = np.random.default_rng(seed)
    picks = rng.integers(0, len(block_ids), size=n_blocks)
    orig = pd.Series(np.asarray(block_ids, dtype=object)[picks], name="block_id")
    copy = orig.groupby(orig, sort=False).cumcount().to_numpy(np.int64)
    return pd.DataFrame(
        {
            "block_id": orig.to_numpy(),
            "copy": copy,
            "new_block_id": [f"{b}{COPY_SEP}{k}" for b, k in zip(orig, copy, strict=True)],
            "order": np.arange(n_blocks, dtype=np.int64),
        }
    )


def _expand(table: pd.DataFrame, copies: pd.DataFrame, sort_cols: list[str]) -> pd.DataFrame:
    """Rows of ``table`` repeated once per copy of their block, in draw order."""
    out = copies.merge(table, on="block_id", how="inner", validate="many_to_many")
    out = out.sort_values(["order", *sort_cols], kind="stable").reset_index(drop=True)
    out["block_id"] = out["new_block_id"]
    return out


def _suffix(values: pd.Series, copy: pd.Series, sep: str) -> pd.Series:
    return values.astype(str) + sep + copy.astype(str)


def terminal_id_for(terminal_id: str, group: int) -> str:
    """Identifier of ``terminal_id`` in copy group ``group``: ``<terminal_id>#g<group>``."""
    return f"{terminal_id}{COPY_SEP}g{group}"


def replicate_tables(inst: Instance, copies: pd.DataFrame) -> dict[str, pd.DataFrame]:
    """Blocks, trips, legs, layovers and terminals of the replicated instance (weather as is)."""
    blocks = _expand(inst.blocks, copies, [])
    trips = _expand(inst.trips, copies, ["trip_seq"])
    trips["trip_id"] = _suffix(trips["trip_id"], trips["copy"], COPY_SEP)
    legs = _expand(inst.legs, copies, ["leg_seq"])
    legs["trip_id"] = _suffix(legs["trip_id"], legs["copy"], COPY_SEP)
    lay = _expand(inst.layovers, copies, ["after_trip_seq"])
    used = lay.groupby(["terminal_id", "copy"], sort=True).size().rename("n_layovers")
    used = used.reset_index()
    lay["terminal_id"] = _suffix(lay["terminal_id"], lay["copy"], COPY_SEP + "g")
    src_terms = inst.terminals.drop(columns=["n_layovers"])
    terms = used.merge(src_terms, on="terminal_id", how="left", validate="many_to_one")
    terms = terms.sort_values(["copy", "terminal_id"], kind="stable").reset_index(drop=True)
    terms["terminal_id"] = [
        terminal_id_for(t, int(k)) for t, k in zip(terms["terminal_id"], terms["copy"], strict=True)
    ]
    out = {
        "blocks": blocks,
        "trips": trips,
        "legs": legs,
        "layovers": lay,
        "terminals": terms,
    }
    for name, df in out.items():
        extra = [c for c in getattr(inst, name).columns if c not in TABLE_COLUMNS[name]]
        cols = [*TABLE_COLUMNS[name], *[c for c in extra if c in df.columns]]
        out[name] = df[cols].reset_index(drop=True)
    out["weather"] = inst.weather
    return out


def copied_files(src: Path, rels: Sequence[str]) -> dict[str, bytes]:
    """The files at ``rels`` (files, or folders copied whole; relative to the instance
    ``src``) by relative path, byte for byte; missing ones, dot files and scratch folders
    (:data:`~wrbus_opt.instance.HASH_EXCLUDED_DIRS`) left out. Replicas and slices carry a
    source's energy-model data with it."""
    files: dict[str, bytes] = {}
    for rel in rels:
        path = src / rel
        paths = sorted(p for p in path.rglob("*") if p.is_file()) if path.is_dir() else [path]
        for p in paths:
            r = p.relative_to(src)
            if not p.is_file() or any(part.startswith(".") or part in HASH_EXCLUDED_DIRS
                                      for part in r.parts):  # fmt: skip
                continue
            files[r.as_posix()] = p.read_bytes()
    return files


def _extra_files(src: Path, meta: Mapping) -> dict[str, bytes]:
    """The energy-model data of the source instance, byte for byte."""
    files = copied_files(src, COPIED_DIRS)
    template = meta.get("epw_template")
    if template and (src / str(template)).is_file():
        files[str(template)] = (src / str(template)).read_bytes()
    return files


def _source_markdown(meta: Mapping, src: Path) -> str:
    lines = [
        f"# Instance `{meta['name']}`: SCALE BENCHMARK (not a real timetable)",
        "",
        f"**This is a SCALE BENCHMARK**: {meta['n_blocks']} blocks resampled with replacement "
        f"(numpy default_rng seed {meta['seed']}) from the blocks of the real instance "
        f"`{meta['replicated_from']}` (sha256 `{meta['source_sha256']}`) by "
        f"`wrbus instance replicate` ({meta['built_with']}). No agency runs this timetable.",
        "",
        "- Each copy keeps its block's real legs, trips and layovers; block ids are "
        "`<block>#<copy>`, trip ids `<trip>#<copy>`.",
        "- Copy group k = the k-th copy of every drawn block; its layover terminals are renamed "
        "`<terminal>#g<k>`, so copies of one block never share a charger site and charger "
        "capacity keeps its real meaning within a group.",
        "- Weather, parameters and the energy-model data (EnergyPlus reference, trained "
        "ensemble, EPW template) are the source instance's, unchanged.",
    ]
    return "\n".join(lines) + "\n" + source_attribution(src)


def replicate_instance(
    src_dir: str | Path, n_blocks: int, seed: int, out: str | Path, name: str | None = None
) -> Path:
    """Write a scale-test instance of ``n_blocks`` blocks resampled from ``src_dir``'s blocks.

    Parameters
    ----------
    src_dir : path
        A real instance folder (read only).
    n_blocks : int
        Blocks to draw, with replacement (>= 1).
    seed : int
        Seed of ``numpy.random.default_rng`` (same seed, same instance, byte for byte).
    out : path
        Folder to write (replaced atomically; must not be ``src_dir``).
    name : str, optional
        Instance name (default: the ``out`` folder name).

    Returns
    -------
    Path
        ``out``.
    """
    src = Path(src_dir)
    if isinstance(n_blocks, bool) or not isinstance(n_blocks, int | np.integer) or n_blocks < 1:
        raise InputError("--blocks", None, f"expected an integer >= 1, got {n_blocks!r}")
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise InputError("--seed", None, f"expected an integer >= 0, got {seed!r}")
    out = Path(out)
    if out.resolve() == src.resolve():
        raise InputError("--out", None, f"{out} is the source instance; choose another folder")
    inst = load_instance(src)
    if inst.blocks.empty:
        raise InputError(src / "blocks.parquet", None, "the source instance has no blocks")
    copies = sample_copies(inst.blocks["block_id"].to_numpy(), int(n_blocks), int(seed))
    tables = replicate_tables(inst, copies)
    meta: dict = {
        k: v
        for k, v in inst.meta.items()
        if not isinstance(v, Mapping) and k not in ("built_utc", "name")
    }
    meta = {
        "name": name or out.name,
        **meta,
        "built_with": f"wrbus_opt {__version__}",
        "scale_benchmark": True,
        "replicated_from": src.resolve().name,
        "source_sha256": instance_hash(src),
        "n_blocks": int(n_blocks),
        "seed": int(seed),
        "copy_groups": int(copies["copy"].max()) + 1,
    }
    rejected = pd.DataFrame({"block_id": pd.Series([], dtype=str), "reason": []})
    return write_instance(
        out, meta, inst.params, tables, rejected, _source_markdown(meta, src),
        extra_files=_extra_files(src, inst.meta),
    )  # fmt: skip


def source_attribution(src: Path) -> str:
    """The tail of a derived instance's SOURCE.md: the source instance's own SOURCE.md under a
    rule and heading (replicated and sliced instances keep their data's attribution)."""
    source = src / "SOURCE.md"
    text = source.read_text(encoding="utf-8").strip() if source.is_file() else "(none given)"
    return f"\n---\n\n## Attribution of the source instance (`{src.name}/SOURCE.md`)\n{text}\n"

