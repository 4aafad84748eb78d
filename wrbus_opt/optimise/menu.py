"""The menu: pre-scored block options, the data of the menu formulation (formulations/menu.md).

:class:`Menu` is pure data (no Pyomo): every block's enumerated options, the simulator kernel's
failure indicator of every (option, scenario) and the option costs; :class:`ModelOptions` says
which blocks a model gets. The Pyomo model is built by
:func:`wrbus_opt.optimise.model.menu_model.build_model` (:mod:`wrbus_opt.optimise.model`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from wrbus_opt.cost import CostRates
from wrbus_opt.errors import InputError
from wrbus_opt.simulate.risk import RiskSpec


@dataclass(frozen=True)
class Menu:
    """Enumerated, kernel-scored options of every block.

    Attributes
    ----------
    block_ids : tuple of str
        ``(B,)``.
    option_block : numpy.ndarray
        ``(N,)`` int, block index of option ``o`` (options of a block are contiguous).
    opportunity_charging, heater : numpy.ndarray
        ``(N,)`` bool.
    buffer : numpy.ndarray
        ``(N,)`` float [1], buffer level.
    option_terminals : tuple of tuple of int
        ``(N,)`` terminal indices the option charges at (all its eligible layover terminals
        without siting; a subset with siting; empty without charging).
    fail : numpy.ndarray
        ``(N, S)`` bool, the kernel's failure indicator (eq. fail_prob) of the option's block.
    fuel_l : numpy.ndarray
        ``(N,)`` float [L], expected heater fuel (weighted over scenarios).
    cost_usd_per_day : numpy.ndarray
        ``(N,)`` float [USD/day], option cost ``c_o`` (cost.md).
    weights : numpy.ndarray
        ``(S,)`` float, scenario probabilities ``p_s`` (sum 1).
    day_index : numpy.ndarray
        ``(S,)`` int, cold-wave day of each scenario.
    terminal_ids : tuple of str
        ``(T,)``.
    interval_option, interval_terminal : numpy.ndarray
        ``(M,)`` int, charger-occupancy intervals: option and terminal.
    interval_start_s, interval_end_s : numpy.ndarray
        ``(M,)`` float [s], half-open occupancy interval of that charging layover.
    site_usd_per_day, charger_usd_per_day : float
        Dailyised capital of a site and of a charger [USD/day].
    max_chargers_per_site : int or None
        Optional cap on chargers per terminal (None: the largest clique's block count). Not a
        row of the parameter catalogue (``wrbus_opt/parameters.csv``): a menu built from an
        instance has None; a caller may set it (``dataclasses.replace``).
    scenario_group : numpy.ndarray or None
        ``(S,)`` int, the winter (group) of each scenario, indexing ``group_labels``.
    group_labels : tuple of str
        Winter labels (``"2018-19"``) of the groups.
    cost_rates : CostRates or None
        The unit costs the options were priced with (a plan's ``cost_breakdown``); None for
        hand-built menus.
    bus_type : numpy.ndarray or None
        ``(N,)`` int, the option's bus type (index into ``bus_type_ids``; ``--bus-types``,
        :mod:`wrbus_opt.optimise.bus_type_menu`); None: every option is the instance's own
        type.
    bus_type_ids : tuple of str
        ``(T,)`` catalogue ids of the types (the first is the reference type).
    bus_type_usd_per_day : numpy.ndarray or None
        ``(T,)`` [USD/day] dailyised capital premium of one bus of each type (in ``c_o``).
    one_bus_type : bool
        The menu's plans buy one type for the whole fleet (``--one-bus-type``): the model
        gets :func:`~wrbus_opt.optimise.model.bus_type.add_one_bus_type`.
    """

    block_ids: tuple[str, ...]
    option_block: np.ndarray
    opportunity_charging: np.ndarray
    heater: np.ndarray
    buffer: np.ndarray
    option_terminals: tuple[tuple[int, ...], ...]
    fail: np.ndarray
    fuel_l: np.ndarray
    cost_usd_per_day: np.ndarray
    weights: np.ndarray
    day_index: np.ndarray
    terminal_ids: tuple[str, ...] = ()
    interval_option: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    interval_terminal: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    interval_start_s: np.ndarray = field(default_factory=lambda: np.zeros(0))
    interval_end_s: np.ndarray = field(default_factory=lambda: np.zeros(0))
    site_usd_per_day: float = 0.0
    charger_usd_per_day: float = 0.0
    max_chargers_per_site: int | None = None
    scenario_group: np.ndarray | None = None
    group_labels: tuple[str, ...] = ()
    cost_rates: CostRates | None = None
    bus_type: np.ndarray | None = None
    bus_type_ids: tuple[str, ...] = ()
    bus_type_usd_per_day: np.ndarray | None = None
    one_bus_type: bool = False

    def __post_init__(self) -> None:
        n = len(self.option_block)
        for name in ("opportunity_charging", "heater", "buffer", "fuel_l", "cost_usd_per_day"):
            if np.shape(getattr(self, name)) != (n,):
                raise InputError("menu", name, f"expected shape ({n},)")
        if np.ndim(self.fail) != 2 or np.shape(self.fail)[0] != n:
            raise InputError("menu", "fail", f"expected shape ({n}, S)")
        if np.shape(self.weights) != (np.shape(self.fail)[1],):
            raise InputError("menu", "weights", "expected one weight per scenario")
        if len(self.option_terminals) != n:
            raise InputError("menu", "option_terminals", f"expected {n} entries")
        counts = np.bincount(np.asarray(self.option_block), minlength=len(self.block_ids))
        if len(counts) != len(self.block_ids) or np.any(counts == 0):
            raise InputError("menu", "option_block", "every block needs at least one option")
        if self.bus_type is not None and np.shape(self.bus_type) != (n,):
            raise InputError("menu", "bus_type", f"expected shape ({n},)")

    @property
    def n_blocks(self) -> int:
        return len(self.block_ids)

    @property
    def n_scenarios(self) -> int:
        return int(np.shape(self.fail)[1])

    def block_options(self, b: int) -> np.ndarray:
        """Global option indices of block ``b``."""
        return np.nonzero(np.asarray(self.option_block) == b)[0]

    def options_frame(self) -> pd.DataFrame:
        """One row per option: block_id, option, opportunity_charging, heater, buffer,
        terminals, failure_probability, fuel_l, cost_usd_per_day (and bus_type over types)."""
        frame = pd.DataFrame(
            {
                "block_id": [self.block_ids[b] for b in self.option_block],
                "option": np.arange(len(self.option_block)),
                "opportunity_charging": np.asarray(self.opportunity_charging, bool),
                "heater": np.asarray(self.heater, bool),
                "buffer": np.asarray(self.buffer, float),
                "terminals": [
                    ";".join(self.terminal_ids[t] for t in ts) for ts in self.option_terminals
                ],
                "failure_probability": np.asarray(self.fail, float) @ np.asarray(self.weights),
                "fuel_l": np.asarray(self.fuel_l, float),
                "cost_usd_per_day": np.asarray(self.cost_usd_per_day, float),
            }
        )
        if self.bus_type is not None:
            frame["bus_type"] = [self.bus_type_ids[t] for t in np.asarray(self.bus_type)]
        return frame


@dataclass(frozen=True)
class ModelOptions:
    """What :func:`~wrbus_opt.optimise.model.menu_model.build_model` builds.

    Attributes
    ----------
    risk : RiskSpec
    site_chargers : bool
        Add the terminal siting and charger-count block.
    min_risk : bool
        Minimise the risk measure instead of cost (used to report the best achievable risk).
    robust : bool
        Write the risk rows once per winter group (``menu.scenario_group``; risk.md, "Robust
        over winters").
    mutable_alpha : bool
        The rows' ``alpha`` is the mutable Param ``risk_alpha`` (:func:`~wrbus_opt.optimise.
        risk.risk_rhs`): the same model re-solves at another alpha by changing its value
        (:mod:`wrbus_opt.optimise.persistent`). Not with the strengthened joint rows, whose
        quantile bounds depend on alpha.
    """

    risk: RiskSpec
    site_chargers: bool = False
    min_risk: bool = False
    robust: bool = False
    one_bus_type: bool = False
    """One bus type for the whole fleet (:func:`~wrbus_opt.optimise.bus_type_menu.
    add_one_bus_type`; needs a menu over bus types)."""
    mutable_alpha: bool = False
