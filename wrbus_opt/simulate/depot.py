"""Depot charging: the SoC a block leaves the depot at (formulations/simulator.md, "Depot").

A bus charges at the depot between its pull-in and its next pull-out. The window is the
catalogue's ``depot_window_h`` (the overnight charging time an agency plans with), and never
more than the day left over by the block: ``24 h - span`` (pull-out to pull-in). Assuming the
bus came back at the reserve ``s_min`` (the worst a feasible day leaves it), it leaves at

    s0_b = min(s_max, s_min + eta_c P_depot window_b / C_bat)

with ``P_depot = depot_charger_kw`` and ``eta_c = charging_efficiency``. With the catalogue's
150 kW and 8 h every block of the shipped instances leaves at ``s_max`` (their longest block
spans 21.0 h: 3 h at 150 kW refill 410 kWh); a smaller depot charger, a shorter window or a
longer block starts the day lower.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from wrbus_opt.parameters import Parameters

DAY_H = 24.0


def depot_window_h(block_span_s: np.ndarray, params: Parameters) -> np.ndarray:
    """``(B,)`` [h] depot charging window of each block: ``min(depot_window_h, 24 - span)``."""
    left_h = np.maximum(DAY_H - np.asarray(block_span_s, dtype=float) / 3600.0, 0.0)
    return np.minimum(float(params.depot_window_h), left_h)


def depot_start_soc(block_span_s: np.ndarray, params: Parameters) -> np.ndarray:
    """``(B,)`` [1] SoC each block leaves the depot at (module docstring)."""
    refill = (float(params.charging_efficiency) * float(params.depot_charger_kw)
              * depot_window_h(block_span_s, params) / float(params.battery_usable_kwh))  # fmt: skip
    return np.minimum(float(params.soc_max), float(params.soc_min) + refill)
