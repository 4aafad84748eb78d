"""Terminal siting and charger-count rows (formulations/chargers.md).

A charging option ``o`` of block ``b`` occupies a charger at terminal ``t`` during each of its
eligible layovers there: the half-open interval ``[start, end)`` of the layover under the
option's buffer level (the timetable slides later by the earlier layovers' extensions; see
:func:`wrbus_opt.optimise.options.option_intervals`). Occupancy at time ``tau`` is
``sum_o x[o] 1(tau in some interval of o at t)``; its maximum over ``tau`` is attained on a
maximal clique of the interval graph (pairwise-overlapping intervals share a point, Helly), so
one row per maximal clique is exact: no more and no fewer plans than "at every instant, the
buses charging at ``t`` do not exceed its chargers".
"""

from __future__ import annotations

from collections.abc import Sequence

import networkx as nx
import numpy as np
import pyomo.environ as pyo


def interval_cliques(starts_s: np.ndarray, ends_s: np.ndarray) -> list[tuple[int, ...]]:
    """Maximal cliques of the half-open interval graph, as sorted tuples of interval indices.

    Parameters
    ----------
    starts_s, ends_s : numpy.ndarray
        ``(n,)`` [s] interval bounds, ``[start, end)``; empty intervals are ignored.

    Notes
    -----
    Edges: ``a.start < b.end and b.start < a.end``, found by a sort-and-sweep; cliques by
    :func:`networkx.find_cliques` (an interval graph is chordal, so there are at most ``n``).
    """
    starts_s = np.asarray(starts_s, dtype=float)
    ends_s = np.asarray(ends_s, dtype=float)
    keep = np.nonzero(ends_s > starts_s)[0]
    graph = nx.Graph()
    graph.add_nodes_from(int(i) for i in keep)
    order = keep[np.argsort(starts_s[keep], kind="stable")]
    active: list[int] = []
    for i in order:
        active = [j for j in active if ends_s[j] > starts_s[i]]
        graph.add_edges_from((int(i), int(j)) for j in active)
        active.append(int(i))
    return sorted(tuple(sorted(c)) for c in nx.find_cliques(graph))


def terminal_cliques(
    interval_option: np.ndarray,
    interval_terminal: np.ndarray,
    starts_s: np.ndarray,
    ends_s: np.ndarray,
    n_terminals: int,
) -> dict[int, list[tuple[int, ...]]]:
    """Per terminal, the maximal cliques as sorted tuples of *option* indices (deduplicated)."""
    out: dict[int, list[tuple[int, ...]]] = {}
    for t in range(n_terminals):
        idx = np.nonzero(np.asarray(interval_terminal) == t)[0]
        if idx.size == 0:
            continue
        cl = interval_cliques(np.asarray(starts_s)[idx], np.asarray(ends_s)[idx])
        opts = {tuple(sorted({int(interval_option[idx[i]]) for i in c})) for c in cl}
        # drop option sets contained in another (dominated rows)
        sets = sorted(opts, key=len, reverse=True)
        kept: list[tuple[int, ...]] = []
        for c in sets:
            if not any(set(c) <= set(k) for k in kept):
                kept.append(c)
        out[t] = sorted(kept)
    return out


def add_terminal_chargers(
    m: pyo.ConcreteModel,
    option_block: np.ndarray,
    option_terminals: Sequence[tuple[int, ...]],
    cliques: dict[int, list[tuple[int, ...]]],
    max_chargers: np.ndarray,
    site_usd_per_day: float,
    charger_usd_per_day: float,
    var_name: str = "x",
) -> None:
    """Sets ``T``; variables ``open[t]`` (binary), ``chargers[t]`` (integer); rows
    ``charger_site[t]``, ``option_site[b,o,t]``, ``charger_clique[t,c]`` (chargers.md).

    Parameters
    ----------
    option_terminals : Sequence
        Per option, the terminal indices it charges at (empty: no charging).
    cliques : dict
        :func:`terminal_cliques` output.
    max_chargers : numpy.ndarray
        ``(T,)`` int upper bound ``N_t`` on chargers at ``t``.
    """
    x = getattr(m, var_name)
    used = sorted({t for ts in option_terminals for t in ts})
    m.T = pyo.Set(initialize=used)
    m.site_usd_per_day = float(site_usd_per_day)
    m.charger_usd_per_day = float(charger_usd_per_day)
    m.open = pyo.Var(m.T, domain=pyo.Binary)
    m.chargers = pyo.Var(
        m.T, domain=pyo.NonNegativeIntegers, bounds=lambda _m, t: (0, int(max_chargers[t]))
    )
    m.charger_site = pyo.Constraint(
        m.T, rule=lambda _m, t: _m.chargers[t] <= int(max_chargers[t]) * _m.open[t]
    )
    pairs = [(int(option_block[o]), o, t) for o, ts in enumerate(option_terminals) for t in ts]
    m.option_site = pyo.Constraint(pairs, rule=lambda _m, b, o, t: x[b, o] <= _m.open[t])
    rows = [(t, c) for t in used for c in range(len(cliques.get(t, [])))]
    m.charger_clique = pyo.Constraint(
        rows,
        rule=lambda _m, t, c: (
            sum(x[int(option_block[o]), o] for o in cliques[t][c]) <= _m.chargers[t]
        ),
    )
