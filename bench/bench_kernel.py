"""Kernel speed: leg-draws per second of the vectorised kernel vs the per-leg Python loop.

Cases (each on ONE core: NumPy ufuncs are single-threaded):

- ``durham_real``: the Durham timetable with real scenario draws
  (:func:`~wrbus_opt.scenarios.leg_draws.draw_scenarios`, observed weather of the coldest cold-wave days,
  physics cabin model, no heaters, no opportunity charging: about 58 % of block-draws fail);
- ``durham_real_oc``: the same draws with opportunity charging at every terminal (about 9 %);
- ``durham_gamma``: the Durham timetable with gamma leg energies scaled so that about half of
  the block-draws fail (the input of the first version of this benchmark);
- ``synthetic``: a synthetic 60-block timetable with the seed paper's size (~32k legs), gamma
  energies net of the layovers' (identical blocks: about half of the block-draws fail).

The loop runs on a slice (first 3 blocks, first 20 scenarios) of the same input and is scaled
per leg-draw. Writes ``bench/results_kernel.json``: a list of records with ``name, value,
unit, baseline, ratio, machine, date`` (and ``failure_share``, ``input``).

Usage: ``python bench/bench_kernel.py [INSTANCE_DIR] [--draws S] [--repeat N]``
"""

from __future__ import annotations

import argparse
import json
import time
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
from _common import machine, write_results

from wrbus_opt.energy.context import EnergyContext
from wrbus_opt.energy.physics.legs import Timetable
from wrbus_opt.parameters import make_parameters
from wrbus_opt.scenarios.leg_draws import ScenarioDraws
from wrbus_opt.simulate.kernel import ChargePlan, charge_plan, simulate
from wrbus_opt.simulate.kernel_reference import simulate_loop

REPO = Path(__file__).resolve().parents[1]


def synthetic_timetable(n_blocks: int = 60, trips: int = 18, legs: int = 30) -> Timetable:
    """60 blocks x 18 trips x 30 legs (0.5 km, 60 s), 10-min layovers at one terminal."""
    n_k, n_l = n_blocks * trips, n_blocks * trips * legs
    lay = np.tile(np.r_[np.ones(trips - 1, bool), False], n_blocks)
    return Timetable(
        block_ids=np.array([f"b{i}" for i in range(n_blocks)]),
        leg_block=np.repeat(np.arange(n_blocks), trips * legs),
        leg_trip=np.repeat(np.arange(n_k), legs),
        trip_block=np.repeat(np.arange(n_blocks), trips),
        trip_first_leg=np.arange(n_k) * legs,
        trip_last_leg=np.arange(n_k) * legs + legs - 1,
        block_first_trip=np.arange(n_blocks) * trips,
        block_n_trips=np.full(n_blocks, trips),
        leg_distance_km=np.full(n_l, 0.5),
        leg_duration_s=np.full(n_l, 60.0),
        leg_dwell_s=np.zeros(n_l),
        leg_depart_s=np.zeros(n_l),
        leg_is_deadhead=np.zeros(n_l, bool),
        lay_after_trip=lay,
        lay_duration_s=np.where(lay, 600.0, 0.0),
        lay_start_s=np.zeros(n_k),
        lay_terminal=np.where(lay, 0, -1),
        terminal_ids=np.array(["T0"]),
        trip_running_s=np.full(n_k, 1800.0),
    )


def gamma_draws(
    tt: Timetable, params: object, n_s: int, seed: int = 0, net_of_layovers: bool = False
) -> ScenarioDraws:
    """Gamma leg energies (mean leg energy proportional to distance) and layover energies.

    The median block's mean leg energy is ``0.8 C``; with ``net_of_layovers`` it is
    ``0.8 C`` minus the block's mean layover energy (so about half of the draws of a timetable
    of identical blocks fail).
    """
    rng = np.random.default_rng(seed)
    n_l, n_k = len(tt.leg_block), len(tt.trip_block)
    km = np.asarray(tt.leg_distance_km)
    per_block_km = np.bincount(tt.leg_block, km, len(tt.block_ids))
    budget = params.battery_usable_kwh * 0.8
    if net_of_layovers:  # gamma(2, 0.5) layovers: 1 kWh each on average
        budget -= np.median(np.bincount(tt.trip_block, tt.lay_after_trip, len(tt.block_ids)))
    scale = np.median(per_block_km) / budget
    leg = (rng.gamma(4.0, 0.25, (n_l, n_s)) * (km / scale)[:, None]).astype(np.float32)
    lay = rng.gamma(2.0, 0.5, (n_k, n_s)).astype(np.float32)
    return ScenarioDraws(leg, lay, np.zeros((0, 0)), np.zeros((0, 0)), np.repeat(0, n_s))


def real_draws(folder: str, n_s: int) -> tuple[Timetable, object, ScenarioDraws]:
    """Durham draws under observed weather of the coldest complete cold-wave days."""
    from wrbus_opt.energy.physics.legs import timetable_from_instance
    from wrbus_opt.energy.physics.model import PhysicsModel
    from wrbus_opt.instance import load_instance
    from wrbus_opt.scenarios.leg_draws import draw_scenarios
    from wrbus_opt.scenarios.spec import ScenarioSpec
    from wrbus_opt.scenarios.winters import complete_cold_days

    inst = load_instance(folder)
    tt = timetable_from_instance(inst)
    p = inst.params
    n_days = 4 if n_s % 4 == 0 else 1
    days, weather, _ = complete_cold_days(inst, n_days)
    spec = ScenarioSpec.from_params(p, days, n_s // len(days), 1, realised=True)
    n_b = len(tt.block_ids)
    draws = draw_scenarios(
        EnergyContext(tt, weather, p, PhysicsModel()), spec, np.zeros(n_b, bool), np.ones(n_b)
    )
    return tt, p, draws


def measure(name: str, label: str, tt: Timetable, draws: ScenarioDraws, charge: ChargePlan,
            params: object, repeat: int) -> dict:  # fmt: skip
    n_l, n_s = draws.leg_kwh.shape
    res = simulate(tt, draws, charge, params)  # warm-up
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        res = simulate(tt, draws, charge, params)
        times.append(time.perf_counter() - t0)
    kernel_rate = n_l * n_s / min(times)
    nb, ns = 3, min(20, n_s)
    loop_legs = int(np.sum(np.isin(tt.leg_block, np.arange(nb))))
    t0 = time.perf_counter()
    simulate_loop(tt, draws.leg_kwh, draws.lay_kwh, charge, params, range(nb), range(ns))
    loop_rate = loop_legs * ns / (time.perf_counter() - t0)
    return {
        "name": f"kernel_leg_draws_per_s_{name}",
        "value": kernel_rate,
        "unit": "leg-draws/s",
        "baseline": loop_rate,
        "ratio": kernel_rate / loop_rate,
        "seconds": min(times),
        "failure_share": float(res.failed.mean()),
        "input": f"{label}; L={n_l}, S={n_s}",
        "baseline_is": "per-leg Python loop (simulate_loop) on the first 3 blocks x 20 scenarios",
        "threads": "1 (NumPy ufuncs are single-threaded)",
        "machine": machine(),
        "date": datetime.now(UTC).isoformat(timespec="seconds"),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("instance", nargs="?", default=str(REPO / "instances" / "durham"))
    ap.add_argument("--draws", type=int, default=200)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--out", default=str(Path(__file__).with_name("results_kernel.json")))
    args = ap.parse_args()
    out = []
    tt, p, draws = real_draws(args.instance, args.draws)
    n_b = len(tt.block_ids)
    label = f"instance {Path(args.instance).name}, real draws (observed weather, physics)"
    no_oc = charge_plan(tt, p, np.zeros(n_b, bool), np.ones(n_b))
    oc = charge_plan(tt, p, np.ones(n_b, bool), np.ones(n_b))
    out.append(measure("durham_real", label + ", no levers", tt, draws, no_oc, p, args.repeat))
    out.append(measure("durham_real_oc", label + ", opportunity charging everywhere", tt,
                       draws, oc, p, args.repeat))  # fmt: skip
    del draws
    params = make_parameters({})
    out.append(measure("durham_gamma", f"instance {Path(args.instance).name}, gamma draws", tt,
                       gamma_draws(tt, params, args.draws), ChargePlan(np.zeros(len(tt.trip_block))),
                       params, args.repeat))  # fmt: skip
    syn = synthetic_timetable()
    out.append(measure("synthetic", "synthetic 60 blocks x 18 trips x 30 legs, gamma draws", syn,
                       gamma_draws(syn, params, args.draws, net_of_layovers=True),
                       ChargePlan(np.zeros(len(syn.trip_block))), params, args.repeat))  # fmt: skip
    text = json.dumps(out, indent=2)
    print(text)
    write_results(args.out, out)


if __name__ == "__main__":
    main()
