"""Solve one plan: :func:`solve_menu` builds, solves and reads back the plan of a menu, with
the spare-bus lever (:mod:`wrbus_opt.optimise.spare_plan`) or without
(:func:`wrbus_opt.optimise.plan.solve_plain`)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING

from wrbus_opt.errors import InputError
from wrbus_opt.optimise.menu import Menu
from wrbus_opt.optimise.model import extensive
from wrbus_opt.optimise.plan import Plan, solve_plain
from wrbus_opt.optimise.solve import Deadline, SolverProfile
from wrbus_opt.optimise.spare_plan import solve_with_spares
from wrbus_opt.simulate.risk import RiskSpec

if TYPE_CHECKING:
    from wrbus_opt.optimise.model.spares import SpareInputs


def solve_menu(
    menu: Menu,
    en: extensive.OptionEnergies | None,
    spec: RiskSpec,
    formulation: str = "menu",
    site_chargers: bool = False,
    profile: str | Path | SolverProfile | None = None,
    deadline: Deadline | None = None,
    warm_choice: tuple[int, ...] | None = None,
    robust: bool = False,
    spares: SpareInputs | None = None,
) -> Plan:
    """Build, solve and read back one plan. An unmeetable ``alpha`` returns status
    ``infeasible`` with ``min_achievable_risk`` from the min-risk problem (never raises).
    ``robust``: the risk rows hold in every winter group of the menu (risk.md). ``spares``:
    the spare-bus lever (spares.md; menu formulation only)."""
    if spares is not None:
        if formulation != "menu":
            raise InputError("--spare-buses", None, "needs the menu formulation (`--formulation "
                             "menu`, the default)")  # fmt: skip
        plan = solve_with_spares(menu, spares, spec, site_chargers, profile, deadline,
                                 warm_choice, robust)  # fmt: skip
        return replace(plan, robust="winters") if robust else plan
    return solve_plain(menu, en, spec, formulation, site_chargers, profile, deadline,
                       warm_choice, robust)  # fmt: skip
