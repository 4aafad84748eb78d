"""Solve one plan: :func:`solve_menu` builds, solves and reads back the plan of a menu, with
the spare-bus lever (:mod:`wrbus_opt.optimise.spare_plan`) or without
(:func:`wrbus_opt.optimise.plan.solve_plain`)."""

from __future__ import annotations

from dataclasses import replace
from typing import TYPE_CHECKING

from wrbus_opt.errors import InputError
from wrbus_opt.optimise.menu import Menu
from wrbus_opt.optimise.model import extensive
from wrbus_opt.optimise.plan import Plan, solve_plain
from wrbus_opt.optimise.settings import SolveSettings
from wrbus_opt.optimise.solve import Deadline
from wrbus_opt.optimise.spare_plan import solve_with_spares
from wrbus_opt.simulate.risk import RiskSpec

if TYPE_CHECKING:
    from wrbus_opt.optimise.model.spares import SpareInputs


def solve_menu(
    menu: Menu,
    en: extensive.OptionEnergies | None,
    spec: RiskSpec,
    settings: SolveSettings = SolveSettings(),
    *,
    deadline: Deadline | None = None,
    warm_choice: tuple[int, ...] | None = None,
    spares: SpareInputs | None = None,
) -> Plan:
    """Build, solve and read back one plan. An unmeetable ``alpha`` returns status
    ``infeasible`` with ``min_achievable_risk`` from the min-risk problem (never raises).
    ``settings.robust``: the risk rows hold in every winter group of the menu (risk.md).
    ``spares``: the spare-bus lever (spares.md; menu formulation only)."""
    if spares is not None:
        if settings.formulation != "menu":
            raise InputError("--spare-buses", None, "needs the menu formulation (`--formulation "
                             "menu`, the default)")  # fmt: skip
        plan = solve_with_spares(menu, spares, spec, settings, deadline, warm_choice)
        return replace(plan, robust="winters") if settings.robust else plan
    return solve_plain(menu, en, spec, settings, deadline=deadline, warm_choice=warm_choice)
