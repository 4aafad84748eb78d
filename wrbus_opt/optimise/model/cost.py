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

    Reads ``m.x[b, o]`` (:func:`~wrbus_opt.optimise.model.menu_model.add_block_options`);
    when :func:`~wrbus_opt.optimise.model.chargers.add_terminal_chargers` ran, ``m.open`` and
    ``m.chargers`` with the rates stored on ``m.site_usd_per_day``/``m.charger_usd_per_day``;
    when :func:`~wrbus_opt.optimise.model.spares.add_spare_buses` ran, its expression
    ``m.spare_cost_usd_per_day`` (spares.md).
    """
    x = m.x
    expr = sum(float(option_cost[o]) * x[b, o] for (b, o) in m.BO)
    if hasattr(m, "chargers"):
        expr += sum(m.site_usd_per_day * m.open[t] for t in m.T)
        expr += sum(m.charger_usd_per_day * m.chargers[t] for t in m.T)
    if hasattr(m, "spare_cost_usd_per_day"):
        expr += m.spare_cost_usd_per_day
    m.cost_usd_per_day = pyo.Expression(expr=expr)
    m.cost = pyo.Objective(expr=m.cost_usd_per_day, sense=pyo.minimize)


def add_min_risk_objective(m: pyo.ConcreteModel) -> None:
    """Objective ``min_risk``: minimise the variable ``risk_level`` of the risk rows
    (:func:`~wrbus_opt.optimise.model.risk_rows.risk_rhs` with ``min_risk``) in place of
    ``cost``, which is deactivated (risk.md, "Min-risk problem")."""
    m.cost.deactivate()
    m.min_risk = pyo.Objective(expr=m.risk_level, sense=pyo.minimize)
