"""Dominated options, removed before the menu model is built (formulations/risk.md,
"Dominated options").

Option ``j`` of block ``b`` dominates option ``i`` of the same block when it costs no more
(``c_j <= c_i``), fails in a subset of ``i``'s scenarios (``fail[j,s] <= fail[i,s]`` for every
``s``) and, with siting, holds chargers no more than ``i``: ``j`` does not charge, or charges
at a subset of ``i``'s terminals with every occupancy interval of ``j`` inside an interval of
``i`` at the same terminal (and its terminal subset ``R_j`` inside ``R_i``). Swapping ``i`` for ``j`` in any feasible plan then keeps every row
of the menu model satisfied (risk rows: failures only drop; ``option_site``: fewer terminals;
``charger_clique``: occupancy at every instant only drops, chargers.md "Exactness") and does
not raise the cost, so removing ``i`` leaves the optimum unchanged.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np

from wrbus_opt.optimise.menu import Menu


def dominators(menu: Menu, site_chargers: bool = False, by_type: bool = False,
               also: Callable[[int, int], bool] | None = None) -> np.ndarray:  # fmt: skip
    """``(N,)`` int: for each option the index of a kept option that dominates it, ``-1`` for
    the kept (undominated) options.

    Within a block the options are visited by (cost, failure count, charger seconds, index)
    and an option is compared with the kept options visited before it, so every removed
    option names a kept dominator and, of equivalent options (equal cost, failures and
    occupancy), the first in that order is kept. ``by_type`` (``--one-bus-type``): only an
    option of the same bus type dominates (the fleet's type may rule the other out).
    ``also(j, i)``: a further condition for ``j`` to dominate ``i`` (the spare lever's rescue
    cover, :func:`~wrbus_opt.optimise.spare_dominance.spare_dominators`).
    """
    fail = np.asarray(menu.fail, dtype=bool)
    cost = np.asarray(menu.cost_usd_per_day, dtype=float)
    blocks = np.asarray(menu.option_block, dtype=np.int64)
    intervals = _option_intervals(menu) if site_chargers else None
    occupied_s = np.zeros(len(blocks))
    if intervals is not None:
        occupied_s = np.array([sum(e - s for _, s, e in iv) for iv in intervals])
    out = np.full(len(blocks), -1, dtype=np.int64)
    typ = np.asarray(menu.bus_type) if by_type and menu.bus_type is not None else None
    n_fail = fail.sum(axis=1)
    for b in range(menu.n_blocks):
        opts = np.nonzero(blocks == b)[0]
        if len(opts) < 2:
            continue
        sub = fail[opts].astype(np.float32)
        # extra[j, i]: scenarios where option j fails and option i does not
        extra = sub @ (1.0 - sub).T
        order = sorted(range(len(opts)), key=lambda a: (cost[opts[a]], n_fail[opts[a]],
                                                         occupied_s[opts[a]], opts[a]))  # fmt: skip
        kept: list[int] = []
        for a in order:
            i = opts[a]
            for c in kept:
                j = opts[c]
                if typ is not None and typ[j] != typ[i]:
                    continue
                if cost[j] <= cost[i] and extra[c, a] == 0 and (
                    intervals is None
                    or (set(menu.option_terminals[j]) <= set(menu.option_terminals[i])
                        and _holds_less(intervals[j], intervals[i]))
                ) and (also is None or also(int(j), int(i))):  # fmt: skip
                    out[i] = j
                    break
            else:
                kept.append(a)
    return out


def prune_menu(menu: Menu, keep: np.ndarray) -> Menu:
    """The menu restricted to the options ``keep`` (sorted global indices), renumbered
    ``0 .. len(keep)-1``; occupancy intervals of removed options are dropped."""
    keep = np.asarray(keep, dtype=np.int64)
    new_index = np.full(len(menu.option_block), -1, dtype=np.int64)
    new_index[keep] = np.arange(len(keep))
    iv_opt = np.asarray(menu.interval_option, dtype=np.int64)
    iv_keep = np.nonzero(new_index[iv_opt] >= 0)[0] if len(iv_opt) else iv_opt
    return dataclasses.replace(
        menu,
        option_block=np.asarray(menu.option_block)[keep],
        opportunity_charging=np.asarray(menu.opportunity_charging)[keep],
        heater=np.asarray(menu.heater)[keep],
        buffer=np.asarray(menu.buffer)[keep],
        option_terminals=tuple(menu.option_terminals[int(o)] for o in keep),
        fail=np.asarray(menu.fail)[keep],
        fuel_l=np.asarray(menu.fuel_l)[keep],
        cost_usd_per_day=np.asarray(menu.cost_usd_per_day)[keep],
        bus_type=None if menu.bus_type is None else np.asarray(menu.bus_type)[keep],
        interval_option=new_index[iv_opt[iv_keep]] if len(iv_opt) else iv_opt,
        interval_terminal=np.asarray(menu.interval_terminal)[iv_keep],
        interval_start_s=np.asarray(menu.interval_start_s)[iv_keep],
        interval_end_s=np.asarray(menu.interval_end_s)[iv_keep],
    )


def _option_intervals(menu: Menu) -> list[list[tuple[int, float, float]]]:
    out: list[list[tuple[int, float, float]]] = [[] for _ in menu.option_block]
    for o, t, s, e in zip(menu.interval_option, menu.interval_terminal, menu.interval_start_s,
                          menu.interval_end_s, strict=True):  # fmt: skip
        if e > s:  # empty intervals hold no charger (chargers.interval_cliques ignores them)
            out[int(o)].append((int(t), float(s), float(e)))
    return out


def _holds_less(mine: list[tuple[int, float, float]],
                theirs: list[tuple[int, float, float]]) -> bool:  # fmt: skip
    """Every interval of ``mine`` lies inside an interval of ``theirs`` at the same terminal."""
    return all(any(t2 == t and s2 <= s and e <= e2 for t2, s2, e2 in theirs)
               for t, s, e in mine)  # fmt: skip
