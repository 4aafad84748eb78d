"""``known_optima.csv`` of a validation instance, derived by the brute-force oracle
(:mod:`wrbus_opt.simulate.oracle`; formulations/validation.md).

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
from wrbus_opt.simulate.oracle import DEFAULT_GRID, BruteTable, LeverGrid, brute_force_levers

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
    from wrbus_opt.data.winters import DaySelection, design_days
    from wrbus_opt.energy.ensure import ensure_model
    from wrbus_opt.energy.legs import day_weather
    from wrbus_opt.energy.registry import DEFAULT_MODEL
    from wrbus_opt.energy.timetable import timetable_from_instance
    from wrbus_opt.instance import load_instance
    from wrbus_opt.scenarios import ScenarioSpec

    inst = load_instance(folder)
    p = inst.params
    energy = ensure_model(inst, model or DEFAULT_MODEL)
    days = design_days(inst).select(DaySelection("coldest"), int(p.n_cold_days))
    spec = ScenarioSpec(days=tuple(days), draws_per_day=int(p.draws_per_day), seed=int(p.seed),
                        forecast_error_sd_c=p.forecast_error_sd_c,
                        leg_noise_scale=p.leg_noise_scale, realised=False)  # fmt: skip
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
    """``known_optima.csv`` of ``folder`` (one-line error when missing or malformed)."""
    from wrbus_opt.errors import InputError

    path = Path(folder) / CSV_NAME
    if not path.is_file():
        raise InputError(path, None, "missing; derive it with `wrbus instance known-optima DIR`")
    df = pd.read_csv(path, keep_default_na=False, dtype={"option_choice": str})
    missing = [c for c in COLUMNS if c not in df.columns]
    if missing:
        raise InputError(path, f"column {missing[0]!r}", f"missing; expected {list(COLUMNS)}")
    df["cost_usd_per_day"] = df["cost_usd_per_day"].astype(float)
    return df


def parse_choice(text: str) -> dict[str, tuple[bool, float, bool]]:
    """``option_choice`` text -> ``{block_id: (heater, buffer, opportunity_charging)}``."""
    from wrbus_opt.errors import InputError

    out = {}
    for part in str(text).split(";"):
        block, _, levers = part.rpartition(":")
        try:
            kv = dict(item.split("=") for item in levers.split(","))
            out[block] = (kv["heater"] == "1", float(kv["buffer"]), kv["opp"] == "1")
        except (KeyError, ValueError):
            raise InputError(CSV_NAME, "option_choice", f"expected block:heater=H,buffer=B,"
                             f"opp=U;..., got {part!r}") from None  # fmt: skip
    return out
