"""Distance of each stop along its trip, by one of three methods.

For every trip the distance from its first stop to each of its stops is taken from, in this
order of preference:

1. ``"shape_dist_traveled"`` -- the ``stop_times.txt`` column of that name, when it is filled
   for every stop of the trip, never decreases and is plausible. Its unit (metres, kilometres,
   miles or feet; GTFS leaves it to the producer) is detected once per feed by comparing each
   trip's span with the great-circle length of the chain of its stops.
2. ``"shape_projection"`` -- the stops are projected onto the trip's ``shapes.txt`` polyline,
   monotonically along the trip (dynamic programme below), when every stop lies within
   :data:`PROJECTION_MAX_OFFSET_M` of the shape.
3. ``"haversine"`` -- the sum of stop-to-stop great-circle distances (always available; a lower
   bound of the road distance).

The paper takes leg distances "from GTFS shape-distance fields when available and imputed from
stop spacing only when missing" (Methodology, Open data); method 2 extends the first case to
feeds that carry shape distances only in ``shapes.txt``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd

#: Mean Earth radius [km] (IUGG), used for every great-circle distance.
EARTH_RADIUS_KM = 6371.0088

#: Kilometres per unit for the ``shape_dist_traveled`` units we recognise.
KM_PER_UNIT: dict[str, float] = {"m": 0.001, "km": 1.0, "mi": 1.609344, "ft": 0.0003048}

#: Expected ratio of road distance to the great-circle length of the chain of a trip's
#: stops [-]; the detected unit is the one whose median ratio is closest to this (in log).
EXPECTED_ROAD_RATIO = 1.15

#: A trip's ``shape_dist_traveled`` span (in the detected unit, in km) divided by its
#: stop-chain great-circle length must lie in this range [-] to be used (trips whose stop
#: chain is shorter than :data:`MIN_CHECK_KM` are not checked).
PLAUSIBLE_ROAD_RATIO = (0.8, 3.0)

#: Stop chains shorter than this [km] are too short for the ratio check.
MIN_CHECK_KM = 0.2

#: A projection is unusable when a stop lies farther than this from the shape [m].
PROJECTION_MAX_OFFSET_M = 150.0

METHODS = ("shape_dist_traveled", "shape_projection", "haversine")


@dataclass(frozen=True)
class DistanceReport:
    """How the stop distances of a set of trips were obtained.

    Attributes
    ----------
    shape_dist_unit : str
        Unit found for ``stop_times.shape_dist_traveled``: ``"m"``, ``"km"``, ``"mi"``,
        ``"ft"``, ``"absent"`` (column missing or empty) or ``"unrecognised"``.
    km_per_unit : float or None
        Kilometres per unit of that column [km].
    median_ratio : float or None
        Median over trips of span (converted to km) / stop-chain great-circle length [-].
    trips_per_method : dict of str to int
        Number of trips whose distances came from each method.
    message : str
        One-line human-readable summary.
    """

    shape_dist_unit: str
    km_per_unit: float | None
    median_ratio: float | None
    trips_per_method: dict[str, int] = field(default_factory=dict)
    message: str = ""


def haversine_km(
    lat1: np.ndarray, lon1: np.ndarray, lat2: np.ndarray, lon2: np.ndarray
) -> np.ndarray:
    """Great-circle distance between points.

    Parameters
    ----------
    lat1, lon1, lat2, lon2 : numpy.ndarray [deg]

    Returns
    -------
    numpy.ndarray [km]

    Notes
    -----
    :math:`d = 2R\\arcsin\\sqrt{\\sin^2(\\Delta\\phi/2) +
    \\cos\\phi_1\\cos\\phi_2\\sin^2(\\Delta\\lambda/2)}` with :data:`EARTH_RADIUS_KM`.
    """
    p1, p2 = np.radians(lat1), np.radians(lat2)
    dphi = p2 - p1
    dlmb = np.radians(np.asarray(lon2) - np.asarray(lon1))
    a = np.sin(dphi / 2) ** 2 + np.cos(p1) * np.cos(p2) * np.sin(dlmb / 2) ** 2
    return 2 * EARTH_RADIUS_KM * np.arcsin(np.sqrt(np.clip(a, 0.0, 1.0)))


def _segment_starts(trip_ids: np.ndarray) -> np.ndarray:
    """Boolean mask of rows that start a new trip (rows grouped by trip)."""
    first = np.ones(len(trip_ids), dtype=bool)
    first[1:] = trip_ids[1:] != trip_ids[:-1]
    return first


def _cumulative_by_trip(step: np.ndarray, first: np.ndarray) -> np.ndarray:
    """Cumulative sum of ``step`` restarting at 0 on every first row."""
    step = np.where(first, 0.0, step)
    cum = np.cumsum(step)
    starts = np.flatnonzero(first)
    offsets = np.repeat(cum[starts], np.diff(np.append(starts, len(step))))
    return cum - offsets


def haversine_stop_km(trip_ids: np.ndarray, lat: np.ndarray, lon: np.ndarray) -> np.ndarray:
    """Cumulative stop-chain great-circle distance from each trip's first stop.

    Parameters
    ----------
    trip_ids : numpy.ndarray
        Trip of each row; rows of a trip contiguous and in stop order.
    lat, lon : numpy.ndarray [deg]

    Returns
    -------
    numpy.ndarray [km]
    """
    first = _segment_starts(trip_ids)
    step = np.zeros(len(lat))
    if len(lat) > 1:
        step[1:] = haversine_km(lat[:-1], lon[:-1], lat[1:], lon[1:])
    return _cumulative_by_trip(step, first)


def detect_unit(span: np.ndarray, chain_km: np.ndarray) -> tuple[str, float | None, float | None]:
    """Detect the unit of ``shape_dist_traveled`` from per-trip spans.

    Parameters
    ----------
    span : numpy.ndarray
        Per trip, last minus first ``shape_dist_traveled`` [feed unit].
    chain_km : numpy.ndarray [km]
        Per trip, great-circle length of the chain of its stops.

    Returns
    -------
    unit : str
        Key of :data:`KM_PER_UNIT`, or ``"unrecognised"``.
    km_per_unit : float or None
    median_ratio : float or None
        Median of ``span * km_per_unit / chain_km`` [-] for the chosen unit (for
        ``"unrecognised"``: the median of ``span / chain_km``).
    """
    ok = (chain_km >= MIN_CHECK_KM) & (span > 0)
    if not ok.any():
        return "unrecognised", None, None
    raw = float(np.median(span[ok] / chain_km[ok]))
    best = min(KM_PER_UNIT, key=lambda u: abs(np.log(raw * KM_PER_UNIT[u] / EXPECTED_ROAD_RATIO)))
    ratio = raw * KM_PER_UNIT[best]
    lo, hi = PLAUSIBLE_ROAD_RATIO
    if not lo <= ratio <= hi:
        return "unrecognised", None, raw
    return best, KM_PER_UNIT[best], ratio


def _local_xy(lat: np.ndarray, lon: np.ndarray, lat0: float) -> tuple[np.ndarray, np.ndarray]:
    """Equirectangular projection about latitude ``lat0`` [m]."""
    r_m = EARTH_RADIUS_KM * 1000.0
    return r_m * np.radians(lon) * np.cos(np.radians(lat0)), r_m * np.radians(lat)


def project_monotone(
    shape_lat: np.ndarray, shape_lon: np.ndarray, stop_lat: np.ndarray, stop_lon: np.ndarray
) -> tuple[np.ndarray, float]:
    """Project stops onto a polyline, non-decreasing along it, least total offset.

    Parameters
    ----------
    shape_lat, shape_lon : numpy.ndarray [deg]
        Polyline vertices in order (at least two).
    stop_lat, stop_lon : numpy.ndarray [deg]
        Stops in trip order.

    Returns
    -------
    along_km : numpy.ndarray [km]
        Distance of each stop's projection from the polyline's start (great-circle lengths
        of the segments), non-decreasing.
    max_offset_m : float [m]
        Largest distance from a stop to its projected point.

    Notes
    -----
    Each stop is matched to a segment ``j_i`` minimising ``sum_i offset_i(j_i)`` subject to
    ``j_1 <= j_2 <= ...`` (dynamic programme with a prefix minimum, O(stops x segments)), so
    a stop that a loop route passes twice is matched to the visit that fits the trip's order.
    Offsets and positions on a segment come from an equirectangular projection about the
    shape's mean latitude; segment lengths are great-circle.
    """
    lat0 = float(np.mean(shape_lat))
    sx, sy = _local_xy(shape_lat, shape_lon, lat0)
    px, py = _local_xy(stop_lat, stop_lon, lat0)
    ax, ay = sx[:-1], sy[:-1]
    dx, dy = sx[1:] - ax, sy[1:] - ay
    len2 = dx * dx + dy * dy
    safe = np.where(len2 > 0, len2, 1.0)
    t = ((px[:, None] - ax) * dx + (py[:, None] - ay) * dy) / safe
    t = np.where(len2 > 0, np.clip(t, 0.0, 1.0), 0.0)
    offset = np.hypot(ax + t * dx - px[:, None], ay + t * dy - py[:, None])
    seg_km = haversine_km(shape_lat[:-1], shape_lon[:-1], shape_lat[1:], shape_lon[1:])
    seg_start_km = np.concatenate([[0.0], np.cumsum(seg_km)[:-1]])

    n = len(px)
    cost = np.empty_like(offset)
    cost[0] = offset[0]
    for i in range(1, n):
        cost[i] = offset[i] + np.minimum.accumulate(cost[i - 1])
    choice = np.empty(n, dtype=np.int64)
    choice[-1] = int(np.argmin(cost[-1]))
    for i in range(n - 1, 0, -1):
        choice[i - 1] = int(np.argmin(cost[i - 1][: choice[i] + 1]))
    rows = np.arange(n)
    along = seg_start_km[choice] + t[rows, choice] * seg_km[choice]
    along = np.maximum.accumulate(along)
    return along, float(offset[rows, choice].max())


def _shape_table(shapes: pd.DataFrame) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    s = pd.DataFrame(
        {
            "shape_id": shapes["shape_id"].to_numpy(),
            "lat": pd.to_numeric(shapes["shape_pt_lat"], errors="coerce").to_numpy(),
            "lon": pd.to_numeric(shapes["shape_pt_lon"], errors="coerce").to_numpy(),
            "seq": pd.to_numeric(shapes["shape_pt_sequence"], errors="coerce").to_numpy(),
        }
    )
    s = s.dropna().sort_values(["shape_id", "seq"], kind="stable")
    out = {}
    for sid, g in s.groupby("shape_id", sort=False):
        if len(g) >= 2:
            out[str(sid)] = (g["lat"].to_numpy(), g["lon"].to_numpy())
    return out


def stop_distances_km(
    stop_rows: pd.DataFrame, shapes: pd.DataFrame | None
) -> tuple[np.ndarray, pd.Series, DistanceReport]:
    """Distance from each trip's first stop to each of its stops.

    Parameters
    ----------
    stop_rows : pandas.DataFrame
        One row per stop visit, rows of a trip contiguous and in stop order, with columns
        ``trip_id``, ``stop_id``, ``lat`` and ``lon`` [deg] (float), ``shape_id`` (str, may be
        empty) and optionally ``shape_dist_traveled`` (str, as in the feed).
    shapes : pandas.DataFrame or None
        ``shapes.txt`` as read by :func:`~wrbus_opt.data.gtfs_feed.read_feed`.

    Returns
    -------
    dist_km : numpy.ndarray [km]
        Per row, distance from the trip's first stop; non-decreasing within each trip.
    method : pandas.Series of str
        Per trip (index ``trip_id``), the method used (one of :data:`METHODS`).
    report : DistanceReport
    """
    if stop_rows.empty:
        empty = pd.Series([], index=pd.Index([], name="trip_id"), name="method", dtype=object)
        counts = dict.fromkeys(METHODS, 0)
        return np.zeros(0), empty, DistanceReport("absent", None, None, counts, "no trips")
    trip_ids = stop_rows["trip_id"].to_numpy()
    lat = stop_rows["lat"].to_numpy(dtype=float)
    lon = stop_rows["lon"].to_numpy(dtype=float)
    first = _segment_starts(trip_ids)
    starts = np.flatnonzero(first)
    ends = np.append(starts[1:], len(trip_ids)) - 1
    trips = trip_ids[starts]
    dist = haversine_stop_km(trip_ids, lat, lon)
    chain_km = dist[ends]
    method = np.full(len(trips), "haversine", dtype=object)
    row_trip = np.cumsum(first) - 1

    # 1. shape_dist_traveled in stop_times
    unit, km_per_unit, ratio_med = "absent", None, None
    if "shape_dist_traveled" in stop_rows.columns:
        sdt = pd.to_numeric(
            stop_rows["shape_dist_traveled"].str.strip().replace("", np.nan), errors="coerce"
        ).to_numpy(dtype=float)
        if np.isfinite(sdt).any():
            filled = pd.Series(np.isfinite(sdt)).groupby(row_trip).all().to_numpy()
            step = np.where(first, 0.0, np.diff(sdt, prepend=np.nan))
            mono = pd.Series(step >= 0).groupby(row_trip).all().to_numpy()
            span = sdt[ends] - sdt[starts]
            good = filled & mono
            unit, km_per_unit, ratio_med = detect_unit(span[good], chain_km[good])
            if km_per_unit is not None:
                ratio = np.divide(
                    span * km_per_unit, chain_km, out=np.ones(len(span)), where=chain_km > 0
                )
                lo, hi = PLAUSIBLE_ROAD_RATIO
                plausible = (chain_km < MIN_CHECK_KM) | ((ratio >= lo) & (ratio <= hi))
                use = good & plausible
                row_use = use[row_trip]
                sdt_km = (sdt - np.repeat(sdt[starts], ends - starts + 1)) * km_per_unit
                dist = np.where(row_use, sdt_km, dist)
                method[use] = "shape_dist_traveled"

    # 2. projection onto shapes.txt
    if shapes is not None and len(shapes) and "shape_id" in stop_rows.columns:
        shape_geo = _shape_table(shapes)
        todo = np.flatnonzero(method == "haversine")
        shape_of = stop_rows["shape_id"].to_numpy()[starts]
        stop_ids = stop_rows["stop_id"].to_numpy()
        cache: dict[tuple, tuple[np.ndarray, float]] = {}
        for k in todo:
            sid = shape_of[k]
            if sid not in shape_geo:
                continue
            a, b = starts[k], ends[k] + 1
            key = (sid, tuple(stop_ids[a:b]))
            if key not in cache:
                slat, slon = shape_geo[sid]
                cache[key] = project_monotone(slat, slon, lat[a:b], lon[a:b])
            along, max_off = cache[key]
            if max_off <= PROJECTION_MAX_OFFSET_M:
                dist[a:b] = along - along[0]
                method[k] = "shape_projection"

    counts = {m: int((method == m).sum()) for m in METHODS}
    if unit in KM_PER_UNIT:
        msg = (
            f"stop_times.shape_dist_traveled unit detected as {unit!r} "
            f"(median span/stop-chain ratio {ratio_med:.3f})"
        )
    elif unit == "absent":
        msg = "stop_times.shape_dist_traveled absent or empty"
    else:
        msg = (
            "stop_times.shape_dist_traveled unit not recognised "
            f"(median raw span/stop-chain-km ratio {ratio_med}); column not used"
        )
    msg += "; trips per method: " + ", ".join(f"{m}={c}" for m, c in counts.items())
    report = DistanceReport(unit, km_per_unit, ratio_med, counts, msg)
    return dist, pd.Series(method, index=pd.Index(trips, name="trip_id"), name="method"), report
