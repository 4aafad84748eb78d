"""A plan's spare buses replayed by the simulator (formulations/spares.md): the rescue
candidates of one per-block plan, the dispatch of its spares over them, on leg- or trip-level
scenarios and on an out-of-sample scorer's fresh draws, with or without bus types. The
optimiser's spare lever (optimise/spare_*.py) prices and chooses spares; what they rescue is
decided here, once, for the solve's check and for `wrbus simulate --plan` alike.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from datetime import date
from typing import TYPE_CHECKING, Any

import numpy as np

from wrbus_opt.bus_types import type_parameters
from wrbus_opt.simulate.rescue_kernel import run_rescue_tasks
from wrbus_opt.simulate.scoring import SCORING_TASK_BYTES, chunk_tasks
from wrbus_opt.simulate.spare_dispatch import RescueTable, apply_spares, plan_rescue_table

if TYPE_CHECKING:
    from wrbus_opt.bus_types import BusTypeCatalogue
    from wrbus_opt.energy.context import EnergyContext
    from wrbus_opt.energy.timetable import Timetable
    from wrbus_opt.parameters import Parameters
    from wrbus_opt.scenarios.spec import ScenarioSpec
    from wrbus_opt.simulate.options import MenuLayout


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
    return type_parameters(params, catalogue, catalogue.reference.bus_type)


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
    """:func:`~wrbus_opt.simulate.spare_replay.scorer_spare_failed` of a
    :class:`~wrbus_opt.optimise.bus_type_menu.BusTypeOos` (its first scorer is the reference
    type's): each type's blocks under that type's scorer, one dispatch."""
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


def plan_charge_kwh(tt: Timetable, layout: MenuLayout, choice: np.ndarray) -> np.ndarray:
    """``(K,)`` charger energy per layover of a plan: each option's charging on its block."""
    trip_block = np.asarray(tt.trip_block)
    charge = np.zeros(len(trip_block))
    for b, oi in enumerate(np.asarray(choice, dtype=np.int64)):
        own = trip_block == b
        charge[own] = layout.charge_kwh[layout.option_policy[oi]][layout.option_variant[oi], own]
    return charge


def plan_rescues(ctx: EnergyContext, spec: Any, heater: np.ndarray, buffer: np.ndarray,
                 charge_kwh: np.ndarray, map_fn: Any = None,
                 spare_params: Parameters | None = None) -> RescueTable:  # fmt: skip
    """Block-keyed rescue candidates of one per-block plan on ``spec``'s trip-level scenarios
    (the tasks of :func:`~wrbus_opt.simulate.oos.plan_failures`); ``spare_params``: the
    spare's parameters (None: ``params``)."""
    policy = (tuple(bool(h) for h in heater), tuple(float(u) for u in buffer))
    tasks = chunk_tasks(ctx, spec, [policy], [np.asarray(charge_kwh, dtype=np.float64)[None, :]],
                        False, SCORING_TASK_BYTES, keep_fuel=False)  # fmt: skip
    rows = run_rescue_tasks(tasks, map_fn, spare_params)[policy]
    return plan_rescue_table(ctx.tt, rows, np.asarray(buffer, dtype=float))


def plan_spare_failed(ctx: EnergyContext, spec: Any, heater: np.ndarray, buffer: np.ndarray,
                      charge_kwh: np.ndarray, failed: np.ndarray, counts: dict[int, int],
                      map_fn: Any = None) -> np.ndarray:  # fmt: skip
    """``failed`` ``(B, S)`` of a plan on ``spec`` after dispatching its ``counts`` spares."""
    if not counts:
        return np.asarray(failed, dtype=bool)
    table = plan_rescues(ctx, spec, heater, buffer, charge_kwh, map_fn)
    return apply_spares(failed, table, counts)


def scorer_spare_failed(scorer: Any, choice: Sequence[int], counts: dict[int, int],
                        days: Sequence[date]) -> np.ndarray:  # fmt: skip
    """``(B, S)`` failures of a plan with ``counts`` spares on the fresh draws of ``days`` of
    an out-of-sample scorer (:class:`~wrbus_opt.simulate.oos.OosScorer`: the plan's own check,
    a fold's held-out winter or a design plan's observed winter)."""
    import dataclasses

    days = tuple(days)
    if hasattr(scorer, "scorers"):  # over bus types (BusTypeOos): per type, one dispatch
        return typed_scorer_spare_failed(scorer, choice, counts, days)
    o = np.asarray(list(choice), dtype=np.int64)
    failed = scorer.failed(o, days)
    if not counts:
        return failed
    spec = dataclasses.replace(scorer.spec, days=days)
    lay = scorer.layout
    return plan_spare_failed(scorer.ctx.with_tables(scorer.day_tables(days)), spec, lay.heater[o],
                             lay.buffer[o], plan_charge_kwh(scorer.tt, lay, o), failed, counts,
                             scorer.map_fn)  # fmt: skip
