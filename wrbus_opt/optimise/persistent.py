"""One MILP per alpha sweep: build the model once, change only its risk target, re-solve.

A frontier (and the quantile baseline's search for a stochastic peer) solves the same menu at
many alphas. Only the right-hand side of the risk target rows depends on alpha (fleet-mean,
per-block, robust over winters, siting, joint with big-M rows: formulations/risk.md), so
:class:`AlphaSweep` builds the model once with that rhs as the mutable Param ``risk_alpha``
(:func:`~wrbus_opt.optimise.model.risk_rows.risk_rhs`) and hands it to one persistent APPSI HiGHS; each
further alpha sets the Param and re-solves: APPSI changes the bounds of the rows that read it
(``changeRowBounds``) and nothing else is rebuilt or re-sent. The solver profile, the time
limit (and a caller's :class:`~wrbus_opt.optimise.solve.Deadline`) and the MIP start apply to
every solve as in :func:`~wrbus_opt.optimise.solve_plan.solve_menu`, and each solve returns the
same :class:`~wrbus_opt.optimise.plan.Plan` (``tests/optimise/test_persistent.py`` compares the two
paths and a brute force).

Where alpha enters the model elsewhere -- the strengthened joint rows, whose quantile big-M
depend on it, and the extensive formulation, which is not built this way -- or where the
built model has no ``risk_alpha`` (a block added by other code writing its own risk rows),
every alpha is a fresh :func:`~wrbus_opt.optimise.solve_plan.solve_menu`.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import pyomo.environ as pyo
from pyomo.contrib.appsi.solvers import Highs

from wrbus_opt.optimise.menu import Menu, ModelOptions
from wrbus_opt.optimise.model.chargers import site_highs_options
from wrbus_opt.optimise.plan import (
    ModelMenu,
    Plan,
    build_formulation,
    model_menu_for,
    plan_from_outcome,
    set_warm_start,
)
from wrbus_opt.optimise.settings import SolveSettings
from wrbus_opt.optimise.solve import Deadline, load_profile, solve_model
from wrbus_opt.optimise.solve_plan import solve_menu
from wrbus_opt.simulate.risk import RISK_RHS_TOL, RiskSpec


def persistent_highs() -> Highs:
    """An APPSI HiGHS that, on a re-solve of the model it holds, only re-reads mutable Params
    (the model's structure, variables, bounds and objective are fixed after the build)."""
    opt = Highs()
    uc = opt.update_config
    uc.check_for_new_or_removed_constraints = False
    uc.check_for_new_or_removed_vars = False
    uc.check_for_new_or_removed_params = False
    uc.check_for_new_objective = False
    uc.update_constraints = False
    uc.update_vars = False
    uc.update_named_expressions = False
    uc.update_objective = False
    uc.update_params = True
    return opt


def rhs_only(measure: str, formulation: str, joint_formulation: str) -> bool:
    """Does alpha enter the model only through the risk rows' rhs?"""
    return formulation == "menu" and not (
        measure == "joint" and joint_formulation == "strengthened"
    )


class AlphaSweep:
    """Solves of one menu at several alphas (same measure, ``k``, formulation, siting,
    profile, robustness) on one model and one persistent HiGHS.

    Parameters
    ----------
    menu, energies, measure, k, formulation, site_chargers, profile, robust, joint_formulation
        As for :func:`~wrbus_opt.optimise.solve_plan.solve_menu` and
        :class:`~wrbus_opt.simulate.risk.RiskSpec`.
    persistent : bool
        False: every alpha is a fresh :func:`~wrbus_opt.optimise.solve_plan.solve_menu` (the
        reference path; also taken automatically where alpha is not only a rhs).

    Attributes
    ----------
    n_builds : int
        Models built so far (1 after any number of solves on the persistent path).
    """

    def __init__(
        self, menu: Menu, energies: Any, measure: str = "fleet-mean", k: int = 0,
        settings: SolveSettings = SolveSettings(), joint_formulation: str = "strengthened",
        persistent: bool = True,
    ) -> None:  # fmt: skip
        self.menu, self.energies = menu, energies
        self.measure, self.k, self.formulation = measure, int(k), settings.formulation
        self.site_chargers, self.robust = bool(settings.site_chargers), bool(settings.robust)
        self.joint_formulation = joint_formulation
        self.settings = settings
        self.profile = load_profile(settings.profile)
        self.persistent = bool(persistent) and rhs_only(measure, settings.formulation, joint_formulation)
        self.n_builds = 0
        self._model: pyo.ConcreteModel | None = None
        self._var = "x"
        self._mm: ModelMenu | None = None
        self._opt: Highs | None = None

    def spec(self, alpha: float) -> RiskSpec:
        return RiskSpec(self.measure, float(alpha), self.k, self.joint_formulation)

    def solve(self, alpha: float, warm_choice: tuple[int, ...] | None = None,
              deadline: Deadline | None = None) -> Plan:  # fmt: skip
        """The plan at ``alpha`` (what :func:`~wrbus_opt.optimise.solve_plan.solve_menu` returns)."""
        spec = self.spec(alpha)
        if not self.persistent:
            self.n_builds += 1
            return solve_menu(self.menu, self.energies, spec, self.settings, deadline=deadline, warm_choice=warm_choice)  # fmt: skip
        opts = ModelOptions(risk=spec, site_chargers=self.site_chargers, robust=self.robust,
                            mutable_alpha=True)  # fmt: skip
        if self._model is None:
            self._mm = model_menu_for(self.menu, opts, self.formulation)
            self._model, self._var = build_formulation(self._mm.menu, self.energies, opts,
                                                       self.formulation)  # fmt: skip
            self.n_builds += 1
            self._opt = persistent_highs()
            if not hasattr(self._model, "risk_alpha"):  # alpha is not a Param here
                self.persistent, self._opt = False, None
        else:
            self._model.risk_alpha.set_value(spec.alpha + RISK_RHS_TOL)
        m, mm = self._model, self._mm
        assert mm is not None
        warm = mm.model_choice(warm_choice)
        if warm is not None:
            set_warm_start(m, self._var, warm)
        out = solve_model(m, self.profile, deadline, warm_start=warm is not None,
                          solver=self._opt, highs_options=site_highs_options(m))  # fmt: skip
        plan = plan_from_outcome(self.menu, mm, self.energies, opts, self.formulation, out, m,
                                 self._var, self.profile, deadline)  # fmt: skip
        if not self.persistent or out.status == "error":  # start over at the next alpha
            self._model, self._opt = None, None
        return dataclasses.replace(plan, robust="winters") if self.robust else plan
