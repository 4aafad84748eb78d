"""The parameter catalogue: one table of every physical, cost, scenario and risk input.

``parameters.csv`` (beside this module) holds, per parameter, its group, unit, type, default,
valid range, the paper equation it feeds and its source. It is the single source of truth: the
:class:`Parameters` dataclass has one statically typed field per row (``tests/core/test_parameters.py``
checks names, order and types against the CSV), ``instance.toml`` files are validated against it,
and docs/commands.md points to it.
"""

from __future__ import annotations

import csv
import dataclasses
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from wrbus_opt.errors import InputError

CATALOGUE_PATH = Path(__file__).with_name("parameters.csv")

#: Values of the catalogue's ``cabin_heater_mode``: heat pump on the COP curve, resistive heat,
#: fuel-fired heater on every bus (formulations/energy.md).
HEATER_HEAT_PUMP, HEATER_RESISTIVE, HEATER_FUEL_FIRED = 0, 1, 2
HEATER_MODES: dict[str, int] = {
    "heat_pump": HEATER_HEAT_PUMP, "resistive": HEATER_RESISTIVE, "fuel_fired": HEATER_FUEL_FIRED,
}  # fmt: skip


@dataclasses.dataclass(frozen=True)
class ParameterSpec:
    """One catalogue row.

    Attributes
    ----------
    name : str
        Identifier, with the unit in the name where it has one (``battery_usable_kwh``).
    group : str
        ``vehicle``, ``cabin``, ``heater``, ``charging``, ``cost``, ``scenario``, ``risk``,
        ``weather``, ``blocking`` (deadheads and ``--infer-blocks``); the table of
        ``instance.toml`` it lives in.
    unit, type : str
        Unit (``1`` for dimensionless) and ``float`` or ``int``.
    default, minimum, maximum : float
        Default and inclusive valid range.
    equation, source, description : str
        Equation label of the seed paper it feeds, where the default comes from, meaning.
    """

    name: str
    group: str
    unit: str
    type: str
    default: float
    minimum: float
    maximum: float
    equation: str
    source: str
    description: str

    def coerce(self, value: Any, source: str | Path | None, where: str | None) -> float | int:
        """Check ``value`` against type and range; return it as the catalogue's type."""
        where = where or self.name
        if isinstance(value, bool) or not isinstance(value, int | float):
            what = "an integer" if self.type == "int" else "a number"
            raise InputError(source, where, f"expected {what} [{self.unit}], got {value!r}")
        if self.type == "int":
            if not float(value).is_integer():
                raise InputError(source, where, f"expected an integer, got {value!r}")
            value = int(value)
        else:
            value = float(value)
        if not math.isfinite(value) or not (self.minimum <= value <= self.maximum):
            raise InputError(
                source,
                where,
                f"{value!r} is outside the valid range [{self.minimum:g}, {self.maximum:g}] "
                f"{self.unit} ({self.description})",
            )
        return value


def _read_catalogue(path: Path = CATALOGUE_PATH) -> dict[str, ParameterSpec]:
    specs: dict[str, ParameterSpec] = {}
    with path.open(newline="", encoding="utf-8") as fh:
        for row in csv.DictReader(fh):
            cast = int if row["type"] == "int" else float
            specs[row["name"]] = ParameterSpec(
                name=row["name"],
                group=row["group"],
                unit=row["unit"],
                type=row["type"],
                default=cast(float(row["default"])),
                minimum=float(row["min"]),
                maximum=float(row["max"]),
                equation=row["equation"],
                source=row["source"],
                description=row["description"],
            )
    return specs


CATALOGUE: dict[str, ParameterSpec] = _read_catalogue()
GROUPS: tuple[str, ...] = tuple(dict.fromkeys(s.group for s in CATALOGUE.values()))


@dataclasses.dataclass(frozen=True, kw_only=True)
class Parameters:
    """All catalogue parameters of an instance, one typed field per row of ``parameters.csv``.

    The catalogue is the single source of truth for each field's unit, default, valid range,
    equation and source; build instances with :func:`make_parameters` (which validates them and
    fills defaults), not by calling the class. ``tests/core/test_parameters.py`` checks that these
    fields are the catalogue's rows, in its order, with its types.
    """

    # [parameters.vehicle]
    battery_usable_kwh: float
    soc_max: float
    soc_min: float
    vehicle_mass_kg: float
    rolling_coefficient: float
    drag_coefficient: float
    frontal_area_m2: float
    air_pressure_pa: float
    grade_rad: float
    drivetrain_efficiency: float
    regen_efficiency: float
    accel_m_s2: float
    decel_m_s2: float
    max_speed_m_s: float
    zero_duration_speed_m_s: float
    traction_scale: float
    aux_power_kw: float
    # [parameters.cabin]
    cabin_length_m: float
    cabin_width_m: float
    cabin_height_m: float
    cabin_setpoint_c: float
    cabin_ua_kw_per_k: float
    infiltration_base_ach: float
    door_exchange_m3_per_stop: float
    air_cp_kj_per_kg_k: float
    occupants: float
    occupant_sensible_w: float
    layover_occupants: float
    reference_stops_per_hour: float
    cabin_heat_scale: float
    cop_ref: float
    cop_ref_temp_c: float
    cop_slope_per_k: float
    cop_min: float
    # [parameters.heater]
    cabin_heater_mode: int
    ffh_thermal_kw: float
    ffh_efficiency: float
    ffh_parasitic_kw: float
    fuel_lhv_kwh_per_l: float
    fuel_co2_kg_per_l: float
    # [parameters.charging]
    depot_charger_kw: float
    depot_window_h: float
    opp_charger_kw: float
    charging_efficiency: float
    min_chargeable_layover_s: float
    charger_connect_s: float
    spare_swap_s: float
    # [parameters.cost]
    heater_capital_usd: float
    heater_lifetime_years: float
    discount_rate: float
    fuel_price_usd_per_l: float
    opp_charging_usd_per_block_day: float
    buffer_usd_per_hour: float
    charger_capital_usd: float
    site_capital_usd: float
    charger_lifetime_years: float
    demand_charge_usd_per_kw_month: float
    service_days_per_year: float
    spare_bus_capital_usd: float
    spare_bus_lifetime_years: float
    spare_driver_hours_per_day: float
    driver_usd_per_h: float
    # [parameters.scenario]
    forecast_error_sd_c: float
    leg_noise_scale: float
    traction_cv: float
    draws_per_day: int
    oos_draws_per_day: int
    n_cold_days: int
    seed: int
    # [parameters.risk]
    alpha: float
    joint_k: int
    # [parameters.weather]
    coldwave_percentile: float
    # [parameters.blocking]
    deadhead_speed_kmh: float
    deadhead_detour_factor: float
    inferred_min_layover_s: float
    inferred_max_wait_s: float


def make_parameters(
    values: Mapping[str, Any] | None = None, source: str | Path | None = None
) -> Parameters:
    """Build validated :class:`Parameters` from a flat ``name -> value`` mapping.

    Unknown names and out-of-range values raise :class:`InputError` naming ``source`` and the key.
    Missing names take the catalogue default.
    """
    values = dict(values or {})
    unknown = sorted(set(values) - set(CATALOGUE))
    if unknown:
        raise InputError(source, unknown[0], "unknown parameter (not in wrbus_opt/parameters.csv)")
    checked = {k: CATALOGUE[k].coerce(v, source, k) for k, v in values.items()}
    # the catalogue checks every value's type; the dataclass's field types are the CSV's types
    fields: dict[str, Any] = {name: spec.default for name, spec in CATALOGUE.items()}
    fields.update(checked)
    params = Parameters(**fields)
    check_consistency(params, source)
    return params


def check_consistency(params: Parameters, source: str | Path | None = None) -> None:
    """Cross-parameter checks that no single range can express."""
    if params.soc_min >= params.soc_max:
        raise InputError(
            source, "soc_min", f"must be below soc_max ({params.soc_min} >= {params.soc_max})"
        )


def replace_parameters(params: Parameters, **changes: Any) -> Parameters:
    """A copy of ``params`` with ``changes`` validated against the catalogue."""
    merged = dataclasses.asdict(params) | changes
    return make_parameters(merged)


def parameters_from_toml(tables: Mapping[str, Any], source: str | Path | None = None) -> Parameters:
    """Read the ``[parameters.<group>]`` tables of an ``instance.toml``.

    Each parameter must sit in the table of its catalogue group.
    """
    flat: dict[str, Any] = {}
    for group, table in tables.items():
        if group not in GROUPS:
            raise InputError(source, f"[parameters.{group}]", f"unknown group; expected {GROUPS}")
        if not isinstance(table, Mapping):
            raise InputError(source, f"[parameters.{group}]", "expected a table")
        for name, value in table.items():
            spec = CATALOGUE.get(name)
            if spec is None:
                raise InputError(source, f"parameters.{group}.{name}", "unknown parameter")
            if spec.group != group:
                raise InputError(
                    source, f"parameters.{group}.{name}", f"belongs in [parameters.{spec.group}]"
                )
            flat[name] = value
    return make_parameters(flat, source)


def parameters_to_toml(params: Parameters) -> dict[str, dict[str, float | int]]:
    """Group ``params`` into ``{group: {name: value}}`` for writing ``instance.toml``."""
    out: dict[str, dict[str, float | int]] = {g: {} for g in GROUPS}
    for name, spec in CATALOGUE.items():
        out[spec.group][name] = getattr(params, name)
    return out


def annuity_factor(rate_per_year: float, lifetime_years: float) -> float:
    """Capital recovery factor [1/a]: annual payment per unit of capital.

    ``r / (1 - (1 + r)**-n)``, or ``1/n`` when ``r == 0``.
    """
    if rate_per_year == 0:
        return 1.0 / lifetime_years
    return rate_per_year / (1.0 - (1.0 + rate_per_year) ** (-lifetime_years))


def daily_capital_usd(
    capital_usd: float, rate_per_year: float, lifetime_years: float, days_per_year: float
) -> float:
    """Dailyised capital [USD/day]: annuity of ``capital_usd`` spread over ``days_per_year``."""
    return capital_usd * annuity_factor(rate_per_year, lifetime_years) / days_per_year
