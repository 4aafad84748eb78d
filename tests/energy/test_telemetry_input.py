"""Telemetry as it comes (issue 22): malformed files are one-line errors through the CLI,
``--drop-invalid`` sets bad rows aside, and the held-out error is km-weighted (WAPE) so that a
row of a few km cannot dominate it; malformed ``calibration.toml`` is one line too.

Every instance used here is a tmp copy of ``instances/kingston``.
"""

from __future__ import annotations

import csv
import json
import shutil
from datetime import date

import numpy as np
import pytest
from cli_errors import assert_one_line_error
from test_calibrate import KINGSTON, TRUTH, _block_energy, _dates, _synth, _write_csv

from wrbus_opt import cli
from wrbus_opt.energy.calibration.fit import (
    bands_table,
    calibrate_fleet_figure,
    calibrate_telemetry,
    mape_pct,
    wape_pct,
)
from wrbus_opt.energy.calibration.rows import complete_days, row_parts
from wrbus_opt.energy.calibration.telemetry import read_telemetry
from wrbus_opt.energy.physics.legs import timetable_from_instance
from wrbus_opt.energy.physics.model import PhysicsModel
from wrbus_opt.instance import CALIBRATION_FILE, load_instance
from wrbus_opt.parameters import replace_parameters

#: Float tolerance where the result is exact up to summation order.
REL = 1e-12
HEADER = "date,vehicle_id,km,kwh,block_id"


@pytest.fixture(scope="module")
def kingston(tmp_path_factory):
    folder = tmp_path_factory.mktemp("telemetry") / "kingston"
    shutil.copytree(KINGSTON, folder)
    inst = load_instance(folder)
    return folder, inst, timetable_from_instance(inst)


# -- WAPE --------------------------------------------------------------------------------------


def test_wape_equals_hand_computation_and_km_weighted_kwh_per_km_error():
    """Three rows: observed 10, 20, 2 kWh over 5, 10, 1 km; model 12, 18, 4 kWh.

    |error| = 2, 2, 2 kWh, so WAPE = 100 * 6 / 32 = 18.75 %; MAPE = 100 * (2/10 + 2/20 + 2/2) / 3
    = 43.33 %. The same WAPE from kWh/km: the rows' |kWh/km error| 0.4, 0.2, 2.0, km-weighted
    (5 * 0.4 + 10 * 0.2 + 1 * 2.0) / 16 = 0.375, over the observed 32 / 16 = 2.0 kWh/km = 18.75 %.
    """
    obs, model, km = np.array([10.0, 20.0, 2.0]), np.array([12.0, 18.0, 4.0]), np.array([5.0, 10.0, 1.0])
    assert wape_pct(model, obs) == pytest.approx(18.75, rel=REL)
    assert mape_pct(model, obs) == pytest.approx(130.0 / 3.0, rel=REL)
    per_km = np.abs(model / km - obs / km)
    assert wape_pct(model, obs) == pytest.approx(
        100.0 * np.average(per_km, weights=km) / (obs.sum() / km.sum()), rel=REL
    )
    assert wape_pct(model[:0], obs[:0]) is None  # no rows: no error, not 0 or NaN
    # per band: rows at -15 and -12 degC (first two) and 3 degC (last) -> two bands
    bands = bands_table(np.array([-15.0, -12.0, 3.0]), km, obs, obs * 0.5, model, heldout=True)
    by = {b["band_c"]: b for b in bands}
    assert by["< -10"]["heldout_wape_pct"] == pytest.approx(100.0 * 4.0 / 30.0, rel=REL)
    assert by["0 .. 10"]["heldout_wape_pct"] == pytest.approx(100.0, rel=REL)
    assert by["< -10"]["heldout_wape_before_pct"] == pytest.approx(50.0, rel=REL)
    unheld = bands_table(np.array([-15.0, -12.0, 3.0]), km, obs, obs, model, heldout=False)
    assert all(b["heldout_wape_pct"] is None for b in unheld)
    assert by["< -10"]["wape_after_pct"] == unheld[0]["wape_after_pct"]


def _few_km_rows(inst, tt, days, per_day: int, km: float, factor: float):
    """Block rows of ``km`` km on ``days`` whose observed kWh is ``factor`` times the model at
    TRUTH (a partial day whose meter read short): each has |E - y| / y = 1 / factor - 1."""
    params = replace_parameters(inst.params, **TRUTH)
    block_km = np.bincount(tt.leg_block, weights=tt.leg_distance_km, minlength=tt.n_blocks)
    rows = []
    for day in days:
        e = _block_energy(inst, tt, day, params)
        for b in range(per_day):
            rows.append((day, f"partial{b}", km, factor * e[b] * km / block_km[b],
                         str(tt.block_ids[b])))  # fmt: skip
    return rows


def test_a_few_km_row_dominates_mape_not_wape(kingston, tmp_path):
    """Rows of 2 km whose kWh read at 20 % of the model (|E - y| / y = 400 %) are added on the
    held-out dates: the fit does not change, MAPE blows up, WAPE moves by their kWh share."""
    folder, inst, tt = kingston
    good = _synth(inst, tt, TRUTH, False)
    days = complete_days(inst)

    def run(rows, name):
        tel = read_telemetry(_write_csv(tmp_path / name, rows), tt.block_ids, days,
                             inst.params.battery_usable_kwh)  # fmt: skip
        parts = row_parts(inst, tt, PhysicsModel(), tel.day, tel.block_id, tel.km, tel.ambient_c)
        return calibrate_telemetry(parts, tel.kwh, tel.day, inst.params, 0.25, 7, 0), tel

    base, tel0 = run(good, "good.csv")
    held = [date.fromisoformat(d) for d in base["heldout_dates"]]
    extra = _few_km_rows(inst, tt, held, 2, 2.0, 0.2)
    doc, tel = run(good + extra, "partial.csv")
    assert doc["heldout_dates"] == base["heldout_dates"]
    for name, e in base["parameters"].items():  # held-out rows never enter the fit
        assert doc["parameters"][name]["value"] == e["value"]
    n0, n1, k = base["n_rows_heldout"], doc["n_rows_heldout"], len(extra)
    assert n1 == n0 + k
    # MAPE: each added row's |E - y| / y = 400 % (times the fitted level / the true one: within
    # 5 %) enters the row mean with weight 1 / n1, like a row of 200 km
    assert doc["heldout_mape_pct"] == pytest.approx((n0 * base["heldout_mape_pct"] + 400.0 * k)
                                                    / n1, rel=0.05)  # fmt: skip
    assert doc["heldout_mape_pct"] > 5.0 * base["heldout_mape_pct"]
    # WAPE: their |E - y| <= 4.5 y over the held-out kWh: a rise of a fraction of a per cent
    held0 = np.isin(tel0.day, held)
    y_extra = np.array([r[3] for r in extra])
    bound = 100.0 * 4.5 * y_extra.sum() / (tel0.kwh[held0].sum() + y_extra.sum())
    assert bound < 0.5
    assert base["heldout_wape_pct"] < doc["heldout_wape_pct"] <= base["heldout_wape_pct"] + bound
    # and the level the user compares with is within 2 %, as WAPE says and MAPE does not
    obs, after = doc["kwh_per_km_observed"], doc["kwh_per_km_model_after"]
    assert abs(after - obs) / obs < 0.02 and doc["heldout_wape_pct"] < 5.0
    # the same per band: where the short rows fall MAPE rises by tens of points, WAPE by < 1
    old = {b["band_c"]: b for b in base["bands"]}
    grew = 0
    for b in doc["bands"]:
        was = old[b["band_c"]]
        assert abs(b["heldout_wape_pct"] - was["heldout_wape_pct"]) < 1.0, (b, was)
        if b["n_rows"] > was["n_rows"]:
            grew += 1
            assert b["mape_after_pct"] > was["mape_after_pct"] + 10.0, (b, was)
    assert grew >= 1


# -- malformed telemetry through the CLI -------------------------------------------------------


def _calibrate(folder, csv_path, out, *extra):
    argv = ["energy", "calibrate", folder, "--telemetry", csv_path, "--out", out,
            "--bootstrap", "5", *extra]  # fmt: skip
    return [str(a) for a in argv]


GOOD = "2019-01-20,b1,100,120,"


@pytest.mark.parametrize(
    ("text", "names"),
    [
        ("date,vehicle_id,km\n2019-01-20,b1,100\n", ["column 'kwh'", "missing"]),
        ("", ["empty file"]),
        ("\n\n", ["empty file"]),
        (HEADER + "\n", ["no telemetry rows"]),
        (f"{HEADER}\n{GOOD}\n2019-01-20,b2,lots,120,\n", ["row 2", "column 'km'", "'lots'"]),
        (f"{HEADER}\n{GOOD}\n2019-01-20,b2,100,many,\n", ["row 2", "column 'kwh'", "'many'"]),
        (f"{HEADER}\n2019-01-20,b2,-3,120,\n", ["row 1", "column 'km'", "> 0"]),
        (f"{HEADER}\n{GOOD}\n{GOOD}\n2019-01-20,b2,0,0,\n", ["row 2", "duplicate of row 1"]),
        (f"{HEADER}\n{GOOD}\n2019-01-20,b2,0,0,\n", ["row 2", "column 'km'", "got 0"]),
        (f"{HEADER}\n{GOOD}\n20.1.2019,b2,100,120,\n", ["row 2", "column 'date'", "YYYY-MM-DD"]),
        (f"{HEADER}\n{GOOD}\n2019-01-20,b2,100,120,,7\n", ["row 2", "6 fields, more than the header's 5"]),
        (f"{HEADER},km\n{GOOD},100\n", ["column 'km'", "twice"]),
        (f"{HEADER},odometer\n{GOOD},1\n", ["column 'odometer'", "unknown"]),
        (f"{HEADER}\n{GOOD}\n2019-01-20,b2,nan,120,\n", ["row 2", "column 'km'", "finite"]),
    ],
    ids=["missing-column", "empty", "blank-lines", "header-only", "non-numeric-km",
         "non-numeric-kwh", "negative-km", "duplicate", "zero-km", "non-date", "extra-field",
         "repeated-column", "unknown-column", "nan-km"],  # fmt: skip
)
def test_malformed_telemetry_is_one_line_naming_file_row_column(kingston, tmp_path, capsys,
                                                                text, names):  # fmt: skip
    path = tmp_path / "telemetry.csv"
    path.write_text(text, encoding="utf-8")
    assert_one_line_error(_calibrate(kingston[0], path, tmp_path / "o"), capsys, str(path), *names)
    assert not (tmp_path / "o" / "calibration.json").exists()


@pytest.mark.parametrize("bom", [False, True], ids=["plain", "with-bom"])
def test_non_utf8_telemetry_is_one_line_with_line_and_byte(kingston, tmp_path, capsys, bom):
    """A Windows-1252 'é' in row 2's vehicle_id: the line (header = line 1) and the byte offset
    from the start of the file, BOM included, are named, and re-saving as UTF-8 is suggested."""
    head = b"\xef\xbb\xbf" if bom else b""
    data = head + f"{HEADER}\n{GOOD}\n".encode() + "2019-01-20,bus-é,100,120,\n".encode("cp1252")
    offset = data.index(b"\xe9")
    path = tmp_path / "latin1.csv"
    path.write_bytes(data)
    line = assert_one_line_error(_calibrate(kingston[0], path, tmp_path / "o"), capsys,
                                 str(path), "line 3", f"byte offset {offset}", "UTF-8")  # fmt: skip
    assert "re-save" in line
    # the same file re-saved as UTF-8 reads
    path.write_bytes(head + data.removeprefix(head).decode("cp1252").encode("utf-8"))
    days = [date(2019, 1, 20)]
    assert list(read_telemetry(path, [], days, 350.0).vehicle_id) == ["b1", "bus-é"]


# -- --drop-invalid ----------------------------------------------------------------------------


def _dirty(inst, tt, tmp_path):
    """The synthetic rows of a few winter weeks with bad rows put between them; returns the
    dirty file, the same file without the bad rows, and the bad rows' (row, text, reason)."""
    good = [r for r in _synth(inst, tt, TRUTH, False) if r[0] <= date(2019, 2, 15)]
    lines = [f"{d},{v},{float(km)!r},{float(kwh)!r},{b}" for d, v, km, kwh, b in good]
    blk = str(tt.block_ids[0])
    outside = date(1990, 1, 2)
    assert outside not in set(complete_days(inst))
    bad_text = {
        3: ("2019-01-21,bus-x,0,0," + blk, "zero km"),
        8: ("2019-01-22,bus-y,0.0,3.5,", "zero km"),
        11: (lines[0], "duplicate"),  # data row 1 again
        15: ("2019-01-23,bus-z,n/a,40,", "non-numeric km"),
        20: (f"{outside},bus-w,100,150,", "date outside the weather record"),
        24: ("2019-01-24,bus-v,100,150,NOT-A-BLOCK", "unknown block"),
        30: ("2019-01-25,bus-u,-12,150,", "negative km"),
    }
    dirty = []
    for row in range(1, len(lines) + len(bad_text) + 1):
        dirty.append(bad_text[row][0] if row in bad_text else lines.pop(0))
    assert not lines
    clean = [line for i, line in enumerate(dirty, start=1) if i not in bad_text]
    dirty_path, clean_path = tmp_path / "dirty.csv", tmp_path / "clean.csv"
    dirty_path.write_text("\n".join([HEADER, *dirty]) + "\n", encoding="utf-8")
    clean_path.write_text("\n".join([HEADER, *clean]) + "\n", encoding="utf-8")
    return dirty_path, clean_path, bad_text, len(dirty)


def test_drop_invalid_sets_rows_aside_and_fits_the_rest(kingston, tmp_path, capsys):
    folder, inst, tt = kingston
    dirty, clean, bad, n_rows = _dirty(inst, tt, tmp_path)
    # without the flag the first bad row is the one-line error
    assert_one_line_error(_calibrate(folder, dirty, tmp_path / "o"), capsys, str(dirty),
                          "row 3", "column 'km'", "got 0")  # fmt: skip
    capsys.readouterr()
    assert cli.main(_calibrate(folder, dirty, tmp_path / "d", "--drop-invalid")) == 0
    out = capsys.readouterr().out
    assert (f"set aside {len(bad)} of {n_rows} rows (zero km: 2, duplicate: 1, non-numeric km: 1,"
            " date outside the weather record: 1, unknown block: 1, negative km: 1); see "
            f"{tmp_path / 'd' / 'rejected_rows.csv'}") in out
    with (tmp_path / "d" / "rejected_rows.csv").open(newline="", encoding="utf-8") as fh:
        rejected = list(csv.reader(fh))
    assert rejected[0] == ["row", *HEADER.split(","), "reason", "detail"]
    assert [int(r[0]) for r in rejected[1:]] == sorted(bad)
    for r in rejected[1:]:
        text, reason = bad[int(r[0])]
        assert r[1:6] == text.split(",") and r[6] == reason, r
        assert r[7].startswith(f"row {r[0]}"), r
    assert "duplicate of row 1" in rejected[3][7]
    dropped = json.loads((tmp_path / "d" / "calibration.json").read_text())
    assert dropped["n_rows_rejected"] == len(bad) and dropped["n_rows_read"] == n_rows
    assert dropped["n_rows"] == n_rows - len(bad)
    assert dropped["rows_rejected_by_reason"]["zero km"] == 2
    assert dropped["provenance"]["drop_invalid"] is True
    # the fit equals the fit on the file cleaned beforehand
    assert cli.main(_calibrate(folder, clean, tmp_path / "c")) == 0
    cleaned = json.loads((tmp_path / "c" / "calibration.json").read_text())
    assert cleaned["n_rows_rejected"] == 0 and cleaned["rejected_rows"] is None
    assert not (tmp_path / "c" / "rejected_rows.csv").exists()
    for name, e in cleaned["parameters"].items():
        assert dropped["parameters"][name]["value"] == pytest.approx(e["value"], rel=REL)
        assert dropped["parameters"][name]["interval"] == pytest.approx(e["interval"], rel=REL)
    assert dropped["heldout_dates"] == cleaned["heldout_dates"]
    assert dropped["n_rows_heldout"] == cleaned["n_rows_heldout"]
    for key in ("heldout_wape_pct", "heldout_mape_pct", "kwh_per_km_model_after"):
        assert dropped[key] == pytest.approx(cleaned[key], rel=REL), key
    # a later run without the flag into the same OUT removes the stale list
    assert cli.main(_calibrate(folder, clean, tmp_path / "d")) == 0
    assert not (tmp_path / "d" / "rejected_rows.csv").exists()


def test_drop_invalid_with_every_row_bad_is_one_line(kingston, tmp_path, capsys):
    path = tmp_path / "allbad.csv"
    path.write_text(f"{HEADER}\n2019-01-21,a,0,0,\n2019-01-21,b,x,1,\n1990-01-02,c,9,9,\n")
    argv = _calibrate(kingston[0], path, tmp_path / "o", "--drop-invalid")
    assert_one_line_error(argv, capsys, str(path), "every one of the 3 rows",
                          "zero km: 1", "rejected_rows.csv")  # fmt: skip
    with (tmp_path / "o" / "rejected_rows.csv").open(newline="") as fh:
        assert [r["row"] for r in csv.DictReader(fh)] == ["1", "2", "3"]
    assert not (tmp_path / "o" / "calibration.json").exists()
    # what is wrong with the file itself is still an error with the flag
    path.write_text("date,vehicle_id,km\n2019-01-21,a,10\n")
    assert_one_line_error(argv, capsys, str(path), "column 'kwh'", "missing")


def test_drop_invalid_needs_telemetry(kingston, tmp_path, capsys):
    argv = ["energy", "calibrate", kingston[0], "--fleet-kwh-per-km", "1.6", "--period", "2019",
            "--out", tmp_path / "o", "--drop-invalid"]  # fmt: skip
    assert_one_line_error(argv, capsys, "--drop-invalid", "--telemetry")


# -- no held-out rows: the key is null and the terminal says why --------------------------------


@pytest.mark.slow  # a weather year of days: 3 to 8 s on the 2 shared cores
def test_fleet_figure_has_no_heldout_wape(kingston, tmp_path, capsys):
    capsys.readouterr()
    argv = ["energy", "calibrate", kingston[0], "--fleet-kwh-per-km", "1.6", "--period", "2019",
            "--out", tmp_path / "f"]  # fmt: skip
    assert cli.main([str(a) for a in argv]) == 0
    out = capsys.readouterr().out
    doc = json.loads((tmp_path / "f" / "calibration.json").read_text())
    assert doc["heldout_wape_pct"] is None and doc["heldout_mape_pct"] is None
    assert doc["heldout_none_reason"] == "one number: nothing to hold out"
    assert doc["bands"] and all(b["heldout_wape_pct"] is None for b in doc["bands"])
    assert "held-out WAPE: none (one number: nothing to hold out)" in out


def test_holdout_zero_has_no_heldout_wape(kingston, tmp_path, capsys):
    folder, inst, tt = kingston
    # the one-number fit of a few days (the library; the CLI over a year is the slow test)
    days = np.array(_dates(inst)[:10], dtype=object)
    n = len(days)
    parts = row_parts(inst, tt, PhysicsModel(), days, np.full(n, "", dtype=object), np.ones(n),
                      np.full(n, np.nan))  # fmt: skip
    fleet = calibrate_fleet_figure(parts, inst.params, 1.6, includes_non_operating=False)
    assert fleet["heldout_wape_pct"] is None and fleet["heldout_none_reason"]
    assert all(b["heldout_wape_pct"] is None for b in fleet["bands"])
    capsys.readouterr()
    rows = [r for r in _synth(inst, tt, TRUTH, False) if r[0] in set(_dates(inst)[:20])]
    path = _write_csv(tmp_path / "t.csv", rows)
    assert cli.main(_calibrate(folder, path, tmp_path / "h", "--holdout-share", "0")) == 0
    out = capsys.readouterr().out
    doc = json.loads((tmp_path / "h" / "calibration.json").read_text())
    assert doc["heldout_wape_pct"] is None and doc["n_rows_heldout"] == 0
    assert all(b["heldout_wape_pct"] is None for b in doc["bands"])
    assert doc["fit"]["wape_after_pct"] < 5.0  # 3 % noise, fitted on these rows
    assert "held-out WAPE: none (--holdout-share 0" in out and "on the fit dates" in out


# -- calibration.toml --------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("text", "names"),
    [
        ("[calibration\nmode = 'telemetry'\n", ["invalid TOML", "line 1"]),
        ("[calibration]\nmode = \n", ["invalid TOML"]),
        ("[paramters.vehicle]\ntraction_scale = 1.2\n", ["paramters", "unknown key"]),
        ("seed = 3\n", ["seed", "unknown key"]),
        ("parameters = 3\n", ["parameters", "expected a table"]),
        ("calibration = 'x'\n", ["calibration", "expected a table"]),
        ("[parameters.vehicle]\ntracton_scale = 1.2\n", ["tracton_scale", "unknown parameter"]),
        ("[parameters.engine]\ntraction_scale = 1.2\n", ["parameters.engine", "unknown group"]),
        ("[parameters.cabin]\ntraction_scale = 1.2\n", ["traction_scale", "[parameters.vehicle]"]),
        ("[parameters.vehicle]\ntraction_scale = 50.0\n", ["traction_scale", "outside the valid"]),
        ("[parameters.vehicle]\naux_power_kw = -1.0\n", ["aux_power_kw", "outside the valid"]),
        ("[parameters.heater]\ncabin_heater_mode = 3\n", ["cabin_heater_mode", "outside"]),
        ("[parameters.heater]\ncabin_heater_mode = 1.5\n", ["cabin_heater_mode", "integer"]),
        ("[parameters.vehicle]\ntraction_scale = 'high'\n", ["traction_scale", "a number"]),
        # each in range, together not (soc_min must be below soc_max)
        ("[parameters.vehicle]\nsoc_min = 0.5\nsoc_max = 0.4\n", ["soc_min", "soc_max"]),
    ],
    ids=["unparseable", "no-value", "misspelt-table", "top-level-key", "parameters-not-table",
         "calibration-not-table", "unknown-parameter", "unknown-group", "wrong-group",
         "out-of-range", "negative", "int-out-of-range", "not-integer", "string",
         "inconsistent"],  # fmt: skip
)
def test_malformed_calibration_toml_is_one_line(tmp_path, capsys, text, names):
    folder = tmp_path / "kingston"
    shutil.copytree(KINGSTON, folder)
    (folder / CALIBRATION_FILE).write_text(text, encoding="utf-8")
    assert_one_line_error(["instance", "check", folder], capsys, CALIBRATION_FILE, *names)


def test_calibration_toml_not_utf8_and_valid_one_applies(tmp_path, capsys):
    folder = tmp_path / "kingston"
    shutil.copytree(KINGSTON, folder)
    path = folder / CALIBRATION_FILE
    path.write_bytes("[calibration]\nnote = 'Montréal'\n".encode("cp1252"))
    assert_one_line_error(["instance", "check", folder], capsys, CALIBRATION_FILE, "UTF-8")
    path.write_text("[calibration]\nmode = 'fleet_figure'\n\n[parameters.vehicle]\n"
                    "traction_scale = 1.25\n", encoding="utf-8")  # fmt: skip
    assert cli.main(["instance", "check", str(folder)]) == 0
    loaded = load_instance(folder)
    assert loaded.params.traction_scale == 1.25
    assert loaded.params.aux_power_kw == load_instance(KINGSTON).params.aux_power_kw
    assert loaded.meta["calibration"] == {"mode": "fleet_figure"}
