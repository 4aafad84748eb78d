"""Dominated options with the spare-bus lever (formulations/spares.md, "Spare-aware
dominance").

Option ``j`` of block ``b`` dominates option ``i`` with spares when it dominates ``i`` without
them (:func:`~wrbus_opt.optimise.dominance.dominators`: ``c_j <= c_i``, ``fail[j] <=
fail[i]``, chargers held no more) and it **covers** ``i``'s rescues: in every scenario ``s``
where both fail and ``i`` has a candidate (its latest swap, :meth:`~wrbus_opt.optimise.model.spares.
SpareInputs.usable`), ``j`` has one at the same location whose busy interval lies inside
``i``'s. Any feasible solution choosing ``i`` then stays feasible, at no higher cost, with
``j`` in its place and each rescue of ``i`` moved to ``j`` (dropped where ``j`` does not
fail): every ``f[b, s]`` only drops and, per (location, scenario), the spares busy at each
instant only drop, so every ``spare_capacity`` clique row of the pruned candidates holds.
Removing ``i`` and its candidates keeps the optimum.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from wrbus_opt.optimise.dominance import dominators, prune_menu
from wrbus_opt.optimise.menu import Menu
from wrbus_opt.simulate.spare_dispatch import RescueTable


@dataclasses.dataclass(frozen=True, eq=False)
class PrunedSpares:
    """The spare model's menu after spare-aware dominance.

    Attributes
    ----------
    menu : Menu
        The kept options, renumbered ``0 .. N'-1``.
    rescues : RescueTable
        The kept options' usable candidates, keyed by the new option indices.
    kept : np.ndarray
        ``(N',)`` indices of the kept options in the full menu.
    dominator : np.ndarray
        ``(N,)`` the kept dominator of each option of the full menu (``-1``: kept).
    """

    menu: Menu
    rescues: RescueTable
    kept: np.ndarray
    dominator: np.ndarray

    def model_choice(self, choice: tuple[int, ...] | None) -> tuple[int, ...] | None:
        """A full-menu choice in the pruned menu's indices (a pruned option by its
        dominator)."""
        if choice is None:
            return None
        new_index = np.cumsum(self.dominator < 0) - 1
        return tuple(int(new_index[o if self.dominator[o] < 0 else self.dominator[o]])
                     for o in choice)  # fmt: skip

    def full_choice(self, c: np.ndarray) -> np.ndarray:
        """A pruned-menu choice in the full menu's indices."""
        return self.kept[np.asarray(c, dtype=np.int64)]


def candidate_grid(menu: Menu, rescues: RescueTable) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(N, S)`` location (``-1``: no candidate), ``start_s``, ``end_s`` of each option's
    candidate per scenario (``rescues``: at most one row per (option, scenario), the usable
    rows)."""
    shape = (len(menu.option_block), menu.n_scenarios)
    loc = np.full(shape, -1, dtype=np.int64)
    start = np.zeros(shape)
    end = np.zeros(shape)
    k, s = np.asarray(rescues.key, np.int64), np.asarray(rescues.scenario, np.int64)
    loc[k, s] = rescues.location
    start[k, s] = rescues.start_s
    end[k, s] = rescues.end_s
    return loc, start, end


def spare_dominators(menu: Menu, rescues: RescueTable, site_chargers: bool = False,
                     by_type: bool = False) -> np.ndarray:  # fmt: skip
    """``(N,)``: the kept dominator of each option with spares (``-1``: kept); ``rescues``:
    the usable candidates (one per failing (option, scenario) at most)."""
    fail = np.asarray(menu.fail, dtype=bool)
    loc, start, end = candidate_grid(menu, rescues)

    def covers(j: int, i: int) -> bool:
        need = fail[j] & (loc[i] >= 0)  # j fails where i is rescuable: j must be too
        return bool(np.all((loc[j, need] == loc[i, need]) & (start[j, need] >= start[i, need])
                           & (end[j, need] <= end[i, need])))  # fmt: skip

    return dominators(menu, site_chargers, by_type, also=covers)


def prune_spares(menu: Menu, rescues: RescueTable, site_chargers: bool = False,
                 by_type: bool = False) -> PrunedSpares:  # fmt: skip
    """Remove the options dominated with spares (:func:`spare_dominators`) and their
    candidates."""
    dom = spare_dominators(menu, rescues, site_chargers, by_type)
    kept = np.nonzero(dom < 0)[0]
    new_index = np.full(len(dom), -1, dtype=np.int64)
    new_index[kept] = np.arange(len(kept))
    t = rescues.take(np.nonzero(new_index[np.asarray(rescues.key, np.int64)] >= 0)[0])
    t = RescueTable(new_index[np.asarray(t.key, np.int64)], t.scenario, t.location, t.start_s,
                    t.end_s)  # fmt: skip
    return PrunedSpares(prune_menu(menu, kept), t, kept, dom)
