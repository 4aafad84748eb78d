"""Tests of the EnergyPlus bus-cabin reference, running the real engine."""

from __future__ import annotations

import calendar
import json
import math
import sqlite3
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from wrbus_opt.energy.energyplus.cabin import BusCabinSpec, RunPeriod
from wrbus_opt.energy.energyplus.epw import choose_reference_year, write_epw
from wrbus_opt.energy.energyplus.idf import bus_cabin_idf_text, write_bus_cabin_idf
from wrbus_opt.energy.energyplus.reference import (
    EnergyPlusError,
    energyplus_reference,
    load_energyplus_reference,
)
from wrbus_opt.energy.energyplus.run import parse_err, run_energyplus
from wrbus_opt.errors import InputError

DATA = Path(__file__).resolve().parents[1] / "fixtures" / "energyplus"
CUT_EPW = DATA / "cwec_toronto_jan1-3.epw"
MARKER_BASE_PA = 90_000  # template pressure = marker + hour of year (0-based)
UTC_OFFSET_H = -5  # Toronto, from the fixture's LOCATION header


def _epw_rows(path: Path) -> tuple[list[str], dict[tuple[int, int, int], list[str]]]:
    lines = path.read_text(encoding="latin-1").splitlines()
    rows = {}
    for line in lines[8:]:
        parts = line.split(",")
        rows[(int(parts[1]), int(parts[2]), int(parts[3]))] = parts
    return lines[:8], rows


@pytest.fixture(scope="module")
def template(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A full-year template from the 72 real CWEC rows of Jan 1-3.

    Day-of-year ``n`` (1-based) reuses the real rows of Jan ``(n-1) % 3 + 1``;
    the pressure field is set to ``MARKER_BASE_PA + hour of year``.
    """
    header, cut = _epw_rows(CUT_EPW)
    assert len(cut) == 72
    lines = list(header)
    hoy = 0
    doy = 0
    for month in range(1, 13):
        for day in range(1, calendar.monthrange(2001, month)[1] + 1):
            doy += 1
            for hour in range(1, 25):
                row = list(cut[(1, (doy - 1) % 3 + 1, hour)])
                row[1], row[2], row[3] = str(month), str(day), str(hour)
                row[9] = str(MARKER_BASE_PA + hoy)
                lines.append(",".join(row))
                hoy += 1
    assert hoy == 8760
    path = tmp_path_factory.mktemp("template") / "template.epw"
    path.write_text("\n".join(lines) + "\n", encoding="latin-1")
    return path


def _frame(lst: pd.DatetimeIndex, temp_c, rh_pct=70.0, wind_ms=3.0) -> pd.DataFrame:
    """Weather frame from local-standard instants (converted to UTC)."""
    n = len(lst)
    return pd.DataFrame(
        {
            "time_utc": (lst - pd.Timedelta(hours=UTC_OFFSET_H)).tz_localize("UTC"),
            "temp_c": np.broadcast_to(np.asarray(temp_c, dtype=float), n).copy(),
            "rh_pct": np.broadcast_to(np.asarray(rh_pct, dtype=float), n).copy(),
            "wind_ms": np.broadcast_to(np.asarray(wind_ms, dtype=float), n).copy(),
        }
    )


# --------------------------------------------------------------------------- EPW


def test_write_epw_round_trips_record_and_fills_template(tmp_path: Path, template: Path) -> None:
    lst = pd.date_range("2017-01-01 00:00", "2017-01-03 23:00", freq="h")
    hours = np.arange(len(lst))
    temp = np.round(-10.0 + 0.1 * hours, 1)  # distinct value in every hour
    rh = 50.0 + (hours % 40)
    wind = np.round(0.1 * (hours % 50), 1)
    weather = _frame(lst, temp, rh, wind)
    weather.loc[10, "rh_pct"] = np.nan  # one missing RH hour: 2017-01-01 10:00 LST
    report = write_epw(tmp_path / "out.epw", weather, 2017, template)
    header, rows = _epw_rows(report.path)
    _, tpl = _epw_rows(template)

    assert len(rows) == 8760
    # Row (1, 1, h) is the observation at Jan 1 h:00 LST; hour 24 is Jan 2 00:00.
    assert float(rows[(1, 1, 5)][6]) == pytest.approx(temp[5])
    assert float(rows[(1, 1, 24)][6]) == pytest.approx(temp[24])
    assert float(rows[(1, 3, 23)][6]) == pytest.approx(temp[71])
    assert float(rows[(1, 2, 7)][21]) == pytest.approx(wind[31])
    assert float(rows[(1, 2, 7)][8]) == pytest.approx(rh[31])
    # Jan 3 hour 24 = Jan 4 00:00 is not in the record: the template's value.
    assert rows[(1, 3, 24)][6] == tpl[(1, 3, 24)][6]
    # The missing RH hour (row (1, 1, 10)) is taken from the template.
    assert rows[(1, 1, 10)][8] == tpl[(1, 1, 10)][8]
    covered = 71  # instants Jan 1 01:00 .. Jan 3 23:00
    assert report.hours_filled_from_template == {
        "dry_bulb_temperature": 8760 - covered,
        "relative_humidity": 8760 - covered + 1,
        "wind_speed": 8760 - covered,
    }
    # Template fields by hour of year: Mar 1 hour 1 is hour-of-year 59*24.
    assert int(rows[(3, 1, 1)][9]) == MARKER_BASE_PA + 59 * 24
    assert int(rows[(12, 31, 24)][9]) == MARKER_BASE_PA + 8759
    # Real template solar at Jan 2 noon (fixture row) is kept.
    assert rows[(1, 2, 12)][13] == tpl[(1, 2, 12)][13] == "217"
    # Dew point is derived: inverting Magnus with (T, Td) gives back the RH.
    t, td, rh_written = (float(rows[(1, 2, 7)][i]) for i in (6, 7, 8))

    def e_sat(x: float) -> float:
        return 6.112 * math.exp(17.62 * x / (243.12 + x))

    assert 100 * e_sat(td) / e_sat(t) == pytest.approx(rh_written, abs=1.5)
    assert td <= t
    assert rows[(1, 2, 7)][12] == "9999"  # IR left to EnergyPlus
    assert {r[0] for r in rows.values()} == {"2017"}
    assert header[7].startswith("DATA PERIODS,1,1,Data,Sunday")  # 2017-01-01 was a Sunday
    assert header[0].startswith("LOCATION,Toronto Int'l")
    assert "dry_bulb_temperature" in report.fields_from_record
    assert "dew_point_temperature" in report.fields_derived
    assert "global_horizontal_radiation" in report.fields_from_template
    assert not report.leap_day_dropped


def test_write_epw_leap_year_drops_feb29(tmp_path: Path, template: Path) -> None:
    lst = pd.date_range("2016-02-28 00:00", "2016-03-02 00:00", freq="h")
    temp = np.round(np.linspace(-5, 5, len(lst)), 1)
    report = write_epw(tmp_path / "leap.epw", _frame(lst, temp), 2016, template)
    _, rows = _epw_rows(report.path)
    assert len(rows) == 8760 and (2, 29, 1) not in rows
    assert report.leap_day_dropped and any("Feb 29" in n for n in report.notes)
    at = {t: v for t, v in zip(lst, temp, strict=True)}
    assert float(rows[(3, 1, 1)][6]) == pytest.approx(at[pd.Timestamp("2016-03-01 01:00")])
    assert float(rows[(2, 28, 24)][6]) == pytest.approx(at[pd.Timestamp("2016-02-29 00:00")])
    assert int(rows[(3, 1, 1)][9]) == MARKER_BASE_PA + 59 * 24


def test_write_epw_rejects_bad_input(tmp_path: Path, template: Path) -> None:
    lst = pd.date_range("2017-01-01", periods=5, freq="h")
    naive = _frame(lst, 0.0)
    naive["time_utc"] = naive["time_utc"].dt.tz_localize(None)
    with pytest.raises(InputError, match="tz-aware"):
        write_epw(tmp_path / "x.epw", naive, 2017, template)
    off_hour = _frame(lst + pd.Timedelta(minutes=30), 0.0)
    with pytest.raises(InputError, match="not on the hour"):
        write_epw(tmp_path / "x.epw", off_hour, 2017, template)
    hot = _frame(lst, [0, 0, 99, 0, 0])
    with pytest.raises(InputError, match="row 2, column 'temp_c'"):
        write_epw(tmp_path / "x.epw", hot, 2017, template)
    with pytest.raises(InputError, match="lacks 8688 of the 8760 hours"):
        write_epw(tmp_path / "x.epw", _frame(lst, 0.0), 2017, CUT_EPW)
    assert not (tmp_path / "x.epw").exists()


def test_choose_reference_year_picks_coldest_full_year() -> None:
    parts = []
    # 2019: full, mild. 2020 (leap): full, colder. 2021: coldest but wind 50 % missing.
    for year, temp in ((2019, 10.0), (2020, 5.0), (2021, -10.0)):
        lst = pd.date_range(f"{year}-01-01 00:00", f"{year}-12-31 23:00", freq="h")
        frame = _frame(lst, temp)
        if year == 2021:
            frame.loc[frame.index[::2], "wind_ms"] = np.nan
        parts.append(frame)
    weather = pd.concat(parts, ignore_index=True)
    assert choose_reference_year(weather) == 2020
    # Remove 6 % of 2020's temperatures: 2019 is then the only full year.
    in_2020 = weather.index[8760 : 8760 + 8784]
    weather.loc[in_2020[: int(0.06 * 8784)], "temp_c"] = np.nan
    assert choose_reference_year(weather) == 2019
    only_2021 = parts[2]
    with pytest.raises(InputError, match=r"2021: temp_c 100.0%, rh_pct 100.0%, wind_ms 50.0%"):
        choose_reference_year(only_2021)


def test_choose_reference_year_uses_local_standard_time() -> None:
    # Hours 2019-01-01 00:00 .. 04:00 UTC are still 2018 in Toronto standard time.
    utc = pd.date_range("2019-01-01 00:00", "2019-12-31 23:00", freq="h", tz="UTC")
    weather = pd.DataFrame({"time_utc": utc, "temp_c": 0.0, "rh_pct": 80.0, "wind_ms": 2.0})
    assert choose_reference_year(weather) == 2019
    # LST 2019 holds UTC 2019-01-01 05:00 .. 12-31 23:00 = 8755 h; 500 T missing:
    # T 8255/8760 = 94.2 %, RH and wind 8755/8760 = 99.9 %.
    weather.loc[weather.index[-500:], "temp_c"] = np.nan
    with pytest.raises(InputError, match=r"2019: temp_c 94\.2%, rh_pct 99\.9%"):
        choose_reference_year(weather)


# ------------------------------------------------------------------ EnergyPlus


def test_parse_err_counts_severe_and_fatal() -> None:
    text = (
        "Program Version,EnergyPlus, Version 25.2.0-abc123, YMD=2026.01.01 00:00,\n"
        "   ** Warning ** something mild\n"
        "   ** Severe  ** Construction=BUS WALL: Material=X not found\n"
        "   **   ~~~   ** in object Construction\n"
        "   **  Fatal  ** GetSurfaceData: Errors discovered\n"
        "   ************* EnergyPlus Terminated--Fatal Error Detected. 1 Warning; 1 Severe "
        "Errors; Elapsed Time=00hr 00min  0.10sec\n"
    )
    s = parse_err(text)
    assert (s.version, s.warnings, s.severe, s.fatal, s.completed) == (
        "25.2.0-abc123",
        1,
        1,
        True,
        False,
    )
    assert s.severe_lines[0].endswith("Material=X not found")
    assert len(s.severe_lines) == 3


@pytest.mark.energyplus
def test_broken_idf_raises_with_severe_lines(tmp_path: Path, template: Path) -> None:
    text = bus_cabin_idf_text(BusCabinSpec(), RunPeriod(1, 1, 1, 1), 2017)
    good = "Construction,\n  Bus wall,\n  Aluminium skin 2mm,"
    assert good in text
    idf = tmp_path / "broken.idf"
    idf.write_text(text.replace(good, "Construction,\n  Bus wall,\n  Unobtainium 2mm,"))
    with pytest.raises(EnergyPlusError, match="Severe") as info:
        run_energyplus(idf, template, tmp_path / "run")
    assert "UNOBTAINIUM 2MM" in str(info.value).upper()


def _cold_then_mild_weather() -> pd.DataFrame:
    lst = pd.date_range("2016-12-31 00:00", "2017-01-06 00:00", freq="h")
    diurnal = 3.0 * np.sin(2 * np.pi * (lst.hour.to_numpy() - 9) / 24)
    base = np.where(lst < pd.Timestamp("2017-01-03 00:00"), -15.0, 5.0)
    return _frame(lst, np.round(base + diurnal, 1), 75.0, 4.0)


@pytest.fixture(scope="module")
def short_run(tmp_path_factory: pytest.TempPathFactory, template: Path):
    out = tmp_path_factory.mktemp("short")
    weather = _cold_then_mild_weather()
    write_epw(out / "w.epw", weather, 2017, template)
    write_bus_cabin_idf(out / "bus.idf", BusCabinSpec(), RunPeriod(1, 1, 1, 4), 2017)
    return weather, run_energyplus(out / "bus.idf", out / "w.epw", out / "run", year=2017)


@pytest.mark.energyplus
def test_short_run_heating_rises_as_temperature_falls(short_run) -> None:
    _, result = short_run
    h = result.hourly
    assert len(h) == 4 * 24
    assert h["time_local_standard"].iloc[0] == pd.Timestamp("2017-01-01 00:00")
    assert h["time_local_standard"].iloc[-1] == pd.Timestamp("2017-01-04 23:00")
    daily = h.groupby(h["time_local_standard"].dt.day)["heating_kwh"].sum()
    daily_t = h.groupby(h["time_local_standard"].dt.day)["outdoor_temp_c"].mean()
    assert daily_t[1] < daily_t[3] and daily_t[2] < daily_t[4]
    assert min(daily[1], daily[2]) > 1.5 * max(daily[3], daily[4])
    assert np.corrcoef(h["outdoor_temp_c"], h["heating_kwh"])[0, 1] < -0.85
    cold = (h["time_local_standard"] < pd.Timestamp("2017-01-03")).to_numpy()
    assert (h["heating_kwh"][cold] > 0).all()
    # On the cold days the cabin is held at the setpoint; solar and passenger
    # gains may lift it above 19 degC on the mild days, never below.
    assert np.allclose(h["zone_temp_c"][cold], 19.0, atol=0.05)
    assert (h["zone_temp_c"] > 18.95).all()
    assert result.energyplus_version.startswith("25.2")
    assert result.elapsed_s > 0


@pytest.mark.energyplus
def test_short_run_hour_labels_match_weather(short_run) -> None:
    """Hour starting s averages EnergyPlus's linear interpolation over 6 timesteps
    between the observations at s and s + 1 h: T(s) + (7/12) (T(s+1h) - T(s))."""
    weather, result = short_run
    at = pd.Series(
        weather["temp_c"].to_numpy(),
        index=weather["time_utc"].dt.tz_localize(None) + pd.Timedelta(hours=UTC_OFFSET_H),
    )
    h = result.hourly.iloc[1:]  # the first hour interpolates from the EPW's last row
    start = at.reindex(h["time_local_standard"]).to_numpy()
    end = at.reindex(h["time_local_standard"] + pd.Timedelta(hours=1)).to_numpy()
    expected = start + 7 / 12 * (end - start)
    assert np.abs(h["outdoor_temp_c"].to_numpy() - expected).max() < 0.02


@pytest.mark.energyplus
def test_geometry_and_orientation_reach_energyplus(short_run) -> None:
    _, result = short_run
    spec = BusCabinSpec()
    with sqlite3.connect(result.workdir / "eplusout.sql") as con:
        volume, floor, window = con.execute(
            "SELECT Volume, FloorArea, ExtWindowArea FROM Zones"
        ).fetchone()
        azimuth = dict(con.execute("SELECT SurfaceName, Azimuth FROM Surfaces").fetchall())
    assert volume == pytest.approx(12.0 * 2.55 * 2.2)
    assert floor == pytest.approx(12.0 * 2.55)
    assert window == pytest.approx(spec.window_to_wall_ratio * 2 * 12.0 * 2.2)
    # Long axis east-west: the glazed long walls face south (180) and north (0).
    assert azimuth["WINDOW RIGHT"] == pytest.approx(180.0)
    assert azimuth["WINDOW LEFT"] == pytest.approx(0.0)
    assert azimuth["WALL FRONT"] == pytest.approx(90.0)


@pytest.mark.energyplus
def test_infiltration_increment_matches_hand_calculation(tmp_path: Path, template: Path) -> None:
    """At a fixed 19 degC cabin, extra air changes cost rho c_p V dACH dT / 3600."""
    lst = pd.date_range("2016-12-31 00:00", "2017-01-04 00:00", freq="h")
    weather = _frame(lst, -10.0, 70.0, 3.0)
    write_epw(tmp_path / "w.epw", weather, 2017, template)
    runs = {}
    for ach in (10.0, 20.0):
        spec = BusCabinSpec(infiltration_service_ach=ach)
        idf = write_bus_cabin_idf(tmp_path / f"bus{ach:g}.idf", spec, RunPeriod(1, 2, 1, 2), 2017)
        runs[ach] = run_energyplus(idf, tmp_path / "w.epw", tmp_path / f"run{ach:g}").hourly
    hours = runs[10.0]["time_local_standard"].dt.hour
    service = ((hours >= 6) & (hours < 24)).to_numpy()
    diff_kwh = (runs[20.0]["heating_kwh"] - runs[10.0]["heating_kwh"]).to_numpy()[service]
    # Jan 2: pressure marker 90000 + 24..47 Pa; humidity ratio at -10 degC, 70 % ~ 0.0013.
    pressure_pa = MARKER_BASE_PA + 36
    w = 0.0013
    rho = pressure_pa / (287.05 * (273.15 - 10.0) * (1 + 1.608 * w)) * (1 + w)
    cp = 1004.8 + 1860 * w
    expected_kwh = rho * cp * 12.0 * 2.55 * 2.2 * 10.0 / 3600 * (19.0 - -10.0) / 3.6e6 * 3600
    assert diff_kwh == pytest.approx(np.full(diff_kwh.shape, expected_kwh), rel=0.03)


@pytest.mark.energyplus
def test_energyplus_reference_annual_and_cache(tmp_path: Path, template: Path) -> None:
    lst = pd.date_range("2016-12-01 00:00", "2017-12-31 23:00", freq="h")
    doy = lst.day_of_year.to_numpy()
    temp = (
        8.0
        - 14.0 * np.cos(2 * np.pi * (doy - 20) / 365)
        + 3.0 * np.sin(2 * np.pi * (lst.hour.to_numpy() - 9) / 24)
    )
    weather = _frame(lst, np.round(temp, 1), 70.0, 4.0)
    out = tmp_path / "ref"
    result = energyplus_reference(weather, template, out)
    h = result.hourly
    assert len(h) == 8760
    assert h["time_local_standard"].iloc[0] == pd.Timestamp("2017-01-01 00:00")
    assert h["time_local_standard"].iloc[-1] == pd.Timestamp("2017-12-31 23:00")
    for name in ("bus_cabin.idf", "reference.epw", "heating_hourly.csv.gz", "energyplus_run.json"):
        assert (out / name).is_file()
    meta = json.loads((out / "energyplus_run.json").read_text())
    assert meta["year"] == 2017  # 2016 has only December
    # Only the instant 2018-01-01 00:00 (Dec 31 hour 24) is outside the record.
    assert set(meta["epw_report"]["hours_filled_from_template"].values()) == {1}
    assert meta["annual_heating_kwh"] == pytest.approx(h["heating_kwh"].sum())
    cached = load_energyplus_reference(out)
    assert list(cached.columns) == [
        "time_local_standard",
        "outdoor_temp_c",
        "heating_kwh",
        "zone_temp_c",
    ]
    pd.testing.assert_series_equal(cached["time_local_standard"], h["time_local_standard"])
    assert np.allclose(cached["heating_kwh"], h["heating_kwh"], rtol=1e-5, atol=1e-5)
    day = h["time_local_standard"].dt.day_of_year
    daily = h.groupby(day)[["heating_kwh", "outdoor_temp_c"]].mean()
    assert np.corrcoef(daily["heating_kwh"], daily["outdoor_temp_c"])[0, 1] < -0.9
    assert not list(out.glob(".*tmp*"))


def test_load_energyplus_reference_rejects_bad_cache(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="no cached EnergyPlus reference"):
        load_energyplus_reference(tmp_path)
    pd.DataFrame({"time_local_standard": ["2017-01-01 00:00"], "heating_kwh": [1.0]}).to_csv(
        tmp_path / "heating_hourly.csv.gz", index=False, compression="gzip"
    )
    with pytest.raises(InputError, match="missing column"):
        load_energyplus_reference(tmp_path)


def test_spec_rejects_window_that_does_not_fit() -> None:
    with pytest.raises(InputError, match="does not fit"):
        BusCabinSpec(window_to_wall_ratio=0.6, window_sill_height_m=1.0)
    with pytest.raises(InputError, match="service_start_hour"):
        BusCabinSpec(service_start_hour=20, service_end_hour=6)
