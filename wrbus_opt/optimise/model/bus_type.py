"""The fleet-wide bus type rows (formulations/menu.md, "Bus types"; ``--one-bus-type``)."""

from __future__ import annotations

import numpy as np
import pyomo.environ as pyo

from wrbus_opt.optimise.menu import Menu


def add_one_bus_type(m: pyo.ConcreteModel, menu: Menu) -> None:
    """One bus type for the whole fleet (``--one-bus-type``; menu.md eq. one_bus_type):
    set ``BT``, binaries ``use_type[t]``, rows ``one_bus_type``: ``sum_t use_type[t] = 1``
    and ``type_option[b, t]``: ``sum_{o in O_b, type(o) = t} x[b,o] <= use_type[t]``."""
    if menu.bus_type is None:
        raise ValueError("add_one_bus_type needs a menu over bus types")
    x = m.x
    typ = np.asarray(menu.bus_type, dtype=np.int64)
    n_t = len(menu.bus_type_ids)
    m.BT = pyo.RangeSet(0, n_t - 1)
    m.use_type = pyo.Var(m.BT, domain=pyo.Binary)
    m.one_bus_type = pyo.Constraint(expr=sum(m.use_type[t] for t in m.BT) == 1)
    by: dict[tuple[int, int], list[int]] = {}
    for o, b in enumerate(np.asarray(menu.option_block)):
        by.setdefault((int(b), int(typ[o])), []).append(o)
    m.BTO = pyo.Set(dimen=2, initialize=sorted(by), ordered=True)
    m.type_option = pyo.Constraint(
        m.BTO, rule=lambda _m, b, t: sum(x[b, o] for o in by[(b, t)]) <= _m.use_type[t]
    )
