"""Pure-data scenarios: drawn energies for (cold-wave day, draw) pairs.

* :mod:`~wrbus_opt.scenarios.spec`: :class:`ScenarioSpec` and the one realisation stream
  (per-draw seeds, forecast offset and ensemble member of every draw);
* :mod:`~wrbus_opt.scenarios.leg_draws` (+ :mod:`~wrbus_opt.scenarios.leg_noise`, its random
  numbers): leg-level draws, the simulator's ``simulate`` scenarios;
* :mod:`~wrbus_opt.scenarios.trip_draws`: trip-level draws and layover draws, the optimiser's
  scenarios (formulations/trips.md), with the one per-day step shared by the reference
  generator and the scoring tasks.
"""

from wrbus_opt.scenarios.leg_draws import COMPONENTS, ScenarioDraws, draw_scenarios
from wrbus_opt.scenarios.leg_noise import (
    ScenarioNoise,
    ScenarioNormals,
    clear_noise_cache,
    scenario_noise,
    scenario_normals,
)
from wrbus_opt.scenarios.spec import (
    DayRealisations,
    ScenarioSpec,
    day_realisations,
    member_index,
    scenario_realisations,
    traction_cv,
)
from wrbus_opt.scenarios.trip_draws import (
    TRIP_STREAM_GROUP,
    TripDayDraws,
    TripScenarioDraws,
    day_trip_draws,
    draw_trip_scenarios,
    layover_draws,
    spec_day_tables,
    trip_energy,
    trip_normals,
)

__all__ = [
    "COMPONENTS",
    "TRIP_STREAM_GROUP",
    "DayRealisations",
    "ScenarioDraws",
    "ScenarioNoise",
    "ScenarioNormals",
    "ScenarioSpec",
    "TripDayDraws",
    "TripScenarioDraws",
    "clear_noise_cache",
    "day_realisations",
    "day_trip_draws",
    "draw_scenarios",
    "draw_trip_scenarios",
    "layover_draws",
    "member_index",
    "scenario_noise",
    "scenario_normals",
    "scenario_realisations",
    "spec_day_tables",
    "traction_cv",
    "trip_energy",
    "trip_normals",
]
