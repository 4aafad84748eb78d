"""Daily cost of a block option and of charger siting (paper eq. cost; formulations/cost.md).

Pure numbers (no Pyomo) plus :func:`add_cost`, the objective block shared by both formulations.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import pyomo.environ as pyo

from wrbus_opt.parameters import daily_capital_usd


@dataclass(frozen=True)
class CostRates:
    """Unit costs of eq. cost, dailyised [USD/day] where capital.

    Attributes
    ----------
    heater_usd_per_day : float
        Dailyised heater capital per equipped bus, ``c_ffh`` annuitised [USD/day].
    fuel_usd_per_l : float
        ``c_fuel`` [USD/L].
    opp_usd_per_block_day : float
        ``c_opp`` per block with charging access [USD/day].
    buffer_usd_per_hour : float
        ``c_buf`` per added service hour [USD/h].
    site_usd_per_day, charger_usd_per_day : float
        Dailyised capital of one opened terminal site and one charger [USD/day].
    """

    heater_usd_per_day: float
    fuel_usd_per_l: float
    opp_usd_per_block_day: float
    buffer_usd_per_hour: float
    site_usd_per_day: float
    charger_usd_per_day: float


def cost_rates(params: Any) -> CostRates:
    """Dailyise the catalogue's capital costs with :func:`daily_capital_usd`."""
    days = float(params.service_days_per_year)
    rate = float(params.discount_rate)
    return CostRates(
        heater_usd_per_day=daily_capital_usd(
            params.heater_capital_usd, rate, params.heater_lifetime_years, days
        ),
        fuel_usd_per_l=float(params.fuel_price_usd_per_l),
        opp_usd_per_block_day=float(params.opp_charging_usd_per_block_day),
        buffer_usd_per_hour=float(params.buffer_usd_per_hour),
        site_usd_per_day=daily_capital_usd(
            params.site_capital_usd, rate, params.charger_lifetime_years, days
        ),
        charger_usd_per_day=daily_capital_usd(
            params.charger_capital_usd, rate, params.charger_lifetime_years, days
        ),
    )


def option_cost_usd_per_day(
    rates: CostRates,
    heater: np.ndarray,
    opportunity_charging: np.ndarray,
    buffer: np.ndarray,
    fuel_l: np.ndarray,
    buffer_base_h: np.ndarray,
) -> np.ndarray:
    """Per-option daily cost ``c_o`` [USD/day] (formulations/cost.md, eq. option_cost).

    Parameters
    ----------
    heater, opportunity_charging : numpy.ndarray
        ``(N,)`` bool.
    buffer : numpy.ndarray
        ``(N,)`` float [1], multiplicative schedule buffer ``b_buf >= 1``.
    fuel_l : numpy.ndarray
        ``(N,)`` float [L], expected heater fuel of the block under the option.
    buffer_base_h : numpy.ndarray
        ``(N,)`` float [h], running hours ``H_b`` of the option's block that a buffer lengthens:
        the scheduled running time of every trip followed by a layover
        (:func:`wrbus_opt.simulate.results.buffer_base_hours`).

    Notes
    -----
    Paper eq. cost split per block: ``c_ffh/365`` becomes the annuity of
    :func:`wrbus_opt.parameters.daily_capital_usd`; ``c_buf (b_buf - 1) H`` uses the hours the
    buffer actually adds to the block's layovers, exactly as the simulator prices it.
    """
    return (
        np.asarray(heater, float) * rates.heater_usd_per_day
        + rates.fuel_usd_per_l * np.asarray(fuel_l, float)
        + np.asarray(opportunity_charging, float) * rates.opp_usd_per_block_day
        + (np.asarray(buffer, float) - 1.0) * np.asarray(buffer_base_h, float)
        * rates.buffer_usd_per_hour
    )  # fmt: skip


def add_cost(m: pyo.ConcreteModel, option_cost: np.ndarray, var_name: str = "x") -> None:
    """Objective ``cost``: sum of option costs plus site and charger capital (cost.md).

    Reads ``m.<var_name>[b, o]`` and, when :func:`add_terminal_chargers` ran, ``m.open`` and
    ``m.chargers`` with the rates stored on ``m.site_usd_per_day``/``m.charger_usd_per_day``.
    """
    x = getattr(m, var_name)
    expr = sum(float(option_cost[o]) * x[b, o] for (b, o) in m.BO)
    if hasattr(m, "chargers"):
        expr += sum(m.site_usd_per_day * m.open[t] for t in m.T)
        expr += sum(m.charger_usd_per_day * m.chargers[t] for t in m.T)
    m.cost_usd_per_day = pyo.Expression(expr=expr)
    m.cost = pyo.Objective(expr=m.cost_usd_per_day, sense=pyo.minimize)
