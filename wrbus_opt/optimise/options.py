"""Menu assembly (formulations/menu.md, "Options"): the scored options of every block
(:mod:`wrbus_opt.simulate.options`, scored by the simulator kernel) turned into the menu the
MILP chooses from, with each option's daily cost and, for the extensive formulation, its trip
energies.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from wrbus_opt.cost import cost_rates, option_cost_usd_per_day, per_charger_usd_per_day
from wrbus_opt.errors import InputError
from wrbus_opt.optimise.menu import Menu
from wrbus_opt.optimise.model.extensive import OptionEnergies
from wrbus_opt.simulate.depot import depot_start_soc
from wrbus_opt.simulate.options import (
    DrawFn,
    MenuLayout,
    OptionSpace,
    menu_layout,
    option_fail,
    score_draw_fn,
    scoring_tasks,
)
from wrbus_opt.simulate.scoring import (
    SCORING_TASK_BYTES,
    MapFn,
    PolicyScores,
    score_policies,
)

if TYPE_CHECKING:
    from wrbus_opt.energy.context import EnergyContext
    from wrbus_opt.energy.timetable import Timetable
    from wrbus_opt.parameters import Parameters
    from wrbus_opt.scenarios.spec import ScenarioSpec

EXTENSIVE_MAX_BYTES = 4 << 30
"""Largest per-option trip-energy store the extensive formulation may ask for [bytes]."""

















def build_menu(
    tt: Timetable,
    draw_fn: DrawFn,
    params: Parameters,
    buffer_base_h: np.ndarray,
    space: OptionSpace = OptionSpace(),
    weights: np.ndarray | None = None,
    day_index: np.ndarray | None = None,
) -> tuple[Menu, OptionEnergies]:
    """Enumerate and kernel-score every block's options on the draws of ``draw_fn``.

    Parameters
    ----------
    tt : Timetable
    draw_fn : DrawFn
        Scenario draws of a per-block (heater, buffer) policy on the fixed scenario set.
    params : Parameters
    buffer_base_h : numpy.ndarray
        ``(B,)`` [h] scheduled service hours ``H_b`` (eq. cost buffer term).
    weights : numpy.ndarray or None
        ``(S,)`` scenario probabilities (uniform if None).

    Returns
    -------
    (Menu, OptionEnergies)
        The menu and, from the same draws and charge plans, the energies of the extensive
        formulation.
    """
    layout = menu_layout(tt, params, space)
    scores = score_draw_fn(tt, draw_fn, params, layout)
    return assemble_menu(tt, params, layout, scores, buffer_base_h, weights, day_index)




def build_menu_streamed(
    ctx: EnergyContext,
    spec: ScenarioSpec,
    buffer_base_h: np.ndarray,
    space: OptionSpace = OptionSpace(),
    map_fn: MapFn | None = None,
    task_bytes: int = SCORING_TASK_BYTES,
    keep_energies: bool = True,
) -> tuple[Menu, OptionEnergies, MenuLayout]:
    """:func:`build_menu` on the scenarios of ``spec`` by streamed scoring tasks (same menu
    as ``build_menu`` with ``draw_fn = draw_trip_scenarios(..., spec, ...)``).

    ``keep_energies=False`` drops the trip and layover energies (``(options, trips, S)``:
    needed by the extensive formulation only); the energies returned are then empty.
    """
    tt, params = ctx.tt, ctx.params
    layout = menu_layout(tt, params, space)
    if keep_energies:
        check_extensive_size(layout, tt, spec.n_scenarios)
    tasks = scoring_tasks(ctx, spec, layout, None, keep_energies, task_bytes)
    scores = score_policies(tasks, map_fn)
    day_index = np.repeat(np.arange(len(spec.days)), spec.draws_per_day)
    menu, energies = assemble_menu(tt, params, layout, scores, buffer_base_h, None, day_index)
    return menu, energies, layout


def check_extensive_size(layout: MenuLayout, tt: Timetable, n_scenarios: int) -> None:
    """Refuse per-option trip energies above :data:`EXTENSIVE_MAX_BYTES` (one line)."""
    need = 16 * layout.n_options * int(np.max(tt.block_n_trips)) * int(n_scenarios)
    if need > EXTENSIVE_MAX_BYTES:
        raise InputError(
            "--formulation", "extensive",
            f"needs {need / 2**30:.1f} GiB of per-option trip energies for "
            f"{layout.n_options} options x {n_scenarios} scenarios (limit "
            f"{EXTENSIVE_MAX_BYTES / 2**30:.0f} GiB); use `--formulation menu` (the default)",
        )  # fmt: skip


def _weights(weights: np.ndarray | None, n_s: int) -> np.ndarray:
    return np.full(n_s, 1.0 / n_s) if weights is None else np.asarray(weights, float)


def assemble_menu(
    tt: Timetable, params: Parameters, layout: MenuLayout, scores: PolicyScores, buffer_base_h: np.ndarray,
    weights: np.ndarray | None = None, day_index: np.ndarray | None = None,
) -> tuple[Menu, OptionEnergies]:  # fmt: skip
    """The :class:`Menu` and :class:`OptionEnergies` of ``layout`` from its scores."""
    n, n_s = layout.n_options, scores.n_scenarios
    w = _weights(weights, n_s)
    rates = cost_rates(params)
    ob = layout.option_block
    first_trip = np.asarray(tt.block_first_trip)
    n_trips = np.asarray(tt.block_n_trips)
    keys = [layout.policies[p] for p in layout.option_policy]
    if scores.fuel_l is None:
        raise ValueError("assemble_menu needs the scores' fuel (score with keep_fuel=True)")
    fuel_l = scores.fuel_l
    fuel = np.array([float(fuel_l[k][b] @ w) for k, b in zip(keys, ob, strict=True)])
    cost = option_cost_usd_per_day(
        rates, layout.heater, layout.opportunity_charging, layout.buffer, fuel,
        np.asarray(buffer_base_h, float)[ob],
    )  # fmt: skip
    iv = [(o, t, a, z) for o, ivs in enumerate(layout.option_intervals) for (t, a, z) in ivs]
    has_lay_all = np.asarray(tt.lay_after_trip, dtype=bool)
    trip_kept, lay_kept = scores.trip_kwh or {}, scores.lay_kwh or {}
    if scores.trip_kwh is not None and scores.lay_kwh is not None:
        p_max = int(n_trips.max())
        trip = np.zeros((n, p_max, n_s))
        lay = np.zeros((n, p_max, n_s))
    else:  # energies not kept: the extensive formulation is unavailable
        trip = lay = np.zeros((n, 0, n_s))
        p_max = 0
    chg = np.zeros((n, p_max))
    for o in range(n if p_max else 0):
        b = int(ob[o])
        k0, nk = int(first_trip[b]), int(n_trips[b])
        has_lay = has_lay_all[k0 : k0 + nk]
        chg[o, :nk] = layout.charge_kwh[layout.option_policy[o]][layout.option_variant[o],
                                                                  k0 : k0 + nk]  # fmt: skip
        chg[o, :nk][~has_lay] = 0.0
        if p_max:
            trip[o, :nk] = trip_kept[keys[o]][k0 : k0 + nk]
            lay[o, :nk] = lay_kept[keys[o]][k0 : k0 + nk]
            lay[o, :nk][~has_lay] = 0.0
    menu = Menu(
        block_ids=tuple(str(b) for b in tt.block_ids),
        option_block=ob,
        opportunity_charging=layout.opportunity_charging,
        heater=layout.heater,
        buffer=layout.buffer,
        option_terminals=layout.option_terminals,
        fail=option_fail(layout, scores),
        fuel_l=fuel,
        cost_usd_per_day=cost,
        weights=w,
        day_index=np.zeros(n_s, dtype=np.int64) if day_index is None else np.asarray(day_index),
        terminal_ids=tuple(str(t) for t in tt.terminal_ids),
        interval_option=np.array([v[0] for v in iv], dtype=np.int64),
        interval_terminal=np.array([v[1] for v in iv], dtype=np.int64),
        interval_start_s=np.array([v[2] for v in iv], dtype=float),
        interval_end_s=np.array([v[3] for v in iv], dtype=float),
        site_usd_per_day=rates.site_usd_per_day,
        charger_usd_per_day=per_charger_usd_per_day(rates),
        cost_rates=rates,
    )
    energies = OptionEnergies(
        n_trips=np.asarray(tt.block_n_trips, dtype=np.int64),
        trip_kwh=trip,
        lay_kwh=lay,
        charge_kwh=chg,
        battery_kwh=float(params.battery_usable_kwh),
        soc_min=float(params.soc_min),
        soc_max=float(params.soc_max),
        soc_start=depot_start_soc(tt.block_span_s, params),
    )
    return menu, energies
