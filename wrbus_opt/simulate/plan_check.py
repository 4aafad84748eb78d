"""``wrbus simulate --plan``: a plan replayed by the simulator, three ways (formulations/plan.md).

* :func:`simulate_plan_realised` (default): the plan under one realised plant (observed
  weather of ``--day``, leg-level draws) -- the seed's "same realised plant" view;
* :func:`replay_out_of_sample` (``--replay-oos``): the plan's own out-of-sample scenarios,
  redrawn from the plan's scenario record and scored by the same trip-level tasks as the
  optimiser's check, so ``failure_probability`` equals the plan's ``out_of_sample_failure``
  exactly (and ``risk_value`` / ``risk_ci_high`` / ``meets_target`` its own measure's);
* :func:`simulate_forecast_error` (``--forecast-error``): the plan at leg level on the
  optimiser's scenario distribution (the plan's days, forecast error on, a fresh seed): an
  independent check that agrees with ``out_of_sample_failure`` within its interval.

Every mode writes ``blocks.csv``, ``days.csv`` and ``fleet.json`` into ``out`` (atomically).
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass
from datetime import date
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd
from scipy.stats import norm

from wrbus_opt.energy.context import EnergyContext
from wrbus_opt.errors import InputError
from wrbus_opt.io import json_default, write_csv_atomic, write_text_atomic
from wrbus_opt.simulate.bounds import (
    DEFAULT_LEVEL,
    MeasureBound,
    clopper_pearson,
    fleet_failure,
    fleet_failure_ci,
    fleet_failure_se,
    measure_bound,
)
from wrbus_opt.simulate.plan_schema import (
    PlanRecord,
    ScenarioRecord,
    block_terminals_text,
    check_plan_energy,
    read_plan,
)
from wrbus_opt.simulate.plan_types import (
    plan_block_types,
    plan_bus_type_usd_per_day,
    plan_type_groups,
)
from wrbus_opt.simulate.policies import BlockPlan, block_plan_charge, block_plan_of

if TYPE_CHECKING:
    from wrbus_opt.energy.timetable import Timetable

FRESH_SEED_OFFSET = 1000
"""``--forecast-error`` default seed: the plan's out-of-sample seed plus this offset (fresh
streams, reproducible)."""


@dataclass(frozen=True, eq=False)
class PlanContext:
    """An instance and a plan read against it.

    Attributes
    ----------
    inst : Instance
    tt : Timetable
    plan : PlanRecord
    block_plan : BlockPlan
    instance_hash : str
    """

    inst: Any
    tt: Timetable
    plan: PlanRecord
    block_plan: BlockPlan
    instance_hash: str


def load_plan_context(folder: str | Path, plan_json: str | Path) -> PlanContext:
    """Load ``folder`` and the plan, refusing a plan of another instance or a malformed one."""
    from wrbus_opt.energy.timetable import timetable_from_instance
    from wrbus_opt.instance import instance_hash, load_instance

    inst = load_instance(folder)
    plan = read_plan(plan_json)
    tt = timetable_from_instance(inst)
    h = instance_hash(folder)
    return PlanContext(inst, tt, plan, block_plan_of(plan, tt, h), h)


def _block_ids(ctx: PlanContext) -> list[str]:
    return [str(b) for b in ctx.tt.block_ids]


def _typed(ctx: PlanContext) -> dict[str, Any]:
    """``evaluate_plan``'s bus-type arguments: each block under its type's parameters and the
    plan's pack premiums."""
    ids = _block_ids(ctx)
    return {"block_params": plan_type_groups(ctx.plan, ctx.inst, ids),
            "bus_type_usd_per_day": plan_bus_type_usd_per_day(ctx.plan, ctx.inst, ids)}  # fmt: skip


def _scenarios(ctx: PlanContext, flag: str) -> ScenarioRecord:
    rec = ctx.plan.out_of_sample
    if rec is None:
        raise InputError(ctx.plan.path, "scenarios.out_of_sample",
                         f"{flag} needs the plan's out-of-sample scenarios; this plan has none")  # fmt: skip
    return rec


def plan_model(ctx: PlanContext, rec: ScenarioRecord, model: Any = None,
               cache: str | Path | None = None) -> Any:  # fmt: skip
    """The plan's energy model (``rec.energy_model``); an explicit ``model`` must match it, and
    the energy data it reads must be those the plan was checked with."""
    from wrbus_opt.energy.ensure import energy_provenance
    from wrbus_opt.energy.registry import load_energy_model

    check_plan_energy(ctx.plan, energy_provenance(ctx.inst, rec.energy_model, cache))
    if model is not None:
        name = model if isinstance(model, str) else getattr(model, "name", None)
        if name != rec.energy_model:
            raise InputError("--model", None, f"the plan was checked with model "
                             f"{rec.energy_model!r}; drop --model or pass --model "
                             f"{rec.energy_model}")  # fmt: skip
        if not isinstance(model, str):
            return model
    return load_energy_model(ctx.inst, rec.energy_model, cache)


def _weather(inst: Any, days: tuple[date, ...],
             shift_c: dict[date, float] | None = None) -> dict[date, Any]:  # fmt: skip
    """Observed weather of ``days``; design days shifted as the plan records."""
    from wrbus_opt.energy.physics.legs import day_weather
    from wrbus_opt.scenarios.design import shifted_weather

    shift_c = shift_c or {}
    return {d: shifted_weather(day_weather(inst.model_weather, d), shift_c.get(d, 0.0))
            for d in days}  # fmt: skip


def _verdict(ctx: PlanContext, failed: np.ndarray) -> tuple[MeasureBound, dict[str, Any]]:
    p = ctx.plan
    r = measure_bound(failed, p.risk_measure, p.joint_k, DEFAULT_LEVEL)
    return r, {
        "risk_measure": p.risk_measure, "alpha": p.alpha, "joint_k": p.joint_k,
        "risk_value": r.failure, "risk_ci_high": r.ci_high, "meets_target": r.meets(p.alpha),
        "confidence_level": r.level,
    }  # fmt: skip


def _block_rows(ctx: PlanContext, failed: np.ndarray) -> pd.DataFrame:
    bp, tt = ctx.block_plan, ctx.tt
    k = failed.sum(axis=1)
    lo, hi = clopper_pearson(k, failed.shape[1])
    terms = [block_terminals_text(tt.terminal_ids[t] for t in ts) if ts else ""
             for ts in (bp.block_terminals or [None] * len(bp.heater))]  # fmt: skip
    frame = pd.DataFrame({
        "block_id": np.asarray(tt.block_ids).astype(str), "heater": bp.heater,
        "buffer": bp.buffer, "opportunity_charging": bp.opportunity_charging, "terminals": terms,
        "failure_probability": k / failed.shape[1], "failure_ci_low": lo, "failure_ci_high": hi,
    })  # fmt: skip
    types = plan_block_types(ctx.plan, _block_ids(ctx))
    if any(t is not None for t in types):
        frame["bus_type"] = types
    return frame


def _day_rows(days: tuple[date, ...], draws_per_day: int, failed: np.ndarray) -> pd.DataFrame:
    rows = []
    for i, d in enumerate(days):
        cols = failed[:, i * draws_per_day:(i + 1) * draws_per_day]
        rows.append({"day": d.isoformat(), "failure_probability": fleet_failure(cols)})
    return pd.DataFrame(rows)


def _write(out: Path, blocks: pd.DataFrame, days: pd.DataFrame, fleet: dict[str, Any]) -> None:
    out.mkdir(parents=True, exist_ok=True)
    write_csv_atomic(blocks, out / "blocks.csv")
    write_csv_atomic(days, out / "days.csv")
    headline: dict[str, Any] = {k: fleet[k] for k in ("failure_probability", "risk_value", "risk_ci_high",
                                      "meets_target") if k in fleet}  # fmt: skip
    doc: dict[str, Any] = {**headline, "fleet": fleet, "days": days.to_dict(orient="records")}
    write_text_atomic(out / "fleet.json", json.dumps(doc, indent=2, default=json_default) + "\n")


def plan_spare_counts(ctx: PlanContext) -> dict[int, int]:
    """``{terminal index: spares}`` of the plan's ``spare_buses`` (unknown terminal: error)."""
    from wrbus_opt.simulate.spare_dispatch import counts_from_records

    recs = [{"location": s.location, "count": s.count} for s in ctx.plan.spare_buses]
    return counts_from_records(recs, [str(t) for t in ctx.tt.terminal_ids], ctx.plan.path)


def plan_spare_params(ctx: PlanContext) -> Any:
    """The parameters of the plan's spares: the instance's, or with bus types the catalogue's
    reference type's (formulations/spares.md, "Bus types")."""
    if all(t is None for t in plan_block_types(ctx.plan, _block_ids(ctx))):
        return ctx.inst.params
    from wrbus_opt.bus_types import load_bus_types
    from wrbus_opt.simulate.spare_replay import reference_params

    return reference_params(ctx.inst.params, load_bus_types(getattr(ctx.inst, "path", None)))


def spare_records_of(ctx: PlanContext) -> list[dict[str, Any]]:
    """The plan's ``spare_buses`` as plan.json records."""
    return [{"location": s.location, "count": s.count} for s in ctx.plan.spare_buses]


def _plan_fields(ctx: PlanContext) -> dict[str, Any]:
    p = ctx.plan
    return {"plan": str(p.path), "plan_name": p.name, "instance_hash": ctx.instance_hash,
            "plan_out_of_sample_failure": p.out_of_sample_failure,
            "plan_out_of_sample_ci_high": p.out_of_sample_ci_high,
            "plan_meets_target": p.meets_target}  # fmt: skip


def replay_out_of_sample(
    folder: str | Path, plan_json: str | Path, out: str | Path, model: Any = None,
    map_fn: Any = None, cache: str | Path | None = None,
) -> dict[str, Any]:  # fmt: skip
    """Replay the plan on its own out-of-sample scenarios; write and return ``fleet``.

    ``fleet["failure_probability"]`` is the fleet failure on those scenarios; for a
    fleet-mean plan it equals ``out_of_sample_failure`` exactly (``reproduces_plan``).
    """
    from wrbus_opt.simulate.oos import plan_failures

    ctx = load_plan_context(folder, plan_json)
    rec = _scenarios(ctx, "--replay-oos")
    mdl = plan_model(ctx, rec, model, cache)
    spec = rec.to_spec()
    bp = ctx.block_plan
    energy = EnergyContext(ctx.tt, _weather(ctx.inst, rec.days, rec.temp_shift_c),
                           ctx.inst.params, mdl)  # fmt: skip
    failed: np.ndarray | None = None
    groups = plan_type_groups(ctx.plan, ctx.inst, _block_ids(ctx))
    for params, mine in groups:  # per bus type
        charge = block_plan_charge(ctx.tt, params, bp).charge_kwh
        f = plan_failures(energy.with_params(params), spec, bp.heater, bp.buffer, charge, map_fn)
        failed = f if failed is None else failed
        failed[mine] = f[mine]
    assert failed is not None
    if ctx.plan.spare_buses:  # the plan's spares, dispatched as the out-of-sample check does
        from wrbus_opt.simulate.spare_replay import grouped_spare_failed

        charges = [block_plan_charge(ctx.tt, p, bp).charge_kwh for p, _ in groups]
        failed = grouped_spare_failed(energy, groups, plan_spare_params(ctx), spec, bp.heater,
                                      bp.buffer, charges, failed, plan_spare_counts(ctx),
                                      map_fn)  # fmt: skip
    r, verdict = _verdict(ctx, failed)
    _, lo, hi = fleet_failure_ci(failed)
    p = ctx.plan
    fleet = {
        "mode": "replay-oos", **_plan_fields(ctx), "scenarios": rec.to_dict(),
        "n_blocks": int(failed.shape[0]), "n_scenarios": int(failed.shape[1]),
        "failure_probability": fleet_failure(failed), "failure_ci_low": lo,
        "failure_ci_high": hi, **verdict,
        "reproduces_plan": bool(p.out_of_sample_failure is not None
                                and r.failure == p.out_of_sample_failure
                                and r.ci_high == p.out_of_sample_ci_high
                                and r.meets(p.alpha) == p.meets_target),
    }  # fmt: skip
    _write(Path(out), _block_rows(ctx, failed), _day_rows(rec.days, rec.draws_per_day, failed),
           fleet)  # fmt: skip
    return fleet


def simulate_forecast_error(
    folder: str | Path, plan_json: str | Path, out: str | Path, draws: int | None = None,
    seed: int | None = None, model: Any = None, cache: str | Path | None = None,
) -> dict[str, Any]:  # fmt: skip
    """The plan at leg level on the optimiser's scenario distribution (the plan's
    out-of-sample days, forecast error on, fresh seed); write and return ``fleet``.

    ``agrees_with_plan``: the difference from the plan's ``out_of_sample_failure`` lies within
    the two-sided 95 % interval of a difference of two independent estimates (both
    scenario-clustered CLT standard errors; the plan's from its one-sided bound).
    """
    from wrbus_opt.simulate.results import evaluate_plan

    ctx = load_plan_context(folder, plan_json)
    rec = _scenarios(ctx, "--forecast-error")
    mdl = plan_model(ctx, rec, model, cache)
    n_draws = int(rec.draws_per_day if draws is None else draws)
    fresh = int(rec.seed + FRESH_SEED_OFFSET if seed is None else seed)
    spec = dataclasses.replace(rec.to_spec(), draws_per_day=n_draws, seed=fresh, realised=False)
    energy = EnergyContext(ctx.tt, _weather(ctx.inst, rec.days, rec.temp_shift_c),
                           ctx.inst.params, mdl)  # fmt: skip
    res = evaluate_plan(energy, ctx.block_plan, spec, **_typed(ctx))
    failed = res.failed
    if failed is None:
        raise RuntimeError("evaluate_plan returned no per-scenario failures")
    base = res.fleet
    if ctx.plan.spare_buses:  # the plan's spares dispatched on these draws (spares.md)
        from wrbus_opt.simulate.spare_legs import fleet_with_spares, leg_level_spare_failed

        rescued = leg_level_spare_failed(energy, spec, ctx.block_plan, failed,
                                         plan_spare_counts(ctx), _typed(ctx)["block_params"],
                                         plan_spare_params(ctx))  # fmt: skip
        base = fleet_with_spares(base, failed, rescued, spare_records_of(ctx))
        failed = rescued
    _, verdict = _verdict(ctx, failed)
    fleet = {**base, "mode": "forecast-error", **_plan_fields(ctx),
             "scenarios": dataclasses.replace(rec, draws_per_day=n_draws, seed=fresh,
                                              draws="leg-level").to_dict(), **verdict}  # fmt: skip
    fleet.update(_agreement(ctx.plan, failed))
    _write(Path(out), res.blocks, res.days.assign(day=res.days["day"].astype(str)), fleet)
    return fleet


def _agreement(plan: PlanRecord, failed: np.ndarray) -> dict[str, Any]:
    """Two-sample check of this run's fleet failure against the plan's out-of-sample one."""
    if plan.out_of_sample_failure is None or plan.out_of_sample_ci_high is None:
        return {"agrees_with_plan": None}
    z1 = float(norm.ppf(DEFAULT_LEVEL))
    se_plan = (plan.out_of_sample_ci_high - plan.out_of_sample_failure) / z1
    se_here = fleet_failure_se(failed)
    diff = fleet_failure(failed) - plan.out_of_sample_failure
    half = float(norm.ppf(0.975)) * math.hypot(se_plan, se_here)
    return {"difference_from_plan": diff, "difference_ci_half_width": half,
            "agrees_with_plan": bool(abs(diff) <= half)}  # fmt: skip


def simulate_plan_realised(
    folder: str | Path, plan_json: str | Path, spec: Any, model: Any
) -> tuple[PlanContext, Any]:
    """The plan under a realised plant ``spec`` (leg-level draws): ``(context, PolicyResult)``."""
    from wrbus_opt.simulate.results import evaluate_plan

    ctx = load_plan_context(folder, plan_json)
    energy = EnergyContext(ctx.tt, _weather(ctx.inst, tuple(spec.days)), ctx.inst.params, model)
    res = evaluate_plan(energy, ctx.block_plan, spec, **_typed(ctx))
    return ctx, res
