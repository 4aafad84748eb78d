"""Reproducible Sci-ML training and the shipped energy models.

Same seed on the same machine -> byte-identical saved members (in one process and across
processes); training leaves torch's global state as it found it and records what decides its
bits; the ensembles and the calibrated gain shipped with the instances keep the promises of
``wrbus_opt.energy.sciml.ensemble`` and ``wrbus_opt.energy.registry``.
"""

from __future__ import annotations

import dataclasses
import io
import json
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import torch

from wrbus_opt.energy.physics.model import PhysicsModel
from wrbus_opt.energy.registry import (
    ENERGY_MODEL_DIR,
    load_energy_model,
    load_reference,
    reference_service_hours,
)
from wrbus_opt.energy.sciml import ensemble as sciml
from wrbus_opt.energy.sciml import fit as sciml_fit
from wrbus_opt.energy.sciml import net as sciml_net
from wrbus_opt.energy.sciml import train as sciml_train
from wrbus_opt.energy.sciml.features import hourly_features
from wrbus_opt.energy.validation.checks import protocol_splits
from wrbus_opt.energy.validation.reference import ReferenceBackbone
from wrbus_opt.errors import InputError
from wrbus_opt.instance import load_instance
from wrbus_opt.io import npz_bytes

REPO = Path(__file__).resolve().parents[2]
SHIPPED = ("durham", "kingston")
SETPOINT_C = 19.0
#: Small but the real path: 7 covariates (RH, wind), patience short enough that every member
#: stops early (asserted), two members.
SMALL = sciml_net.SciMLConfig(hidden=8, max_epochs=300, patience=10, n_members=2, seed=5)


def small_problem(seed: int = 3) -> tuple:
    """30 days of hours in the training support with RH/wind and a noisy target."""
    rng = np.random.default_rng(seed)
    time_local = pd.date_range("2021-01-01", periods=24 * 30, freq="h").to_numpy()
    temp = rng.uniform(-2.0, 17.0, time_local.size)
    rh, wind = rng.uniform(40, 100, temp.size), rng.uniform(0, 10, temp.size)
    hour = pd.DatetimeIndex(time_local).hour.to_numpy()
    f = 0.4 * np.maximum(SETPOINT_C - temp, 0.0)
    noise = rng.normal(0.0, 0.2, temp.size).clip(-0.5, 0.5)
    y = np.maximum(f * (1.15 + 0.03 * np.sin(2 * np.pi * hour / 24)) + noise, 0.0)
    f_pert = 0.4 * np.maximum(SETPOINT_C - (np.minimum(temp, SETPOINT_C) - SMALL.mono_eps_k), 0)
    feats = hourly_features(temp, rh, wind, time_local, setpoint_c=SETPOINT_C)
    val = np.arange(temp.size) % 5 == 0
    return feats, f, f_pert, y, ~val, val


def train_small(config: sciml_net.SciMLConfig = SMALL) -> sciml.SciMLEnsemble:
    return sciml_fit.fit_sciml(*small_problem(), config)


def train_and_save(folder: str) -> None:
    """Entry point of the second process (see the test below)."""
    train_small().save(Path(folder))


def file_bytes(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(Path(folder).iterdir())}


@pytest.mark.slow
def test_same_seed_gives_byte_identical_saved_members_in_and_across_processes(tmp_path):
    first, second = train_small(), train_small()
    for fit in first.provenance["members"]:  # early stopping is exercised
        assert fit["epochs_run"] < SMALL.max_epochs
        assert fit["epochs_run"] - fit["best_epoch"] == SMALL.patience
    first.save(tmp_path / "a")
    second.save(tmp_path / "b")
    env = {**os.environ, "PYTHONHASHSEED": "12345",
           "PYTHONPATH": os.pathsep.join([str(REPO), str(Path(__file__).resolve().parent),
                                         str(Path(__file__).resolve().parents[1])])}  # fmt: skip
    code = f"import test_sciml_repro as t; t.train_and_save({str(tmp_path / 'c')!r})"
    subprocess.run([sys.executable, "-c", code], check=True, env=env, cwd=tmp_path, timeout=300)
    a = file_bytes(tmp_path / "a")
    assert len(a) == 3
    assert a == file_bytes(tmp_path / "b")
    assert a == file_bytes(tmp_path / "c")
    assert sorted(a) == ["member_0.npz", "member_1.npz", sciml.MODEL_JSON]
    other = train_small(dataclasses.replace(SMALL, seed=6))
    other.save(tmp_path / "d")
    assert file_bytes(tmp_path / "d")["member_0.npz"] != a["member_0.npz"]


def test_training_restores_torch_state_and_records_environment(tmp_path):
    threads = torch.get_num_threads()
    rng = torch.get_rng_state()
    torch.set_num_threads(2)
    try:
        ens = train_small()
        assert torch.get_num_threads() == 2
    finally:
        torch.set_num_threads(threads)
    assert not torch.are_deterministic_algorithms_enabled()
    assert torch.equal(torch.get_rng_state(), rng)  # the global RNG is never drawn from
    record = ens.provenance["training"]
    assert record["seed"] == SMALL.seed and record["torch"] == torch.__version__
    assert record["threads"] == sciml_train.TRAIN_THREADS == 1
    assert record["deterministic_algorithms"] is True
    assert record["member_format"] == "npz" and record["cpu_capability"]
    ens.save(tmp_path / "m")
    saved = json.loads((tmp_path / "m" / sciml.MODEL_JSON).read_text())
    assert saved["provenance"]["training"] == record
    assert saved["member_format"] == "npz"


def test_deterministic_torch_restores_state_after_an_error():
    threads = torch.get_num_threads()
    with pytest.raises(RuntimeError, match="inside"):
        with sciml_train.deterministic_torch(1):
            assert torch.get_num_threads() == 1
            assert torch.are_deterministic_algorithms_enabled()
            raise RuntimeError("inside")
    assert torch.get_num_threads() == threads
    assert not torch.are_deterministic_algorithms_enabled()
    torch.use_deterministic_algorithms(True, warn_only=True)
    try:
        with sciml_train.deterministic_torch(1):
            assert not torch.is_deterministic_algorithms_warn_only_enabled()
        assert torch.is_deterministic_algorithms_warn_only_enabled()
    finally:
        torch.use_deterministic_algorithms(False)


def test_npz_bytes_fixed_stamp_order_and_roundtrip(tmp_path):
    arrays = {"b.weight": np.arange(6, dtype=np.float32).reshape(2, 3), "a": np.ones(2)}
    data = npz_bytes(arrays)
    assert data == npz_bytes(dict(arrays))
    infos = zipfile.ZipFile(io.BytesIO(data)).infolist()
    assert [i.filename for i in infos] == ["b.weight.npy", "a.npy"]
    assert {i.date_time for i in infos} == {(1980, 1, 1, 0, 0, 0)}
    (tmp_path / "y.npz").write_bytes(data)
    with np.load(tmp_path / "y.npz", allow_pickle=False) as back:
        assert back.files == ["b.weight", "a"]
        assert np.array_equal(back["b.weight"], arrays["b.weight"])
        assert back["b.weight"].dtype == np.float32


def test_save_replaces_members_of_an_earlier_save_and_loads_bit_identically(tmp_path):
    folder = tmp_path / "model"
    shipped = REPO / "instances" / "kingston" / ENERGY_MODEL_DIR
    folder.mkdir()
    for p in shipped.iterdir():  # a five-member .pt ensemble saved before
        (folder / p.name).write_bytes(p.read_bytes())
    ens = train_small()
    ens.save(folder)
    assert sorted(p.name for p in folder.iterdir()) == [
        "member_0.npz", "member_1.npz", sciml.MODEL_JSON]  # fmt: skip
    loaded = sciml.load_sciml(folder)
    feats = small_problem(seed=9)[0]
    f = np.linspace(0.0, 8.0, feats.z.shape[0])
    assert np.array_equal(loaded.predict(feats.z, f).member_mean,
                          ens.predict(feats.z, f).member_mean)  # fmt: skip
    (folder / "member_1.npz").write_bytes(b"not a zip")
    with pytest.raises(InputError, match="member_1.npz"):
        sciml.load_sciml(folder)


# --- the shipped energy models -------------------------------------------------------------


@pytest.fixture(scope="module", params=SHIPPED)
def shipped(request):
    return load_instance(REPO / "instances" / request.param)


def sweep(temps_c: np.ndarray, day: str) -> tuple[np.ndarray, ...]:
    """Every hour of ``day`` x every temperature, two RH/wind corners each."""
    hours = pd.date_range(day, periods=24, freq="h").to_numpy()
    t, h, w = np.meshgrid(temps_c, hours, np.array([0, 1]), indexing="ij")
    rh = np.where(w == 0, 45.0, 98.0)
    wind = np.where(w == 0, 0.0, 14.0)
    return t.ravel(), rh.ravel(), wind.ravel(), h.ravel(), t.shape


@pytest.mark.parametrize("day", ["2019-01-31", "2019-07-15"])
def test_shipped_sciml_is_finite_bounded_and_monotone_in_temperature(shipped, day):
    model = load_energy_model(shipped, "sciml")
    cfg = model.config
    assert cfg.monotone_delta and model.n_members == len(model.seeds) == 5
    temps = np.arange(-40.0, 30.01, 0.5)  # well beyond the T >= -2 degC training support
    t, rh, wind, hour, shape = sweep(temps, day)
    mean, var = model.cabin_factor(t, rh, wind, hour)
    assert mean.shape == var.shape == (5, t.size)
    assert np.isfinite(mean).all() and np.isfinite(var).all()
    # eq. residual: mu / f = 1 + lambda tanh(h) in [1 - lambda, 1 + lambda]
    tol = 1e-6
    assert mean.min() >= 1.0 - cfg.residual_cap - tol
    assert mean.max() <= 1.0 + cfg.residual_cap + tol
    assert var.min() >= cfg.var_floor_rel * (1 - 1e-6)
    # monotone by construction: colder never lowers any member's factor
    by_temp = mean.reshape(5, *shape)
    assert (np.diff(by_temp, axis=1) <= 1e-6).all()
    # at or above the setpoint the heating degree is 0: the factor no longer changes
    warm = temps >= model.scaling.setpoint_c
    assert np.ptp(by_temp[:, warm], axis=1).max() <= 1e-6
    assert (by_temp[:, 0] - by_temp[:, -1]).max() > 1e-3  # and it does vary with cold


def test_shipped_sciml_reproduces_its_recorded_member_fit(shipped):
    """The cached members belong to this instance's reference: each member's validation NLL
    recomputed from the reference equals the one recorded at training."""
    model = load_energy_model(shipped, "sciml")
    ref = load_reference(shipped)
    time_local = ref["time_local_standard"].to_numpy(dtype="datetime64[s]")
    temp = ref["outdoor_temp_c"].to_numpy(float)
    y = ref["heating_kwh"].to_numpy(float)
    from wrbus_opt.data.weather import standard_offset
    from wrbus_opt.energy.validation.reference import weather_for_reference

    offset = standard_offset(shipped.timezone).total_seconds() / 3600.0
    weather = weather_for_reference(shipped.model_weather, ref["time_local_standard"], offset)
    val = protocol_splits(temp, time_local).val
    f = ReferenceBackbone(shipped.params, reference_service_hours(shipped))(temp, time_local)
    z = model.features(temp, weather["rh_pct"], weather["wind_ms"], time_local).z
    pred = model.predict(z[val], f[val])
    nll = 0.5 * (np.log(pred.member_var) + (y[val] - pred.member_mean) ** 2 / pred.member_var)
    recorded = [m["best_val_nll"] for m in model.provenance["members"]]
    np.testing.assert_allclose(nll.mean(axis=1), recorded, rtol=0, atol=2e-5)


def test_shipped_physics_calibrated_gain_is_positive_finite_and_fits_better(shipped):
    cal = load_energy_model(shipped, "physics_calibrated")
    phys = load_energy_model(shipped, "physics")
    assert cal.name == "physics_calibrated" and phys.gain == 1.0
    assert np.isfinite(cal.gain) and cal.gain > 0 and cal.gain != pytest.approx(1.0, abs=0.01)
    mean, var = cal.cabin_factor(np.array([-20.0, 0.0, 10.0]), None, None, None)
    assert np.array_equal(mean, np.full((1, 3), cal.gain)) and not var.any()
    assert mean.tolist() != phys.cabin_factor(np.zeros(3), None, None, None)[0].tolist()
    # the gain is the least-squares one on the training support: it beats physics and any
    # nearby gain there
    ref = load_reference(shipped)
    time_local = ref["time_local_standard"].to_numpy(dtype="datetime64[s]")
    temp = ref["outdoor_temp_c"].to_numpy(float)
    train = protocol_splits(temp, time_local).train
    f = ReferenceBackbone(shipped.params, reference_service_hours(shipped))(temp, time_local)
    y = ref["heating_kwh"].to_numpy(float)

    def sse(gain: float) -> float:
        return float(np.sum((gain * f[train] - y[train]) ** 2))

    assert sse(cal.gain) < sse(1.0)
    assert sse(cal.gain) < min(sse(cal.gain * 0.99), sse(cal.gain * 1.01))
    assert isinstance(cal, PhysicsModel)
