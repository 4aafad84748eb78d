"""wrbus energy calibrate: telemetry reader, the fit's recovery of known parameters, held-out
report, one-number mode, heater modes and --install (on tmp copies of instances/kingston)."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import shutil
from datetime import date, timedelta
from pathlib import Path

import numpy as np
import pytest
from synthetic import ToyEnsemble
from synthetic import const_weather as _weather
from synthetic import leg_tables as _tables

from wrbus_opt.energy.calibration.fit import (
    calibrate_fleet_figure,
    calibrate_telemetry,
    split_dates,
)
from wrbus_opt.energy.calibration.rows import complete_days, row_parts
from wrbus_opt.energy.calibration.run import CalibrateRequest, period_days, run_calibration
from wrbus_opt.energy.calibration.telemetry import read_telemetry
from wrbus_opt.energy.physics.affine import leg_energy_affine
from wrbus_opt.energy.physics.batch import leg_energy_batch
from wrbus_opt.energy.physics.cabin import cop_from_params
from wrbus_opt.energy.physics.legs import (
    day_weather,
    leg_energy,
    timetable_from_instance,
    timetable_from_tables,
)
from wrbus_opt.energy.physics.model import PhysicsModel
from wrbus_opt.errors import InputError
from wrbus_opt.instance import CALIBRATION_FILE, instance_hash, load_instance
from wrbus_opt.parameters import (
    HEATER_FUEL_FIRED,
    HEATER_RESISTIVE,
    make_parameters,
    replace_parameters,
)

KINGSTON = Path(__file__).resolve().parents[2] / "instances" / "kingston"
TRUTH = {"traction_scale": 1.3, "aux_power_kw": 6.5, "cabin_heat_scale": 1.6}
NOISE_CV = 0.03


@pytest.fixture(scope="module")
def kingston(tmp_path_factory):
    folder = tmp_path_factory.mktemp("calib") / "kingston"
    shutil.copytree(KINGSTON, folder)
    inst = load_instance(folder)
    _COMPLETE[folder] = complete_days(inst)
    return folder, inst, timetable_from_instance(inst)


_COMPLETE: dict = {}


def _dates(inst) -> list[date]:
    """40 winter days of 2019 (cold and mild) and 12 summer days with complete weather."""
    ok = set(complete_days(inst, date(2019, 1, 1), date(2019, 7, 31)))
    want = [date(2019, 1, 20) + timedelta(days=i) for i in range(40)]
    want += [date(2019, 6, 1) + timedelta(days=2 * i) for i in range(12)]
    return [d for d in want if d in ok]


def _block_energy(inst, tt, day, params):
    """Model kWh of every block on ``day`` with ``params`` (leg_energy, no lever)."""
    n = tt.n_blocks
    le = leg_energy(tt, day_weather(inst.model_weather, day), params, PhysicsModel(),
                    np.zeros(n, bool), np.ones(n))  # fmt: skip
    legs = np.bincount(tt.leg_block, weights=le.total_kwh, minlength=n)
    return legs + np.bincount(tt.trip_block, weights=le.lay_kwh, minlength=n)


_SYNTH: dict = {}


def _synth(inst, tt, truth, fleet_level: bool, seed: int = 3, noise_cv: float = NOISE_CV):
    """Telemetry rows made with the model itself at ``truth`` plus seeded noise (cached)."""
    key = (inst.path, tuple(sorted(truth.items())), fleet_level, seed, noise_cv)
    if key not in _SYNTH:
        _SYNTH[key] = _make_synth(inst, tt, truth, fleet_level, seed, noise_cv)
    return _SYNTH[key]


def _make_synth(inst, tt, truth, fleet_level: bool, seed: int, noise_cv: float):
    rng = np.random.default_rng(seed)
    params = replace_parameters(inst.params, **truth)
    block_km = np.bincount(tt.leg_block, weights=tt.leg_distance_km, minlength=tt.n_blocks)
    rows = []
    for day in _dates(inst):
        e = _block_energy(inst, tt, day, params)
        if fleet_level:
            for v in range(4):
                km = float(rng.uniform(120.0, 260.0))
                kwh = e.sum() / block_km.sum() * km
                rows.append((day, f"bus{v}", km, kwh * (1 + noise_cv * rng.standard_normal()), ""))
        else:
            for b in rng.choice(tt.n_blocks, 8, replace=False):
                kwh = e[b] * (1 + noise_cv * rng.standard_normal())
                rows.append((day, f"bus{b}", float(block_km[b]), kwh, str(tt.block_ids[b])))
    return rows


def _write_csv(path: Path, rows, header="date,vehicle_id,km,kwh,block_id") -> Path:
    lines = [header] + [f"{d},{v},{float(km)!r},{float(kwh)!r},{b}" for d, v, km, kwh, b in rows]
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def _parts(inst, tt, tel):
    return row_parts(inst, tt, PhysicsModel(), tel.day, tel.block_id, tel.km, tel.ambient_c)


def _read(inst, tt, path):
    days = _COMPLETE[inst.path]
    return read_telemetry(path, tt.block_ids, days, inst.params.battery_usable_kwh)


def test_block_level_telemetry_recovers_known_parameters(kingston, tmp_path):
    folder, inst, tt = kingston
    tel = _read(inst, tt, _write_csv(tmp_path / "t.csv", _synth(inst, tt, TRUTH, False)))
    assert tel.is_block_level.all()
    doc = calibrate_telemetry(_parts(inst, tt, tel), tel.kwh, tel.day, inst.params, 0.25, 7, 40)
    for name, truth in TRUTH.items():
        e = doc["parameters"][name]
        assert e["fitted"], (name, e)
        lo, hi = e["interval"]
        assert lo < e["value"] < hi and abs(e["value"] - truth) < hi - lo, (name, e)
        assert e["interval_profile"] and e["interval_bootstrap"], e
        # informative, not vacuous: auxiliary power is told from traction only by the blocks'
        # different speeds, so its interval is the widest
        assert hi - lo < (0.5 if name == "aux_power_kw" else 0.25) * truth, (name, e)
    # held-out error is reported, near the synthetic noise (3 % cv: mean |z| 0.03 = 2.4 %) and
    # far below the uncalibrated model's
    assert doc["heldout_mape_pct"] < 4.0 < doc["heldout_mape_before_pct"]
    obs, after = doc["kwh_per_km_observed"], doc["kwh_per_km_model_after"]
    assert abs(after - obs) / obs < 0.02
    assert [b["band_c"] for b in doc["bands"]] == ["< -10", "-10 .. 0", "0 .. 10", ">= 10"]
    assert sum(b["n_rows"] for b in doc["bands"]) == doc["n_rows_heldout"]


@pytest.mark.slow
def test_intervals_cover_the_known_parameters(kingston, tmp_path):
    """Over 10 noise replicates each 95 % interval holds the true value at least 8 times
    (P(< 8 | p = 0.95) = 1.2 %); noise-free telemetry is fitted exactly."""
    folder, inst, tt = kingston
    tel = _read(inst, tt, _write_csv(tmp_path / "t0.csv", _synth(inst, tt, TRUTH, False,
                                                                 noise_cv=0.0)))  # fmt: skip
    parts = _parts(inst, tt, tel)
    exact = calibrate_telemetry(parts, tel.kwh, tel.day, inst.params, 0.25, 7, 0)
    for name, truth in TRUTH.items():
        assert exact["parameters"][name]["value"] == pytest.approx(truth, rel=1e-5)
    covered = dict.fromkeys(TRUTH, 0)
    for rep in range(10):
        z = np.random.default_rng(100 + rep).standard_normal(tel.n_rows)
        doc = calibrate_telemetry(parts, tel.kwh * (1 + NOISE_CV * z), tel.day, inst.params,
                                  0.25, 7, 20)  # fmt: skip
        for name, truth in TRUTH.items():
            lo, hi = doc["parameters"][name]["interval"]
            covered[name] += lo <= truth <= hi
    assert min(covered.values()) >= 8, covered


def test_row_parts_reproduce_leg_energy(kingston):
    """E_r(theta) of the decomposition equals leg_energy at theta (no clip binds here)."""
    folder, inst, tt = kingston
    day = date(2019, 1, 30)
    params = replace_parameters(inst.params, **TRUTH)
    e = _block_energy(inst, tt, day, params)
    km = np.bincount(tt.leg_block, weights=tt.leg_distance_km, minlength=tt.n_blocks)
    parts = row_parts(inst, tt, PhysicsModel(), np.array([day] * tt.n_blocks, dtype=object),
                      tt.block_ids.astype(object), km, np.full(tt.n_blocks, np.nan))  # fmt: skip
    np.testing.assert_allclose(parts.energy_kwh(TRUTH), e, rtol=2e-5)


def test_fleet_level_telemetry_and_heldout_dates_unused(kingston, tmp_path):
    folder, inst, tt = kingston
    truth = TRUTH | {"aux_power_kw": inst.params.aux_power_kw}  # not separable at fleet level
    tel = _read(inst, tt, _write_csv(tmp_path / "f.csv", _synth(inst, tt, truth, True)))
    assert not tel.is_block_level.any()
    parts = _parts(inst, tt, tel)
    doc = calibrate_telemetry(parts, tel.kwh, tel.day, inst.params, 0.25, 11, 40)
    aux = doc["parameters"]["aux_power_kw"]
    assert not aux["fitted"] and "not separable" in aux["reason"] and aux["interval"] is None
    for name in ("traction_scale", "cabin_heat_scale"):
        lo, hi = doc["parameters"][name]["interval"]
        assert lo <= truth[name] <= hi, (name, doc["parameters"][name])
    fit, hold = set(doc["fit_dates"]), set(doc["heldout_dates"])
    assert fit and hold and not fit & hold
    assert len(hold) == round(0.25 * len(fit | hold))
    # the fit never sees held-out rows: doubling their energy changes no parameter
    y = tel.kwh.copy()
    held = np.array([d.isoformat() in hold for d in tel.day])
    y[held] *= 2.0
    doc2 = calibrate_telemetry(parts, y, tel.day, inst.params, 0.25, 11, 40)
    for name, e in doc["parameters"].items():
        assert doc2["parameters"][name]["value"] == e["value"]
        assert doc2["parameters"][name]["interval"] == e["interval"]
    assert doc2["heldout_mape_pct"] > 40.0 > doc["heldout_mape_pct"]


def test_no_cold_days_holds_the_heating_scale(kingston, tmp_path):
    folder, inst, tt = kingston
    rows = [r for r in _synth(inst, tt, TRUTH, False) if r[0].month == 6]
    tel = _read(inst, tt, _write_csv(tmp_path / "s.csv", rows))
    doc = calibrate_telemetry(_parts(inst, tt, tel), tel.kwh, tel.day, inst.params, 0.25, 1, 20)
    e = doc["parameters"]["cabin_heat_scale"]
    assert not e["fitted"] and "fit dates below 5 degC" in e["reason"]
    assert e["value"] == inst.params.cabin_heat_scale


def test_split_dates_is_seeded_and_disjoint():
    days = [date(2019, 1, 1) + timedelta(days=i) for i in range(20)]
    a = split_dates(days, 0.25, 5)
    assert a == split_dates(days, 0.25, 5) and len(a[1]) == 5 and not a[0] & a[1]
    with pytest.raises(InputError, match="holdout-share"):
        split_dates(days[:1], 0.25, 5)


@pytest.mark.parametrize(
    ("line", "match"),
    [
        ("2019-01-21,b1,abc,100,", "row 2, column 'km'.*expected a number"),
        ("2019-01-21,b1,-5,100,", "row 2, column 'km'.*> 0"),
        ("2019-01-21,b1,100,-1,", "row 2, column 'kwh'.*>= 0"),
        ("1999-01-21,b1,100,100,", "row 2, column 'date'.*outside the instance's weather"),
        ("21/01/2019,b1,100,100,", "row 2, column 'date'.*YYYY-MM-DD"),
        ("2019-01-21,b1,100,100,NOPE", "row 2, column 'block_id'.*'NOPE' is not a block"),
        ("2019-01-20,b1,100,120,", "row 2.*duplicate of row 1"),
        ("2019-01-21,b1,100,,", "row 2, column 'kwh'.*empty"),
        ("2019-01-21,,100,100,", "row 2, column 'vehicle_id'"),
        ("2019-01-21,b1,10,500,", "row 2, column 'kwh'.*kWh/km exceeds"),
    ],
)
def test_bad_rows_give_one_line_errors(tmp_path, line, match):
    path = tmp_path / "bad.csv"
    path.write_text("date,vehicle_id,km,kwh,block_id\n2019-01-20,b1,100,120,\n" + line + "\n")
    days = [date(2019, 1, 20), date(2019, 1, 21)]
    with pytest.raises(InputError, match=match) as exc:
        read_telemetry(path, ["B1"], days, 350.0)
    assert "\n" not in str(exc.value) and str(path) in str(exc.value)


def test_missing_column_and_soc_energy(tmp_path):
    days = [date(2019, 1, 20)]
    p = tmp_path / "m.csv"
    p.write_text("date,vehicle_id,km\n2019-01-20,b1,100\n")
    with pytest.raises(InputError, match="column 'kwh'"):
        read_telemetry(p, [], days, 350.0)
    p.write_text("date,vehicle_id,km,kwh,soc_start_pct,soc_end_pct,battery_kwh\n"
                 "2019-01-20,b1,100,,90,40,400\n2019-01-20,b2,100,,90,60,\n")  # fmt: skip
    tel = read_telemetry(p, [], days, 350.0)
    np.testing.assert_allclose(tel.kwh, [200.0, 105.0])
    assert list(tel.kwh_source) == ["soc", "soc"]


def test_fleet_figure_scales_level_keeps_temperature_response(kingston):
    folder, inst, tt = kingston
    with pytest.raises(InputError, match="years it covers"):
        period_days(inst, 2021)
    days = np.array(_dates(inst), dtype=object)
    n = len(days)
    parts = row_parts(inst, tt, PhysicsModel(), days, np.full(n, "", dtype=object),
                      np.ones(n), np.full(n, np.nan))  # fmt: skip
    doc = calibrate_fleet_figure(parts, inst.params, 1.62, includes_non_operating=True)
    after = doc["parameters"]
    vals = {k: e["value"] for k, e in after.items()}
    # the model's period mean at the charger (battery / eta_c) equals the figure
    eta_c = inst.params.charging_efficiency
    assert abs(parts.energy_kwh(vals).sum() / eta_c / parts.km.sum() - 1.62) < 1e-9
    assert doc["kwh_per_km_model_after"] == pytest.approx(1.62, rel=1e-9)
    k = doc["level_factor"]
    assert vals["traction_scale"] == pytest.approx(k * inst.params.traction_scale)
    assert vals["aux_power_kw"] == pytest.approx(k * inst.params.aux_power_kw)
    assert vals["cabin_heat_scale"] == inst.params.cabin_heat_scale  # heating response kept
    plain = calibrate_fleet_figure(parts, inst.params, 1.62, includes_non_operating=False)
    assert plain["level_factor"] > k  # the battery-side figure is the larger one


def test_install_changes_hash_and_without_it_nothing_changes(kingston, tmp_path):
    src = tmp_path / "inst"
    shutil.copytree(kingston[0], src)
    inst, tt = kingston[1], kingston[2]
    csv = _write_csv(tmp_path / "t.csv", [r for r in _synth(inst, tt, TRUTH, False)
                                          if r[0] <= date(2019, 2, 10)])  # fmt: skip

    def snapshot():
        return {p.relative_to(src).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
                for p in sorted(src.rglob("*")) if p.is_file()}  # fmt: skip

    before, h0 = snapshot(), instance_hash(src)
    req = CalibrateRequest(folder=src, out=tmp_path / "out", telemetry=csv, n_bootstrap=20,
                           heater_mode="resistive")  # fmt: skip
    doc = run_calibration(req)
    assert snapshot() == before and instance_hash(src) == h0
    on_disk = json.loads((tmp_path / "out" / "calibration.json").read_text())
    for key in ("parameters", "kwh_per_km_observed", "kwh_per_km_model_before",
                "kwh_per_km_model_after", "heldout_mape_pct", "n_rows", "provenance", "bands"):
        assert key in on_disk, key
    assert on_disk["provenance"]["instance_hash"] == h0
    from wrbus_opt.report.energy_figures import calibration_figure

    assert calibration_figure(doc, tmp_path / "calibration.png").stat().st_size > 1000
    assert doc["cabin_heater_mode"] == "resistive"
    doc = run_calibration(dataclasses.replace(req, install=True))
    assert instance_hash(src) != h0 and (src / CALIBRATION_FILE).is_file()
    changed = {k for k in snapshot().keys() | before.keys() if snapshot().get(k) != before.get(k)}
    assert changed == {CALIBRATION_FILE}
    loaded = load_instance(src)
    for name, e in doc["parameters"].items():
        assert getattr(loaded.params, name) == pytest.approx(e["value"], rel=1e-12)
    assert loaded.params.cabin_heater_mode == HEATER_RESISTIVE
    assert loaded.meta["calibration"]["instance_hash_before"] == h0
    assert loaded.meta["calibration"]["heldout_wape_pct"] == pytest.approx(doc["heldout_wape_pct"])
    assert loaded.meta["calibration"]["n_rows_rejected"] == 0


def test_scales_and_heater_modes_agree_on_every_energy_path():
    tt = timetable_from_tables(*_tables())
    w = _weather(-12.0 + 4.0 * np.sin(np.arange(36) / 5.0))
    base = make_parameters({"ffh_thermal_kw": 5.0})
    heater, buffer = np.array([True, False]), np.array([1.0, 1.2])
    offs, members = np.array([-2.0, 0.0, 3.0]), np.array([0, -1, 2])
    ref0 = leg_energy(tt, w, base, ToyEnsemble(), heater, buffer, 0.0, None)
    for mode in (0, HEATER_RESISTIVE, HEATER_FUEL_FIRED):
        p = replace_parameters(base, traction_scale=1.4, cabin_heat_scale=1.7,
                               cabin_heater_mode=mode)  # fmt: skip
        le = leg_energy(tt, w, p, ToyEnsemble(), heater, buffer, 0.0, None)
        np.testing.assert_allclose(le.traction_kwh, 1.4 * ref0.traction_kwh, rtol=1e-12)
        np.testing.assert_array_equal(le.regen_kwh, ref0.regen_kwh)
        if mode == HEATER_RESISTIVE:  # no heater on block B: cabin = scale * Q / 1
            hour = np.floor(tt.leg_depart_s / 3600).astype(int)
            q_cop = ref0.cabin_kwh * cop_from_params(w.temp_c[hour], base)
            b = tt.leg_block == 1
            np.testing.assert_allclose(le.cabin_kwh[b], 1.7 * q_cop[b], rtol=1e-12)
        if mode == HEATER_FUEL_FIRED:  # every block heats with fuel
            b = tt.leg_block == 1
            assert np.all(le.fuel_l[b] > 0) and ref0.fuel_l[b].sum() == 0
        be = leg_energy_batch(tt, w, p, ToyEnsemble(), heater, buffer, offs, members)
        af = leg_energy_affine(tt, w, p, ToyEnsemble(), heater, buffer, offs, members)
        for r, (o, m) in enumerate(zip(offs, members, strict=True)):
            ref = leg_energy(tt, w, p, ToyEnsemble(), heater, buffer, o, None if m < 0 else int(m))
            for f in ("traction_kwh", "cabin_kwh", "fuel_l", "total_kwh"):
                want = getattr(ref, f)
                atol = 1e-6 * max(want.max(), 1.0)
                np.testing.assert_allclose(getattr(be, f)[r], want, rtol=3e-6, atol=atol)
                np.testing.assert_allclose(af.materialize(f)[r], want, rtol=3e-6, atol=atol)
            np.testing.assert_allclose(be.lay_kwh[r], ref.lay_kwh, rtol=1e-12)



def test_cli_calibrate_prints_and_bad_input_is_one_line(kingston, tmp_path, capsys):
    from wrbus_opt.cli import main

    folder, inst, tt = kingston
    code = main(["energy", "calibrate", str(folder), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "--fleet-kwh-per-km" in err
    bad = tmp_path / "bad.csv"
    bad.write_text("date,vehicle_id,km,kwh\n2019-01-20,b1,100,120\n2019-01-21,b1,x,1\n")
    code = main(["energy", "calibrate", str(folder), "--telemetry", str(bad), "--out",
                 str(tmp_path / "o")])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "row 2, column 'km'" in err
    assert not (tmp_path / "o" / "calibration.json").exists()
    csv = _write_csv(tmp_path / "t.csv", [r for r in _synth(inst, tt, TRUTH, False)
                                          if r[0] <= date(2019, 2, 5)])  # fmt: skip
    code = main(["energy", "calibrate", str(folder), "--telemetry", str(csv), "--out",
                 str(tmp_path / "o"), "--bootstrap", "10"])  # fmt: skip
    out = capsys.readouterr().out
    assert code == 0 and "traction_scale = " in out and "held-out WAPE" in out
    assert "instance unchanged" in out and not (folder / CALIBRATION_FILE).exists()
