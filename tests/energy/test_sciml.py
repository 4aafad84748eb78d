"""Tests of the Sci-ML residual ensemble (wrbus_opt.energy.sciml.ensemble) and its features."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pandas as pd
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from wrbus_opt.energy.sciml import ensemble as sciml
from wrbus_opt.energy.sciml import fit as sciml_fit
from wrbus_opt.energy.sciml import net as sciml_net
from wrbus_opt.energy.sciml import train as sciml_train
from wrbus_opt.energy.sciml.features import DELTA, hourly_features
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
    cfg = sciml_net.SciMLConfig(
        hidden=8, lambda_mono=100.0, max_epochs=max_epochs, patience=max_epochs, n_members=2,
        seed=seed, lr=2e-2,
    )  # fmt: skip
    fs = hourly_features(temp, None, None, time_local, setpoint_c=SETPOINT_C)
    val = np.arange(temp.size) % 5 == 0
    f_pert = backbone_kwh(np.minimum(temp, SETPOINT_C) - cfg.mono_eps_k)
    return sciml_fit.fit_sciml(fs, f, f_pert, y, ~val, val, cfg)


@pytest.fixture(scope="module")
def trained() -> sciml.SciMLEnsemble:
    return monotone_ensemble()


def reference_like_kwh(temp_c: np.ndarray, hour: np.ndarray) -> np.ndarray:
    """A monotone target shaped like the EnergyPlus reference: ``y = f r`` with the ratio
    ``r = 0.65 - 0.6 b(hour) exp(-delta / 3)`` in service hours (>= 5 h) and 0.43 in lay-up,
    ``b = 0.5 + 0.4 sin(2 pi (hour - 6) / 24)`` in [0.1, 0.9].

    Monotone in ``delta``: ``d(delta r)/d delta = 0.65 - 0.6 b exp(-x)(1 - x) >= 0.65 - 0.54``
    with ``x = delta / 3 >= 0`` (``exp(-x)(1 - x) <= 1``), and ``f = 0.4 delta``.
    """
    delta = np.maximum(SETPOINT_C - np.asarray(temp_c, float), 0.0)
    bump = 0.5 + 0.4 * np.sin(2 * np.pi * (np.asarray(hour) - 6) / 24)
    ratio = np.where(np.asarray(hour) >= 5, 0.65 - 0.6 * bump * np.exp(-delta / 3.0), 0.43)
    return backbone_kwh(temp_c) * ratio


@pytest.fixture(scope="module")
def cold_tail_trained() -> sciml.SciMLEnsemble:
    """Three members trained (200 epochs) on ``reference_like_kwh`` over T in [-2, 17] degC
    only, with RH and wind covariates; the default (monotone) architecture."""
    rng = np.random.default_rng(3)
    time_local = pd.date_range("2021-01-01", periods=24 * 40, freq="h").to_numpy()
    temp = rng.uniform(-2.0, 17.0, time_local.size)
    rh, wind = rng.uniform(40, 100, temp.size), rng.uniform(0, 10, temp.size)
    hour = pd.DatetimeIndex(time_local).hour.to_numpy()
    cfg = sciml_net.SciMLConfig(hidden=8, residual_cap=0.75, lambda_mono=100.0, max_epochs=200,
                            patience=200, n_members=3, seed=0)  # fmt: skip
    fs = hourly_features(temp, rh, wind, time_local, setpoint_c=SETPOINT_C)
    val = np.arange(temp.size) % 5 == 0
    f_pert = backbone_kwh(np.minimum(temp, SETPOINT_C) - cfg.mono_eps_k)
    y = reference_like_kwh(temp, hour)
    return sciml_fit.fit_sciml(fs, backbone_kwh(temp), f_pert, y, ~val, val, cfg)


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    cap=st.floats(0.0, 1.0),
    weight_scale=st.floats(0.1, 50.0),
    n=st.integers(1, 40),
    monotone=st.booleans(),
)
def test_residual_bound_holds_for_arbitrary_weights(seed, cap, weight_scale, n, monotone):
    cfg = sciml_net.SciMLConfig(residual_cap=cap, hidden=6, monotone_delta=monotone)
    net = sciml_net.new_member(5, cfg, seed, delta_index=0)
    with torch.no_grad():
        for p in net.parameters():
            p.mul_(weight_scale)
    rng = np.random.default_rng(seed)
    z = torch.as_tensor(rng.normal(0, 10, (n, 5)), dtype=torch.float32)
    f = torch.as_tensor(rng.uniform(0, 20, n), dtype=torch.float32)
    mu, s2, rel = sciml_net.member_outputs(net, z, f, cfg)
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


@settings(max_examples=60, deadline=None, derandomize=True)
@given(
    seed=st.integers(0, 2**31 - 1),
    n_layers=st.integers(1, 3),
    weight_scale=st.floats(0.1, 50.0),
    delta_index=st.integers(0, 4),
    step=st.floats(1e-3, 20.0),
)
def test_members_are_monotone_in_delta_for_arbitrary_weights(
    seed, n_layers, weight_scale, delta_index, step
):
    # The guarantee is architectural: h(z) is non-decreasing in z_delta for ANY weights, so
    # mu = f (1 + lambda tanh h) is non-decreasing for any f >= 0 non-decreasing in delta.
    cfg = sciml_net.SciMLConfig(residual_cap=0.9, hidden=6, n_layers=n_layers)
    net = sciml_net.new_member(5, cfg, seed, delta_index)
    with torch.no_grad():
        for p in net.parameters():
            p.mul_(weight_scale)
    rng = np.random.default_rng(seed)
    z = torch.as_tensor(rng.normal(0, 3, (50, 5)), dtype=torch.float32)
    z_up = z.clone()
    z_up[:, delta_index] += step
    f = torch.as_tensor(rng.uniform(0, 20, 50), dtype=torch.float32)
    f_up = f + torch.as_tensor(rng.uniform(0, 5, 50), dtype=torch.float32)
    h, _ = net(z)
    h_up, _ = net(z_up)
    assert torch.all(h_up >= h - 1e-5)
    mu, _, _ = sciml_net.member_outputs(net, z, f, cfg)
    mu_up, _, _ = sciml_net.member_outputs(net, z_up, f_up, cfg)
    assert torch.all(mu_up >= mu - 1e-5 * (1 + f))


@settings(max_examples=100, deadline=None, derandomize=True)
@given(
    temp_c=st.floats(-35.0, 17.0),
    step_k=st.floats(0.25, 5.0),
    hour=st.integers(0, 23),
    day=st.integers(0, 39),
    rh_pct=st.floats(40.0, 100.0),
    wind_ms=st.floats(0.0, 10.0),
)
def test_trained_ensemble_is_monotone_in_heating_degree_far_outside_support(
    cold_tail_trained, temp_c, step_k, hour, day, rh_pct, wind_ms
):
    # Trained on T >= -2 degC only; every member's mean must not fall anywhere on the way
    # from temp_c down to -35 degC (heating degree up to 54 K, support ends at 21 K).
    # Tolerance: float32 round-off, 1e-5 kWh.
    t = np.datetime64("2021-01-01T00") + np.timedelta64(24 * day + hour, "h")
    temps = np.append(np.arange(temp_c, -35.0, -step_k), -35.0)
    n = temps.size
    fs = cold_tail_trained.features(temps, np.full(n, rh_pct), np.full(n, wind_ms),
                                    np.full(n, t))  # fmt: skip
    pred = cold_tail_trained.predict(fs.z, backbone_kwh(temps))
    assert np.all(np.diff(pred.member_mean, axis=1) >= -1e-5)
    assert np.all(np.diff(pred.mean) >= -1e-5)
    factor, _ = cold_tail_trained.cabin_factor(temps, np.full(n, rh_pct), np.full(n, wind_ms),
                                               np.full(n, t))  # fmt: skip
    assert np.all(np.diff(factor, axis=1) >= -1e-6)  # g itself is non-decreasing


def test_cold_tail_ensemble_fits_its_training_support(cold_tail_trained):
    # The constraint must not stop the members from learning the (monotone) target:
    # in-support RMSE well below that of the backbone alone.
    rng = np.random.default_rng(11)
    time_local = pd.date_range("2021-01-05", periods=24 * 5, freq="h").to_numpy()
    temp = rng.uniform(-2.0, 17.0, time_local.size)
    n = temp.size
    hour = pd.DatetimeIndex(time_local).hour.to_numpy()
    fs = cold_tail_trained.features(temp, rng.uniform(40, 100, n), rng.uniform(0, 10, n),
                                    time_local)  # fmt: skip
    y = reference_like_kwh(temp, hour)
    f = backbone_kwh(temp)
    rmse = np.sqrt(np.mean((cold_tail_trained.predict(fs.z, f).mean - y) ** 2))
    rmse_f = np.sqrt(np.mean((f - y) ** 2))
    assert rmse < 0.25 * rmse_f


def test_monotonicity_penalty_matches_hand_value():
    # Net whose residual falls with delta: h = -3 * z_delta, so mu decreases where f is flat.
    cfg = sciml_net.SciMLConfig(residual_cap=0.5, hidden=1, n_layers=1, lambda_wd=0.0,
                            lambda_mono=2.0, mono_eps_k=0.5, monotone_delta=False)  # fmt: skip
    net = sciml_net.new_member(1, cfg, 0)
    with torch.no_grad():
        net.trunk[0].weight.fill_(1.0)
        net.trunk[0].bias.fill_(0.0)
        net.head.weight.copy_(torch.tensor([[-3.0], [0.0]]))
        net.head.bias.copy_(torch.tensor([0.0, 0.0]))
    z = torch.tensor([[0.0], [0.4]])
    f = torch.tensor([2.0, 2.0])
    y = torch.tensor([2.0, 2.0])
    data = sciml_train.TrainingData(z, f, f, y)
    shift = 0.25
    loss, nll = sciml_train.member_loss(net, data, cfg, 0, shift)

    def mu(zv: float) -> float:
        return 2.0 + 0.5 * 2.0 * np.tanh(-3.0 * np.tanh(zv))

    slopes = [(mu(zv + shift) - mu(zv)) / 0.5 for zv in (0.0, 0.4)]
    penalty = np.mean([max(-s, 0.0) ** 2 for s in slopes])
    assert penalty > 0
    assert float((loss - nll).detach()) == pytest.approx(2.0 * penalty, rel=1e-5)
    # the monotone member cannot fall, so its penalty is identically zero and not added
    mono = dataclasses.replace(cfg, monotone_delta=True)
    net_m = sciml_net.new_member(1, mono, 0, delta_index=0)
    loss_m, nll_m = sciml_train.member_loss(net_m, data, mono, 0, shift)
    assert float((loss_m - nll_m).detach()) == 0.0


def test_model_saved_before_monotone_flag_loads_unconstrained(tmp_path):
    # A record without ``monotone_delta`` holds unconstrained members: it must load as such
    # and predict exactly what it predicted before it was saved.
    old = monotone_ensemble(10, 0)
    old = sciml.SciMLEnsemble(dataclasses.replace(old.config, monotone_delta=False),
                              old.scaling, old.nets, old.seeds, old.provenance)  # fmt: skip
    for net in old.nets:
        net.monotone_index = None  # as trained by the paper's penalty-only member
    folder = tmp_path / "old"
    old.save(folder)
    record = json.loads((folder / sciml.MODEL_JSON).read_text())
    del record["config"]["monotone_delta"]
    (folder / sciml.MODEL_JSON).write_text(json.dumps(record))
    loaded = sciml.load_sciml(folder)
    assert loaded.config.monotone_delta is False
    time_local, temp = synthetic_year(2, seed=8)
    fs = old.features(temp, None, None, time_local)
    f = backbone_kwh(temp)
    assert np.array_equal(loaded.predict(fs.z, f).member_mean, old.predict(fs.z, f).member_mean)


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
        sciml_net.SciMLConfig(residual_cap=1.5)
    assert dataclasses.replace(sciml_net.SciMLConfig(), hidden=4).hidden == 4
