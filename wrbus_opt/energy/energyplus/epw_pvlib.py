"""An EPW template made from the instance's own record and location, for instances built without
a typical-year EPW (``instance.toml`` has no ``epw_template``).

:func:`write_pvlib_template` writes a full-year EPW of the reference year that
:func:`~wrbus_opt.energy.energyplus.epw.write_epw` then fills with the record exactly as it fills
a real template (dry bulb, RH and wind of the record; dew point derived; IR 9999). Field sources:

- **site**: latitude/longitude = the centroid of the instance's terminals (``terminals.parquet``,
  the stops where blocks lay over); elevation 0 m (the instance does not record one); UTC offset =
  the standard offset of the instance's time zone.
- **solar** (pvlib, offline): solar position by :func:`pvlib.solarposition.get_solarposition`
  at the middle of each EPW hour (EPW radiation is the energy of the hour *ending* at the row's
  hour); global, direct normal and diffuse horizontal irradiance from the **Ineichen clear-sky
  model with pvlib's Linke turbidity climatology** (``LinkeTurbidities.h5`` ships in the pvlib
  wheel, so no download); extraterrestrial direct normal from
  :func:`pvlib.irradiance.get_extra_radiation`, extraterrestrial horizontal = that times
  ``cos(zenith)`` (0 below the horizon). **Clear sky, unscaled**: the instance weather has
  ``temp_c``, ``rh_pct`` and ``wind_ms`` only -- no cloud, sunshine or clearness field -- so
  there is no estimate to scale by. Total and opaque sky cover are written 0 (clear), which is
  what the irradiance assumes; with IR set to 9999 EnergyPlus then derives the sky's long-wave
  radiation from a clear sky. Both make this reference conservative for heating at night and
  generous with solar gains by day, relative to a real typical year.
- **pressure**: standard atmosphere at the elevation (:func:`pvlib.atmosphere.alt2pres`,
  101,325 Pa at 0 m).
- **dry bulb, RH, wind in hours the record lacks**: the record's own climatology -- the mean of
  the record's values at the same (month, day, hour) of local standard time over its years, else
  of the same (month, hour), else the record mean, else RH 70 % / wind 4 m/s / 0 degC (the
  instance's model weather, :func:`wrbus_opt.data.weather.complete.fill_from_climatology`, fills RH and wind the same way so that
  the energy models see what EnergyPlus saw).
- **missing** (EPW missing codes, EnergyPlus substitutes or ignores them): illuminances and
  zenith luminance, wind direction (999), visibility, ceiling height (77777, unlimited), present
  weather, precipitable water, aerosol optical depth, albedo; snow depth and precipitation 0;
  ground temperatures, design conditions and typical periods absent from the header.
"""

from __future__ import annotations

import calendar
import datetime as dt
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from wrbus_opt.data.weather.complete import FALLBACK, climatology
from wrbus_opt.data.weather.epw_format import (
    EPW_FIELDS,
    EpwLocation,
    epw_hour_keys,
    epw_instants_lst,
)
from wrbus_opt.errors import InputError
from wrbus_opt.io import write_text_atomic

EPW_SOURCE_PVLIB = (
    "pvlib clear-sky (Ineichen, Linke turbidity climatology) from the instance record"
)
"""The ``epw_source`` recorded when the EPW came from :func:`write_pvlib_template`."""
CLEARSKY_MODEL = "ineichen"
ELEVATION_M = 0.0
_IDX = {name: i for i, name in enumerate(EPW_FIELDS)}


@dataclass(frozen=True)
class Site:
    """Where the instance is: the terminals' centroid, elevation, standard UTC offset [h]."""

    latitude_deg: float
    longitude_deg: float
    elevation_m: float
    utc_offset_h: float

    def location(self, name: str) -> EpwLocation:
        return EpwLocation(name, "-", "-", "wrbus_opt pvlib", "999999", round(self.latitude_deg, 4),
                           round(self.longitude_deg, 4), self.utc_offset_h, self.elevation_m)  # fmt: skip


def instance_site(inst: Any) -> Site:
    """The :class:`Site` of an instance (centroid of its terminals' coordinates)."""
    from wrbus_opt.data.weather import standard_offset

    terms = inst.terminals
    lat = pd.to_numeric(terms["lat"], errors="coerce").to_numpy(float)
    lon = pd.to_numeric(terms["lon"], errors="coerce").to_numpy(float)
    ok = np.isfinite(lat) & np.isfinite(lon)
    if not ok.any():
        raise InputError(Path(inst.path or ".") / "terminals.parquet", "lat/lon",
                         "no terminal coordinates: cannot place the site for the solar model")  # fmt: skip
    offset_h = standard_offset(inst.timezone).total_seconds() / 3600.0
    return Site(float(lat[ok].mean()), float(lon[ok].mean()), ELEVATION_M, offset_h)


def clear_sky(site: Site, year: int) -> pd.DataFrame:
    """Hourly clear-sky irradiance [W/m2] of the 8,760 EPW rows of ``year`` (hour-ending rows,
    evaluated at the middle of the hour): ``ghi, dni, dhi, etr_h, etr_dni, zenith``."""
    import warnings

    import pvlib

    mid = epw_instants_lst(year) - pd.Timedelta(minutes=30)
    times = (pd.DatetimeIndex(mid) - pd.Timedelta(hours=site.utc_offset_h)).tz_localize("UTC")
    loc = pvlib.location.Location(site.latitude_deg, site.longitude_deg, tz="UTC",
                                  altitude=site.elevation_m)  # fmt: skip
    with warnings.catch_warnings():  # pvlib 0.16 still reads DatetimeIndex.dayofyear
        warnings.filterwarnings("ignore", message=".*dayofyear is deprecated")
        sky = loc.get_clearsky(times, model=CLEARSKY_MODEL)
        zenith = loc.get_solarposition(times)["apparent_zenith"].to_numpy(float)
        etr_dni = np.asarray(pvlib.irradiance.get_extra_radiation(times), float)
    etr_h = np.clip(etr_dni * np.cos(np.radians(zenith)), 0.0, None)
    frame = pd.DataFrame(
        {c: np.clip(sky[c].to_numpy(float), 0.0, None) for c in ("ghi", "dni", "dhi")}
    )
    frame["etr_h"], frame["etr_dni"], frame["zenith"] = etr_h, etr_dni, zenith
    frame.index = epw_instants_lst(year)
    return frame


def pvlib_epw_text(weather: pd.DataFrame, year: int, site: Site, name: str) -> str:
    """The text of the full-year EPW template of ``year`` (see the module notes)."""
    import pvlib

    keys = epw_hour_keys(year)
    instants = epw_instants_lst(year)
    sun = clear_sky(site, year)
    clim = {v: climatology(weather, v, instants, site.utc_offset_h) for v in FALLBACK}
    pressure = int(round(float(pvlib.atmosphere.alt2pres(site.elevation_m))))
    rows = []
    for i, (m, d, h) in enumerate(keys):
        row = ["0"] * len(EPW_FIELDS)
        vals = {
            "year": year, "month": m, "day": d, "hour": h, "minute": 60,
            "data_source_flags": "?9?9?9?9E0?9?9?9?9?9?9?9?9?9?9?9?9?9?9*9*9?9?9?9",
            "dry_bulb_temperature": f"{clim['temp_c'][i]:.1f}",
            "dew_point_temperature": "99.9", "relative_humidity": f"{clim['rh_pct'][i]:.0f}",
            "atmospheric_station_pressure": pressure,
            "extraterrestrial_horizontal_radiation": f"{sun['etr_h'].iat[i]:.0f}",
            "extraterrestrial_direct_normal_radiation": f"{sun['etr_dni'].iat[i]:.0f}",
            "horizontal_infrared_radiation_intensity": 9999,
            "global_horizontal_radiation": f"{sun['ghi'].iat[i]:.0f}",
            "direct_normal_radiation": f"{sun['dni'].iat[i]:.0f}",
            "diffuse_horizontal_radiation": f"{sun['dhi'].iat[i]:.0f}",
            "global_horizontal_illuminance": 999999, "direct_normal_illuminance": 999999,
            "diffuse_horizontal_illuminance": 999999, "zenith_luminance": 9999,
            "wind_direction": 999, "wind_speed": f"{clim['wind_ms'][i]:.1f}",
            "total_sky_cover": 0, "opaque_sky_cover": 0, "visibility": 9999,
            "ceiling_height": 77777, "present_weather_observation": 9,
            "present_weather_codes": 999999999, "precipitable_water": 999,
            "aerosol_optical_depth": 0.999, "snow_depth": 0, "days_since_last_snowfall": 88,
            "albedo": 999, "liquid_precipitation_depth": 0, "liquid_precipitation_quantity": 0,
        }  # fmt: skip
        for k, v in vals.items():
            row[_IDX[k]] = str(v)
        rows.append(",".join(row))
    weekday = calendar.day_name[dt.date(year, 1, 1).weekday()]
    header = [
        site.location(name).header_line(),
        "DESIGN CONDITIONS,0",
        "TYPICAL/EXTREME PERIODS,0",
        "GROUND TEMPERATURES,0",
        "HOLIDAYS/DAYLIGHT SAVINGS,No,0,0,0",
        f"COMMENTS 1,wrbus_opt {EPW_SOURCE_PVLIB}; pvlib {pvlib.__version__}; clear sky unscaled "
        "(the record has no cloud field); sky cover 0",
        "COMMENTS 2,T/RH/wind here are the record's climatology; write_epw replaces them by the "
        "record's own values where it has them",
        f"DATA PERIODS,1,1,Data,{weekday}, 1/ 1,12/31",
    ]
    return "\n".join(header + rows) + "\n"


def write_pvlib_template(path: Path, weather: pd.DataFrame, year: int, site: Site,
                         name: str = "wrbus") -> Path:  # fmt: skip
    """Write the EPW template of ``year`` at ``path`` (atomically) and return the path."""
    return write_text_atomic(
        Path(path), pvlib_epw_text(weather, year, site, name.replace(",", " "))
    )
