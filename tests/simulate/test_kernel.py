"""Tests of the block-feasibility kernel against hand computations and a per-leg reference."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from wrbus_opt.errors import InputError
from wrbus_opt.parameters import make_parameters
from wrbus_opt.simulate.kernel import ChargePlan, charge_plan, simulate
from wrbus_opt.simulate.kernel_reference import simulate_loop

TOL = 1e-9


def make_timetable(blocks, lay_duration_s=None, lay_terminal=None, running_s=None):
    """A Timetable with the contract's fields from ``blocks[b][trip] = [leg distance km]``."""
    from wrbus_opt.energy.physics.legs import Timetable

    leg_block, leg_trip, trip_block, first, last = [], [], [], [], []
    block_first, block_n, dist = [], [], []
    k = 0
    for b, trips in enumerate(blocks):
        block_first.append(k)
        block_n.append(len(trips))
        for legs in trips:
            first.append(len(dist))
            for d in legs:
                leg_block.append(b)
                leg_trip.append(k)
                dist.append(d)
            last.append(len(dist) - 1)
            trip_block.append(b)
            k += 1
    n_k, n_l = k, len(dist)
    trip_block = np.array(trip_block)
    lay_after = np.ones(n_k, dtype=bool)
    for b in range(len(blocks)):
        lay_after[block_first[b] + block_n[b] - 1] = False
    dur = np.where(lay_after, 600.0 if lay_duration_s is None else lay_duration_s, 0.0)
    term = np.where(lay_after, 0 if lay_terminal is None else lay_terminal, -1)
    fields = dict(
        block_ids=np.array([f"b{b}" for b in range(len(blocks))]),
        leg_block=np.array(leg_block),
        leg_trip=np.array(leg_trip),
        trip_block=trip_block,
        trip_first_leg=np.array(first),
        trip_last_leg=np.array(last),
        block_first_trip=np.array(block_first),
        block_n_trips=np.array(block_n),
        leg_distance_km=np.array(dist, dtype=float),
        leg_duration_s=np.full(n_l, 60.0),
        leg_dwell_s=np.zeros(n_l),
        leg_depart_s=np.arange(n_l) * 60.0,
        leg_is_deadhead=np.zeros(n_l, dtype=bool),
        lay_after_trip=lay_after,
        lay_duration_s=dur.astype(float),
        lay_start_s=np.zeros(n_k),
        lay_terminal=term.astype(int),
        terminal_ids=np.array(["T0", "T1"]),
        trip_running_s=np.full(n_k, 1800.0) if running_s is None else np.asarray(running_s),
    )
    return Timetable(**fields)


@dataclass(frozen=True)
class Draws:
    leg_kwh: np.ndarray
    lay_kwh: np.ndarray


PARAMS = make_parameters({"battery_usable_kwh": 100.0, "soc_max": 0.95, "soc_min": 0.15})


def hand_case():
    """Block 0: trips [20, 30] | layover | [40, 30, 20] kWh; block 1: one trip [10] kWh."""
    tt = make_timetable([[[1.0, 2.0], [3.0, 4.0, 5.0]], [[6.0]]])
    s1 = np.array([20, 30, 40, 30, 20, 10], dtype=np.float32)
    s2 = s1 * 0.5
    s3 = np.array([50, 40, 40, 30, 20, 10], dtype=np.float32)
    leg = np.stack([s1, s2, s3], axis=1)
    lay = np.zeros((3, 3), dtype=np.float32)
    lay[0] = 5.0  # layover after trip 0 of block 0 [kWh]
    charge = ChargePlan(charge_kwh=np.array([60.0, 0.0, 0.0]))
    return tt, Draws(leg, lay), charge


def test_soc_recursion_by_hand():
    tt, draws, charge = hand_case()
    r = simulate(tt, draws, charge, PARAMS)
    # scenario 0: 0.95-0.5=0.45; layover 0.45-0.05+0.60 -> capped 0.95; then 0.55,0.25,0.05
    assert r.failed[:, 0].tolist() == [True, False]
    assert r.first_fail_trip[0, 0] == 1 and r.first_fail_leg[0, 0] == 4
    assert r.min_soc[0, 0] == pytest.approx(0.05, abs=TOL)
    assert r.soc_end[0, 0] == pytest.approx(0.05, abs=TOL)
    assert r.charged_kwh[0, 0] == pytest.approx((0.95 - 0.40) * 100, abs=1e-6)  # cap at s_max
    assert r.energy_kwh[0, 0] == pytest.approx(50 + 5 + 90, abs=1e-6)
    # last leg: E=20, s_i=0.25 -> (20 - 100*0.10)/20 = 0.5 of 5 km
    assert r.deficit_km[0, 0] == pytest.approx(2.5, abs=TOL)
    # scenario 1 (half energy): 0.70 -> capped 0.95 -> 0.50, no failure
    assert not r.failed[0, 1] and r.deficit_km[0, 1] == 0.0
    assert r.soc_end[0, 1] == pytest.approx(0.50, abs=TOL)
    assert r.first_fail_trip[0, 1] == -1 and r.first_fail_leg[0, 1] == -1
    # block 1: 0.95 - 0.10
    assert r.soc_end[1, 0] == pytest.approx(0.85, abs=TOL)


def test_deficit_km_by_hand_with_clip_at_leg_distance():
    tt, draws, charge = hand_case()
    r = simulate(tt, draws, charge, PARAMS)
    # scenario 2: 0.95 -> 0.45 -> 0.05 (fails at leg 1: (40-30)/40 of 2 km = 0.5)
    # layover: 0.05 - 0.05 + 0.60 = 0.60; 0.60 -> 0.20 -> -0.10 (leg 3: (30-5)/30 of 4 km)
    # leg 4 starts at -0.10 < s_min: (20+25)/20 > 1 clipped -> full 5 km
    expected = 0.5 + 4.0 * 25.0 / 30.0 + 5.0
    assert r.failed[0, 2] and r.first_fail_trip[0, 2] == 0 and r.first_fail_leg[0, 2] == 1
    assert r.deficit_km[0, 2] == pytest.approx(expected, abs=1e-9)
    assert r.min_soc[0, 2] == pytest.approx(0.60 - 0.40 - 0.30 - 0.20, abs=TOL)


def random_case(rng, n_blocks=5, max_trips=6, max_legs=5, n_scen=7, scale=12.0):
    blocks = [
        [list(rng.uniform(0.2, 2.0, rng.integers(1, max_legs + 1))) for _ in range(nt)]
        for nt in rng.integers(1, max_trips + 1, n_blocks)
    ]
    tt = make_timetable(blocks, lay_duration_s=rng.uniform(100, 900, sum(map(len, blocks))))
    n_l, n_k = len(tt.leg_block), len(tt.trip_block)
    leg = rng.gamma(2.0, scale / 2, (n_l, n_scen)).astype(np.float32)
    leg[rng.random((n_l, n_scen)) < 0.05] = 0.0  # zero-energy legs are legal
    lay = rng.gamma(2.0, 1.0, (n_k, n_scen)).astype(np.float32)
    return tt, Draws(leg, lay)


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_kernel_matches_per_leg_reference(seed):
    rng = np.random.default_rng(seed)
    tt, draws = random_case(rng)
    charge = ChargePlan(rng.uniform(0, 40, len(tt.trip_block)))
    r = simulate(tt, draws, charge, PARAMS)
    ref = simulate_loop(tt, draws.leg_kwh, draws.lay_kwh, charge, PARAMS)
    assert r.failed.any() and not r.failed.all()  # the case exercises both outcomes
    for key in ("failed", "first_fail_trip", "first_fail_leg"):
        np.testing.assert_array_equal(getattr(r, key), ref[key], err_msg=key)
    for key in ("deficit_km", "min_soc", "soc_end"):
        np.testing.assert_allclose(getattr(r, key), ref[key], atol=1e-9, err_msg=key)


def test_chunked_deficit_equals_unchunked(monkeypatch):
    import wrbus_opt.simulate.kernel as kernel
    import wrbus_opt.simulate.kernel_deficit as kernel_deficit
    import wrbus_opt.simulate.kernel_failures as kernel_failures

    rng = np.random.default_rng(9)
    tt, draws = random_case(rng, n_blocks=8, scale=20.0)
    charge = ChargePlan(rng.uniform(0, 40, len(tt.trip_block)))
    full = simulate(tt, draws, charge, PARAMS)
    monkeypatch.setattr(kernel_deficit, "DEFICIT_CHUNK_ELEMENTS", 3)
    monkeypatch.setattr(kernel, "CHUNK_BYTES", 8 * 7 * 4)  # a few legs per block chunk
    monkeypatch.setattr(kernel_failures, "KERNEL_TRIP_BLOCK", 2)  # sums widened 2 trips at once
    small = simulate(tt, draws, charge, PARAMS)
    assert full.failed.any()
    np.testing.assert_allclose(small.deficit_km, full.deficit_km, atol=1e-12)
    np.testing.assert_array_equal(small.min_soc, full.min_soc)  # same sequential trip sums
    np.testing.assert_array_equal(small.first_fail_leg, full.first_fail_leg)
    np.testing.assert_allclose(small.soc_end, full.soc_end, atol=1e-12)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), extra=st.floats(0.0, 50.0))
def test_more_charging_never_raises_failure(seed, extra):
    rng = np.random.default_rng(seed)
    tt, draws = random_case(rng)
    base = rng.uniform(0, 30, len(tt.trip_block))
    more = base + extra * rng.random(len(tt.trip_block))
    r0 = simulate(tt, draws, ChargePlan(base), PARAMS)
    r1 = simulate(tt, draws, ChargePlan(more), PARAMS)
    assert np.all(r1.failed <= r0.failed)
    assert np.all(r1.deficit_km <= r0.deficit_km + 1e-9)
    assert np.all(r1.min_soc >= r0.min_soc - 1e-12)


def test_charge_plan_eligibility_and_energy():
    tt = make_timetable(
        [[[1.0], [1.0], [1.0]], [[1.0], [1.0]]],
        lay_duration_s=np.array([600.0, 200.0, 0.0, 600.0, 0.0]),
        lay_terminal=np.array([0, 0, -1, 1, -1]),
        running_s=np.array([1000.0, 1000.0, 1000.0, 1000.0, 1000.0]),
    )
    p = PARAMS
    oc = np.array([True, True])
    cp = charge_plan(tt, p, oc, np.array([1.0, 1.0]))
    per_s = p.charging_efficiency * p.opp_charger_kw / 3600.0
    expected = [per_s * (600 - p.charger_connect_s), 0.0, 0.0, per_s * (600 - 60), 0.0]
    np.testing.assert_allclose(cp.charge_kwh, expected)  # 200 s < 300 s minimum: not eligible
    # a 1.1 buffer adds 100 s: the 200 s layover becomes 300 s and eligible
    cp = charge_plan(tt, p, oc, np.array([1.1, 1.0]))
    assert cp.charge_kwh[1] == pytest.approx(per_s * (300 - 60))
    assert cp.charge_kwh[0] == pytest.approx(per_s * (700 - 60))
    # closed terminal 1 and no OC on block 0
    cp = charge_plan(tt, p, np.array([False, True]), np.ones(2), np.array([True, False]))
    np.testing.assert_array_equal(cp.charge_kwh, np.zeros(5))


def test_invalid_inputs_rejected():
    tt, draws, charge = hand_case()
    with pytest.raises(InputError, match="leg_kwh"):
        simulate(tt, Draws(draws.leg_kwh[:-1], draws.lay_kwh), charge, PARAMS)
    with pytest.raises(InputError, match="buffer"):
        charge_plan(tt, PARAMS, np.ones(2, bool), np.array([0.9, 1.0]))


def test_trip_starting_below_reserve_counts_its_full_distance():
    # block 0: trip 0 = [30] kWh, layover drains 60 kWh (no charger), trip 1 = legs of
    # [5, 0, 5] kWh over [1.5, 2.0, 2.5] km starts at 0.95 - 0.30 - 0.60 = 0.05 < s_min
    tt = make_timetable([[[1.0], [1.5, 2.0, 2.5]]])
    leg = np.array([[30.0], [5.0], [0.0], [5.0]], dtype=np.float32)
    lay = np.array([[60.0], [0.0]], dtype=np.float32)
    r = simulate(tt, Draws(leg, lay), ChargePlan(np.zeros(2)), PARAMS)
    # every leg of trip 1 lacks its whole distance, the zero-energy leg included
    # (literal formula: (0 - 100 (s_i - 0.15)) / eps > 0 -> clipped to 1)
    assert r.deficit_km[0, 0] == pytest.approx(1.5 + 2.0 + 2.5, abs=TOL)
    assert r.first_fail_trip[0, 0] == 1 and r.first_fail_leg[0, 0] == 1
    assert r.min_soc[0, 0] == pytest.approx(0.05 - 0.10, abs=TOL)
    ref = simulate_loop(tt, leg, lay, ChargePlan(np.zeros(2)), PARAMS)
    assert ref["deficit_km"][0, 0] == pytest.approx(6.0, abs=TOL)


@pytest.mark.parametrize("seed", [11, 12])
def test_kernel_matches_reference_in_all_three_trip_regimes(seed):
    # heavy energies and long blocks: trips entirely above, crossing and entirely below s_min
    rng = np.random.default_rng(seed)
    tt, draws = random_case(rng, n_blocks=6, max_trips=8, max_legs=6, n_scen=9, scale=9.0)
    charge = ChargePlan(rng.uniform(0, 60, len(tt.trip_block)))
    r = simulate(tt, draws, charge, PARAMS)
    ref = simulate_loop(tt, draws.leg_kwh, draws.lay_kwh, charge, PARAMS)
    # rebuild the trip-start SoC independently from the loop's leg-level walk
    starts, ends = [], []
    cap = PARAMS.battery_usable_kwh
    for b in range(len(tt.block_ids)):
        soc = np.full(draws.leg_kwh.shape[1], PARAMS.soc_max)
        for k in range(tt.block_first_trip[b], tt.block_first_trip[b] + tt.block_n_trips[b]):
            starts.append(soc.copy())
            for i in range(tt.trip_first_leg[k], tt.trip_last_leg[k] + 1):
                soc = soc - draws.leg_kwh[i].astype(float) / cap
            ends.append(soc.copy())
            if tt.lay_after_trip[k]:
                soc = np.minimum(PARAMS.soc_max,
                                 soc - draws.lay_kwh[k] / cap + charge.charge_kwh[k] / cap)  # fmt: skip
    starts, ends = np.array(starts), np.array(ends)
    s_min = PARAMS.soc_min
    assert (starts < s_min).any() and ((starts >= s_min) & (ends < s_min)).any()
    assert (ends >= s_min).any()
    for key in ("failed", "first_fail_trip", "first_fail_leg"):
        np.testing.assert_array_equal(getattr(r, key), ref[key], err_msg=key)
    for key in ("deficit_km", "min_soc", "soc_end"):
        np.testing.assert_allclose(getattr(r, key), ref[key], atol=1e-9, err_msg=key)


@pytest.mark.parametrize("seed", [4, 5, 6])
def test_failures_equal_simulate_bit_for_bit(seed):
    """The compiled failure-only recursion gives simulate()'s flags under every variant."""
    from wrbus_opt.simulate.kernel import failures
    from wrbus_opt.simulate.scoring import kernel_trip_kwh

    rng = np.random.default_rng(seed)
    tt, draws = random_case(rng, n_blocks=8, n_scen=40)
    n_k = len(tt.trip_block)
    variants = np.stack([np.zeros(n_k), rng.uniform(0, 40, n_k), np.full(n_k, 1e3)])
    trip = kernel_trip_kwh(tt, draws.leg_kwh)
    got = failures(tt, trip, draws.lay_kwh, variants, PARAMS)
    assert got.shape == (3, 8, 40)
    for v, row in enumerate(variants):
        want = simulate(tt, draws, ChargePlan(row), PARAMS).failed
        np.testing.assert_array_equal(got[v], want)
    assert got.any() and not got.all()
    assert (got[2] <= got[0]).all()  # more charging never adds a failure
    with pytest.raises(InputError):
        failures(tt, trip[:-1], draws.lay_kwh, variants, PARAMS)
