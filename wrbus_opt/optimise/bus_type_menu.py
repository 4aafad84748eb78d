"""The menu over bus types (``--bus-types``; formulations/menu.md, "Bus types").

Each catalogue type is a parameter override (:func:`wrbus_opt.bus_types.type_parameters`):
its options are enumerated and kernel-scored by the existing pipeline under its own
parameters (:func:`~wrbus_opt.simulate.options.menu_layout`,
:func:`~wrbus_opt.simulate.options.scoring_tasks`), so the pack's usable energy bounds the SoC
recursion and its mass enters the traction energy. The combined menu concatenates the types'
menus (options of a block stay contiguous, ordered by type), adds each type's dailyised
capital premium to the option cost ``c_o`` and records every option's type (``Menu.bus_type``).
The one-option-per-block row then chooses a type per block; ``--one-bus-type`` adds
:func:`add_one_bus_type`.

A type fitted with a fuel-fired heater (:func:`~wrbus_opt.bus_types.fitted_fuel_heater`)
enumerates only options with the heater (:func:`type_option_space`): the heater is on the bus
whatever the plan, so ``c_o`` carries its dailyised capital exactly as the per-block heater
lever does, and plan.json, ``cost_breakdown`` (``heaters``), the report and the simulator price
it from the block's ``heater`` flag.

The weather tables of a day's realisations do not depend on the pack (mass, battery and
charger power enter after them), so the in-sample scoring computes them once per cabin heat
source (a type may set its own ``cabin_heater_mode``: the COP enters them).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from datetime import date
from typing import TYPE_CHECKING, Any

import numpy as np

from wrbus_opt.bus_types import (
    BusType,
    BusTypeCatalogue,
    fitted_fuel_heater,
    premium_usd_per_day,
    type_parameters,
)
from wrbus_opt.optimise.menu import Menu
from wrbus_opt.scenarios.trip_draws import spec_tables

if TYPE_CHECKING:
    from wrbus_opt.energy.context import EnergyContext
    from wrbus_opt.parameters import Parameters
    from wrbus_opt.scenarios.spec import ScenarioSpec
    from wrbus_opt.simulate.options import OptionSpace


@dataclass(frozen=True, eq=False)
class TypeScores:
    """The in-sample scores of every selected bus type.

    Attributes
    ----------
    catalogue : BusTypeCatalogue
        The selected types (index ``t`` of ``Menu.bus_type``).
    params : tuple of Parameters
        Per type, :func:`~wrbus_opt.bus_types.type_parameters`.
    layouts : tuple of MenuLayout
    scores : tuple of PolicyScores
    premium_usd_per_day : numpy.ndarray
        ``(T,)`` [USD/day] dailyised capital premium of one bus of each type.
    tasks : tuple of tuple of ScoringTask
        Per type, the scoring tasks that made ``scores`` (on that type's context and day
        tables); the spare buses' rescue tasks reuse them (:func:`~wrbus_opt.optimise.
        spare_types.typed_spares`).
    """

    catalogue: BusTypeCatalogue
    params: tuple[Any, ...]
    layouts: tuple[Any, ...]
    scores: tuple[Any, ...]
    premium_usd_per_day: np.ndarray
    tasks: tuple[tuple[Any, ...], ...]

    @property
    def n_types(self) -> int:
        return len(self.params)


def type_option_space(space: OptionSpace, params: Parameters, t: BusType) -> OptionSpace:
    """The :class:`~wrbus_opt.simulate.options.OptionSpace` of type ``t``: ``space``, with the
    heater always chosen when ``t`` is fitted with a fuel-fired heater (menu.md, "Bus
    types"; ``params``: the instance's)."""
    if fitted_fuel_heater(params, t):
        return dataclasses.replace(space, heater_choices=(True,))
    return space


def score_bus_types(
    ctx: EnergyContext, spec: ScenarioSpec, space: OptionSpace, catalogue: BusTypeCatalogue,
    map_fn: Any = None,
) -> TypeScores:  # fmt: skip
    """Enumerate and score every type's options on the scenarios of ``spec`` (failures and
    fuel; no per-option energies); ``ctx.params``: the instance's own (the types override)."""
    from wrbus_opt.simulate.options import menu_layout, scoring_tasks
    from wrbus_opt.simulate.scoring import score_policies

    by_mode: dict[int, Any] = {}  # the tables depend on the cabin heat source, not the pack
    ps, layouts, scores, type_tasks = [], [], [], []
    for t in catalogue.types:
        p = type_parameters(ctx.params, catalogue, t.bus_type)
        typed = ctx.with_params(p)
        mode = int(p.cabin_heater_mode)
        if mode not in by_mode:
            by_mode[mode] = spec_tables(typed, spec)
        layout = menu_layout(ctx.tt, p, type_option_space(space, ctx.params, t))
        tasks = scoring_tasks(typed.with_tables(by_mode[mode]), spec, layout, None, False)
        ps.append(p)
        layouts.append(layout)
        scores.append(score_policies(tasks, map_fn))
        type_tasks.append(tuple(tasks))
    prem = np.array([premium_usd_per_day(ctx.params, t) for t in catalogue.types])
    return TypeScores(catalogue, tuple(ps), tuple(layouts), tuple(scores), prem,
                      tuple(type_tasks))  # fmt: skip


def combine_menus(menus: Sequence[Menu], premium_usd_per_day: np.ndarray,
                  type_ids: Sequence[str]) -> tuple[Menu, np.ndarray, np.ndarray]:  # fmt: skip
    """One menu of the types' menus (same blocks, scenarios and terminals).

    Options are ordered by (block, type, the type's own order); ``c_o`` gains the type's
    premium. Returns the menu, each option's type ``(N,)`` and its index in its type's menu
    ``(N,)`` (the same for any days: the order depends on the layouts alone).
    """
    base = menus[0]
    blocks = np.concatenate([np.asarray(m.option_block) for m in menus])
    typ = np.concatenate([np.full(len(m.option_block), t) for t, m in enumerate(menus)])
    local = np.concatenate([np.arange(len(m.option_block)) for m in menus])
    order = np.argsort(blocks, kind="stable")
    new_index = np.empty(len(order), dtype=np.int64)
    new_index[order] = np.arange(len(order))

    def cat(name: str) -> np.ndarray:
        return np.concatenate([np.asarray(getattr(m, name)) for m in menus])[order]

    offsets = np.cumsum([0] + [len(m.option_block) for m in menus])[:-1]
    iv_opt = np.concatenate([np.asarray(m.interval_option, dtype=np.int64) + off
                             for m, off in zip(menus, offsets, strict=True)])  # fmt: skip
    prem = np.asarray(premium_usd_per_day, float)
    terms = [ts for m in menus for ts in m.option_terminals]
    menu = dataclasses.replace(
        base,
        option_block=blocks[order], opportunity_charging=cat("opportunity_charging"),
        heater=cat("heater"), buffer=cat("buffer"),
        option_terminals=tuple(terms[int(o)] for o in order),
        fail=np.concatenate([np.asarray(m.fail) for m in menus])[order],
        fuel_l=cat("fuel_l"), cost_usd_per_day=cat("cost_usd_per_day") + prem[typ[order]],
        interval_option=new_index[iv_opt],
        interval_terminal=np.concatenate([np.asarray(m.interval_terminal) for m in menus]),
        interval_start_s=np.concatenate([np.asarray(m.interval_start_s) for m in menus]),
        interval_end_s=np.concatenate([np.asarray(m.interval_end_s) for m in menus]),
        bus_type=typ[order], bus_type_ids=tuple(type_ids), bus_type_usd_per_day=prem,
    )  # fmt: skip
    return menu, typ[order], local[order]


def typed_menu(ts: TypeScores, assemble: Any) -> tuple[Menu, np.ndarray, np.ndarray]:
    """:func:`combine_menus` of ``assemble(params, layout, scores)`` (a type's menu) per type."""
    menus = [assemble(p, lay, sc)
             for p, lay, sc in zip(ts.params, ts.layouts, ts.scores, strict=True)]  # fmt: skip
    return combine_menus(menus, ts.premium_usd_per_day, ts.catalogue.ids)


class BusTypeOos:
    """Out-of-sample failures of plans over bus types: one
    :class:`~wrbus_opt.simulate.oos.OosScorer` per type (its own parameters and layout); a
    plan's block ``b`` of type ``t`` reads row ``b`` of type ``t``'s scorer (blocks are
    independent, draws use common random numbers)."""

    def __init__(self, scorers: Sequence[Any], option_type: np.ndarray,
                 option_local: np.ndarray) -> None:  # fmt: skip
        self.scorers = tuple(scorers)
        self.option_type = np.asarray(option_type, dtype=np.int64)
        self.option_local = np.asarray(option_local, dtype=np.int64)
        n_b = len(self.scorers[0].tt.block_ids)
        # a stand-in option of every block in each type's menu (its rows are not read)
        self._filler = [np.searchsorted(s.layout.option_block, np.arange(n_b))
                        for s in self.scorers]  # fmt: skip

    @property
    def spec(self) -> Any:
        return self.scorers[0].spec

    @property
    def n_scenarios(self) -> int:
        return self.scorers[0].n_scenarios

    def columns(self, days: Iterable[date] | None) -> np.ndarray:
        return self.scorers[0].columns(days)

    def ensure(self, policies: Iterable[int] | None = None) -> None:
        pol = None if policies is None else list(policies)
        for s in self.scorers:
            s.ensure(pol)

    def prefetch_tables(self, days: Iterable[date]) -> None:
        """Every type's :meth:`~wrbus_opt.simulate.oos.OosScorer.prefetch_tables`."""
        for s in self.scorers:
            s.prefetch_tables(days)

    def failed(self, choice: Iterable[int], days: Iterable[date] | None = None) -> np.ndarray:
        """``(B, S)`` failures of the plan choosing option ``choice[b]`` of the combined menu."""
        o = np.asarray(list(choice), dtype=np.int64)
        days = None if days is None else tuple(days)
        types = self.option_type[o]
        out: np.ndarray | None = None
        for t in np.unique(types):
            mine = types == t
            local = self._filler[t].copy()
            local[mine] = self.option_local[o[mine]]
            f = self.scorers[t].failed(local, days)
            if out is None:
                out = np.zeros_like(f)
            out[mine] = f[mine]
        assert out is not None
        return out


def block_type_summary(menu: Menu, choice: Sequence[int] | np.ndarray) -> dict[str, Any]:
    """What the analyst reads (plan.json ``bus_type_summary``): blocks per chosen type, the
    plan's daily pack premium [USD/day], the blocks bought with a bigger pack than the
    reference type, the blocks that fail in every in-sample scenario under every option of the
    reference type (too long for its pack whatever the other levers) and those that do under
    every reference option without charging (too long for the pack alone)."""
    o = np.asarray(choice, dtype=np.int64)
    typ = np.asarray(menu.bus_type)[o]
    prem = np.asarray(menu.bus_type_usd_per_day, float)
    fail = np.asarray(menu.fail, dtype=bool)
    ob, otyp = np.asarray(menu.option_block), np.asarray(menu.bus_type)
    oc = np.asarray(menu.opportunity_charging, dtype=bool)
    never = [menu.block_ids[b] for b in range(menu.n_blocks)
             if fail[(ob == b) & (otyp == 0)].all()]  # fmt: skip
    needs_charging = [menu.block_ids[b] for b in range(menu.n_blocks)
                      if fail[(ob == b) & (otyp == 0) & ~oc].all()]  # fmt: skip
    return {
        "reference_type": menu.bus_type_ids[0],
        "blocks_per_type": {t: int(np.sum(typ == i)) for i, t in enumerate(menu.bus_type_ids)},
        "bus_type_capital_usd_per_day": float(prem[typ].sum()),
        "bigger_pack_blocks": [menu.block_ids[b] for b in range(len(o)) if typ[b] != 0],
        "blocks_failing_always_on_reference_type": never,
        "blocks_needing_charging_on_reference_type": needs_charging,
    }


def bus_type_lines(summary: dict[str, Any] | None, breakdown: dict[str, float] | None
                   ) -> list[str]:  # fmt: skip
    """The solve's printed lines on bus types: blocks per type, what the plan pays for packs
    against charging [USD/day], and which blocks need a bigger pack."""
    if not summary:
        return []
    per = ", ".join(f"{t} {n}" for t, n in summary["blocks_per_type"].items())
    cb = breakdown or {}
    charging = sum(float(cb.get(k, 0.0)) for k in ("opportunity_charging", "chargers", "sites",
                                                   "demand_charges"))  # fmt: skip
    big = summary["bigger_pack_blocks"]
    never = summary["blocks_failing_always_on_reference_type"]
    charging_only = summary["blocks_needing_charging_on_reference_type"]
    shown = ", ".join(big[:12]) + (f" ... (+{len(big) - 12})" if len(big) > 12 else "")
    return [
        f"bus types: {per} blocks",
        f"bus-type capital {summary['bus_type_capital_usd_per_day']:.2f} USD/day against "
        f"charging {charging:.2f} USD/day",
        f"{len(big)} blocks on a bigger pack than {summary['reference_type']}"
        + (f": {shown}" if big else "")
        + f"; on {summary['reference_type']} {len(charging_only)} blocks fail every in-sample "
        f"scenario without charging, {len(never)} whatever the levers",
    ]
