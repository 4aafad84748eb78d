"""``known_optima.csv`` of a validation instance, derived by the brute-force oracle
(:mod:`wrbus_opt.validation.oracle`; formulations/validation.md).

``wrbus instance known-optima DIR`` (alias ``wrbus validate-solver --derive-optima DIR``) draws
the in-sample scenarios ``wrbus solve DIR`` draws (the ``n_cold_days`` coldest design days of the
record, ``draws_per_day`` draws each, the instance's seed), enumerates every combination of the
raw levers, and writes for each risk measure and alpha of the grid the cheapest combination
meeting it:

    measure, alpha, cost_usd_per_day, option_choice, derived_by

(``option_choice``: the issue's "option choice"; ``cost_usd_per_day`` is ``inf`` and
``option_choice`` empty when no combination meets alpha). ``known_optima.json`` beside it holds
the provenance: instance hash, seed, days, draws, lever grid, joint ``k``, energy model,
package versions.
"""

from __future__ import annotations

import csv
import io
import json
import math
import platform
from dataclasses import asdict, dataclass
from importlib.metadata import version
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from wrbus_opt.energy.context import EnergyContext
from wrbus_opt.validation.oracle import DEFAULT_GRID, BruteTable, LeverGrid, brute_force_levers

CSV_NAME = "known_optima.csv"
JSON_NAME = "known_optima.json"
COLUMNS = ("measure", "alpha", "cost_usd_per_day", "option_choice", "derived_by")
MEASURES = ("fleet-mean", "per-block", "joint")
ALPHAS = (0.0, 0.05, 0.1, 0.2, 0.3, 0.5)
DERIVED_BY = "brute-force raw levers; simulator kernel; simulator daily_cost_usd"
MAX_COMBINATIONS = 70_000
"""Largest enumeration the oracle accepts (16 levers per block: 4 blocks)."""


@dataclass(frozen=True, eq=False)
class OracleRun:
    """The brute-force table of an instance and what it was drawn on."""

    table: BruteTable
    provenance: dict[str, Any]


def in_sample_setup(folder: str | Path, model: str | None = None) -> tuple[Any, Any, dict, Any, Any]:
    """``(inst, tt, weather_by_day, energy_model, spec)`` of ``wrbus solve DIR``'s in-sample
    scenarios (coldest ``n_cold_days`` design days, ``draws_per_day``, the instance's seed)."""
    from wrbus_opt.energy.ensure import ensure_model
    from wrbus_opt.energy.physics.legs import day_weather
    from wrbus_opt.energy.registry import DEFAULT_MODEL
    from wrbus_opt.energy.timetable import timetable_from_instance
    from wrbus_opt.instance import load_instance
    from wrbus_opt.scenarios import ScenarioSpec
    from wrbus_opt.scenarios.winters import DaySelection, design_days

    inst = load_instance(folder)
    p = inst.params
    energy = ensure_model(inst, model or DEFAULT_MODEL)
    days = design_days(inst).select(DaySelection("coldest"), int(p.n_cold_days))
    spec = ScenarioSpec.from_params(p, days)
    weather = {d: day_weather(inst.model_weather, d) for d in days}
    return inst, timetable_from_instance(inst), weather, energy, spec


def run_oracle(folder: str | Path, model: str | None = None,
               grid: LeverGrid = DEFAULT_GRID) -> OracleRun:  # fmt: skip
    """Brute force over the raw levers of the instance ``folder`` (refuses more than
    :data:`MAX_COMBINATIONS` combinations with a one-line error)."""
    from wrbus_opt.energy.registry import DEFAULT_MODEL
    from wrbus_opt.errors import InputError
    from wrbus_opt.instance import instance_hash

    inst, tt, weather, energy, spec = in_sample_setup(folder, model)
    n = grid.per_block ** len(tt.block_ids)
    if n > MAX_COMBINATIONS:
        raise InputError(folder, "blocks", f"{len(tt.block_ids)} blocks give {n} lever "
                         f"combinations; the oracle enumerates at most {MAX_COMBINATIONS} "
                         "(slice 3-4 blocks)")  # fmt: skip
    table = brute_force_levers(EnergyContext(tt, weather, inst.params, energy), spec, grid)
    prov = {
        "instance": str(folder), "instance_hash": instance_hash(folder),
        "energy_model": str(getattr(energy, "name", model or DEFAULT_MODEL)),
        "seed": spec.seed, "days": [d.isoformat() for d in spec.days],
        "draws_per_day": spec.draws_per_day, "joint_k": int(inst.params.joint_k),
        "lever_grid": asdict(grid), "combinations": int(n), "scenario_draws": "trip-level",
        "wrbus_opt": version("wrbus_opt"), "numpy": np.__version__,
        "python": platform.python_version(),
    }  # fmt: skip
    return OracleRun(table, prov)


def known_optima(run: OracleRun, alphas: tuple[float, ...] = ALPHAS,
                 measures: tuple[str, ...] = MEASURES) -> pd.DataFrame:  # fmt: skip
    """One row per (measure, alpha): the oracle's optimum (columns :data:`COLUMNS`)."""
    k = int(run.provenance["joint_k"])
    rows = []
    for measure in measures:
        for alpha in alphas:
            n = run.table.best(measure, alpha, k)
            rows.append({
                "measure": measure, "alpha": float(alpha),
                "cost_usd_per_day": math.inf if n is None else float(run.table.cost_usd_per_day[n]),
                "option_choice": "" if n is None else run.table.describe(n),
                "derived_by": DERIVED_BY,
            })  # fmt: skip
    return pd.DataFrame(rows, columns=list(COLUMNS))


def write_known_optima(folder: str | Path, model: str | None = None,
                       alphas: tuple[float, ...] = ALPHAS, out: str | Path | None = None,
                       grid: LeverGrid = DEFAULT_GRID) -> pd.DataFrame:  # fmt: skip
    """Derive and write ``known_optima.csv`` and ``known_optima.json`` (into ``out``, default
    the instance folder; atomic writes). Returns the table."""
    from wrbus_opt.io import write_text_atomic

    run = run_oracle(folder, model, grid)
    table = known_optima(run, alphas)
    target = Path(out) if out is not None else Path(folder)
    target.mkdir(parents=True, exist_ok=True)
    text = table.assign(alpha=table["alpha"].map(repr),  # shortest exact round trip
                        cost_usd_per_day=table["cost_usd_per_day"].map(repr)).to_csv(index=False)
    write_text_atomic(target / CSV_NAME, text)
    doc = {**run.provenance, "alphas": list(alphas), "measures": list(MEASURES),
           "columns": list(COLUMNS)}  # fmt: skip
    write_text_atomic(target / JSON_NAME, json.dumps(doc, indent=2) + "\n")
    return table


def read_known_optima(folder: str | Path) -> pd.DataFrame:
    """``known_optima.csv`` of ``folder``, checked row by row (columns :data:`COLUMNS`).

    Raises
    ------
    InputError
        One line naming the file, the row (its line in the file; the header is row 1) and the
        column of the first problem: a missing file, column or field, an unknown column, a
        measure not in :data:`MEASURES`, an ``alpha`` that is not a number in [0, 1], a
        ``cost_usd_per_day`` that is not a number >= 0 (or ``inf``), an ``option_choice``
        that :func:`parse_choice` refuses (or not empty exactly when the cost is ``inf``), a
        second row of the same (measure, alpha), or no rows at all.
    """
    from wrbus_opt.errors import InputError

    path = Path(folder) / CSV_NAME
    if not path.is_file():
        raise InputError(path, None, "missing; derive it with `wrbus instance known-optima DIR`")
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise InputError(path, None, f"not UTF-8 text (byte {exc.start})") from None
    except OSError as exc:
        raise InputError(path, None, f"cannot read: {exc.strerror}") from None
    reader = csv.reader(io.StringIO(text, newline=""))
    try:
        header = [c.strip() for c in next(reader, [])]
        cols = _header(path, header)
        rows: list[dict[str, Any]] = []
        seen: dict[tuple[str, float], int] = {}
        for fields in reader:
            line = reader.line_num
            if not any(f.strip() for f in fields):
                continue
            row = _row(path, line, dict(zip(cols, fields, strict=False)), len(fields), len(cols))
            key = (row["measure"], row["alpha"])
            if key in seen:
                raise InputError(path, f"row {line}", f"a second row of measure {key[0]!r}, "
                                 f"alpha {key[1]:g} (the first is row {seen[key]})")  # fmt: skip
            seen[key] = line
            rows.append(row)
    except csv.Error as exc:
        raise InputError(path, f"row {reader.line_num}", f"not CSV: {exc}") from None
    if not rows:
        raise InputError(path, None, "no rows; derive it with `wrbus instance known-optima DIR`")
    return pd.DataFrame(rows, columns=list(COLUMNS))


def _header(path: Path, header: list[str]) -> list[str]:
    from wrbus_opt.errors import InputError

    expected = f"expected the columns {','.join(COLUMNS)}"
    if not any(header):
        raise InputError(path, "row 1", f"empty; {expected}")
    for c in COLUMNS:
        if c not in header:
            raise InputError(path, f"column {c!r}", f"missing; {expected}")
    for c in header:
        if c not in COLUMNS:
            raise InputError(path, f"column {c!r}", f"unknown; {expected}")
        if header.count(c) > 1:
            raise InputError(path, f"column {c!r}", "appears twice")
    return header


def _row(path: Path, line: int, f: dict[str, str], n_fields: int, n_cols: int) -> dict[str, Any]:
    """One checked row of ``known_optima.csv`` (``line``: its line in the file)."""
    from wrbus_opt.errors import InputError

    if n_fields != n_cols:
        raise InputError(path, f"row {line}", f"expected {n_cols} fields, got {n_fields}")
    f = {k: v.strip() for k, v in f.items()}

    def where(col: str) -> str:
        return f"row {line}, column {col!r}"

    if f["measure"] not in MEASURES:
        raise InputError(path, where("measure"), f"expected one of {', '.join(MEASURES)}, "
                         f"got {f['measure']!r}")  # fmt: skip
    try:
        alpha = float(f["alpha"])
    except ValueError:
        alpha = math.nan
    if not 0.0 <= alpha <= 1.0:  # NaN fails too
        raise InputError(path, where("alpha"), f"expected a number in [0, 1], got {f['alpha']!r}")
    try:
        cost = float(f["cost_usd_per_day"])
    except ValueError:
        cost = math.nan
    if not cost >= 0.0:
        raise InputError(path, where("cost_usd_per_day"), "expected a number >= 0 [USD/day] "
                         f"(inf: no combination meets alpha), got {f['cost_usd_per_day']!r}")  # fmt: skip
    choice = f["option_choice"]
    if math.isinf(cost) and choice:
        raise InputError(path, where("option_choice"), "expected empty: the cost is inf (no "
                         "combination meets alpha)")  # fmt: skip
    if not math.isinf(cost):
        if not choice:
            raise InputError(path, where("option_choice"), "expected block:heater=H,buffer=B,"
                             "opp=U;... (empty only when the cost is inf)")  # fmt: skip
        parse_choice(choice, path, where("option_choice"))
    return {"measure": f["measure"], "alpha": alpha, "cost_usd_per_day": cost,
            "option_choice": choice, "derived_by": f["derived_by"]}  # fmt: skip


CHOICE_FORM = "block:heater=H,buffer=B,opp=U;... (H and U 0 or 1, B a buffer >= 1)"
"""The form of an ``option_choice`` (:meth:`~wrbus_opt.validation.oracle.BruteTable.describe`)."""


def parse_choice(text: str, source: str | Path = CSV_NAME, where: str = "option_choice"
                 ) -> dict[str, tuple[bool, float, bool]]:  # fmt: skip
    """``option_choice`` text -> ``{block_id: (heater, buffer, opportunity_charging)}``.

    A part that is not of the form :data:`CHOICE_FORM`, a lever outside its set (``heater``
    and ``opp`` 0 or 1, ``buffer`` a number >= 1) or a block named twice is an
    :class:`~wrbus_opt.errors.InputError` naming ``source`` and ``where``.
    """
    from wrbus_opt.errors import InputError

    out = {}
    for part in str(text).split(";"):
        block, _, levers = part.rpartition(":")
        items = [item.partition("=") for item in levers.split(",")]
        kv = {k.strip(): v.strip() for k, eq, v in items if eq}
        if not block.strip() or len(kv) != len(items) or set(kv) != {"heater", "buffer", "opp"}:
            raise InputError(source, where, f"expected {CHOICE_FORM}, got {part!r}")
        block = block.strip()
        for lever in ("heater", "opp"):
            if kv[lever] not in ("0", "1"):
                raise InputError(source, where, f"block {block!r}: {lever} must be 0 or 1, got "
                                 f"{kv[lever]!r}")  # fmt: skip
        try:
            buffer = float(kv["buffer"])
        except ValueError:
            buffer = math.nan
        if not (math.isfinite(buffer) and buffer >= 1.0):
            raise InputError(source, where, f"block {block!r}: buffer must be a number >= 1, "
                             f"got {kv['buffer']!r}")  # fmt: skip
        if block in out:
            raise InputError(source, where, f"block {block!r} appears twice")
        out[block] = (kv["heater"] == "1", buffer, kv["opp"] == "1")
    return out
