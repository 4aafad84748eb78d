"""Every leg-energy implementation against the float64 reference on real legs (Kingston).

The reference is :func:`wrbus_opt.energy.physics.legs.leg_energy` (one realisation, float64). Checked
against it here, on the first blocks of the shipped Kingston timetable on its coldest
complete cold-wave day (read only), under a mixed policy (heaters on alternate blocks, some
buffers) and an ensemble with factor sd (the heater's smoothed slope is exercised):

* the float32 batch (:func:`~wrbus_opt.energy.physics.batch.leg_energy_batch`): legs within float32
  rounding, layovers identical (the same float64 code);
* the factored batch (:func:`~wrbus_opt.energy.physics.affine.leg_energy_affine`): within float32
  rounding;
* the compiled loops (:mod:`wrbus_opt.energy.physics.kernels` through
  :func:`~wrbus_opt.energy.physics.moments.trip_moments` and
  :func:`~wrbus_opt.scenarios.trip_draws.layover_draws`): trip sums of the reference's leg means
  and variances, block fuel, and (noise-free) layover energies and fuel.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from synthetic import ThreeMembers

from wrbus_opt.energy.physics.affine import AFFINE_FIELDS, leg_energy_affine
from wrbus_opt.energy.physics.batch import leg_energy_batch
from wrbus_opt.energy.physics.legs import leg_energy, timetable_from_instance
from wrbus_opt.energy.physics.model import PhysicsModel
from wrbus_opt.energy.physics.moments import trip_moments
from wrbus_opt.energy.physics.tables import make_day_tables
from wrbus_opt.energy.timetable import timetable_blocks
from wrbus_opt.instance import load_instance
from wrbus_opt.scenarios.trip_draws import layover_draws
from wrbus_opt.scenarios.winters import complete_cold_days

KINGSTON = Path(__file__).resolve().parents[2] / "instances" / "kingston"
N_BLOCKS = 24
OFFSETS = np.array([-3.0, 0.0, 0.0, 1.5, 4.0])
MEMBERS = np.array([0, 2, -1, 1, 0])
K_NOISE, CV = 1.3, 0.05
FIELDS = ("traction_kwh", "regen_kwh", "cabin_kwh", "cabin_sd_kwh", "fuel_l", "total_kwh")
#: float32 arithmetic of a handful of terms per field (float32 eps ~ 6e-8)
RTOL32 = 2e-6


@pytest.fixture(scope="module")
def kingston():
    if not (KINGSTON / "instance.toml").exists():
        pytest.fail(f"{KINGSTON} is part of the repository and must be present")
    inst = load_instance(KINGSTON)
    tt = timetable_blocks(timetable_from_instance(inst), 0, N_BLOCKS)
    _, weather, _ = complete_cold_days(inst, 1)
    (w,) = weather.values()
    n_b = tt.n_blocks
    heater = np.arange(n_b) % 2 == 0
    buffer = np.where(np.arange(n_b) % 3 == 0, 1.15, 1.0)
    # a heater small enough for the demand to straddle its capacity on a cold day
    params = dataclasses.replace(inst.params, ffh_thermal_kw=8.0)
    return tt, w, params, heater, buffer


def _reference(tt, w, p, model, heater, buffer):
    return [
        leg_energy(
            tt, w, p, model, heater, buffer, temp_offset_c=o, member=None if m < 0 else int(m)
        )  # fmt: skip
        for o, m in zip(OFFSETS, MEMBERS if model.n_members > 1 else 0 * MEMBERS, strict=True)
    ]


@pytest.mark.parametrize("model", [ThreeMembers(), PhysicsModel(gain=1.2)], ids=["ens", "phys"])
def test_batches_equal_reference_on_kingston_legs(kingston, model):
    tt, w, p, heater, buffer = kingston
    members = MEMBERS if model.n_members > 1 else 0 * MEMBERS
    refs = _reference(tt, w, p, model, heater, buffer)
    be = leg_energy_batch(tt, w, p, model, heater, buffer, OFFSETS, members)
    af = leg_energy_affine(tt, w, p, model, heater, buffer, OFFSETS, members)
    for r, le in enumerate(refs):
        for f in FIELDS:
            ref = getattr(le, f)
            atol = 1e-6 * max(float(np.abs(ref).max()), 1e-9)
            np.testing.assert_allclose(getattr(be, f)[r], ref, rtol=RTOL32, atol=atol,
                                       err_msg=f"batch {f}")  # fmt: skip
            if f in AFFINE_FIELDS:
                np.testing.assert_allclose(af.materialize(f)[r], ref, rtol=10 * RTOL32,
                                           atol=10 * atol, err_msg=f"affine {f}")  # fmt: skip
        for f in ("lay_kwh", "lay_sd_kwh", "lay_fuel_l"):  # the reference's own layover code
            np.testing.assert_array_equal(getattr(be, f)[r], getattr(le, f), err_msg=f)
    if model.n_members > 1:  # the heater regimes and the factor sd are all exercised
        assert np.any(be.cabin_sd_kwh[:, heater[tt.leg_block]] > 0)
        assert np.any(be.fuel_l > 0) and np.any(be.cabin_sd_kwh[:, ~heater[tt.leg_block]] > 0)


@pytest.mark.parametrize("model", [ThreeMembers(), PhysicsModel(gain=1.2)], ids=["ens", "phys"])
def test_compiled_loops_equal_reference_on_kingston_legs(kingston, model):
    tt, w, p, heater, buffer = kingston
    members = MEMBERS if model.n_members > 1 else 0 * MEMBERS
    refs = _reference(tt, w, p, model, heater, buffer)
    tables = make_day_tables(w, p, model, OFFSETS, members)
    mom = trip_moments(tt, w, p, heater, tables, K_NOISE, CV)
    n_k, n_b = tt.n_trips, tt.n_blocks
    # trip_moments has no buffer (the legs do not depend on it): reference without buffers
    refs1 = _reference(tt, w, p, model, heater, np.ones(n_b))
    for r, le in enumerate(refs1):
        mean = np.bincount(tt.leg_trip, le.total_kwh, n_k)
        var = np.bincount(tt.leg_trip, (K_NOISE * le.cabin_sd_kwh) ** 2
                          + (CV * le.traction_kwh) ** 2, n_k)  # fmt: skip
        fuel = np.bincount(tt.leg_block, le.fuel_l, n_b)
        np.testing.assert_allclose(mom.mean_kwh[:, r], mean, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(mom.var_kwh2[:, r], var, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(mom.fuel_l[:, r], fuel, rtol=1e-9, atol=1e-12)
    lay, lay_fuel = layover_draws(tt, w, p, heater, buffer, tables, K_NOISE,
                                  np.zeros((n_k, len(OFFSETS))))  # fmt: skip
    for r, le in enumerate(refs):
        np.testing.assert_allclose(lay[:, r], np.maximum(le.lay_kwh, 0.0), rtol=1e-12, atol=0)
        np.testing.assert_allclose(lay_fuel[:, r], np.bincount(tt.trip_block, le.lay_fuel_l, n_b),
                                   rtol=1e-12, atol=1e-15)  # fmt: skip
    lasting = tt.buffered_layover_s(buffer) > 0.0
    assert np.any(lasting) and np.all(lay[lasting] > 0) and np.all(lay[~lasting] == 0)
