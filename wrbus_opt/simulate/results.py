"""Policy evaluation: draw scenarios, run the kernel, summarise per block, per day and fleet.

Summaries (paper eqs. fail_prob, deficit, cost):

- failure probability ``p_b`` = share of a block's scenarios that fail, with a Clopper-Pearson
  95 % interval (``scipy.stats.beta``); the fleet value is the mean of ``p_b`` over blocks and
  days (the seed's reported quantity). The fleet interval is clustered by scenario
  (:func:`fleet_failure_ci`): blocks of one scenario share its weather draw, so the scenario,
  not the block-scenario, is the independent unit;
- deficit km: per day, the sum over blocks of the mean over draws (fleet total per day);
- energy by component (means at the drawn offset and member), fuel, CO2;
- daily cost ``C = N_ffh c_ffh,day + c_fuel L_fuel + c_opp N_opp + c_buf H_add`` (+ siting
  capital for a sited plan), term by term as the optimiser prices an option
  (:mod:`wrbus_opt.cost`).
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from datetime import date
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from wrbus_opt.cost import cost_rates, cost_terms_usd_per_day, siting_cost_usd_per_day
from wrbus_opt.energy.context import EnergyContext
from wrbus_opt.energy.physics.legs import (
    Timetable,
    day_weather,
    leg_energy,
    timetable_from_instance,
)
from wrbus_opt.scenarios.leg_draws import COMPONENTS, ScenarioDraws, draw_scenarios
from wrbus_opt.scenarios.spec import ScenarioSpec
from wrbus_opt.simulate.bounds import clopper_pearson, fleet_failure, fleet_failure_ci
from wrbus_opt.simulate.kernel import SimResult, simulate
from wrbus_opt.simulate.policies import BlockPlan, Policy, block_plan_charge, policy_arrays

if TYPE_CHECKING:
    from wrbus_opt.energy.physics.model import EnergyModel
    from wrbus_opt.parameters import Parameters


def buffer_base_hours(tt: Timetable) -> np.ndarray:
    """Running hours per block that a buffer lengthens [h], shape (B,).

    A buffer ``b`` lengthens the layover after trip ``k`` by ``(b - 1) trip_running_s[k]``, so a
    block's added hours are ``(b - 1) H_b`` with ``H_b`` the running time of its trips that are
    followed by a layover: the ``H`` of the seed's cost equation, per block.
    """
    lay = np.asarray(tt.lay_after_trip, dtype=bool)
    running = np.where(lay, np.asarray(tt.trip_running_s, dtype=float), 0.0) / 3600.0
    return np.bincount(np.asarray(tt.trip_block), weights=running, minlength=len(tt.block_ids))


def added_hours(tt: Timetable, buffer: np.ndarray) -> float:
    """Added vehicle hours of a buffer: ``sum_b (b_b - 1) H_b`` [h] (:func:`buffer_base_hours`)."""
    return float(np.sum((np.asarray(buffer, dtype=float) - 1.0) * buffer_base_hours(tt)))


def daily_cost_usd(
    tt: Timetable, plan: BlockPlan, fuel_l_per_day: float, params: Parameters
) -> dict:
    """Paper eq. cost of a per-block plan, split by term [USD/day]: the sums over blocks of
    :func:`wrbus_opt.cost.cost_terms_usd_per_day` (the optimiser's ``c_o``, term by term),
    with the fleet's fuel, plus ``cost_siting_usd`` (site and charger capital) when the plan
    sites chargers (``plan.terminal_chargers``)."""
    rates = cost_rates(params)
    t = cost_terms_usd_per_day(rates, plan.heater, plan.opportunity_charging, plan.buffer,
                               0.0, buffer_base_hours(tt))  # fmt: skip
    terms = {name: float(np.sum(v)) for name, v in t.items()}
    terms["cost_fuel_usd"] = float(rates.fuel_usd_per_l * fuel_l_per_day)
    if plan.terminal_chargers is not None:
        chargers = np.asarray(plan.terminal_chargers, dtype=int)
        terms["cost_siting_usd"] = siting_cost_usd_per_day(
            rates, int(np.count_nonzero(chargers)), int(chargers.sum())
        )
    terms["cost_usd_per_day"] = sum(terms.values())
    return terms


def heater_ranking_demand(ctx: EnergyContext) -> np.ndarray:
    """No-heater mean block energy over the days of ``ctx`` [kWh] (ensemble mean, no offset),
    used to place heaters on the highest-demand blocks."""
    tt, weather_by_day, params, model = ctx.tt, ctx.weather_by_day, ctx.params, ctx.model
    n_b = len(tt.block_ids)
    total = np.zeros(n_b)
    for w in weather_by_day.values():
        le = leg_energy(tt, w, params, model, np.zeros(n_b, bool), np.ones(n_b))
        total += np.bincount(tt.leg_block, le.total_kwh, n_b)
        total += np.bincount(tt.trip_block, le.lay_kwh, n_b)
    return total / max(len(weather_by_day), 1)


@dataclass(frozen=True, eq=False)
class PolicyResult:
    """Evaluation of one policy on a scenario set.

    Attributes
    ----------
    name : str
    blocks : pandas.DataFrame
        One row per block (see :func:`block_frame`).
    days : pandas.DataFrame
        One row per day: ``day, failure_probability, deficit_km, fuel_l, co2_kg,
        energy_kwh, charged_kwh``.
    fleet : dict
        Fleet summary (levers, failure probability and CI, deficit, fuel, CO2, cost terms).
    failed : numpy.ndarray (B, S) bool or None
        The kernel's failure matrix (for the measures of :mod:`wrbus_opt.simulate.bounds`).
    """

    name: str
    blocks: pd.DataFrame
    days: pd.DataFrame
    fleet: dict = field(default_factory=dict)
    failed: np.ndarray | None = None

    def to_frame(self) -> pd.DataFrame:
        """The per-block frame."""
        return self.blocks

    def to_json(self) -> str:
        """Fleet summary and per-day rows as JSON text."""
        days = self.days.assign(day=self.days["day"].astype(str))
        return json.dumps(
            {"fleet": self.fleet, "days": days.to_dict(orient="records")}, indent=2, default=float
        )


def block_frame(
    tt: Timetable,
    plan: BlockPlan,
    draws: ScenarioDraws | DrawSummary,
    sim: SimResult,
    params: Parameters,
) -> pd.DataFrame:
    """Per-block summary over all scenarios.

    Columns: ``block_id, heater, buffer, opportunity_charging, failure_probability,
    failure_ci_low, failure_ci_high, deficit_km_mean, first_fail_trip_min,
    first_fail_trip_mean, min_soc_mean, energy_kwh_mean, <component>_kwh_mean,
    charged_kwh_mean, fuel_l_mean, co2_kg_mean`` (means over scenarios; first failing trip
    over failing scenarios only, NaN when the block never fails).
    """
    n_s = sim.failed.shape[1]
    k = sim.failed.sum(axis=1)
    lo, hi = clopper_pearson(k, n_s)
    fft = np.where(sim.first_fail_trip >= 0, sim.first_fail_trip, np.nan)
    with np.errstate(invalid="ignore"):
        fft_mean = np.where(k > 0, np.nansum(fft, axis=1) / np.maximum(k, 1), np.nan)
    fft_min = np.where(k > 0, np.where(np.isnan(fft), np.inf, fft).min(axis=1), np.nan)
    fuel = sim.fuel_l.mean(axis=1)
    frame = {
        "block_id": np.asarray(tt.block_ids).astype(str),
        "heater": plan.heater,
        "buffer": plan.buffer,
        "opportunity_charging": plan.opportunity_charging,
        "failure_probability": k / n_s,
        "failure_ci_low": lo,
        "failure_ci_high": hi,
        "deficit_km_mean": sim.deficit_km.mean(axis=1),
        "first_fail_trip_min": fft_min,
        "first_fail_trip_mean": fft_mean,
        "min_soc_mean": sim.min_soc.mean(axis=1),
        "energy_kwh_mean": sim.energy_kwh.mean(axis=1),
    }
    for c in COMPONENTS:
        if c in draws.component_kwh:
            frame[f"{c}_kwh_mean"] = draws.component_kwh[c].mean(axis=1)
    frame["charged_kwh_mean"] = sim.charged_kwh.mean(axis=1)
    frame["fuel_l_mean"] = fuel
    frame["co2_kg_mean"] = fuel * params.fuel_co2_kg_per_l
    return pd.DataFrame(frame)


def day_frame(
    days: tuple[date, ...], draws: ScenarioDraws | DrawSummary, sim: SimResult, params: Parameters
) -> pd.DataFrame:
    """Per-day fleet rows (means over the day's draws; deficit and fuel summed over blocks)."""
    rows = []
    for i, day in enumerate(days):
        cols = draws.day_index == i
        fuel = float(sim.fuel_l[:, cols].sum(axis=0).mean())
        rows.append({
            "day": day,
            "failure_probability": float(sim.failed[:, cols].mean()),
            "deficit_km": float(sim.deficit_km[:, cols].sum(axis=0).mean()),
            "fuel_l": fuel,
            "co2_kg": fuel * params.fuel_co2_kg_per_l,
            "energy_kwh": float(sim.energy_kwh[:, cols].sum(axis=0).mean()),
            "charged_kwh": float(sim.charged_kwh[:, cols].sum(axis=0).mean()),
        })  # fmt: skip
    return pd.DataFrame(rows)


@dataclasses.dataclass(frozen=True, eq=False)
class DrawSummary:
    """What the summaries read of the draws: block component means and the day of each column."""

    component_kwh: dict
    day_index: np.ndarray


def evaluate_plan(
    ctx: EnergyContext,
    plan: BlockPlan,
    spec: ScenarioSpec,
    block_params: list[tuple[Parameters, np.ndarray | None]] | None = None,
    bus_type_usd_per_day: float = 0.0,
) -> PolicyResult:
    """Draw ``spec``'s scenarios under ``plan``, run the kernel and summarise.

    Streamed one day at a time (scenario streams are keyed by ``(seed, day, draw)``, so the
    result equals drawing every day at once), keeping only the ``(B, S)`` kernel outputs: memory
    is that of one day's ``(legs x draws)`` draws, not of the whole scenario set.
    ``block_params``: ``(parameters, blocks (B,) bool)`` per bus type of the plan
    (:func:`wrbus_opt.simulate.plan_types.plan_type_groups`): the fleet is run once per group
    under its parameters and each block's rows are its own group's (blocks are independent;
    the streams do not depend on the parameters); ``ctx.params`` prices the plan, plus
    ``bus_type_usd_per_day`` (``cost_bus_type_usd``, the plan's pack premiums).
    """
    tt, params = ctx.tt, ctx.params
    sim: SimResult | None = None
    draws: DrawSummary | None = None
    for p_t, mine in block_params or [(params, None)]:
        s_t, d_t = _simulate_days(ctx.with_params(p_t), plan, spec)
        if sim is None or draws is None:
            sim, draws = s_t, d_t
            continue
        for f in dataclasses.fields(SimResult):
            getattr(sim, f.name)[mine] = getattr(s_t, f.name)[mine]
        for c, a in draws.component_kwh.items():
            a[mine] = d_t.component_kwh[c][mine]
    assert sim is not None and draws is not None
    blocks = block_frame(tt, plan, draws, sim, params)
    days = day_frame(spec.days, draws, sim, params)
    _, lo, hi = fleet_failure_ci(sim.failed)
    fuel_day = float(days["fuel_l"].mean())
    fleet = {
        "policy": plan.name,
        "n_blocks": len(tt.block_ids),
        "n_days": len(spec.days),
        "draws_per_day": spec.draws_per_day,
        "seed": spec.seed,
        "realised": spec.realised,
        "ffh_fraction": float(np.mean(plan.heater)),
        "mean_buffer": float(np.mean(plan.buffer)),
        "oc_fraction": float(np.mean(plan.opportunity_charging)),
        "failure_probability": fleet_failure(sim.failed),
        "failure_ci_low": float(lo),  # scenario-clustered (fleet_failure_ci)
        "failure_ci_high": float(hi),
        "failure_probability_sd_days": float(days["failure_probability"].std(ddof=1))
        if len(days) > 1 else 0.0,
        "deficit_km_per_day": float(days["deficit_km"].mean()),
        "fuel_l_per_day": fuel_day,
        "co2_kg_per_day": fuel_day * params.fuel_co2_kg_per_l,
        "added_hours": added_hours(tt, plan.buffer),
        **daily_cost_usd(tt, plan, fuel_day, params),
    }  # fmt: skip
    if bus_type_usd_per_day:
        fleet["cost_bus_type_usd"] = float(bus_type_usd_per_day)
        fleet["cost_usd_per_day"] += float(bus_type_usd_per_day)
    return PolicyResult(name=plan.name, blocks=blocks, days=days, fleet=fleet, failed=sim.failed)


def _simulate_days(ctx: EnergyContext, plan: BlockPlan, spec: ScenarioSpec
                   ) -> tuple[SimResult, DrawSummary]:  # fmt: skip
    """The kernel's outputs and the draws' summary of ``plan`` on ``spec``, day by day."""
    tt, params = ctx.tt, ctx.params
    charge = block_plan_charge(tt, params, plan)
    sims, comps, day_idx = [], [], []
    for i, day in enumerate(spec.days):
        one = dataclasses.replace(spec, days=(day,))
        d = draw_scenarios(ctx.for_days((day,)), one, plan.heater, plan.buffer)
        sims.append(simulate(tt, d, charge, params))
        comps.append(d.component_kwh)
        day_idx.append(np.full(spec.draws_per_day, i))
    sim = SimResult(**{
        f.name: np.concatenate([getattr(r, f.name) for r in sims], axis=1)
        for f in dataclasses.fields(SimResult)
    })  # fmt: skip
    draws = DrawSummary(
        component_kwh={c: np.concatenate([x[c] for x in comps], axis=1) for c in comps[0]},
        day_index=np.concatenate(day_idx),
    )
    return sim, draws


def simulate_policy(
    inst: Any,
    policy: Policy | BlockPlan,
    days: list[date] | tuple[date, ...],
    draws: int,
    seed: int,
    model: EnergyModel,
    realised: bool = True,
    tt: Timetable | None = None,
) -> PolicyResult:
    """Evaluate ``policy`` on ``inst`` over ``days`` x ``draws`` scenarios.

    ``realised=True`` scores under the observed weather (no forecast offset; the seed's
    "same realised plant"); a :class:`Policy` places heaters by
    :func:`heater_ranking_demand`.
    """
    tt = timetable_from_instance(inst) if tt is None else tt
    weather_by_day = {d: day_weather(inst.model_weather, d) for d in days}
    p = inst.params
    spec = ScenarioSpec.from_params(p, days, int(draws), int(seed), realised)
    ctx = EnergyContext(tt, weather_by_day, p, model)
    if isinstance(policy, Policy):
        plan = policy_arrays(policy, heater_ranking_demand(ctx))
    else:
        plan = policy
    return evaluate_plan(ctx, plan, spec)
