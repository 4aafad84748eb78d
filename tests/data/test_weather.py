"""Tests for wrbus_opt.data.weather: readers on real cut fixtures, merging, Parquet I/O."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from wrbus_opt.data.weather import (
    SERIES_COLUMNS,
    VARIABLES,
    WeatherRecord,
    detect_format,
    frame_to_weather,
    load_weather,
    load_weather_series,
    merge_weather,
    read_weather,
    save_weather,
)
from wrbus_opt.data.weather.records import OffHourRow
from wrbus_opt.errors import InputError

DATA = Path(__file__).resolve().parents[1] / "fixtures" / "weather"
TOL = 1e-9


def utc(s: str) -> pd.Timestamp:
    return pd.Timestamp(s, tz="UTC")


def row_at(rec: WeatherRecord, when: str) -> pd.Series:
    hit = rec.frame.loc[rec.frame["time_utc"] == utc(when)]
    assert len(hit) == 1, when
    return hit.iloc[0]


def check_frame_contract(rec: WeatherRecord) -> None:
    f = rec.frame
    assert list(f.columns) == ["time_utc", *VARIABLES]
    assert str(f["time_utc"].dtype) == "datetime64[ns, UTC]"
    assert f["time_utc"].is_monotonic_increasing and f["time_utc"].is_unique
    assert (f["time_utc"].dt.minute == 0).all()
    for v in VARIABLES:
        assert f[v].dtype == np.float64
        if v not in rec.variables_present:
            assert f[v].isna().all()


# --------------------------------------------------------------------------- detection


@pytest.mark.parametrize(
    ("name", "fmt"),
    [
        ("eccc_legacy_2017-01_cut.csv", "eccc_legacy"),
        ("eccc_current_2019-11_cut.csv", "eccc_current"),
        ("weatherstats_full_2019-11-03_cut.csv", "weatherstats"),
        ("weatherstats_temp_2018-11-04_fallback_cut.csv", "weatherstats"),
        ("epw_toronto_cwec_cut.epw", "epw"),
        ("nasa_power_hourly_utc.csv", "nasa_power_csv"),
        ("nasa_power_hourly_utc.json", "nasa_power_json"),
    ],
)
def test_detect_format(name: str, fmt: str) -> None:
    assert detect_format(DATA / name) == fmt
    rec = read_weather(DATA / name)
    assert rec.fmt == fmt
    check_frame_contract(rec)


def test_detect_format_rejects_unknown_and_daily(tmp_path: Path) -> None:
    p = tmp_path / "x.csv"
    p.write_text("a,b\n1,2\n")
    with pytest.raises(InputError, match="unknown weather format"):
        detect_format(p)
    daily = tmp_path / "daily.csv"
    daily.write_text('"Station Name","X"\n\n"Date/Time","Year","Month","Day","Max Temp (°C)"\n')
    with pytest.raises(InputError, match="daily"):
        read_weather(daily)


# --------------------------------------------------------------------------- ECCC


def test_eccc_legacy_first_row_and_lst_to_utc() -> None:
    rec = read_weather(DATA / "eccc_legacy_2017-01_cut.csv")
    # raw line 17: "2017-01-01 00:00" LST, Temp 0.5, Rel Hum 69, Wind Spd 35 km/h
    first = rec.frame.iloc[0]
    assert first["time_utc"] == utc("2017-01-01 05:00")  # LST + 5 h
    assert first["temp_c"] == pytest.approx(0.5)
    assert first["rh_pct"] == pytest.approx(69.0)
    assert first["wind_ms"] == pytest.approx(35.0 / 3.6)
    # raw line 19: "2017-01-01 02:00", Temp 0.0, Wind 32 km/h
    third = row_at(rec, "2017-01-01 07:00")
    assert third["temp_c"] == 0.0 and third["wind_ms"] == pytest.approx(32 / 3.6)
    assert len(rec.frame) == 31
    assert rec.variables_present == VARIABLES


def test_eccc_legacy_latin1_same_as_utf8(tmp_path: Path) -> None:
    text = (DATA / "eccc_legacy_2017-01_cut.csv").read_text(encoding="utf-8-sig")
    p = tmp_path / "latin1.csv"
    p.write_bytes(text.encode("latin-1"))
    a = read_weather(DATA / "eccc_legacy_2017-01_cut.csv").frame
    b = read_weather(p).frame
    pd.testing.assert_frame_equal(a, b)


def test_eccc_legacy_m_flag_is_nan() -> None:
    rec = read_weather(DATA / "eccc_legacy_2017-09_rh_missing_cut.csv")
    # 05:00..07:00 LST have blank RH with flag M -> NaN; temperature still read
    for lst_h, temp in ((5, 10.7), (6, 10.5), (7, 12.6)):
        r = row_at(rec, f"2017-09-12 {lst_h + 5:02d}:00")
        assert math.isnan(r["rh_pct"])
        assert r["temp_c"] == pytest.approx(temp)
    assert row_at(rec, "2017-09-12 13:00")["rh_pct"] == 72.0  # 08:00 LST
    assert int(rec.frame["rh_pct"].isna().sum()) == 3


def test_eccc_current_lacks_wind_and_blank_is_nan() -> None:
    rec = read_weather(DATA / "eccc_current_2019-11_cut.csv")
    assert rec.variables_present == ("temp_c", "rh_pct")  # wind column empty in source
    assert rec.frame["wind_ms"].isna().all()
    first = rec.frame.iloc[0]  # "2019-11-01 00:00" LST, 7.0 C, 78 %
    assert first["time_utc"] == utc("2019-11-01 05:00")
    assert (first["temp_c"], first["rh_pct"]) == (7.0, 78.0)
    blank = read_weather(DATA / "eccc_current_2019-12_blank_cut.csv")
    # lines 2-5 have values (20:00..23:00 LST on 12-23), lines 6-10 blank temperature
    assert blank.frame["temp_c"].notna().sum() == 4
    assert blank.frame["temp_c"].iloc[:4].tolist() == [5.3, 4.7, 4.3, 3.3]


def test_eccc_current_date_time_lst_header(tmp_path: Path) -> None:
    text = (DATA / "eccc_current_2019-11_cut.csv").read_text(encoding="utf-8-sig")
    text = text.replace('"Date/Time"', '"Date/Time (LST)"', 1).replace('"Time"', '"Time (LST)"', 1)
    p = tmp_path / "new.csv"
    p.write_text(text, encoding="utf-8")
    rec = read_weather(p)
    assert rec.fmt == "eccc_current"
    assert rec.frame["time_utc"].iloc[0] == utc("2019-11-01 05:00")


def test_eccc_special_observation_set_aside() -> None:
    # real Toronto Pearson rows 2011-04-17 14:00..04-18 02:00 LST; ECCC gives 21:05 (file
    # line 9), not 21:00: that row is set aside, listed, and its hour left missing
    rec = read_weather(DATA / "eccc_current_2011-04_offhour_cut.csv")
    check_frame_contract(rec)
    assert rec.offhour_rows == (OffHourRow(9, "2011-04-17 21:05"),)
    times = set(rec.frame["time_utc"])
    assert utc("2011-04-18 02:00") not in times  # 21:00 LST, never observed
    assert len(rec.frame) == 12  # 13 rows less the one set aside
    assert row_at(rec, "2011-04-18 01:00")["temp_c"] == 2.4  # 20:00 LST
    assert row_at(rec, "2011-04-18 03:00")["temp_c"] == 2.0  # 22:00 LST, not the 21:05 value 2.6
    assert not np.isclose(rec.frame["wind_ms"], 32 / 3.6).any()  # 21:05 wind 32 km/h, unique
    assert read_weather(DATA / "eccc_current_2019-11_cut.csv").offhour_rows == ()


def test_eccc_repeated_hour_is_error(tmp_path: Path) -> None:
    lines = (DATA / "eccc_current_2011-04_offhour_cut.csv").read_bytes().split(b"\r\n")
    p = tmp_path / "repeat.csv"
    p.write_bytes(b"\r\n".join([*lines[:4], lines[3], *lines[4:]]))  # 16:00 LST twice
    with pytest.raises(InputError) as err:
        read_weather(p)
    assert err.value.where == "row 5, column 'Date/Time'"
    assert "hour 2011-04-17 16:00 repeats row 4" in err.value.message


def test_weatherstats_off_hour_is_still_error(tmp_path: Path) -> None:
    p = tmp_path / "ws.csv"
    p.write_text("date_time_local,temperature\n1/2/2019 5:00,1.0\n1/2/2019 4:05,2.0\n")
    with pytest.raises(InputError, match="row 3, column 'date_time_local': expected a whole hour"):
        read_weather(p)


# --------------------------------------------------------------------------- weatherstats


def test_weatherstats_abbreviations_fall_back() -> None:
    rec = read_weather(DATA / "weatherstats_full_2019-11-03_cut.csv")
    f = rec.frame
    assert len(f) == 16 and rec.duplicates_dropped == 0
    # "2019-11-03 01:00:00 EDT" (unixtime 1572757200) -> 05:00 UTC, temperature 1.1
    # "2019-11-03 01:00:00 EST" (unixtime 1572760800) -> 06:00 UTC
    for stamp, unix in (("2019-11-03 05:00", 1572757200), ("2019-11-03 06:00", 1572760800)):
        assert utc(stamp).timestamp() == unix
        assert row_at(rec, stamp)["temp_c"] == pytest.approx(1.1)
    # whole record is consecutive hours: 18:00 EDT (22:00Z) .. 08:00 EST (13:00Z)
    assert f["time_utc"].iloc[0] == utc("2019-11-02 22:00")
    assert f["time_utc"].iloc[-1] == utc("2019-11-03 13:00")
    assert (f["time_utc"].diff().dropna() == pd.Timedelta(hours=1)).all()
    newest = row_at(rec, "2019-11-03 13:00")  # 08:00 EST row: wind 14 km/h, RH from raw
    assert newest["wind_ms"] == pytest.approx(14 / 3.6)


def test_weatherstats_duplicate_fall_back_resolved_by_order() -> None:
    rec = read_weather(DATA / "weatherstats_temp_2018-11-04_fallback_cut.csv")
    f = rec.frame
    assert len(f) == 16 and rec.duplicates_dropped == 0
    # newest first: first "11/4/2018 1:00" (0.9) is the later, EST hour = 06:00 UTC;
    # second (1.3) is EDT = 05:00 UTC
    assert row_at(rec, "2018-11-04 06:00")["temp_c"] == pytest.approx(0.9)
    assert row_at(rec, "2018-11-04 05:00")["temp_c"] == pytest.approx(1.3)
    # 0:00 EDT = 04:00Z (0.9), 2:00 EST = 07:00Z (0.1): no hole, no overlap
    assert row_at(rec, "2018-11-04 04:00")["temp_c"] == pytest.approx(0.9)
    assert row_at(rec, "2018-11-04 07:00")["temp_c"] == pytest.approx(0.1)
    assert (f["time_utc"].diff().dropna() == pd.Timedelta(hours=1)).all()
    assert rec.variables_present == ("temp_c",)


def test_weatherstats_oldest_first_order_flips_fold(tmp_path: Path) -> None:
    lines = (DATA / "weatherstats_temp_2018-11-04_fallback_cut.csv").read_text().splitlines()
    p = tmp_path / "oldest_first.csv"
    p.write_text("\n".join([lines[0], *reversed(lines[1:])]) + "\n")
    rec = read_weather(p)
    # oldest first: first "1:00" in the file is now 1.3 = EDT = 05:00 UTC, as before
    assert row_at(rec, "2018-11-04 05:00")["temp_c"] == pytest.approx(1.3)
    assert row_at(rec, "2018-11-04 06:00")["temp_c"] == pytest.approx(0.9)


def test_weatherstats_undecidable_duplicates_keep_first(tmp_path: Path) -> None:
    # only the two duplicates: order cannot be told, keep the first, count the other
    p = tmp_path / "dups.csv"
    p.write_text("date_time_local,temperature\n11/4/2018 1:00,0.9\n11/4/2018 1:00,1.3\n")
    rec = read_weather(p)
    assert len(rec.frame) == 1 and rec.frame["temp_c"].iloc[0] == pytest.approx(0.9)
    assert any("duplicated" in n for n in rec.notes)
    # a repeated non-ambiguous hour is a duplicate too
    q = tmp_path / "dups2.csv"
    q.write_text("date_time_local,temperature\n1/2/2019 5:00,1\n1/2/2019 5:00,2\n1/2/2019 4:00,3\n")
    rec2 = read_weather(q)
    assert rec2.frame["temp_c"].tolist() == [3.0, 1.0]


def test_weatherstats_spring_forward_gap_and_nonexistent_hour(tmp_path: Path) -> None:
    rec = read_weather(DATA / "weatherstats_temp_2018-03-11_spring_cut.csv")
    # 1:00 EST = 06:00Z, 3:00 EDT = 07:00Z: consecutive in UTC
    assert row_at(rec, "2018-03-11 06:00")["temp_c"] == pytest.approx(-3.7)
    assert row_at(rec, "2018-03-11 07:00")["temp_c"] == pytest.approx(-3.7)
    assert (rec.frame["time_utc"].diff().dropna() == pd.Timedelta(hours=1)).all()
    p = tmp_path / "bad.csv"
    p.write_text("date_time_local,temperature\n3/11/2018 3:00,1\n3/11/2018 2:00,2\n")
    with pytest.raises(InputError, match=r"row 3.*does not exist"):
        read_weather(p)


def test_weatherstats_blank_values_are_nan() -> None:
    rec = read_weather(DATA / "weatherstats_temp_2018-07-07_blank_cut.csv")
    # 7/7/2018 1:00 and 2:00 EDT (05:00Z, 06:00Z) are blank in the raw file
    assert math.isnan(row_at(rec, "2018-07-07 05:00")["temp_c"])
    assert math.isnan(row_at(rec, "2018-07-07 06:00")["temp_c"])
    assert row_at(rec, "2018-07-07 04:00")["temp_c"] == pytest.approx(17.5)
    assert len(rec.frame) == 10


# --------------------------------------------------------------------------- EPW


def test_epw_first_rows_and_offset() -> None:
    rec = read_weather(DATA / "epw_toronto_cwec_cut.epw")
    f = rec.frame
    # row 9: 1969,1,1,1 -> 01:00 LST (UTC-5) = 06:00 UTC; dry bulb -11.9, RH 65, wind 4.4
    assert f["time_utc"].iloc[0] == utc("1969-01-01 06:00")
    assert (f["temp_c"].iloc[0], f["rh_pct"].iloc[0], f["wind_ms"].iloc[0]) == (-11.9, 65, 4.4)
    # hour 24 of Jan 1 -> Jan 2 00:00 LST = 05:00 UTC: dry bulb -16.1
    assert row_at(rec, "1969-01-02 05:00")["temp_c"] == pytest.approx(-16.1)
    assert len(f) == 30


def test_epw_missing_codes_and_typical_year(tmp_path: Path) -> None:
    lines = (DATA / "epw_toronto_cwec_cut.epw").read_text().splitlines()
    fields = lines[8].split(",")
    fields[6], fields[8], fields[21] = "99.9", "999", "999"
    lines[8] = ",".join(fields)
    tail = lines[9].split(",")
    tail[0] = "1965"  # a typical-year file mixes years: must not be re-sorted
    lines[9] = ",".join(tail)
    p = tmp_path / "x.epw"
    p.write_text("\n".join(lines) + "\n")
    rec = read_weather(p)
    assert rec.frame.iloc[0][list(VARIABLES)].isna().all()
    assert rec.frame["time_utc"].iloc[0] == utc("2001-01-01 06:00")
    assert rec.frame["temp_c"].iloc[1] == pytest.approx(-14.3)  # row order kept
    assert any("typical-year" in n for n in rec.notes)


def test_epw_short_row_is_error(tmp_path: Path) -> None:
    lines = (DATA / "epw_toronto_cwec_cut.epw").read_text().splitlines()
    lines[10] = ",".join(lines[10].split(",")[:20])
    p = tmp_path / "short.epw"
    p.write_text("\n".join(lines) + "\n")
    with pytest.raises(InputError, match=r"row 11: expected 35 fields"):
        read_weather(p)


def test_epw_header_and_location_read_as_the_template_is(tmp_path: Path) -> None:
    """A weather EPW is read by the format's one reader (epw_format.parse_epw), the same checks
    as an EPW template: the 8 header keys in order and LOCATION's numbers."""
    lines = (DATA / "epw_toronto_cwec_cut.epw").read_text().splitlines()
    broken = [*lines[:2], "NOT A HEADER", *lines[3:]]
    p = tmp_path / "h.epw"
    p.write_text("\n".join(broken) + "\n")
    with pytest.raises(InputError, match=r"row 3: expected an EPW 'TYPICAL/EXTREME PERIODS,'"):
        read_weather(p, fmt="epw")
    p.write_text("\n".join([lines[0].replace("43.67", "north"), *lines[1:]]) + "\n")
    with pytest.raises(InputError, match=r"row 1, field 7: expected latitude in degrees"):
        read_weather(p)


# --------------------------------------------------------------------------- NASA POWER


def test_nasa_csv_utc_and_fill_values() -> None:
    rec = read_weather(DATA / "nasa_power_hourly_utc.csv")
    f = rec.frame
    assert f["time_utc"].iloc[0] == utc("2019-01-01 00:00")
    assert (f["temp_c"].iloc[0], f["rh_pct"].iloc[0], f["wind_ms"].iloc[0]) == (-2.35, 85.12, 3.41)
    assert math.isnan(f["temp_c"].iloc[2]) and math.isnan(f["rh_pct"].iloc[3])
    assert math.isnan(f["wind_ms"].iloc[4])
    assert int(f[list(VARIABLES)].isna().sum().sum()) == 3


def test_nasa_csv_lst_uses_longitude_swath() -> None:
    rec = read_weather(DATA / "nasa_power_hourly_lst.csv")
    # longitude -79.4163 / 15 = -5.29 -> UTC-5: LST 00:00 = 05:00 UTC
    assert rec.frame["time_utc"].iloc[0] == utc("2019-01-01 05:00")


def test_nasa_json_matches_csv() -> None:
    j = read_weather(DATA / "nasa_power_hourly_utc.json").frame
    c = read_weather(DATA / "nasa_power_hourly_utc.csv").frame.iloc[:4].reset_index(drop=True)
    pd.testing.assert_frame_equal(j, c)


def test_nasa_csv_without_time_standard_is_error(tmp_path: Path) -> None:
    p = tmp_path / "n.csv"
    p.write_text((DATA / "nasa_power_hourly_utc.csv").read_text().replace(" in UTC", ""))
    with pytest.raises(InputError, match="time standard"):
        read_weather(p)


# --------------------------------------------------------------------------- malformed


def test_empty_file(tmp_path: Path) -> None:
    p = tmp_path / "empty.csv"
    p.write_text("")
    with pytest.raises(InputError, match="empty file"):
        read_weather(p)


def test_missing_required_column(tmp_path: Path) -> None:
    p = tmp_path / "ws.csv"
    p.write_text("date_time_local,humidity\n1/2/2019 5:00,50\n")
    with pytest.raises(InputError, match="missing required column 'temperature'"):
        read_weather(p)
    q = tmp_path / "eccc.csv"
    text = (DATA / "eccc_legacy_2017-01_cut.csv").read_text(encoding="utf-8-sig")
    q.write_text(text.replace('"Temp (°C)"', '"Tmp"'), encoding="utf-8")
    with pytest.raises(InputError, match="row 16: missing required column 'Temp"):
        read_weather(q)


def test_bad_time_names_row_and_column(tmp_path: Path) -> None:
    text = (DATA / "eccc_legacy_2017-01_cut.csv").read_text(encoding="utf-8-sig")
    p = tmp_path / "badtime.csv"
    p.write_text(text.replace('"2017-01-01 03:00"', '"2017-01-01 3 o\'clock"'), encoding="utf-8")
    with pytest.raises(InputError) as err:
        read_weather(p)
    assert err.value.where == "row 20, column 'Date/Time'"
    assert err.value.source == str(p)


def test_non_numeric_value_names_row_and_column(tmp_path: Path) -> None:
    p = tmp_path / "ws.csv"
    p.write_text("date_time_local,temperature\n1/2/2019 5:00,1.0\n1/2/2019 4:00,warm\n")
    with pytest.raises(InputError) as err:
        read_weather(p)
    assert err.value.where == "row 3, column 'temperature'"
    assert "warm" in err.value.message


def test_explicit_format_and_unknown_format(tmp_path: Path) -> None:
    rec = read_weather(DATA / "nasa_power_hourly_utc.csv", fmt="nasa_power_csv")
    assert rec.fmt == "nasa_power_csv"
    with pytest.raises(InputError, match="unknown weather format"):
        read_weather(DATA / "nasa_power_hourly_utc.csv", fmt="grib")


# --------------------------------------------------------------------------- merge


def hand_record(name: str, start: str, temps: list[float], rh: list[float] | None = None):
    times = pd.date_range(start, periods=len(temps), freq="h", tz="UTC", unit="ns")
    frame = pd.DataFrame(
        {
            "time_utc": times,
            "temp_c": np.array(temps, dtype=float),
            "rh_pct": np.array(rh if rh is not None else [np.nan] * len(temps), dtype=float),
            "wind_ms": np.full(len(temps), np.nan),
        }
    )
    present = ("temp_c", "rh_pct") if rh is not None else ("temp_c",)
    return WeatherRecord(source=name, fmt="hand", frame=frame, variables_present=present)


def test_merge_priority_and_interpolation() -> None:
    nan = np.nan
    # A: 00..05 UTC with a NaN at 02; B: 01..12 UTC overlapping A, last valid at 09
    a = hand_record("A", "2020-01-01 00:00", [0, 1, nan, 3, 4, 5], rh=[50] * 6)
    b = hand_record("B", "2020-01-01 01:00", [10, 20, 30, 40, 50, 60, nan, nan, 9, nan, nan, nan])
    s = merge_weather([a, b], max_gap_h=2)
    f = s.frame
    assert list(f.columns) == list(SERIES_COLUMNS)
    assert len(f) == 10  # grid from first (00) to last (09) observation
    # overlap 01..05: A wins where valid; A's NaN at 02 is filled from B (hour 2 -> 20)
    assert f["temp_c"].iloc[:6].tolist() == [0, 1, 20, 3, 4, 5]
    assert f["source"].iloc[:6].tolist() == ["A", "A", "B", "A", "A", "A"]
    # B hour k+1 = b[k]: hour 6 -> 60, hours 7, 8 NaN (2 h <= max_gap_h), hour 9 -> 9
    assert f["temp_c"].iloc[6] == 60
    assert f["temp_c"].iloc[7] == pytest.approx(60 + (9 - 60) / 3)
    assert f["temp_c"].iloc[8] == pytest.approx(60 + 2 * (9 - 60) / 3)
    assert f["temp_c_interpolated"].tolist() == [False] * 7 + [True, True, False]
    assert pd.isna(f["source"].iloc[7]) and f["source"].iloc[9] == "B"
    assert s.interpolated_hours == {"temp_c": 2, "rh_pct": 0, "wind_ms": 0}
    # RH only from A (00..05): gap 06..09 touches the grid end -> reported, not filled
    assert [(g.variable, g.start_utc, g.hours) for g in s.long_gaps] == [
        ("rh_pct", utc("2020-01-01 06:00"), 4)
    ]
    assert f["rh_pct"].iloc[6:].isna().all()
    # wind in no record: all NaN, no gap reported, not in variables_present
    assert f["wind_ms"].isna().all() and s.variables_present == ("temp_c", "rh_pct")
    assert s.sources == ("A", "B")


def test_merge_order_reversed_changes_winner() -> None:
    a = hand_record("A", "2020-01-01 00:00", [0.0, 1.0])
    b = hand_record("B", "2020-01-01 00:00", [5.0, 6.0])
    assert merge_weather([b, a]).frame["temp_c"].tolist() == [5.0, 6.0]
    assert merge_weather([a, b]).frame["temp_c"].tolist() == [0.0, 1.0]


def test_merge_long_gap_counts() -> None:
    nan = np.nan
    rec = hand_record("A", "2020-01-01 00:00", [1, nan, nan, nan, 5, nan, nan, nan, nan, 10])
    s = merge_weather([rec], max_gap_h=3)
    assert s.interpolated_hours["temp_c"] == 3
    assert s.frame["temp_c"].iloc[1:4].tolist() == pytest.approx([2, 3, 4])
    assert [(g.start_utc, g.end_utc, g.hours) for g in s.long_gaps] == [
        (utc("2020-01-01 05:00"), utc("2020-01-01 08:00"), 4)
    ]


def test_merge_local_time_is_wall_clock() -> None:
    rec = hand_record("A", "2019-11-03 04:00", [1.0, 2.0, 3.0])
    f = merge_weather([rec], tz="America/Toronto").frame
    assert [str(t) for t in f["time_local"]] == [
        "2019-11-03 00:00:00",
        "2019-11-03 01:00:00",
        "2019-11-03 01:00:00",
    ]


def test_merge_no_records() -> None:
    with pytest.raises(InputError):
        merge_weather([])


def test_merge_real_fixtures_eccc_over_nasa() -> None:
    eccc = read_weather(DATA / "eccc_current_2019-11_cut.csv")
    nasa = read_weather(DATA / "nasa_power_hourly_utc.csv")
    s = merge_weather([eccc, nasa])
    # disjoint in time: 2019-01-01 00..05Z (NASA) then 2019-11-01 05Z.. (ECCC)
    assert s.frame["time_utc"].iloc[0] == utc("2019-01-01 00:00")
    assert s.frame["source"].iloc[0] == nasa.source
    assert s.frame.loc[s.frame["time_utc"] == utc("2019-11-01 05:00"), "temp_c"].item() == 7.0


# --------------------------------------------------------------------------- Parquet


def test_save_load_round_trip(tmp_path: Path) -> None:
    nan = np.nan
    rec = hand_record("A", "2020-01-01 00:00", [1, nan, 3, nan, nan, nan, nan, 8], rh=[50] * 8)
    s = merge_weather([rec], max_gap_h=2)
    path = save_weather(s, tmp_path / "inst" / "weather.parquet")
    frame = load_weather(path)
    assert list(frame.columns) == list(SERIES_COLUMNS)
    pd.testing.assert_series_equal(frame["temp_c"], s.frame["temp_c"])
    assert frame["time_utc"].tolist() == s.frame["time_utc"].tolist()
    assert frame["temp_c_interpolated"].dtype == bool
    back = load_weather_series(path)
    assert back.interpolated_hours == s.interpolated_hours
    assert back.long_gaps == s.long_gaps and back.sources == ("A",)
    again = frame_to_weather(frame)
    assert again.long_gaps == s.long_gaps
    assert not list(tmp_path.glob("inst/*.part"))


def test_load_weather_rejects_bad_table(tmp_path: Path) -> None:
    p = tmp_path / "w.parquet"
    pd.DataFrame({"time_utc": [1, 2]}).to_parquet(p)
    with pytest.raises(InputError, match="missing weather column"):
        load_weather(p)
