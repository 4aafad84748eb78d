"""Group layover stops into terminals.

A terminal is a connected component of a graph whose nodes are the stops at either end of a
layover gap (the last stop of a trip and the first stop of the block's next trip) and whose
edges join two such stops closer than ``terminal_radius_m`` or sharing a non-empty
``parent_station``. Components are chained (A-B and B-C close puts A, B, C in one terminal).
"""

from __future__ import annotations

import networkx as nx
import numpy as np
import pandas as pd
from scipy.spatial import cKDTree

from wrbus_opt.data.gtfs_distance import EARTH_RADIUS_KM

#: Default merge radius for terminal stops [m]: stops of one terminal (bays, opposite kerbs
#: of a loop, platforms of a station) are typically tens of metres apart, distinct
#: terminals several hundred metres.
DEFAULT_TERMINAL_RADIUS_M = 100.0


def group_terminal_stops(
    stops: pd.DataFrame, terminal_radius_m: float = DEFAULT_TERMINAL_RADIUS_M
) -> pd.DataFrame:
    """Assign each stop to a terminal.

    Parameters
    ----------
    stops : pandas.DataFrame
        One row per candidate stop with columns ``stop_id`` (str), ``lat``, ``lon`` [deg]
        (float), ``parent_station`` (str, may be empty) and ``stop_name`` (str).
    terminal_radius_m : float [m]
        Stops closer than this are merged.

    Returns
    -------
    pandas.DataFrame
        Columns ``stop_id``, ``terminal_id``, sorted by ``stop_id``. ``terminal_id`` is
        ``"T"`` + zero-padded index (width >= 3), numbered in order of each terminal's
        smallest ``stop_id``.
    """
    s = stops.drop_duplicates("stop_id").sort_values("stop_id").reset_index(drop=True)
    g = nx.Graph()
    g.add_nodes_from(range(len(s)))
    if len(s) > 1:
        lat0 = float(s["lat"].mean())
        r_m = EARTH_RADIUS_KM * 1000.0
        xy = np.column_stack(
            [
                r_m * np.radians(s["lon"].to_numpy()) * np.cos(np.radians(lat0)),
                r_m * np.radians(s["lat"].to_numpy()),
            ]
        )
        g.add_edges_from(cKDTree(xy).query_pairs(r=float(terminal_radius_m)))
    parent = s["parent_station"].fillna("").astype(str).str.strip()
    for _, idx in s.index[parent != ""].groupby(parent[parent != ""]).items():
        idx = list(idx)
        g.add_edges_from(zip(idx[:-1], idx[1:], strict=True))
    comps = sorted((sorted(c) for c in nx.connected_components(g)), key=lambda c: c[0])
    width = max(3, len(str(len(comps))))
    tid = np.empty(len(s), dtype=object)
    for k, comp in enumerate(comps):
        tid[comp] = f"T{k + 1:0{width}d}"
    return pd.DataFrame({"stop_id": s["stop_id"].to_numpy(), "terminal_id": tid})


def terminal_table(
    stops: pd.DataFrame, stop_terminal: pd.DataFrame, layovers: pd.DataFrame
) -> pd.DataFrame:
    """Summarise terminals that host at least one layover.

    Parameters
    ----------
    stops : pandas.DataFrame
        Columns ``stop_id``, ``lat``, ``lon``, ``stop_name`` for (at least) every stop in
        ``stop_terminal``.
    stop_terminal : pandas.DataFrame
        Output of :func:`group_terminal_stops`.
    layovers : pandas.DataFrame
        Columns ``stop_id``, ``terminal_id`` (one row per layover).

    Returns
    -------
    pandas.DataFrame
        Columns ``terminal_id``, ``name`` (``stop_name`` of the member stop with most
        layovers, ties to the smallest ``stop_id``), ``lat``, ``lon`` [deg] (mean of the
        member stops), ``stop_ids`` (``;``-joined, sorted), ``n_layovers``.
    """
    cols = ["terminal_id", "name", "lat", "lon", "stop_ids", "n_layovers"]
    counts = layovers.groupby("terminal_id").size()
    per_stop = layovers.groupby("stop_id").size()
    m = stop_terminal.merge(
        stops[["stop_id", "lat", "lon", "stop_name"]].drop_duplicates("stop_id"),
        on="stop_id",
        how="left",
    )
    m = m[m["terminal_id"].isin(counts.index)].copy()
    if m.empty:
        return pd.DataFrame({c: pd.Series(dtype=object) for c in cols})
    m["n_here"] = m["stop_id"].map(per_stop).fillna(0).astype(int)
    m = m.sort_values(["terminal_id", "n_here", "stop_id"], ascending=[True, False, True])
    grp = m.groupby("terminal_id", sort=True)
    out = pd.DataFrame(
        {
            "name": grp["stop_name"].first(),
            "lat": grp["lat"].mean(),
            "lon": grp["lon"].mean(),
            "stop_ids": grp["stop_id"].agg(lambda x: ";".join(sorted(x))),
        }
    )
    out["n_layovers"] = counts.reindex(out.index).astype(int)
    return out.reset_index()[cols]
