"""The extensive stochastic MILP: the SoC recursion of every (block, scenario) written out
algebraically with charging as continuous recourse (formulations/extensive.md).

The first stage is the same one-hot option choice as the menu (``w[b,o]``); energies and
charge caps are linear in ``w``. :func:`build_model` calls :func:`add_block_options`,
:func:`add_soc_recursion`, :func:`~wrbus_opt.optimise.model.risk_rows.add_risk_target`, the siting block
(optional) and :func:`~wrbus_opt.optimise.model.cost.add_cost`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np
import pyomo.environ as pyo

from wrbus_opt.errors import InputError
from wrbus_opt.optimise.menu import Menu, ModelOptions
from wrbus_opt.optimise.model.cost import add_cost, add_min_risk_objective
from wrbus_opt.optimise.model.menu_model import add_block_options, add_menu_chargers, risk_groups
from wrbus_opt.optimise.model.risk_rows import add_risk_target


@dataclass(frozen=True)
class OptionEnergies:
    """Per option and scenario, the energies the kernel's recursion consumes.

    Attributes
    ----------
    n_trips : numpy.ndarray
        ``(B,)`` int trips per block.
    trip_kwh : numpy.ndarray
        ``(N, P, S)`` float64 [kWh], energy of the block's trip at position ``p`` under option
        ``o`` (the trip-level draws, formulations/trips.md); 0 past the end.
    lay_kwh : numpy.ndarray
        ``(N, P, S)`` float64 [kWh], electric energy drawn in the layover after trip ``p``.
    charge_kwh : numpy.ndarray
        ``(N, P)`` float64 [kWh], the kernel's :class:`ChargePlan` energy of that layover
        under option ``o`` (0 without charging or outside the option's terminal subset).
    battery_kwh, soc_min, soc_max : float
        ``C_bat`` [kWh], ``s_min``, ``s_max`` [1].
    soc_start : numpy.ndarray or None
        ``(B,)`` [1] SoC each block leaves the depot at
        (:func:`~wrbus_opt.simulate.depot.depot_start_soc`); None: ``s_max`` for every block.
    """

    n_trips: np.ndarray
    trip_kwh: np.ndarray
    lay_kwh: np.ndarray
    charge_kwh: np.ndarray
    battery_kwh: float
    soc_min: float
    soc_max: float
    soc_start: np.ndarray | None = None

    def start_soc(self, b: int) -> float:
        """Block ``b``'s SoC at pull-out [1]."""
        return self.soc_max if self.soc_start is None else float(self.soc_start[b])

    def __post_init__(self) -> None:
        if self.trip_kwh.shape != self.lay_kwh.shape or self.trip_kwh.ndim != 3:
            raise InputError("energies", "trip_kwh/lay_kwh", "expected equal (N, P, S) shapes")
        if self.charge_kwh.shape != self.trip_kwh.shape[:2]:
            raise InputError("energies", "charge_kwh", "expected shape (N, P)")


@dataclass(frozen=True)
class PairBounds:
    """Presolve of every (block, scenario) pair (extensive.md, big-M derivation).

    Attributes
    ----------
    soc_low : numpy.ndarray
        ``(B, P, S)`` [1] lower bound ``L[b,p,s]`` on the SoC at the end of trip ``p``: the
        worst option with no charging.
    status : numpy.ndarray
        ``(B, S)`` int: 0 cannot fail (``L >= s_min`` at every trip end), 1 fails under every
        option (the kernel's ``fail`` row), 2 decided by the MILP.
    """

    soc_low: np.ndarray
    status: np.ndarray


def pair_bounds(menu: Menu, en: OptionEnergies) -> PairBounds:
    """``L[b,p,s] = s0_b - max_o (sum_{q<=p} E_trip + sum_{q<p} E_lay) / C`` and pair status."""
    n_b, n_s = menu.n_blocks, menu.n_scenarios
    p_max = en.trip_kwh.shape[1]
    low = np.full((n_b, p_max, n_s), np.inf)
    status = np.zeros((n_b, n_s), dtype=np.int64)
    fail = np.asarray(menu.fail, dtype=bool)
    for b in range(n_b):
        opts = menu.block_options(b)
        n_p = int(en.n_trips[b])
        drain = np.cumsum(en.trip_kwh[opts, :n_p], axis=1)
        drain[:, 1:] += np.cumsum(en.lay_kwh[opts, : n_p - 1], axis=1)
        low[b, :n_p] = en.start_soc(b) - drain.max(axis=0) / en.battery_kwh
        can_fail = (low[b, :n_p] < en.soc_min).any(axis=0)
        always = fail[opts].all(axis=0)
        status[b] = np.where(always, 1, np.where(can_fail, 2, 0))
    return PairBounds(low, status)


def add_soc_recursion(
    m: pyo.ConcreteModel, menu: Menu, en: OptionEnergies, bounds: PairBounds
) -> dict[tuple[int, int], object]:
    """Variables ``soc[b,p,s]``, ``g[b,p,s]``, ``z[b,s]``; rows ``soc_recursion``,
    ``charge_cap``, ``fail_trip_end`` (extensive.md). Returns the failure indicators for the
    risk rows (``z`` for decided pairs, constants 0/1 for presolved pairs).

    Notes
    -----
    Paper eq. soc with the ``min(s_max, .)`` written as ``soc <= s_max`` plus a free charge
    amount ``0 <= g <= cap``: charging more never lowers a later SoC, so the feasible set of
    ``z`` equals the kernel's greedy ``min`` recursion. ``fail_trip_end`` has
    ``M[b,p,s] = s_min - L[b,p,s]`` and is written only where ``L < s_min``.
    """
    cap_kwh = en.battery_kwh
    s_min, s_max = en.soc_min, en.soc_max
    live = [(b, s) for b in range(menu.n_blocks) for s in range(menu.n_scenarios)
            if bounds.status[b, s] == 2]  # fmt: skip
    out: dict[tuple[int, int], object] = {}
    for b, s in zip(*np.nonzero(bounds.status == 1), strict=True):
        out[(int(b), int(s))] = 1
    fail_rows, soc_idx, g_idx = [], [], []
    last_row: dict[tuple[int, int], int] = {}
    for b, s in live:
        n_p = int(en.n_trips[b])
        ps = [p for p in range(n_p) if bounds.soc_low[b, p, s] < s_min]
        last_row[(b, s)] = ps[-1]
        fail_rows += [(b, p, s) for p in ps]
        soc_idx += [(b, p, s) for p in range(1, ps[-1] + 1)]
        opts = menu.block_options(b)
        g_idx += [(b, p, s) for p in range(ps[-1]) if en.charge_kwh[opts, p].max() > 0]
    m.Z = pyo.Set(dimen=2, initialize=live)
    m.z = pyo.Var(m.Z, domain=pyo.Binary)
    m.SOC = pyo.Set(dimen=3, initialize=soc_idx)
    m.soc = pyo.Var(m.SOC, bounds=(None, s_max))
    m.G = pyo.Set(dimen=3, initialize=g_idx)
    m.charged_kwh = pyo.Var(m.G, domain=pyo.NonNegativeReals)
    opts_of = {b: [int(o) for o in menu.block_options(b)] for b in range(menu.n_blocks)}
    g_set = set(g_idx)

    def lin(b: int, coef: np.ndarray) -> Any:
        return sum(float(coef[o]) * m.x[b, o] for o in opts_of[b] if coef[o] != 0.0)

    def soc_start(b: int, p: int, s: int) -> Any:
        return en.start_soc(b) if p == 0 else m.soc[b, p, s]

    def soc_end(b: int, p: int, s: int) -> Any:
        return soc_start(b, p, s) - lin(b, en.trip_kwh[:, p, s] / cap_kwh)

    def recursion(_m: pyo.ConcreteModel, b: int, p: int, s: int) -> object:
        charge = m.charged_kwh[b, p - 1, s] / cap_kwh if (b, p - 1, s) in g_set else 0.0
        return (
            m.soc[b, p, s]
            == soc_end(b, p - 1, s) - lin(b, en.lay_kwh[:, p - 1, s] / cap_kwh) + charge
        )

    m.soc_recursion = pyo.Constraint(m.SOC, rule=recursion)
    m.charge_cap = pyo.Constraint(
        m.G, rule=lambda _m, b, p, s: _m.charged_kwh[b, p, s] <= lin(b, en.charge_kwh[:, p])
    )
    big_m = {(b, p, s): s_min - float(bounds.soc_low[b, p, s]) for (b, p, s) in fail_rows}
    m.FAIL = pyo.Set(dimen=3, initialize=fail_rows)
    m.fail_trip_end = pyo.Constraint(
        m.FAIL,
        rule=lambda _m, b, p, s: soc_end(b, p, s) >= s_min - big_m[b, p, s] * _m.z[b, s],
    )
    for b, s in live:
        out[(b, s)] = m.z[b, s]
    return out


def build_model(menu: Menu, en: OptionEnergies, opts: ModelOptions) -> pyo.ConcreteModel:
    """The extensive MILP (extensive.md)."""
    m = pyo.ConcreteModel(name="wrbus_extensive")
    add_block_options(m, menu)
    bounds = pair_bounds(menu, en)
    fail = add_soc_recursion(m, menu, en, bounds)
    add_risk_target(m, fail, menu.weights, menu.n_blocks,
                    dataclasses.replace(opts, mutable_alpha=False), risk_groups(menu, opts))
    if opts.site_chargers:
        add_menu_chargers(m, menu)
    add_cost(m, np.asarray(menu.cost_usd_per_day, float))
    if opts.min_risk:
        add_min_risk_objective(m)
    return m
