"""The result of a solve: :class:`Plan` (to_json / to_csv) and :func:`solve_menu`."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd
import pyomo.environ as pyo

from wrbus_opt.cost import cost_breakdown_usd_per_day
from wrbus_opt.errors import InputError
from wrbus_opt.io import write_csv_atomic, write_text_atomic
from wrbus_opt.optimise.bus_type_menu import block_type_summary
from wrbus_opt.optimise.dominance import dominators, prune_menu
from wrbus_opt.optimise.menu import Menu, ModelOptions
from wrbus_opt.optimise.model import extensive
from wrbus_opt.optimise.model import menu_model as menu_mod
from wrbus_opt.optimise.model.chargers import site_highs_options
from wrbus_opt.optimise.model.menu_model import chosen_options, strengthened_joint
from wrbus_opt.optimise.settings import SolveSettings
from wrbus_opt.optimise.solve import (
    Deadline,
    SolveOutcome,
    SolverProfile,
    load_profile,
    solve_model,
)
from wrbus_opt.simulate.plan_schema import (
    ScenarioRecord,
    block_terminals_text,
    plan_document,
    plan_json_text,
)
from wrbus_opt.simulate.risk import RiskSpec, group_weights, risk_value

if TYPE_CHECKING:
    pass

FORMULATIONS = ("menu", "extensive")


@dataclass(frozen=True)
class Plan:
    """A solved (or failed) plan; keys of plan.json (see :meth:`to_json`).

    ``blocks``: per block ``block_id, option, opportunity_charging, heater, buffer,
    terminals, in_sample_failure, cost_usd_per_day``; ``terminals``: per opened terminal
    ``terminal_id, chargers``.
    """

    alpha: float
    risk_measure: str
    joint_k: int
    formulation: str
    status: str
    objective_usd_per_day: float
    mip_gap: float
    solve_seconds: float
    in_sample_failure: float
    min_achievable_risk: float | None
    blocks: list[dict[str, Any]]
    terminals: list[dict[str, Any]]
    choice: tuple[int, ...] | None
    out_of_sample_failure: float | None = None
    out_of_sample_ci_high: float | None = None
    meets_target: bool | None = None
    provenance: dict[str, Any] = field(default_factory=dict)
    site_chargers: bool = False
    robust: str | None = None
    per_winter_in_sample: dict[str, float] | None = None
    winter_cv: list[dict[str, Any]] | None = None
    winter_cv_failure_max: float | None = None
    winter_cv_meets_target: bool | None = None
    robust_premium_usd_per_day: float | None = None
    instance_hash: str | None = None
    scenarios: dict[str, ScenarioRecord | None] = field(default_factory=dict)
    fold_plans: tuple[Plan, ...] = ()
    cost_breakdown: dict[str, float] | None = None
    spare_buses: list[dict[str, Any]] = field(default_factory=list)
    bus_type_summary: dict[str, Any] | None = None

    def with_oos(self, failure: float, ci_high: float, meets: bool) -> Plan:
        return replace(
            self, out_of_sample_failure=failure, out_of_sample_ci_high=ci_high, meets_target=meets
        )

    def to_dict(self) -> dict[str, Any]:
        """The ``plan.json`` object (:func:`wrbus_opt.simulate.plan_schema.plan_document`)."""
        d = {f.name: getattr(self, f.name) for f in fields(self)
             if f.name not in ("instance_hash", "scenarios", "fold_plans")}  # fmt: skip
        d["provenance"] = dict(self.provenance)
        d["blocks"] = [dict(b) for b in self.blocks]
        d["terminals"] = [dict(t) for t in self.terminals]
        d["choice"] = None if self.choice is None else list(self.choice)
        d["spare_buses"] = [dict(r) for r in self.spare_buses]
        return plan_document(d, self.instance_hash, self.scenarios)

    def to_json(self, path: str | Path) -> Path:
        """Write ``plan.json`` atomically (temporary file, then rename)."""
        return write_text_atomic(path, plan_json_text(self.to_dict()))

    def to_csv(self, path: str | Path) -> Path:
        """One row per block, written atomically."""
        return write_csv_atomic(pd.DataFrame(self.blocks), path)


def build_formulation(
    menu: Menu, en: extensive.OptionEnergies | None, opts: ModelOptions, formulation: str
) -> tuple[pyo.ConcreteModel, str]:
    """The Pyomo model and the name of its option variable (``x`` in both formulations)."""
    if formulation == "menu":
        return menu_mod.build_model(menu, opts), "x"
    if formulation == "extensive":
        if menu.bus_type is not None:
            raise InputError("--bus-types", None, "is a lever of the menu formulation only; "
                             "drop --formulation extensive")  # fmt: skip
        if en is None or (en.trip_kwh.shape[1] == 0 and en.n_trips.max(initial=0) > 0):
            raise ValueError("the extensive formulation needs OptionEnergies (score the menu "
                             "with keep_energies=True)")  # fmt: skip
        return extensive.build_model(menu, en, opts), "x"
    raise ValueError(f"formulation must be one of {FORMULATIONS}")


def solve_plain(
    menu: Menu,
    en: extensive.OptionEnergies | None,
    spec: RiskSpec,
    settings: SolveSettings = SolveSettings(),
    *,
    deadline: Deadline | None = None,
    warm_choice: tuple[int, ...] | None = None,
) -> Plan:
    """One plan without the spare-bus lever (:func:`wrbus_opt.optimise.solve_plan.solve_menu`
    without ``spares``; the spare solve's plan without spares)."""
    plan = _solve(menu, en, spec, settings, deadline, warm_choice)
    return replace(plan, robust="winters") if settings.robust else plan


@dataclass(frozen=True, eq=False)
class ModelMenu:
    """The menu a model is built on: ``menu`` itself or, when dominance pruning applies
    (strengthened joint rows, siting), its non-dominated options.

    ``kept`` ``(N',)`` indices into the full menu (None: not pruned); ``dominator`` ``(N,)``
    the dominating option of each (``-1``: kept; :func:`~wrbus_opt.optimise.dominance.
    dominators`)."""

    menu: Menu
    kept: np.ndarray | None
    dominator: np.ndarray | None

    def model_choice(self, choice: tuple[int, ...] | None) -> tuple[int, ...] | None:
        """A full-menu choice in the model menu's indices (a pruned option by its dominator)."""
        if choice is None or self.kept is None or self.dominator is None:
            return choice
        dom = self.dominator
        new_index = np.cumsum(dom < 0) - 1
        return tuple(int(new_index[o if dom[o] < 0 else dom[o]]) for o in choice)

    def full_choice(self, c: np.ndarray) -> np.ndarray:
        """A model-menu choice in the full menu's indices."""
        return c if self.kept is None else self.kept[c]


def model_menu_for(menu: Menu, opts: ModelOptions, formulation: str) -> ModelMenu:
    """The :class:`ModelMenu` of ``opts`` (dominated options removed for the strengthened
    joint rows and for siting: risk.md, joint step 1; chargers.md)."""
    if formulation == "menu" and (strengthened_joint(opts) or opts.site_chargers):
        dom = dominators(menu, opts.site_chargers, by_type=menu.one_bus_type)
        kept = np.nonzero(dom < 0)[0]
        return ModelMenu(prune_menu(menu, kept), kept, dom)
    return ModelMenu(menu, None, None)


def set_warm_start(m: pyo.ConcreteModel, var: str, warm_choice: tuple[int, ...]) -> None:
    """Option variables at the MIP start ``warm_choice`` (model-menu indices)."""
    x = getattr(m, var)
    for b, o in m.BO:
        x[b, o].set_value(1.0 if warm_choice[b] == o else 0.0)


def _solve(
    menu: Menu, en: extensive.OptionEnergies | None, spec: RiskSpec, settings: SolveSettings,
    deadline: Deadline | None, warm_choice: tuple[int, ...] | None,
) -> Plan:  # fmt: skip
    prof, formulation = load_profile(settings.profile), settings.formulation
    opts = ModelOptions(risk=spec, site_chargers=settings.site_chargers, robust=settings.robust)
    mm = model_menu_for(menu, opts, formulation)
    warm_choice = mm.model_choice(warm_choice)
    m, var = build_formulation(mm.menu, en, opts, formulation)
    if warm_choice is not None:
        set_warm_start(m, var, warm_choice)
    out = solve_model(m, prof, deadline, warm_start=warm_choice is not None,
                      highs_options=site_highs_options(m))  # fmt: skip
    return plan_from_outcome(menu, mm, en, opts, formulation, out, m, var, prof, deadline)


def plan_from_outcome(
    menu: Menu, mm: ModelMenu, en: extensive.OptionEnergies | None, opts: ModelOptions,
    formulation: str, out: SolveOutcome, m: pyo.ConcreteModel, var: str, prof: SolverProfile,
    deadline: Deadline | None,
) -> Plan:  # fmt: skip
    """The :class:`Plan` of one solve of ``m`` (built on ``mm``): its choice read back, or
    for an infeasible target the min-risk problem solved (a fresh model) for
    ``min_achievable_risk``."""
    spec = opts.risk

    def chosen(model: pyo.ConcreteModel, v: str) -> np.ndarray:
        return mm.full_choice(chosen_options(model, mm.menu, v))

    min_risk: float | None = None
    if out.status == "infeasible":
        mr, var_r = build_formulation(mm.menu, en, replace(opts, min_risk=True,
                                                           mutable_alpha=False), formulation)  # fmt: skip
        out_r = solve_model(mr, prof, deadline, highs_options=site_highs_options(mr))
        if out_r.has_solution:
            fail_r = _chosen_fail(menu, chosen(mr, var_r))
            by_group = per_group_risk(menu, fail_r, spec) if opts.robust else {}
            min_risk = max(by_group.values()) if by_group else float(
                risk_value(fail_r, menu.weights, spec))  # fmt: skip
        return plan_from_model(menu, spec, formulation, without_solution(out, out_r.solve_seconds),
                               None, min_risk, m, prof)  # fmt: skip
    if not out.has_solution:
        return plan_from_model(menu, spec, formulation, without_solution(out), None, None, m,
                               prof)  # fmt: skip
    return plan_from_model(menu, spec, formulation, out, chosen(m, var), None, m, prof)


def _chosen_fail(menu: Menu, choice: np.ndarray) -> np.ndarray:
    return np.asarray(menu.fail, dtype=bool)[choice]


def per_group_risk(menu: Menu, fail: np.ndarray, spec: RiskSpec) -> dict[str, float]:
    """The measure within each winter group of the menu's scenarios (``{}`` when unlabelled)."""
    if menu.scenario_group is None:
        return {}
    groups = group_weights(menu.weights, menu.scenario_group)
    return {label: float(risk_value(fail, groups[g], spec))
            for g, label in enumerate(menu.group_labels)}  # fmt: skip


def without_solution(out: SolveOutcome, more_seconds: float = 0.0) -> SolveOutcome:
    """``out`` with no objective or gap (no plan is read back), ``more_seconds`` [s] added to
    its solve time (the min-risk problem's)."""
    return replace(out, objective=math.nan, mip_gap=math.nan,
                   solve_seconds=out.solve_seconds + more_seconds)  # fmt: skip


def plan_from_model(
    menu: Menu, spec: RiskSpec, formulation: str, out: SolveOutcome,
    choice: np.ndarray | None, min_risk: float | None, m: pyo.ConcreteModel, prof: SolverProfile,
) -> Plan:  # fmt: skip
    """The :class:`Plan` of a solved model (blocks, terminals, in-sample risk of the menu's
    failure rows, cost breakdown) with ``out``'s status, objective, gap and time; shared by the
    spare-bus solve (spares.md)."""
    blocks: list[dict[str, Any]] = []
    terminals: list[dict[str, Any]] = []
    in_sample = math.nan
    per_winter: dict[str, float] | None = None
    if choice is not None:
        fail = _chosen_fail(menu, choice)
        in_sample = risk_value(fail, menu.weights, spec)
        per_winter = per_group_risk(menu, fail, spec) or None
        for b, o in enumerate(choice):
            blocks.append({
                "block_id": menu.block_ids[b], "option": int(o),
                "opportunity_charging": bool(menu.opportunity_charging[o]),
                "heater": bool(menu.heater[o]), "buffer": float(menu.buffer[o]),
                "terminals": block_terminals_text(
                    menu.terminal_ids[t] for t in menu.option_terminals[o]
                ),
                "in_sample_failure": float(fail[b] @ menu.weights),
                "fuel_l": float(menu.fuel_l[o]),
                "cost_usd_per_day": float(menu.cost_usd_per_day[o]),
            })  # fmt: skip
            if menu.bus_type is not None and menu.bus_type_usd_per_day is not None:
                t = int(menu.bus_type[o])
                blocks[-1]["bus_type"] = menu.bus_type_ids[t]
                blocks[-1]["bus_type_usd_per_day"] = float(menu.bus_type_usd_per_day[t])
        if hasattr(m, "chargers"):
            for t in m.T:
                n = int(round(pyo.value(m.chargers[t]) or 0))
                if (pyo.value(m.open[t]) or 0) > 0.5:
                    terminals.append({"terminal_id": menu.terminal_ids[t], "chargers": n})
    return Plan(
        alpha=spec.alpha, risk_measure=spec.measure, joint_k=spec.k, formulation=formulation,
        status=out.status, objective_usd_per_day=out.objective, mip_gap=out.mip_gap,
        solve_seconds=out.solve_seconds,
        in_sample_failure=in_sample, min_achievable_risk=min_risk, blocks=blocks,
        terminals=terminals, choice=None if choice is None else tuple(int(c) for c in choice),
        provenance={"solver_profile": asdict(prof), "n_scenarios": menu.n_scenarios,
                    **({"highs_options": site_highs_options(m)} if hasattr(m, "chargers") else {})},
        site_chargers=bool(hasattr(m, "chargers")), per_winter_in_sample=per_winter,
        cost_breakdown=_breakdown(menu, choice, terminals),
        bus_type_summary=None if choice is None or menu.bus_type is None
        else block_type_summary(menu, choice),
    )  # fmt: skip


def _breakdown(menu: Menu, choice: np.ndarray | None, terminals: list[dict[str, Any]]
               ) -> dict[str, float] | None:  # fmt: skip
    """``cost_breakdown`` of the chosen options and opened terminals (cost.md)."""
    if choice is None or menu.cost_rates is None:
        return None
    o = np.asarray(choice, dtype=np.int64)
    return cost_breakdown_usd_per_day(
        menu.cost_rates, np.asarray(menu.heater)[o], np.asarray(menu.opportunity_charging)[o],
        np.asarray(menu.fuel_l)[o], np.asarray(menu.cost_usd_per_day)[o], len(terminals),
        sum(int(t["chargers"]) for t in terminals), _bus_type_capital(menu, o),
    )  # fmt: skip


def _bus_type_capital(menu: Menu, o: np.ndarray) -> float:
    """The chosen options' dailyised bus-type premiums [USD/day] (0 without bus types)."""
    if menu.bus_type is None or menu.bus_type_usd_per_day is None:
        return 0.0
    return float(np.sum(np.asarray(menu.bus_type_usd_per_day, float)[np.asarray(menu.bus_type)[o]]))
