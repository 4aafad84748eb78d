"""Spare buses (issue 13; formulations/spares.md): the rescue kernel against a from-the-
definition re-implementation, the simulator's dispatch against brute force, the MILP against
brute force over options x spare counts x per-scenario rescue assignments, and the lever never
raising the optimum."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from wrbus_opt.optimise.menu import Menu
from wrbus_opt.optimise.model.spares import SpareInputs, build_spares_model, spare_usd_per_day
from wrbus_opt.optimise.settings import SolveSettings
from wrbus_opt.optimise.solve_plan import solve_menu
from wrbus_opt.parameters import make_parameters
from wrbus_opt.simulate.risk import RiskSpec, risk_value
from wrbus_opt.simulate.spare_dispatch import RescueTable, dispatch

# --- brute force helpers -----------------------------------------------------------------


def max_overlap(intervals: list[tuple[float, float]]) -> int:
    """Most half-open intervals covering one instant (checked at every start)."""
    return max((sum(1 for a, z in intervals if a <= t < z) for t, _ in intervals), default=0)


def feasible_sets(rows: list[tuple[int, int, float, float]], counts: dict[int, int]) -> list[set]:
    """Every set of rescued blocks of one scenario: each block takes none or one of its rows
    ``(block, location, start, end)``; at every location at most ``counts[l]`` spares busy at
    once (an interval graph with clique <= n is n-colourable: n identical spares suffice)."""
    blocks = sorted({r[0] for r in rows})
    per = [[None] + [r for r in rows if r[0] == b] for b in blocks]
    out = []
    for pick in itertools.product(*per):
        chosen = [r for r in pick if r is not None]
        if all(max_overlap([(a, z) for (_, lo, a, z) in chosen if lo == loc]) <= n
               for loc, n in counts.items()) and all(r[1] in counts for r in chosen):  # fmt: skip
            out.append({r[0] for r in chosen})
    return out


def latest_swaps(table: RescueTable) -> RescueTable:
    """The model's candidate of each (option, scenario): its latest swap (spares.md)."""
    best: dict[tuple[int, int], int] = {}
    for i in range(len(table)):
        key = (int(table.key[i]), int(table.scenario[i]))
        j = best.get(key)
        if j is None or (table.start_s[i], -table.location[i]) > (table.start_s[j],
                                                                  -table.location[j]):  # fmt: skip
            best[key] = i
    return table.take(np.array(sorted(best.values()), dtype=np.int64))


def brute_optimum(menu: Menu, table: RescueTable, usd: float, spec: RiskSpec, n_max: int = 2
                  ) -> float:  # fmt: skip
    """Cheapest (choice, spare counts, per-scenario rescues) meeting ``spec`` (inf: none), each
    failing (option, scenario) rescued at most at its latest swap."""
    table = latest_swaps(table)
    locs = sorted({int(v) for v in table.location})
    w = np.asarray(menu.weights)
    best = math.inf
    for choice in itertools.product(*(menu.block_options(b) for b in range(menu.n_blocks))):
        base_cost = float(np.asarray(menu.cost_usd_per_day)[list(choice)].sum())
        fail0 = np.asarray(menu.fail, bool)[list(choice)]
        for ns in itertools.product(range(n_max + 1), repeat=len(locs)):
            cost = base_cost + usd * sum(ns)
            if cost >= best:
                continue
            counts = {lo: n for lo, n in zip(locs, ns, strict=True) if n > 0}
            per_s = []
            for s in range(menu.n_scenarios):
                rows = [(b, int(table.location[i]), table.start_s[i], table.end_s[i])
                        for i in range(len(table)) for b in range(menu.n_blocks)
                        if table.key[i] == choice[b] and table.scenario[i] == s and fail0[b, s]]  # fmt: skip
                per_s.append(feasible_sets(rows, counts) if counts else [set()])
            for combo in itertools.product(*per_s):
                fail = fail0.copy()
                for s, rescued in enumerate(combo):
                    fail[list(rescued), s] = False
                if risk_value(fail, w, spec) <= spec.alpha + 1e-9:
                    best = cost
                    break
    return best


def random_case(seed: int, n_blocks: int = 2, n_opts: int = 2, n_s: int = 3, n_loc: int = 2):
    rng = np.random.default_rng(seed)
    ob = np.repeat(np.arange(n_blocks), n_opts)
    n = len(ob)
    fail = rng.random((n, n_s)) < 0.6
    cost = np.round(rng.uniform(1, 10, n), 2)
    menu = Menu(
        block_ids=tuple(f"b{i}" for i in range(n_blocks)), option_block=ob,
        opportunity_charging=np.zeros(n, bool), heater=np.zeros(n, bool), buffer=np.ones(n),
        option_terminals=((),) * n, fail=fail, fuel_l=np.zeros(n), cost_usd_per_day=cost,
        weights=np.full(n_s, 1.0 / n_s), day_index=np.zeros(n_s, np.int64),
        terminal_ids=tuple(f"T{i}" for i in range(n_loc)),
    )  # fmt: skip
    rows = []
    for o, s in zip(*np.nonzero(fail), strict=True):
        for loc in range(n_loc):
            if rng.random() < 0.6:
                a = float(rng.integers(0, 4))
                rows.append((o, s, loc, a, a + float(rng.integers(1, 4))))
    cols = list(zip(*rows, strict=True)) if rows else [[]] * 5
    table = RescueTable(np.array(cols[0], np.int64), np.array(cols[1], np.int64),
                        np.array(cols[2], np.int64), np.array(cols[3], float),
                        np.array(cols[4], float))  # fmt: skip
    return menu, table, round(float(rng.uniform(0.5, 4.0)), 2)


# --- dispatch ------------------------------------------------------------------------------


@pytest.mark.parametrize("seed", range(12))
def test_dispatch_rescues_the_brute_force_maximum(seed):
    rng = np.random.default_rng(100 + seed)
    n_b, n_loc = 5, 2
    rows = []
    for b in range(n_b):
        for loc in range(n_loc):
            if rng.random() < 0.7:
                a = float(rng.integers(0, 5))
                rows.append((b, loc, a, a + float(rng.integers(1, 5))))
    counts = {0: int(rng.integers(1, 3)), 1: int(rng.integers(0, 2))}
    counts = {k: v for k, v in counts.items() if v > 0}
    t = RescueTable(np.array([r[0] for r in rows]), np.zeros(len(rows), np.int64),
                    np.array([r[1] for r in rows]), np.array([r[2] for r in rows]),
                    np.array([r[3] for r in rows]))  # fmt: skip
    got = dispatch(t, counts, n_b, 1)[:, 0]
    want = max(len(s) for s in feasible_sets(rows, counts))
    assert got.sum() == want
    # the dispatched set itself is feasible
    assert set(np.nonzero(got)[0]) in [set(s) for s in feasible_sets(rows, counts)]


def test_one_spare_cannot_rescue_two_overlapping_blocks():
    t = RescueTable(np.array([0, 1]), np.array([0, 0]), np.array([0, 0]),
                    np.array([100.0, 150.0]), np.array([200.0, 300.0]))  # fmt: skip
    assert dispatch(t, {0: 1}, 2, 1).sum() == 1
    assert dispatch(t, {0: 2}, 2, 1).sum() == 2
    # touching intervals (half-open) share one spare
    t2 = RescueTable(np.array([0, 1]), np.array([0, 0]), np.array([0, 0]),
                     np.array([100.0, 200.0]), np.array([200.0, 300.0]))  # fmt: skip
    assert dispatch(t2, {0: 1}, 2, 1).sum() == 2


# --- the MILP ------------------------------------------------------------------------------


@pytest.mark.parametrize("measure,alpha,k", [("fleet-mean", 0.2, 0), ("fleet-mean", 0.0, 0),
                                             ("per-block", 0.34, 0), ("joint", 0.34, 0),
                                             ("joint", 0.0, 1)])  # fmt: skip
@pytest.mark.parametrize("seed", range(6))
def test_milp_matches_brute_force_and_never_costs_more(seed, measure, alpha, k):
    menu, table, usd = random_case(seed)
    spec = RiskSpec(measure, alpha, k)
    want = brute_optimum(menu, table, usd, spec)
    plan = solve_menu(menu, None, spec, SolveSettings(), spares=SpareInputs(table, usd))
    got = plan.objective_usd_per_day if plan.choice is not None else math.inf
    if math.isinf(want):
        assert plan.status == "infeasible"
    else:
        assert got == pytest.approx(want, rel=1e-6, abs=1e-6)
        # the simulator's dispatch of the plan's spares meets what the MILP claims
        if measure != "per-block":
            assert plan.in_sample_failure <= alpha + 1e-9
        assert plan.cost_breakdown is None or "spares" in plan.cost_breakdown
        # the reported cost is the plan's own: its options and its (whole) spares, exactly
        n_spares = sum(int(r["count"]) for r in plan.spare_buses)
        own = float(np.asarray(menu.cost_usd_per_day)[list(plan.choice)].sum()) + usd * n_spares
        assert got == pytest.approx(own, rel=1e-12, abs=1e-9)
    plain = solve_menu(menu, None, spec, SolveSettings())
    plain_cost = plain.objective_usd_per_day if plain.choice is not None else math.inf
    assert got <= plain_cost + 1e-6  # adding the lever never raises the optimum
    pricey = solve_menu(menu, None, spec, SolveSettings(), spares=SpareInputs(table, 1e6))
    if plain.choice is not None:  # spares too dear to buy: the plain optimum
        assert pricey.objective_usd_per_day == pytest.approx(plain_cost, rel=1e-9)
        assert pricey.spare_buses == []


def test_cases_are_not_vacuous():
    """Across the seeds the lever is used and lowers some optimum."""
    lowered = 0
    for seed in range(6):
        menu, table, usd = random_case(seed)
        spec = RiskSpec("fleet-mean", 0.0)
        a = solve_menu(menu, None, spec, SolveSettings(), spares=SpareInputs(table, usd))
        b = solve_menu(menu, None, spec, SolveSettings())
        cost_b = b.objective_usd_per_day if b.choice is not None else math.inf
        if a.choice is not None and a.objective_usd_per_day < cost_b - 1e-6:
            lowered += 1
            assert a.spare_buses and all(r["count"] >= 1 for r in a.spare_buses)
    assert lowered >= 1


def test_model_names_and_no_candidates():
    menu, table, usd = random_case(0)
    empty = table.take(np.zeros(0, dtype=np.int64))
    from wrbus_opt.optimise.menu import ModelOptions

    m = build_spares_model(menu, SpareInputs(empty, usd), ModelOptions(RiskSpec("joint", 0.5)))
    assert len(m.rescue) == 0 and len(m.spares) == 0
    plain = solve_menu(menu, None, RiskSpec("fleet-mean", 0.5), SolveSettings())
    assert solve_menu(menu, None, RiskSpec("fleet-mean", 0.5), SolveSettings(), spares=SpareInputs(
        empty, usd)).objective_usd_per_day == pytest.approx(plain.objective_usd_per_day)  # fmt: skip


def test_spare_cost_from_the_catalogue():
    p = make_parameters({"spare_bus_capital_usd": 365000.0, "discount_rate": 0.0,
                         "spare_bus_lifetime_years": 1.0, "spare_driver_hours_per_day": 2.0,
                         "driver_usd_per_h": 10.0})  # fmt: skip
    assert spare_usd_per_day(p) == pytest.approx(1000.0 + 20.0)


def test_extensive_formulation_refuses_spares():
    from wrbus_opt.errors import InputError

    menu, table, usd = random_case(0)
    with pytest.raises(InputError, match="--spare-buses"):
        solve_menu(menu, None, RiskSpec(), SolveSettings(formulation="extensive"), spares=SpareInputs(table, usd))


def _doc_names() -> set[str]:
    from pathlib import Path

    root = Path(__file__).resolve().parents[2] / "formulations"
    text = "\n".join(p.read_text(encoding="utf-8") for p in root.glob("*.md"))
    import re

    return set(re.findall(r"`([A-Za-z_][A-Za-z0-9_]*)", text))


@pytest.mark.parametrize("measure,k", [("fleet-mean", 0), ("per-block", 0), ("joint", 0),
                                       ("joint", 1)])  # fmt: skip
@pytest.mark.parametrize("site,robust,min_risk", [(False, False, False), (True, False, False),
                                                  (False, True, False), (False, False, True)])  # fmt: skip
def test_every_spares_model_component_is_named_in_formulations(measure, k, site, robust,
                                                               min_risk):  # fmt: skip
    import dataclasses

    import pyomo.environ as pyo

    from wrbus_opt.optimise.menu import ModelOptions
    from wrbus_opt.simulate.options import OptionSpace
    from wrbus_opt.validation.ladder import case_menu
    from wrbus_opt.validation.ladder import random_case as validation_case

    mn, _ = case_menu(validation_case(5, n_blocks=3, n_trips=3, n_scenarios=8),
                      OptionSpace(site_chargers=site))  # fmt: skip
    if robust:
        mn = dataclasses.replace(mn, scenario_group=np.arange(mn.n_scenarios) % 2,
                                 group_labels=("w1", "w2"))  # fmt: skip
    o, s = np.nonzero(mn.fail)
    n = len(o)
    assert n > 0
    table = RescueTable(o, s, np.arange(n) % 2, np.arange(n, dtype=float),
                        np.arange(n, dtype=float) + 3.0)  # fmt: skip
    m = build_spares_model(mn, SpareInputs(table, 5.0), ModelOptions(
        RiskSpec(measure, 0.2, k), site_chargers=site, min_risk=min_risk, robust=robust),
        max_total=3)  # fmt: skip
    names = {c.local_name for c in m.component_objects(
        (pyo.Var, pyo.Constraint, pyo.Objective, pyo.Set, pyo.RangeSet, pyo.Param,
         pyo.Expression), descend_into=True)}  # fmt: skip
    names = {nm for nm in names if not nm.endswith("_index")}
    assert {"spares", "rescue", "rescue_one", "spare_capacity", "spare_total"} <= names
    assert names - _doc_names() == set()


# --- spare-aware dominance and the spare-count bound (spare_dominance.py, spare_bound.py) ----


def dominated_case(seed: int, n_blocks: int = 2, n_s: int = 3, n_loc: int = 2):
    """:func:`random_case` with a third option per block that costs more than option 0,
    fails wherever option 0 does (and maybe more) and whose candidates are option 0's with
    the busy intervals widened: often (not always: the latest swap may move) dominated."""
    rng = np.random.default_rng(1000 + seed)
    menu, table, usd = random_case(seed, n_blocks, 2, n_s, n_loc)
    fail0 = np.asarray(menu.fail, bool)
    cost0 = np.asarray(menu.cost_usd_per_day, float)
    fail, cost, ob, rows = [], [], [], []
    for b in range(n_blocks):
        for j in range(2):
            fail.append(fail0[2 * b + j])
            cost.append(cost0[2 * b + j])
            ob.append(b)
        fail.append(fail0[2 * b] | (rng.random(n_s) < 0.3))
        cost.append(cost0[2 * b] + float(rng.integers(0, 3)))
        ob.append(b)
    new = {o: 3 * (o // 2) + o % 2 for o in range(2 * n_blocks)}
    for i in range(len(table)):
        o, s, lo = int(table.key[i]), int(table.scenario[i]), int(table.location[i])
        a, z = float(table.start_s[i]), float(table.end_s[i])
        rows.append((new[o], s, lo, a, z))
        if o % 2 == 0:
            rows.append((3 * (o // 2) + 2, s, lo, a - float(rng.integers(0, 2)),
                         z + float(rng.integers(0, 2))))  # fmt: skip
    for b in range(n_blocks):  # the extra failures of the third option: own candidates
        for s in np.nonzero(fail[3 * b + 2] & ~fail[3 * b])[0]:
            if rng.random() < 0.6:
                a = float(rng.integers(0, 4))
                rows.append((3 * b + 2, int(s), int(rng.integers(0, n_loc)), a, a + 2.0))
    n = len(ob)
    import dataclasses

    menu = dataclasses.replace(
        menu, option_block=np.array(ob), opportunity_charging=np.zeros(n, bool),
        heater=np.zeros(n, bool), buffer=np.ones(n), option_terminals=((),) * n,
        fail=np.array(fail), fuel_l=np.zeros(n), cost_usd_per_day=np.array(cost))  # fmt: skip
    cols = list(zip(*rows, strict=True))
    table = RescueTable(np.array(cols[0], np.int64), np.array(cols[1], np.int64),
                        np.array(cols[2], np.int64), np.array(cols[3], float),
                        np.array(cols[4], float))  # fmt: skip
    return menu, table, usd


def covers_by_definition(menu: Menu, usable: RescueTable, j: int, i: int) -> bool:
    """``j`` dominates ``i`` with spares, straight from spares.md "Spare-aware dominance"."""
    fail = np.asarray(menu.fail, bool)
    if menu.option_block[j] != menu.option_block[i] or menu.cost_usd_per_day[j] > \
            menu.cost_usd_per_day[i] or np.any(fail[j] & ~fail[i]):  # fmt: skip
        return False
    cand = {(int(usable.key[r]), int(usable.scenario[r])): r for r in range(len(usable))}
    for s in range(menu.n_scenarios):
        ri = cand.get((i, s))
        if not fail[j, s] or ri is None:
            continue
        rj = cand.get((j, s))
        if rj is None or usable.location[rj] != usable.location[ri] or not (
                usable.start_s[ri] <= usable.start_s[rj] and usable.end_s[rj] <= usable.end_s[ri]):  # fmt: skip
            return False
    return True


@pytest.mark.parametrize("seed", range(10))
def test_spare_dominators_follow_the_definition(seed):
    from wrbus_opt.optimise.spare_dominance import prune_spares, spare_dominators

    menu, table, usd = dominated_case(seed)
    usable = SpareInputs(table, usd).usable(menu)
    dom = spare_dominators(menu, usable)
    for i, j in enumerate(dom):
        if j >= 0:
            assert dom[j] < 0 and covers_by_definition(menu, usable, int(j), i)
    pruned = prune_spares(menu, usable)
    assert np.array_equal(pruned.kept, np.nonzero(dom < 0)[0])
    # the kept options' candidates, re-keyed, and nothing else
    want = sorted((int(pruned.kept[k]), int(s), int(lo)) for k, s, lo in zip(
        pruned.rescues.key, pruned.rescues.scenario, pruned.rescues.location, strict=True))  # fmt: skip
    have = sorted((int(k), int(s), int(lo)) for k, s, lo in zip(
        usable.key, usable.scenario, usable.location, strict=True) if dom[int(k)] < 0)  # fmt: skip
    assert want == have


@pytest.mark.parametrize("measure,alpha,k", [("fleet-mean", 0.2, 0), ("fleet-mean", 0.0, 0),
                                             ("per-block", 0.34, 0), ("joint", 0.34, 0),
                                             ("joint", 0.0, 1)])  # fmt: skip
@pytest.mark.parametrize("seed", range(6))
def test_pruned_spare_model_matches_brute_force(seed, measure, alpha, k):
    menu, table, usd = dominated_case(seed)
    spec = RiskSpec(measure, alpha, k)
    want = brute_optimum(menu, table, usd, spec)
    plan = solve_menu(menu, None, spec, SolveSettings(), spares=SpareInputs(table, usd))
    if math.isinf(want):
        assert plan.status == "infeasible"
    else:
        assert plan.objective_usd_per_day == pytest.approx(want, rel=1e-6, abs=1e-6)
        if measure != "per-block":
            assert plan.in_sample_failure <= alpha + 1e-9
        sp = plan.provenance["spares"]
        # N_max bounds the plan's spares; the count is within what the bound allows
        assert sum(r["count"] for r in plan.spare_buses) <= sp.get("max_spares", math.inf)


def test_dominance_and_bound_cases_are_not_vacuous():
    """Across the seeds spare-aware dominance removes options and the spare model still
    buys spares (so the pruned model is exercised, not only the plan without spares)."""
    from wrbus_opt.optimise.spare_dominance import spare_dominators

    removed = bought = proved_none = bounded = 0
    for seed in range(6):
        menu, table, usd = dominated_case(seed)
        removed += int((spare_dominators(menu, SpareInputs(table, usd).usable(menu)) >= 0).sum())
        plan = solve_menu(menu, None, RiskSpec("fleet-mean", 0.34), SolveSettings(), spares=SpareInputs(table, usd))  # fmt: skip
        bought += bool(plan.spare_buses)
        n_max = plan.provenance["spares"].get("max_spares")
        proved_none += n_max == 0  # the bound alone proves the plan without spares optimal
        bounded += n_max is not None and n_max >= 1 and bool(plan.spare_buses)
    assert removed >= 3 and bought >= 1 and proved_none >= 1 and bounded >= 1


def test_max_spares_bound():
    from wrbus_opt.optimise.spare_bound import lower_bound_usd, max_spares

    assert max_spares(100.0, 40.0, 30.0) == 2  # (100 - 40) / 30: a tie is allowed
    assert max_spares(100.0, 40.0, 31.0) == 1
    assert max_spares(100.0, 100.0, 5.0) == 0
    assert lower_bound_usd(200.0, 0.01) == pytest.approx(198.0)
    with pytest.raises(ValueError):
        max_spares(1.0, 0.0, 0.0)


@pytest.mark.parametrize("measure,alpha,k", [("fleet-mean", 0.1, 0), ("per-block", 0.3, 0),
                                             ("joint", 0.2, 1)])  # fmt: skip
@pytest.mark.parametrize("site", [False, True])
@pytest.mark.parametrize("seed", range(3))
def test_pruned_and_bounded_solve_equals_the_unpruned_model(seed, site, measure, alpha, k):
    """On kernel-scored validation menus (with and without siting): the solve with
    spare-aware dominance and ``spare_total`` reaches the optimum of the spare model on every
    option and candidate."""
    from wrbus_opt.optimise.menu import ModelOptions
    from wrbus_opt.optimise.solve import load_profile, solve_model
    from wrbus_opt.simulate.options import OptionSpace
    from wrbus_opt.validation.ladder import case_menu
    from wrbus_opt.validation.ladder import random_case as validation_case

    mn, _ = case_menu(validation_case(seed, n_blocks=3, n_trips=3, n_scenarios=8),
                      OptionSpace(site_chargers=site))  # fmt: skip
    rng = np.random.default_rng(seed)
    o, s = np.nonzero(mn.fail)
    keep = rng.random(len(o)) < 0.8
    o, s = o[keep], s[keep]
    start = rng.integers(0, 6, len(o)).astype(float)
    table = RescueTable(o, s, rng.integers(0, 2, len(o)), start,
                        start + rng.integers(1, 4, len(o)))  # fmt: skip
    spec = RiskSpec(measure, alpha, k)
    usd = float(np.median(mn.cost_usd_per_day)) + 1.0
    plan = solve_menu(mn, None, spec, SolveSettings(site_chargers=site), spares=SpareInputs(table, usd))
    m = build_spares_model(mn, SpareInputs(table, usd), ModelOptions(spec, site_chargers=site))
    out = solve_model(m, load_profile("highs"))
    if out.status == "infeasible":
        assert plan.status == "infeasible"
    else:
        assert out.status == "optimal" and plan.status == "optimal"
        assert plan.objective_usd_per_day == pytest.approx(out.objective, rel=1e-6, abs=1e-6)
