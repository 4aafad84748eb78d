"""Rescue candidates of a prepared solve and the out-of-sample dispatch of a plan's spares
(formulations/spares.md).

In sample, every option's candidates come from :class:`~wrbus_opt.simulate.rescue_kernel.
RescueTask` s over the same scoring tasks as the menu (run only with ``--spare-buses``). Out of
sample, a plan's candidates come from its mixed per-block policy on the fresh draws -- the same
tasks as :func:`~wrbus_opt.simulate.oos.plan_failures` -- so ``wrbus simulate --replay-oos``
reproduces the verdict with the same dispatch.
"""

from __future__ import annotations

from collections.abc import Sequence
from datetime import date
from typing import TYPE_CHECKING, Any

import numpy as np

from wrbus_opt.errors import InputError
from wrbus_opt.optimise.model.spares import SpareInputs, spare_usd_per_day
from wrbus_opt.simulate.rescue_kernel import run_rescue_tasks
from wrbus_opt.simulate.spare_dispatch import (
    option_rescue_table,
)
from wrbus_opt.simulate.spare_replay import (
    scorer_spare_failed,
)

if TYPE_CHECKING:
    from wrbus_opt.energy.timetable import Timetable
    from wrbus_opt.parameters import Parameters
    from wrbus_opt.simulate.options import MenuLayout


def scored_spares(tt: Timetable, params: Parameters, layout: MenuLayout, tasks: Sequence[Any],
                  map_fn: Any,
                  locations: Sequence[str] | None = None) -> SpareInputs:  # fmt: skip
    """Every option's rescue candidates on the scenario columns of the scored ``tasks`` (every
    scored day: the in-sample days and every fold's); ``locations``: terminal ids where spares
    may be stationed (None: any)."""
    allowed = location_indices(tt, locations)
    rows = run_rescue_tasks(tasks, map_fn)
    return SpareInputs(option_rescue_table(tt, layout, rows), spare_usd_per_day(params), allowed)


def spares_of_columns(spares: SpareInputs, columns: np.ndarray) -> SpareInputs:
    """``spares`` on scenario ``columns`` (in that order, renumbered ``0 ..``; the identity
    returns ``spares`` itself)."""
    cols = np.asarray(columns, dtype=np.int64)
    if len(cols) and np.array_equal(cols, np.arange(len(cols))) and (
            not len(spares.rescues) or int(spares.rescues.scenario.max()) < len(cols)):  # fmt: skip
        return spares
    return spares.columns(cols)


def fold_spares(prep: Any, days: Sequence[date]) -> SpareInputs | None:
    """The rescue candidates of the in-sample scenarios of ``days`` (scored days; a fold's
    training days), the columns :meth:`~wrbus_opt.optimise.prepare.Prepared.menu_for` takes;
    None without the lever."""
    from wrbus_opt.scenarios.spec import day_columns

    days = tuple(days)
    if prep.spares is None or days == tuple(prep.days):
        return prep.spares
    cols = day_columns(prep.scored_days, days, int(prep.spec_in.draws_per_day))
    return spares_of_columns(prep.spares_scored, cols)


def location_indices(tt: Timetable, locations: Sequence[str] | None) -> tuple[int, ...] | None:
    """Terminal indices of ``--spare-locations`` ids (an unknown id: one-line error)."""
    if locations is None:
        return None
    index = {str(t): i for i, t in enumerate(tt.terminal_ids)}
    bad = [t for t in locations if str(t) not in index]
    if bad:
        raise InputError("--spare-locations", None, f"unknown terminal {bad[0]!r}; expected "
                         f"terminal ids of the instance, e.g. {list(index)[:5]}")  # fmt: skip
    return tuple(sorted(index[str(t)] for t in locations))










def oos_spare_failed(prep: Any, choice: Sequence[int], counts: dict[int, int],
                     days: Sequence[date] | None = None) -> np.ndarray:  # fmt: skip
    """``(B, S_oos)`` out-of-sample failures of a plan with spares (``prep.oos``'s scenarios
    of ``days``, default the in-sample days)."""
    return scorer_spare_failed(prep.oos, choice, counts, tuple(prep.days if days is None else days))


def plan_oos_failed(scorer: Any, plan: Any, terminal_ids: Sequence[str],
                    days: Sequence[date]) -> np.ndarray:  # fmt: skip
    """``(B, S)`` failures of ``plan`` on ``scorer``'s fresh draws of ``days``, its
    ``spare_buses`` dispatched as the simulator does (none: the kernel's failures)."""
    from wrbus_opt.simulate.spare_dispatch import counts_from_records

    if plan.choice is None:
        raise ValueError("a plan without a choice has no out-of-sample failures")
    if not plan.spare_buses:
        return scorer.failed(plan.choice, tuple(days))
    counts = counts_from_records(plan.spare_buses, terminal_ids)
    return scorer_spare_failed(scorer, plan.choice, counts, days)
