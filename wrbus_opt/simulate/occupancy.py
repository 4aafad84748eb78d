"""Charger occupancy: which charging intervals overlap in time (formulations/chargers.md:
the cliques `K_t`). The MILP's per-terminal clique rows and the simulator's spare dispatch both read
the maximal cliques of one interval graph, computed here once.
"""

from __future__ import annotations

import numpy as np


def interval_cliques(starts_s: np.ndarray, ends_s: np.ndarray) -> list[tuple[int, ...]]:
    """Maximal cliques of the half-open interval graph, as sorted tuples of interval indices.

    Parameters
    ----------
    starts_s, ends_s : numpy.ndarray
        ``(n,)`` [s] interval bounds, ``[start, end)``; empty intervals are ignored.

    Notes
    -----
    Edges: ``a.start < b.end and b.start < a.end``. A sweep over the start and end events
    (ends before starts at equal times: half-open intervals touching at a point do not
    overlap) emits the active set at every end that follows a start: exactly the maximal
    cliques of an interval graph (each is the cover set of an instant, at most ``n`` of
    them), in ``O(n log n + total clique size)``.
    """
    starts_s = np.asarray(starts_s, dtype=float)
    ends_s = np.asarray(ends_s, dtype=float)
    keep = np.nonzero(ends_s > starts_s)[0]
    times = np.concatenate([ends_s[keep], starts_s[keep]])
    kinds = np.concatenate([np.zeros(len(keep), np.int8), np.ones(len(keep), np.int8)])
    idx = np.concatenate([keep, keep])
    order = np.lexsort((idx, kinds, times))
    active: set[int] = set()
    grown = False
    out: list[tuple[int, ...]] = []
    for e in order:
        i = int(idx[e])
        if kinds[e] == 1:
            active.add(i)
            grown = True
        else:
            if grown:
                out.append(tuple(sorted(active)))
                grown = False
            active.discard(i)
    return sorted(out)
