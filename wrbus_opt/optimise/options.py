"""Option enumeration and scoring with the simulator kernel (formulations/menu.md, "Options").

Every option of a block is scored by :func:`wrbus_opt.simulate.kernel.simulate` on the
scenario draws of its (heater, buffer) policy: one draw call per (heater, buffer) pair for the
whole fleet (blocks are independent and the draws use common random numbers, so block ``b``'s
energies depend only on its own heater and buffer), then one kernel run per charging variant
(no charging; charging at every eligible terminal; or, with siting, the ``j``-th terminal subset
of every block). The optimiser never re-implements the SoC recursion for the menu.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from itertools import combinations
from typing import Any

import numpy as np

from wrbus_opt.optimise.cost import cost_rates, option_cost_usd_per_day
from wrbus_opt.optimise.extensive import OptionEnergies
from wrbus_opt.optimise.menu import Menu
from wrbus_opt.simulate.kernel import ChargePlan, charge_plan, simulate

DrawFn = Callable[[np.ndarray, np.ndarray], Any]
"""``draw_fn(heater (B,) bool, buffer (B,) float) -> ScenarioDraws`` on fixed scenarios."""


@dataclass(frozen=True)
class OptionSpace:
    """Which options are enumerated per block.

    Attributes
    ----------
    buffer_levels : tuple of float
        Buffer levels [1] (default 1.0, 1.05, 1.1, 1.2).
    heater_choices : tuple of bool
    site_chargers : bool
        Options also fix the subset of the block's eligible terminals it charges at.
    max_terminal_subsets : int
        Cap on subsets per block (see :func:`terminal_subsets`).
    """

    buffer_levels: tuple[float, ...] = (1.0, 1.05, 1.1, 1.2)
    heater_choices: tuple[bool, ...] = (False, True)
    site_chargers: bool = False
    max_terminal_subsets: int = 8


def terminal_subsets(terminals: tuple[int, ...], cap: int) -> list[tuple[int, ...]]:
    """Non-empty charging subsets of a block's eligible terminals, at most ``cap``.

    All ``2^n - 1`` subsets when that fits; otherwise the full set, then every single
    terminal, then every "all but one", then pairs, in that order, until ``cap``.
    """
    terms = tuple(sorted(terminals))
    n = len(terms)
    if n == 0:
        return []
    if 2**n - 1 <= cap:
        return [c for r in range(n, 0, -1) for c in combinations(terms, r)]
    order = [terms] + [(t,) for t in terms] + list(combinations(terms, n - 1))
    order += list(combinations(terms, 2))
    out: list[tuple[int, ...]] = []
    for c in order:
        if c not in out:
            out.append(c)
        if len(out) >= cap:
            break
    return out


def masked_plan(
    tt: Any, plan: ChargePlan, block_terminals: list[tuple[int, ...] | None]
) -> ChargePlan:
    """The kernel's plan with each block's layovers outside its terminal subset zeroed
    (``None``: the block does not charge)."""
    term = np.asarray(tt.lay_terminal)
    trip_block = np.asarray(tt.trip_block)
    keep = np.zeros(len(term), dtype=bool)
    for b, ts in enumerate(block_terminals):
        if ts:
            keep |= (trip_block == b) & np.isin(term, list(ts))
    return ChargePlan(charge_kwh=np.where(keep, plan.charge_kwh, 0.0))


def option_intervals(
    tt: Any, b: int, buffer: float, charge_kwh: np.ndarray, terminals: tuple[int, ...]
) -> list[tuple[int, float, float]]:
    """Charger-occupancy intervals ``(terminal, start_s, end_s)`` of block ``b``'s charging
    layovers under a buffer level (chargers.md).

    The layover after trip ``k`` lasts ``duration + (buffer-1) running_k``; later trips slide
    by the extensions of the earlier layovers; the bus holds the charger the whole layover.
    """
    k0, n_k = int(tt.block_first_trip[b]), int(tt.block_n_trips[b])
    out: list[tuple[int, float, float]] = []
    shift = 0.0
    for k in range(k0, k0 + n_k):
        extra = (buffer - 1.0) * float(tt.trip_running_s[k]) if tt.lay_after_trip[k] else 0.0
        t = int(tt.lay_terminal[k])
        if charge_kwh[k] > 0 and t in terminals:
            start = float(tt.lay_start_s[k]) + shift
            out.append((t, start, start + float(tt.lay_duration_s[k]) + extra))
        shift += extra
    return out


def _trip_energy(tt: Any, draws: Any) -> np.ndarray:
    """``(K, S)`` float64 per-trip energy: the kernel's ``reduceat`` of the leg draws."""
    return np.add.reduceat(
        np.asarray(draws.leg_kwh), np.asarray(tt.trip_first_leg), axis=0, dtype=np.float64
    )


def build_menu(
    tt: Any,
    draw_fn: DrawFn,
    params: Any,
    buffer_base_h: np.ndarray,
    space: OptionSpace = OptionSpace(),
    weights: np.ndarray | None = None,
    day_index: np.ndarray | None = None,
) -> tuple[Menu, OptionEnergies]:
    """Enumerate and kernel-score every block's options.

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
    n_b = len(tt.block_ids)
    first_trip = np.asarray(tt.block_first_trip)
    n_trips = np.asarray(tt.block_n_trips)
    p_max = int(n_trips.max())
    rates = cost_rates(params)
    ones, zeros = np.ones(n_b, bool), np.zeros(n_b, bool)
    # eligible terminals per block: any layover the kernel would charge at the largest buffer
    full = charge_plan(tt, params, ones, np.full(n_b, max(space.buffer_levels)))
    elig = [
        tuple(sorted({int(tt.lay_terminal[k]) for k in range(first_trip[b], first_trip[b] + n_trips[b])
                      if full.charge_kwh[k] > 0}))
        for b in range(n_b)
    ]  # fmt: skip
    if space.site_chargers:
        subsets = [terminal_subsets(e, space.max_terminal_subsets) for e in elig]
    else:
        subsets = [[e] if e else [] for e in elig]
    n_sub = max((len(s) for s in subsets), default=0)
    rows: list[dict[str, Any]] = []
    for heater in space.heater_choices:
        for buf in space.buffer_levels:
            hv, bv = np.full(n_b, heater), np.full(n_b, float(buf))
            draws = draw_fn(hv, bv)
            trip = _trip_energy(tt, draws)
            lay = np.asarray(draws.lay_kwh, dtype=np.float64)
            plan_oc = charge_plan(tt, params, ones, bv)
            variants: list[tuple[int, ChargePlan]] = [(-1, charge_plan(tt, params, zeros, bv))]
            variants += [
                (j, masked_plan(tt, plan_oc, [s[j] if j < len(s) else None for s in subsets]))
                for j in range(n_sub)
            ]
            for j, plan in variants:
                res = simulate(tt, draws, plan, params)
                w = _weights(weights, res.failed.shape[1])
                for b in range(n_b):
                    if j >= 0 and j >= len(subsets[b]):
                        continue
                    ts = () if j < 0 else subsets[b][j]
                    k0, nk = int(first_trip[b]), int(n_trips[b])
                    rows.append({
                        "block": b, "oc": j >= 0, "heater": bool(heater), "buffer": float(buf),
                        "terminals": ts, "fail": res.failed[b].copy(),
                        "fuel_l": float(res.fuel_l[b] @ w),
                        "trip": trip[k0:k0 + nk], "lay": lay[k0:k0 + nk],
                        "charge": plan.charge_kwh[k0:k0 + nk],
                        "intervals": option_intervals(tt, b, float(buf), plan.charge_kwh, ts),
                    })  # fmt: skip
    rows.sort(key=lambda r: (r["block"], r["oc"], r["heater"], r["buffer"], r["terminals"]))
    return _assemble(tt, params, rows, rates, buffer_base_h, weights, day_index, p_max)


def _weights(weights: np.ndarray | None, n_s: int) -> np.ndarray:
    return np.full(n_s, 1.0 / n_s) if weights is None else np.asarray(weights, float)


def _assemble(
    tt: Any, params: Any, rows: list[dict[str, Any]], rates: Any, buffer_base_h: np.ndarray,
    weights: np.ndarray | None, day_index: np.ndarray | None, p_max: int,
) -> tuple[Menu, OptionEnergies]:  # fmt: skip
    n = len(rows)
    n_s = len(rows[0]["fail"])
    ob = np.array([r["block"] for r in rows], dtype=np.int64)
    oc = np.array([r["oc"] for r in rows], dtype=bool)
    heater = np.array([r["heater"] for r in rows], dtype=bool)
    buf = np.array([r["buffer"] for r in rows], dtype=float)
    fuel = np.array([r["fuel_l"] for r in rows], dtype=float)
    cost = option_cost_usd_per_day(
        rates, heater, oc, buf, fuel, np.asarray(buffer_base_h, float)[ob]
    )
    iv = [(o, t, a, z) for o, r in enumerate(rows) for (t, a, z) in r["intervals"]]
    trip = np.zeros((n, p_max, n_s))
    lay = np.zeros((n, p_max, n_s))
    chg = np.zeros((n, p_max))
    for o, r in enumerate(rows):
        nk = r["trip"].shape[0]
        trip[o, :nk], lay[o, :nk], chg[o, :nk] = r["trip"], r["lay"], r["charge"]
        has_lay = np.asarray(tt.lay_after_trip)[
            int(tt.block_first_trip[r["block"]]) : int(tt.block_first_trip[r["block"]]) + nk
        ]
        lay[o, :nk][~has_lay] = 0.0
        chg[o, :nk][~has_lay] = 0.0
    menu = Menu(
        block_ids=tuple(str(b) for b in tt.block_ids),
        option_block=ob,
        opportunity_charging=oc,
        heater=heater,
        buffer=buf,
        option_terminals=tuple(tuple(r["terminals"]) for r in rows),
        fail=np.array([r["fail"] for r in rows], dtype=bool).reshape(n, n_s),
        fuel_l=fuel,
        cost_usd_per_day=cost,
        weights=_weights(weights, n_s),
        day_index=np.zeros(n_s, dtype=np.int64) if day_index is None else np.asarray(day_index),
        terminal_ids=tuple(str(t) for t in tt.terminal_ids),
        interval_option=np.array([v[0] for v in iv], dtype=np.int64),
        interval_terminal=np.array([v[1] for v in iv], dtype=np.int64),
        interval_start_s=np.array([v[2] for v in iv], dtype=float),
        interval_end_s=np.array([v[3] for v in iv], dtype=float),
        site_usd_per_day=rates.site_usd_per_day,
        charger_usd_per_day=rates.charger_usd_per_day,
        max_chargers_per_site=getattr(params, "max_chargers_per_site", None),
    )
    energies = OptionEnergies(
        n_trips=np.asarray(tt.block_n_trips, dtype=np.int64),
        trip_kwh=trip,
        lay_kwh=lay,
        charge_kwh=chg,
        battery_kwh=float(params.battery_usable_kwh),
        soc_min=float(params.soc_min),
        soc_max=float(params.soc_max),
    )
    return menu, energies
