"""Policy evaluation: draw scenarios, run the kernel, summarise per block, per day and fleet.

Summaries (paper eqs. fail_prob, deficit, cost):

- failure probability ``p_b`` = share of a block's scenarios that fail, with a Clopper-Pearson
  95 % interval (``scipy.stats.beta``); the fleet value is the mean of ``p_b`` over blocks and
  days (the seed's reported quantity). The fleet interval is clustered by scenario
  (:func:`fleet_failure_ci`): blocks of one scenario share its weather draw, so the scenario,
  not the block-scenario, is the independent unit;
- deficit km: per day, the sum over blocks of the mean over draws (fleet total per day);
- energy by component (means at the drawn offset and member), fuel, CO2;
- daily cost ``C = N_ffh c_ffh,day + c_fuel L_fuel + c_opp N_opp + c_buf H_add`` with the heater
  capital dailyised by the annuity (:func:`wrbus_opt.parameters.daily_capital_usd`),
  ``N_opp`` the blocks with opportunity charging and ``H_add = sum over layovers of
  (b - 1) * trip_running_s / 3600`` the added vehicle hours.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from datetime import date
from typing import Any

import numpy as np
import pandas as pd
from scipy.stats import beta, norm

from wrbus_opt.energy.legs import Timetable, day_weather, leg_energy, timetable_from_instance
from wrbus_opt.errors import InputError
from wrbus_opt.parameters import daily_capital_usd
from wrbus_opt.scenarios import COMPONENTS, ScenarioDraws, ScenarioSpec, draw_scenarios
from wrbus_opt.simulate.kernel import SimResult, charge_plan, simulate
from wrbus_opt.simulate.policies import BlockPlan, Policy, policy_arrays


def clopper_pearson(k: np.ndarray, n: np.ndarray | int, level: float = 0.95) -> tuple:
    """Exact binomial interval for ``k`` successes out of ``n`` (arrays broadcast)."""
    k = np.asarray(k, dtype=float)
    n = np.asarray(n, dtype=float)
    a = (1.0 - level) / 2.0
    lo = np.where(k > 0, beta.ppf(a, np.maximum(k, 1e-300), n - k + 1), 0.0)
    hi = np.where(k < n, beta.ppf(1 - a, k + 1, np.maximum(n - k, 1e-300)), 1.0)
    return lo, hi


def buffer_base_hours(tt: Timetable) -> np.ndarray:
    """Running hours per block that a buffer lengthens [h], shape (B,).

    A buffer ``b`` lengthens the layover after trip ``k`` by ``(b - 1) trip_running_s[k]``, so a
    block's added hours are ``(b - 1) H_b`` with ``H_b`` the running time of its trips that are
    followed by a layover: the ``H`` of the seed's cost equation, per block.
    """
    lay = np.asarray(tt.lay_after_trip, dtype=bool)
    running = np.where(lay, np.asarray(tt.trip_running_s, dtype=float), 0.0) / 3600.0
    return np.bincount(np.asarray(tt.trip_block), weights=running, minlength=len(tt.block_ids))


def _check_failed(failed: np.ndarray) -> np.ndarray:
    f = np.asarray(failed)
    if f.ndim != 2 or f.shape[1] < 1:
        raise InputError("failed", None, f"expected a (B, S) array with S >= 1, got {f.shape}")
    return f.astype(bool)


def _check_level(level: float) -> float:
    if not (0.0 < float(level) < 1.0):
        raise InputError("level", None, f"expected 0 < level < 1, got {level!r}")
    return float(level)


def _fleet_fractions(failed: np.ndarray) -> tuple[float, float, int]:
    """Mean and sample sd (ddof=1; 0 when S = 1) of ``f_s = mean_b I_bs`` over scenarios."""
    f_s = failed.mean(axis=0)
    n = len(f_s)
    sd = float(f_s.std(ddof=1)) if n > 1 else 0.0
    return float(f_s.mean()), sd, n


def fleet_failure_ci(failed: np.ndarray, level: float = 0.95) -> tuple[float, float, float]:
    """Scenario-clustered two-sided CI of the fleet failure probability.

    Parameters
    ----------
    failed : numpy.ndarray (B, S) bool
    level : float
        Two-sided confidence level.

    Returns
    -------
    (mean, low, high) : tuple of float [1]
        ``mean = mean_s f_s`` with ``f_s = mean_b I_bs`` the fleet fraction failing in scenario
        ``s``; ``mean -/+ z_{(1+level)/2} sd_s(f) / sqrt(S)`` (normal / CLT over scenarios,
        ``sd`` with ddof=1), clipped to ``[0, 1]``.

    Notes
    -----
    Paper eq. fail_prob. Blocks within one scenario are dependent (shared offset, member and
    day), scenarios are independent draws; the days are fixed strata, so treating the ``S``
    fractions as iid is conservative when days differ.
    """
    mean, sd, n = _fleet_fractions(_check_failed(failed))
    half = float(norm.ppf(0.5 + _check_level(level) / 2.0)) * sd / np.sqrt(n)
    return mean, max(0.0, mean - half), min(1.0, mean + half)


def fleet_mean_upper_bound(failed: np.ndarray, level: float = 0.95) -> float:
    """One-sided upper confidence bound of the fleet failure probability (scenario-clustered).

    ``min(1, mean_s f_s + z_level sd_s(f) / sqrt(S))`` with ``f_s = mean_b I_bs`` (see
    :func:`fleet_failure_ci`); the optimiser's out-of-sample check.
    """
    mean, sd, n = _fleet_fractions(_check_failed(failed))
    return min(1.0, mean + float(norm.ppf(_check_level(level))) * sd / np.sqrt(n))


def _cp_upper(k: np.ndarray, n: int, level: float) -> np.ndarray:
    """One-sided Clopper-Pearson upper bound: ``P(X <= k | p_up) = 1 - level``; 1 at k = n."""
    k = np.asarray(k, dtype=float)
    return np.where(k < n, beta.ppf(level, k + 1.0, np.maximum(n - k, 1e-300)), 1.0)


def block_upper_bound(failed: np.ndarray, level: float = 0.95) -> np.ndarray:
    """Per-block one-sided Clopper-Pearson upper bound ``(B,)`` of ``p_b`` over the S
    scenarios (k = failing scenarios of block b)."""
    f = _check_failed(failed)
    return _cp_upper(f.sum(axis=1), f.shape[1], _check_level(level))


def joint_upper_bound(failed: np.ndarray, k: int, level: float = 0.95) -> float:
    """One-sided Clopper-Pearson upper bound of ``P(#failed blocks > k)`` over scenarios.

    The event of scenario ``s`` is ``1[sum_b I_bs > k]``; scenarios are independent trials.
    """
    f = _check_failed(failed)
    if not (isinstance(k, int | np.integer) and k >= 0):
        raise InputError("k", None, f"expected an integer >= 0, got {k!r}")
    x = int(np.sum(f.sum(axis=0) > k))
    return float(_cp_upper(x, f.shape[1], _check_level(level)))


def added_hours(tt: Timetable, buffer: np.ndarray) -> float:
    """Added vehicle hours of a buffer: ``sum_b (b_b - 1) H_b`` [h] (:func:`buffer_base_hours`)."""
    return float(np.sum((np.asarray(buffer, dtype=float) - 1.0) * buffer_base_hours(tt)))


def daily_cost_usd(tt: Timetable, plan: BlockPlan, fuel_l_per_day: float, params: Any) -> dict:
    """Paper eq. cost, split by term [USD/day]."""
    heater_day = daily_capital_usd(
        params.heater_capital_usd, params.discount_rate, params.heater_lifetime_years,
        params.service_days_per_year,
    )  # fmt: skip
    terms = {
        "cost_heater_usd": heater_day * int(np.sum(plan.heater)),
        "cost_fuel_usd": params.fuel_price_usd_per_l * fuel_l_per_day,
        "cost_opp_usd": params.opp_charging_usd_per_block_day
        * int(np.sum(plan.opportunity_charging)),
        "cost_buffer_usd": params.buffer_usd_per_hour * added_hours(tt, plan.buffer),
    }
    terms["cost_usd_per_day"] = sum(terms.values())
    return terms


def heater_ranking_demand(
    tt: Timetable, weather_by_day: dict, params: Any, model: Any
) -> np.ndarray:
    """No-heater mean block energy over the days [kWh] (ensemble mean, no offset), used to
    place heaters on the highest-demand blocks."""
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
    """

    name: str
    blocks: pd.DataFrame
    days: pd.DataFrame
    fleet: dict = field(default_factory=dict)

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
    tt: Timetable, plan: BlockPlan, draws: ScenarioDraws, sim: SimResult, params: Any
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
    days: tuple[date, ...], draws: ScenarioDraws, sim: SimResult, params: Any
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
class _DrawSummary:
    """What the summaries read of the draws: block component means and the day of each column."""

    component_kwh: dict
    day_index: np.ndarray


def evaluate_plan(
    tt: Timetable,
    weather_by_day: dict,
    params: Any,
    model: Any,
    plan: BlockPlan,
    spec: ScenarioSpec,
) -> PolicyResult:
    """Draw ``spec``'s scenarios under ``plan``, run the kernel and summarise.

    Streamed one day at a time (scenario streams are keyed by ``(seed, day, draw)``, so the
    result equals drawing every day at once), keeping only the ``(B, S)`` kernel outputs: memory
    is that of one day's ``(legs x draws)`` draws, not of the whole scenario set.
    """
    charge = charge_plan(tt, params, plan.opportunity_charging, plan.buffer, plan.terminal_open)
    sims, comps, day_idx = [], [], []
    for i, day in enumerate(spec.days):
        one = dataclasses.replace(spec, days=(day,))
        d = draw_scenarios(tt, {day: weather_by_day[day]}, params, model, one, plan.heater,
                           plan.buffer)  # fmt: skip
        sims.append(simulate(tt, d, charge, params))
        comps.append(d.component_kwh)
        day_idx.append(np.full(spec.draws_per_day, i))
    sim = SimResult(**{
        f.name: np.concatenate([getattr(r, f.name) for r in sims], axis=1)
        for f in dataclasses.fields(SimResult)
    })  # fmt: skip
    draws = _DrawSummary(
        component_kwh={c: np.concatenate([x[c] for x in comps], axis=1) for c in comps[0]},
        day_index=np.concatenate(day_idx),
    )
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
        "failure_probability": float(sim.failed.mean()),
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
    return PolicyResult(name=plan.name, blocks=blocks, days=days, fleet=fleet)


def simulate_policy(
    inst: Any,
    policy: Policy | BlockPlan,
    days: list[date] | tuple[date, ...],
    draws: int,
    seed: int,
    model: Any,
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
    spec = ScenarioSpec(
        tuple(days), int(draws), int(seed), p.forecast_error_sd_c, p.leg_noise_scale, realised
    )
    if isinstance(policy, Policy):
        plan = policy_arrays(policy, heater_ranking_demand(tt, weather_by_day, p, model))
    else:
        plan = policy
    return evaluate_plan(tt, weather_by_day, p, model, plan, spec)
