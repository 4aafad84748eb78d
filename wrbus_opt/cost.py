"""Daily cost (paper eq. cost; formulations/cost.md), defined once for the optimiser and the
simulator.

Pure numbers, no Pyomo: :func:`cost_rates` dailyises the catalogue's capital, and
:func:`cost_terms_usd_per_day` splits eq. cost by term for any set of blocks (a menu's options,
or a plan's blocks). :func:`option_cost_usd_per_day` (the MILP's ``c_o``) and the simulator's
``daily_cost_usd`` are both sums of those terms.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from wrbus_opt.parameters import daily_capital_usd

if TYPE_CHECKING:
    from wrbus_opt.parameters import Parameters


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
    demand_usd_per_charger_day : float
        Demand charge of one sited charger [USD/day]: its peak ``opp_charger_kw`` times
        ``demand_charge_usd_per_kw_month``, 12 months over ``service_days_per_year``.
    """

    heater_usd_per_day: float
    fuel_usd_per_l: float
    opp_usd_per_block_day: float
    buffer_usd_per_hour: float
    site_usd_per_day: float
    charger_usd_per_day: float
    demand_usd_per_charger_day: float = 0.0


def cost_rates(params: Parameters) -> CostRates:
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
        demand_usd_per_charger_day=float(params.demand_charge_usd_per_kw_month)
        * float(params.opp_charger_kw) * 12.0 / days,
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
    t = cost_terms_usd_per_day(rates, heater, opportunity_charging, buffer, fuel_l, buffer_base_h)
    return t["cost_heater_usd"] + t["cost_fuel_usd"] + t["cost_opp_usd"] + t["cost_buffer_usd"]


COST_TERMS = ("cost_heater_usd", "cost_fuel_usd", "cost_opp_usd", "cost_buffer_usd")
"""Per-block terms of eq. cost, in the order they are summed."""


def cost_terms_usd_per_day(
    rates: CostRates,
    heater: np.ndarray,
    opportunity_charging: np.ndarray,
    buffer: np.ndarray,
    fuel_l: np.ndarray | float,
    buffer_base_h: np.ndarray,
) -> dict[str, np.ndarray]:
    """The terms of eq. cost per entry (option or block) [USD/day] (arrays broadcast).

    ``cost_heater_usd = u_ffh c_ffh,day``; ``cost_fuel_usd = c_fuel L_fuel``;
    ``cost_opp_usd = u_opp c_opp``; ``cost_buffer_usd = c_buf (b_buf - 1) H_b`` with ``H_b``
    the running hours a buffer lengthens (:func:`wrbus_opt.simulate.results.buffer_base_hours`).
    """
    return {
        "cost_heater_usd": np.asarray(heater, float) * rates.heater_usd_per_day,
        "cost_fuel_usd": rates.fuel_usd_per_l * np.asarray(fuel_l, float),
        "cost_opp_usd": np.asarray(opportunity_charging, float) * rates.opp_usd_per_block_day,
        "cost_buffer_usd": (np.asarray(buffer, float) - 1.0) * np.asarray(buffer_base_h, float)
        * rates.buffer_usd_per_hour,
    }  # fmt: skip


def siting_cost_usd_per_day(rates: CostRates, n_sites: int, n_chargers: int) -> float:
    """Dailyised capital of opened terminal sites and their chargers plus the chargers' demand
    charges [USD/day] (cost.md): ``n_sites c_site + n_chargers (c_chg + c_dem)``."""
    return (rates.site_usd_per_day * int(n_sites)
            + per_charger_usd_per_day(rates) * int(n_chargers))  # fmt: skip


COST_BREAKDOWN_KEYS = ("heaters", "fuel", "opportunity_charging", "buffers", "chargers", "sites",
                       "demand_charges", "bus_type_capital", "spares")  # fmt: skip
"""Components of ``plan.json`` ``cost_breakdown`` [USD/day]; they sum to the objective."""

SITING_KEYS = ("chargers", "sites", "demand_charges")
"""The components of :data:`COST_BREAKDOWN_KEYS` that are the siting terms
(:func:`siting_cost_usd_per_day`)."""


def cost_breakdown_usd_per_day(
    rates: CostRates, heater: np.ndarray, opportunity_charging: np.ndarray, fuel_l: np.ndarray,
    block_cost_usd_per_day: np.ndarray, n_sites: int, n_chargers: int,
    bus_type_usd_per_day: float = 0.0,
    spares_usd_per_day: float = 0.0,
) -> dict[str, float]:  # fmt: skip
    """A plan's daily cost by component (:data:`COST_BREAKDOWN_KEYS`) from its blocks' levers,
    expected fuel [L] and ``c_o`` [USD/day] and its sited terminals: heaters, fuel and
    opportunity charging priced term by term (:func:`cost_terms_usd_per_day`), buffers the
    rest of ``c_o`` after the blocks' bus-type premiums ``bus_type_usd_per_day`` (their base
    hours are the timetable's), chargers, sites and demand charges from the siting terms of
    :func:`siting_cost_usd_per_day`; ``bus_type_capital`` the premiums (``--bus-types``);
    ``spares`` the spare buses' daily cost (formulations/spares.md)."""
    heaters = float(np.sum(np.asarray(heater, float)) * rates.heater_usd_per_day)
    fuel = float(rates.fuel_usd_per_l * np.sum(np.asarray(fuel_l, float)))
    opp = float(np.sum(np.asarray(opportunity_charging, float)) * rates.opp_usd_per_block_day)
    blocks = float(np.sum(np.asarray(block_cost_usd_per_day, float)))
    return {
        "heaters": heaters, "fuel": fuel, "opportunity_charging": opp,
        "buffers": _clean(blocks - heaters - fuel - opp - float(bus_type_usd_per_day), blocks),
        "chargers": rates.charger_usd_per_day * int(n_chargers),
        "sites": rates.site_usd_per_day * int(n_sites),
        "demand_charges": rates.demand_usd_per_charger_day * int(n_chargers),
        "bus_type_capital": float(bus_type_usd_per_day),
        "spares": float(spares_usd_per_day),
    }  # fmt: skip


def _clean(rest: float, scale: float) -> float:
    """A remainder of sums as 0 where it is rounding (relative 1e-12) or negative."""
    return 0.0 if rest <= 1e-12 * max(abs(scale), 1.0) else float(rest)


def per_charger_usd_per_day(rates: CostRates) -> float:
    """What one sited charger costs a day [USD/day]: capital plus demand charge (the MILP's
    per-charger coefficient)."""
    return rates.charger_usd_per_day + rates.demand_usd_per_charger_day
