"""Clique rows vs a brute-force time sweep of charger occupancy."""

from __future__ import annotations

import numpy as np
import pytest

from wrbus_opt.optimise.model.chargers import terminal_cliques
from wrbus_opt.simulate.occupancy import interval_cliques


def test_interval_cliques_by_hand() -> None:
    # [0,10) [5,15) [12,20) [15,16): half-open, so [5,15) and [15,16) do not meet
    cl = interval_cliques(np.array([0, 5, 12, 15.0]), np.array([10, 15, 20, 16.0]))
    assert cl == [(0, 1), (1, 2), (2, 3)]


@pytest.mark.parametrize("seed", range(5))
def test_cliques_cover_every_instant(seed: int) -> None:
    rng = np.random.default_rng(seed)
    a = rng.uniform(0, 100, 25)
    z = a + rng.uniform(1, 30, 25)
    cl = interval_cliques(a, z)
    grid = np.linspace(0, 140, 2801)
    for tau in grid:  # every instant's cover set lies inside some maximal clique
        cover = set(np.nonzero((a <= tau) & (tau < z))[0].tolist())
        assert any(cover <= set(c) for c in cl)
    for c in cl:  # and every clique is an instant's cover set (Helly)
        assert max(a[list(c)]) < min(z[list(c)])


def test_terminal_cliques_dedupe_options() -> None:
    # option 0 has two intervals at terminal 0; option 1 overlaps the second one only
    opt = np.array([0, 0, 1])
    term = np.array([0, 0, 0])
    cl = terminal_cliques(opt, term, np.array([0, 50, 60.0]), np.array([10, 70, 80.0]), 1)
    assert cl == {0: [(0, 1)]}


def _networkx_cliques(a: np.ndarray, z: np.ndarray) -> list[tuple[int, ...]]:
    """Reference: the interval graph built pairwise, maximal cliques by networkx."""
    import networkx as nx

    keep = [i for i in range(len(a)) if z[i] > a[i]]
    g = nx.Graph()
    g.add_nodes_from(keep)
    g.add_edges_from((i, j) for i in keep for j in keep if i < j and a[i] < z[j] and a[j] < z[i])
    return sorted(tuple(sorted(c)) for c in nx.find_cliques(g))


@pytest.mark.parametrize("seed", range(20))
def test_sweep_cliques_equal_networkx(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 40))
    a = rng.integers(0, 30, n).astype(float)  # integer ends: many touching intervals
    z = a + rng.integers(0, 8, n)  # some empty intervals (ignored)
    assert interval_cliques(a, z) == _networkx_cliques(a, z)
