"""The results a report reads from ``OUT`` (written by ``wrbus solve`` or ``wrbus frontier``).

Only files: ``plan.json`` (solve) or ``frontier.csv``, ``fixed_policies.csv``, ``frontier.json``
and ``plan_alpha_<a>.json`` (frontier); never a solver object. Every plan file is checked
against the plan schema (:func:`wrbus_opt.simulate.plan_schema.read_plan`); a failed solve's plan (no
blocks) is kept as it is and shown as "no plan".
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from wrbus_opt.errors import InputError
from wrbus_opt.simulate.plan_schema import PLAN_SCHEMA_VERSION, read_plan

SOLVE_PLAN = "plan.json"
FRONTIER_CSV = "frontier.csv"
FIXED_CSV = "fixed_policies.csv"
FRONTIER_JSON = "frontier.json"
FRONTIER_PLAN_RE = re.compile(r"^plan_alpha_(?P<alpha>[0-9.eE+-]+)\.json$")


@dataclass(frozen=True, eq=False)
class PlanResult:
    """One plan file of OUT.

    Attributes
    ----------
    path : Path
    doc : dict
        The plan.json object as written (schema :data:`~wrbus_opt.simulate.plan_schema.PLAN_SCHEMA_VERSION`).
    has_plan : bool
        False for a failed solve (status not optimal/time limit: no blocks).
    """

    path: Path
    doc: dict[str, Any]
    has_plan: bool

    @property
    def alpha(self) -> float:
        return float(self.doc["risk"]["alpha"])

    @property
    def provenance(self) -> dict[str, Any]:
        return dict(self.doc.get("provenance") or {})


@dataclass(frozen=True, eq=False)
class OutResults:
    """Everything the report reads from OUT.

    Attributes
    ----------
    out : Path
    kind : str
        ``solve`` (OUT holds ``plan.json``) or ``frontier`` (OUT holds ``frontier.csv``).
    plans : tuple of PlanResult
        ``plan.json``, or the frontier's plans in increasing alpha.
    frontier, fixed_policies : pandas.DataFrame or None
        ``frontier.csv`` and ``fixed_policies.csv`` (frontier only).
    frontier_provenance : dict
        ``frontier.json`` ``provenance`` (frontier only; empty otherwise).
    """

    out: Path
    kind: str
    plans: tuple[PlanResult, ...]
    frontier: pd.DataFrame | None
    fixed_policies: pd.DataFrame | None
    frontier_provenance: dict[str, Any]

    @property
    def provenance(self) -> dict[str, Any]:
        """The provenance of the first plan (every plan of one OUT shares its instance)."""
        return self.plans[0].provenance if self.plans else dict(self.frontier_provenance)


def read_plan_result(path: Path) -> PlanResult:
    """Read one plan file; a plan with blocks is validated by
    :func:`~wrbus_opt.simulate.plan_schema.read_plan`.

    Raises
    ------
    InputError
        Unreadable JSON, another schema, or (with blocks) any field the schema refuses.
    """
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(path, None, f"cannot read plan JSON: {exc}") from None
    if not isinstance(doc, dict) or doc.get("schema_version") != PLAN_SCHEMA_VERSION:
        got = doc.get("schema_version") if isinstance(doc, dict) else None
        raise InputError(path, "schema_version", f"expected {PLAN_SCHEMA_VERSION} (a plan of "
                         f"`wrbus solve` or `wrbus frontier`), got {got!r}")  # fmt: skip
    has_plan = bool(doc.get("blocks"))
    if has_plan:
        read_plan(path)
    elif not isinstance(doc.get("risk"), dict) or "alpha" not in doc["risk"]:
        raise InputError(path, "risk.alpha", "missing key")
    return PlanResult(path, doc, has_plan)


def _read_csv(path: Path) -> pd.DataFrame:
    try:
        return pd.read_csv(path)
    except (OSError, ValueError) as exc:
        raise InputError(path, None, f"cannot read CSV: {exc}") from None


def _frontier_plans(out: Path) -> list[PlanResult]:
    found = sorted((float(m["alpha"]), p) for p in out.iterdir()
                   if (m := FRONTIER_PLAN_RE.match(p.name)))  # fmt: skip
    return [read_plan_result(p) for _, p in found]


def read_out(out: str | Path) -> OutResults:
    """Read the results of OUT.

    Raises
    ------
    InputError
        OUT is not a folder, holds neither ``plan.json`` nor ``frontier.csv``, or one of its
        result files is unreadable (one line naming the file).
    """
    out = Path(out)
    if not out.is_dir():
        raise InputError(out, None, "not a folder (expected the --out folder of `wrbus solve` "
                         "or `wrbus frontier`)")  # fmt: skip
    if (out / FRONTIER_CSV).is_file():
        frontier = _read_csv(out / FRONTIER_CSV)
        missing = {"alpha", "cost_usd_per_day", "out_of_sample_failure"} - set(frontier.columns)
        if missing:
            raise InputError(out / FRONTIER_CSV, None, f"missing columns {sorted(missing)}")
        fixed = _read_csv(out / FIXED_CSV) if (out / FIXED_CSV).is_file() else None
        prov: dict[str, Any] = {}
        if (out / FRONTIER_JSON).is_file():
            try:
                prov = dict(json.loads((out / FRONTIER_JSON).read_text(encoding="utf-8"))
                            .get("provenance") or {})  # fmt: skip
            except (OSError, ValueError, AttributeError) as exc:
                raise InputError(out / FRONTIER_JSON, None, f"cannot read JSON: {exc}") from None
        plans = _frontier_plans(out)
        if not plans:
            raise InputError(out, None, "frontier.csv but no plan_alpha_<a>.json beside it")
        return OutResults(out, "frontier", tuple(plans), frontier, fixed, prov)
    if (out / SOLVE_PLAN).is_file():
        return OutResults(out, "solve", (read_plan_result(out / SOLVE_PLAN),), None, None, {})
    raise InputError(out, None, "no plan.json or frontier.csv (expected the --out folder of "
                     "`wrbus solve` or `wrbus frontier`)")  # fmt: skip
