"""EnergyPlus 25.2 input (IDF) for the single-zone bus-cabin heating reference.

The model is the one of the method paper, section "Open data and simulation
reference": a 12.0 m x 2.55 m x 2.2 m cabin with a lightweight insulated
envelope, long-wall glazing, 20 occupants, door-cycling infiltration and an
Ideal Loads Air System holding a 19 degC heating setpoint. Every geometric and
thermal input is a field of :class:`BusCabinSpec`; the IDF text is a pure
function of the spec, the run period and the year.

The cabin and run period are data in :mod:`wrbus_opt.energy.energyplus.cabin`; the IDF objects
(materials, geometry, loads, HVAC) are built in :mod:`wrbus_opt.energy.energyplus.idf_objects`.
"""

from __future__ import annotations

import calendar
import dataclasses
import datetime as dt
from pathlib import Path

from wrbus_opt.energy.energyplus.cabin import BusCabinSpec, RunPeriod
from wrbus_opt.energy.energyplus.idf_objects import (
    ZONE_NAME,
    idf_geometry,
    idf_hvac,
    idf_loads,
    idf_materials,
    idf_object,
)
from wrbus_opt.errors import InputError
from wrbus_opt.io import write_text_atomic

ENERGYPLUS_IDF_VERSION = "25.2"


#: Hourly output variables written to Output:SQLite, as (key, variable name).
OUTPUT_VARIABLES: tuple[tuple[str, str], ...] = (
    ("*", "Zone Ideal Loads Zone Sensible Heating Energy"),
    ("*", "Zone Ideal Loads Zone Total Heating Energy"),
    ("*", "Zone Mean Air Temperature"),
    ("Environment", "Site Outdoor Air Drybulb Temperature"),
)


def _spec_comments(spec: BusCabinSpec) -> list[str]:
    lines = []
    for f in dataclasses.fields(spec):
        value = getattr(spec, f.name)
        if f.name.endswith("_layers"):
            value = " / ".join(layer.name for layer in value)
        lines.append(f"! BusCabinSpec.{f.name} = {value}\n")
    return lines


def bus_cabin_idf_text(spec: BusCabinSpec, run_period: RunPeriod, year: int) -> str:
    """The IDF text of the bus-cabin model (see :func:`write_bus_cabin_idf`)."""
    if not 1900 <= int(year) <= 2200:
        raise InputError("year", None, f"expected a calendar year, got {year!r}")
    # The run period carries no year: EnergyPlus then simulates a 365-day year
    # (the EPW has Feb 29 dropped); the weekday of the begin date is given.
    begin = dt.date(year, run_period.begin_month, run_period.begin_day)
    weekday = calendar.day_name[begin.weekday()]
    head = [
        "".join(
            [f"! wrbus_opt bus-cabin heating reference, reference year {year}.\n"]
            + _spec_comments(spec)
        ),
        idf_object("Version", ENERGYPLUS_IDF_VERSION),
        idf_object("SimulationControl", "No", "No", "No", "No", "Yes", "No", 1),
        idf_object(
            "Building",
            "Bus cabin",
            spec.long_axis_bearing_deg - 90.0,
            "City",
            0.04,
            0.4,
            "FullExterior",
            25,
            6,
        ),
        idf_object("Timestep", spec.timesteps_per_hour),
        idf_object("GlobalGeometryRules", "UpperLeftCorner", "Counterclockwise", "Relative"),
        idf_object(
            "RunPeriod",
            f"Reference year {year}",
            run_period.begin_month,
            run_period.begin_day,
            "",
            run_period.end_month,
            run_period.end_day,
            "",
            weekday,
            "No",
            "No",
            "No",
            "Yes",
            "Yes",
            "No",
        ),
        idf_object("Zone", ZONE_NAME),
    ]
    outputs = [idf_object("Output:Variable", key, name, "Hourly") for key, name in OUTPUT_VARIABLES]
    outputs.append(idf_object("Output:SQLite", "Simple"))
    body = (
        head + idf_materials(spec) + idf_geometry(spec) + idf_loads(spec) + idf_hvac(spec) + outputs
    )
    return "\n".join(body)


def write_bus_cabin_idf(path: Path, spec: BusCabinSpec, run_period: RunPeriod, year: int) -> Path:
    """Write the EnergyPlus 25.2 IDF of the bus cabin.

    Parameters
    ----------
    path : Path
        Output IDF file (written atomically).
    spec : BusCabinSpec
        Geometry, envelope, gains, infiltration and setpoint.
    run_period : RunPeriod
        Simulated days; :data:`ANNUAL` is Jan 1 - Dec 31.
    year : int
        Reference weather year (sets the weekday of the first day only).

    Returns
    -------
    Path
        ``path``.
    """
    return write_text_atomic(Path(path), bus_cabin_idf_text(spec, run_period, year))
