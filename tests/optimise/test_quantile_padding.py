"""The quantile-padding baseline: padded energies, cheapest feasible option, and its peer."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd
import pytest
from tiny_instance import write_tiny_instance

from wrbus_opt.cli import main
from wrbus_opt.energy.physics.model import PhysicsModel
from wrbus_opt.optimise.api import prepare
from wrbus_opt.optimise.config import SolveConfig
from wrbus_opt.optimise.quantile_padding import (
    BASELINE_COLUMNS,
    cheapest_feasible,
    padded_draws,
    quantile_padding_plans,
)
from wrbus_opt.optimise.settings import SolveSettings
from wrbus_opt.optimise.solve_plan import solve_menu
from wrbus_opt.simulate.risk import RiskSpec, risk_value
from wrbus_opt.simulate.scoring import TripDraws

QS = (0.05, 0.2, 0.5, 0.95)  # on the tiny instance at 26 kWh the choice changes between 0.2 and 0.5


@pytest.fixture(scope="module")
def prepared(tmp_path_factory):
    folder = write_tiny_instance(
        tmp_path_factory.mktemp("inst") / "tiny",
        battery_usable_kwh=26.0, draws_per_day=12, oos_draws_per_day=120,
    )  # fmt: skip
    return prepare(folder, SolveConfig(buffer_levels=(1.0, 1.1), winter_cv=False), PhysicsModel(), keep_energies=True)


def test_padded_draws_take_each_rows_quantile_and_mean_fuel():
    rng = np.random.default_rng(0)
    d = TripDraws(rng.random((4, 50)), rng.random((4, 50)), rng.random((2, 50)),
                  rng.random((2, 50)))  # fmt: skip
    p = padded_draws(d, 0.9)
    assert p.leg_kwh.shape == (4, 1) and p.leg_fuel_l.shape == (2, 1)
    for i in range(4):
        assert p.leg_kwh[i, 0] == pytest.approx(np.quantile(d.leg_kwh[i], 0.9))
        assert p.lay_kwh[i, 0] == pytest.approx(np.quantile(d.lay_kwh[i], 0.9))
    assert p.lay_fuel_l[1, 0] == pytest.approx(d.lay_fuel_l[1].mean())
    with pytest.raises(ValueError, match="quantile"):
        padded_draws(d, 1.0)


@dataclass
class _Menu:  # what cheapest_feasible reads of a Menu
    cost_usd_per_day: np.ndarray
    option_block: np.ndarray

    @property
    def n_blocks(self) -> int:
        return int(self.option_block.max()) + 1

    def block_options(self, b: int) -> np.ndarray:
        return np.flatnonzero(self.option_block == b)


def test_cheapest_feasible_by_hand():
    menu = _Menu(np.array([5.0, 1.0, 3.0, 2.0, 7.0]), np.array([0, 0, 0, 1, 1]))
    feasible = np.array([True, False, True, False, False])
    choice, n_none = cheapest_feasible(menu, feasible)  # type: ignore[arg-type]
    # block 0: options 0 (5) and 2 (3) feasible -> 2; block 1: none -> the costliest, 4
    assert choice == (2, 4) and n_none == 1


def test_higher_padding_never_costs_less(prepared):
    """Padded energies rise with q and the kernel's failure is monotone in energy, so an option
    feasible at a higher q is feasible at a lower one: the cheapest feasible cost is monotone."""
    plans = quantile_padding_plans(prepared, QS)
    costs = [p.cost_usd_per_day for p in plans]
    assert costs == sorted(costs)
    assert len(set(costs)) > 1  # the padding level matters here (else the test says nothing)
    assert [p.n_blocks_infeasible for p in plans] == sorted(p.n_blocks_infeasible for p in plans)


def test_optimiser_at_the_padded_in_sample_risk_is_no_dearer(prepared):
    """A padded plan is a feasible point of the fleet-mean MILP at its own in-sample risk, so
    the MILP's optimum there costs at most as much (a property, not a copied number)."""
    menu = prepared.menu
    for p in quantile_padding_plans(prepared, QS):
        o = np.asarray(p.choice)
        risk = risk_value(np.asarray(menu.fail)[o], menu.weights, RiskSpec("fleet-mean", 1.0))
        plan = solve_menu(menu, None, RiskSpec("fleet-mean", float(risk)), SolveSettings(formulation="menu"))
        assert plan.status == "optimal"
        assert plan.objective_usd_per_day <= p.cost_usd_per_day + 1e-6


def test_frontier_writes_baselines_csv(tmp_path, capsys):
    folder = write_tiny_instance(tmp_path / "tiny", battery_usable_kwh=25.0, draws_per_day=8,
                                 oos_draws_per_day=80)  # fmt: skip
    out = tmp_path / "out"
    code = main(["frontier", str(folder), "--alphas", "0.3,0.1,0", "--model", "physics",
                 "--no-winter-cv", "--out", str(out)])  # fmt: skip
    assert code == 0, capsys.readouterr().err
    table = pd.read_csv(out / "baselines.csv")
    assert tuple(table.columns) == BASELINE_COLUMNS
    assert (table["method"] == "quantile").all() and table["q"].is_monotonic_increasing
    peer = table.dropna(subset=["stochastic_cost_usd_per_day"])
    # the peer's own out-of-sample risk never exceeds the padded plan's it is compared with
    assert (peer["stochastic_out_of_sample_failure"] <= peer["out_of_sample_failure"]).all()
    np.testing.assert_allclose(peer["saving_usd_per_day"],
                               peer["cost_usd_per_day"] - peer["stochastic_cost_usd_per_day"])


def test_padded_failures_do_not_depend_on_the_chunk_budget(prepared):
    """Cutting the blocks into one-block chunks (the smallest budget) flags exactly the options
    the default budget's single chunk flags: each trip's quantile is its own row's."""
    from wrbus_opt.optimise.quantile_padding import padded_fail
    from wrbus_opt.simulate.scoring import block_chunks

    tt = prepared.tt
    assert len(block_chunks(tt, 1, 1)) == len(tt.block_ids) > 1  # the tiny budget does chunk
    whole = padded_fail(prepared, QS)
    tiny = padded_fail(prepared, QS, chunk_bytes=1)
    for q in QS:
        assert np.array_equal(whole[q], tiny[q])
    assert any(whole[q].any() and not whole[q].all() for q in QS)  # not vacuous
