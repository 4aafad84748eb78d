"""Fixtures shared by several test modules."""

from __future__ import annotations

import pytest


@pytest.fixture(scope="module")
def tiny_prepared(tmp_path_factory):
    """The tiny synthetic instance prepared with the physics model and two buffer levels
    (10 in-sample and 100 out-of-sample draws per day; one per test module)."""
    from tiny_instance import write_tiny_instance

    from wrbus_opt.energy.physics.model import PhysicsModel
    from wrbus_opt.optimise.api import prepare
    from wrbus_opt.optimise.config import SolveConfig

    folder = write_tiny_instance(
        tmp_path_factory.mktemp("inst") / "tiny",
        battery_usable_kwh=22.0, draws_per_day=10, oos_draws_per_day=100,
    )  # fmt: skip
    return prepare(folder, SolveConfig(buffer_levels=(1.0, 1.1), winter_cv=False), PhysicsModel(), keep_energies=True)
