"""The objective block shared by both formulations (paper eq. cost; formulations/cost.md).

The numbers it prices -- :class:`~wrbus_opt.cost.CostRates` and
:func:`~wrbus_opt.cost.option_cost_usd_per_day` -- live in :mod:`wrbus_opt.cost`, where the
simulator reads them too.
"""

from __future__ import annotations

import numpy as np
import pyomo.environ as pyo


def add_cost(m: pyo.ConcreteModel, option_cost: np.ndarray) -> None:
    """Objective ``cost``: sum of option costs plus site and charger capital (cost.md).

    Reads ``m.x[b, o]`` (:func:`~wrbus_opt.optimise.model.menu_model.add_block_options`) and, when :func:`add_terminal_chargers` ran, ``m.open`` and
    ``m.chargers`` with the rates stored on ``m.site_usd_per_day``/``m.charger_usd_per_day``.
    """
    x = m.x
    expr = sum(float(option_cost[o]) * x[b, o] for (b, o) in m.BO)
    if hasattr(m, "chargers"):
        expr += sum(m.site_usd_per_day * m.open[t] for t in m.T)
        expr += sum(m.charger_usd_per_day * m.chargers[t] for t in m.T)
    m.cost_usd_per_day = pyo.Expression(expr=expr)
    m.cost = pyo.Objective(expr=m.cost_usd_per_day, sense=pyo.minimize)
