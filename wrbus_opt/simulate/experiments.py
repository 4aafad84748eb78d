"""The seed paper's operational experiments, re-run on an instance (common random numbers).

:func:`run_benchmark` writes into ``out``:

``policies.csv``
    (a) decision benchmark: the four policy families over the coldest cold-wave days with
    complete weather, scored under one realised plant (observed weather, the same standard
    normals for every policy). ``failure_probability_mean`` is the mean over days of the
    day's fleet failure probability (mean of ``p_b`` over blocks) and ``failure_probability_sd``
    its SD over the days (ddof=1); ``deficit_km_total`` is the sum over the days of the fleet
    deficit per day (mean over draws) and ``deficit_km_sd`` the SD over days of the per-day
    deficit; ``cost_usd_per_day``, ``fuel_l`` and ``co2_kg`` are per cold-wave day.
``ablation.csv``
    (b) the 2^3 lever combinations on the coldest day.
``envelope.csv``
    (c) failure probability and deficit against the daily minimum temperature, without and
    with heaters on every block, over days spanning the range of daily minima.
``*.png``, ``summary.md``
    (d) figures and (e) the seed's claims checked against the measured numbers.

:func:`run_simulate` backs ``wrbus simulate``.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import sys
from datetime import date
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from tqdm import tqdm

from wrbus_opt.energy.context import EnergyContext
from wrbus_opt.energy.physics.legs import DayWeather, day_weather, timetable_from_instance
from wrbus_opt.energy.physics.model import PhysicsModel
from wrbus_opt.io import write_csv_atomic, write_text_atomic
from wrbus_opt.scenarios.spec import ScenarioSpec
from wrbus_opt.scenarios.winters import complete_cold_days, weather_or_none
from wrbus_opt.simulate.policies import SEED_POLICIES, Policy, policy_arrays
from wrbus_opt.simulate.results import PolicyResult, evaluate_plan, heater_ranking_demand

POLICY_COLUMNS = (
    "policy", "ffh_fraction", "buffer", "opportunity_charging", "failure_probability_mean",
    "failure_probability_sd", "deficit_km_total", "deficit_km_sd", "cost_usd_per_day",
    "fuel_l", "co2_kg",
)  # fmt: skip


def envelope_days(inst: Any, dm: pd.Series, n: int) -> dict[date, DayWeather]:
    """About ``n`` days with complete weather spread evenly over the range of daily minima."""
    ordered = dm.sort_values(kind="stable")
    idx = np.unique(np.linspace(0, len(ordered) - 1, n).round().astype(int))
    chosen: dict[date, DayWeather] = {}
    for i in idx:
        for j in range(i, min(i + 15, len(ordered))):  # next-warmer day if incomplete
            d = ordered.index[j]
            if d not in chosen and (w := weather_or_none(inst.model_weather, d)) is not None:
                chosen[d] = w
                break
    return chosen


def _policy_row(pol: Policy, res: PolicyResult) -> dict:
    d = res.days
    sd = lambda x: float(x.std(ddof=1)) if len(x) > 1 else 0.0  # noqa: E731
    return {
        "policy": pol.name,
        "ffh_fraction": pol.ffh_fraction,
        "buffer": pol.buffer,
        "opportunity_charging": pol.opportunity_charging,
        "failure_probability_mean": float(d["failure_probability"].mean()),
        "failure_probability_sd": sd(d["failure_probability"]),
        "deficit_km_total": float(d["deficit_km"].sum()),
        "deficit_km_sd": sd(d["deficit_km"]),
        "cost_usd_per_day": res.fleet["cost_usd_per_day"],
        "fuel_l": res.fleet["fuel_l_per_day"],
        "co2_kg": res.fleet["co2_kg_per_day"],
    }


def run_benchmark(
    inst: Any,
    model: Any,
    out: Path,
    draws: int | None = None,
    seed: int | None = None,
    n_days: int | None = None,
    n_envelope_days: int = 24,
) -> dict[str, pd.DataFrame]:
    """Run experiments (a)-(e) on ``inst`` and write their tables into ``out`` (atomic files;
    the figures are drawn from the returned tables by
    :func:`wrbus_opt.report.sim_figures.write_figures`).

    Parameters
    ----------
    inst : Instance
    model : EnergyModel
    out : Path
    draws : int, optional
        Draws per day (default ``params.draws_per_day``).
    seed : int, optional
        Base seed (default ``params.seed``).
    n_days : int, optional
        Cold-wave days of the benchmark (default ``params.n_cold_days``).
    n_envelope_days : int
        Days of the envelope sweep.

    Returns
    -------
    dict of str to pandas.DataFrame
        ``policies``, ``ablation``, ``envelope``.
    """
    out = Path(out)
    p = inst.params
    draws = int(p.draws_per_day if draws is None else draws)
    seed = int(p.seed if seed is None else seed)
    n_days = int(p.n_cold_days if n_days is None else n_days)
    tt = timetable_from_instance(inst)
    days, weather, dm = complete_cold_days(inst, n_days)
    energy = EnergyContext(tt, weather, p, model)
    demand = heater_ranking_demand(energy)
    spec = ScenarioSpec.from_params(p, days, draws, seed, realised=True)
    bar = tqdm(total=len(SEED_POLICIES) + 8 + 1, file=sys.stderr, desc="benchmark")
    rows, results = [], {}
    for pol in SEED_POLICIES:
        res = evaluate_plan(energy, policy_arrays(pol, demand), spec)
        rows.append(_policy_row(pol, res))
        results[pol.name] = res
        bar.update()
    policies = pd.DataFrame(rows, columns=list(POLICY_COLUMNS))

    coldest = days[0]
    abl_spec = ScenarioSpec.from_params(p, [coldest], draws, seed, realised=True)
    abl_rows = []
    for ffh, buf, oc in itertools.product((0.0, 1.0), (1.0, 1.1), (False, True)):
        pol = Policy(f"ffh={ffh:g} buffer={buf:g} oc={oc}", ffh, buf, oc)
        res = evaluate_plan(energy.for_days((coldest,)), policy_arrays(pol, demand), abl_spec)
        f = res.fleet
        abl_rows.append({
            "day": coldest.isoformat(), "daily_min_c": float(dm[coldest]),
            "ffh_fraction": ffh, "buffer": buf, "opportunity_charging": oc,
            "failure_probability": f["failure_probability"], "failure_ci_low": f["failure_ci_low"],
            "failure_ci_high": f["failure_ci_high"], "deficit_km": f["deficit_km_per_day"],
            "cost_usd_per_day": f["cost_usd_per_day"], "fuel_l": f["fuel_l_per_day"],
        })  # fmt: skip
        bar.update()
    ablation = pd.DataFrame(abl_rows)

    env_weather = envelope_days(inst, dm, n_envelope_days)
    env_days = sorted(env_weather, key=lambda d: (float(dm[d]), d))
    env_spec = ScenarioSpec.from_params(p, env_days, draws, seed, realised=True)
    env_rows = []
    for ffh in (0.0, 1.0):
        pol = Policy("heater" if ffh else "no heater", ffh, 1.0, False)
        res = evaluate_plan(energy.with_weather(env_weather), policy_arrays(pol, demand),
                            env_spec)  # fmt: skip
        for _, r in res.days.iterrows():
            env_rows.append({
                "day": r["day"].isoformat(), "daily_min_c": float(dm[r["day"]]),
                "heater": bool(ffh), "failure_probability": r["failure_probability"],
                "deficit_km": r["deficit_km"],
            })  # fmt: skip
    envelope = pd.DataFrame(env_rows)
    bar.update()
    bar.close()

    out.mkdir(parents=True, exist_ok=True)
    write_csv_atomic(policies, out / "policies.csv")
    write_csv_atomic(ablation, out / "ablation.csv")
    write_csv_atomic(envelope, out / "envelope.csv")
    meta = {"instance": inst.name, "model": getattr(model, "name", type(model).__name__),
            "days": [d.isoformat() for d in days], "draws_per_day": draws, "seed": seed,
            "n_blocks": len(tt.block_ids), "realised": True}  # fmt: skip
    write_text_atomic(out / "benchmark.json", json.dumps(meta, indent=2))
    write_text_atomic(out / "summary.md", summary_markdown(policies, ablation, meta, dm, envelope))
    return {"policies": policies, "ablation": ablation, "envelope": envelope}


def _abl(ablation: pd.DataFrame, ffh: float, buf: float, oc: bool) -> float:
    sel = ablation[(ablation.ffh_fraction == ffh) & (ablation.buffer == buf)
                   & (ablation.opportunity_charging == oc)]  # fmt: skip
    return float(sel["failure_probability"].iloc[0])


def _verdict(ok: bool | None) -> str:
    return {True: "HELD", False: "NOT HELD", None: "NOT TESTABLE"}[ok]


def summary_markdown(
    policies: pd.DataFrame,
    ablation: pd.DataFrame,
    meta: dict,
    dm: pd.Series,
    envelope: pd.DataFrame | None = None,
) -> str:
    """The seed's five findings, each checked against the measured numbers.

    Decision rules (stated in the text): reduction claims need the baseline to fail at all
    (p > 0.01); "buffer alone ineffective" holds when the buffer changes failure probability
    by less than 0.02; "FFH helps but insufficient" when FFH lowers it and stays above the
    robust policy by more than 0.05; "OC dominant" when OC alone lowers the coldest-day failure
    probability more than FFH alone and buffer alone; "heater low-cost complement" when adding
    FFH to OC lowers failure probability and the FFH-only policy costs less per day than
    opportunity charging on every block.
    """
    fp = dict(zip(policies["policy"], policies["failure_probability_mean"], strict=True))
    cost = dict(zip(policies["policy"], policies["cost_usd_per_day"], strict=True))
    base, buf = fp["weather-blind seasonal no-deploy"], fp["fixed 10% buffer"]
    ffh, rob = fp["industry FFH-only"], fp["full robust"]
    testable = base > 0.01
    a0 = _abl(ablation, 0.0, 1.0, False)
    a_f, a_o, a_b = (
        _abl(ablation, 1.0, 1.0, False),
        _abl(ablation, 0.0, 1.0, True),
        _abl(ablation, 0.0, 1.1, False),
    )
    a_fo, a_all = _abl(ablation, 1.0, 1.0, True), _abl(ablation, 1.0, 1.1, True)
    oc_cost = float(
        ablation[
            (ablation.ffh_fraction == 0) & (ablation.buffer == 1) & ablation.opportunity_charging
        ]["cost_usd_per_day"].iloc[0]
    )
    red = (base - rob) / base if testable else float("nan")
    claims = [
        ("Robust policy cuts mean cold-wave failure probability (seed: 0.759 -> 0.112, -85 %)",
         (rob < 0.5 * base) if testable else None,
         f"no-deploy {base:.3f} -> robust {rob:.3f} ({red:.0%} reduction)"),
        ("A fixed 10 % buffer alone is ineffective (seed: 0.759 -> 0.759)",
         (abs(buf - base) < 0.02) if testable else None,
         f"no-deploy {base:.3f} vs buffer {buf:.3f} (change {buf - base:+.3f}); "
         f"cost {cost['fixed 10% buffer']:.0f} vs {cost['weather-blind seasonal no-deploy']:.0f} USD/day"),
        ("FFH helps but is insufficient (seed: 0.675)",
         (ffh < base and ffh > rob + 0.05) if testable else None,
         f"FFH-only {ffh:.3f} vs no-deploy {base:.3f} and robust {rob:.3f}"),
        ("Opportunity charging is the dominant lever on the coldest day (seed: -0.447 vs FFH "
         "-0.110, buffer -0.001)",
         (a0 - a_o > max(a0 - a_f, a0 - a_b)) if a0 > 0.01 else None,
         f"from {a0:.3f}: OC {a_o - a0:+.3f}, FFH {a_f - a0:+.3f}, buffer {a_b - a0:+.3f}; "
         f"FFH+OC {a_fo:.3f}, all {a_all:.3f}"),
        ("The heater is a low-cost complement (seed: FFH+OC 0.199 < OC 0.349)",
         (a_fo < a_o and cost["industry FFH-only"] < oc_cost) if a_o > 0.01 else None,
         f"OC {a_o:.3f} -> FFH+OC {a_fo:.3f}; FFH-only {cost['industry FFH-only']:.0f} USD/day "
         f"vs OC-only {oc_cost:.0f} USD/day"),
    ]  # fmt: skip
    lines = [
        f"# Seed findings re-run on instance `{meta['instance']}`",
        "",
        f"Model `{meta['model']}`, {meta['n_blocks']} blocks, {len(meta['days'])} coldest "
        f"cold-wave days with complete weather ({', '.join(meta['days'])}; daily minima "
        f"{', '.join(f'{dm[date.fromisoformat(d)]:.1f}' for d in meta['days'])} degC), "
        f"{meta['draws_per_day']} draws per day, seed {meta['seed']}, realised weather and "
        "common random numbers for every policy.",
        "",
        "| Claim | Verdict | Measured |",
        "|---|---|---|",
    ]
    lines += [f"| {c} | {_verdict(ok)} | {m} |" for c, ok, m in claims]
    lines += [
        "",
        "Decision rules: see `wrbus_opt.simulate.experiments.summary_markdown`. Failure "
        "probability = mean over blocks and days of the share of failing draws; SDs are over "
        "the days. Numbers depend on the energy model and the catalogue parameters.",
        "",
    ]
    if envelope is not None and not envelope.empty:
        lines += _envelope_lines(envelope)
    return "\n".join(lines)


def _envelope_lines(envelope: pd.DataFrame) -> list[str]:
    """How much of the no-heater failure risk the cold adds (warmest vs coldest envelope day)."""
    env = envelope[~envelope["heater"].astype(bool)].sort_values("daily_min_c")
    cold, warm = env.iloc[0], env.iloc[-1]
    added = cold["failure_probability"] - warm["failure_probability"]
    return [
        "Weather-attributable versus baseline risk (envelope, no heater): failure probability "
        f"{warm['failure_probability']:.3f} on the mildest day sampled ({warm['day']}, daily "
        f"minimum {warm['daily_min_c']:.1f} degC) against {cold['failure_probability']:.3f} on "
        f"the coldest ({cold['day']}, {cold['daily_min_c']:.1f} degC): the cold adds "
        f"{added:+.3f}; the rest is blocks too long for the usable battery band in any weather.",
        "",
    ]


def run_simulate(
    folder: str | Path,
    out: str | Path,
    day: date | None = None,
    draws: int | None = None,
    ffh: float = 0.0,
    buffer: float = 1.0,
    opportunity_charging: bool = False,
    plan: str | Path | None = None,
    model: Any = None,
    seed: int | None = None,
) -> PolicyResult:
    """Back ``wrbus simulate``: evaluate one policy (or a ``plan.json``) on one day.

    Writes ``blocks.csv`` (per block), ``days.csv`` and ``fleet.json`` into ``out``. The day
    defaults to the coldest cold-wave day with complete weather.
    """
    from wrbus_opt.instance import load_instance

    inst = load_instance(folder)
    p = inst.params
    model = PhysicsModel() if model is None else model
    tt = timetable_from_instance(inst)
    if day is None:
        days, weather, _ = complete_cold_days(inst, 1)
    else:
        days, weather = [day], {day: day_weather(inst.model_weather, day)}
    spec = ScenarioSpec.from_params(p, days, None if draws is None else int(draws),
                                    None if seed is None else int(seed), realised=True)
    extra: dict[str, Any] = {}
    typed: dict[str, Any] = {}
    if plan is not None:
        from wrbus_opt.simulate.plan_check import load_plan_context
        from wrbus_opt.simulate.plan_types import plan_bus_type_usd_per_day, plan_type_groups

        ctx = load_plan_context(folder, plan)
        bp, tt = ctx.block_plan, ctx.tt
        ids = [str(b) for b in tt.block_ids]  # bus types: each block under its type's parameters
        typed = {"block_params": plan_type_groups(ctx.plan, ctx.inst, ids),
                 "bus_type_usd_per_day": plan_bus_type_usd_per_day(ctx.plan, ctx.inst, ids)}  # fmt: skip
        extra = {"mode": "realised-plant", "plan": str(ctx.plan.path),
                 "instance_hash": ctx.instance_hash}  # fmt: skip
    energy = EnergyContext(tt, weather, p, model)
    if plan is None:
        pol = Policy("cli", float(ffh), float(buffer), bool(opportunity_charging))
        bp = policy_arrays(pol, heater_ranking_demand(energy))
    res = evaluate_plan(energy, bp, spec, **typed)
    fleet = res.fleet
    if plan is not None and ctx.plan.spare_buses and res.failed is not None:  # spares.md
        from wrbus_opt.simulate.plan_check import (
            plan_spare_counts,
            plan_spare_params,
            spare_records_of,
        )
        from wrbus_opt.simulate.spare_legs import fleet_with_spares, leg_level_spare_failed

        rescued = leg_level_spare_failed(energy, spec, bp, res.failed, plan_spare_counts(ctx),
                                         typed["block_params"], plan_spare_params(ctx))  # fmt: skip
        fleet = fleet_with_spares(fleet, res.failed, rescued, spare_records_of(ctx))
    res = dataclasses.replace(res, fleet={**fleet, **extra})
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    write_csv_atomic(res.blocks, out / "blocks.csv")
    write_csv_atomic(res.days, out / "days.csv")
    write_text_atomic(out / "fleet.json", res.to_json())
    return res
