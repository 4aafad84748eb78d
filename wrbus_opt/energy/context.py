"""The energy context: what every scenario draw and scoring step of one call reads.

A leg's or trip's drawn energy depends on the timetable, the day's hourly weather, the
parameter catalogue and the energy model; the batched paths also read the per-day weather
tables of a scenario spec's realisations (:class:`~wrbus_opt.energy.physics.tables.DayTables`).
:class:`EnergyContext` holds these five inputs once, read-only, so that the scenario
generators (:mod:`wrbus_opt.scenarios`), the simulator's evaluation
(:mod:`wrbus_opt.simulate.results`) and the streamed scoring
(:mod:`wrbus_opt.simulate.scoring`) take one argument instead of four or five.

The context holds references, never copies: restricting it to some days
(:meth:`EnergyContext.for_days`) makes new small dicts of the same weather and table objects,
so a scoring task pickles exactly the objects it carried before the context existed.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from datetime import date
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from wrbus_opt.energy.physics.legs import DayWeather
    from wrbus_opt.energy.physics.model import EnergyModel
    from wrbus_opt.energy.physics.tables import DayTables
    from wrbus_opt.energy.timetable import Timetable
    from wrbus_opt.parameters import Parameters


@dataclass(frozen=True, eq=False)
class EnergyContext:
    """Timetable, weather by day, parameters, energy model and (optionally) day tables.

    Attributes
    ----------
    tt : Timetable
        The blocks, trips, legs and layovers (times [s], distances [km]); the whole
        timetable or a block chunk of it (:meth:`with_timetable`).
    weather_by_day : mapping of date to DayWeather
        Hourly weather of each service day (temperature [degC], relative humidity [%], wind
        [m/s]); at least the days of the scenario specs the context is used with.
    params : Parameters
        The parameter catalogue (``wrbus_opt/parameters.csv``), possibly a bus type's
        override (:meth:`with_params`).
    model : EnergyModel
        The cabin-factor model; read only where day tables are made.
    tables : mapping of date to DayTables or None
        The per-(realisation, hour) weather tables of ONE scenario spec's realisations
        (:func:`~wrbus_opt.scenarios.trip_draws.spec_day_tables`), or None: made on demand
        (:func:`wrbus_opt.scenarios.trip_draws.spec_tables`). They depend on the parameters (COP, cabin UA, drag, the
        ``cabin_heat_scale``), so :meth:`with_params` drops them.
    """

    tt: Timetable
    weather_by_day: Mapping[date, DayWeather]
    params: Parameters
    model: EnergyModel
    tables: Mapping[date, DayTables] | None = None

    def with_params(self, params: Parameters) -> EnergyContext:
        """The same inputs under ``params`` (e.g. a bus type's); the tables are dropped (they
        depend on the parameters: re-made on demand or given by :meth:`with_tables`)."""
        return dataclasses.replace(self, params=params, tables=None)

    def with_weather(self, weather_by_day: Mapping[date, DayWeather]) -> EnergyContext:
        """The same timetable, parameters and model on other days' weather (the tables, which
        depend on the weather, are dropped)."""
        return dataclasses.replace(self, weather_by_day=weather_by_day, tables=None)

    def with_timetable(self, tt: Timetable) -> EnergyContext:
        """The same inputs on ``tt``, e.g. a block chunk of the timetable
        (:func:`~wrbus_opt.energy.timetable.timetable_blocks`); the tables, per (realisation,
        hour), do not depend on the timetable and are kept."""
        return dataclasses.replace(self, tt=tt)

    def with_tables(self, tables: Mapping[date, DayTables] | None) -> EnergyContext:
        """The same inputs with precomputed day ``tables`` of a spec's realisations."""
        return dataclasses.replace(self, tables=tables)

    def for_days(self, days: Iterable[date]) -> EnergyContext:
        """The context restricted to ``days`` (weather and, when present, tables; the same
        objects, new small dicts). A day without weather raises ``KeyError``."""
        days = tuple(days)
        tables = self.tables
        return dataclasses.replace(
            self,
            weather_by_day={d: self.weather_by_day[d] for d in days},
            tables=None if tables is None else {d: tables[d] for d in days},
        )
