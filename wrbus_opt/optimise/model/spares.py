"""Spare buses in the menu MILP (formulations/spares.md).

First stage: ``spares[l]`` integer spare buses stationed at location ``l`` (dailyised vehicle
capital plus the standby driver's hours, :func:`spare_usd_per_day`). Second stage, per
scenario: ``rescue[i]`` binary for every rescue candidate ``i = (o, s, l)`` of
:class:`~wrbus_opt.simulate.spare_dispatch.RescueTable` (option ``o`` fails in ``s`` and a
spare at ``l`` can finish it), ``rescue_one[o, s]``: at most one rescue, and only of the
chosen option; ``spare_capacity[l, s, c]``: the rescues of every maximal clique ``c`` of
overlapping busy intervals at ``l`` in ``s`` use at most ``spares[l]`` spares. A rescued
block does not count as failed: ``f[b, s] = sum_o fail[o, s] x[b, o] - sum_(i of b, s)
rescue[i]`` in every risk measure. With ``spares`` fixed at 0 the model is the menu model, so
adding the lever never raises the optimum.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import pyomo.environ as pyo

from wrbus_opt.optimise.menu import Menu, ModelOptions
from wrbus_opt.optimise.model.menu_model import (
    add_block_options,
    add_menu_chargers,
    failure_expressions,
    risk_groups,
)
from wrbus_opt.optimise.model.risk_rows import add_risk_target
from wrbus_opt.parameters import daily_capital_usd
from wrbus_opt.simulate.occupancy import interval_cliques
from wrbus_opt.simulate.risk import RISK_RHS_TOL
from wrbus_opt.simulate.spare_dispatch import RescueTable

if TYPE_CHECKING:
    from wrbus_opt.parameters import Parameters


def spare_usd_per_day(params: Parameters) -> float:
    """What one spare costs a day [USD/day]: its capital annuitised over
    ``spare_bus_lifetime_years`` and ``service_days_per_year``, plus
    ``spare_driver_hours_per_day x driver_usd_per_h``."""
    cap = daily_capital_usd(params.spare_bus_capital_usd, params.discount_rate,
                            params.spare_bus_lifetime_years, params.service_days_per_year)  # fmt: skip
    return float(cap + float(params.spare_driver_hours_per_day) * float(params.driver_usd_per_h))


@dataclass(frozen=True, eq=False)
class SpareInputs:
    """What the spare lever adds to a menu.

    Attributes
    ----------
    rescues : RescueTable
        Option-keyed rescue candidates on the menu's scenario columns.
    usd_per_day : float
        Daily cost of one spare [USD/day] (:func:`spare_usd_per_day`).
    locations : tuple of int or None
        Terminal indices where spares may be stationed (None: every location of a candidate).
    """

    rescues: RescueTable
    usd_per_day: float
    locations: tuple[int, ...] | None = None

    def usable(self, menu: Menu) -> RescueTable:
        """The MILP's candidates: of each failing (option, scenario) pair, the one of the
        latest swap (latest ``start_s``; lowest location on ties) at an allowed location."""
        t = self.rescues
        fail = np.asarray(menu.fail, dtype=bool)
        ok = fail[t.key, t.scenario] if len(t) else np.zeros(0, dtype=bool)
        if self.locations is not None:
            ok &= np.isin(t.location, np.asarray(self.locations, dtype=np.int64))
        t = t.take(np.nonzero(ok)[0])
        if not len(t):
            return t
        order = np.lexsort((t.location, -t.start_s, t.scenario, t.key))
        t = t.take(order)
        first = np.ones(len(t), dtype=bool)
        first[1:] = (np.diff(t.key) != 0) | (np.diff(t.scenario) != 0)
        return t.take(np.nonzero(first)[0])

    def columns(self, cols: np.ndarray) -> SpareInputs:
        return SpareInputs(self.rescues.columns(cols), self.usd_per_day, self.locations)


def spare_cliques(t: RescueTable) -> list[tuple[int, int, tuple[int, ...]]]:
    """``(location, scenario, rows)``: maximal cliques of overlapping busy intervals of the
    candidates of each (location, scenario) with at least two rows (a single row needs only
    ``rescue[i] <= spares[l]``, written as a clique of one)."""
    out: list[tuple[int, int, tuple[int, ...]]] = []
    if not len(t):
        return out
    order = np.lexsort((t.scenario, t.location))
    loc, sc = t.location[order], t.scenario[order]
    cuts = np.nonzero((np.diff(loc) != 0) | (np.diff(sc) != 0))[0] + 1
    for idx in np.split(order, cuts):
        for c in interval_cliques(t.start_s[idx], t.end_s[idx]):
            out.append((int(t.location[idx[0]]), int(t.scenario[idx[0]]),
                        tuple(int(idx[i]) for i in c)))  # fmt: skip
    return out


def add_spare_buses(m: pyo.ConcreteModel, menu: Menu, rescues: RescueTable, usd_per_day: float,
                    var_name: str = "x", binary: bool = True,
                    max_total: int | None = None) -> None:  # fmt: skip
    """Set ``L``, ``RESCUE``; variables ``spares[l]`` (integer), ``rescue[i]`` (binary, or in
    ``[0, 1]`` when ``binary`` is False: integral at the optimum for the fleet-mean and joint
    measures, spares.md); rows ``rescue_one[o, s]``, ``spare_capacity[j]`` and, with
    ``max_total`` (``N_max``, :mod:`~wrbus_opt.optimise.spare_bound`), ``spare_total``;
    expression ``spare_cost_usd_per_day`` (spares.md). ``rescues``: :meth:`SpareInputs.usable`
    rows."""
    x = getattr(m, var_name)
    t = rescues
    cliques = spare_cliques(t)
    bound = {int(loc): 0 for loc in np.unique(t.location)}
    for loc, _, rows in cliques:  # never more spares than rescues at once
        bound[loc] = max(bound[loc], len({int(t.key[i]) for i in rows}))
    if max_total is not None:
        bound = {lo: min(n, int(max_total)) for lo, n in bound.items()}
    m.L = pyo.Set(initialize=sorted(bound))
    m.spares = pyo.Var(m.L, domain=pyo.NonNegativeIntegers, bounds=lambda _m, lo: (0, bound[lo]))
    m.RESCUE = pyo.RangeSet(0, len(t) - 1) if len(t) else pyo.Set(initialize=[])
    m.rescue = pyo.Var(m.RESCUE, domain=pyo.Binary if binary else pyo.UnitInterval)
    pairs: dict[tuple[int, int], list[int]] = {}
    for i in range(len(t)):
        pairs.setdefault((int(t.key[i]), int(t.scenario[i])), []).append(i)
    ob = np.asarray(menu.option_block)
    m.rescue_one = pyo.Constraint(list(pairs), rule=lambda _m, o, s: (
        sum(_m.rescue[i] for i in pairs[(o, s)]) <= x[int(ob[o]), o]))  # fmt: skip
    m.spare_capacity = pyo.Constraint(range(len(cliques)), rule=lambda _m, j: (
        sum(_m.rescue[i] for i in cliques[j][2]) <= _m.spares[cliques[j][0]]))  # fmt: skip
    m.spare_usd_per_day = float(usd_per_day)
    total = sum(m.spares[lo] for lo in m.L)
    if max_total is not None and len(m.L):
        m.spare_total = pyo.Constraint(expr=total <= int(max_total))
    m.spare_cost_usd_per_day = pyo.Expression(expr=float(usd_per_day) * total)


def rescued_terms(m: pyo.ConcreteModel, menu: Menu, rescues: RescueTable
                  ) -> dict[tuple[int, int], Any]:  # fmt: skip
    """``(b, s) -> sum_(i of b, s) rescue[i]`` (a block's chosen option has its own rows)."""
    ob = np.asarray(menu.option_block)
    out: dict[tuple[int, int], Any] = {}
    for i in range(len(rescues)):
        key = (int(ob[int(rescues.key[i])]), int(rescues.scenario[i]))
        out[key] = out.get(key, 0) + m.rescue[i]
    return out


def spare_failure_expressions(m: pyo.ConcreteModel, menu: Menu, rescues: RescueTable
                              ) -> dict[tuple[int, int], Any]:  # fmt: skip
    """``f[b, s]`` of menu.md eq. fail_menu minus the block's rescues in ``s``."""
    f = failure_expressions(m, menu)
    for key, r in rescued_terms(m, menu, rescues).items():
        f[key] = f[key] - r
    return f


def add_spare_option_risk(m: pyo.ConcreteModel, menu: Menu, rescues: RescueTable,
                          opts: ModelOptions) -> None:  # fmt: skip
    """Fleet-mean / per-block rows ``risk_fleet_mean`` / ``risk_per_block[b]`` on the option
    probabilities ``pi_o`` minus the weighted rescues ``p_s rescue[i]`` (spares.md)."""
    p = np.asarray(menu.weights, dtype=float)
    prob = np.asarray(menu.fail, dtype=float) @ p
    ob = np.asarray(menu.option_block)
    n_b = menu.n_blocks
    if opts.min_risk:
        m.risk_level = pyo.Var(bounds=(0.0, 1.0))
        rhs: Any = m.risk_level
    else:
        rhs = opts.risk.alpha + RISK_RHS_TOL
    by_block: list[Any] = [0.0] * n_b
    for b, o in m.BO:
        by_block[b] = by_block[b] + float(prob[o]) * m.x[b, o]
    for i in range(len(rescues)):
        b = int(ob[int(rescues.key[i])])
        by_block[b] = by_block[b] - float(p[int(rescues.scenario[i])]) * m.rescue[i]
    if opts.risk.measure == "fleet-mean":
        m.risk_fleet_mean = pyo.Constraint(expr=sum(by_block) / n_b <= rhs)
    else:
        m.risk_per_block = pyo.Constraint(range(n_b), rule=lambda _m, b: by_block[b] <= rhs)


def build_spares_model(menu: Menu, spares: SpareInputs, opts: ModelOptions,
                       rescues: RescueTable | None = None,
                       max_total: int | None = None) -> pyo.ConcreteModel:  # fmt: skip
    """The menu MILP (menu.md) with the spare-bus block (spares.md). The joint measure uses
    the big-M rows (the strengthened rows' dominance and quantile bounds assume failure rows
    that rescues would change). ``rescues``: the model's candidates (default
    ``spares.usable(menu)``; the pruned ones of :mod:`~wrbus_opt.optimise.spare_dominance`);
    ``max_total``: the spare-count bound ``N_max`` (row ``spare_total``)."""
    from wrbus_opt.optimise.model.cost import add_cost, add_min_risk_objective

    rescues = spares.usable(menu) if rescues is None else rescues
    m = pyo.ConcreteModel(name="wrbus_menu_spares")
    add_block_options(m, menu)
    add_spare_buses(m, menu, rescues, spares.usd_per_day, "x",
                    binary=opts.risk.measure == "per-block", max_total=max_total)  # fmt: skip
    groups = risk_groups(menu, opts)
    if opts.risk.measure in ("fleet-mean", "per-block") and groups is None:
        add_spare_option_risk(m, menu, rescues, opts)
    else:
        add_risk_target(m, spare_failure_expressions(m, menu, rescues), menu.weights,
                        menu.n_blocks, dataclasses.replace(opts, mutable_alpha=False), groups,
                        None)  # fmt: skip
    if opts.site_chargers:
        add_menu_chargers(m, menu)
    if opts.one_bus_type or menu.one_bus_type:  # menu.md eq. one_bus_type
        from wrbus_opt.optimise.model.bus_type import add_one_bus_type

        add_one_bus_type(m, menu)
    add_cost(m, np.asarray(menu.cost_usd_per_day, float))
    if opts.min_risk:
        add_min_risk_objective(m)
    return m


def spare_counts(m: pyo.ConcreteModel) -> dict[int, int]:
    """``{location: spares}`` of a solved model (locations with at least one)."""
    out = {}
    for lo in m.L:
        n = int(round(pyo.value(m.spares[lo]) or 0))
        if n > 0:
            out[int(lo)] = n
    return out


def spare_records(counts: dict[int, int], terminal_ids: Sequence[str]) -> list[dict[str, Any]]:
    """plan.json ``spare_buses``: ``[{location, count}]`` sorted by location id."""
    return sorted(({"location": str(terminal_ids[lo]), "count": int(n)}
                   for lo, n in counts.items() if n > 0), key=lambda r: r["location"])  # fmt: skip


