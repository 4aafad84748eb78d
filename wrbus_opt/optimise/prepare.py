"""Preparation of a solve: load the instance, choose the days, score every option once
(formulations/menu.md "Options", risk.md "Winters").

:func:`prepare` draws the in-sample scenarios of every day any solve of the preparation reads
(the in-sample days and, with the leave-one-winter-out check, every fold's) and scores the
option menu on them with the simulator's kernel; :class:`Prepared` hands any subset of days its
menu by scenario columns and keeps the out-of-sample scorer of the same days (seed + 1).
"""

from __future__ import annotations

import dataclasses
import platform
from collections.abc import Sequence
from dataclasses import dataclass
from datetime import date
from importlib.metadata import version
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from wrbus_opt.errors import InputError
from wrbus_opt.optimise.config import SolveConfig
from wrbus_opt.optimise.menu import Menu
from wrbus_opt.scenarios.design import shifted_weather
from wrbus_opt.scenarios.spec import ScenarioSpec, day_columns
from wrbus_opt.scenarios.winters import (
    MIN_CV_WINTERS,
    DaySelection,
    WinterFold,
    design_days,
    winter_folds,
    winter_label,
)
from wrbus_opt.simulate.oos import OosScorer, PlanScorer
from wrbus_opt.simulate.options import OptionSpace
from wrbus_opt.simulate.plan_schema import ScenarioRecord, scenario_record
from wrbus_opt.simulate.scoring import MapFn

if TYPE_CHECKING:
    from wrbus_opt.energy.context import EnergyContext
    from wrbus_opt.energy.physics.legs import DayWeather
    from wrbus_opt.energy.physics.model import EnergyModel
    from wrbus_opt.energy.timetable import Timetable
    from wrbus_opt.instance import Instance
    from wrbus_opt.optimise.bus_type_menu import TypeScores
    from wrbus_opt.optimise.model.extensive import OptionEnergies
    from wrbus_opt.optimise.model.spares import SpareInputs
    from wrbus_opt.parameters import Parameters
    from wrbus_opt.scenarios.trip_draws import TripScenarioDraws
    from wrbus_opt.simulate.options import MenuLayout
    from wrbus_opt.simulate.scoring import PolicyScores


@dataclass(frozen=True, eq=False)
class Prepared:
    """Everything a solve needs once: timetable, scored menu and the out-of-sample scorer.

    The options are scored once on every day any solve of this preparation reads (the
    in-sample ``days`` and, with the leave-one-winter-out check, every fold's days:
    ``scored_days``); :meth:`menu_for` assembles the menu of any subset of them by taking
    their scenario columns (streams are keyed by day, so a subset's menu equals scoring those
    days alone). ``oos`` scores options (or plans) on the fresh draws of the same days.
    """

    folder: Path
    inst: Instance
    tt: Timetable
    model: EnergyModel
    days: tuple[date, ...]
    menu: Menu
    energies: OptionEnergies | None
    draw_oos: PolicyDraws
    """Trip-level out-of-sample draws of a per-block ``(heater, buffer)`` policy on the
    in-sample days: the direct re-simulation that tests and bench check ``oos`` against."""
    seed: int
    oos_seed: int
    provenance: dict[str, Any]
    oos: PlanScorer
    spec_in: ScenarioSpec
    spec_oos: ScenarioSpec
    weather: dict[date, DayWeather]
    folds: tuple[WinterFold, ...]
    winter_of: dict[date, str]
    scored_days: tuple[date, ...]
    layout: MenuLayout
    scores: PolicyScores
    buffer_base_h: np.ndarray
    temp_shift_c: dict[date, float] | None = None
    observed_folds: tuple[WinterFold, ...] = ()
    observed_oos: PlanScorer | None = None
    spares: SpareInputs | None = None
    """The spare-bus lever's rescue candidates on ``menu``'s scenarios (``--spare-buses``)."""
    spares_scored: SpareInputs | None = None
    """The same on every scored day's columns (``scored_days``): a fold's candidates are its
    columns (:func:`~wrbus_opt.optimise.spare_prepare.fold_spares`)."""
    bus_types: TypeScores | None = None
    """``--bus-types``: every type's parameters, layout and scores (``menu`` is over types;
    ``layout``/``scores`` are the reference type's; :mod:`~wrbus_opt.optimise.bus_type_menu`)."""
    config: SolveConfig = SolveConfig()
    """The configuration the data were prepared for (a solve of another one is refused)."""

    @property
    def energy(self) -> EnergyContext:
        """The in-sample energy context: timetable, the scored days' weather, the instance's
        parameters and the energy model (no tables)."""
        from wrbus_opt.energy.context import EnergyContext

        return EnergyContext(self.tt, self.weather, self.inst.params, self.model)

    def scenario_records(self, days: Sequence[date] | None = None,
                         oos_days: Sequence[date] | None = None) -> dict[str, ScenarioRecord | None]:  # fmt: skip
        """The plan file's ``scenarios``: the in-sample and out-of-sample specs (of ``days``
        and ``oos_days`` when given: a fold's)."""
        name = model_name(self.model)
        spec_in = self.spec_in if days is None else dataclasses.replace(self.spec_in, days=tuple(days))
        spec_oos = self.spec_oos if oos_days is None else dataclasses.replace(
            self.spec_oos, days=tuple(oos_days))  # fmt: skip
        shift = self.temp_shift_c
        return {"in_sample": scenario_record(spec_in, name, temp_shift_c=shift),
                "out_of_sample": scenario_record(spec_oos, name, temp_shift_c=shift)}  # fmt: skip

    def menu_for(self, days: Sequence[date]) -> tuple[Menu, OptionEnergies | None]:
        """Menu and option energies of the in-sample scenarios of ``days`` (scored days)."""
        days = tuple(days)
        if days == self.days:
            return self.menu, self.energies
        if self.bus_types is not None:
            return self._typed_menu(days), None
        return assemble_days(self.tt, self.inst.params, self.layout, self.scores,
                             self.scored_days, int(self.spec_in.draws_per_day),
                             self.buffer_base_h, self.winter_of, days)  # fmt: skip


    def _typed_menu(self, days: tuple[date, ...]) -> Menu:
        from wrbus_opt.optimise.bus_type_menu import typed_menu

        if self.bus_types is None:
            raise ValueError("not a preparation over bus types")
        menu = typed_menu(self.bus_types, lambda p, lay, sc: assemble_days(
            self.tt, p, lay, sc, self.scored_days, int(self.spec_in.draws_per_day),
            self.buffer_base_h, self.winter_of, days)[0])[0]  # fmt: skip
        return dataclasses.replace(menu, one_bus_type=self.menu.one_bus_type)




def assemble_days(
    tt: Timetable, params: Parameters, layout: MenuLayout, scores: PolicyScores,
    scored_days: Sequence[date], draws_per_day: int, buffer_base_h: np.ndarray,
    winter_of: dict[date, str], days: tuple[date, ...],
) -> tuple[Menu, OptionEnergies | None]:  # fmt: skip
    """Menu and option energies of ``days`` from the scores of ``scored_days`` (their scenario
    columns), each scenario grouped by its winter."""
    from wrbus_opt.optimise.options import assemble_menu
    from wrbus_opt.simulate.scoring import slice_scores

    r = int(draws_per_day)
    cols = day_columns(scored_days, days, r)
    sub = scores if len(cols) == scores.n_scenarios and np.array_equal(
        cols, np.arange(len(cols))) else slice_scores(scores, cols)  # fmt: skip
    day_index = np.repeat(np.arange(len(days)), r)
    menu, energies = assemble_menu(tt, params, layout, sub, buffer_base_h, None, day_index)
    labels = tuple(sorted({winter_of[d] for d in days}))
    group = np.repeat([labels.index(winter_of[d]) for d in days], r)
    return dataclasses.replace(menu, scenario_group=group, group_labels=labels), energies


@dataclass(frozen=True, eq=False)
class PolicyDraws:
    """Trip-level draws of a per-block ``(heater, buffer)`` policy on one scenario spec: the
    optimiser's generator (:func:`~wrbus_opt.scenarios.trip_draws.draw_trip_scenarios`) bound
    to an energy context (timetable, the days' weather, parameters, energy model)."""

    ctx: EnergyContext
    spec: ScenarioSpec

    def __call__(self, heater: np.ndarray, buffer: np.ndarray) -> TripScenarioDraws:
        from wrbus_opt.scenarios.trip_draws import draw_trip_scenarios

        return draw_trip_scenarios(self.ctx, self.spec, heater, buffer)


def _design(inst: Any, days: tuple[date, ...], return_years: float) -> tuple[Any, dict]:
    """The return level of the record's winter minima and each design day's shift [K]."""
    from wrbus_opt.data.coldwaves import daily_minima
    from wrbus_opt.scenarios.design import design_shifts, return_level, winter_minima

    dm = daily_minima(inst.model_weather)
    rl = return_level(winter_minima(dm), return_years, int(inst.params.seed))
    if rl.warning:
        import sys

        print(f"wrbus: warning: {rl.warning}", file=sys.stderr)
    return rl, design_shifts(days, {d: float(dm[d]) for d in days}, rl.return_level_c)


def _observed_check(inst: Instance, ctx: EnergyContext, layout: MenuLayout, selection: Any,
                    oos_draws: int, map_fn: Any) -> tuple[tuple[WinterFold, ...], OosScorer]:  # fmt: skip
    """Design plans: each winter's observed days (the selection's, per winter) and a scorer of
    fresh draws on their observed weather (seed + 1); ``ctx``: the timetable, parameters and
    energy model (its weather, the design days', is not read)."""
    from wrbus_opt.energy.physics.legs import day_weather

    params = ctx.params

    s = selection if isinstance(selection, DaySelection) else DaySelection.parse(
        selection or "coldest")  # fmt: skip
    wd = design_days(inst)
    folds = winter_folds(wd, s, int(params.n_cold_days))
    days = tuple(d for f in folds for d in f.test_days)
    weather = {d: day_weather(inst.model_weather, d) for d in days}
    spec = ScenarioSpec.from_params(params, days, oos_draws, int(params.seed) + 1)
    return folds, OosScorer(layout, ctx.with_weather(weather), spec, map_fn)


def _choose_days(
    inst: Any, days: Sequence[date] | None, selection: DaySelection | str | None,
    winter_cv: bool | None,
) -> tuple[tuple[date, ...], tuple[WinterFold, ...], dict[date, str], str]:  # fmt: skip
    """In-sample days, the leave-one-winter-out folds (empty when off) and each day's winter."""
    n_default = int(inst.params.n_cold_days)
    if days is not None:
        if winter_cv:
            raise InputError("winter_cv", None, "the leave-one-winter-out check needs days "
                             "chosen by a selection (--days), not an explicit list")  # fmt: skip
        days = tuple(days)
        return days, (), {d: winter_label(d) for d in days}, "explicit"
    sel = selection if isinstance(selection, DaySelection) else DaySelection.parse(
        selection or "coldest")  # fmt: skip
    wd = design_days(inst)
    main = wd.select(sel, n_default)
    on = len(wd.winters) >= MIN_CV_WINTERS if winter_cv is None else bool(winter_cv)
    if on and len(wd.winters) < MIN_CV_WINTERS:
        raise InputError(inst.path, "weather", f"the leave-one-winter-out check needs >= "
                         f"{MIN_CV_WINTERS} winters with cold-wave days; the record has "
                         f"{len(wd.winters)} ({', '.join(wd.winters)}); use --no-winter-cv")  # fmt: skip
    folds = winter_folds(wd, sel, n_default) if on else ()
    return main, folds, dict(wd.winter_of), sel.text(n_default)


def prepare(
    folder: str | Path,
    config: SolveConfig | None = None,
    model: Any = None,
    *,
    days: Sequence[date] | None = None,
    map_fn: MapFn | None = None,
    cache: str | Path | None = None,
    keep_energies: bool | None = None,
) -> Prepared:
    """Load ``folder``, draw the in-sample scenarios and score the option menu with the kernel,
    for the solves of ``config`` (:class:`~wrbus_opt.optimise.config.SolveConfig`; default the
    defaults), which the result records (``Prepared.config``).

    ``model`` default: ``config.model``, else the registry's default energy model (a model given
    by name is made in ``cache`` first when missing, :func:`~wrbus_opt.energy.ensure.
    ensure_model`); ``days`` default: ``config.days`` of the design days (``coldest:N``, the
    catalogue's ``n_cold_days`` coldest cold-wave days with complete weather, or ``cold-waves``;
    :mod:`wrbus_opt.scenarios.winters`); explicit ``days`` turn the automatic winter check off.
    ``config.winter_cv``: also score every leave-one-winter-out fold's days (None: when the
    record has >= 3 winters with design days). ``map_fn`` runs the scoring tasks (results do
    not depend on it). Out-of-sample options are scored when first needed
    (:class:`~wrbus_opt.simulate.oos.OosScorer`). ``keep_energies`` (default: the extensive
    formulation's) keeps the per-option trip energies that only the extensive formulation reads.
    ``config.design_return_years`` N: the in-sample days become design days, shifted so that
    each day's minimum reaches the N-year return level of the winter minimum
    (:mod:`wrbus_opt.scenarios.design`); the winter check is then off (its folds would refit
    the return level; a design plan is checked on fresh draws of its design days).
    ``cache``: where the energy caches are (:func:`~wrbus_opt.energy.registry.energy_dirs`). The
    provenance records the EPW source and the caches' hashes. ``config.spare_buses``: also
    find every option's rescue candidates on the in-sample scenarios (formulations/spares.md;
    :func:`~wrbus_opt.optimise.spare_prepare.scored_spares`), at ``config.spare_locations``
    (default any terminal). ``config.bus_types``: the menu also chooses each block's bus type
    from the catalogue (:func:`~wrbus_opt.bus_types.select_bus_types`); ``one_bus_type``: one
    type for the whole fleet (implies every type when ``bus_types`` is None).
    """
    config = (SolveConfig() if config is None else config).validate()
    site_chargers, buffer_levels = config.site_chargers, config.buffer_levels
    selection, design_return_years = config.days, config.design_return_years
    winter_cv = config.winter_cv_on
    spare_buses, spare_locations = config.spare_buses, config.spare_locations
    one_bus_type = config.one_bus_type
    if keep_energies is None:
        keep_energies = config.formulation == "extensive"
    if model is None:
        model = config.model
    from wrbus_opt.bus_types import select_bus_types
    from wrbus_opt.energy.context import EnergyContext
    from wrbus_opt.energy.ensure import energy_provenance, ensure_model
    from wrbus_opt.energy.physics.legs import day_weather
    from wrbus_opt.energy.registry import DEFAULT_MODEL
    from wrbus_opt.energy.timetable import timetable_from_instance
    from wrbus_opt.instance import instance_hash, load_instance
    from wrbus_opt.optimise.bus_type_menu import BusTypeOos, score_bus_types, typed_menu
    from wrbus_opt.optimise.options import check_extensive_size
    from wrbus_opt.simulate.options import menu_layout, scoring_tasks
    from wrbus_opt.simulate.results import buffer_base_hours
    from wrbus_opt.simulate.scoring import score_policies

    folder = Path(folder)
    inst = load_instance(folder)
    params = inst.params
    # the catalogue is read before any work (a bad one is refused before the model is made)
    catalogue = select_bus_types(folder, config.bus_type_selection)
    if model is None or isinstance(model, str):
        model = ensure_model(inst, model or DEFAULT_MODEL, cache)
    days, folds, winter_of, days_text = _choose_days(inst, days, selection, winter_cv)
    scored = list(days)
    for f in folds:
        scored += [d for d in f.train_days + f.test_days if d not in scored]
    scored_days = tuple(scored)
    weather = {d: day_weather(inst.model_weather, d) for d in scored_days}
    design, shifts = None, None
    observed_folds: tuple[WinterFold, ...] = ()
    observed_oos: PlanScorer | None = None
    if design_return_years is not None:
        design, shifts = _design(inst, days, float(design_return_years))
        weather = {d: shifted_weather(w, shifts.get(d, 0.0)) for d, w in weather.items()}
    draws, oos_draws = int(params.draws_per_day), int(params.oos_draws_per_day)
    seed = int(params.seed)
    tt = timetable_from_instance(inst)
    ctx = EnergyContext(tt, weather, params, model)
    spec_all = ScenarioSpec.from_params(params, scored_days, draws, seed)
    spec_in = ScenarioSpec.from_params(params, days, draws, seed)
    spec_oos = ScenarioSpec.from_params(params, days, oos_draws, seed + 1)
    space = OptionSpace(buffer_levels=buffer_levels, site_chargers=site_chargers)
    layout = menu_layout(tt, params, space)
    if keep_energies:
        check_extensive_size(layout, tt, spec_all.n_scenarios)
    typed = None
    if catalogue is not None:  # no per-option energies: the extensive formulation refuses
        typed = score_bus_types(ctx, spec_all, space, catalogue, map_fn)
        layout, scores = typed.layouts[0], typed.scores[0]
    else:
        tasks = scoring_tasks(ctx, spec_all, layout, None, keep_energies)
        scores = score_policies(tasks, map_fn)
    oos: PlanScorer = OosScorer(
        layout, ctx, ScenarioSpec.from_params(params, scored_days, oos_draws, seed + 1), map_fn)
    if design is not None and typed is None:
        observed_folds, observed_oos = _observed_check(inst, ctx, layout, selection, oos_draws,
                                                       map_fn)  # fmt: skip
    import pyomo

    prov = {
        "instance": str(folder), "instance_hash": instance_hash(folder),
        "energy_model": model_name(model),
        **energy_provenance(inst, model_name(model), cache),
        "calibration": dict(inst.meta.get("calibration") or {}) or None,
        "seed": seed, "oos_seed": seed + 1, "days": [d.isoformat() for d in days],
        "days_selection": days_text,
        "draws_per_day": draws, "oos_draws_per_day": oos_draws, "scenario_draws": "trip-level",
        "buffer_levels": list(buffer_levels), "wrbus_opt": version("wrbus_opt"),
        "pyomo": pyomo.__version__, "highspy": version("highspy"), "numpy": np.__version__,
        "torch": version("torch"), "numba": version("numba"),
        "python": platform.python_version(),
    }  # fmt: skip
    if design is not None and shifts is not None:
        prov["design"] = {**design.to_dict(),
                          "temp_shift_c": {d.isoformat(): v for d, v in shifts.items()}}  # fmt: skip
    base_h = buffer_base_hours(tt)
    if typed is None:
        menu, energies = assemble_days(tt, params, layout, scores, scored_days, draws, base_h,
                                       winter_of, tuple(days))  # fmt: skip
    else:
        menu, typ, local = typed_menu(typed, lambda p, lay, sc: assemble_days(
            tt, p, lay, sc, scored_days, draws, base_h, winter_of, tuple(days))[0])  # fmt: skip
        menu, energies = dataclasses.replace(menu, one_bus_type=bool(one_bus_type)), None
        oos = BusTypeOos([OosScorer(lay, ctx.with_params(p), oos.spec, map_fn)
                          for p, lay in zip(typed.params, typed.layouts, strict=True)], typ, local)  # fmt: skip
        if design is not None:
            checks = [_observed_check(inst, ctx.with_params(p), lay, selection, oos_draws, map_fn)
                      for p, lay in zip(typed.params, typed.layouts, strict=True)]  # fmt: skip
            observed_folds = checks[0][0]
            observed_oos = BusTypeOos([c[1] for c in checks], typ, local)
        prov["bus_types"] = [t.to_dict() for t in typed.catalogue.types]
        prov["bus_types_catalogue"] = typed.catalogue.path
        prov["one_bus_type"] = bool(one_bus_type)
    spares = spares_scored = None
    if spare_buses:  # every scored day's candidates; the in-sample days' are their columns
        from wrbus_opt.optimise.spare_prepare import (
            location_indices,
            scored_spares,
            spares_of_columns,
        )

        if typed is None:
            spares_scored = scored_spares(tt, params, layout, tasks, map_fn, spare_locations)
        else:  # per type's options; a spare is the reference type (spare_types.py)
            from wrbus_opt.optimise.spare_types import typed_spares

            spares_scored = typed_spares(ctx, typed, typ, local, map_fn,
                                         location_indices(tt, spare_locations))  # fmt: skip
        spares = spares_of_columns(spares_scored, day_columns(scored_days, days, draws))
        prov["spare_buses"] = True
    return Prepared(
        folder=folder, inst=inst, tt=tt, model=model, days=tuple(days),
        menu=menu, energies=energies, draw_oos=PolicyDraws(ctx, spec_oos),
        seed=seed, oos_seed=seed + 1, provenance=prov, oos=oos, spec_in=spec_in,
        spec_oos=spec_oos, weather=weather, folds=folds, winter_of=winter_of,
        scored_days=scored_days, layout=layout, scores=scores,
        buffer_base_h=base_h, temp_shift_c=shifts, observed_folds=observed_folds,
        observed_oos=observed_oos, spares=spares, spares_scored=spares_scored, bus_types=typed,
        config=config,
    )  # fmt: skip


def model_name(model: Any) -> str:
    """The ``--model`` name of an energy model object."""
    return str(getattr(model, "name", type(model).__name__))
