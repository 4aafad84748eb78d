"""Vehicle blocks inferred from a timetable: fewest vehicles, then least deadhead.

Many feeds publish no ``block_id``. ``wrbus instance build --infer-blocks`` then chains the
service day's trips into blocks with :func:`infer_blocks` (formulation:
``formulations/blocks.md``). Pure data in (:class:`TripEnds`, :class:`BlockingRules`), a
``trip_id -> block_id`` mapping out (:class:`InferredBlocks`); the build turns the blocks into
tables exactly as it does published ones (:mod:`wrbus_opt.data.gtfs_blocks`).

A connection ``i -> j`` (trip j run by the bus that ran trip i) is feasible when

    start_j - end_i >= min_layover_s + 3600 * deadhead_km(i, j) / deadhead_speed_kmh
    start_j - end_i <= max_wait_s

with ``deadhead_km = detour_factor * haversine(last stop of i, first stop of j)``, 0 when the
two stops are in one terminal (stops within ``terminal_radius_m``, grouped as the block tables
group layover stops: a deadhead leg is inserted only between terminals). Every block is a path of feasible connections; a schedule is a
set of vertex-disjoint paths covering every trip (a path cover of the connection DAG).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import networkx as nx
import numpy as np
import pandas as pd
import scipy.sparse as sp
from scipy.sparse.csgraph import min_weight_full_bipartite_matching

from wrbus_opt.data.gtfs_distance import haversine_km
from wrbus_opt.data.terminals import DEFAULT_TERMINAL_RADIUS_M, group_terminal_stops

if TYPE_CHECKING:
    from wrbus_opt.parameters import Parameters

#: Prefix of inferred block ids (``inferred-0001``, numbered by first departure).
BLOCK_PREFIX = "inferred-"

#: What :func:`infer_blocks` solves, for reports and provenance.
METHOD = (
    "fewest vehicles, then least deadhead km: min-cost path cover of the trip connection "
    "graph (weight per vehicle start + deadhead m), solved as a min-weight perfect bipartite "
    "matching (scipy LAPJVsp); networkx network_simplex on the split-node flow network gives "
    "the same optimum"
)


@dataclass(frozen=True)
class BlockingRules:
    """When one bus may run trip j after trip i (catalogue group ``blocking``).

    Attributes
    ----------
    min_layover_s : float [s]
        Least slack at trip j's first stop after the deadhead.
    max_wait_s : float [s]
        Longest gap ``start_j - end_i`` inside one block (a longer idle is a depot return).
    deadhead_speed_kmh : float [km/h]
        Mean deadhead speed.
    deadhead_detour_factor : float [-]
        Road distance over the great-circle distance of a deadhead.
    """

    min_layover_s: float
    max_wait_s: float
    deadhead_speed_kmh: float
    deadhead_detour_factor: float

    @classmethod
    def from_parameters(cls, params: Parameters) -> BlockingRules:
        """The rules of a catalogue :data:`~wrbus_opt.parameters.Parameters`."""
        return cls(
            min_layover_s=float(params.inferred_min_layover_s),
            max_wait_s=float(params.inferred_max_wait_s),
            deadhead_speed_kmh=float(params.deadhead_speed_kmh),
            deadhead_detour_factor=float(params.deadhead_detour_factor),
        )


def default_rules() -> BlockingRules:
    """The rules of the catalogue defaults (``wrbus_opt/parameters.csv``, group blocking)."""
    from wrbus_opt.parameters import make_parameters

    return BlockingRules.from_parameters(make_parameters())


@dataclass(frozen=True, eq=False)
class TripEnds:
    """Span and end points of the trips to chain (one entry per trip, any order).

    Attributes
    ----------
    trip_id : numpy.ndarray of str
    start_s, end_s : numpy.ndarray of int64 [s]
        First departure and last arrival, seconds after service-day midnight.
    first_place, last_place : numpy.ndarray of str
        Terminal (or stop) of the first and last stop: a connection between equal places has
        no deadhead.
    first_lat, first_lon, last_lat, last_lon : numpy.ndarray of float [deg]
        Coordinates of the first and last stop.
    """

    trip_id: np.ndarray
    start_s: np.ndarray
    end_s: np.ndarray
    first_place: np.ndarray
    last_place: np.ndarray
    first_lat: np.ndarray
    first_lon: np.ndarray
    last_lat: np.ndarray
    last_lon: np.ndarray

    def __len__(self) -> int:
        return int(len(self.trip_id))


@dataclass(frozen=True, eq=False)
class Connections:
    """The feasible connections kept as arcs: trip ``i[k]`` then trip ``j[k]``.

    Attributes
    ----------
    i, j : numpy.ndarray of int64
        Positions in :class:`TripEnds`.
    deadhead_m : numpy.ndarray of int64 [m]
        Deadhead distance of each connection, rounded to whole metres (the arc cost).
    """

    i: np.ndarray
    j: np.ndarray
    deadhead_m: np.ndarray

    def __len__(self) -> int:
        return int(len(self.i))


@dataclass(frozen=True, eq=False)
class InferredBlocks:
    """The blocking :func:`infer_blocks` found.

    Attributes
    ----------
    block_of : pandas.Series of str
        Block id per trip (index ``trip_id``), ids :data:`BLOCK_PREFIX` + a number in order
        of the block's first departure.
    n_blocks : int
        Blocks (vehicles) used: the fewest any feasible schedule can use.
    deadhead_km : float [km]
        Total deadhead of the chosen connections: the least among schedules with
        ``n_blocks`` blocks.
    n_connections : int
        Feasible connections considered (arcs of the flow network).
    vehicle_weight_m : int [m]
        Cost of one vehicle start in the flow objective (see :func:`vehicle_weight_m`).
    """

    block_of: pd.Series
    n_blocks: int
    deadhead_km: float
    n_connections: int
    vehicle_weight_m: int


def feasible_connections(trips: TripEnds, rules: BlockingRules) -> Connections:
    """Every feasible connection ``i -> j`` within the wait window (module docstring).

    Parameters
    ----------
    trips : TripEnds
    rules : BlockingRules

    Returns
    -------
    Connections

    Notes
    -----
    Trips are sorted by start; for trip i the candidates are the trips starting in
    ``[end_i + min_layover_s, end_i + max_wait_s]`` (two binary searches), so the arc set is
    ``O(n * w)`` for ``w`` trips starting within one wait window, not ``O(n^2)``. Only then is
    each candidate's deadhead time checked. The window is a rule of the schedule, not a
    heuristic: the optimum is exact for the rules.
    """
    start = np.asarray(trips.start_s, dtype=np.int64)
    end = np.asarray(trips.end_s, dtype=np.int64)
    order = np.argsort(start, kind="stable")
    sorted_start = start[order]
    lo = np.searchsorted(sorted_start, end + rules.min_layover_s, side="left")
    hi = np.searchsorted(sorted_start, end + rules.max_wait_s, side="right")
    counts = np.maximum(hi - lo, 0)
    i = np.repeat(np.arange(len(trips), dtype=np.int64), counts)
    first = np.cumsum(counts) - counts
    offsets = np.arange(int(counts.sum()), dtype=np.int64) - np.repeat(first, counts)
    j = order[np.repeat(lo, counts) + offsets]
    km = deadhead_km(trips, i, j, rules)
    keep = connection_slack_s(trips, i, j, km, rules) >= rules.min_layover_s
    return Connections(i[keep], j[keep], np.rint(km[keep] * 1000.0).astype(np.int64))


def deadhead_km(trips: TripEnds, i: np.ndarray, j: np.ndarray, rules: BlockingRules) -> np.ndarray:
    """Deadhead distance [km] from the last stop of trips ``i`` to the first stop of ``j``.

    ``deadhead_detour_factor * haversine``; 0 when both are the same place (terminal).
    """
    km = rules.deadhead_detour_factor * haversine_km(
        np.asarray(trips.last_lat)[i], np.asarray(trips.last_lon)[i],
        np.asarray(trips.first_lat)[j], np.asarray(trips.first_lon)[j],
    )  # fmt: skip
    same_place = np.asarray(trips.last_place)[i] == np.asarray(trips.first_place)[j]
    return np.where(same_place, 0.0, km)


def connection_slack_s(
    trips: TripEnds, i: np.ndarray, j: np.ndarray, km: np.ndarray, rules: BlockingRules
) -> np.ndarray:
    """Slack [s] at trip j's first stop when the bus of trip i deadheads ``km`` to it.

    ``start_j - end_i - 3600 km / deadhead_speed_kmh``; ``-inf`` where the gap
    ``start_j - end_i`` exceeds ``max_wait_s`` or ``i == j``. Connection i -> j is feasible
    when the slack is at least ``min_layover_s``.
    """
    gap = np.asarray(trips.start_s, np.int64)[j] - np.asarray(trips.end_s, np.int64)[i]
    slack = gap - 3600.0 * np.asarray(km, float) / rules.deadhead_speed_kmh
    return np.where((gap > rules.max_wait_s) | (np.asarray(i) == np.asarray(j)), -np.inf, slack)


def vehicle_weight_m(n_trips: int, max_deadhead_m: int) -> int:
    """Cost of one vehicle start [m of deadhead], large enough that vehicles dominate.

    Parameters
    ----------
    n_trips : int
    max_deadhead_m : int [m]
        Largest arc cost.

    Returns
    -------
    int
        ``n_trips * max_deadhead_m + 1``.

    Notes
    -----
    A schedule with k blocks uses ``n - k <= n - 1`` connections, so its deadhead D lies in
    ``[0, (n - 1) * c_max]``. With weight ``W > (n - 1) * c_max``, a schedule with k blocks
    costs ``k W + D_k < k W + W <= (k + 1) W + D_{k+1}``: every schedule with fewer blocks is
    cheaper, so minimising ``W k + D`` gives the fewest blocks first and, among those, the
    least deadhead. All costs are integers, so the comparison is exact.
    """
    return int(n_trips) * int(max_deadhead_m) + 1


def _flow_network(n: int, conn: Connections, weight: int) -> nx.DiGraph:
    """Split-node network: out-node ``i`` (supply 1), in-node ``n + j`` (demand 1), depot
    ``2n``; arcs ``i -> n + j`` (deadhead m), ``i -> depot`` (pull-in, 0) and
    ``depot -> n + j`` (pull-out, ``weight``)."""
    g = nx.DiGraph()
    depot = 2 * n
    g.add_nodes_from(range(n), demand=-1)
    g.add_nodes_from(range(n, 2 * n), demand=1)
    g.add_node(depot, demand=0)
    g.add_weighted_edges_from(
        zip(conn.i.tolist(), (conn.j + n).tolist(), conn.deadhead_m.tolist(), strict=True)
    )
    g.add_weighted_edges_from((i, depot, 0) for i in range(n))
    g.add_weighted_edges_from((depot, n + j, weight) for j in range(n))
    return g


def _successors_networkx(n: int, conn: Connections, weight: int) -> np.ndarray:
    _, flow = nx.network_simplex(_flow_network(n, conn, weight))
    succ = np.full(n, -1, dtype=np.int64)
    for i in range(n):
        for target, units in flow[i].items():
            if units and target < 2 * n:
                succ[i] = target - n
    return succ


def _doubled_matching_matrix(n: int, conn: Connections, weight: int) -> sp.csr_matrix:
    """Rows ``u_i`` (trip i ends, 0..n-1) and ``v'_j`` (n..2n-1); columns ``v_j`` (trip j
    starts) and ``u'_i``; edges ``u_i-v_j`` (connection, deadhead m), ``u_i-u'_i`` (pull-in,
    0), ``v'_j-v_j`` (pull-out, ``weight``), ``v'_j-u'_i`` per connection (0). Every edge
    carries +1 (a sparse matrix drops zeros; a perfect matching has 2n edges, so the
    optimum is unchanged)."""
    ar = np.arange(n, dtype=np.int64)
    rows = np.concatenate([conn.i, ar, n + ar, n + conn.j])
    cols = np.concatenate([conn.j, n + ar, ar, n + conn.i])
    cost = np.concatenate([conn.deadhead_m, np.zeros(n, np.int64), np.full(n, weight, np.int64),
                           np.zeros(len(conn), np.int64)]).astype(float) + 1.0  # fmt: skip
    return sp.csr_matrix((cost, (rows, cols)), shape=(2 * n, 2 * n))


def _successors_scipy(n: int, conn: Connections, weight: int) -> np.ndarray:
    row, col = min_weight_full_bipartite_matching(_doubled_matching_matrix(n, conn, weight))
    succ = np.full(n, -1, dtype=np.int64)
    link = (row < n) & (col < n)
    succ[row[link]] = col[link]
    return succ


#: Exact solvers of the same objective: ``scipy`` (default, LAPJVsp on the doubled bipartite
#: graph, C) and ``networkx`` (network simplex on the split-node flow network, pure Python;
#: Durham's 2,453 trips and 125k arcs: ~0.2 s against 6-9 s; kept as the independent check).
SOLVERS = ("scipy", "networkx")


def solve_successors(n: int, conn: Connections, weight: int, solver: str = "scipy") -> np.ndarray:
    """Successor of each trip in the least-cost schedule (-1: the block ends there).

    Parameters
    ----------
    n : int
        Number of trips.
    conn : Connections
    weight : int
        Cost per vehicle start (:func:`vehicle_weight_m`).
    solver : {"scipy", "networkx"}
        See :data:`SOLVERS`; both are exact and reach the same optimal cost.

    Returns
    -------
    numpy.ndarray of int64

    Notes
    -----
    Minimises ``weight * blocks + sum of deadhead m`` over path covers of the connection DAG.
    ``networkx``: min-cost flow (:func:`networkx.network_simplex`) on the split-node network
    (out-node i supplies 1, in-node j demands 1; arc i->j per connection, i->depot pull-in at
    0, depot->j pull-out at ``weight``). ``scipy``: the same problem as a min-weight perfect
    matching (:func:`scipy.sparse.csgraph.min_weight_full_bipartite_matching`) of the
    bipartite graph doubled with its mirror copy: a matching M of connections extends to a
    perfect matching (unmatched ends pull in, unmatched starts pull out, each connection's
    mirror pairs the copies) costing ``deadhead(M) + weight * (n - |M|)``, and every perfect
    matching restricts to such an M. Blocks = ``n - |M|`` (minimum path cover of a DAG).
    """
    if n == 0:
        return np.empty(0, dtype=np.int64)
    if solver == "scipy":
        return _successors_scipy(n, conn, weight)
    if solver == "networkx":
        return _successors_networkx(n, conn, weight)
    raise ValueError(f"solver must be one of {SOLVERS}, got {solver!r}")


def _chains(succ: np.ndarray, start_s: np.ndarray) -> list[list[int]]:
    """Blocks as trip-position lists, ordered by first departure (ties by position)."""
    has_pred = np.zeros(len(succ), dtype=bool)
    has_pred[succ[succ >= 0]] = True
    heads = sorted(np.flatnonzero(~has_pred).tolist(), key=lambda k: (int(start_s[k]), k))
    chains = []
    for head in heads:
        chain, k = [], head
        while k >= 0:
            chain.append(k)
            k = int(succ[k])
        chains.append(chain)
    return chains


def infer_blocks(trips: TripEnds, rules: BlockingRules, solver: str = "scipy") -> InferredBlocks:
    """Chain ``trips`` into the fewest blocks, then the least deadhead (module docstring).

    Parameters
    ----------
    trips : TripEnds
        Usable trips of one service day (``end_s > start_s``).
    rules : BlockingRules
    solver : {"scipy", "networkx"}
        :data:`SOLVERS` (same optimum).

    Returns
    -------
    InferredBlocks

    Notes
    -----
    Arcs: :func:`feasible_connections`, ``O(n w)``. Objective: :func:`vehicle_weight_m` per
    block plus deadhead metres, solved exactly by :func:`solve_successors` (a perfect matching
    on ``2n + 2n`` vertices and ``2 |arcs| + 2n`` edges; Durham's 2,453 trips: ~0.2 s). The minimum number of blocks is ``n``
    minus the maximum matching of the split-node bipartite graph (minimum path cover of a
    DAG). Formulation: ``formulations/blocks.md``.
    """
    n = len(trips)
    conn = feasible_connections(trips, rules)
    max_m = int(conn.deadhead_m.max()) if len(conn) else 0
    weight = vehicle_weight_m(n, max_m)
    succ = solve_successors(n, conn, weight, solver)
    start = np.asarray(trips.start_s, dtype=np.int64)
    chains = _chains(succ, start)
    width = max(4, len(str(len(chains))))
    ids = np.empty(n, dtype=object)
    for k, chain in enumerate(chains):
        ids[chain] = f"{BLOCK_PREFIX}{k + 1:0{width}d}"
    arc_m = dict(zip(zip(conn.i.tolist(), conn.j.tolist(), strict=True),
                     conn.deadhead_m.tolist(), strict=True))  # fmt: skip
    used = sum(arc_m[(i, int(succ[i]))] for i in range(n) if succ[i] >= 0)
    index = pd.Index(np.asarray(trips.trip_id), name="trip_id")
    return InferredBlocks(
        block_of=pd.Series(ids, index=index, name="block_id", dtype=object),
        n_blocks=len(chains),
        deadhead_km=used / 1000.0,
        n_connections=len(conn),
        vehicle_weight_m=weight,
    )


def trip_ends_from_table(
    trips: pd.DataFrame, stops: pd.DataFrame, terminal_radius_m: float = DEFAULT_TERMINAL_RADIUS_M
) -> TripEnds:
    """:class:`TripEnds` of a trip table, end stops grouped into terminals.

    Parameters
    ----------
    trips : pandas.DataFrame
        Index ``trip_id``; ``start_s, end_s`` [s], ``first_stop_id, last_stop_id``.
    stops : pandas.DataFrame
        ``stop_id, lat, lon`` [deg], ``stop_name, parent_station`` (every end stop of
        ``trips``), as :mod:`wrbus_opt.data.gtfs_blocks` reads them.
    terminal_radius_m : float [m]
        End stops closer than this are one terminal
        (:func:`wrbus_opt.data.terminals.group_terminal_stops`).
    """
    coords = stops.set_index("stop_id")[["lat", "lon"]]
    first = coords.loc[trips["first_stop_id"].to_numpy()]
    last = coords.loc[trips["last_stop_id"].to_numpy()]
    used = pd.unique(np.concatenate([trips["first_stop_id"], trips["last_stop_id"]]))
    term = group_terminal_stops(stops[stops["stop_id"].isin(used)], terminal_radius_m)
    place = term.set_index("stop_id")["terminal_id"]
    return TripEnds(
        trip_id=trips.index.to_numpy(dtype=object),
        start_s=trips["start_s"].to_numpy(dtype=np.int64),
        end_s=trips["end_s"].to_numpy(dtype=np.int64),
        first_place=place.reindex(trips["first_stop_id"]).to_numpy(dtype=object),
        last_place=place.reindex(trips["last_stop_id"]).to_numpy(dtype=object),
        first_lat=first["lat"].to_numpy(float),
        first_lon=first["lon"].to_numpy(float),
        last_lat=last["lat"].to_numpy(float),
        last_lon=last["lon"].to_numpy(float),
    )


#: Block id prefix of a trip that cannot be used (it is rejected with its reason).
UNCHAINED_PREFIX = "unchained:"


def assign_inferred_blocks(
    trips: pd.DataFrame,
    stops: pd.DataFrame,
    rules: BlockingRules,
    terminal_radius_m: float = DEFAULT_TERMINAL_RADIUS_M,
) -> tuple[pd.Series, InferredBlocks]:
    """Inferred block id of every row of a trip table.

    Parameters
    ----------
    trips : pandas.DataFrame
        Index ``trip_id``; ``start_s, end_s, first_stop_id, last_stop_id`` and ``problem``
        (NaN for a usable trip), as built by :mod:`wrbus_opt.data.gtfs_blocks`.
    stops : pandas.DataFrame
        ``stop_id, lat, lon``.
    rules : BlockingRules
    terminal_radius_m : float [m]
        End stops closer than this are one terminal (no deadhead between them).

    Returns
    -------
    block_id : pandas.Series of str
        Aligned with ``trips``; usable trips get their inferred block, the others
        :data:`UNCHAINED_PREFIX` + trip_id (a block of their own, rejected with the problem).
    inferred : InferredBlocks
        The blocking of the usable trips.
    """
    usable = trips["problem"].isna().to_numpy()
    inferred = infer_blocks(trip_ends_from_table(trips[usable], stops, terminal_radius_m), rules)
    ids = pd.Series(UNCHAINED_PREFIX + trips.index.astype(str), index=trips.index, dtype=object)
    ids[usable] = inferred.block_of.reindex(trips.index[usable]).to_numpy()
    return ids, inferred
