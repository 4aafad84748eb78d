"""The single-zone bus cabin of the EnergyPlus heating reference as data: envelope layers
(:class:`Layer`), the cabin (:class:`BusCabinSpec`, paper section "Open data and simulation
reference": 12.0 m x 2.55 m x 2.2 m, lightweight insulated envelope, long-wall glazing, 20
occupants, door-cycling infiltration, 19 degC heating setpoint) and the simulated calendar span
(:class:`RunPeriod`). The IDF text is written by :mod:`wrbus_opt.energy.energyplus.idf`.
"""

from __future__ import annotations

import datetime as dt
from dataclasses import dataclass

from wrbus_opt.errors import InputError


@dataclass(frozen=True)
class Layer:
    """One homogeneous layer of an opaque construction (EnergyPlus ``Material``).

    Parameters
    ----------
    name : str
        Material name (unique within a spec).
    thickness_m : float [m]
    conductivity_w_mk : float [W/(m K)]
    density_kg_m3 : float [kg/m3]
    specific_heat_j_kgk : float [J/(kg K)]
    roughness : str
        EnergyPlus roughness keyword (``Smooth``, ``MediumSmooth`` ...).
    """

    name: str
    thickness_m: float
    conductivity_w_mk: float
    density_kg_m3: float
    specific_heat_j_kgk: float
    roughness: str = "MediumSmooth"

    @property
    def resistance_m2k_w(self) -> float:
        """Conductive resistance ``thickness / conductivity`` [m2 K/W]."""
        return self.thickness_m / self.conductivity_w_mk


ALUMINIUM_SKIN = Layer("Aluminium skin 2mm", 0.002, 160.0, 2700.0, 880.0, "Smooth")
PU_FOAM_WALL = Layer("PU foam 30mm", 0.030, 0.035, 35.0, 1400.0)
PU_FOAM_ROOF = Layer("PU foam 40mm", 0.040, 0.035, 35.0, 1400.0)
PU_FOAM_FLOOR = Layer("PU foam 20mm", 0.020, 0.035, 35.0, 1400.0)
GRP_PANEL = Layer("GRP interior panel 4mm", 0.004, 0.30, 1500.0, 1200.0, "Smooth")
PLYWOOD_FLOOR = Layer("Plywood floor 18mm", 0.018, 0.13, 600.0, 1600.0)
RUBBER_FLOORING = Layer("Rubber flooring 3mm", 0.003, 0.17, 1200.0, 1400.0, "Smooth")


@dataclass(frozen=True)
class BusCabinSpec:
    """Geometric and thermal inputs of the EnergyPlus single-zone bus cabin.

    Defaults follow the method paper, section "Open data and simulation
    reference" (EnergyPlus 25.2 single-zone cabin, 12.0 x 2.55 x 2.2 m,
    lightweight insulated envelope, long-wall glazing, 20 occupants,
    door-cycling infiltration, Ideal Loads Air System at 19 degC). Values the
    paper does not state are engineering choices documented here.

    Parameters
    ----------
    length_m, width_m, height_m : float [m]
        Interior cabin dimensions (paper: 12.0, 2.55, 2.2).
    long_axis_bearing_deg : float [deg from true north, clockwise]
        Bearing of the long axis. A bus moves, so no orientation is "right";
        the default 90 (east-west) puts one glazed long wall facing south and
        one facing north, i.e. the average of the two headings of a route.
    window_to_wall_ratio : float [-]
        Glazed fraction of each long wall (both long walls glazed, end walls
        opaque; a windscreen and door glazing are not modelled separately).
    window_sill_height_m : float [m]
        Height of the window band's lower edge above the floor.
    window_u_w_m2k : float [W/(m2 K)]
        Window U-factor (simple glazing, double-glazed bus windows).
    window_shgc : float [-]
        Window solar heat gain coefficient.
    window_visible_transmittance : float [-]
    wall_layers, roof_layers, floor_layers : tuple[Layer, ...]
        Opaque constructions, outside layer first: aluminium skin /
        polyurethane foam / interior panel; floor aluminium / foam / plywood /
        rubber. The floor faces outdoor air (raised chassis), not the ground.
    occupants : int
        Number of people during service hours (paper: 20).
    occupant_total_heat_w : float [W per person]
        Activity level (seated/standing passengers, light activity).
    occupant_sensible_heat_w : float [W per person]
        Sensible part of the activity level (gives a fixed sensible fraction).
    occupant_fraction_radiant : float [-]
    service_start_hour, service_end_hour : int [h, local standard time]
        Service hours (occupants present, doors cycling): from start to end.
    infiltration_service_ach : float [1/h]
        Air changes per hour in service: door cycling at stops plus leakage.
        Order of magnitude: two 1.2 x 2.0 m doors open ~17 % of the time with
        buoyancy exchange at dT ~ 30 K give ~0.25 m3/s, i.e. ~13 ACH of the
        67 m3 cabin; 10 ACH is used.
    infiltration_layup_ach : float [1/h]
        Air changes per hour outside service (doors closed, leakage only).
    heating_setpoint_c : float [degC]
        Ideal Loads heating setpoint (paper: 19). There is no cooling.
    max_heating_supply_temp_c : float [degC]
        Ideal Loads maximum supply air temperature.
    timesteps_per_hour : int
        EnergyPlus zone timesteps per hour.

    Notes
    -----
    A hand check of the defaults with standard film coefficients: conduction
    ``sum U A`` ~ 160 W/K (windows 63, walls 41, floor 33, roof 24) plus
    infiltration ``rho c_p V ACH / 3600`` ~ 225 W/K at 10 ACH, so ~13 kW at
    -15 degC before the 1.5 kW of passenger gains (the paper's lumped ``UA``
    model is deliberately a different formulation; EnergyPlus resolves the
    transient heat balance itself).
    """

    length_m: float = 12.0
    width_m: float = 2.55
    height_m: float = 2.2
    long_axis_bearing_deg: float = 90.0
    window_to_wall_ratio: float = 0.40
    window_sill_height_m: float = 0.90
    window_u_w_m2k: float = 3.0
    window_shgc: float = 0.60
    window_visible_transmittance: float = 0.70
    wall_layers: tuple[Layer, ...] = (ALUMINIUM_SKIN, PU_FOAM_WALL, GRP_PANEL)
    roof_layers: tuple[Layer, ...] = (ALUMINIUM_SKIN, PU_FOAM_ROOF, GRP_PANEL)
    floor_layers: tuple[Layer, ...] = (
        ALUMINIUM_SKIN,
        PU_FOAM_FLOOR,
        PLYWOOD_FLOOR,
        RUBBER_FLOORING,
    )
    occupants: int = 20
    occupant_total_heat_w: float = 120.0
    occupant_sensible_heat_w: float = 75.0
    occupant_fraction_radiant: float = 0.30
    service_start_hour: int = 5
    service_end_hour: int = 24
    infiltration_service_ach: float = 10.0
    infiltration_layup_ach: float = 1.0
    heating_setpoint_c: float = 19.0
    max_heating_supply_temp_c: float = 50.0
    timesteps_per_hour: int = 6

    def __post_init__(self) -> None:
        def bad(field: str, message: str) -> InputError:
            return InputError("BusCabinSpec", field, message)

        for field in ("length_m", "width_m", "height_m", "window_u_w_m2k"):
            if not getattr(self, field) > 0:
                raise bad(field, f"must be > 0, got {getattr(self, field)!r}")
        if not 0.0 <= self.window_to_wall_ratio < 0.9:
            raise bad("window_to_wall_ratio", "must be in [0, 0.9)")
        if self.window_to_wall_ratio > 0 and self.window_top_m > self.height_m:
            raise bad(
                "window_to_wall_ratio",
                f"window band {self.window_sill_height_m} + {self.window_height_m:.3f} m "
                f"does not fit in the {self.height_m} m wall",
            )
        if not 0 < self.window_shgc < 1 or not 0 < self.window_visible_transmittance < 1:
            raise bad("window_shgc", "SHGC and visible transmittance must be in (0, 1)")
        if not 0 <= self.occupant_sensible_heat_w <= self.occupant_total_heat_w:
            raise bad("occupant_sensible_heat_w", "must be in [0, occupant_total_heat_w]")
        if self.occupants < 0:
            raise bad("occupants", "must be >= 0")
        if not 0 <= self.service_start_hour < self.service_end_hour <= 24:
            raise bad("service_start_hour", "need 0 <= start < end <= 24 (whole hours)")
        if self.infiltration_service_ach < 0 or self.infiltration_layup_ach < 0:
            raise bad("infiltration_service_ach", "air change rates must be >= 0")
        if self.timesteps_per_hour not in (1, 2, 3, 4, 5, 6, 10, 12, 15, 20, 30, 60):
            raise bad("timesteps_per_hour", "must divide 60")
        for field in ("wall_layers", "roof_layers", "floor_layers"):
            layers = getattr(self, field)
            if not 1 <= len(layers) <= 10:
                raise bad(field, "need 1 to 10 layers")

    @property
    def window_width_m(self) -> float:
        """Width of the window band on each long wall (90 % of the length) [m]."""
        return 0.9 * self.length_m

    @property
    def window_height_m(self) -> float:
        """Height of the window band giving ``window_to_wall_ratio`` [m]."""
        return self.window_to_wall_ratio * self.length_m * self.height_m / self.window_width_m

    @property
    def window_top_m(self) -> float:
        """Height of the window band's upper edge above the floor [m]."""
        return self.window_sill_height_m + self.window_height_m

    @property
    def volume_m3(self) -> float:
        """Cabin air volume [m3]."""
        return self.length_m * self.width_m * self.height_m


#: The default cabin (paper values), usable as a function default.
DEFAULT_BUS_CABIN = BusCabinSpec()


@dataclass(frozen=True)
class RunPeriod:
    """Simulated calendar span (inclusive), month and day in local standard time."""

    begin_month: int = 1
    begin_day: int = 1
    end_month: int = 12
    end_day: int = 31

    def __post_init__(self) -> None:
        try:
            begin = dt.date(2001, self.begin_month, self.begin_day)
            end = dt.date(2001, self.end_month, self.end_day)
        except ValueError as exc:
            raise InputError("RunPeriod", None, f"invalid month/day ({exc}); no Feb 29") from exc
        if end < begin:
            raise InputError("RunPeriod", None, "end date is before begin date")


ANNUAL = RunPeriod()
