"""The bus-type catalogue (``--bus-types``; formulations/menu.md, "Bus types").

``bus_types.csv`` (beside this module; an instance may replace it with its own
``DIR/bus_types.csv``, which the instance hash then covers) lists the battery packs a block's
bus may be bought with: usable energy [kWh], curb mass [kg], the capital premium over the
reference type [USD per bus], the premium's life [years], an optional charging power limit
[kW] and the source of each figure. The first row is the reference type: the instance's own
``battery_usable_kwh`` and ``vehicle_mass_kg`` (its premium must be 0).

A type is a :class:`~wrbus_opt.parameters.Parameters` override (:func:`type_parameters`):
usable energy replaced, vehicle mass shifted by the curb-mass difference from the reference
row, charger power capped by the type's limit, and optionally its own cabin heat source
(``cabin_heater_mode``: heat pump, resistive or fuel-fired). Every option of a block is scored under its
type's parameters by the same kernel, so the pack's mass enters the traction energy. A type
fitted with a fuel-fired heater (:func:`fitted_fuel_heater`) pays the heater's capital like the
per-block heater lever: its options all carry the heater (``heater`` true, ``u_ffh = 1``).
"""

from __future__ import annotations

import csv
import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from wrbus_opt.errors import InputError
from wrbus_opt.parameters import CATALOGUE, HEATER_FUEL_FIRED, Parameters, daily_capital_usd

BUS_TYPES_PATH = Path(__file__).with_name("bus_types.csv")
"""The shipped catalogue of bus types."""

INSTANCE_FILE = "bus_types.csv"
"""An instance's own catalogue (replaces the shipped one when present)."""

COLUMNS = ("bus_type", "usable_kwh", "curb_mass_kg", "capital_premium_usd", "lifetime_years",
           "max_charge_kw", "source", "description")  # fmt: skip
OPTIONAL_COLUMNS = ("cabin_heater_mode",)
"""Columns a catalogue may add after :data:`COLUMNS` (empty cell: the instance's value). A
``cabin_heater_mode`` of 2 on an instance that is not fuel-fired is a heater fitted from the
factory (:func:`fitted_fuel_heater`): its capital is the instance's ``heater_capital_usd``, priced
per block like the heater lever, so it is not part of ``capital_premium_usd``."""


@dataclass(frozen=True)
class BusType:
    """One catalogue row.

    Attributes
    ----------
    bus_type : str
        Identifier (``--bus-types 440kwh,525kwh``).
    usable_kwh : float [kWh]
        Usable battery energy (the reference row's is informative: the instance's
        ``battery_usable_kwh`` holds).
    curb_mass_kg : float [kg]
        Curb mass; the difference from the reference row shifts ``vehicle_mass_kg``.
    capital_premium_usd : float [USD per bus]
        Purchase premium over the reference type.
    lifetime_years : float [years]
        Life over which the premium is annuitised.
    max_charge_kw : float or None [kW]
        Charging power the pack accepts (None: no limit below ``opp_charger_kw``).
    source, description : str
    cabin_heater_mode : int or None
        The type's cabin heat source (``cabin_heater_mode`` of parameters.csv: 0 heat pump,
        1 resistive, 2 fuel-fired); None: the instance's.
    """

    bus_type: str
    usable_kwh: float
    curb_mass_kg: float
    capital_premium_usd: float
    lifetime_years: float
    max_charge_kw: float | None
    source: str
    description: str
    cabin_heater_mode: int | None = None

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class BusTypeCatalogue:
    """The rows of one ``bus_types.csv`` (the first is the reference type) and its path."""

    types: tuple[BusType, ...]
    path: str

    @property
    def ids(self) -> tuple[str, ...]:
        return tuple(t.bus_type for t in self.types)

    @property
    def reference(self) -> BusType:
        return self.types[0]

    def select(self, ids: Sequence[str] | None) -> BusTypeCatalogue:
        """The reference type and the types ``ids`` (None: every type), in catalogue order;
        an unknown id is an :class:`InputError`."""
        if ids is None:
            return self
        unknown = [i for i in ids if i not in self.ids]
        if unknown:
            raise InputError("--bus-types", unknown[0], f"unknown bus type; the catalogue "
                             f"{self.path} has {', '.join(self.ids)}")  # fmt: skip
        keep = {self.ids[0], *ids}
        return BusTypeCatalogue(tuple(t for t in self.types if t.bus_type in keep), self.path)


def _number(path: Path, row: int, field: str, text: str, low: float, high: float = math.inf,
            allow_low: bool = True) -> float:  # fmt: skip
    where = f"row {row}, field '{field}'"
    try:
        v = float(text)
    except ValueError:
        raise InputError(path, where, f"expected a number, got {text!r}") from None
    ok = math.isfinite(v) and (v >= low if allow_low else v > low) and v <= high
    if not ok:
        bound = ">=" if allow_low else ">"
        raise InputError(path, where, f"expected {bound} {low:g} and <= {high:g}, got {text!r}")
    return v


def _heater_mode(path: Path, row: int, text: str) -> int | None:
    if text == "":
        return None
    spec = CATALOGUE["cabin_heater_mode"]
    if text not in {str(v) for v in range(int(spec.minimum), int(spec.maximum) + 1)}:
        raise InputError(path, f"row {row}, field 'cabin_heater_mode'", f"expected empty or one "
                         f"of {int(spec.minimum)}..{int(spec.maximum)} ({spec.description}), "
                         f"got {text!r}")  # fmt: skip
    return int(text)


def read_bus_types(path: str | Path) -> BusTypeCatalogue:
    """Read and check a ``bus_types.csv`` (one-line :class:`InputError` naming the file, row
    and field of the first problem)."""
    path = Path(path)
    try:
        with path.open(newline="", encoding="utf-8") as fh:
            rows = list(csv.reader(fh))
    except OSError as exc:
        raise InputError(path, None, f"cannot read: {exc.strerror}") from None
    except UnicodeDecodeError as exc:
        raise InputError(path, None, f"not UTF-8 text (byte {exc.start})") from None
    except csv.Error as exc:
        raise InputError(path, None, f"not CSV: {exc}") from None
    header = tuple(c.strip() for c in rows[0]) if rows else ()
    if header[: len(COLUMNS)] != COLUMNS or header[len(COLUMNS) :] not in ((), OPTIONAL_COLUMNS):
        missing = [c for c in COLUMNS if c not in header]
        what = f"missing column {missing[0]!r}; " if missing and header else ""
        raise InputError(path, "header", f"{what}expected the columns {','.join(COLUMNS)} (then "
                         f"optionally {','.join(OPTIONAL_COLUMNS)})")  # fmt: skip
    kwh, mass = CATALOGUE["battery_usable_kwh"], CATALOGUE["vehicle_mass_kg"]
    out: list[BusType] = []
    for i, r in enumerate(rows[1:], start=2):
        if not any(c.strip() for c in r):
            continue
        if len(r) != len(header):
            raise InputError(path, f"row {i}", f"expected {len(header)} fields, got {len(r)}")
        f = dict(zip(header, (c.strip() for c in r), strict=True))
        name = f["bus_type"]
        if not name or any(ch in name for ch in ", "):
            raise InputError(path, f"row {i}, field 'bus_type'",
                             f"expected an identifier without spaces or commas, got {name!r}")  # fmt: skip
        if name in (t.bus_type for t in out):
            raise InputError(path, f"row {i}, field 'bus_type'", f"duplicate bus type {name!r}")
        limit = f["max_charge_kw"]
        out.append(BusType(
            bus_type=name,
            usable_kwh=_number(path, i, "usable_kwh", f["usable_kwh"], kwh.minimum, kwh.maximum),
            curb_mass_kg=_number(path, i, "curb_mass_kg", f["curb_mass_kg"], 0.0, mass.maximum,
                                 allow_low=False),
            capital_premium_usd=_number(path, i, "capital_premium_usd", f["capital_premium_usd"],
                                        0.0),
            lifetime_years=_number(path, i, "lifetime_years", f["lifetime_years"], 0.0,
                                   allow_low=False),
            max_charge_kw=None if limit == "" else _number(path, i, "max_charge_kw", limit, 0.0,
                                                            allow_low=False),
            source=f["source"], description=f["description"],
            cabin_heater_mode=_heater_mode(path, i, f.get("cabin_heater_mode", "")),
        ))  # fmt: skip
        if not f["source"]:
            raise InputError(path, f"row {i}, field 'source'", "cite where the figures come from")
    if not out:
        raise InputError(path, None, "no bus types")
    if out[0].capital_premium_usd != 0.0:
        raise InputError(path, "row 2, field 'capital_premium_usd'",
                         "the first row is the reference type: its premium must be 0")  # fmt: skip
    return BusTypeCatalogue(tuple(out), str(path))


def load_bus_types(folder: str | Path | None = None) -> BusTypeCatalogue:
    """The instance's ``bus_types.csv`` when ``folder`` has one, else the shipped catalogue."""
    if folder is not None and (Path(folder) / INSTANCE_FILE).is_file():
        return read_bus_types(Path(folder) / INSTANCE_FILE)
    return read_bus_types(BUS_TYPES_PATH)


def type_parameters(params: Parameters, catalogue: BusTypeCatalogue, bus_type: str) -> Parameters:
    """The parameters of ``params``'s fleet bought as ``bus_type``: the reference type is
    ``params`` itself; another type replaces ``battery_usable_kwh``, shifts
    ``vehicle_mass_kg`` by its curb-mass difference from the reference row, caps
    ``opp_charger_kw`` at its ``max_charge_kw`` and, when given, sets its
    ``cabin_heater_mode`` (any type, the reference too)."""
    t = catalogue.types[catalogue.ids.index(bus_type)]
    changes: dict[str, Any] = {}
    if t.bus_type != catalogue.reference.bus_type:
        changes["battery_usable_kwh"] = t.usable_kwh
        changes["vehicle_mass_kg"] = (float(params.vehicle_mass_kg) + t.curb_mass_kg
                                      - catalogue.reference.curb_mass_kg)  # fmt: skip
    if t.max_charge_kw is not None and t.max_charge_kw < float(params.opp_charger_kw):
        changes["opp_charger_kw"] = t.max_charge_kw
    if t.cabin_heater_mode is not None and t.cabin_heater_mode != int(params.cabin_heater_mode):
        changes["cabin_heater_mode"] = t.cabin_heater_mode
    if not changes:
        return params
    mass = CATALOGUE["vehicle_mass_kg"]
    m = changes.get("vehicle_mass_kg", mass.minimum)
    if not mass.minimum <= m <= mass.maximum:
        raise InputError(catalogue.path, f"bus type {bus_type!r}", f"gives a vehicle mass of "
                         f"{m:g} kg, outside [{mass.minimum:g}, {mass.maximum:g}]")  # fmt: skip
    return dataclasses.replace(params, **changes)


def fitted_fuel_heater(params: Parameters, t: BusType) -> bool:
    """True when ``t`` is bought with a fuel-fired heater fitted: its ``cabin_heater_mode`` is
    fuel-fired (2) and the instance's is not (a fuel-fired instance's fleet has its heaters
    already, as today). Such a type's options all carry the heater (``u_ffh = 1``) and so pay
    its dailyised capital ``c_ffh,day`` (formulations/cost.md, "Bus types")."""
    return (t.cabin_heater_mode == HEATER_FUEL_FIRED
            and int(params.cabin_heater_mode) != HEATER_FUEL_FIRED)  # fmt: skip


def premium_usd_per_day(params: Parameters, t: BusType) -> float:
    """The type's capital premium per bus, annuitised over its life at ``discount_rate`` and
    spread over ``service_days_per_year`` [USD/day] (:func:`daily_capital_usd`)."""
    return daily_capital_usd(t.capital_premium_usd, float(params.discount_rate),
                             t.lifetime_years, float(params.service_days_per_year))  # fmt: skip


def parse_bus_types(text: str | None) -> tuple[str, ...] | None:
    """``--bus-types`` value (a comma list of type ids) as ids; None, empty or ``all``: every
    type (None)."""
    ids = [v.strip() for v in str(text or "").split(",") if v.strip()]
    if not ids or "all" in ids:
        return None
    return tuple(dict.fromkeys(ids))


def select_bus_types(folder: str | Path | None, bus_types: Any) -> BusTypeCatalogue | None:
    """The catalogue a solve uses: None when ``bus_types`` is None or False (off); ``True``
    or ``"all"``: every type; a comma string or a sequence of ids: the reference and those."""
    if bus_types is None or bus_types is False:
        return None
    cat = load_bus_types(folder)
    if bus_types is True:
        return cat
    if isinstance(bus_types, str):
        return cat.select(parse_bus_types(bus_types))
    return cat.select(tuple(str(b) for b in bus_types))
