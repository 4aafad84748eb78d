"""Terminal siting and charger-count rows (formulations/chargers.md).

A charging option ``o`` of block ``b`` occupies a charger at terminal ``t`` during each of its
eligible layovers there: the half-open interval ``[start, end)`` of the layover under the
option's buffer level (the timetable slides later by the earlier layovers' extensions; see
:func:`wrbus_opt.simulate.options.option_intervals`). Occupancy at time ``tau`` is
``sum_o x[o] 1(tau in some interval of o at t)``; its maximum over ``tau`` is attained on a
maximal clique of the interval graph (pairwise-overlapping intervals share a point, Helly), so
one row per maximal clique is exact: no more and no fewer plans than "at every instant, the
buses charging at ``t`` do not exceed its chargers".
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pyomo.environ as pyo

from wrbus_opt.simulate.occupancy import interval_cliques

SITED_HIGHS_OPTIONS: dict[str, object] = {
    "mip_heuristic_run_rins": False,
    "mip_heuristic_run_rens": False,
}
"""HiGHS options added to the profile's when the model sites chargers (chargers.md, "Solve
time"): the RINS and RENS sub-MIP heuristics off. On the sited Durham menu at alpha 0.1 they
spent ~half of the branch and bound in nested sub-MIPs at every root restart; off, HiGHS CPU
time fell 12.3 -> 8.4 s (profile seed), 14.6 -> 11.1 and 15.0 -> 12.7 s (seeds 1, 2), 12.3 ->
9.2 s at alpha 0.05, unchanged at 0.2 (3.2 s). Same proven optimum (the gap is the profile's);
only the search order changes."""


def site_highs_options(m: pyo.ConcreteModel) -> dict[str, object]:
    """:data:`SITED_HIGHS_OPTIONS` when ``m`` has the siting block (``m.chargers``), else ``{}``."""
    return dict(SITED_HIGHS_OPTIONS) if hasattr(m, "chargers") else {}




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
        out[t] = _maximal_sets(opts)
    return out


def _maximal_sets(sets: set[tuple[int, ...]]) -> list[tuple[int, ...]]:
    """The sets not contained in another (dominated rows dropped), sorted. A set can only be
    contained in a larger one sharing its first element, so each is compared with those."""
    by_size = sorted(sets, key=len, reverse=True)
    kept: list[frozenset[int]] = []
    containing: dict[int, list[frozenset[int]]] = {}
    out: list[tuple[int, ...]] = []
    for c in by_size:
        fc = frozenset(c)
        if c and any(fc <= k for k in containing.get(c[0], ())):
            continue
        kept.append(fc)
        for o in c:
            containing.setdefault(o, []).append(fc)
        out.append(c)
    return sorted(out)


def add_terminal_chargers(
    m: pyo.ConcreteModel,
    option_block: np.ndarray,
    option_terminals: Sequence[tuple[int, ...]],
    cliques: dict[int, list[tuple[int, ...]]],
    max_chargers: np.ndarray,
    site_usd_per_day: float,
    charger_usd_per_day: float,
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
    x = m.x  # the option choice (menu_model.add_block_options)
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
