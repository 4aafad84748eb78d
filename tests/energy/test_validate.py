"""Tests of the EnergyPlus validation driver (wrbus_opt.energy.validation.validate)."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from wrbus_opt.energy.sciml.ensemble import load_sciml
from wrbus_opt.energy.sciml.net import SciMLConfig
from wrbus_opt.energy.validation import checks as validate_checks
from wrbus_opt.energy.validation import reference as validate_reference
from wrbus_opt.energy.validation import validate
from wrbus_opt.errors import InputError
from wrbus_opt.parameters import make_parameters

SETPOINT_C = 19.0


def backbone(temp_c: np.ndarray, time_local: np.ndarray) -> np.ndarray:
    return 0.3 * np.maximum(SETPOINT_C - np.asarray(temp_c, float), 0.0)


def synthetic_reference(n_days: int = 30, seed: int = 4) -> pd.DataFrame:
    """A cold month: 'EnergyPlus' = 1.2 x backbone + a daily wiggle; includes a cold tail."""
    rng = np.random.default_rng(seed)
    t = pd.date_range("2019-01-01", periods=24 * n_days, freq="h")
    hour = t.hour.to_numpy()
    temp = rng.uniform(-20.0, 12.0, t.size)
    heat = 1.2 * backbone(temp, t.to_numpy()) * (1 + 0.05 * np.cos(2 * np.pi * hour / 24))
    return pd.DataFrame(
        {"time_local_standard": t, "outdoor_temp_c": temp, "heating_kwh": heat, "zone_temp_c": 19}
    )


def test_error_metrics_by_hand():
    y = np.array([1.0, 2.0, 0.05, 4.0])
    pred = np.array([2.0, 2.0, 0.0, 2.0])
    m = validate_checks.error_metrics(pred, y, mape_floor_kwh=0.1)
    assert m["rmse_kwh"] == pytest.approx(np.sqrt((1 + 0 + 0.0025 + 4) / 4))
    assert m["mae_kwh"] == pytest.approx((1 + 0 + 0.05 + 2) / 4)
    assert m["mape_pct"] == pytest.approx(100 * (1 / 1 + 0 / 2 + 2 / 4) / 3)  # 0.05 below floor
    assert m["bias_kwh"] == pytest.approx((1 + 0 - 0.05 - 2) / 4)
    assert (m["n"], m["n_mape"]) == (4, 3)


def test_bootstrap_replicates_are_paired_and_bounded():
    rng = np.random.default_rng(0)
    sq = np.vstack([rng.uniform(0, 1, 50), np.full(50, 4.0)])
    boots = validate_checks.bootstrap_rmse(sq, rng, 200)
    assert boots.shape == (2, 200)
    np.testing.assert_allclose(boots[1], 2.0)  # constant error: every replicate = 2
    assert np.all(boots[0] <= np.sqrt(sq[0].max()) + 1e-12)
    assert np.all(boots[0] >= np.sqrt(sq[0].min()) - 1e-12)
    days = np.repeat(np.arange(10), 5)
    boots_day = validate_checks.bootstrap_rmse(sq, rng, 200, groups=days)
    np.testing.assert_allclose(boots_day[1], 2.0)
    day_rmse = np.sqrt(sq[0].reshape(10, 5).mean(axis=1))
    assert np.all(boots_day[0] <= day_rmse.max() + 1e-12)


def test_protocol_splits_keep_cold_tail_out_of_training():
    t = pd.date_range("2019-01-01", periods=240, freq="h").to_numpy()
    temp = np.linspace(-20, 10, 240)
    sp = validate_checks.protocol_splits(temp, t)
    assert not (sp.train & sp.cold).any()
    assert np.all(temp[sp.train] >= -2) and np.all(temp[sp.cold] <= -12)
    assert not (sp.fit & sp.val).any() and np.array_equal(sp.fit | sp.val, sp.train)
    val_days = np.unique(t[sp.val].astype("datetime64[D]"))
    assert np.all(val_days.astype(np.int64) % validate_checks.VAL_EVERY_NTH_DAY == 0)


def test_validate_energy_end_to_end_on_synthetic_reference(tmp_path):
    ref = synthetic_reference()
    params = make_parameters()

    def fitter(mask):
        return 1.1 * backbone(ref["outdoor_temp_c"].to_numpy(), None), {"gain": 1.1}

    cfg = SciMLConfig(max_epochs=40, patience=40, hidden=8)
    res = validate.validate_energy(
        ref, params, tmp_path, seed=11, backbone=backbone, physics_fitter=fitter,
        grid={"residual_cap": (0.1, 0.3)}, config=cfg, n_boot=100,
    )  # fmt: skip
    table = pd.read_csv(res.csv_path)
    assert list(table.columns) == list(validate.TABLE_COLUMNS)
    assert len(table) == len(validate.MODELS) * 2
    assert set(table["model"]) == set(validate.MODELS)
    temp = ref["outdoor_temp_c"].to_numpy()
    y = ref["heating_kwh"].to_numpy()
    cold = temp <= -12
    # independent recomputation of two rows
    unc = table.set_index(["model", "split"]).loc[("physics_uncalibrated", "cold_tail")]
    f = backbone(temp, None)
    assert unc["rmse_kwh"] == pytest.approx(np.sqrt(np.mean((f[cold] - y[cold]) ** 2)), rel=1e-5)
    assert unc["n"] == cold.sum()
    train = temp >= -2
    gamma = np.dot(f[train], y[train]) / np.dot(f[train], f[train])
    cal = table.set_index(["model", "split"]).loc[("physics_calibrated", "all_year")]
    assert cal["rmse_kwh"] == pytest.approx(np.sqrt(np.mean((gamma * f - y) ** 2)), rel=1e-5)
    assert (table["rmse_ci_low"] <= table["rmse_ci_high"]).all()
    sci = table[table["model"] == "sciml"]
    other = table[table["model"] != "sciml"]
    assert sci["pi90_coverage"].between(0, 1).all() and (sci["member_rmse_sd"] >= 0).all()
    assert other["pi90_coverage"].isna().all() and other["member_rmse_sd"].isna().all()
    # the bounded residual keeps Sci-ML within +-lambda of the backbone in the cold tail
    cold_csv = pd.read_csv(res.cold_csv_path)
    lam = res.summary["sciml"]["chosen"]["residual_cap"]
    fb = backbone(cold_csv["outdoor_temp_c"].to_numpy(), None)
    assert np.all(np.abs(cold_csv["sciml"] - fb) <= lam * fb * (1 + 1e-4) + 1e-5)
    summary = json.loads(res.json_path.read_text())
    assert summary["n_cold_tail"] == cold.sum() and summary["n_train"] == train.sum()
    assert len(summary["sciml"]["grid_results"]) == 2
    assert len(summary["sciml"]["stability"]["cold_tail"]["member_rmse_kwh"]) == 5
    assert summary["seed"] == 11 and "torch" in summary["versions"]
    from wrbus_opt.report.energy_figures import plot_cold_tail_validation

    figure = plot_cold_tail_validation(res.cold, res.table, tmp_path / validate.FIGURE_NAME)
    assert figure.stat().st_size > 10_000
    assert not list(tmp_path.glob(".*tmp"))  # atomic writes leave no temporaries
    # members are monotone by construction: no hour falls, 1 K colder or down to -40 degC
    for split in ("all_year", "cold_tail"):
        stab = summary["sciml"]["stability"][split]
        assert stab["mono_violation_frac_1k"] == 0.0
        assert stab["mono_violation_frac_sweep"] == 0.0
    mono = summary["sciml"]["monotonicity"]
    assert mono["worst_member_drop_kwh"] <= validate_checks.MONO_TOL_KWH
    assert mono["sweep_min_temp_c"] == validate_checks.MONO_SWEEP_MIN_TEMP_C
    # the cached ensemble reproduces the reported cold-tail predictions
    ens = load_sciml(tmp_path / "sciml_model")
    tc = cold_csv["outdoor_temp_c"].to_numpy()
    tl = pd.to_datetime(cold_csv["time_local_standard"]).to_numpy()
    again = ens.predict(ens.features(tc, None, None, tl).z, backbone(tc, None)).mean
    np.testing.assert_allclose(again, cold_csv["sciml"], rtol=1e-5, atol=1e-6)


def test_monotonicity_check_finds_a_hand_built_fall():
    # member 0: 19 - T (rises as it gets colder); member 1: the same above -30 degC and half
    # of it at or below -30 degC, i.e. it falls when a step crosses -30 degC.
    def member_mean(t: np.ndarray) -> np.ndarray:
        d = 19.0 - t
        return np.vstack([d, np.where(t > -30.0, d, 0.5 * d)])

    temp = np.array([10.0, -29.5, -35.0, 25.0, -45.0])
    chk = validate_checks.monotonicity_check(member_mean, temp, min_temp_c=-40.0, step_k=1.0)
    # 1 K colder crosses -30 only from (-30, -29]
    assert chk.falls_1k.tolist() == [False, True, False, False, False]
    # the sweep to -40 crosses -30 from every hour warmer than -30
    assert chk.falls_sweep.tolist() == [True, True, False, True, False]
    # drop over the crossing step from t_a in (-30, -29]: (19 - t_a) - 0.5 (20 - t_a)
    # = 9 - 0.5 t_a; largest at t_a = -29.5 (hour -29.5): 23.75
    assert chk.worst_drop_kwh == pytest.approx(23.75)
    monotone = validate_checks.monotonicity_check(lambda t: (19.0 - t)[None, :], temp)
    assert not monotone.falls_sweep.any() and monotone.worst_drop_kwh == 0.0


def test_reference_backbone_and_casadi_fit_integrate(tmp_path):
    ref = synthetic_reference(n_days=20)
    params = make_parameters()
    bb = validate_reference.ReferenceBackbone(params, service_hours=(5, 24))
    stops, occ = bb.schedule(ref["time_local_standard"].to_numpy())
    hour = ref["time_local_standard"].dt.hour.to_numpy()
    assert np.array_equal(occ > 0, hour >= 5) and np.array_equal(stops > 0, hour >= 5)
    # fitting the backbone's own output returns its own parameters' predictions
    temp = ref["outdoor_temp_c"].to_numpy()
    t = ref["time_local_standard"].to_numpy()
    y = bb(temp, t)
    fitter = validate_reference.casadi_fitter(bb, temp, t, y)
    pred, info = fitter(temp >= -2)
    np.testing.assert_allclose(pred, y, atol=1e-3)
    assert info["status"] == "Solve_Succeeded"


def test_bad_reference_is_an_input_error(tmp_path):
    ref = synthetic_reference(n_days=10)
    with pytest.raises(InputError, match="heating_kwh"):
        validate.validate_energy(ref.drop(columns="heating_kwh"), make_parameters(), tmp_path)
    bad = ref.copy()
    bad.loc[3, "outdoor_temp_c"] = np.nan
    with pytest.raises(InputError, match="row 3"):
        validate.validate_energy(bad, make_parameters(), tmp_path)


def test_weather_for_reference_averages_hour_ends():
    utc = pd.date_range("2019-01-01 05:00", periods=4, freq="h", tz="UTC")
    weather = pd.DataFrame({"time_utc": utc, "rh_pct": [50.0, 60.0, 70.0, 80.0],
                            "wind_ms": [1.0, 3.0, 5.0, 7.0]})  # fmt: skip
    starts = pd.date_range("2019-01-01 00:00", periods=3, freq="h")  # LST = UTC - 5 h
    out = validate_reference.weather_for_reference(weather, starts, -5.0)
    np.testing.assert_allclose(out["rh_pct"], [55.0, 65.0, 75.0])
    np.testing.assert_allclose(out["wind_ms"], [2.0, 4.0, 6.0])
    with pytest.raises(InputError, match="no RH/wind"):
        validate_reference.weather_for_reference(weather, starts + pd.Timedelta(hours=10), -5.0)
