"""The model's energy of telemetry rows, split into the parts the calibration scales.

For a row ``r`` the model energy out of the battery (:func:`~wrbus_opt.energy.physics.legs.leg_energy`
on the row's date, no lever deployed) is, exactly where no leg's total is clipped at 0 and no
fuel-fired heater caps the demand,

    E_r = traction_scale T_r - R_r + cabin_heat_scale C_r + aux_power_kw H_r

with ``T_r`` traction at ``traction_scale = 1``, ``R_r`` regeneration, ``C_r`` electric cabin
heating at ``cabin_heat_scale = 1`` (legs and layovers) and ``H_r`` the hours the auxiliaries
run (legs' running + dwell time and layovers). :func:`row_parts` evaluates them once; the fit
then only multiplies and adds. A block-level row takes its block's parts scaled by
``km_r / block_km`` (a partial day runs the same mix); a fleet-level row takes the fleet's
total parts per km times ``km_r`` (the fleet's mean kWh/km on that date). A row with
``ambient_c`` is modelled with the day's hourly weather shifted by a constant so that the
time-weighted mean over the block's (or fleet's) service legs equals ``ambient_c``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from datetime import date
from typing import TYPE_CHECKING, Any

import numpy as np

from wrbus_opt.energy.physics.batch import leg_energy_batch
from wrbus_opt.energy.physics.legs import (
    WEATHER_VARIABLES,
    DayWeather,
    Timetable,
    day_weather,
)
from wrbus_opt.errors import InputError
from wrbus_opt.parameters import HEATER_FUEL_FIRED

if TYPE_CHECKING:
    from wrbus_opt.energy.physics.model import EnergyModel
    from wrbus_opt.parameters import Parameters

#: Parameters the calibration fits, in this order (catalogue names).
CALIBRATED = ("traction_scale", "aux_power_kw", "cabin_heat_scale")


@dataclass(frozen=True)
class RowParts:
    """Model energy parts of N rows (arrays (N,)).

    Attributes
    ----------
    traction_kwh : at ``traction_scale = 1`` [kWh]
    regen_kwh : [kWh]
    cabin_kwh : electric cabin heating at ``cabin_heat_scale = 1`` [kWh]
    aux_h : hours the auxiliaries run [h]
    temp_c : time-weighted mean ambient of the row's legs [degC] (``ambient_c`` when given)
    km : row distance [km]
    """

    traction_kwh: np.ndarray
    regen_kwh: np.ndarray
    cabin_kwh: np.ndarray
    aux_h: np.ndarray
    temp_c: np.ndarray
    km: np.ndarray

    def energy_kwh(self, values: dict[str, float]) -> np.ndarray:
        """``E_r`` at ``values`` (the three :data:`CALIBRATED` parameters) [kWh]."""
        return (
            values["traction_scale"] * self.traction_kwh
            - self.regen_kwh
            + values["cabin_heat_scale"] * self.cabin_kwh
            + values["aux_power_kw"] * self.aux_h
        )

    def subset(self, idx: np.ndarray) -> RowParts:
        """Rows ``idx``."""
        return RowParts(**{f: getattr(self, f)[idx] for f in self.__dataclass_fields__})


def base_parameters(params: Any) -> Any:
    """``params`` with the calibrated parameters at their neutral values (scales 1, aux 0),
    except ``cabin_heat_scale`` under fuel-fired heat (non-linear there; held)."""
    neutral = {"traction_scale": 1.0, "aux_power_kw": 0.0}
    if int(params.cabin_heater_mode) != HEATER_FUEL_FIRED:
        neutral["cabin_heat_scale"] = 1.0
    return dataclasses.replace(params, **neutral)


@dataclass(frozen=True)
class _Static:
    """Weather-independent per-block quantities of a timetable."""

    leg_starts: np.ndarray
    trip_starts: np.ndarray
    leg_h: np.ndarray  # leg running + dwell time [h]
    hour: np.ndarray  # hour index of each leg
    block_km: np.ndarray
    block_aux_h: np.ndarray


def _static(tt: Timetable) -> _Static:
    if tt.n_blocks == 0:
        raise InputError("timetable", None, "the instance has no blocks")
    leg_starts = np.flatnonzero(np.r_[True, np.diff(tt.leg_block) != 0])
    if len(leg_starts) != tt.n_blocks:
        raise InputError("timetable", None, "every block needs at least one leg")
    leg_h = (tt.leg_duration_s + tt.leg_dwell_s) / 3600.0
    lay_h = np.where(tt.lay_after_trip, tt.lay_duration_s, 0.0) / 3600.0
    trip_starts = np.asarray(tt.block_first_trip, dtype=np.int64)
    return _Static(
        leg_starts=leg_starts,
        trip_starts=trip_starts,
        leg_h=leg_h,
        hour=np.floor(tt.leg_depart_s / 3600.0).astype(np.int64),
        block_km=np.add.reduceat(tt.leg_distance_km, leg_starts),
        block_aux_h=np.add.reduceat(leg_h, leg_starts) + np.add.reduceat(lay_h, trip_starts),
    )


def _mean_temps(st: _Static, weather: DayWeather) -> tuple[np.ndarray, float]:
    """Time-weighted mean ambient of each block's legs and of the fleet's [degC]."""
    hour = np.clip(st.hour, 0, weather.hours - 1)
    wt = weather.temp_c[hour] * st.leg_h
    per_block = np.add.reduceat(wt, st.leg_starts) / np.maximum(
        np.add.reduceat(st.leg_h, st.leg_starts), 1e-12
    )
    return per_block, float(wt.sum() / max(st.leg_h.sum(), 1e-12))


def _day_parts(
    tt: Timetable,
    st: _Static,
    weather: DayWeather,
    params0: Parameters,
    model: EnergyModel,
    offs: np.ndarray,
) -> dict[str, np.ndarray]:
    """Per (offset, block) parts ``(R, B)`` [kWh] of one day."""
    n_b = tt.n_blocks
    batch = leg_energy_batch(
        tt, weather, params0, model, np.zeros(n_b, dtype=bool), np.ones(n_b),
        offs, np.full(len(offs), -1, dtype=np.int64),
    )  # fmt: skip

    def by_block(a: np.ndarray) -> np.ndarray:
        return np.add.reduceat(np.asarray(a, dtype=np.float64), st.leg_starts, axis=1)

    lay = np.add.reduceat(np.asarray(batch.lay_kwh, dtype=np.float64), st.trip_starts, axis=1)
    # params0 has aux 0 (lay_kwh = layover cabin + 0 aux), unless fuel-fired heat holds it
    return {
        "traction_kwh": by_block(batch.traction_kwh),
        "regen_kwh": by_block(batch.regen_kwh),
        "cabin_kwh": by_block(batch.cabin_kwh) + lay,
    }


def row_parts(
    inst: Any, tt: Timetable, model: EnergyModel, days: np.ndarray, block_id: np.ndarray,
    km: np.ndarray, ambient_c: np.ndarray,
) -> RowParts:  # fmt: skip
    """:class:`RowParts` of rows (date, block or ``""`` for fleet level, km, ambient or NaN).

    One batched leg-energy evaluation per date (all the date's ambient shifts at once).
    """
    params0 = base_parameters(inst.params)
    st = _static(tt)
    index = {str(b): i for i, b in enumerate(tt.block_ids)}
    n = len(km)
    out = {f: np.zeros(n) for f in ("traction_kwh", "regen_kwh", "cabin_kwh", "aux_h", "temp_c")}
    fleet_km = float(st.block_km.sum())
    for day in sorted(set(days.tolist())):
        rows = np.flatnonzero(days == day)
        weather = day_weather(inst.model_weather, day)
        t_block, t_fleet = _mean_temps(st, weather)
        b = np.array([index.get(str(block_id[r]), -1) for r in rows])
        base_t = np.where(b >= 0, t_block[np.maximum(b, 0)], t_fleet)
        amb = ambient_c[rows]
        row_off = np.where(np.isfinite(amb), amb - base_t, 0.0)
        offs, which = np.unique(np.round(row_off, 6), return_inverse=True)
        parts = _day_parts(tt, st, weather, params0, model, offs)
        for name in ("traction_kwh", "regen_kwh", "cabin_kwh"):
            tab = parts[name]
            fleet = tab.sum(axis=1) / fleet_km
            block_val = tab[which, np.maximum(b, 0)] / st.block_km[np.maximum(b, 0)]
            out[name][rows] = np.where(b >= 0, block_val, fleet[which]) * km[rows]
        aux_per_km = np.where(b >= 0, st.block_aux_h[np.maximum(b, 0)]
                              / st.block_km[np.maximum(b, 0)],
                              st.block_aux_h.sum() / fleet_km)  # fmt: skip
        out["aux_h"][rows] = aux_per_km * km[rows]
        out["temp_c"][rows] = base_t + row_off
    return RowParts(km=np.asarray(km, dtype=float), **out)


def complete_days(inst: Any, first: date | None = None, last: date | None = None) -> list[date]:
    """Dates (between ``first`` and ``last``) whose 36 h of model weather are complete: the
    days :func:`~wrbus_opt.energy.physics.legs.day_weather` accepts (same time origin: local noon
    minus 12 h, else local midnight; every hour present with finite temperature, RH, wind)."""
    import pandas as pd

    weather = inst.model_weather
    utc = pd.to_datetime(weather["time_utc"], utc=True).dt.tz_convert(None)
    utc = utc.to_numpy("datetime64[s]")
    local = pd.to_datetime(weather["time_local"]).to_numpy("datetime64[s]")
    finite = np.all(np.isfinite(weather[list(WEATHER_VARIABLES)].to_numpy(float)), axis=1)
    good = pd.Index(utc[finite])
    by_local = pd.Series(utc, index=local)
    by_local = by_local[~by_local.index.duplicated()]
    days = np.unique(local.astype("datetime64[D]"))
    if first is not None:
        days = days[days >= np.datetime64(first)]
    if last is not None:
        days = days[days <= np.datetime64(last)]
    noon = by_local.reindex(days + np.timedelta64(12, "h")).to_numpy("datetime64[s]")
    midnight = by_local.reindex(days.astype("datetime64[s]")).to_numpy("datetime64[s]")
    origin = np.where(np.isnat(noon), midnight, noon - np.timedelta64(12, "h"))
    hours = origin[:, None] + np.arange(36) * np.timedelta64(1, "h")
    present = good.get_indexer(hours.ravel()).reshape(hours.shape) >= 0
    ok = ~np.isnat(origin) & present.all(axis=1)
    return [d for d in days[ok].astype(object).tolist()]
