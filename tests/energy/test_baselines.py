"""Tests of the physics and pure-ML baselines (wrbus_opt.energy.validation.baselines)."""

from __future__ import annotations

import numpy as np
import pytest

from wrbus_opt.energy.validation import baselines
from wrbus_opt.errors import InputError


def test_calibrated_gain_uses_training_rows_only():
    f = np.array([1.0, 2.0, 3.0, 4.0])
    y = np.array([2.0, 3.0, 7.0, 100.0])
    train = np.array([True, True, True, False])
    fit = baselines.physics_baselines(f, y, train)
    gamma = (1 * 2 + 2 * 3 + 3 * 7) / (1 + 4 + 9)  # eq. calibration by hand
    assert fit.gain == pytest.approx(gamma)
    np.testing.assert_allclose(fit.predictions["physics_calibrated"], gamma * f)
    np.testing.assert_array_equal(fit.predictions["physics_uncalibrated"], f)
    assert "physics_fitted" in fit.skipped and "physics_fitted" not in fit.predictions


def test_physics_fitter_is_called_with_the_training_mask():
    f = np.array([1.0, 2.0, 3.0])
    seen = {}

    def fitter(mask):
        seen["mask"] = mask.copy()
        return 0.5 * f, {"ua": 1.0}

    train = np.array([True, False, True])
    fit = baselines.physics_baselines(f, f, train, fitter)
    np.testing.assert_array_equal(seen["mask"], train)
    np.testing.assert_allclose(fit.predictions["physics_fitted"], 0.5 * f)
    assert fit.info == {"ua": 1.0} and not fit.skipped


def test_linear_baseline_recovers_an_exact_linear_target_and_clips_at_zero():
    rng = np.random.default_rng(1)
    z = rng.normal(size=(200, 3))
    y = 1.0 + z @ np.array([0.5, -2.0, 0.25])
    train = np.arange(200) < 150
    pred = baselines.fit_predict_ml("ml_linear", z, y, train, seed=0)
    expected = np.maximum(y, 0.0)  # exact fit extrapolates exactly; clipped at 0
    np.testing.assert_allclose(pred, expected, atol=1e-9)
    assert (pred >= 0).all() and (y < 0).any()


@pytest.mark.parametrize("name", ["ml_gbm", "ml_rf", "ml_mlp"])
def test_stochastic_baselines_are_seeded_and_learn(name):
    rng = np.random.default_rng(2)
    z = rng.uniform(-1, 1, size=(300, 2))
    y = 2.0 + np.sin(2 * z[:, 0]) + z[:, 1] ** 2
    train = np.ones(300, bool)
    a = baselines.fit_predict_ml(name, z, y, train, seed=5)
    b = baselines.fit_predict_ml(name, z, y, train, seed=5)
    np.testing.assert_array_equal(a, b)
    # each learns more than the mean predictor on its training data
    assert np.mean((a - y) ** 2) < 0.5 * np.var(y)


def test_trees_do_not_extrapolate_beyond_training_targets():
    # the cold-tail failure mode the validation measures: a tree is flat outside its support
    z = np.linspace(0, 1, 100)[:, None]
    y = 3.0 * z[:, 0]
    train = np.ones(100, bool)
    out = np.array([[2.0]])
    pred = baselines.fit_predict_ml("ml_rf", np.vstack([z, out]), np.append(y, 0.0),
                                    np.append(train, False), seed=0)  # fmt: skip
    assert pred[-1] <= y.max() + 1e-9


def test_unknown_baseline_is_an_input_error():
    with pytest.raises(InputError, match="unknown ML baseline"):
        baselines.make_ml_regressor("ml_svm", 0)
