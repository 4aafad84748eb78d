"""Solver validation on real validation instances (``instances/validation/NAME/``;
formulations/validation.md).

Each instance is solved, per risk measure and alpha of its ``known_optima.csv``, by

- ``menu``: the menu MILP (HiGHS, the solver profile given);
- ``extensive``: the extensive MILP (HiGHS);
- ``scip``: the same menu model built afresh and solved by SCIP (Pyomo's ``scip_direct``
  interface to pyscipopt, relative gap 1e-9);
- ``brute``: the oracle of :mod:`wrbus_opt.validation.oracle` re-derived now (every raw-lever
  combination scored by the simulator), unless ``brute=False``;

and the row agrees when every objective equals the known optimum within :data:`REL_TOL`
(or all are infeasible: known ``inf``).
"""

from __future__ import annotations

import math
import platform
from importlib.metadata import version
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from wrbus_opt.errors import InputError
from wrbus_opt.optimise.config import SolveConfig
from wrbus_opt.optimise.settings import SolveSettings

REL_TOL = 1e-6
"""Objectives agree when ``|a - known| <= REL_TOL * max(1, |known|)`` [1]: HiGHS stops at a
relative MIP gap of 1e-6 (default profile) and the oracle sums eq. cost in another order."""
SCIP_REL_GAP = 1e-9
TABLE_COLUMNS = ("instance", "measure", "alpha", "known_usd_per_day", "menu_usd_per_day",
                 "extensive_usd_per_day", "brute_usd_per_day", "scip_usd_per_day", "agree")  # fmt: skip


def instance_folders(root: str | Path) -> list[Path]:
    """Validation instance folders under ``root`` (those with ``instance.toml``)."""
    return sorted(p for p in Path(root).iterdir() if (p / "instance.toml").is_file())


def _scip() -> Any:
    from pyomo.contrib.solver.common.base import Availability

    try:
        from pyomo.contrib.solver.solvers.scip.scip_direct import ScipDirect
    except ImportError:  # pragma: no cover - older Pyomo
        ScipDirect = None  # noqa: N806
    opt = None if ScipDirect is None else ScipDirect()
    if opt is None or opt.available() not in (Availability.FullLicense,
                                              Availability.LimitedLicense):  # fmt: skip
        raise InputError("scip", None, "the second solver needs pyscipopt (a dev dependency: "
                         "pip install -e '.[dev]'); or pass --no-scip")  # fmt: skip
    return opt


def scip_objective(menu: Any, en: Any, spec: Any, opt: Any) -> float:
    """SCIP's optimal objective of the menu model (``inf`` when infeasible)."""
    from pyomo.contrib.solver.common.results import TerminationCondition as TC

    from wrbus_opt.optimise.menu import ModelOptions
    from wrbus_opt.optimise.plan import build_formulation

    model, _ = build_formulation(menu, en, ModelOptions(spec), "menu")
    res = opt.solve(model, load_solutions=False, raise_exception_on_nonoptimal_result=False,
                    rel_gap=SCIP_REL_GAP, abs_gap=0.0, time_limit=120.0)  # fmt: skip
    tc = res.termination_condition
    if tc in (TC.provenInfeasible, TC.infeasibleOrUnbounded):
        return math.inf
    if tc != TC.convergenceCriteriaSatisfied:
        return math.nan
    return float(res.incumbent_objective)


def _objective(plan: Any) -> float:
    if plan.status == "infeasible":
        return math.inf
    return float(plan.objective_usd_per_day) if plan.status == "optimal" else math.nan


def agrees(known: float, values: list[float]) -> bool:
    """Every value equals ``known`` within :data:`REL_TOL` (``inf`` only with ``inf``)."""
    for v in values:
        if math.isinf(known) or math.isinf(v):
            if not (math.isinf(known) and math.isinf(v)):
                return False
        elif not abs(v - known) <= REL_TOL * max(1.0, abs(known)):  # NaN fails too
            return False
    return True


def validate_instance(folder: str | Path, profile: Any = None, brute: bool = True,
                      scip: bool = True, model: str | None = None,
                      known: pd.DataFrame | None = None) -> pd.DataFrame:  # fmt: skip
    """The agreement rows of one validation instance (columns :data:`TABLE_COLUMNS`);
    ``known``: its :func:`~wrbus_opt.validation.known_optima.read_known_optima` (default: read
    here)."""
    from wrbus_opt.optimise.prepare import prepare
    from wrbus_opt.optimise.solve_plan import solve_menu
    from wrbus_opt.simulate.risk import RiskSpec
    from wrbus_opt.validation.known_optima import read_known_optima, run_oracle

    folder = Path(folder)
    if known is None:
        known = read_known_optima(folder)
    prep = prepare(folder, SolveConfig(winter_cv=False), model, keep_energies=True)
    k = int(prep.inst.params.joint_k)
    opt = _scip() if scip else None
    table = run_oracle(folder, model).table if brute else None
    rows = []
    for r in known.itertuples(index=False):
        spec = RiskSpec(str(r.measure), float(r.alpha), k)
        vals = {form: _objective(solve_menu(prep.menu, prep.energies, spec, SolveSettings(formulation=form, site_chargers=False, profile=profile))) for form in ("menu", "extensive")}  # fmt: skip
        vals["brute"] = math.nan
        if table is not None:
            n = table.best(spec.measure, spec.alpha, k)
            vals["brute"] = math.inf if n is None else float(table.cost_usd_per_day[n])
        vals["scip"] = scip_objective(prep.menu, prep.energies, spec, opt) if opt else math.nan
        checked = [vals["menu"], vals["extensive"]]
        checked += [vals["brute"]] if brute else []
        checked += [vals["scip"]] if scip else []
        rows.append({
            "instance": folder.name, "measure": spec.measure, "alpha": spec.alpha,
            "known_usd_per_day": float(r.cost_usd_per_day),
            **{f"{f}_usd_per_day": vals[f] for f in ("menu", "extensive", "brute", "scip")},
            "agree": agrees(float(r.cost_usd_per_day), checked),
        })  # fmt: skip
    return pd.DataFrame(rows, columns=list(TABLE_COLUMNS))


def validate_instances(folders: list[Path], profile: Any = None, brute: bool = True,
                       scip: bool = True, model: str | None = None) -> pd.DataFrame:  # fmt: skip
    """:func:`validate_instance` of every folder, concatenated. Every folder's
    ``known_optima.csv`` is read and checked first: a malformed one is refused before any
    instance is solved."""
    from wrbus_opt.validation.known_optima import read_known_optima

    known = [read_known_optima(f) for f in folders]
    return pd.concat([validate_instance(f, profile, brute, scip, model, k)
                      for f, k in zip(folders, known, strict=True)], ignore_index=True)  # fmt: skip


def write_agreement(table: pd.DataFrame, out: str | Path, folders: list[Path],
                    profile: Any, brute: bool, scip: bool) -> Path:  # fmt: skip
    """``OUT/validate_solver.csv`` and ``.json`` (rows and provenance), atomically."""
    import json

    import pyomo

    from wrbus_opt.instance import instance_hash
    from wrbus_opt.io import write_csv_atomic, write_text_atomic

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    write_csv_atomic(table, out / "validate_solver.csv")
    prov = {
        "instances": {f.name: instance_hash(f) for f in folders},
        "solver_profile": getattr(profile, "name", profile or "highs"), "brute": brute,
        "scip": scip, "rel_tol": REL_TOL, "scip_rel_gap": SCIP_REL_GAP,
        "wrbus_opt": version("wrbus_opt"), "pyomo": pyomo.__version__,
        "highspy": version("highspy"), "numpy": np.__version__,
        "python": platform.python_version(),
    }  # fmt: skip
    if scip:
        prov["pyscipopt"] = version("pyscipopt")
    rows = json.loads(table.to_json(orient="records"))
    write_text_atomic(out / "validate_solver.json",
                      json.dumps({"provenance": prov, "rows": rows}, indent=2) + "\n")  # fmt: skip
    return out


def run_validate_solver(cases: str | Path, synthetic: bool = False, site_chargers: bool = False,
                        profile: Any = None, brute: bool = True, scip: bool = True,
                        out: str | Path | None = None) -> tuple[pd.DataFrame, str]:  # fmt: skip
    """``wrbus validate-solver``: the validation instances of ``cases`` (menu, extensive, brute
    force, SCIP vs ``known_optima.csv``), or -- with ``synthetic``, ``site_chargers`` or when
    ``cases`` holds no instance folder -- the synthetic ``tiny-*`` cases (brute force, menu,
    extensive). Returns the table and its one-line summary; writes ``OUT/validate_solver.*``
    for the instances when ``out`` is given."""
    from wrbus_opt.validation.ladder import CASE_FILE, validate_solver

    cases = Path(cases)
    if not cases.is_dir():
        raise InputError(cases, None, "not a folder of validation cases")
    folders = [] if synthetic or site_chargers else instance_folders(cases)
    if not folders:
        tiny = sorted(p for p in cases.glob("tiny-*") if (p / CASE_FILE).is_file())
        if not tiny:
            raise InputError(cases, None, "no tiny-* validation cases and no validation "
                             "instances (*/instance.toml) found")  # fmt: skip
        table = validate_solver(tiny, site_chargers=site_chargers, profile=profile)
        n_ok = int(table["agree"].sum())
        return table, f"brute force, menu and extensive agree on {n_ok}/{len(table)} cases"
    table = validate_instances(folders, profile, brute, scip)
    if out is not None:
        write_agreement(table, out, folders, profile, brute, scip)
    n_ok = int(table["agree"].sum())
    who = ", ".join(["menu", "extensive"] + (["brute force"] if brute else [])
                    + (["SCIP"] if scip else []))  # fmt: skip
    return table, f"known optimum, {who} agree on {n_ok}/{len(table)} rows"
