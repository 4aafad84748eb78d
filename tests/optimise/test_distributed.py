"""Same plan in-process, on 1 worker and on 2 workers of a loopback Dask LocalCluster."""

from __future__ import annotations

import numpy as np
import pytest
from tiny_instance import write_tiny_instance

from wrbus_opt.energy.physics.model import PhysicsModel
from wrbus_opt.engine import make_engine
from wrbus_opt.optimise.api import prepare, solve_prepared
from wrbus_opt.optimise.config import SolveConfig
from wrbus_opt.simulate.scoring import engine_map_fn


def _solve(folder, map_fn):
    prep = prepare(folder, SolveConfig(buffer_levels=(1.0, 1.1), winter_cv=False), PhysicsModel(), map_fn=map_fn, keep_energies=True)
    plan = solve_prepared(prep, alpha=0.25)
    return prep, plan


@pytest.mark.slow
@pytest.mark.parametrize("workers", [1, 2])
def test_plan_and_figures_identical_in_process_and_on_a_cluster(tmp_path, workers):
    folder = write_tiny_instance(
        tmp_path / "tiny", battery_usable_kwh=25.0, draws_per_day=12, oos_draws_per_day=120
    )
    prep0, plan0 = _solve(folder, None)
    with make_engine(workers=workers) as engine:
        assert engine.n_workers == workers
        prep2, plan2 = _solve(folder, engine_map_fn(engine))
        # the heavy context went to the workers once per scoring call, not once per task
        assert engine.uploads >= 1
    assert np.array_equal(np.asarray(prep0.menu.fail), np.asarray(prep2.menu.fail))
    assert np.array_equal(np.asarray(prep0.menu.fuel_l), np.asarray(prep2.menu.fuel_l))
    assert plan0.choice == plan2.choice
    assert plan0.objective_usd_per_day == plan2.objective_usd_per_day
    assert plan0.out_of_sample_failure == plan2.out_of_sample_failure
    assert plan0.out_of_sample_ci_high == plan2.out_of_sample_ci_high


@pytest.mark.slow
def test_solve_cli_on_two_workers_matches_in_process(tmp_path, capsys):
    import json

    from wrbus_opt.cli import main

    folder = write_tiny_instance(
        tmp_path / "tiny", battery_usable_kwh=25.0, draws_per_day=8, oos_draws_per_day=80
    )
    docs = []
    for extra in ([], ["--workers", "2"]):
        out = tmp_path / f"out{len(docs)}"
        code = main(["solve", str(folder), "--alpha", "0.2", "--model", "physics", "--out",
                     str(out), *extra])  # fmt: skip
        assert code == 0, capsys.readouterr().err
        doc = json.loads((out / "plan.json").read_text())
        docs.append({k: v for k, v in doc.items() if k not in ("solve_seconds", "provenance")})
    assert docs[0] == docs[1]
