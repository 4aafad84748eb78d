"""One model per alpha sweep (optimise/persistent.py): the re-solved model gives what a fresh
build per alpha gives, and the brute-force optimum."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from wrbus_opt.optimise.frontier import run_frontier
from wrbus_opt.optimise.menu import Menu, ModelOptions
from wrbus_opt.optimise.model.menu_model import build_model
from wrbus_opt.optimise.persistent import AlphaSweep
from wrbus_opt.optimise.settings import SolveSettings
from wrbus_opt.optimise.solve_plan import solve_menu
from wrbus_opt.simulate.risk import RISK_RHS_TOL, RiskSpec, risk_value

ALPHAS = (0.0, 0.05, 0.1, 0.2, 0.35, 0.5, 1.0)


def _random_menu(seed: int, n_blocks: int = 4, n_opts: int = 3, n_s: int = 8) -> Menu:
    rng = np.random.default_rng(seed)
    n = n_blocks * n_opts
    block = np.repeat(np.arange(n_blocks), n_opts)
    fail = rng.random((n, n_s)) < rng.uniform(0.1, 0.6)
    fail[::n_opts] = False  # every block has a safe (usually dear) option: alpha = 0 is feasible
    cost = rng.integers(1, 9, n).astype(float) + 10.0 * (np.arange(n) % n_opts == 0)
    w = rng.dirichlet(np.ones(n_s))
    groups = np.arange(n_s) % 2
    return Menu(
        block_ids=tuple(f"b{b}" for b in range(n_blocks)), option_block=block,
        opportunity_charging=np.zeros(n, bool), heater=np.zeros(n, bool), buffer=np.ones(n),
        option_terminals=tuple(() for _ in range(n)), fail=fail, fuel_l=np.zeros(n),
        cost_usd_per_day=cost, weights=w, day_index=np.zeros(n_s, dtype=np.int64),
        scenario_group=groups, group_labels=("w0", "w1"),
    )  # fmt: skip


def _brute(menu: Menu, spec: RiskSpec) -> float:
    best = math.inf
    for combo in itertools.product(*(menu.block_options(b) for b in range(menu.n_blocks))):
        c = np.array(combo)
        if risk_value(menu.fail[c], menu.weights, spec) <= spec.alpha + RISK_RHS_TOL:
            best = min(best, float(menu.cost_usd_per_day[c].sum()))
    return best


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("measure", ["fleet-mean", "per-block", "joint"])
def test_resolved_model_equals_fresh_builds_and_brute_force(seed: int, measure: str) -> None:
    menu = _random_menu(seed)
    jf = "bigm" if measure == "joint" else "strengthened"  # the joint rows with a rhs-only alpha
    sweep = AlphaSweep(menu, None, measure, 1, SolveSettings(profile="highs"), joint_formulation=jf)
    assert sweep.persistent
    warm = None
    for a in sorted(ALPHAS):
        spec = RiskSpec(measure, a, 1, jf)
        p = sweep.solve(a, warm)
        f = solve_menu(menu, None, spec, SolveSettings(profile="highs"), warm_choice=warm)
        best = _brute(menu, spec)
        assert p.status == f.status
        if math.isinf(best):
            assert p.status == "infeasible" and p.choice is None
            assert p.min_achievable_risk == pytest.approx(f.min_achievable_risk)
            continue
        assert p.status == "optimal"
        assert p.objective_usd_per_day == pytest.approx(best, abs=1e-6)
        assert f.objective_usd_per_day == pytest.approx(best, abs=1e-6)
        assert p.choice == f.choice  # same model, same solver settings: the same vertex
        assert p.in_sample_failure == f.in_sample_failure
        warm = p.choice
    assert sweep.n_builds == 1


@pytest.mark.parametrize("seed", range(4))
def test_robust_sweep_equals_fresh_builds(seed: int) -> None:
    menu = _random_menu(seed + 10)
    sweep = AlphaSweep(menu, None, "fleet-mean", 0, SolveSettings(profile="highs", robust=True))
    for a in ALPHAS:  # any order, no MIP start
        p = sweep.solve(a)
        f = solve_menu(menu, None, RiskSpec("fleet-mean", a, 0), SolveSettings(profile="highs", robust=True))
        assert (p.status, p.choice, p.robust) == (f.status, f.choice, f.robust)
        assert p.objective_usd_per_day == pytest.approx(f.objective_usd_per_day, nan_ok=True)


def test_the_strengthened_joint_rows_are_rebuilt_per_alpha() -> None:
    """Their quantile big-M depend on alpha: the sweep builds a fresh model per alpha (same
    plans as solve_menu) and a mutable alpha is refused."""
    menu = _random_menu(3)
    sweep = AlphaSweep(menu, None, "joint", 0, SolveSettings(profile="highs"))
    assert not sweep.persistent
    for a in (0.0, 0.2, 0.5):
        p = sweep.solve(a)
        f = solve_menu(menu, None, RiskSpec("joint", a, 0), SolveSettings(profile="highs"))
        assert (p.status, p.choice) == (f.status, f.choice)
    assert sweep.n_builds == 3
    with pytest.raises(ValueError, match="mutable alpha"):
        build_model(menu, ModelOptions(RiskSpec("joint", 0.1, 0), mutable_alpha=True))


def test_mutable_alpha_is_the_rhs() -> None:
    m = build_model(_random_menu(1), ModelOptions(RiskSpec("fleet-mean", 0.2), mutable_alpha=True))
    assert m.risk_alpha.value == 0.2 + RISK_RHS_TOL
    assert m.risk_fleet_mean.upper is m.risk_alpha


def test_frontier_with_one_model_equals_fresh_builds() -> None:
    menu = _random_menu(5, n_blocks=5)
    a = run_frontier(menu, ALPHAS, RiskSpec("fleet-mean", 1.0, 0), SolveSettings(profile="highs"))
    fresh = AlphaSweep(menu, None, settings=SolveSettings(profile="highs"), persistent=False)
    b = run_frontier(menu, ALPHAS, RiskSpec("fleet-mean", 1.0, 0), SolveSettings(profile="highs"),
                     sweep=fresh)
    assert fresh.n_builds == len(ALPHAS)
    assert a[0].equals(b[0])
    assert [p.choice for p in a[1]] == [p.choice for p in b[1]]
