"""One typed solve configuration (``wrbus solve`` / ``wrbus frontier``; issue 23).

A :class:`SolveConfig` says everything a plan depends on besides the instance: the risk
target(s) and measure, the days and the winter check, the levers and their settings, the
formulation, the solver profile, the energy model, and how the scoring runs (the engine, which
changes no result). It is built once -- by the command line (:func:`config_from_args`), from a
scenario file an analyst keeps beside the plan (``wrbus solve --config FILE.toml``, flags given
on the command line override it), or in Python -- and :meth:`SolveConfig.validate` holds every
rule on which settings go together. The prepared data records the configuration it was made for
(``Prepared.config``) and a solve refuses one that asks for another preparation
(:meth:`SolveConfig.check_prepared_for`). Every plan's provenance holds its configuration
(``provenance["config"]``) and ``wrbus solve`` writes it as ``OUT/config.toml``, which
``wrbus solve --config OUT/config.toml`` solves again to the same plan.

The file (every key optional; a missing key takes the default)::

    [risk]
    alphas = [0.1]              # wrbus solve: one alpha (--alpha); wrbus frontier: the sweep
    measure = "fleet-mean"      # fleet-mean, per-block, joint (--risk)
    k = 2                       # joint: P(more than k blocks fail) <= alpha (default joint_k)
    joint_formulation = "strengthened"
    robust = false              # --robust winters
    calibrate = false           # --calibrate (one alpha)
    [days]
    selection = "coldest:8"     # --days (default: the catalogue's n_cold_days coldest)
    winter_cv = "auto"          # "auto" (>= 3 winters), true, false (--no-winter-cv)
    design_return_years = 20    # --design-return-years
    [levers]
    site_chargers = false
    spare_buses = false
    spare_locations = ["T1"]
    bus_types = "all"           # --bus-types [IDS]
    one_bus_type = false
    buffer_levels = [1.0, 1.05, 1.1, 1.2]
    [solver]
    formulation = "menu"
    profile = "highs"           # a shipped profile's name or a profile file; or the profile's
                                # own keys (name, threads, time_limit_s, mip_rel_gap, random_seed)
    [energy]
    model = "sciml"
    [engine]                    # how the scoring runs; no result depends on it
    workers = 2
    scheduler = "tcp://HOST:PORT"
    threads = 1
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from wrbus_opt.errors import InputError
from wrbus_opt.io import write_text_atomic
from wrbus_opt.optimise.solve import SolverProfile, load_profile
from wrbus_opt.scenarios.winters import DaySelection
from wrbus_opt.simulate.risk import RiskSpec

FORMULATIONS = ("menu", "extensive")
DEFAULT_BUFFER_LEVELS: tuple[float, ...] = (1.0, 1.05, 1.1, 1.2)
CONFIG_TOML = "config.toml"
"""The configuration ``wrbus solve`` and ``wrbus frontier`` write beside their plans."""


@dataclass(frozen=True)
class EngineConfig:
    """How the scoring tasks run (:func:`wrbus_opt.engine.make_engine`); no result depends on
    it, so a prepared solve never refuses another engine."""

    workers: int | None = None
    scheduler: str | None = None
    threads: int | None = None


@dataclass(frozen=True)
class SolveConfig:
    """Everything a plan depends on besides the instance (see the module notes).

    Attributes
    ----------
    alphas : tuple of float [1]
        Risk targets; ``wrbus solve`` solves ``alphas[0]``, ``wrbus frontier`` sweeps them.
    measure : str
        ``fleet-mean``, ``per-block`` or ``joint`` (formulations/risk.md).
    k : int or None
        Joint measure: more than ``k`` blocks failing counts (None: the catalogue's ``joint_k``).
    joint_formulation : str
        ``strengthened`` or ``bigm`` (same optimum).
    robust, calibrate : bool
        Risk rows in every winter group; tighten the internal alpha until the checks meet.
    days : DaySelection or None
        In-sample design days (None: the ``n_cold_days`` coldest).
    winter_cv : bool or None
        Leave-one-winter-out check (None: when the record has >= 3 winters with design days).
    design_return_years : float or None [years]
        Design days at the N-year return level of the winter minimum (winter check off).
    site_chargers, spare_buses, one_bus_type : bool
    spare_locations : tuple of str or None
        Terminal ids where spares may stand (None: any).
    bus_types : str or None
        ``all`` or comma-separated catalogue ids (None: the lever is off).
    buffer_levels : tuple of float [1]
        Schedule-buffer multipliers of the option grid.
    formulation : str
        ``menu`` or ``extensive``.
    solver : str or SolverProfile
        A shipped profile's name, a profile file, or the profile itself.
    model : str or None
        Energy model name (None: the registry's default).
    engine : EngineConfig
    """

    alphas: tuple[float, ...] = (0.1,)
    measure: str = "fleet-mean"
    k: int | None = None
    joint_formulation: str = "strengthened"
    robust: bool = False
    calibrate: bool = False
    days: DaySelection | None = None
    winter_cv: bool | None = None
    design_return_years: float | None = None
    site_chargers: bool = False
    spare_buses: bool = False
    spare_locations: tuple[str, ...] | None = None
    bus_types: str | None = None
    one_bus_type: bool = False
    buffer_levels: tuple[float, ...] = DEFAULT_BUFFER_LEVELS
    formulation: str = "menu"
    solver: str | SolverProfile = "highs"
    model: str | None = None
    engine: EngineConfig = field(default_factory=EngineConfig)

    def validate(self) -> SolveConfig:
        """Every rule on which settings go together; ``self`` when they do, else a one-line
        :class:`InputError` naming the flag."""
        if not self.alphas:
            raise InputError("--alpha", None, "expected at least one risk target")
        for a in self.alphas:
            RiskSpec(self.measure, float(a), int(self.k or 0), self.joint_formulation)
        if self.formulation not in FORMULATIONS:
            raise InputError("--formulation", None,
                             f"expected one of {FORMULATIONS}, got {self.formulation!r}")  # fmt: skip
        if self.calibrate and len(self.alphas) != 1:
            raise InputError("--calibrate", None, "calibrates one alpha (wrbus solve)")
        if self.spare_buses and self.formulation != "menu":
            raise InputError("--spare-buses", None, "needs the menu formulation (`--formulation "
                             "menu`, the default)")  # fmt: skip
        if self.spare_locations and not self.spare_buses:
            raise InputError("--spare-locations", None, "needs --spare-buses")
        if (self.bus_types is not None or self.one_bus_type) and self.formulation != "menu":
            raise InputError("--bus-types", None, "is a lever of the menu formulation only; "
                             "drop --formulation extensive")  # fmt: skip
        if self.design_return_years is not None:
            if not self.design_return_years > 1:
                raise InputError("--design-return-years", None, "expected a number of years "
                                 f"> 1, got {self.design_return_years!r}")  # fmt: skip
            if self.winter_cv:
                raise InputError("--design-return-years", None, "the winter check does not "
                                 "apply to design days; drop --winter-cv or the design")  # fmt: skip
        if any(not (math.isfinite(u) and u >= 1.0) for u in self.buffer_levels):
            raise InputError("buffer_levels", None,
                             f"expected multipliers >= 1, got {list(self.buffer_levels)}")  # fmt: skip
        e = self.engine
        if e.threads is not None and (e.workers is not None or e.scheduler is not None):
            raise InputError("--threads", None, "applies in process only (not with --workers or "
                             "--scheduler)")  # fmt: skip
        load_profile(self.solver)  # a bad profile is refused before any work
        return self

    @property
    def alpha(self) -> float:
        """The one alpha of ``wrbus solve``."""
        return float(self.alphas[0])

    @property
    def profile(self) -> SolverProfile:
        return load_profile(self.solver)

    @property
    def winter_cv_on(self) -> bool | None:
        """``winter_cv`` as the preparation reads it: off with design days."""
        return False if self.design_return_years is not None else self.winter_cv

    @property
    def bus_type_selection(self) -> Any:
        """:func:`~wrbus_opt.bus_types.select_bus_types`'s choice (True: every type)."""
        if self.bus_types is None:
            return True if self.one_bus_type else None
        return True if self.bus_types == "all" else self.bus_types

    def risk_spec(self, alpha: float, joint_k: int) -> RiskSpec:
        """The risk measure at ``alpha`` (``joint_k``: the catalogue's, when ``k`` is None)."""
        k = int(joint_k if self.k is None else self.k)
        return RiskSpec(self.measure, float(alpha), k, self.joint_formulation)

    def preparation(self) -> dict[str, Any]:
        """The settings a preparation depends on (a prepared solve serves exactly these)."""
        return {"days": None if self.days is None else dataclasses.astuple(self.days),
                "winter_cv": self.winter_cv_on,
                "design_return_years": self.design_return_years,
                "site_chargers": self.site_chargers, "spare_buses": self.spare_buses,
                "spare_locations": self.spare_locations,
                "bus_types": self.bus_type_selection, "one_bus_type": self.one_bus_type,
                "buffer_levels": tuple(float(u) for u in self.buffer_levels)}  # fmt: skip

    def check_prepared_for(self, prepared: SolveConfig, has_energies: bool) -> None:
        """Refuse to solve data prepared for another configuration (one line naming the
        first setting that differs)."""
        mine, theirs = self.preparation(), prepared.preparation()
        for key, value in mine.items():
            if theirs[key] != value:
                raise InputError("solve configuration", key, f"{value!r} but the data were "
                                 f"prepared for {theirs[key]!r}; prepare again")  # fmt: skip
        if self.formulation == "extensive" and not has_energies:
            raise InputError("solve configuration", "formulation", "'extensive' needs the "
                             "option energies; prepare with formulation 'extensive'")  # fmt: skip

    def to_dict(self) -> dict[str, Any]:
        """The configuration as the tables of its TOML file (None values left out)."""
        prof = self.profile
        solver: dict[str, Any] = {"formulation": self.formulation,
                                  **dataclasses.asdict(prof)}  # fmt: skip
        tables: dict[str, dict[str, Any]] = {
            "risk": {"alphas": [float(a) for a in self.alphas], "measure": self.measure,
                     "k": self.k, "joint_formulation": self.joint_formulation,
                     "robust": self.robust, "calibrate": self.calibrate},
            "days": {"selection": None if self.days is None else _selection_text(self.days),
                     "winter_cv": "auto" if self.winter_cv is None else self.winter_cv,
                     "design_return_years": self.design_return_years},
            "levers": {"site_chargers": self.site_chargers, "spare_buses": self.spare_buses,
                       "spare_locations": None if self.spare_locations is None
                       else list(self.spare_locations),
                       "bus_types": self.bus_types, "one_bus_type": self.one_bus_type,
                       "buffer_levels": [float(u) for u in self.buffer_levels]},
            "solver": solver,
            "energy": {"model": self.model},
            "engine": dataclasses.asdict(self.engine),
        }  # fmt: skip
        return {t: {k: v for k, v in rows.items() if v is not None} for t, rows in tables.items()}

    def to_toml(self) -> str:
        return toml_text(self.to_dict(), header="# wrbus solve configuration (wrbus_opt."
                         "optimise.config.SolveConfig): wrbus solve --config FILE.toml")  # fmt: skip

    def write(self, path: str | Path) -> Path:
        return write_text_atomic(path, self.to_toml())


def _selection_text(sel: DaySelection) -> str:
    if sel.kind == "cold-waves":
        return "cold-waves"
    return "coldest" if sel.n is None else f"coldest:{sel.n}"


TABLE_KEYS: dict[str, dict[str, str]] = {
    "risk": {"alphas": "--alpha", "measure": "--risk", "k": "--k",
             "joint_formulation": "--joint-formulation", "robust": "--robust",
             "calibrate": "--calibrate"},
    "days": {"selection": "--days", "winter_cv": "--no-winter-cv",
             "design_return_years": "--design-return-years"},
    "levers": {"site_chargers": "--site-chargers", "spare_buses": "--spare-buses",
               "spare_locations": "--spare-locations", "bus_types": "--bus-types",
               "one_bus_type": "--one-bus-type", "buffer_levels": "buffer_levels"},
    "solver": {"formulation": "--formulation", "profile": "--solver", "name": "--solver",
               "threads": "--solver", "time_limit_s": "--solver", "mip_rel_gap": "--solver",
               "random_seed": "--solver"},
    "energy": {"model": "--model"},
    "engine": {"workers": "--workers", "scheduler": "--scheduler", "threads": "--threads"},
}  # fmt: skip
"""The keys of each table of a configuration file and the flag each stands for."""


def read_config(path: str | Path) -> SolveConfig:
    """A validated :class:`SolveConfig` from ``path``; one-line errors name the file and key."""
    path = Path(path)
    try:
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError(path, None, "no such configuration file") from None
    except UnicodeDecodeError as exc:
        raise InputError(path, None, f"not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    except tomllib.TOMLDecodeError as exc:
        raise InputError(path, None, f"invalid TOML: {exc}") from None
    return config_from_tables(doc, path)


def config_from_tables(doc: Mapping[str, Any], source: str | Path) -> SolveConfig:
    """:class:`SolveConfig` from the tables of a configuration file (see the module notes)."""
    for table, rows in doc.items():
        if table not in TABLE_KEYS:
            raise InputError(source, table, f"unknown table; expected {sorted(TABLE_KEYS)}")
        if not isinstance(rows, dict):
            raise InputError(source, table, "expected a table")
        for key in rows:
            if key not in TABLE_KEYS[table]:
                raise InputError(source, f"{table}.{key}", "unknown key; expected one of "
                                 f"{sorted(TABLE_KEYS[table])}")  # fmt: skip
    risk, days, levers = doc.get("risk", {}), doc.get("days", {}), doc.get("levers", {})
    solver, energy, engine = doc.get("solver", {}), doc.get("energy", {}), doc.get("engine", {})
    get = _Reader(source)
    profile: str | SolverProfile = "highs"
    inline = {k: v for k, v in solver.items() if k not in ("formulation", "profile")}
    if "profile" in solver and inline:
        raise InputError(source, "solver.profile", "give a profile name or file, or its keys, "
                         "not both")  # fmt: skip
    if "profile" in solver:
        profile = get.text(solver, "solver.profile")
        if not Path(profile).is_absolute() and Path(source).parent.joinpath(profile).is_file():
            profile = str(Path(source).parent / profile)
    elif inline:
        profile = _inline_profile(inline, source)
    selection = days.get("selection")
    cv = days.get("winter_cv", "auto")
    if cv not in ("auto", True, False):
        raise InputError(source, "days.winter_cv", f"expected \"auto\", true or false, got {cv!r}")
    try:
        sel = None if selection is None else DaySelection.parse(get.text(days, "days.selection"))
    except InputError as exc:
        raise InputError(source, "days.selection", exc.message) from None
    locations = levers.get("spare_locations")
    config = SolveConfig(
        alphas=tuple(get.numbers(risk, "risk.alphas", [0.1])),
        measure=get.text(risk, "risk.measure", "fleet-mean"),
        k=get.integer(risk, "risk.k"),
        joint_formulation=get.text(risk, "risk.joint_formulation", "strengthened"),
        robust=get.flag(risk, "risk.robust"), calibrate=get.flag(risk, "risk.calibrate"),
        days=sel, winter_cv=None if cv == "auto" else bool(cv),
        design_return_years=get.number(days, "days.design_return_years"),
        site_chargers=get.flag(levers, "levers.site_chargers"),
        spare_buses=get.flag(levers, "levers.spare_buses"),
        spare_locations=None if locations is None else tuple(get.texts(levers,
                                                                       "levers.spare_locations")),
        bus_types=None if "bus_types" not in levers else get.text(levers, "levers.bus_types"),
        one_bus_type=get.flag(levers, "levers.one_bus_type"),
        buffer_levels=tuple(get.numbers(levers, "levers.buffer_levels",
                                        list(DEFAULT_BUFFER_LEVELS))),
        formulation=get.text(solver, "solver.formulation", "menu"), solver=profile,
        model=None if "model" not in energy else get.text(energy, "energy.model"),
        engine=EngineConfig(get.integer(engine, "engine.workers"),
                            None if "scheduler" not in engine
                            else get.text(engine, "engine.scheduler"),
                            get.integer(engine, "engine.threads")),
    )  # fmt: skip
    try:
        return config.validate()
    except InputError as exc:
        if exc.source and str(exc.source).startswith("--"):
            raise InputError(source, exc.source.lstrip("-"), exc.message) from None
        raise


def _inline_profile(rows: Mapping[str, Any], source: str | Path) -> SolverProfile:
    """A profile given by its own keys, checked as a profile file is."""
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        f = Path(tmp) / "profile.toml"
        f.write_text(toml_text({"solver": dict(rows)}), encoding="utf-8")
        try:
            return load_profile(f)
        except InputError as exc:
            raise InputError(source, exc.where, exc.message) from None


@dataclass(frozen=True)
class _Reader:
    """Typed reads of configuration values, each refusing a wrong type in one line."""

    source: str | Path

    def _bad(self, where: str, what: str, value: Any) -> InputError:
        return InputError(self.source, where, f"expected {what}, got {value!r}")

    def flag(self, rows: Mapping[str, Any], where: str) -> bool:
        v = rows.get(where.split(".")[-1], False)
        if not isinstance(v, bool):
            raise self._bad(where, "true or false", v)
        return v

    def text(self, rows: Mapping[str, Any], where: str, default: str | None = None) -> str:
        v = rows.get(where.split(".")[-1], default)
        if not isinstance(v, str):
            raise self._bad(where, "a string", v)
        return v

    def texts(self, rows: Mapping[str, Any], where: str) -> list[str]:
        v = rows.get(where.split(".")[-1])
        if not isinstance(v, list) or not all(isinstance(x, str) for x in v):
            raise self._bad(where, "a list of strings", v)
        return v

    def integer(self, rows: Mapping[str, Any], where: str) -> int | None:
        v = rows.get(where.split(".")[-1])
        if v is not None and (isinstance(v, bool) or not isinstance(v, int)):
            raise self._bad(where, "an integer", v)
        return v

    def number(self, rows: Mapping[str, Any], where: str) -> float | None:
        v = rows.get(where.split(".")[-1])
        if v is not None and (isinstance(v, bool) or not isinstance(v, int | float)):
            raise self._bad(where, "a number", v)
        return None if v is None else float(v)

    def numbers(self, rows: Mapping[str, Any], where: str, default: Sequence[float]) -> list[float]:
        v = rows.get(where.split(".")[-1], default)
        if not isinstance(v, list) or not v or any(isinstance(x, bool) or
                                                     not isinstance(x, int | float) for x in v):
            raise self._bad(where, "a non-empty list of numbers", v)
        return [float(x) for x in v]


def toml_text(tables: Mapping[str, Mapping[str, Any]], header: str | None = None) -> str:
    """TOML of ``{table: {key: value}}`` with str, bool, int, float and lists of them."""
    lines = [header] if header else []
    for table, rows in tables.items():
        if not rows:
            continue
        lines += ["", f"[{table}]"] if lines else [f"[{table}]"]
        lines += [f"{k} = {_toml_value(v)}" for k, v in rows.items()]
    return "\n".join(lines) + "\n"


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else ("inf" if v > 0 else "-inf" if v < 0 else "nan")
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"no TOML for {v!r}")
