"""The plan file (``plan.json``): one schema, written and read only here (formulations/plan.md).

``wrbus solve`` / ``wrbus frontier`` write a plan with :func:`plan_document`; ``wrbus simulate
--plan`` reads it with :func:`read_plan`, which refuses a file that is not a complete plan of
this schema with a one-line :class:`~wrbus_opt.errors.InputError` naming the file and the
field. :func:`check_plan_instance` then refuses a plan of another instance (hash) or with
unknown, duplicate or missing blocks and terminals. Every field is documented in
``formulations/plan.md``.

The plan carries what a sceptical reader needs to reproduce its verdict: the per-block levers
(and the terminals each block may charge at), the sited terminals, the risk target, the
scenario specs of its in-sample fit and its out-of-sample check (days, draws, seeds, forecast
error, energy model) and the hash of the instance it was solved on.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from datetime import date
from pathlib import Path
from typing import Any

from wrbus_opt.errors import InputError
from wrbus_opt.io import json_default
from wrbus_opt.simulate.bounds import RISK_MEASURES

PLAN_SCHEMA_VERSION = 2
"""Version of the plan schema (1: plans before the schema, without ``schema_version``)."""

TERMINAL_SEP = ";"
"""Separator of a block's ``terminals`` string (the same string in plan.json and plan.csv)."""

SCENARIO_DRAWS = ("trip-level", "leg-level")


@dataclass(frozen=True)
class ScenarioRecord:
    """The scenario set of one check, enough to redraw it bit for bit.

    Attributes
    ----------
    days : tuple of datetime.date
        Service days, in scenario order.
    draws_per_day : int
    seed : int
        Base seed of every stream (:mod:`wrbus_opt.scenarios`).
    forecast_error_sd_c : float [K]
    leg_noise_scale : float [1]
    realised : bool
        Observed weather (no forecast offset).
    energy_model : str
        Name of the cabin-energy model (``wrbus ... --model``).
    draws : str
        ``trip-level`` (the optimiser's draws, :mod:`wrbus_opt.scenarios.trip_draws`) or
        ``leg-level`` (:mod:`wrbus_opt.scenarios.leg_draws`).
    temp_shift_c : dict of date to float or None [K]
        Design days: every hour of day ``d`` shifted by this much (``--design-return-years``;
        :mod:`wrbus_opt.scenarios.design`); None: the observed weather.
    """

    days: tuple[date, ...]
    draws_per_day: int
    seed: int
    forecast_error_sd_c: float
    leg_noise_scale: float
    realised: bool
    energy_model: str
    draws: str = "trip-level"
    temp_shift_c: dict[date, float] | None = None

    @property
    def n_scenarios(self) -> int:
        return len(self.days) * self.draws_per_day

    def to_spec(self) -> Any:
        """The :class:`~wrbus_opt.scenarios.ScenarioSpec` of these scenarios."""
        from wrbus_opt.scenarios.spec import ScenarioSpec

        return ScenarioSpec(self.days, self.draws_per_day, self.seed, self.forecast_error_sd_c,
                            self.leg_noise_scale, self.realised)  # fmt: skip

    def to_dict(self) -> dict[str, Any]:
        return {
            "days": [d.isoformat() for d in self.days], "draws_per_day": self.draws_per_day,
            "seed": self.seed, "forecast_error_sd_c": self.forecast_error_sd_c,
            "leg_noise_scale": self.leg_noise_scale, "realised": self.realised,
            "energy_model": self.energy_model, "draws": self.draws,
            "n_scenarios": self.n_scenarios,
            "temp_shift_c": None if self.temp_shift_c is None else {
                d.isoformat(): v for d, v in self.temp_shift_c.items()},
        }  # fmt: skip


def scenario_record(spec: Any, energy_model: str, draws: str = "trip-level",
                    temp_shift_c: dict[date, float] | None = None) -> ScenarioRecord:  # fmt: skip
    """The record of a :class:`~wrbus_opt.scenarios.ScenarioSpec` (and of the design shifts of
    its days, if any)."""
    shift = None if temp_shift_c is None else {d: float(temp_shift_c.get(d, 0.0))
                                               for d in spec.days}  # fmt: skip
    return ScenarioRecord(
        tuple(spec.days), int(spec.draws_per_day), int(spec.seed),
        float(spec.forecast_error_sd_c), float(spec.leg_noise_scale), bool(spec.realised),
        str(energy_model), draws, shift,
    )  # fmt: skip


@dataclass(frozen=True)
class BlockDecision:
    """One block's levers in a plan.

    Attributes
    ----------
    block_id : str
    opportunity_charging : bool
    heater : bool
    buffer : float [1]
        Multiplicative schedule buffer ``>= 1``.
    terminals : tuple of str
        Terminals the block may charge at (empty when it does not charge).
    option : int or None
        Index of the option in the solve's menu (informative only).
    bus_type : str or None
        The block's bus type (``--bus-types``; :mod:`wrbus_opt.bus_types`); None (no key):
        the instance's own type.
    """

    block_id: str
    opportunity_charging: bool
    heater: bool
    buffer: float
    terminals: tuple[str, ...]
    option: int | None = None
    bus_type: str | None = None


@dataclass(frozen=True)
class SitedTerminal:
    """A terminal the plan opens, with its charger count."""

    terminal_id: str
    chargers: int


@dataclass(frozen=True)
class SpareBuses:
    """Spare buses stationed at one location (a terminal id)."""

    location: str
    count: int


def _spare_buses(r: _Reader, doc: dict) -> tuple[SpareBuses, ...]:
    """``spare_buses``: ``[{location, count}]`` (absent in older plans: none)."""
    raw = doc.get("spare_buses", [])
    if not isinstance(raw, list):
        raise r.fail("spare_buses", "expected a list of {location, count}")
    out = tuple(SpareBuses(r.text(e, "location", f"spare_buses[{j}]"),
                           r.integer(e, "count", f"spare_buses[{j}]", 1))
                for j, e in enumerate(raw))  # fmt: skip
    if len({s.location for s in out}) != len(out):
        raise r.fail("spare_buses", "a location appears twice")
    return out


@dataclass(frozen=True)
class PlanRecord:
    """A plan as read from ``plan.json`` (:func:`read_plan`).

    Attributes
    ----------
    path : Path
    name : str
    instance_hash : str
    risk_measure : str
    alpha : float [1]
    joint_k : int
    site_chargers : bool
        True: only ``terminals`` have chargers; False: every terminal has one.
    blocks : tuple of BlockDecision
    terminals : tuple of SitedTerminal
    in_sample, out_of_sample : ScenarioRecord or None
    status : str
    out_of_sample_failure, out_of_sample_ci_high : float or None [1]
    meets_target : bool or None
    spare_buses : tuple of SpareBuses
        Spare buses per location (formulations/spares.md); empty when the lever is off or
        the plan predates it (the key is optional).
    """

    path: Path
    name: str
    instance_hash: str
    risk_measure: str
    alpha: float
    joint_k: int
    site_chargers: bool
    blocks: tuple[BlockDecision, ...]
    terminals: tuple[SitedTerminal, ...]
    in_sample: ScenarioRecord | None
    out_of_sample: ScenarioRecord | None
    status: str
    out_of_sample_failure: float | None
    out_of_sample_ci_high: float | None
    meets_target: bool | None
    provenance: dict[str, Any] | None = None
    spare_buses: tuple[SpareBuses, ...] = ()


# --- writing --------------------------------------------------------------------------------


def _finite_or_none(v: Any) -> Any:
    return None if isinstance(v, float) and not math.isfinite(v) else v


def plan_document(fields: Mapping[str, Any], instance_hash: str | None,
                  scenarios: Mapping[str, ScenarioRecord | None]) -> dict[str, Any]:  # fmt: skip
    """The ``plan.json`` object: the solve's ``fields`` (the :class:`~wrbus_opt.optimise.plan.
    Plan` dataclass as a dict) plus ``schema_version``, ``instance_hash``, ``risk`` and
    ``scenarios`` (formulations/plan.md). Non-finite floats become ``null``."""
    doc: dict[str, Any] = {"schema_version": PLAN_SCHEMA_VERSION}
    doc.update({k: _finite_or_none(v) for k, v in fields.items()})
    doc["instance_hash"] = instance_hash
    doc["risk"] = {"measure": fields["risk_measure"], "alpha": fields["alpha"],
                   "k": fields["joint_k"]}  # fmt: skip
    doc["scenarios"] = {k: (None if v is None else v.to_dict()) for k, v in scenarios.items()}
    return doc


def plan_json_text(doc: Mapping[str, Any]) -> str:
    """``plan.json`` text of a :func:`plan_document` (indented, one trailing newline)."""
    return json.dumps(doc, indent=2, default=json_default) + "\n"


def block_terminals_text(terminal_ids: Iterable[str]) -> str:
    """A block's ``terminals`` field."""
    return TERMINAL_SEP.join(str(t) for t in terminal_ids)


# --- reading --------------------------------------------------------------------------------


class _Reader:
    """Typed field access that names the file and the field in every error."""

    def __init__(self, path: Path) -> None:
        self.path = path

    def fail(self, where: str, msg: str) -> InputError:
        return InputError(self.path, where, msg)

    def get(self, obj: Any, key: str, where: str) -> Any:
        if not isinstance(obj, dict):
            raise self.fail(where, "expected an object")
        if key not in obj:
            raise self.fail(f"{where}.{key}" if where else key, "missing key")
        return obj[key]

    def boolean(self, obj: Any, key: str, where: str) -> bool:
        v = self.get(obj, key, where)
        if not isinstance(v, bool):
            raise self.fail(_at(where, key), f"expected true/false, got {v!r}")
        return v

    def integer(self, obj: Any, key: str, where: str, low: int = 0) -> int:
        v = self.get(obj, key, where)
        if isinstance(v, bool) or not isinstance(v, int) or v < low:
            raise self.fail(_at(where, key), f"expected an integer >= {low}, got {v!r}")
        return v

    def number(self, obj: Any, key: str, where: str, low: float, high: float = math.inf
               ) -> float:  # fmt: skip
        v = self.get(obj, key, where)
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) \
                or not (low <= v <= high):  # fmt: skip
            raise self.fail(_at(where, key), f"expected a number in [{low:g}, {high:g}], got {v!r}")
        return float(v)

    def number_or_none(self, obj: Any, key: str, where: str, low: float, high: float = math.inf
                       ) -> float | None:  # fmt: skip
        """:meth:`number`, or None where the field is ``null``."""
        return None if self.get(obj, key, where) is None else self.number(obj, key, where, low,
                                                                          high)  # fmt: skip

    def text(self, obj: Any, key: str, where: str) -> str:
        v = self.get(obj, key, where)
        if not isinstance(v, str):
            raise self.fail(_at(where, key), f"expected a string, got {v!r}")
        return v


def _at(where: str, key: str) -> str:
    return f"{where}.{key}" if where else key


def _scenarios(r: _Reader, doc: dict, key: str) -> ScenarioRecord | None:
    where = f"scenarios.{key}"
    obj = r.get(r.get(doc, "scenarios", ""), key, "scenarios")
    if obj is None:
        return None
    days_raw = r.get(obj, "days", where)
    if not isinstance(days_raw, list) or not days_raw:
        raise r.fail(f"{where}.days", "expected a non-empty list of YYYY-MM-DD dates")
    try:
        days = tuple(date.fromisoformat(str(d)) for d in days_raw)
    except ValueError:
        raise r.fail(f"{where}.days", f"expected YYYY-MM-DD dates, got {days_raw!r}") from None
    draws = r.text(obj, "draws", where)
    if draws not in SCENARIO_DRAWS:
        raise r.fail(f"{where}.draws", f"expected one of {SCENARIO_DRAWS}, got {draws!r}")
    shift = _shifts(r, obj, where, days)
    return ScenarioRecord(
        days=days, draws_per_day=r.integer(obj, "draws_per_day", where, 1),
        seed=r.integer(obj, "seed", where, 0),
        forecast_error_sd_c=float(r.number(obj, "forecast_error_sd_c", where, 0.0)),
        leg_noise_scale=float(r.number(obj, "leg_noise_scale", where, 0.0)),
        realised=r.boolean(obj, "realised", where),
        energy_model=r.text(obj, "energy_model", where), draws=draws, temp_shift_c=shift,
    )  # fmt: skip


def _shifts(r: _Reader, obj: dict, where: str, days: tuple[date, ...]) -> dict[date, float] | None:
    raw = obj.get("temp_shift_c")
    if raw is None:
        return None
    if not isinstance(raw, dict) or set(raw) != {d.isoformat() for d in days}:
        raise r.fail(f"{where}.temp_shift_c", "expected one shift [K] per day of days")
    out = {}
    for d in days:
        v = raw[d.isoformat()]
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise r.fail(f"{where}.temp_shift_c", f"expected a number for {d}, got {v!r}")
        out[d] = float(v)
    return out


def _block(r: _Reader, entry: Any, j: int) -> BlockDecision:
    where = f"blocks[{j}]"
    option = r.get(entry, "option", where)
    if option is not None and (isinstance(option, bool) or not isinstance(option, int)):
        raise r.fail(f"{where}.option", f"expected an integer or null, got {option!r}")
    terms_text = r.text(entry, "terminals", where)
    terms = tuple(t for t in terms_text.split(TERMINAL_SEP) if t) if terms_text else ()
    oc = r.boolean(entry, "opportunity_charging", where)
    if oc and not terms:
        raise r.fail(f"{where}.terminals", "opportunity_charging is true but no terminal is "
                     "given to charge at")  # fmt: skip
    if not oc and terms:
        raise r.fail(f"{where}.terminals", "terminals given but opportunity_charging is false")
    bus_type = entry.get("bus_type")
    if bus_type is not None and (not isinstance(bus_type, str) or not bus_type):
        raise r.fail(f"{where}.bus_type", f"expected a bus type id or null, got {bus_type!r}")
    return BlockDecision(
        block_id=r.text(entry, "block_id", where), opportunity_charging=oc,
        heater=r.boolean(entry, "heater", where),
        buffer=float(r.number(entry, "buffer", where, 1.0)), terminals=terms, option=option,
        bus_type=bus_type,
    )  # fmt: skip


def read_plan(path: str | Path) -> PlanRecord:
    """Read and validate ``plan.json`` (schema :data:`PLAN_SCHEMA_VERSION`).

    Raises
    ------
    InputError
        Unreadable JSON, another schema version, a missing key or a bad value: one line
        naming the file and the field (e.g. ``plan.json: blocks[3].buffer: expected a number
        in [1, inf], got 0.9``).
    """
    path = Path(path)
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(path, None, f"cannot read plan JSON: {exc}") from None
    r = _Reader(path)
    if not isinstance(doc, dict):
        raise r.fail("", "expected a JSON object (a plan.json of wrbus solve)")
    version = doc.get("schema_version")
    if version != PLAN_SCHEMA_VERSION:
        raise r.fail("schema_version", f"expected {PLAN_SCHEMA_VERSION} (a plan written by "
                     f"`wrbus solve` of this version), got {version!r}; re-run `wrbus solve`")  # fmt: skip
    blocks_raw = r.get(doc, "blocks", "")
    if not isinstance(blocks_raw, list) or not blocks_raw:
        raise r.fail("blocks", "expected a non-empty list (a failed solve has no plan)")
    blocks = tuple(_block(r, e, j) for j, e in enumerate(blocks_raw))
    terms_raw = r.get(doc, "terminals", "")
    if not isinstance(terms_raw, list):
        raise r.fail("terminals", "expected a list")
    terminals = tuple(
        SitedTerminal(r.text(e, "terminal_id", f"terminals[{j}]"),
                      r.integer(e, "chargers", f"terminals[{j}]", 1))
        for j, e in enumerate(terms_raw)
    )  # fmt: skip
    risk = r.get(doc, "risk", "")
    measure = r.text(risk, "measure", "risk")
    if measure not in RISK_MEASURES:
        raise r.fail("risk.measure", f"expected one of {RISK_MEASURES}, got {measure!r}")
    site = r.boolean(doc, "site_chargers", "")
    if terminals and not site:
        raise r.fail("terminals", "sited terminals given but site_chargers is false")
    meets = r.get(doc, "meets_target", "")
    if meets is not None and not isinstance(meets, bool):
        raise r.fail("meets_target", f"expected true/false/null, got {meets!r}")
    return PlanRecord(
        path=path, name=str(doc.get("name", path.stem)),
        instance_hash=r.text(doc, "instance_hash", ""), risk_measure=measure,
        alpha=float(r.number(risk, "alpha", "risk", 0.0, 1.0)),
        joint_k=r.integer(risk, "k", "risk", 0), site_chargers=site, blocks=blocks,
        terminals=terminals, in_sample=_scenarios(r, doc, "in_sample"),
        out_of_sample=_scenarios(r, doc, "out_of_sample"), status=r.text(doc, "status", ""),
        out_of_sample_failure=r.number_or_none(doc, "out_of_sample_failure", "", 0.0, 1.0),
        out_of_sample_ci_high=r.number_or_none(doc, "out_of_sample_ci_high", "", 0.0, 1.0),
        meets_target=meets,
        provenance=doc.get("provenance") if isinstance(doc.get("provenance"), dict) else None,
        spare_buses=_spare_buses(r, doc),
    )  # fmt: skip


ENERGY_HASH_KEYS = {"reference_sha256": "EnergyPlus reference", "sciml_sha256": "Sci-ML ensemble"}
"""Provenance hashes of the energy data a plan was checked with (the instance hash leaves the
energy caches out: :data:`wrbus_opt.instance.ENERGY_CACHE_DIRS`)."""


def check_plan_energy(plan: PlanRecord, current: dict[str, Any]) -> None:
    """Refuse ``plan`` when the energy data it was checked with (its provenance hashes) differ
    from ``current`` (:func:`wrbus_opt.energy.ensure.energy_provenance` of the same model)."""
    recorded = plan.provenance or {}
    for key, what in ENERGY_HASH_KEYS.items():
        if key in recorded and recorded[key] != current.get(key):
            raise InputError(plan.path, f"provenance.{key}", f"the plan was checked with another "
                             f"{what} than this instance now holds; re-run `wrbus solve`")  # fmt: skip


def check_plan_instance(
    plan: PlanRecord, instance_hash: str, block_ids: Sequence[str], terminal_ids: Sequence[str]
) -> None:
    """Refuse ``plan`` unless it was solved on this instance and names each of its blocks once.

    Raises
    ------
    InputError
        Another instance's hash; unknown, duplicate or missing blocks; unknown terminals; a
        block charging at a terminal the sited plan does not open.
    """
    p = plan.path
    if plan.instance_hash != instance_hash:
        raise InputError(p, "instance_hash", f"the plan was solved on another instance (hash "
                         f"{plan.instance_hash[:12]}..., this instance {instance_hash[:12]}...); "
                         "re-run `wrbus solve` on this instance")  # fmt: skip
    known_t = {str(t) for t in terminal_ids}
    for j, site in enumerate(plan.terminals):
        if site.terminal_id not in known_t:
            raise InputError(p, f"terminals[{j}].terminal_id",
                             f"unknown terminal {site.terminal_id!r}")  # fmt: skip
    if len({t.terminal_id for t in plan.terminals}) != len(plan.terminals):
        raise InputError(p, "terminals", "a terminal is listed twice")
    opened = {t.terminal_id for t in plan.terminals}
    known_b = {str(b) for b in block_ids}
    seen: set[str] = set()
    for j, b in enumerate(plan.blocks):
        if b.block_id not in known_b:
            raise InputError(p, f"blocks[{j}].block_id", f"unknown block {b.block_id!r}")
        if b.block_id in seen:
            raise InputError(p, f"blocks[{j}].block_id", f"duplicate block {b.block_id!r}")
        seen.add(b.block_id)
        for t in b.terminals:
            if t not in known_t:
                raise InputError(p, f"blocks[{j}].terminals", f"unknown terminal {t!r}")
            if plan.site_chargers and t not in opened:
                raise InputError(p, f"blocks[{j}].terminals", f"terminal {t!r} has no charger "
                                 "in this sited plan")  # fmt: skip
    missing = [b for b in map(str, block_ids) if b not in seen]
    if missing:
        raise InputError(p, "blocks", f"{len(missing)} of the instance's {len(block_ids)} "
                         f"blocks are missing (first {missing[0]!r})")  # fmt: skip
