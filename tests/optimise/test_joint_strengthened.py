"""The strengthened joint chance constraint against the big-M one, brute force and its own
presolve claims (formulations/risk.md, "Joint: strengthened formulation").

Known optima come from enumerating every combination of options (never copied from a run).
"""

from __future__ import annotations

import dataclasses
import itertools
import shutil
from pathlib import Path

import numpy as np
import pytest

from wrbus_opt.optimise.config import SolveConfig
from wrbus_opt.optimise.dominance import dominators, prune_menu
from wrbus_opt.optimise.menu import Menu
from wrbus_opt.optimise.model.joint import joint_bounds
from wrbus_opt.optimise.settings import SolveSettings
from wrbus_opt.optimise.solve_plan import solve_menu
from wrbus_opt.simulate.options import OptionSpace
from wrbus_opt.simulate.risk import RiskSpec, risk_value
from wrbus_opt.validation.ladder import brute_force, case_menu, load_case, random_case

REL_TOL = 1e-6
REPO = Path(__file__).resolve().parents[2]


def _close(a: float, b: float) -> bool:
    return abs(a - b) <= REL_TOL * max(1.0, abs(b))


def _menu(fail: np.ndarray, cost: np.ndarray, block: np.ndarray, weights=None) -> Menu:
    n, n_s = fail.shape
    w = np.full(n_s, 1 / n_s) if weights is None else np.asarray(weights, float)
    return Menu(
        block_ids=tuple(f"b{b}" for b in range(block.max() + 1)), option_block=block,
        opportunity_charging=np.zeros(n, bool), heater=np.zeros(n, bool), buffer=np.ones(n),
        option_terminals=tuple(() for _ in range(n)), fail=fail, fuel_l=np.zeros(n),
        cost_usd_per_day=cost, weights=w, day_index=np.zeros(n_s, dtype=np.int64),
    )  # fmt: skip


def _random_menu(seed: int, n_blocks: int = 3, n_opts: int = 4, n_s: int = 6) -> Menu:
    rng = np.random.default_rng(seed)
    block = np.repeat(np.arange(n_blocks), n_opts)
    fail = rng.random((n_blocks * n_opts, n_s)) < rng.uniform(0.2, 0.7)
    cost = rng.integers(0, 6, n_blocks * n_opts).astype(float)  # ties on purpose
    w = rng.dirichlet(np.ones(n_s)) if seed % 2 else None
    return _menu(fail, cost, block, w)


def _enumerate(menu: Menu, spec: RiskSpec) -> tuple[float, list[tuple[int, ...]]]:
    """Least cost meeting ``spec`` over every combination, and every feasible combination."""
    per_block = [menu.block_options(b) for b in range(menu.n_blocks)]
    best, feasible = np.inf, []
    for combo in itertools.product(*per_block):
        c = np.array(combo)
        if risk_value(menu.fail[c], menu.weights, spec) <= spec.alpha + 1e-9:
            feasible.append(tuple(int(v) for v in c))
            best = min(best, float(menu.cost_usd_per_day[c].sum()))
    return best, feasible


def _both(menu: Menu, spec: RiskSpec, site: bool = False, en=None, form: str = "menu"):
    old = solve_menu(menu, en, dataclasses.replace(spec, joint_formulation="bigm"), SolveSettings(formulation=form, site_chargers=site))
    new = solve_menu(menu, en, spec, SolveSettings(formulation=form, site_chargers=site))
    return old, new


@pytest.mark.parametrize("seed", range(12))
@pytest.mark.parametrize("k", [0, 1, 2])
def test_random_menus_brute_force(seed: int, k: int) -> None:
    menu = _random_menu(seed)
    for alpha in (0.0, 0.2, 0.4):
        spec = RiskSpec("joint", alpha, k)
        best, _ = _enumerate(menu, spec)
        old, new = _both(menu, spec)
        if np.isinf(best):
            assert old.status == new.status == "infeasible"
            assert new.min_achievable_risk == pytest.approx(old.min_achievable_risk)
            continue
        assert old.status == new.status == "optimal"
        assert new.mip_gap == pytest.approx(0.0, abs=1e-6)
        assert _close(new.objective_usd_per_day, best), (seed, k, alpha)
        assert _close(old.objective_usd_per_day, best), (seed, k, alpha)
        # the plan read back is one of the original menu's options and meets the target
        c = np.array(new.choice)
        assert all(menu.option_block[o] == b for b, o in enumerate(c))
        assert risk_value(menu.fail[c], menu.weights, spec) <= alpha + 1e-9


@pytest.mark.parametrize("seed", range(12))
@pytest.mark.parametrize("k", [0, 1, 2])
def test_quantile_bound_holds_for_every_feasible_plan(seed: int, k: int) -> None:
    menu = _random_menu(seed)
    for alpha in (0.0, 0.2, 0.4):
        spec = RiskSpec("joint", alpha, k)
        jb = joint_bounds(menu.fail, menu.option_block, menu.n_blocks, menu.weights, k, alpha)
        _, feasible = _enumerate(menu, spec)
        for combo in feasible:
            count = menu.fail[np.array(combo)].sum(axis=0)
            assert np.all(count <= jb.q), (seed, k, alpha, combo)
        assert np.all(jb.q <= jb.n_can)


def test_quantile_bound_by_hand() -> None:
    # 2 blocks x 2 options, 4 scenarios of 1/4; option 0 of each block fails in s0..s2,
    # option 1 never fails. alpha 0.25 (one scenario may break), k = 0: a plan with a block on
    # option 0 breaks 3 scenarios, so no feasible plan fails anything: q = 0 everywhere.
    fail = np.array([[1, 1, 1, 0], [0, 0, 0, 0], [1, 1, 1, 0], [0, 0, 0, 0]], dtype=bool)
    jb = joint_bounds(fail, np.array([0, 0, 1, 1]), 2, np.full(4, 0.25), 0, 0.25)
    assert jb.n_can.tolist() == [2, 2, 2, 0]
    assert jb.q.tolist() == [0, 0, 0, 0]
    # the big-M without a target (min-risk problem) stays n_s
    assert joint_bounds(fail, np.array([0, 0, 1, 1]), 2, np.full(4, 0.25), 0,
                        None).q.tolist() == [2, 2, 2, 0]  # fmt: skip


def test_pruned_options_are_dominated() -> None:
    # block 0: option 1 costs more and fails in a superset of option 0's scenarios: pruned;
    # option 2 is cheaper than option 0 but fails elsewhere: kept. Block 1: two equal options:
    # exactly one is kept.
    fail = np.array([[1, 0, 0], [1, 1, 0], [0, 0, 1], [0, 1, 0], [0, 1, 0]], dtype=bool)
    cost = np.array([2.0, 3.0, 1.0, 4.0, 4.0])
    menu = _menu(fail, cost, np.array([0, 0, 0, 1, 1]))
    dom = dominators(menu)
    assert dom.tolist() == [-1, 0, -1, -1, 3]
    n_pruned = 0
    for seed in range(20):  # every pruned option names a kept, really dominating option
        m = _random_menu(seed, n_opts=6)
        d = dominators(m)
        n_pruned += int(np.sum(d >= 0))
        for i in np.nonzero(d >= 0)[0]:
            j = d[i]
            assert d[j] == -1 and m.option_block[j] == m.option_block[i]
            assert m.cost_usd_per_day[j] <= m.cost_usd_per_day[i]
            assert not np.any(m.fail[j] & ~m.fail[i])
        # and pruning never changes the optimum (brute force on both menus)
        kept = np.nonzero(d < 0)[0]
        sub = prune_menu(m, kept)
        for k in (0, 1):
            spec = RiskSpec("joint", 0.3, k)
            assert _enumerate(sub, spec)[0] == _enumerate(m, spec)[0]
    assert n_pruned > 0  # the random menus do exercise the pruning


def test_sited_dominance_respects_chargers() -> None:
    # option 1 is cheaper and never fails but charges at terminal 0 for longer than option 0:
    # it does not dominate option 0; option 2 (dearer than 1) holds the charger inside option
    # 0's interval: it dominates 0 but not 1.
    fail = np.array([[1, 0], [0, 0], [0, 0]], dtype=bool)
    menu = dataclasses.replace(
        _menu(fail, np.array([5.0, 1.0, 2.0]), np.array([0, 0, 0])),
        opportunity_charging=np.array([True, True, True]),
        option_terminals=((0,), (0,), (0,)), terminal_ids=("T0",),
        interval_option=np.array([0, 1, 2]), interval_terminal=np.array([0, 0, 0]),
        interval_start_s=np.array([100.0, 50.0, 120.0]),
        interval_end_s=np.array([200.0, 200.0, 180.0]),
    )  # fmt: skip
    d = dominators(menu, site_chargers=True)
    assert d[1] == -1 and d[0] == 2  # option 2 dominates 0; option 1 holds more: kept
    sub = prune_menu(menu, np.nonzero(d < 0)[0])
    assert sub.interval_option.tolist() == [0, 1]
    assert sub.interval_start_s.tolist() == [50.0, 120.0]
    assert dominators(menu, site_chargers=False)[0] >= 0  # without siting it is dominated


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("site", [False, True])
def test_synthetic_cases_bigm_equals_strengthened(seed: int, site: bool) -> None:
    case = random_case(seed, n_blocks=3, n_scenarios=8)
    menu, en = case_menu(case, OptionSpace(buffer_levels=(1.0, 1.2), site_chargers=site))
    for k in (0, 1, 2):
        for alpha in (0.0, 0.125, 0.375):
            old, new = _both(menu, RiskSpec("joint", alpha, k), site)
            assert old.status == new.status
            if old.status == "optimal":
                assert _close(new.objective_usd_per_day, old.objective_usd_per_day)
            else:
                assert new.min_achievable_risk == pytest.approx(old.min_achievable_risk)


@pytest.mark.parametrize("seed", range(4))
def test_synthetic_joint_brute_force_through_the_kernel(seed: int) -> None:
    case = random_case(seed, n_blocks=3, n_scenarios=6)
    menu, en = case_menu(case, OptionSpace(buffer_levels=(1.0, 1.2)))
    for k, alpha in ((0, 0.0), (1, 1 / 6), (2, 1 / 3)):
        spec = RiskSpec("joint", alpha, k)
        brute = brute_force(case, menu, spec, False)
        plan = solve_menu(menu, en, spec, SolveSettings())
        if np.isinf(brute.cost_usd_per_day):
            assert plan.status == "infeasible"
        else:
            assert plan.status == "optimal"
            assert _close(plan.objective_usd_per_day, brute.cost_usd_per_day)


@pytest.mark.parametrize("case", ["tiny-1", "tiny-2"])
def test_validation_cases(case: str) -> None:
    c = load_case(REPO / "instances" / "validation" / case)
    for site in (False, True):
        menu, en = case_menu(c, OptionSpace(buffer_levels=(1.0, 1.2), site_chargers=site))
        for k in (0, 1, 2):
            old, new = _both(menu, RiskSpec("joint", 0.1, k), site)
            assert old.status == new.status
            if old.status == "optimal":
                assert _close(new.objective_usd_per_day, old.objective_usd_per_day)


def test_robust_winters_and_warm_start() -> None:
    menu = _random_menu(3, n_blocks=3, n_opts=5, n_s=8)
    menu = dataclasses.replace(menu, scenario_group=np.array([0, 0, 0, 0, 1, 1, 1, 1]),
                               group_labels=("a", "b"))  # fmt: skip
    spec = RiskSpec("joint", 0.25, 1)
    old = solve_menu(menu, None, dataclasses.replace(spec, joint_formulation="bigm"), SolveSettings(robust=True))  # fmt: skip
    new = solve_menu(menu, None, spec, SolveSettings(robust=True))
    assert old.status == new.status
    if old.status == "optimal":
        assert _close(new.objective_usd_per_day, old.objective_usd_per_day)
        # a warm start on options the presolve removed is mapped to their dominators
        warm = tuple(int(menu.block_options(b)[-1]) for b in range(menu.n_blocks))
        again = solve_menu(menu, None, spec, SolveSettings(robust=True), warm_choice=warm)
        assert _close(again.objective_usd_per_day, new.objective_usd_per_day)


@pytest.fixture(scope="module")
def kingston_prep(tmp_path_factory):
    from wrbus_opt.energy.physics.model import PhysicsModel
    from wrbus_opt.optimise.prepare import prepare

    folder = tmp_path_factory.mktemp("inst") / "kingston"
    shutil.copytree(REPO / "instances" / "kingston", folder)
    return prepare(folder, SolveConfig(site_chargers=True, winter_cv=False), PhysicsModel(), keep_energies=False)


@pytest.mark.slow
@pytest.mark.parametrize("k", [0, 2])  # k = 1 is covered by the synthetic cases (20 s here)
def test_kingston_bigm_equals_strengthened(kingston_prep, k: int) -> None:
    menu = kingston_prep.menu
    for site in (False, True):
        old, new = _both(menu, RiskSpec("joint", 0.1, k), site)
        assert old.status == new.status == "optimal"
        assert new.mip_gap == pytest.approx(0.0, abs=1e-6)
        assert _close(new.objective_usd_per_day, old.objective_usd_per_day), (k, site)


def _networkx_terminal_cliques(menu: Menu) -> dict[int, list[tuple[int, ...]]]:
    """The previous clique path (explicit interval graph, ``networkx.find_cliques``, option
    sets, sets inside another dropped): the reference the event sweep must equal."""
    import networkx as nx

    out: dict[int, list[tuple[int, ...]]] = {}
    for t in range(len(menu.terminal_ids)):
        idx = np.nonzero(np.asarray(menu.interval_terminal) == t)[0]
        if idx.size == 0:
            continue
        a, z = np.asarray(menu.interval_start_s)[idx], np.asarray(menu.interval_end_s)[idx]
        keep = [i for i in range(len(idx)) if z[i] > a[i]]
        g = nx.Graph()
        g.add_nodes_from(keep)
        g.add_edges_from(
            (i, j) for i in keep for j in keep if i < j and a[i] < z[j] and a[j] < z[i]
        )
        opts = {tuple(sorted({int(menu.interval_option[idx[i]]) for i in c}))
                for c in nx.find_cliques(g)}  # fmt: skip
        kept: list[tuple[int, ...]] = []
        for c in sorted(opts, key=len, reverse=True):
            if not any(set(c) <= set(k) for k in kept):
                kept.append(c)
        out[t] = sorted(kept)
    return out


@pytest.mark.slow
def test_kingston_sited_rows_and_optimum_unchanged(kingston_prep) -> None:
    from wrbus_opt.optimise.model.chargers import terminal_cliques

    menu = kingston_prep.menu
    assert len(menu.interval_option) > 0
    new = terminal_cliques(menu.interval_option, menu.interval_terminal, menu.interval_start_s,
                           menu.interval_end_s, len(menu.terminal_ids))  # fmt: skip
    assert new == _networkx_terminal_cliques(menu)  # the same rows, hence the same optimum
    # and solve_menu (which removes the dominated options of a sited menu) finds the optimum
    # of the full model, built and solved directly
    from wrbus_opt.optimise.menu import ModelOptions
    from wrbus_opt.optimise.model.menu_model import build_model
    from wrbus_opt.optimise.solve import load_profile, solve_model

    spec = RiskSpec("fleet-mean", 0.1)
    full = build_model(menu, ModelOptions(spec, site_chargers=True))
    out = solve_model(full, load_profile("highs"))
    plan = solve_menu(menu, None, spec, SolveSettings(formulation="menu", site_chargers=True))
    assert out.status == plan.status == "optimal"
    assert np.sum(dominators(menu, site_chargers=True) >= 0) > 0  # the pruning did act
    assert _close(plan.objective_usd_per_day, out.objective)
