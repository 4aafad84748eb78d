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

import dataclasses
from collections.abc import Sequence
from datetime import date
from typing import TYPE_CHECKING, Any

import numpy as np

from wrbus_opt.optimise.model.spares import SpareInputs, spare_usd_per_day
from wrbus_opt.simulate.rescue_kernel import run_rescue_tasks
from wrbus_opt.simulate.spare_dispatch import RescueTable, apply_spares, option_rescue_table

if TYPE_CHECKING:
    from wrbus_opt.bus_types import BusTypeCatalogue
    from wrbus_opt.energy.context import EnergyContext
    from wrbus_opt.parameters import Parameters
    from wrbus_opt.scenarios.spec import ScenarioSpec


def merge_tables(parts: Sequence[RescueTable]) -> RescueTable:
    """Rows of several tables, sorted by (key, scenario, location)."""
    cols = [np.concatenate([np.asarray(getattr(t, f)) for t in parts]) if parts else
            np.zeros(0, dtype=np.int64 if i < 3 else float)
            for i, f in enumerate(("key", "scenario", "location", "start_s", "end_s"))]  # fmt: skip
    order = np.lexsort((cols[2], cols[1], cols[0]))
    return RescueTable(*(np.asarray(c, dtype=np.int64 if i < 3 else float)[order]
                         for i, c in enumerate(cols)))  # fmt: skip


def reference_params(params: Parameters, catalogue: BusTypeCatalogue) -> Parameters:
    """The spare's parameters: ``params`` bought as the catalogue's reference type."""
    from wrbus_opt.bus_types import type_parameters

    return type_parameters(params, catalogue, catalogue.reference.bus_type)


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


def grouped_spare_failed(
    ctx: EnergyContext, groups: Sequence[tuple[Parameters, np.ndarray]],
    spare_params: Parameters, spec: ScenarioSpec,
    heater: np.ndarray, buffer: np.ndarray, charges: Sequence[np.ndarray], failed: np.ndarray,
    counts: dict[int, int], map_fn: Any = None,
    tables: Sequence[dict[date, Any] | None] | None = None,
) -> np.ndarray:  # fmt: skip
    """``failed`` ``(B, S)`` of a plan after dispatching its ``counts`` spares once over every
    block: ``groups`` ``(parameters, blocks (B,) bool)`` per bus type (each run on
    ``ctx.with_params``), ``charges[g]`` the plan's ``(K,)`` charger energy under group
    ``g``'s parameters, ``tables[g]`` its day tables (None: made here)."""
    from wrbus_opt.optimise.spare_prepare import plan_rescues

    if not counts:
        return np.asarray(failed, dtype=bool)
    parts = []
    for g, (p, mine) in enumerate(groups):
        typed_ctx = ctx.with_params(p)
        if tables is not None and tables[g] is not None:
            typed_ctx = typed_ctx.with_tables(tables[g])
        tab = plan_rescues(typed_ctx, spec, heater, buffer, charges[g], map_fn,
                           None if p is spare_params else spare_params)  # fmt: skip
        parts.append(tab.take(np.nonzero(np.asarray(mine, bool)[tab.key])[0]))
    return apply_spares(failed, merge_tables(parts), counts)


def typed_scorer_spare_failed(scorer: Any, choice: Sequence[int], counts: dict[int, int],
                              days: Sequence[date]) -> np.ndarray:  # fmt: skip
    """:func:`~wrbus_opt.optimise.spare_prepare.scorer_spare_failed` of a
    :class:`~wrbus_opt.optimise.bus_type_menu.BusTypeOos` (its first scorer is the reference
    type's): each type's blocks under that type's scorer, one dispatch."""
    from wrbus_opt.optimise.spare_prepare import plan_charge_kwh

    days = tuple(days)
    o = np.asarray(list(choice), dtype=np.int64)
    failed = scorer.failed(o, days)
    if not counts:
        return failed
    types = np.asarray(scorer.option_type)[o]
    n_b = len(o)
    groups, charges, tables = [], [], []
    heater, buffer = np.zeros(n_b, dtype=bool), np.zeros(n_b)
    for t in np.unique(types):
        sc, mine = scorer.scorers[int(t)], types == t
        lay = sc.layout
        local = np.searchsorted(lay.option_block, np.arange(n_b))  # stand-ins (not read)
        local[mine] = np.asarray(scorer.option_local)[o[mine]]
        heater[mine], buffer[mine] = lay.heater[local][mine], lay.buffer[local][mine]
        groups.append((sc.params, mine))
        charges.append(plan_charge_kwh(sc.tt, lay, local))
        tables.append(sc.day_tables(days))
    ref = scorer.scorers[0]
    spec = dataclasses.replace(ref.spec, days=days)
    return grouped_spare_failed(ref.ctx, groups, ref.params, spec, heater, buffer, charges,
                                failed, counts, ref.map_fn, tables)  # fmt: skip
