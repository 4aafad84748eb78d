"""Tests of the Sci-ML residual ensemble (wrbus_opt.energy.sciml) and its features."""

from __future__ import annotations

import dataclasses

import numpy as np
import pandas as pd
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from wrbus_opt.energy import sciml
from wrbus_opt.energy.features import DELTA, hourly_features
from wrbus_opt.errors import InputError

SETPOINT_C = 19.0
SLOPE_KWH_PER_K = 0.4


def backbone_kwh(temp_c: np.ndarray) -> np.ndarray:
    """A monotone lumped stand-in: 0.4 kWh per kelvin of heating degree."""
    return SLOPE_KWH_PER_K * np.maximum(SETPOINT_C - np.asarray(temp_c, float), 0.0)


def synthetic_year(n_days: int = 40, seed: int = 3) -> tuple[np.ndarray, ...]:
    rng = np.random.default_rng(seed)
    time_local = pd.date_range("2021-01-01", periods=24 * n_days, freq="h").to_numpy()
    temp = rng.uniform(-2.0, 17.0, time_local.size)
    return time_local, temp


def monotone_ensemble(max_epochs: int = 150, seed: int = 0) -> sciml.SciMLEnsemble:
    """Trained on a monotone target y = 1.15 f (plus a small hour-of-day wiggle)."""
    time_local, temp = synthetic_year()
    hour = pd.DatetimeIndex(time_local).hour.to_numpy()
    f = backbone_kwh(temp)
    y = f * (1.15 + 0.03 * np.sin(2 * np.pi * hour / 24))
    cfg = sciml.SciMLConfig(
        hidden=8, lambda_mono=100.0, max_epochs=max_epochs, patience=max_epochs, n_members=2,
        seed=seed, lr=2e-2,
    )  # fmt: skip
    fs = hourly_features(temp, None, None, time_local, setpoint_c=SETPOINT_C)
    val = np.arange(temp.size) % 5 == 0
    f_pert = backbone_kwh(np.minimum(temp, SETPOINT_C) - cfg.mono_eps_k)
    return sciml.fit_sciml(fs, f, f_pert, y, ~val, val, cfg)


@pytest.fixture(scope="module")
def trained() -> sciml.SciMLEnsemble:
    return monotone_ensemble()


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    cap=st.floats(0.0, 1.0),
    weight_scale=st.floats(0.1, 50.0),
    n=st.integers(1, 40),
)
def test_residual_bound_holds_for_arbitrary_weights(seed, cap, weight_scale, n):
    cfg = sciml.SciMLConfig(residual_cap=cap, hidden=6)
    net = sciml.new_member(5, cfg, seed)
    with torch.no_grad():
        for p in net.parameters():
            p.mul_(weight_scale)
    rng = np.random.default_rng(seed)
    z = torch.as_tensor(rng.normal(0, 10, (n, 5)), dtype=torch.float32)
    f = torch.as_tensor(rng.uniform(0, 20, n), dtype=torch.float32)
    mu, s2, rel = sciml.member_outputs(net, z, f, cfg)
    tol = 1e-5 * (1.0 + f)
    assert torch.all(torch.abs(mu - f) <= cap * f + tol)
    assert torch.all(mu >= -tol)
    assert torch.all(s2 >= cfg.var_floor_kwh2) and torch.all(rel >= cfg.var_floor_rel)


def test_ensemble_variance_matches_hand_computation():
    mu = np.array([[1.0, 2.0], [3.0, 2.0], [2.0, 5.0]])
    s2 = np.array([[0.1, 0.2], [0.3, 0.2], [0.5, 0.2]])
    mean, var = sciml.combine_members(mu, s2)
    # hour 0: mean 2; var = ((0.1+1) + (0.3+1) + (0.5+0)) / 3 = 2.9/3
    # hour 1: mean 3; var = ((0.2+1) + (0.2+1) + (0.2+4)) / 3 = 6.6/3
    np.testing.assert_allclose(mean, [2.0, 3.0])
    np.testing.assert_allclose(var, [2.9 / 3, 6.6 / 3])


def test_same_seed_gives_identical_predictions_and_other_seed_differs():
    a, b, c = monotone_ensemble(30, 0), monotone_ensemble(30, 0), monotone_ensemble(30, 1)
    time_local, temp = synthetic_year(3, seed=9)
    fs = a.features(temp, None, None, time_local)
    f = backbone_kwh(temp)
    pa, pb, pc = (m.predict(fs.z, f) for m in (a, b, c))
    assert np.array_equal(pa.member_mean, pb.member_mean)
    assert np.array_equal(pa.var, pb.var)
    assert not np.array_equal(pa.member_mean, pc.member_mean)


@settings(max_examples=80, deadline=None)
@given(
    temp_c=st.floats(-2.0, 17.0),
    step_k=st.floats(0.05, 5.0),
    hour=st.integers(0, 23),
    day=st.integers(0, 39),
)
def test_trained_ensemble_is_monotone_in_heating_degree(trained, temp_c, step_k, hour, day):
    # Tolerance: a colder hour may not get less energy by more than 1e-3 kWh.
    t = np.datetime64("2021-01-01T00") + np.timedelta64(24 * day + hour, "h")
    temps = np.array([temp_c, temp_c - step_k])
    times = np.array([t, t])
    fs = trained.features(temps, None, None, times)
    mm = trained.predict(fs.z, backbone_kwh(temps)).member_mean
    assert np.all(mm[:, 1] >= mm[:, 0] - 1e-3)


def test_monotonicity_penalty_matches_hand_value():
    # Net whose residual falls with delta: h = -3 * z_delta, so mu decreases where f is flat.
    cfg = sciml.SciMLConfig(residual_cap=0.5, hidden=1, n_layers=1, lambda_wd=0.0,
                            lambda_mono=2.0, mono_eps_k=0.5)  # fmt: skip
    net = sciml.new_member(1, cfg, 0)
    with torch.no_grad():
        net.trunk[0].weight.fill_(1.0)
        net.trunk[0].bias.fill_(0.0)
        net.head.weight.copy_(torch.tensor([[-3.0], [0.0]]))
        net.head.bias.copy_(torch.tensor([0.0, 0.0]))
    z = torch.tensor([[0.0], [0.4]])
    f = torch.tensor([2.0, 2.0])
    y = torch.tensor([2.0, 2.0])
    data = sciml.TrainingData(z, f, f, y)
    shift = 0.25
    loss, nll = sciml.member_loss(net, data, cfg, 0, shift)

    def mu(zv: float) -> float:
        return 2.0 + 0.5 * 2.0 * np.tanh(-3.0 * np.tanh(zv))

    slopes = [(mu(zv + shift) - mu(zv)) / 0.5 for zv in (0.0, 0.4)]
    penalty = np.mean([max(-s, 0.0) ** 2 for s in slopes])
    assert penalty > 0
    assert float((loss - nll).detach()) == pytest.approx(2.0 * penalty, rel=1e-5)


def test_cabin_factor_is_mean_over_physics_and_save_load_roundtrip(trained, tmp_path):
    time_local, temp = synthetic_year(2, seed=5)
    temp = np.minimum(temp, 15.0)
    f = backbone_kwh(temp)
    mean, var = trained.cabin_factor(temp, np.full(temp.size, 80.0), np.zeros(temp.size),
                                     time_local)  # fmt: skip
    assert mean.shape == var.shape == (trained.n_members, temp.size)
    fs = trained.features(temp, None, None, time_local)
    pred = trained.predict(fs.z, f)
    np.testing.assert_allclose(mean, pred.member_mean / f, rtol=1e-5)
    np.testing.assert_allclose(
        var, (pred.member_var - trained.config.var_floor_kwh2) / f**2, rtol=1e-4
    )
    trained.save(tmp_path / "model")
    loaded = sciml.load_sciml(tmp_path / "model")
    again = loaded.predict(fs.z, f)
    assert np.array_equal(again.member_mean, pred.member_mean)
    assert loaded.config == trained.config and loaded.scaling.names == trained.scaling.names
    assert loaded.name == "sciml"


def test_interval_truncated_at_zero_and_contains_mean():
    pred = sciml.EnsemblePrediction(np.array([0.1, 5.0]), np.array([1.0, 0.25]),
                                    np.zeros((1, 2)), np.zeros((1, 2)))  # fmt: skip
    lo, hi = pred.interval()
    np.testing.assert_allclose(lo, [0.0, 5.0 - sciml.Z_90 * 0.5])
    np.testing.assert_allclose(hi, [0.1 + sciml.Z_90, 5.0 + sciml.Z_90 * 0.5])


def test_features_delta_is_only_temperature_column_and_scaling_from_train_rows():
    time_local = pd.date_range("2021-03-01", periods=6, freq="h").to_numpy()
    temp = np.array([25.0, 19.0, 10.0, 0.0, -10.0, -30.0])
    train = temp >= 0.0
    fs = hourly_features(temp, np.full(6, 50.0), np.arange(6.0), time_local,
                         setpoint_c=19.0, train_mask=train)  # fmt: skip
    np.testing.assert_allclose(fs.delta_k, [0.0, 0.0, 9.0, 19.0, 29.0, 49.0])
    assert fs.names[fs.delta_index] == DELTA
    # scaling uses only the four training rows: mean delta = 7, sd = sqrt(mean((d-7)^2))
    d = np.array([0.0, 0.0, 9.0, 19.0])
    assert fs.scaling.mean[fs.delta_index] == pytest.approx(d.mean())
    assert fs.scaling.scale[fs.delta_index] == pytest.approx(d.std())
    assert fs.z.dtype == np.float32
    assert fs.delta_scale == pytest.approx(1.0 / d.std())


def test_features_reject_nan_and_mismatched_scaling():
    time_local = pd.date_range("2021-03-01", periods=3, freq="h").to_numpy()
    with pytest.raises(InputError, match="rh_pct"):
        hourly_features(np.zeros(3), np.array([1.0, np.nan, 2.0]), None, time_local)
    fs = hourly_features(np.zeros(3), None, None, time_local)
    with pytest.raises(InputError, match="do not match"):
        hourly_features(np.zeros(3), np.ones(3), None, time_local, scaling=fs.scaling)


def test_config_rejects_bad_values():
    with pytest.raises(InputError, match="residual_cap"):
        sciml.SciMLConfig(residual_cap=1.5)
    assert dataclasses.replace(sciml.SciMLConfig(), hidden=4).hidden == 4
