"""Independent EnergyPlus 25.2 bus-cabin heating reference (method paper,
section "Open data and simulation reference").

:func:`energyplus_reference` picks the coldest full weather year, writes its
EPW (``reference.epw``) and the bus-cabin IDF (``bus_cabin.idf``), runs the
real EnergyPlus engine, and caches the 8,760 hourly heating records as
``heating_hourly.csv.gz`` plus ``energyplus_run.json``.
:func:`load_energyplus_reference` reads that cache back.

The pieces live in :mod:`~wrbus_opt.energy.energyplus.cabin` (cabin data),
:mod:`~wrbus_opt.energy.energyplus.idf` and :mod:`~wrbus_opt.energy.energyplus.idf_objects`
(model input), :mod:`~wrbus_opt.energy.energyplus.epw` and
:mod:`~wrbus_opt.data.weather.epw_format` (weather) and
:mod:`~wrbus_opt.energy.energyplus.run` (engine and results).
"""

from __future__ import annotations

import dataclasses
import gzip
import json
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from wrbus_opt.data.weather.epw_format import EpwLocation, read_epw_template
from wrbus_opt.energy.energyplus.cabin import ANNUAL, DEFAULT_BUS_CABIN, BusCabinSpec, RunPeriod
from wrbus_opt.energy.energyplus.epw import EpwReport, choose_reference_year, write_epw
from wrbus_opt.energy.energyplus.idf import write_bus_cabin_idf
from wrbus_opt.energy.energyplus.run import (
    HOURLY_COLUMNS,
    EnergyPlusError,
    EnergyPlusResult,
    run_energyplus,
)
from wrbus_opt.errors import InputError
from wrbus_opt.io import json_default, write_bytes_atomic, write_text_atomic

if TYPE_CHECKING:
    from wrbus_opt.parameters import Parameters

__all__ = [
    "ANNUAL",
    "BusCabinSpec",
    "EnergyPlusError",
    "EnergyPlusResult",
    "EpwLocation",
    "EpwReport",
    "RunPeriod",
    "choose_reference_year",
    "energyplus_reference",
    "load_energyplus_reference",
    "run_energyplus",
    "write_bus_cabin_idf",
    "write_epw",
]

IDF_NAME = "bus_cabin.idf"
EPW_NAME = "reference.epw"
HOURLY_NAME = "heating_hourly.csv.gz"
RUN_JSON_NAME = "energyplus_run.json"
RUN_SUBDIR = "energyplus_out"
HOURS_PER_YEAR = 8760


def bus_cabin_spec_from_params(
    params: Parameters, base: BusCabinSpec = DEFAULT_BUS_CABIN
) -> BusCabinSpec:
    """The EnergyPlus cabin described by the same catalogue inputs as the lumped backbone.

    Geometry (``cabin_length_m`` ...), occupants and their sensible gain, the heating setpoint
    and the air change are taken from the catalogue, so that the independent reference and the
    backbone describe one bus: in service the air change is
    ``infiltration_base_ach + door_exchange_m3_per_stop * reference_stops_per_hour / V`` [1/h]
    (door cycling), in lay-up ``infiltration_base_ach``. Envelope layers, glazing and schedule
    stay those of ``base`` -- EnergyPlus resolves them, the backbone lumps them into ``UA``.
    """
    volume_m3 = params.cabin_length_m * params.cabin_width_m * params.cabin_height_m
    service_ach = (
        params.infiltration_base_ach
        + params.door_exchange_m3_per_stop * params.reference_stops_per_hour / volume_m3
    )
    return dataclasses.replace(
        base,
        length_m=float(params.cabin_length_m),
        width_m=float(params.cabin_width_m),
        height_m=float(params.cabin_height_m),
        occupants=int(round(params.occupants)),
        occupant_sensible_heat_w=float(params.occupant_sensible_w),
        occupant_total_heat_w=max(base.occupant_total_heat_w, float(params.occupant_sensible_w)),
        heating_setpoint_c=float(params.cabin_setpoint_c),
        infiltration_service_ach=float(service_ach),
        infiltration_layup_ach=float(params.infiltration_base_ach),
    )


def energyplus_reference(
    weather: pd.DataFrame,
    template_epw: Path,
    outdir: Path,
    spec: BusCabinSpec = DEFAULT_BUS_CABIN,
    year: int | None = None,
    location: EpwLocation | None = None,
    timeout_s: float = 600,
) -> EnergyPlusResult:
    """Build and run the annual EnergyPlus bus-cabin reference and cache it.

    Parameters
    ----------
    weather : pandas.DataFrame
        Hourly record: ``time_utc`` (tz-aware), ``temp_c`` [degC],
        ``rh_pct`` [%], ``wind_ms`` [m/s]; NaN = missing.
    template_epw : Path
        Full-year EPW for the fields the record lacks (e.g. Toronto CWEC).
    outdir : Path
        Receives ``bus_cabin.idf``, ``reference.epw``, ``heating_hourly.csv.gz``,
        ``energyplus_run.json`` and the engine outputs in ``energyplus_out/``.
    spec : BusCabinSpec
        Cabin model inputs.
    year : int, optional
        Reference year; default :func:`choose_reference_year` (coldest full
        year, in the template's local standard time).
    location : EpwLocation, optional
        Overrides the template's LOCATION header.
    timeout_s : float [s]

    Returns
    -------
    EnergyPlusResult
        With 8,760 hourly rows (Jan 1 - Dec 31, Feb 29 absent).
    """
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    utc_offset_h = (
        read_epw_template(Path(template_epw)).location.utc_offset_h
        if location is None
        else location.utc_offset_h
    )
    if year is None:
        year = choose_reference_year(weather, utc_offset_h=utc_offset_h)
    report = write_epw(outdir / EPW_NAME, weather, year, Path(template_epw), location)
    idf = write_bus_cabin_idf(outdir / IDF_NAME, spec, ANNUAL, year)
    result = run_energyplus(idf, report.path, outdir / RUN_SUBDIR, timeout_s=timeout_s, year=year)
    hourly = result.hourly.loc[:, list(HOURLY_COLUMNS)]
    if len(hourly) != HOURS_PER_YEAR:
        raise EnergyPlusError(f"annual run gave {len(hourly)} hourly rows, expected 8760")
    csv_path = outdir / HOURLY_NAME
    text = hourly.to_csv(index=False, float_format="%.6g", date_format="%Y-%m-%d %H:%M")
    # gzip.compress: no file name and a fixed time in the header, so equal runs give equal bytes
    write_bytes_atomic(csv_path, gzip.compress(text.encode("utf-8"), 9, mtime=0))
    meta = {
        "year": int(year),
        "energyplus_version": result.energyplus_version,
        "elapsed_s": round(result.elapsed_s, 3),
        "warnings": result.warnings,
        "annual_heating_kwh": float(np.sum(hourly["heating_kwh"])),
        "time_convention": (
            "time_local_standard is the start of each hour in local standard time "
            f"(UTC{utc_offset_h:+g} h, no DST); Feb 29 absent in leap years"
        ),
        "heating_variable": "Zone Ideal Loads Zone Sensible Heating Energy [J] / 3.6e6",
        "epw_report": report.to_dict(),
        "spec": dataclasses.asdict(spec),
        "files": {"idf": IDF_NAME, "epw": EPW_NAME, "hourly": HOURLY_NAME},
    }
    write_text_atomic(outdir / RUN_JSON_NAME, json.dumps(meta, indent=2, default=json_default))
    return dataclasses.replace(result, hourly=hourly)


def _energyplus_command(outdir: Path) -> str:
    """The ``wrbus`` command that writes the reference cached in ``outdir``."""
    outdir = Path(outdir)
    instance = outdir.parent if outdir.name == "energyplus" else "DIR"
    return f"wrbus energyplus run {instance}"


def load_energyplus_reference(outdir: Path) -> pd.DataFrame:
    """Read the cached hourly reference written by :func:`energyplus_reference`.

    Returns
    -------
    pandas.DataFrame
        ``time_local_standard`` (naive datetime, hour start, LST),
        ``outdoor_temp_c`` [degC], ``heating_kwh`` [kWh], ``zone_temp_c`` [degC];
        8,760 rows.

    Raises
    ------
    InputError
        If the file is missing, lacks a column, has the wrong number of rows,
        or holds non-finite values.
    """
    path = Path(outdir) / HOURLY_NAME
    if not path.is_file():
        raise InputError(
            path, None, f"no cached EnergyPlus reference; run `{_energyplus_command(outdir)}`"
        )
    frame = pd.read_csv(path, compression="gzip")
    missing = [c for c in HOURLY_COLUMNS if c not in frame.columns]
    if missing:
        raise InputError(path, None, f"missing column(s) {missing}")
    if len(frame) != HOURS_PER_YEAR:
        raise InputError(path, None, f"expected 8760 hourly rows, got {len(frame)}")
    try:
        frame["time_local_standard"] = pd.to_datetime(
            frame["time_local_standard"], format="%Y-%m-%d %H:%M"
        )
    except ValueError as exc:
        raise InputError(path, "column 'time_local_standard'", f"bad timestamp ({exc})") from exc
    values = frame[list(HOURLY_COLUMNS[1:])].to_numpy(dtype=float)
    if not np.isfinite(values).all():
        row = int(np.flatnonzero(~np.isfinite(values).all(axis=1))[0])
        raise InputError(path, f"row {row + 2}", "non-finite value")
    return frame.loc[:, list(HOURLY_COLUMNS)]
