"""Spare buses over bus types (``--spare-buses`` with ``--bus-types``; formulations/spares.md,
"Bus types").

A spare is a bus of the **reference type** (the catalogue's first row: the instance's own
pack and mass, :func:`~wrbus_opt.bus_types.type_parameters`), without a fuel-fired heater: the
agency keeps its standard bus in reserve. A failing block's first failing trip comes from its
own type's recursion (its pack, its mass); the spare completes the block from the swap under
the reference type's energies (same scenario streams), pack, ``soc_min`` and depot start.

In sample, every type's options get their candidates from that type's scoring tasks
(:func:`typed_spares`, re-keyed to the combined menu's options). Out of sample and in the
simulator, each type's blocks get theirs from a run under that type's parameters, and the
candidates of **every** block of a scenario are dispatched at once
(:func:`~wrbus_opt.simulate.spare_dispatch.apply_spares`): spares at a location are shared by
all types.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from wrbus_opt.optimise.model.spares import SpareInputs, spare_usd_per_day
from wrbus_opt.simulate.rescue_kernel import run_rescue_tasks
from wrbus_opt.simulate.spare_dispatch import RescueTable, option_rescue_table
from wrbus_opt.simulate.spare_replay import (
    merge_tables,
    reference_params,
)

if TYPE_CHECKING:
    from wrbus_opt.energy.context import EnergyContext






def typed_spares(
    ctx: EnergyContext, typed: Any, option_type: np.ndarray, option_local: np.ndarray,
    map_fn: Any = None, allowed: tuple[int, ...] | None = None,
) -> SpareInputs:  # fmt: skip
    """Rescue candidates of every option of the menu over types (``typed``:
    :class:`~wrbus_opt.optimise.bus_type_menu.TypeScores`; option ``n`` is option
    ``option_local[n]`` of type ``option_type[n]``) on the scenarios ``typed`` was scored on:
    its scoring tasks run as rescue tasks (``ctx.params``: the instance's own)."""
    spare = reference_params(ctx.params, typed.catalogue)
    comb = np.full((typed.n_types, int(np.max(option_local, initial=-1)) + 1), -1, np.int64)
    comb[np.asarray(option_type, np.int64), np.asarray(option_local, np.int64)] = np.arange(
        len(option_type))  # fmt: skip
    parts = []
    for t, (p, lay, tasks) in enumerate(zip(typed.params, typed.layouts, typed.tasks,
                                            strict=True)):  # fmt: skip
        rows = run_rescue_tasks(tasks, map_fn, None if p is spare else spare)
        tab = option_rescue_table(ctx.tt, lay, rows)
        parts.append(RescueTable(comb[t, tab.key], tab.scenario, tab.location, tab.start_s,
                                 tab.end_s))  # fmt: skip
    return SpareInputs(merge_tables(parts), spare_usd_per_day(ctx.params), allowed)




