"""A plan's bus types in the simulator (``wrbus simulate --plan``; formulations/plan.md).

Each block of a plan solved with ``--bus-types`` names its ``bus_type``; the simulator runs
it under that type's parameters (:func:`wrbus_opt.bus_types.type_parameters`). Blocks are
independent and the scenario streams are keyed by trip, not by the fleet, so the fleet is
simulated once per type present and each block's rows are read from its own type's run.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from wrbus_opt.bus_types import BusTypeCatalogue, load_bus_types, type_parameters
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
    ref = cat.reference.bus_type
    keys = [ref if n is None else n for n in names]
    return [(type_parameters(inst.params, cat, t), np.array([k == t for k in keys]))
            for t in cat.ids if t in keys]  # fmt: skip


def refuse_bigger_packs(plan: Any, inst: Any, block_ids: list[str], flag: str) -> None:
    """Refuse a plan with a block on another type than the instance's own (``flag``'s
    leg-level simulation runs one parameter set)."""
    groups = plan_type_groups(plan, inst, block_ids)
    if len(groups) > 1 or groups[0][0] is not inst.params:
        raise InputError(plan.path, "blocks[].bus_type", f"{flag} simulates one bus type; this "
                         "plan buys other packs: use `wrbus simulate --plan ... --replay-oos`")  # fmt: skip
