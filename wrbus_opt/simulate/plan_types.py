"""A plan's bus types in the simulator (``wrbus simulate --plan``; formulations/plan.md).

Each block of a plan solved with ``--bus-types`` names its ``bus_type``; the simulator runs
it under that type's parameters (:func:`wrbus_opt.bus_types.type_parameters`). Blocks are
independent and the scenario streams are keyed by trip, not by the fleet, so the fleet is
simulated once per type present and each block's rows are read from its own type's run.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from wrbus_opt.bus_types import (
    BusTypeCatalogue,
    fitted_fuel_heater,
    load_bus_types,
    premium_usd_per_day,
    type_parameters,
)
from wrbus_opt.errors import InputError

CHECKED_FIELDS = ("usable_kwh", "curb_mass_kg", "max_charge_kw", "cabin_heater_mode")
"""Catalogue fields that change a type's simulation: a replay refuses a plan whose recorded
rows differ from the catalogue's."""


def plan_block_types(plan: Any, block_ids: list[str]) -> list[str | None]:
    """Each timetable block's ``bus_type`` in ``plan`` (None: the instance's own type)."""
    by_id = {d.block_id: d.bus_type for d in plan.blocks}
    return [by_id.get(b) for b in block_ids]


def _check_recorded(plan: Any, cat: BusTypeCatalogue, used: set[str]) -> None:
    rows = (plan.provenance or {}).get("bus_types")
    if not isinstance(rows, list):
        return
    recorded = {r.get("bus_type"): r for r in rows if isinstance(r, dict)}
    for t in cat.types:
        if t.bus_type not in used | {cat.reference.bus_type} or t.bus_type not in recorded:
            continue
        now = t.to_dict()
        for f in CHECKED_FIELDS:
            if recorded[t.bus_type].get(f) != now[f]:
                raise InputError(plan.path, f"provenance.bus_types.{t.bus_type}.{f}",
                                 f"the plan was solved with {recorded[t.bus_type].get(f)!r}, the "
                                 f"catalogue {cat.path} now has {now[f]!r}; re-run `wrbus solve`")  # fmt: skip


def plan_type_groups(plan: Any, inst: Any, block_ids: list[str]) -> list[tuple[Any, np.ndarray]]:
    """``(parameters, blocks (B,) bool)`` per bus type the plan uses (one group of the
    instance's own parameters when the plan names no type)."""
    names = plan_block_types(plan, block_ids)
    if all(n is None for n in names):
        return [(inst.params, np.ones(len(names), dtype=bool))]
    cat = load_bus_types(getattr(inst, "path", None))
    used = {n for n in names if n is not None}
    for j, d in enumerate(plan.blocks):
        if d.bus_type is not None and d.bus_type not in cat.ids:
            raise InputError(plan.path, f"blocks[{j}].bus_type", f"unknown bus type "
                             f"{d.bus_type!r}; the catalogue {cat.path} has {', '.join(cat.ids)}")  # fmt: skip
    _check_recorded(plan, cat, used)
    by_id = {t.bus_type: t for t in cat.types}
    for j, d in enumerate(plan.blocks):
        t = by_id.get(d.bus_type or cat.reference.bus_type)
        if t is not None and not d.heater and fitted_fuel_heater(inst.params, t):
            raise InputError(plan.path, f"blocks[{j}].heater", f"bus type {t.bus_type!r} is "
                             f"fitted with a fuel-fired heater (cabin_heater_mode 2 in "
                             f"{cat.path}): expected true, got false")  # fmt: skip
    ref = cat.reference.bus_type
    keys = [ref if n is None else n for n in names]
    return [(type_parameters(inst.params, cat, t), np.array([k == t for k in keys]))
            for t in cat.ids if t in keys]  # fmt: skip


def plan_bus_type_usd_per_day(plan: Any, inst: Any, block_ids: list[str]) -> float:
    """The plan's dailyised pack premiums [USD/day]: each block's type's
    :func:`~wrbus_opt.bus_types.premium_usd_per_day` (0 for a plan without types)."""
    names = plan_block_types(plan, block_ids)
    if all(n is None for n in names):
        return 0.0
    cat = load_bus_types(getattr(inst, "path", None))
    by_id = {t.bus_type: t for t in cat.types}
    return float(sum(premium_usd_per_day(inst.params, by_id[n]) for n in names if n is not None))
