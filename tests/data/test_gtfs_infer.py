"""Blocks inferred from the timetable (issue 12): fewest vehicles, then least deadhead.

Hand-made trip sets lie on one meridian, stops ``STEP_KM`` = 1 km apart, with detour factor 1
and a deadhead speed of 36 km/h, so a deadhead of k km takes 100 k seconds. Their optima are
derived by hand in each test; random sets are checked against a brute force over every path
cover. Real-feed slices of the shipped Kingston feed are written into tmp_path (nothing
shipped is modified).
"""

from __future__ import annotations

import itertools
import json
import math
import tomllib
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import scipy.sparse as sp
from scipy.sparse.csgraph import maximum_bipartite_matching
from test_build_report import KINGSTON_ZIP, WEATHER, WED, _multi_trip_blocks, write_slice

from wrbus_opt.cli import main
from wrbus_opt.data.gtfs import active_service_ids, haversine_km, read_feed
from wrbus_opt.data.gtfs_distance import EARTH_RADIUS_KM
from wrbus_opt.data.gtfs_infer import (
    BlockingRules,
    Connections,
    TripEnds,
    default_rules,
    feasible_connections,
    infer_blocks,
    solve_successors,
    vehicle_weight_m,
)
from wrbus_opt.data.terminals import group_terminal_stops
from wrbus_opt.parameters import CATALOGUE

STEP_KM = 1.0
STEP_DEG = math.degrees(STEP_KM / EARTH_RADIUS_KM)
KM_TOL = 1e-6  # km; hand-made distances are whole kilometres up to float rounding
RULES = BlockingRules(min_layover_s=0.0, max_wait_s=86400.0, deadhead_speed_kmh=36.0,
                      deadhead_detour_factor=1.0)  # fmt: skip


def ends(*trips: tuple[str, int, int, int, int]) -> TripEnds:
    """Trips ``(trip_id, start_s, end_s, first_stop_k, last_stop_k)``; stop k lies k km north
    of (0, 0) and is its own terminal ``S<k>``."""
    tid, start, end, first, last = (np.array(c) for c in zip(*trips, strict=True))
    return TripEnds(
        trip_id=tid.astype(object), start_s=start.astype(np.int64), end_s=end.astype(np.int64),
        first_place=np.array([f"S{k}" for k in first], dtype=object),
        last_place=np.array([f"S{k}" for k in last], dtype=object),
        first_lat=first * STEP_DEG, first_lon=np.zeros(len(tid)),
        last_lat=last * STEP_DEG, last_lon=np.zeros(len(tid)),
    )  # fmt: skip


def blocks_of(result) -> set[frozenset[str]]:
    groups = result.block_of.groupby(result.block_of).groups
    return {frozenset(v) for v in groups.values()}


# --- hand-derived optima --------------------------------------------------------------------


def test_four_trips_two_vehicles_one_least_deadhead_way():
    # Stops 0 (A), 1 (B), 3 (C). t1 A->B and t2 C->A run 0-1000 s, t3 C->B and t4 A->C run
    # 2000-3000 s: two run at once, so >= 2 vehicles; every first trip can reach every second
    # one (<= 3 km = 300 s of the 1000 s gap), so 2 suffice, in two ways:
    #   t1->t3 (B->C 2 km) + t2->t4 (A->A 0 km) = 2 km   <- the only least-deadhead way
    #   t1->t4 (B->A 1 km) + t2->t3 (A->C 3 km) = 4 km   (what nearest-first greedy picks)
    trips = ends(("t1", 0, 1000, 0, 1), ("t2", 0, 1000, 3, 0),
                 ("t3", 2000, 3000, 3, 1), ("t4", 2000, 3000, 0, 3))  # fmt: skip
    for solver in ("scipy", "networkx"):
        res = infer_blocks(trips, RULES, solver=solver)
        assert res.n_blocks == 2
        assert blocks_of(res) == {frozenset({"t1", "t3"}), frozenset({"t2", "t4"})}
        assert res.deadhead_km == pytest.approx(2.0 * STEP_KM, abs=KM_TOL)
        # ids follow the first departure; ties by input order: t1's block is first
        assert res.block_of["t1"] == res.block_of["t3"] == "inferred-0001"


def test_fewest_vehicles_beat_deadhead_and_the_weight_is_why():
    # t1 at stop 0 (0-1000 s), t2 at stop 5 (2000-3000 s): one bus can run both after a 5 km
    # deadhead (500 s <= 1000 s gap), two buses need none. Fewest vehicles wins: 1 block, 5 km.
    trips = ends(("t1", 0, 1000, 0, 0), ("t2", 2000, 3000, 5, 5))
    res = infer_blocks(trips, RULES)
    assert res.n_blocks == 1 and res.deadhead_km == pytest.approx(5.0, abs=KM_TOL)
    conn = feasible_connections(trips, RULES)
    assert conn.deadhead_m.tolist() == [5000]
    # The weight makes it so: W = n c_max + 1 = 10001 m > (n - 1) c_max = 5000 m. A vehicle
    # worth less than the 5000 m it saves would buy the second bus instead.
    assert res.vehicle_weight_m == vehicle_weight_m(2, 5000) == 10001
    for solver in ("scipy", "networkx"):
        assert solve_successors(2, conn, 10001, solver).tolist() == [1, -1]
        assert solve_successors(2, conn, 4999, solver).tolist() == [-1, -1]


def test_the_weight_bound_holds_when_every_connection_costs_the_maximum():
    # A chain of n = 4 trips, each 2 km from the last, 1000 s apart; a 1000 s wait window
    # leaves only the 3 consecutive connections (c_max = 2 km). 1 vehicle and 3 x 2 km =
    # (n-1) c_max of deadhead, or 4 vehicles and none. W = n c_max + 1 = 8001 > 6000: one.
    trips = ends(*((f"t{k}", 2000 * k, 2000 * k + 1000, 2 * k, 2 * k) for k in range(4)))
    res = infer_blocks(trips, BlockingRules(0.0, 1000.0, 36.0, 1.0))
    assert res.n_connections == 3
    assert res.n_blocks == 1 and res.deadhead_km == pytest.approx(6.0, abs=KM_TOL)
    assert res.vehicle_weight_m == 4 * 2000 + 1


def test_layover_minimum_and_deadhead_time_prune_connections():
    # t1 ends at stop 0 at 1000 s; t2 starts there at 1100 s (gap 100 s).
    same = ends(("t1", 0, 1000, 0, 0), ("t2", 1100, 2000, 0, 0))
    for min_layover, n_blocks in ((60.0, 1), (100.0, 1), (101.0, 2), (120.0, 2)):
        rules = BlockingRules(min_layover, 86400.0, 36.0, 1.0)
        assert len(feasible_connections(same, rules)) == (n_blocks == 1)
        assert infer_blocks(same, rules).n_blocks == n_blocks
    # t2 starts 1 km away: the deadhead takes 100 s, so a 100 s gap leaves 0 s of slack
    # (feasible with no minimum), a 99 s gap cannot be made.
    for gap, n_blocks in ((100, 1), (99, 2)):
        far = ends(("t1", 0, 1000, 0, 0), ("t2", 1000 + gap, 2000, 1, 1))
        assert infer_blocks(far, RULES).n_blocks == n_blocks
    # The wait window: a 3600 s gap is allowed up to max_wait_s = 3600 s, not beyond.
    idle = ends(("t1", 0, 1000, 0, 0), ("t2", 4600, 5000, 0, 0))
    assert infer_blocks(idle, BlockingRules(0.0, 3600.0, 36.0, 1.0)).n_blocks == 1
    assert infer_blocks(idle, BlockingRules(0.0, 3599.0, 36.0, 1.0)).n_blocks == 2


# --- brute force ------------------------------------------------------------------------


def _random_trips(rng: np.random.Generator, n: int) -> TripEnds:
    start = rng.integers(0, 6000, n)
    return ends(*((f"t{k}", int(start[k]), int(start[k] + rng.integers(300, 1500)),
                   int(rng.integers(0, 5)), int(rng.integers(0, 5))) for k in range(n)))  # fmt: skip


def _all_pairs_feasible(trips: TripEnds, rules: BlockingRules) -> dict[tuple[int, int], float]:
    """Every feasible connection by a plain double loop over all pairs: {(i, j): km}."""
    out = {}
    for i, j in itertools.permutations(range(len(trips)), 2):
        km = 0.0 if trips.last_place[i] == trips.first_place[j] else (
            rules.deadhead_detour_factor * float(haversine_km(
                trips.last_lat[i], trips.last_lon[i], trips.first_lat[j], trips.first_lon[j])))
        gap = int(trips.start_s[j]) - int(trips.end_s[i])
        if gap <= rules.max_wait_s and gap - 3600 * km / rules.deadhead_speed_kmh >= (
                rules.min_layover_s):
            out[(i, j)] = round(km * 1000)
    return out  # fmt: skip


def _brute_force(n: int, arcs: dict[tuple[int, int], int]) -> tuple[int, int]:
    """(fewest blocks, least deadhead m among them) over every path cover: each trip picks
    a successor among its arcs or none, no trip has two predecessors."""
    best = (n, 0)
    options = [[None] + [j for (a, j) in arcs if a == i] for i in range(n)]
    for succ in itertools.product(*options):
        used = [j for j in succ if j is not None]
        if len(used) != len(set(used)):
            continue
        cost = sum(arcs[(i, j)] for i, j in enumerate(succ) if j is not None)
        best = min(best, (n - len(used), cost))
    return best


@pytest.mark.parametrize("seed", range(8))
def test_random_sets_match_brute_force_and_both_solvers_agree(seed):
    rng = np.random.default_rng(seed)
    trips = _random_trips(rng, 7)
    rules = BlockingRules(float(rng.choice([0, 120])), float(rng.choice([1500, 86400])), 36.0, 1.0)
    arcs = _all_pairs_feasible(trips, rules)
    conn = feasible_connections(trips, rules)
    # the windowed arc set is exactly the all-pairs feasible set
    pairs = zip(conn.i.tolist(), conn.j.tolist(), strict=True)
    assert dict(zip(pairs, conn.deadhead_m.tolist(), strict=True)) == arcs
    n_blocks, dead_m = _brute_force(len(trips), arcs)
    for solver in ("scipy", "networkx"):
        res = infer_blocks(trips, rules, solver=solver)
        assert (res.n_blocks, round(res.deadhead_km * 1000)) == (n_blocks, dead_m)
        # every chained pair is a feasible connection, in time order
        for _, block in res.block_of.groupby(res.block_of):
            k = sorted((int(trips.start_s[int(t[1:])]), int(t[1:])) for t in block.index)
            assert all((a[1], b[1]) in arcs for a, b in itertools.pairwise(k))


def test_empty_and_unconnectable_trip_sets():
    none = Connections(np.empty(0, np.int64), np.empty(0, np.int64), np.empty(0, np.int64))
    assert solve_successors(0, none, 1).size == 0
    # three overlapping trips: no connection, three blocks, no deadhead
    trips = ends(("a", 0, 1000, 0, 0), ("b", 10, 900, 1, 1), ("c", 500, 1500, 2, 2))
    res = infer_blocks(trips, RULES)
    assert (res.n_blocks, res.deadhead_km, res.n_connections) == (3, 0.0, 0)


# --- catalogue ------------------------------------------------------------------------------


def test_default_rules_come_from_the_catalogue():
    r = default_rules()
    assert r.min_layover_s == CATALOGUE["inferred_min_layover_s"].default
    assert r.max_wait_s == CATALOGUE["inferred_max_wait_s"].default
    assert r.deadhead_speed_kmh == CATALOGUE["deadhead_speed_kmh"].default == 25.0
    assert r.deadhead_detour_factor == CATALOGUE["deadhead_detour_factor"].default == 1.3
    for name in ("inferred_min_layover_s", "inferred_max_wait_s", "deadhead_speed_kmh",
                 "deadhead_detour_factor"):  # fmt: skip
        assert CATALOGUE[name].group == "blocking"


# --- the build on a real feed slice ---------------------------------------------------------


def run(argv, capsys):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def kingston():
    feed = read_feed(KINGSTON_ZIP)
    active = feed.trips[feed.trips["service_id"].isin(active_service_ids(feed, WED))]
    return feed, active


def _slice(kingston, folder: Path, n_blocks: int, drop_block_id: bool):
    """A slice of ``n_blocks`` published multi-trip blocks; returns the folder, trip ids and
    the published blocks (trip id lists)."""
    feed, active = kingston
    blocks = _multi_trip_blocks(active, n_blocks)
    trip_ids = [t for b in blocks for t in b["trip_id"]]
    write_slice(feed, folder, trip_ids)
    if drop_block_id:
        trips = pd.read_csv(folder / "trips.txt", dtype=str, keep_default_na=False)
        trips.drop(columns="block_id").to_csv(folder / "trips.txt", index=False)
    return folder, trip_ids, [list(b["trip_id"]) for b in blocks]


def _raw_trip_ends(feed_dir: Path) -> TripEnds:
    """Trip ends read from the raw stop_times with plain pandas (not wrbus_opt.data)."""
    st = pd.read_csv(feed_dir / "stop_times.txt", dtype=str, keep_default_na=False)
    stops = pd.read_csv(feed_dir / "stops.txt", dtype=str, keep_default_na=False)
    st["seq"] = st["stop_sequence"].astype(int)
    st = st.sort_values(["trip_id", "seq"])
    sec = lambda t: sum(int(x) * f for x, f in zip(t.split(":"), (3600, 60, 1), strict=True))  # noqa: E731
    g = st.groupby("trip_id")
    tab = pd.DataFrame({"start_s": g["departure_time"].first().map(sec),
                        "end_s": g["arrival_time"].last().map(sec),
                        "first_stop_id": g["stop_id"].first(),
                        "last_stop_id": g["stop_id"].last()})  # fmt: skip
    xy = stops.set_index("stop_id")[["stop_lat", "stop_lon"]].astype(float)
    ends_ = xy.loc[pd.unique(pd.concat([tab["first_stop_id"], tab["last_stop_id"]]))]
    term = group_terminal_stops(pd.DataFrame({
        "stop_id": ends_.index.to_numpy(), "lat": ends_["stop_lat"].to_numpy(),
        "lon": ends_["stop_lon"].to_numpy(), "parent_station": "",
        "stop_name": ends_.index.to_numpy()}))  # fmt: skip
    place = term.set_index("stop_id")["terminal_id"]
    trips = TripEnds(
        trip_id=tab.index.to_numpy(object), start_s=tab["start_s"].to_numpy(np.int64),
        end_s=tab["end_s"].to_numpy(np.int64),
        first_place=place.loc[tab["first_stop_id"]].to_numpy(object),
        last_place=place.loc[tab["last_stop_id"]].to_numpy(object),
        first_lat=xy.loc[tab["first_stop_id"], "stop_lat"].to_numpy(),
        first_lon=xy.loc[tab["first_stop_id"], "stop_lon"].to_numpy(),
        last_lat=xy.loc[tab["last_stop_id"], "stop_lat"].to_numpy(),
        last_lon=xy.loc[tab["last_stop_id"], "stop_lon"].to_numpy(),
    )  # fmt: skip
    return trips


def _min_vehicles_by_matching(trips: TripEnds, arcs: dict) -> int:
    """Fewest blocks, independently of the min-cost solvers: n - maximum matching
    (Hopcroft-Karp) of the feasible connections (minimum path cover of a DAG)."""
    n = len(trips)
    graph = sp.csr_matrix((np.ones(len(arcs)), tuple(np.array(list(arcs)).T)), shape=(n, n))
    return n - int((maximum_bipartite_matching(graph, perm_type="column") >= 0).sum())


def _published_is_feasible(trips: TripEnds, arcs: dict, blocks: list[list[str]]) -> bool:
    pos = {t: k for k, t in enumerate(trips.trip_id)}
    chains = [sorted(pos[t] for t in b) for b in blocks]
    chains = [sorted(c, key=lambda k: int(trips.start_s[k])) for c in chains]
    return all((a, b) in arcs for c in chains for a, b in itertools.pairwise(c))


def test_cli_build_without_block_id_infers_blocks(tmp_path, capsys, kingston):
    feed_dir, trip_ids, published = _slice(kingston, tmp_path / "slice", 6, drop_block_id=True)
    out = tmp_path / "inst"
    argv = ["instance", "build", "--gtfs", feed_dir, "--weather", WEATHER, "--service-date",
            WED.isoformat(), "--out", out]  # fmt: skip

    code, text, err = run(argv, capsys)  # without the flag: one line naming it
    assert code == 2 and err.count("\n") == 1 and "Traceback" not in err, err
    assert "trips.txt" in err and "publishes no block_id" in err
    assert "use `wrbus instance build --infer-blocks`" in err
    assert not out.exists() and text == ""

    code, text, err = run([*argv, "--infer-blocks"], capsys)
    assert code == 0, err
    trips = _raw_trip_ends(feed_dir)
    arcs = _all_pairs_feasible(trips, default_rules())
    expected = _min_vehicles_by_matching(trips, arcs)
    # the published blocking of these trips is one feasible schedule, so no more are needed
    assert _published_is_feasible(trips, arcs, published) and expected <= len(published)
    assert (f"blocks inferred (--infer-blocks; the feed publishes no block_id): {expected} "
            "vehicles") in text  # fmt: skip
    code, check, err = run(["instance", "check", out, "--json"], capsys)
    assert code == 0, err
    doc = json.loads(check)
    assert doc["blocks_inferred"] is True
    assert doc["trips"] == len(trip_ids)
    single = json.loads((out / "build_report.json").read_text())
    assert single["blocks_inferred"] is True and single["inferred_blocks"] == expected
    assert doc["blocks"] == expected and single["rejection_reasons"] == {}  # one-trip chains too
    meta = tomllib.loads((out / "instance.toml").read_text(encoding="utf-8"))
    assert meta["instance"]["blocks_inferred"] is True
    assert meta["instance"]["block_inference"]["inferred_blocks"] == expected
    assert meta["parameters"]["blocking"]["inferred_max_wait_s"] == 3600.0
    source = (out / "SOURCE.md").read_text(encoding="utf-8")
    assert "Vehicle blocks inferred" in source and "publishes no block_id" in source


def test_infer_blocks_ignores_a_published_block_id_and_says_so(tmp_path, capsys, kingston):
    feed_dir, trip_ids, published = _slice(kingston, tmp_path / "slice", 4, drop_block_id=False)
    out = tmp_path / "inst"
    argv = ["instance", "build", "--gtfs", feed_dir, "--weather", WEATHER, "--service-date",
            WED.isoformat(), "--out", out, "--infer-blocks"]  # fmt: skip
    code, text, err = run(argv, capsys)
    assert code == 0, err
    assert f"the feed's block_id on {len(trip_ids)} trips ignored" in text
    blocks = pd.read_parquet(out / "blocks.parquet")
    assert blocks["block_id"].str.startswith("inferred-").all()
    trips = _raw_trip_ends(feed_dir)
    arcs = _all_pairs_feasible(trips, default_rules())
    assert _published_is_feasible(trips, arcs, published)  # so inference needs no more blocks
    assert len(blocks) <= _min_vehicles_by_matching(trips, arcs) <= len(published)
    source = (out / "SOURCE.md").read_text(encoding="utf-8")
    assert f"block_id (on {len(trip_ids)} active trips) was ignored" in source
    code, check, _ = run(["instance", "check", out, "--json"], capsys)
    assert json.loads(check)["blocks_inferred"] is True
