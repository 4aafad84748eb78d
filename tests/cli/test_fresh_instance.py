"""A fresh instance (no EPW template, no EnergyPlus reference, no Sci-ML ensemble) solves in one
command: the pvlib clear-sky EPW, the energy caches made on first use and the instance hash that
stays put while they are made (issue 12)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from wrbus_opt.cli import main
from wrbus_opt.data.weather.epw_format import (
    EPW_FIELDS,
    epw_instants_lst,
    read_epw_template,
    to_local_standard,
)
from wrbus_opt.energy.energyplus.epw import write_epw
from wrbus_opt.energy.energyplus.epw_pvlib import (
    EPW_SOURCE_PVLIB,
    instance_site,
    write_pvlib_template,
)
from wrbus_opt.energy.ensure import ensure_reference
from wrbus_opt.energy.registry import energy_dirs
from wrbus_opt.instance import instance_hash, load_instance

KINGSTON = Path(__file__).resolve().parents[2] / "instances" / "kingston"
COL = {name: i for i, name in enumerate(EPW_FIELDS)}


def fresh_copy(dst: Path) -> Path:
    """instances/kingston without its energy caches and without its EPW template line."""
    shutil.copytree(KINGSTON, dst, ignore=shutil.ignore_patterns("energyplus", "energy_model"))
    toml = dst / "instance.toml"
    lines = toml.read_text(encoding="utf-8").splitlines(keepends=True)
    toml.write_text("".join(ln for ln in lines if not ln.startswith("epw_template =")),
                    encoding="utf-8")  # fmt: skip
    return dst


def _column(rows, name: str) -> np.ndarray:
    return np.array([float(r[COL[name]]) for r in rows])


def test_pvlib_epw_solar_geometry_and_record(tmp_path):
    inst = load_instance(fresh_copy(tmp_path / "k"))
    assert "epw_template" not in inst.meta
    site = instance_site(inst)
    assert site.latitude_deg == pytest.approx(inst.terminals["lat"].mean())
    assert site.longitude_deg == pytest.approx(inst.terminals["lon"].mean())
    assert site.utc_offset_h == -5.0 and site.elevation_m == 0.0
    year = 2017
    template = write_pvlib_template(tmp_path / "t.epw", inst.weather, year, site, inst.name)
    report = write_epw(tmp_path / "ref.epw", inst.weather, year, template,
                       site.location(inst.name))  # fmt: skip
    epw = read_epw_template(report.path)
    rows = epw.rows
    assert len(rows) == 8760 and all(len(r) == 35 for r in rows)
    assert epw.location.latitude_deg == pytest.approx(site.latitude_deg, abs=1e-4)
    assert epw.location.utc_offset_h == -5.0
    ghi, dni, dhi = (_column(rows, f"{k}_radiation")
                     for k in ("global_horizontal", "direct_normal", "diffuse_horizontal"))  # fmt: skip
    etr = _column(rows, "extraterrestrial_horizontal_radiation")
    assert (ghi >= 0).all() and (dni >= 0).all() and (dhi >= 0).all() and ghi.max() > 700
    assert (ghi <= etr + 1).all()  # never above the top of the atmosphere
    assert (_column(rows, "atmospheric_station_pressure") == 101325).all()  # 0 m standard
    hour = np.array([int(r[COL["hour"]]) for r in rows])
    assert (ghi[(hour <= 4) | (hour >= 22)] == 0).all()  # night, any season at 44 N
    # peak at solar noon of the site's longitude: 12:00 LST + (15 * offset - lon) / 15 h
    # (+ the equation of time, < 17 min); the hour-ending row holding it is the daily maximum
    daily = ghi.reshape(365, 24)
    noon = 12.0 + (15.0 * site.utc_offset_h - site.longitude_deg) / 15.0  # 12.10 h
    peak_end = daily.argmax(axis=1) + 1  # hour ending
    assert (np.abs(peak_end - 0.5 - noon) <= 0.5 + 17 / 60).all()
    month = np.array([int(r[COL["month"]]) for r in rows])
    assert ghi[month == 6].sum() > 2.5 * ghi[month == 12].sum()  # summer > winter
    # dry bulb is the record's (local standard time), to the EPW's 0.1 degC
    rec = inst.weather.set_index(to_local_standard(pd.DatetimeIndex(inst.weather["time_utc"]),
                                                   -5.0))["temp_c"]  # fmt: skip
    observed = rec.reindex(epw_instants_lst(year)).to_numpy(float)
    dry = _column(rows, "dry_bulb_temperature")
    ok = np.isfinite(observed)
    assert ok.sum() > 8700
    np.testing.assert_allclose(dry[ok], np.round(observed[ok], 1), atol=0.051)
    # dew point derived below the dry bulb; RH from the record where it has it
    assert (_column(rows, "dew_point_temperature") <= dry + 0.1).all()


@pytest.mark.slow
@pytest.mark.energyplus
def test_energyplus_runs_on_the_pvlib_epw_and_cache_is_keyed(tmp_path):
    a = fresh_copy(tmp_path / "a")
    inst = load_instance(a)
    before = instance_hash(a)
    cache = tmp_path / "cache"
    lines: list[str] = []
    ref = ensure_reference(inst, cache, say=lines.append)
    assert len(lines) == 1 and "running EnergyPlus" in lines[0]
    assert ref == cache / f"kingston-{before[:16]}" / "energyplus"
    assert not (a / "energyplus").exists()  # --cache: the instance is not written
    run = json.loads((ref / "energyplus_run.json").read_text())
    assert run["epw_source"].startswith(EPW_SOURCE_PVLIB)
    hourly = pd.read_csv(ref / "heating_hourly.csv.gz")
    assert len(hourly) == 8760 and hourly["heating_kwh"].sum() > 1000
    assert (hourly["heating_kwh"] >= 0).all()
    stamp = (ref / "heating_hourly.csv.gz").stat().st_mtime_ns
    again: list[str] = []
    assert ensure_reference(inst, cache, say=again.append) == ref and again == []
    assert (ref / "heating_hourly.csv.gz").stat().st_mtime_ns == stamp  # reused, not rerun
    # another instance (other data) has another key; the same data the same key
    b = fresh_copy(tmp_path / "b")
    assert energy_dirs(load_instance(b), cache).root == energy_dirs(inst, cache).root
    toml = b / "instance.toml"
    toml.write_text(toml.read_text().replace("alpha = 0.1 ", "alpha = 0.2 "))
    assert energy_dirs(load_instance(b), cache).root != energy_dirs(inst, cache).root
    assert instance_hash(a) == before


def test_instance_hash_ignores_the_energy_caches_only(tmp_path):
    a = fresh_copy(tmp_path / "a")
    h = instance_hash(a)
    for sub in ("energyplus", "energy_model/sciml"):
        (a / sub).mkdir(parents=True)
        (a / sub / "x.json").write_text("{}")
    assert instance_hash(a) == h
    (a / "SOURCE.md").write_text("changed")
    assert instance_hash(a) != h


@pytest.mark.slow
@pytest.mark.energyplus
def test_fresh_instance_solves_in_one_command(tmp_path, capsys):
    folder = fresh_copy(tmp_path / "fresh")
    h = instance_hash(folder)
    out1, out2 = tmp_path / "o1", tmp_path / "o2"
    base = ["solve", folder, "--alpha", "0.1", "--no-winter-cv"]
    code = main([str(a) for a in [*base, "--max-epochs", "3", "--out", out1]])
    _, err = capsys.readouterr()
    assert code == 0, err
    said = [ln for ln in err.splitlines() if ln.startswith("wrbus:")]
    assert said == [f"wrbus: no Sci-ML ensemble for {folder}: running EnergyPlus and training it "
                    f"(once; cached in {folder / 'energy_model'})"], err  # fmt: skip
    assert (folder / "energyplus" / "heating_hourly.csv.gz").is_file()
    assert (folder / "energy_model" / "sciml" / "sciml.json").is_file()
    val = json.loads(
        (folder / "energy_model" / "validation" / "energy_validation.json").read_text()
    )
    assert val["epw_source"].startswith(EPW_SOURCE_PVLIB)
    assert instance_hash(folder) == h  # the cache does not change the instance's hash
    plan = json.loads((out1 / "plan.json").read_text())
    prov = plan["provenance"]
    assert prov["energy_model"] == "sciml" and prov["instance_hash"] == h
    assert prov["epw_source"].startswith(EPW_SOURCE_PVLIB) and len(prov["sciml_sha256"]) == 64

    cached = [folder / "energyplus" / "heating_hourly.csv.gz",
              folder / "energy_model" / "sciml" / "sciml.json"]  # fmt: skip
    stamps = [p.stat().st_mtime_ns for p in cached]
    code = main([str(a) for a in [*base, "--out", out2]])
    _, err = capsys.readouterr()
    assert code == 0, err
    assert not [ln for ln in err.splitlines() if ln.startswith("wrbus:")], err  # no retraining
    assert [p.stat().st_mtime_ns for p in cached] == stamps  # the caches were read, not rewritten
    again = json.loads((out2 / "plan.json").read_text())
    assert again["provenance"]["sciml_sha256"] == prov["sciml_sha256"]
    assert again["objective_usd_per_day"] == pytest.approx(plan["objective_usd_per_day"])

    code = main([str(a) for a in ["simulate", folder, "--plan", out1 / "plan.json",
                                  "--replay-oos", "--out", tmp_path / "sim"]])  # fmt: skip
    _, err = capsys.readouterr()
    assert code == 0, err
    fleet = json.loads((tmp_path / "sim" / "fleet.json").read_text())
    assert fleet["fleet"]["reproduces_plan"] is True
    assert fleet["failure_probability"] == plan["out_of_sample_failure"]

    # the frontier of the fresh instance reuses the cache and agrees with the solve at 0.1
    code = main([str(a) for a in ["frontier", folder, "--alphas", "0.1,0.3", "--no-winter-cv",
                                  "--out", tmp_path / "front"]])  # fmt: skip
    _, err = capsys.readouterr()
    assert code == 0, err
    assert not [ln for ln in err.splitlines() if ln.startswith("wrbus:")], err  # no retraining
    point = json.loads((tmp_path / "front" / "plan_alpha_0.1.json").read_text())
    assert point["provenance"]["sciml_sha256"] == prov["sciml_sha256"]
    assert point["objective_usd_per_day"] == pytest.approx(plan["objective_usd_per_day"],
                                                           rel=1e-6)  # fmt: skip
    assert (tmp_path / "front" / "baselines.csv").is_file()
