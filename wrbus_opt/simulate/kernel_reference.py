"""Plain per-leg Python reference of the block-feasibility kernel
(:func:`~wrbus_opt.simulate.kernel.simulate`): eqs. soc, fail_prob and deficit applied literally
at leg level, for tests and the kernel benchmark (``bench/bench_kernel.py``).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from wrbus_opt.simulate.depot import depot_start_soc
from wrbus_opt.simulate.kernel import ChargePlan
from wrbus_opt.simulate.kernel_deficit import EPS_KWH

if TYPE_CHECKING:
    from wrbus_opt.energy.timetable import Timetable
    from wrbus_opt.parameters import Parameters
    from wrbus_opt.simulate.trip_view import TripTimetable


def simulate_loop(
    tt: Timetable | TripTimetable,
    leg_kwh: np.ndarray,
    lay_kwh: np.ndarray,
    charge: ChargePlan,
    params: Parameters,
    blocks: range | None = None,
    scenarios: range | None = None,
) -> dict[str, np.ndarray]:
    """Plain per-leg Python reference of :func:`simulate` (slow; for tests and the benchmark).

    Walks every leg of every block for every scenario, applying eqs. soc, fail_prob and
    deficit literally at leg level (no trip-end shortcut). Returns ``failed``,
    ``first_fail_trip``, ``first_fail_leg``, ``deficit_km``, ``min_soc``, ``soc_end``
    ``(len(blocks), len(scenarios))`` arrays.
    """
    blocks = range(len(tt.block_ids)) if blocks is None else blocks
    scenarios = range(leg_kwh.shape[1]) if scenarios is None else scenarios
    cap = float(params.battery_usable_kwh)
    s_max, s_min = float(params.soc_max), float(params.soc_min)
    shape = (len(blocks), len(scenarios))
    res = {
        "failed": np.zeros(shape, dtype=bool),
        "first_fail_trip": np.full(shape, -1, dtype=np.int64),
        "first_fail_leg": np.full(shape, -1, dtype=np.int64),
        "deficit_km": np.zeros(shape),
        "min_soc": np.zeros(shape),
        "soc_end": np.zeros(shape),
    }
    chg = [float(x) for x in charge.charge_kwh]
    dist = [float(x) for x in tt.leg_distance_km]
    start = depot_start_soc(tt.block_span_s, params)
    for bi, b in enumerate(blocks):
        k_first, n_k = int(tt.block_first_trip[b]), int(tt.block_n_trips[b])
        for si, s_col in enumerate(scenarios):
            s0 = float(start[b])
            soc, low, deficit, ff_trip, ff_leg = s0, s0, 0.0, -1, -1
            for p in range(n_k):
                k = k_first + p
                for i in range(int(tt.trip_first_leg[k]), int(tt.trip_last_leg[k]) + 1):
                    e = float(leg_kwh[i, s_col])
                    frac = (e - cap * (soc - s_min)) / max(e, EPS_KWH)
                    deficit += dist[i] * min(1.0, max(0.0, frac))
                    soc -= e / cap
                    low = min(low, soc)
                    if soc < s_min and ff_trip < 0:
                        ff_trip, ff_leg = p, i
                if tt.lay_after_trip[k]:
                    soc = min(s_max, soc - float(lay_kwh[k, s_col]) / cap + chg[k] / cap)
            res["failed"][bi, si] = ff_trip >= 0
            res["first_fail_trip"][bi, si] = ff_trip
            res["first_fail_leg"][bi, si] = ff_leg
            res["deficit_km"][bi, si] = deficit
            res["min_soc"][bi, si] = low
            res["soc_end"][bi, si] = soc
    return res
