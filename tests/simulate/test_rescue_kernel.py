"""The spare-bus rescue kernel (formulations/spares.md, "Rescue candidates") against a
re-implementation of its definition, on the tiny two-block timetable with random draws."""

from __future__ import annotations

import numpy as np
import pytest

from wrbus_opt.energy.timetable import timetable_from_instance
from wrbus_opt.instance import load_instance
from wrbus_opt.simulate.depot import depot_start_soc
from wrbus_opt.simulate.kernel_failures import failures, first_failures
from wrbus_opt.simulate.rescue_kernel import rescue_rows
from wrbus_opt.simulate.spare_dispatch import swap_times


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    from tiny_instance import write_tiny_instance

    folder = write_tiny_instance(tmp_path_factory.mktemp("inst") / "tiny",
                                 battery_usable_kwh=22.0, spare_swap_s=1500.0)  # fmt: skip
    inst = load_instance(folder)
    return timetable_from_instance(inst), inst.params


def reference_rows(tt, trip, lay, chg, sp_trip, sp_lay, buffer, p):
    """From the definition: SoC recursion per (v, b, s); first trip below s_min; per location
    the latest layover before it lasting >= spare_swap_s; the spare (depot start SoC, no
    charging) runs that layover and the rest of the block without a trip below s_min."""
    cap, s_min, s_max = p.battery_usable_kwh, p.soc_min, p.soc_max
    s0 = depot_start_soc(tt.block_span_s, p)
    dur = tt.buffered_layover_s(buffer)
    out = []
    for v in range(chg.shape[0]):
        for b in range(len(tt.block_ids)):
            k0, n = int(tt.block_first_trip[b]), int(tt.block_n_trips[b])
            for s in range(trip.shape[1]):
                soc, first = s0[b], None
                for k in range(k0, k0 + n):
                    soc -= trip[k, s] / cap
                    if soc < s_min and first is None:
                        first = k
                    if tt.lay_after_trip[k]:
                        soc = min(s_max, soc - lay[k, s] / cap + chg[v, k] / cap)
                if first is None:
                    continue
                seen = set()
                for k in range(first - 1, k0 - 1, -1):
                    t = int(tt.lay_terminal[k])
                    if not tt.lay_after_trip[k] or dur[k] < p.spare_swap_s or t in seen:
                        continue
                    seen.add(t)
                    x, ok = s0[b] - sp_lay[k, s] / cap, True
                    for j in range(k + 1, k0 + n):
                        x -= sp_trip[j, s] / cap
                        if x < s_min:
                            ok = False
                            break
                        if tt.lay_after_trip[j]:
                            x -= sp_lay[j, s] / cap
                    if ok:
                        out.append((v, b, s, k))
    return sorted(out)


@pytest.mark.parametrize("seed", range(5))
def test_rescue_rows_follow_the_definition(tiny, seed):
    tt, p = tiny
    rng = np.random.default_rng(seed)
    n_k, n_s = len(tt.trip_block), 200
    trip = rng.uniform(2.0, 9.0, (n_k, n_s))
    lay = rng.uniform(0.0, 2.0, (n_k, n_s))
    sp_trip = trip * rng.uniform(0.6, 1.1, (n_k, n_s))
    sp_lay = lay * 0.5
    chg = np.stack([np.zeros(n_k), np.full(n_k, 3.0)])
    buffer = np.array([1.0, 1.2])
    first = first_failures(tt, trip, lay, chg, p)
    assert np.array_equal(first >= 0, failures(tt, trip, lay, chg, p))
    r = rescue_rows(tt, trip, lay, chg, sp_trip, sp_lay, buffer, p)
    got = sorted(zip(r.variant.tolist(), r.block.tolist(), r.scenario.tolist(), r.trip.tolist(),
                     strict=True))  # fmt: skip
    want = reference_rows(tt, trip, lay, chg, sp_trip, sp_lay, buffer, p)
    assert got == want
    rescued = {w[:3] for w in want}
    assert 0 < len(rescued) < int((first > 0).sum())  # some rescued, some refused


def test_a_spare_too_weak_to_finish_is_refused(tiny):
    tt, p = tiny
    n_k = len(tt.trip_block)
    usable = (depot_start_soc(tt.block_span_s, p)[1] - p.soc_min) * p.battery_usable_kwh
    # block B (trips 2, 3, 4): the bus fails on its last trip (cumulative 19 kWh > usable)
    assert 10.0 < usable < 19.0
    trip = np.array([1.0, 1.0, 5.0, 5.0, 9.0])[:, None]
    lay = np.zeros((n_k, 1))
    chg = np.zeros((1, n_k))
    buf = np.ones(2)
    assert first_failures(tt, trip, lay, chg, p)[0, 1, 0] == 2
    weak = trip * 0 + np.array([0.0, 0.0, 0.0, 0.0, usable + 0.1])[:, None]
    fine = trip * 0 + np.array([0.0, 0.0, 0.0, 0.0, usable - 0.1])[:, None]
    assert len(rescue_rows(tt, trip, lay, chg, weak, lay, buf, p)) == 0
    r = rescue_rows(tt, trip, lay, chg, fine, lay, buf, p)
    # the latest layover before the failing trip: after trip 3 (terminal T0); the one after
    # trip 2 is at T1 (another location): both are candidates
    assert sorted(r.trip.tolist()) == [2, 3]
    start, end = swap_times(tt, r.block, r.trip, buf)
    assert np.all(end > start)


def test_swap_times_follow_the_buffer(tiny):
    tt, _ = tiny
    b, k = np.array([1]), np.array([3])
    s1, e1 = swap_times(tt, b, k, np.array([1.0, 1.0]))
    s2, e2 = swap_times(tt, b, k, np.array([1.0, 1.1]))
    run = tt.trip_running_s
    assert s2[0] - s1[0] == pytest.approx(0.1 * run[2])  # one earlier layover extended
    assert e2[0] - e1[0] == pytest.approx(0.1 * (run[2] + run[3]))
