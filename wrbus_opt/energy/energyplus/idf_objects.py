"""IDF objects of the bus cabin (:mod:`wrbus_opt.energy.energyplus.idf`): one object per
:func:`idf_object` call, and the materials, geometry, internal loads and ideal-loads HVAC
blocks of a :class:`~wrbus_opt.energy.energyplus.cabin.BusCabinSpec`, each a pure function of
the spec.
"""

from __future__ import annotations

from wrbus_opt.energy.energyplus.cabin import BusCabinSpec, Layer
from wrbus_opt.errors import InputError

ZONE_NAME = "BusCabin"
IDEAL_LOADS_NAME = "BusCabin Ideal Loads"


def idf_object(kind: str, *fields: object) -> str:
    """One IDF object: ``kind,`` then one field per line, ``;`` at the end."""
    text = [f"{kind},"]
    for i, value in enumerate(fields):
        end = ";" if i == len(fields) - 1 else ","
        if isinstance(value, float):
            value = f"{value:.6g}"
        text.append(f"  {value}{end}")
    return "\n".join(text) + "\n"


def _vertices(points: list[tuple[float, float, float]]) -> list[str]:
    return [f"{x:.6f}, {y:.6f}, {z:.6f}" for x, y, z in points]


def _surface(name: str, kind: str, construction: str, sun: str, pts: list) -> str:
    return idf_object(
        "BuildingSurface:Detailed",
        name,
        kind,
        construction,
        ZONE_NAME,
        "",
        "Outdoors",
        "",
        sun,
        "WindExposed",
        "autocalculate",
        len(pts),
        *_vertices(pts),
    )


def _window(name: str, wall: str, pts: list) -> str:
    return idf_object(
        "FenestrationSurface:Detailed",
        name,
        "Window",
        "Bus window",
        wall,
        "",
        "autocalculate",
        "",
        1,
        len(pts),
        *_vertices(pts),
    )


def idf_geometry(spec: BusCabinSpec) -> list[str]:
    """Surfaces in a frame with x along the long axis, y across, z up.

    Vertices start at the upper-left corner and run counter-clockwise seen
    from outside (``GlobalGeometryRules``).
    """
    length, width, height = spec.length_m, spec.width_m, spec.height_m
    out = [
        _surface(
            "Wall Right",
            "Wall",
            "Bus wall",
            "SunExposed",
            [(0, 0, height), (0, 0, 0), (length, 0, 0), (length, 0, height)],
        ),
        _surface(
            "Wall Left",
            "Wall",
            "Bus wall",
            "SunExposed",
            [(length, width, height), (length, width, 0), (0, width, 0), (0, width, height)],
        ),
        _surface(
            "Wall Front",
            "Wall",
            "Bus wall",
            "SunExposed",
            [(length, 0, height), (length, 0, 0), (length, width, 0), (length, width, height)],
        ),
        _surface(
            "Wall Rear",
            "Wall",
            "Bus wall",
            "SunExposed",
            [(0, width, height), (0, width, 0), (0, 0, 0), (0, 0, height)],
        ),
        _surface(
            "Roof",
            "Roof",
            "Bus roof",
            "SunExposed",
            [(0, width, height), (0, 0, height), (length, 0, height), (length, width, height)],
        ),
        _surface(
            "Floor",
            "Floor",
            "Bus floor",
            "NoSun",
            [(0, 0, 0), (0, width, 0), (length, width, 0), (length, 0, 0)],
        ),
    ]
    if spec.window_to_wall_ratio > 0:
        x0 = (length - spec.window_width_m) / 2
        x1 = x0 + spec.window_width_m
        zs, zt = spec.window_sill_height_m, spec.window_top_m
        out.append(
            _window(
                "Window Right", "Wall Right", [(x0, 0, zt), (x0, 0, zs), (x1, 0, zs), (x1, 0, zt)]
            )
        )
        out.append(
            _window(
                "Window Left",
                "Wall Left",
                [(x1, width, zt), (x1, width, zs), (x0, width, zs), (x0, width, zt)],
            )
        )
    return out


def idf_materials(spec: BusCabinSpec) -> list[str]:
    seen: dict[str, Layer] = {}
    for layer in spec.wall_layers + spec.roof_layers + spec.floor_layers:
        if seen.setdefault(layer.name, layer) != layer:
            raise InputError("BusCabinSpec", layer.name, "two different layers share this name")
    out = [
        idf_object(
            "Material",
            m.name,
            m.roughness,
            m.thickness_m,
            m.conductivity_w_mk,
            m.density_kg_m3,
            m.specific_heat_j_kgk,
            0.9,
            0.6,
            0.6,
        )
        for m in seen.values()
    ]
    out.append(
        idf_object(
            "WindowMaterial:SimpleGlazingSystem",
            "Bus glazing",
            spec.window_u_w_m2k,
            spec.window_shgc,
            spec.window_visible_transmittance,
        )
    )
    out.append(idf_object("Construction", "Bus wall", *(m.name for m in spec.wall_layers)))
    out.append(idf_object("Construction", "Bus roof", *(m.name for m in spec.roof_layers)))
    out.append(idf_object("Construction", "Bus floor", *(m.name for m in spec.floor_layers)))
    out.append(idf_object("Construction", "Bus window", "Bus glazing"))
    return out


def _service_schedule(name: str, spec: BusCabinSpec, off: float, on: float) -> str:
    """Schedule:Compact with value ``on`` in service hours and ``off`` outside."""
    parts: list[object] = [name, "Any Number", "Through: 12/31", "For: AllDays"]
    if spec.service_start_hour > 0:
        parts += [f"Until: {spec.service_start_hour:02d}:00", off]
    parts += [f"Until: {spec.service_end_hour:02d}:00", on]
    if spec.service_end_hour < 24:
        parts += ["Until: 24:00", off]
    return idf_object("Schedule:Compact", *parts)


def idf_loads(spec: BusCabinSpec) -> list[str]:
    ach_design = max(spec.infiltration_service_ach, spec.infiltration_layup_ach)
    frac_service = spec.infiltration_service_ach / ach_design if ach_design > 0 else 0.0
    frac_layup = spec.infiltration_layup_ach / ach_design if ach_design > 0 else 0.0
    sensible_fraction = (
        spec.occupant_sensible_heat_w / spec.occupant_total_heat_w
        if spec.occupant_total_heat_w > 0
        else 0.0
    )
    return [
        idf_object("ScheduleTypeLimits", "Any Number", "", "", "Continuous", ""),
        _service_schedule("Occupancy", spec, 0.0, 1.0),
        _service_schedule("Door cycling", spec, frac_layup, frac_service),
        idf_object("Schedule:Constant", "Activity level", "Any Number", spec.occupant_total_heat_w),
        idf_object("Schedule:Constant", "Heating setpoint", "Any Number", spec.heating_setpoint_c),
        idf_object("Schedule:Constant", "Single heating control", "Any Number", 1),
        idf_object(
            "People",
            "Passengers",
            ZONE_NAME,
            "Occupancy",
            "People",
            spec.occupants,
            "",
            "",
            spec.occupant_fraction_radiant,
            sensible_fraction,
            "Activity level",
        ),
        idf_object(
            "ZoneInfiltration:DesignFlowRate",
            "Door cycling infiltration",
            ZONE_NAME,
            "Door cycling",
            "AirChanges/Hour",
            "",
            "",
            "",
            ach_design,
            1,
            0,
            0,
            0,
        ),
    ]


def idf_hvac(spec: BusCabinSpec) -> list[str]:
    return [
        idf_object(
            "ZoneControl:Thermostat",
            "BusCabin thermostat",
            ZONE_NAME,
            "Single heating control",
            "ThermostatSetpoint:SingleHeating",
            "BusCabin heating setpoint",
        ),
        idf_object(
            "ThermostatSetpoint:SingleHeating", "BusCabin heating setpoint", "Heating setpoint"
        ),
        idf_object(
            "ZoneHVAC:EquipmentConnections",
            ZONE_NAME,
            "BusCabin equipment",
            "BusCabin supply inlet",
            "",
            "BusCabin zone air",
            "BusCabin return outlet",
        ),
        idf_object(
            "ZoneHVAC:EquipmentList",
            "BusCabin equipment",
            "SequentialLoad",
            "ZoneHVAC:IdealLoadsAirSystem",
            IDEAL_LOADS_NAME,
            1,
            1,
            "",
            "",
        ),
        idf_object(
            "ZoneHVAC:IdealLoadsAirSystem",
            IDEAL_LOADS_NAME,
            "",
            "BusCabin supply inlet",
            "",
            "",
            spec.max_heating_supply_temp_c,
            13.0,
            0.0156,
            0.0077,
            "NoLimit",
            "",
            "",
            "NoLimit",
            "",
            "",
            "",
            "",
            "None",
            "",
            "None",
        ),
    ]
