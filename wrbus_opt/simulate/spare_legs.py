"""A plan's spare buses in the leg-level simulator modes (``wrbus simulate --plan`` on the
realised plant, ``--forecast-error``; formulations/spares.md).

The leg-level draws of the plan's policy and of its spare policy (heater off, the same
buffers) give the rescue candidates per scenario (trip energies summed as the kernel sums
them), and :func:`~wrbus_opt.simulate.spare_dispatch.apply_spares` dispatches the plan's
spares. The fleet's failure fields become those after the rescues; ``blocks.csv`` and
``days.csv`` stay the kernel's (before rescues), and ``fleet.json`` says so.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from wrbus_opt.simulate.bounds import fleet_failure, fleet_failure_ci
from wrbus_opt.simulate.rescue_kernel import RescueRows, concat_rows, rescue_rows
from wrbus_opt.simulate.spare_dispatch import apply_spares, plan_rescue_table

if TYPE_CHECKING:
    from wrbus_opt.energy.context import EnergyContext
    from wrbus_opt.parameters import Parameters
    from wrbus_opt.scenarios.spec import ScenarioSpec
    from wrbus_opt.simulate.policies import BlockPlan


def leg_level_spare_failed(ctx: EnergyContext, spec: ScenarioSpec, block_plan: BlockPlan,
                           failed: np.ndarray, counts: dict[int, int],
                           groups: Sequence[tuple[Any, np.ndarray]] | None = None,
                           spare_params: Parameters | None = None) -> np.ndarray:  # fmt: skip
    """``failed`` ``(B, S)`` of the leg-level run of ``block_plan`` on ``spec`` after its
    ``counts`` spares (the draws are redrawn day by day with the same streams). ``groups``:
    ``(parameters, blocks (B,) bool)`` per bus type (None: every block under ``params``);
    ``spare_params``: the spare's (None: ``params``). One dispatch over every block."""
    from wrbus_opt.scenarios.leg_draws import draw_scenarios
    from wrbus_opt.simulate.policies import block_plan_charge
    from wrbus_opt.simulate.scoring import kernel_trip_kwh

    if not counts:
        return np.asarray(failed, dtype=bool)
    tt, params = ctx.tt, ctx.params
    buffer = np.asarray(block_plan.buffer, dtype=float)
    groups = [(params, np.ones(len(buffer), dtype=bool))] if groups is None else list(groups)
    spare = params if spare_params is None else spare_params
    charges = [block_plan_charge(tt, p, block_plan).charge_kwh for p, _ in groups]
    off = np.zeros(len(buffer), dtype=bool)
    parts: list[RescueRows] = []
    r = int(spec.draws_per_day)
    for i, day in enumerate(spec.days):
        one = dataclasses.replace(spec, days=(day,))
        w = ctx.for_days((day,))
        sp = draw_scenarios(w if spare is params else w.with_params(spare), one, off, buffer)
        for (p, mine), charge in zip(groups, charges, strict=True):
            d = draw_scenarios(w if p is params else w.with_params(p), one, block_plan.heater,
                               buffer)  # fmt: skip
            rows = rescue_rows(tt, kernel_trip_kwh(tt, d.leg_kwh), d.lay_kwh, charge[None, :],
                               kernel_trip_kwh(tt, sp.leg_kwh), sp.lay_kwh, buffer, p, spare)  # fmt: skip
            keep = np.asarray(mine, dtype=bool)[rows.block]
            parts.append(RescueRows(rows.variant[keep], rows.block[keep],
                                    rows.scenario[keep] + i * r, rows.trip[keep]))  # fmt: skip
    return apply_spares(failed, plan_rescue_table(tt, concat_rows(parts), buffer), counts)


def fleet_with_spares(fleet: dict[str, Any], failed: np.ndarray, rescued: np.ndarray,
                      records: list[dict[str, Any]]) -> dict[str, Any]:  # fmt: skip
    """``fleet`` with its failure fields after the rescues (the kernel's kept alongside)."""
    _, lo, hi = fleet_failure_ci(rescued)
    return {**fleet, "failure_probability_before_spares": fleet_failure(failed),
            "failure_probability": fleet_failure(rescued), "failure_ci_low": float(lo),
            "failure_ci_high": float(hi), "spare_buses": records,
            "spares_note": "blocks.csv and days.csv are before the spares' rescues"}  # fmt: skip
