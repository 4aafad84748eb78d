"""Solver profiles and the HiGHS call (through Pyomo's APPSI HiGHS interface).

Interface choice (pyomo 6.10): ``pyomo.contrib.appsi.solvers.Highs`` takes ``time_limit``,
``mip_gap``, ``warmstart`` (a MIP start built from the variables' current values) and raw HiGHS
options (``threads``, ``random_seed``); ``pyomo.contrib.solver``'s ``highs`` has time limit and
gap but no warm start in this version, so APPSI is used.
"""

from __future__ import annotations

import math
import time
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import pyomo.environ as pyo
from pyomo.contrib.appsi.base import TerminationCondition
from pyomo.contrib.appsi.solvers import Highs

from wrbus_opt.errors import InputError

PROFILES = resources.files("wrbus_opt") / "solvers"
"""The shipped profiles (``<name>.toml``), package data of ``wrbus_opt``: they are read from the
installed package, never from the checkout. The repository's top-level ``solvers/`` is the
user-visible copy of the same files (a test keeps the two byte-identical)."""

DEFAULT_PROFILE = {"threads": 1, "time_limit_s": 600.0, "mip_rel_gap": 1e-6, "random_seed": 0}

HIGHS_INT_MAX = 2_147_483_647
"""Largest value HiGHS accepts for an integer option (``random_seed``, ``threads``)."""

PROFILE_KEYS: dict[str, tuple[str, float, float, str]] = {
    "threads": ("int", 1, HIGHS_INT_MAX, "[]"),
    "time_limit_s": ("number", 0.0, math.inf, "(]"),
    "mip_rel_gap": ("number", 0.0, 1.0, "[)"),
    "random_seed": ("int", 0, HIGHS_INT_MAX, "[]"),
}
"""The keys of a profile's ``[solver]`` table besides ``name``: type, range and which ends are
included. The ranges are those HiGHS accepts for ``threads`` (>= 1 here: 0 is HiGHS's
automatic choice, not a deterministic run), ``time_limit``, ``mip_rel_gap`` (below 1 here: a
gap of 1 accepts any incumbent) and ``random_seed``."""


@dataclass(frozen=True)
class SolverProfile:
    """HiGHS settings.

    Attributes
    ----------
    name : str
    threads : int
    time_limit_s : float [s]
    mip_rel_gap : float [1]
    random_seed : int
    """

    name: str = "highs"
    threads: int = 1
    time_limit_s: float = 600.0
    mip_rel_gap: float = 1e-6
    random_seed: int = 0


def profile_names() -> list[str]:
    """Names of the shipped profiles (``highs``, ``highs-fast``)."""
    return sorted(p.name[: -len(".toml")] for p in PROFILES.iterdir() if p.name.endswith(".toml"))


def load_profile(profile: str | Path | SolverProfile | None = None) -> SolverProfile:
    """A profile from a TOML file path, the name of a shipped profile (``highs``,
    ``highs-fast``; see :data:`PROFILES`) or the defaults.

    The file holds one ``[solver]`` table: ``name`` (a string) and any of
    :data:`PROFILE_KEYS` (integers or numbers in their ranges). An unknown profile name, a
    missing file, invalid TOML, another top-level key, an unknown key, a value of the wrong
    type or out of range raise a one-line :class:`InputError` naming the file and the key.
    """
    if isinstance(profile, SolverProfile):
        return profile
    if profile is None:
        return SolverProfile()
    path = Path(profile)
    if not path.suffix and len(path.parts) == 1:  # a name: the package's own copy
        shipped = PROFILES / f"{profile}.toml"
        if not shipped.is_file():
            raise InputError(profile, None, "unknown solver profile; expected a .toml file or "
                             f"one of {profile_names()}")  # fmt: skip
        label, data = f"solver profile {profile!r}", shipped.read_bytes()
    elif not path.is_file():
        raise InputError(path, None, "solver profile not found")
    else:
        label, data = str(path), path.read_bytes()
    try:
        doc = tomllib.loads(data.decode("utf-8"))
    except UnicodeDecodeError as exc:
        raise InputError(label, None, f"not UTF-8 text (byte {exc.start})") from None
    except tomllib.TOMLDecodeError as exc:
        raise InputError(label, None, f"invalid TOML: {exc}") from None
    return _profile_of(doc, label, path.stem)


def _profile_of(doc: dict, label: str, stem: str) -> SolverProfile:
    """The checked :class:`SolverProfile` of a parsed profile document."""
    expected = f"expected one of {['name', *PROFILE_KEYS]}"
    other = sorted(set(doc) - {"solver"})
    if other:
        key = other[0]
        if key == "name" or key in PROFILE_KEYS:
            raise InputError(label, key, "belongs in the [solver] table")
        raise InputError(label, key, "unknown top-level key; a profile holds one [solver] "
                         f"table ({expected})")  # fmt: skip
    table = doc.get("solver")
    if not isinstance(table, dict):
        raise InputError(label, "solver", "missing [solver] table" if table is None
                         else f"expected a [solver] table, got {table!r}")  # fmt: skip
    table = dict(table)
    name = table.pop("name", stem)
    if not isinstance(name, str) or not name:
        raise InputError(label, "solver.name", f"expected a non-empty string, got {name!r}")
    unknown = sorted(set(table) - set(PROFILE_KEYS))
    if unknown:
        raise InputError(label, f"solver.{unknown[0]}", f"unknown key; {expected}")
    values: dict[str, Any] = dict(DEFAULT_PROFILE)
    for key, value in table.items():
        kind, low, high, ends = PROFILE_KEYS[key]
        what = "an integer" if kind == "int" else "a number"
        if isinstance(value, bool) or not isinstance(value, int if kind == "int" else int | float):
            raise InputError(label, f"solver.{key}", f"expected {what}, got {value!r}")
        above = value >= low if ends[0] == "[" else value > low
        below = value <= high if ends[1] == "]" else value < high
        if not (math.isfinite(value) and above and below):
            lo, hi = (f"{v:g}" if kind == "number" else str(v) for v in (low, high))
            raise InputError(label, f"solver.{key}", f"expected {what} in {ends[0]}{lo}, "
                             f"{hi}{ends[1]}, got {value!r}")  # fmt: skip
        values[key] = value
    return SolverProfile(name=name, threads=int(values["threads"]),
                         time_limit_s=float(values["time_limit_s"]),
                         mip_rel_gap=float(values["mip_rel_gap"]),
                         random_seed=int(values["random_seed"]))  # fmt: skip


class Deadline:
    """Wall-clock guard over a sequence of solves: each solve gets the remaining budget."""

    def __init__(self, seconds: float) -> None:
        self.seconds = float(seconds)
        self.t0 = time.perf_counter()

    def remaining_s(self) -> float:
        return max(0.0, self.seconds - (time.perf_counter() - self.t0))

    def expired(self) -> bool:
        return self.remaining_s() <= 0.0


@dataclass(frozen=True)
class SolveOutcome:
    """Result of one HiGHS call.

    Attributes
    ----------
    status : str
        ``optimal``, ``time_limit`` (incumbent returned, see ``mip_gap``), ``infeasible``,
        ``no_solution`` (limit hit before any incumbent) or ``error``.
    objective : float
        Incumbent objective (NaN without one).
    bound : float
        Best dual bound (NaN if unknown).
    mip_gap : float
        ``|obj - bound| / max(|obj|, 1e-9)`` (0 when proven optimal, NaN without incumbent).
    solve_seconds : float [s]
        Wall clock of the call.
    termination : str
        Pyomo's termination condition name.
    """

    status: str
    objective: float
    bound: float
    mip_gap: float
    solve_seconds: float
    termination: str

    @property
    def has_solution(self) -> bool:
        return self.status in ("optimal", "time_limit")


def solve_model(
    m: pyo.ConcreteModel,
    profile: SolverProfile,
    deadline: Deadline | None = None,
    warm_start: bool = False,
    solver: Highs | None = None,
    highs_options: Mapping[str, object] | None = None,
) -> SolveOutcome:
    """Solve ``m`` with HiGHS; load the incumbent into ``m`` when there is one.

    ``warm_start`` passes the variables' current values as a MIP start (ignored by HiGHS if
    infeasible). The time limit is ``min(profile.time_limit_s, deadline.remaining_s())``.
    ``solver``: a persistent APPSI ``Highs`` that already holds ``m`` (it re-solves after
    updating what changed; :mod:`wrbus_opt.optimise.persistent`); default a fresh one.
    ``highs_options``: raw HiGHS options added to the profile's (e.g.
    :data:`~wrbus_opt.optimise.model.chargers.SITED_HIGHS_OPTIONS`).
    """
    limit = profile.time_limit_s
    if deadline is not None:
        limit = min(limit, deadline.remaining_s())
    if limit <= 0:
        return SolveOutcome("no_solution", math.nan, math.nan, math.nan, 0.0, "deadline")
    opt = Highs() if solver is None else solver
    opt.config.time_limit = float(limit)
    opt.config.mip_gap = float(profile.mip_rel_gap)
    opt.config.load_solution = False
    opt.config.warmstart = bool(warm_start)
    opt.highs_options = {
        "threads": int(profile.threads),
        "random_seed": int(profile.random_seed),
        "mip_feasibility_tolerance": 1e-7,
        **dict(highs_options or {}),
    }
    t0 = time.perf_counter()
    try:
        res = opt.solve(m)
    except Exception as exc:  # noqa: BLE001 - report, never crash the caller
        return SolveOutcome(
            "error", math.nan, math.nan, math.nan, time.perf_counter() - t0, repr(exc)
        )
    seconds = time.perf_counter() - t0
    tc = res.termination_condition
    obj = res.best_feasible_objective
    bound = res.best_objective_bound
    has_sol = obj is not None and math.isfinite(obj)
    if has_sol:
        res.solution_loader.load_vars()
    if tc == TerminationCondition.optimal:
        status = "optimal"
    elif tc in (TerminationCondition.infeasible, TerminationCondition.infeasibleOrUnbounded):
        status = "infeasible"
    elif has_sol:
        status = "time_limit"
    elif tc in (TerminationCondition.maxTimeLimit, TerminationCondition.interrupted):
        status = "no_solution"
    else:
        status = "error"
    objective = float(obj) if has_sol else math.nan
    b = float(bound) if bound is not None and math.isfinite(bound) else math.nan
    if status == "optimal":
        gap = 0.0 if math.isnan(b) else abs(objective - b) / max(abs(objective), 1e-9)
    elif has_sol and not math.isnan(b):
        gap = abs(objective - b) / max(abs(objective), 1e-9)
    else:
        gap = math.nan
    return SolveOutcome(status, objective, b, gap, seconds, tc.name)
