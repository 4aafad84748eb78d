"""Rescue candidates of a prepared solve and the out-of-sample dispatch of a plan's spares
(formulations/spares.md).

In sample, every option's candidates come from :class:`~wrbus_opt.simulate.rescue_kernel.
RescueTask` s over the same scoring tasks as the menu (run only with ``--spare-buses``). Out of
sample, a plan's candidates come from its mixed per-block policy on the fresh draws -- the same
tasks as :func:`~wrbus_opt.optimise.oos.plan_failures` -- so ``wrbus simulate --replay-oos``
reproduces the verdict with the same dispatch.
"""

from __future__ import annotations

from collections.abc import Sequence
from datetime import date
from typing import TYPE_CHECKING, Any

import numpy as np

from wrbus_opt.errors import InputError
from wrbus_opt.optimise.model.spares import SpareInputs, spare_usd_per_day
from wrbus_opt.simulate.rescue_kernel import run_rescue_tasks
from wrbus_opt.simulate.spare_dispatch import (
    RescueTable,
    apply_spares,
    option_rescue_table,
    plan_rescue_table,
)

if TYPE_CHECKING:
    from wrbus_opt.energy.context import EnergyContext


def in_sample_spares(tt: Any, params: Any, layout: Any, tasks: Sequence[Any], map_fn: Any,
                     folds: Sequence[Any], design: bool, columns: np.ndarray,
                     locations: Sequence[str] | None = None) -> SpareInputs:  # fmt: skip
    """Every option's rescue candidates on the in-sample ``columns`` of the scored tasks;
    ``locations``: terminal ids where spares may be stationed (None: any)."""
    if folds or design:
        raise InputError("--spare-buses", None, "is not yet combined with the leave-one-winter-"
                         "out check or design days; add --no-winter-cv and drop "
                         "--design-return-years")  # fmt: skip
    rows = run_rescue_tasks(tasks, map_fn)
    table = option_rescue_table(tt, layout, rows)
    cols = np.asarray(columns, dtype=np.int64)
    if not (len(cols) and np.array_equal(cols, np.arange(len(cols)))):
        table = table.columns(cols)
    return SpareInputs(table, spare_usd_per_day(params), location_indices(tt, locations))


def location_indices(tt: Any, locations: Sequence[str] | None) -> tuple[int, ...] | None:
    """Terminal indices of ``--spare-locations`` ids (an unknown id: one-line error)."""
    if locations is None:
        return None
    index = {str(t): i for i, t in enumerate(tt.terminal_ids)}
    bad = [t for t in locations if str(t) not in index]
    if bad:
        raise InputError("--spare-locations", None, f"unknown terminal {bad[0]!r}; expected "
                         f"terminal ids of the instance, e.g. {list(index)[:5]}")  # fmt: skip
    return tuple(sorted(index[str(t)] for t in locations))


def plan_charge_kwh(tt: Any, layout: Any, choice: np.ndarray) -> np.ndarray:
    """``(K,)`` charger energy per layover of a plan: each option's charging on its block."""
    trip_block = np.asarray(tt.trip_block)
    charge = np.zeros(len(trip_block))
    for b, oi in enumerate(np.asarray(choice, dtype=np.int64)):
        own = trip_block == b
        charge[own] = layout.charge_kwh[layout.option_policy[oi]][layout.option_variant[oi], own]
    return charge


def plan_rescues(ctx: EnergyContext, spec: Any, heater: np.ndarray, buffer: np.ndarray,
                 charge_kwh: np.ndarray, map_fn: Any = None) -> RescueTable:  # fmt: skip
    """Block-keyed rescue candidates of one per-block plan on ``spec``'s trip-level scenarios
    (the tasks of :func:`~wrbus_opt.optimise.oos.plan_failures`)."""
    from wrbus_opt.optimise.scoring import SCORING_TASK_BYTES, chunk_tasks

    policy = (tuple(bool(h) for h in heater), tuple(float(u) for u in buffer))
    tasks = chunk_tasks(ctx, spec, [policy], [np.asarray(charge_kwh, dtype=np.float64)[None, :]],
                        False, SCORING_TASK_BYTES, keep_fuel=False)  # fmt: skip
    rows = run_rescue_tasks(tasks, map_fn)[policy]
    return plan_rescue_table(ctx.tt, rows, np.asarray(buffer, dtype=float))


def plan_spare_failed(ctx: EnergyContext, spec: Any, heater: np.ndarray, buffer: np.ndarray,
                      charge_kwh: np.ndarray, failed: np.ndarray, counts: dict[int, int],
                      map_fn: Any = None) -> np.ndarray:  # fmt: skip
    """``failed`` ``(B, S)`` of a plan on ``spec`` after dispatching its ``counts`` spares."""
    if not counts:
        return np.asarray(failed, dtype=bool)
    table = plan_rescues(ctx, spec, heater, buffer, charge_kwh, map_fn)
    return apply_spares(failed, table, counts)


def oos_spare_failed(prep: Any, choice: Sequence[int], counts: dict[int, int],
                     days: Sequence[date] | None = None) -> np.ndarray:  # fmt: skip
    """``(B, S_oos)`` out-of-sample failures of a plan with spares (``prep.oos``'s scenarios
    of ``days``, default the in-sample days)."""
    import dataclasses

    days = tuple(prep.days if days is None else days)
    o = np.asarray(list(choice), dtype=np.int64)
    failed = prep.oos.failed(o, days)
    if not counts:
        return failed
    oos = prep.oos
    spec = dataclasses.replace(oos.spec, days=days)
    lay = oos.layout
    return plan_spare_failed(oos.ctx.with_tables(oos.day_tables(days)), spec, lay.heater[o],
                             lay.buffer[o], plan_charge_kwh(oos.tt, lay, o), failed, counts,
                             oos.map_fn)  # fmt: skip
