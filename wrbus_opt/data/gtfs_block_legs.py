"""Legs of one service day's blocks (:mod:`wrbus_opt.data.gtfs_blocks`): the gaps between
consecutive trips of a block, one revenue leg per pair of consecutive stops, and the layover
(and, when trip k+1 starts at another terminal than trip k ended, the deadhead leg estimated
with :data:`DEADHEAD_DETOUR_FACTOR` and :data:`DEADHEAD_SPEED_KMH`) in each gap.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from wrbus_opt.data.gtfs_distance import haversine_km
from wrbus_opt.parameters import CATALOGUE

#: Road distance of a deadhead over its great-circle distance [-]: the catalogue default of
#: ``deadhead_detour_factor`` (typical urban detour 1.2-1.4; GTFS carries no deadhead paths).
DEADHEAD_DETOUR_FACTOR = float(CATALOGUE["deadhead_detour_factor"].default)

#: Mean deadhead speed [km/h]: the catalogue default of ``deadhead_speed_kmh``. The deadhead
#: leg of a published block never takes longer than the scheduled gap between the two trips.
DEADHEAD_SPEED_KMH = float(CATALOGUE["deadhead_speed_kmh"].default)


def trip_gaps(tt: pd.DataFrame) -> pd.DataFrame:
    """Pairs of consecutive trips: trip k's row plus ``next_first`` and ``next_start``."""
    nxt = tt.groupby("block_id")[["first_stop_id", "start_s"]].shift(-1)
    gaps = tt.assign(next_first=nxt["first_stop_id"], next_start=nxt["start_s"])
    gaps = gaps[gaps["next_first"].notna()].copy()
    gaps["next_start"] = gaps["next_start"].astype(np.int64)
    return gaps


def revenue_legs(rows: pd.DataFrame, method: pd.Series) -> pd.DataFrame:
    """Stop-to-stop legs of trips; ``rows`` sorted by block, trip_seq, stop order."""
    tid = rows["trip_id"].to_numpy()
    nxt_same = np.zeros(len(rows), dtype=bool)
    nxt_same[:-1] = tid[1:] == tid[:-1]
    i = np.flatnonzero(nxt_same)
    j = i + 1
    last_of_trip = ~nxt_same
    arr = rows["arr_s"].to_numpy()
    dep = rows["dep_s"].to_numpy()
    dist = rows["dist_km"].to_numpy()
    stop_ids = rows["stop_id"].to_numpy()
    return pd.DataFrame(
        {
            "block_id": rows["block_id"].to_numpy()[i],
            "trip_id": tid[i],
            "trip_seq": rows["trip_seq"].to_numpy()[i].astype(np.int64),
            "kind": "revenue",
            "from_stop_id": stop_ids[i],
            "to_stop_id": stop_ids[j],
            "depart_s": dep[i],
            "arrive_s": arr[j],
            "dwell_s": np.where(last_of_trip[j], 0, dep[j] - arr[j]),
            "distance_km": dist[j] - dist[i],
            "distance_method": method.reindex(tid[i]).to_numpy(),
        }
    )


def layovers_and_deadheads(
    gaps: pd.DataFrame,
    term_of: pd.Series,
    stops: pd.DataFrame,
    detour: float = DEADHEAD_DETOUR_FACTOR,
    speed_kmh: float = DEADHEAD_SPEED_KMH,
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Layover rows and deadhead legs for consecutive-trip gaps.

    Notes
    -----
    Deadhead when trip k+1's first stop is in another terminal than trip k's last stop:
    ``d = detour * haversine``, ``tau = min(d / speed_kmh, gap)``
    (rounded to whole seconds); the layover is the rest of the gap at trip k+1's first stop.
    """
    end_s = gaps["end_s"].to_numpy(dtype=np.int64)
    next_start = gaps["next_start"].to_numpy(dtype=np.int64)
    from_stop = gaps["last_stop_id"].to_numpy()
    to_stop = gaps["next_first"].to_numpy()
    dh = gaps["last_stop_id"].map(term_of).to_numpy() != gaps["next_first"].map(term_of).to_numpy()
    coords = stops.set_index("stop_id")
    a, b = coords.loc[from_stop], coords.loc[to_stop]
    hav = haversine_km(
        a["lat"].to_numpy(), a["lon"].to_numpy(), b["lat"].to_numpy(), b["lon"].to_numpy()
    )
    dh_km = np.where(dh, hav * detour, 0.0)
    dh_s = np.minimum(np.rint(dh_km / speed_kmh * 3600.0).astype(np.int64), next_start - end_s)
    lay_start = end_s + dh_s
    layovers = pd.DataFrame(
        {
            "block_id": gaps["block_id"].to_numpy(),
            "after_trip_seq": gaps["trip_seq"].to_numpy(dtype=np.int64),
            "stop_id": to_stop,
            "terminal_id": gaps["next_first"].map(term_of).to_numpy(),
            "start_s": lay_start,
            "end_s": next_start,
            "duration_s": next_start - lay_start,
            "deadhead_km": dh_km,
            "deadhead": dh,
        }
    )
    dead = pd.DataFrame(
        {
            "block_id": gaps["block_id"].to_numpy()[dh],
            "trip_id": "",
            "trip_seq": gaps["trip_seq"].to_numpy(dtype=np.int64)[dh],
            "kind": "deadhead",
            "from_stop_id": from_stop[dh],
            "to_stop_id": to_stop[dh],
            "depart_s": end_s[dh],
            "arrive_s": lay_start[dh],
            "dwell_s": 0,
            "distance_km": dh_km[dh],
            "distance_method": "deadhead_estimate",
        }
    )
    return layovers.reset_index(drop=True), dead
