"""What the analyst's report shows, as plain data for the template (no formatting here).

:func:`report_view` turns the results of OUT (:mod:`wrbus_opt.report.results`), the instance
facts (:mod:`wrbus_opt.report.instance_facts`) and the energy validation
(:mod:`wrbus_opt.report.energy_summary`) into one dict of sections; the template
(``templates/report.html.j2``) only lays them out.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import pandas as pd

from wrbus_opt import __version__
from wrbus_opt.report import report_figures as figs
from wrbus_opt.report.costs import cost_breakdown
from wrbus_opt.report.energy_summary import EnergyValidation
from wrbus_opt.report.instance_facts import InstanceFacts
from wrbus_opt.report.results import OutResults, PlanResult
from wrbus_opt.simulate.plan_schema import TERMINAL_SEP

MEASURE_TEXT = {
    "fleet-mean": "the expected share of the fleet's blocks that fail",
    "per-block": "the failure probability of every single block",
    "joint": "the probability that more than {k} blocks fail on the same day",
}
"""What each risk measure bounds (formulations/risk.md), in words."""

VERSION_KEYS = ("wrbus_opt", "pyomo", "highspy", "numpy", "torch", "numba", "python")
"""Package versions recorded in a plan's provenance."""


def _none_if_nan(v: Any) -> Any:
    return None if isinstance(v, float) and math.isnan(v) else v


def records(frame: pd.DataFrame | None) -> list[dict[str, Any]]:
    """Rows of ``frame`` as dicts, NaN as None (empty for None)."""
    if frame is None:
        return []
    return [{k: _none_if_nan(v) for k, v in r.items()} for r in frame.to_dict(orient="records")]


def question_view(results: OutResults, facts: InstanceFacts) -> dict[str, Any]:
    """The question the results answer: measure, alphas, instance name."""
    risk = results.plans[0].doc["risk"]
    measure = str(risk["measure"])
    name = facts.meta.get("name") if facts.meta else None
    return {
        "kind": results.kind,
        "instance_name": name or str(results.provenance.get("instance", "the instance")),
        "measure": measure,
        "measure_text": MEASURE_TEXT.get(measure, measure).format(k=risk.get("k", 0)),
        "alphas": [p.alpha for p in results.plans],
        "site_chargers": any(bool(p.doc.get("site_chargers")) for p in results.plans),
    }


def scenario_days_view(plan: PlanResult) -> dict[str, Any]:
    """In-sample and out-of-sample days, draws and seeds of ``plan``."""
    sc = plan.doc.get("scenarios") or {}

    def one(key: str) -> dict[str, Any] | None:
        s = sc.get(key)
        return None if s is None else {**s, "days": sorted(s["days"])}

    return {"in_sample": one("in_sample"), "out_of_sample": one("out_of_sample"),
            "days_selection": plan.provenance.get("days_selection")}  # fmt: skip


def instance_view(facts: InstanceFacts, plan: PlanResult) -> dict[str, Any]:
    """The instance section: feed, service date, weather record, cold-wave days."""
    view: dict[str, Any] = {"ok": facts.ok, "note": facts.note, "path": str(facts.path or ""),
                            "plan_hash": facts.plan_hash, **scenario_days_view(plan)}  # fmt: skip
    if not facts.ok:
        return view
    meta, s = facts.meta or {}, facts.summary or {}
    view.update({
        "name": meta.get("name"), "gtfs": meta.get("gtfs"), "gtfs_sha256": meta.get("gtfs_sha256"),
        "service_date": s.get("service_date"), "timezone": meta.get("timezone"),
        "weather_files": list(meta.get("weather_files") or []),
        "weather_hours": s.get("weather_hours"), "weather_first": s.get("weather_first"),
        "weather_last": s.get("weather_last"),
        "interpolated_hours": meta.get("weather_interpolated_hours"),
        "long_gaps": meta.get("weather_long_gaps"),
        "blocks": s.get("blocks"), "trips": s.get("trips"), "terminals": s.get("terminals"),
        "chargeable_layovers": s.get("chargeable_layovers"),
        "threshold_c": s.get("cold_wave_threshold_c"),
        "percentile": facts.params.coldwave_percentile,
        "cold_wave_windows": s.get("cold_wave_windows"), "cold_wave_days": s.get("cold_wave_days"),
        "coldest_day": s.get("coldest_day"), "coldest_day_min_c": s.get("coldest_day_min_c"),
        "waves": [vars(w) for w in facts.cold_waves],
    })  # fmt: skip
    return view


def lever_columns(table: pd.DataFrame) -> list[dict[str, str]]:
    """The lever columns ``frontier.csv`` has (formulations/plan.md, "frontier.csv"), each with
    its header and kind (``count``, ``usd`` or ``text``), in the file's order."""
    fixed = {"bus_type_capital_usd_per_day": ("pack premium [USD/day]", "usd"),
             "spare_buses": ("spares", "count"), "spares_usd_per_day": ("spares [USD/day]", "usd"),
             "spare_locations": ("spares at", "text")}  # fmt: skip
    out = []
    for c in table.columns:
        if c.startswith("blocks_"):
            out.append({"key": c, "header": f"blocks on {c[len('blocks_'):]}", "kind": "count"})
        elif c in fixed:
            out.append({"key": c, "header": fixed[c][0], "kind": fixed[c][1]})
    return out


def frontier_view(results: OutResults) -> dict[str, Any] | None:
    """The frontier table, the seed's fixed policies and the figure (frontier OUT only)."""
    if results.frontier is None:
        return None
    table = results.frontier.sort_values("alpha")
    return {
        "points": records(table),
        "lever_columns": lever_columns(table),
        "fixed": records(results.fixed_policies),
        "figure": figs.frontier_figure(results.frontier, results.fixed_policies),
    }


def block_charges(doc: Mapping[str, Any]) -> dict[str, int]:
    """Per terminal id, the number of the plan's blocks that may charge there."""
    out: dict[str, int] = {}
    for b in doc["blocks"]:
        for t in str(b["terminals"]).split(TERMINAL_SEP) if b["terminals"] else ():
            out[t] = out.get(t, 0) + 1
    return out


def chargers_view(doc: Mapping[str, Any], facts: InstanceFacts) -> dict[str, Any]:
    """Chargers by terminal (sited: the plan's ``terminals``; not sited: every terminal has
    one) with the blocks charging at each, and the map when the instance's coordinates are
    known. Rows: the sited terminals, and any terminal some block charges at."""
    sited = bool(doc.get("site_chargers"))
    using = block_charges(doc)
    known = facts.terminals if facts.ok else None
    if sited:
        chargers = {str(t["terminal_id"]): int(t["chargers"]) for t in doc.get("terminals") or []}
    elif known is not None:
        chargers = {str(t): 1 for t in known["terminal_id"]}
    else:
        chargers = {t: 1 for t in using}
    names = {} if known is None else dict(zip(known["terminal_id"].astype(str),
                                              known["name"].astype(str), strict=True))  # fmt: skip
    ids = sorted(set(chargers) | set(using))
    shown = [t for t in ids if using.get(t, 0) or (sited and chargers.get(t, 0))]
    rows = [{"terminal_id": t, "name": names.get(t, ""), "chargers": chargers.get(t, 0),
             "blocks": using.get(t, 0)} for t in shown]  # fmt: skip
    drawn = None if known is None or known.empty else figs.terminal_map_figure(known, chargers, using)
    return {"sited": sited, "rows": rows, "total_chargers": sum(chargers.values()),
            "map": drawn}  # fmt: skip


def plan_view(plan: PlanResult, facts: InstanceFacts) -> dict[str, Any]:
    """One chosen plan: verdicts, levers and failure by block, cost, chargers, winters."""
    d = plan.doc
    view: dict[str, Any] = {
        "file": plan.path.name, "alpha": plan.alpha, "has_plan": plan.has_plan,
        "status": d.get("status"), "cost": d.get("objective_usd_per_day"),
        "mip_gap": d.get("mip_gap"), "solve_seconds": d.get("solve_seconds"),
        "in_sample_failure": d.get("in_sample_failure"),
        "out_of_sample_failure": d.get("out_of_sample_failure"),
        "out_of_sample_ci_high": d.get("out_of_sample_ci_high"),
        "meets_target": d.get("meets_target"), "min_achievable_risk": d.get("min_achievable_risk"),
        "winter_cv": list(d.get("winter_cv") or []),
        "winter_cv_failure_max": d.get("winter_cv_failure_max"),
        "winter_cv_meets_target": d.get("winter_cv_meets_target"),
        "robust": d.get("robust"), "robust_premium": d.get("robust_premium_usd_per_day"),
        "winter_figure": None,
    }  # fmt: skip
    if view["winter_cv"]:
        view["winter_figure"] = figs.winter_figure(view["winter_cv"], plan.alpha)
    if not plan.has_plan:
        return view
    blocks = list(d["blocks"])
    view.update({
        "blocks": blocks, "n_blocks": len(blocks),
        "n_heater": sum(bool(b["heater"]) for b in blocks),
        "n_buffer": sum(float(b["buffer"]) > 1.0 for b in blocks),
        "n_charging": sum(bool(b["opportunity_charging"]) for b in blocks),
        "n_failing": sum(float(b["in_sample_failure"]) > 0.0 for b in blocks),
        "costs": cost_breakdown(d, facts.params if facts.ok else None),
        "chargers": chargers_view(d, facts),
        "bus_types": d.get("bus_type_summary"),  # None: a plan without --bus-types
        "spare_buses": list(d.get("spare_buses") or []),
    })  # fmt: skip
    return view


def energy_view(energy: EnergyValidation | None, provenance: Mapping[str, Any]) -> dict[str, Any]:
    """The energy validation summary, or why there is none; the plans' energy model."""
    return {
        "found": energy is not None,
        "source": "" if energy is None else str(energy.source),
        "rows": [] if energy is None else list(energy.rows),
        "protocol": {} if energy is None else dict(energy.protocol),
        "n_cold_tail": None if energy is None else energy.n_cold_tail,
        "energy_model": provenance.get("energy_model"),
        "recorded": provenance.get("energy_validation"),
    }


def assumptions_view(plan: PlanResult, facts: InstanceFacts) -> dict[str, Any]:
    """Scenario settings of the plan and the instance's parameter catalogue values."""
    from wrbus_opt.parameters import CATALOGUE

    sc = (plan.doc.get("scenarios") or {}).get("in_sample") or {}
    params = []
    if facts.ok:
        for name, spec in CATALOGUE.items():
            value = getattr(facts.params, name)
            params.append({"group": spec.group, "name": name, "value": value,
                           "unit": spec.unit, "description": spec.description,
                           "changed": value != spec.default})  # fmt: skip
    return {"scenarios": sc, "formulation": plan.doc.get("formulation"), "params": params,
            "buffer_levels": plan.provenance.get("buffer_levels")}  # fmt: skip


def provenance_view(results: OutResults, facts: InstanceFacts) -> dict[str, Any]:
    """Instance hash, seeds, solver profile, package versions, the files read."""
    prov = results.provenance
    return {
        "instance": prov.get("instance"), "instance_hash": facts.plan_hash,
        "instance_status": facts.status,
        "seed": prov.get("seed"), "oos_seed": prov.get("oos_seed"),
        "solver_profile": dict(prov.get("solver_profile") or {}),
        "versions": [(k, prov[k]) for k in VERSION_KEYS if k in prov],
        "files": [p.path.name for p in results.plans],
        "out": str(results.out), "report_version": __version__,
        "design": prov.get("design"), "calibrate": prov.get("calibrate"),
        "internal_alpha": prov.get("internal_alpha"),
    }  # fmt: skip


def report_view(results: OutResults, facts: InstanceFacts,
                energy: EnergyValidation | None) -> dict[str, Any]:  # fmt: skip
    """Every section of the report."""
    first = results.plans[0]
    return {
        "question": question_view(results, facts),
        "instance": instance_view(facts, first),
        "frontier": frontier_view(results),
        "plans": [plan_view(p, facts) for p in results.plans],
        "energy": energy_view(energy, results.provenance),
        "assumptions": assumptions_view(first, facts),
        "provenance": provenance_view(results, facts),
    }


def alphas_text(alphas: Sequence[float]) -> str:
    """``0.05`` or ``0.1, 0.2``."""
    return ", ".join(f"{a:g}" for a in alphas)
