"""How many spares can pay: a valid bound on ``sum_l spares[l]`` (formulations/spares.md,
"Spare-count bound").

The **free-rescue relaxation** is the menu model whose failure rows drop every (option,
scenario) pair with a usable candidate (as if spares were free and unlimited): any solution of
the spare model, with its rescues, is feasible there (its ``f[b, s]`` is at least the relaxed
row) and its option and charger cost is at least the relaxation's optimum ``LB_free``. A
solution with ``n`` spares therefore costs at least ``LB_free + c_sp n``, and the optimum costs
no more than a known feasible plan ``C_up`` (the plan without spares), so the optimum has

    n <= N_max = floor((C_up - LB_free) / c_sp)

spares. ``N_max = 0`` proves that no spare pays (the plan without spares is optimal).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from wrbus_opt.optimise.menu import Menu
from wrbus_opt.simulate.spare_dispatch import RescueTable

BOUND_REL_TOL = 1e-6  # slack on N_max against rounding of the two objectives


def free_rescue_menu(menu: Menu, rescues: RescueTable) -> Menu:
    """``menu`` with ``fail[o, s]`` cleared wherever ``(o, s)`` has a candidate of
    ``rescues``."""
    fail = np.asarray(menu.fail, dtype=bool).copy()
    fail[np.asarray(rescues.key, np.int64), np.asarray(rescues.scenario, np.int64)] = False
    return dataclasses.replace(menu, fail=fail)


def lower_bound_usd(objective: float, mip_gap: float) -> float:
    """A solve's proven lower bound [USD/day] from its incumbent and relative gap
    (``|obj - bound| / max(|obj|, 1e-9)``, :class:`~wrbus_opt.optimise.solve.SolveOutcome`)."""
    gap = 0.0 if math.isnan(mip_gap) else float(mip_gap)
    return float(objective) - gap * max(abs(float(objective)), 1e-9)


def max_spares(upper_usd: float, lower_usd: float, usd_per_spare: float) -> int:
    """``N_max = floor((C_up - LB_free) / c_sp)`` (module docstring), never negative."""
    if usd_per_spare <= 0:
        raise ValueError("a spare's cost must be positive for the spare-count bound")
    slack = BOUND_REL_TOL * max(abs(upper_usd), 1.0)
    return max(0, int(math.floor((upper_usd - lower_usd + slack) / usd_per_spare)))
