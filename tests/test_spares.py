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
from wrbus_opt.optimise.plan import solve_menu
from wrbus_opt.optimise.risk import RiskSpec, risk_value
from wrbus_opt.parameters import make_parameters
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
    plan = solve_menu(menu, None, spec, spares=SpareInputs(table, usd))
    got = plan.objective_usd_per_day if plan.choice is not None else math.inf
    if math.isinf(want):
        assert plan.status == "infeasible"
    else:
        assert got == pytest.approx(want, rel=1e-6, abs=1e-6)
        # the simulator's dispatch of the plan's spares meets what the MILP claims
        if measure != "per-block":
            assert plan.in_sample_failure <= alpha + 1e-9
        assert plan.cost_breakdown is None or "spares" in plan.cost_breakdown
    plain = solve_menu(menu, None, spec)
    plain_cost = plain.objective_usd_per_day if plain.choice is not None else math.inf
    assert got <= plain_cost + 1e-6  # adding the lever never raises the optimum
    pricey = solve_menu(menu, None, spec, spares=SpareInputs(table, 1e6))
    if plain.choice is not None:  # spares too dear to buy: the plain optimum
        assert pricey.objective_usd_per_day == pytest.approx(plain_cost, rel=1e-9)
        assert pricey.spare_buses == []


def test_cases_are_not_vacuous():
    """Across the seeds the lever is used and lowers some optimum."""
    lowered = 0
    for seed in range(6):
        menu, table, usd = random_case(seed)
        spec = RiskSpec("fleet-mean", 0.0)
        a = solve_menu(menu, None, spec, spares=SpareInputs(table, usd))
        b = solve_menu(menu, None, spec)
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
    plain = solve_menu(menu, None, RiskSpec("fleet-mean", 0.5))
    assert solve_menu(menu, None, RiskSpec("fleet-mean", 0.5), spares=SpareInputs(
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
        solve_menu(menu, None, RiskSpec(), "extensive", spares=SpareInputs(table, usd))


def _doc_names() -> set[str]:
    from pathlib import Path

    root = Path(__file__).resolve().parents[1] / "formulations"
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
    from wrbus_opt.optimise.options import OptionSpace
    from wrbus_opt.optimise.validation import case_menu
    from wrbus_opt.optimise.validation import random_case as validation_case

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
        RiskSpec(measure, 0.2, k), site_chargers=site, min_risk=min_risk, robust=robust))  # fmt: skip
    names = {c.local_name for c in m.component_objects(
        (pyo.Var, pyo.Constraint, pyo.Objective, pyo.Set, pyo.RangeSet, pyo.Param,
         pyo.Expression), descend_into=True)}  # fmt: skip
    names = {nm for nm in names if not nm.endswith("_index")}
    assert {"spares", "rescue", "rescue_one", "spare_capacity"} <= names
    assert names - _doc_names() == set()
