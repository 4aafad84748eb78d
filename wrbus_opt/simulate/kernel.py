"""Vectorised Monte Carlo block-feasibility kernel (SoC recursion over blocks x scenarios).

The kernel is pure NumPy on the arrays of a :class:`~wrbus_opt.energy.physics.legs.Timetable`
(it reads only its fields) and of a :class:`~wrbus_opt.scenarios.leg_draws.ScenarioDraws`:

1. per-trip energy ``E_k^(s) = sum_{i in k} E_i^(s)``: groups of :data:`KERNEL_TRIP_BLOCK`
   trips are widened to float64 (cache-resident) and summed with :func:`numpy.add.reduceat`;
2. a loop over trip *position* ``p = 0 .. max trips per block - 1`` on ``(B, S)`` arrays: after
   trip ``p`` the SoC drops by ``E/C`` and is tested against ``s_min``; in the layover after it
   the SoC becomes ``min(s_max, s - E_lay/C + E_chg/C)`` (paper eq. soc);
3. deficit kilometres (paper eq. deficit) by trip regime: a trip that ends at or above
   ``s_min`` contributes nothing, a trip that starts below it contributes its whole distance,
   and only the ``(trip, scenario)`` pairs that cross ``s_min`` are expanded to leg level
   (sparse gather, within-trip float64 cumulative sums); see :func:`~wrbus_opt.simulate.kernel_deficit.deficit`.

Exactness of the failure test: no charging happens inside a trip and every leg energy is
``>= 0``, so within a trip the SoC is non-increasing and its minimum over the trip's legs is
the SoC at the trip's end. A layover's end SoC is ``>=`` the next trip's end SoC (that trip's
energy is ``>= 0``), so testing trip ends only is exactly ``min_i s_i < s_min`` (eq. fail_prob).

Precision: the leg draws are float32 (memory); trip sums are accumulated in float64 (no
float32 round-off growth over long trips; no float64 copy of the whole ``(L, S)`` input is
made); the SoC recursion, the within-trip cumulative sums of the deficit and all outputs are
float64. Results agree with the per-leg reference :func:`~wrbus_opt.simulate.kernel_reference.simulate_loop` (failure flags and
first failing trip/leg exactly, SoC and deficit to ~1e-12) except at exact float ties.

Module layout: this module holds the plan and result types, the chunking and :func:`simulate`
(the SoC recursion); the trip sums and the compiled failure flags are in
:mod:`wrbus_opt.simulate.kernel_failures`, the deficit pass in
:mod:`wrbus_opt.simulate.kernel_deficit` and the per-leg reference in
:mod:`wrbus_opt.simulate.kernel_reference`. :func:`failures`, :func:`trip_sums`,
:data:`KERNEL_TRIP_BLOCK`, :data:`EPS_KWH` and :data:`DEFICIT_CHUNK_ELEMENTS` are re-exported
here (the kernel's public API).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from wrbus_opt.errors import InputError
from wrbus_opt.simulate.depot import depot_start_soc
from wrbus_opt.simulate.kernel_deficit import DEFICIT_CHUNK_ELEMENTS, EPS_KWH, deficit
from wrbus_opt.simulate.kernel_failures import KERNEL_TRIP_BLOCK, failures, trip_sums

if TYPE_CHECKING:
    from wrbus_opt.energy.timetable import Timetable
    from wrbus_opt.parameters import Parameters
    from wrbus_opt.simulate.trip_view import TripTimetable

__all__ = [
    "CHUNK_BYTES",
    "DEFICIT_CHUNK_ELEMENTS",
    "EPS_KWH",
    "KERNEL_TRIP_BLOCK",
    "ChargePlan",
    "SimResult",
    "charge_plan",
    "contiguous_chunks",
    "failures",
    "fuel_by_block",
    "masked_plan",
    "simulate",
    "trip_sums",
]


CHUNK_BYTES = 64 * 2**20
"""Target size of the float64 temporaries of one block chunk (``legs_in_chunk * S * 8``)."""


@dataclass(frozen=True)
class ChargePlan:
    """Energy a charger can put into the battery during each layover.

    Attributes
    ----------
    charge_kwh : numpy.ndarray
        ``(K,)`` float64 [kWh], energy available in the layover after trip ``k`` (0 where the
        layover is not eligible or none follows trip ``k``).
    """

    charge_kwh: np.ndarray


@dataclass(frozen=True)
class SimResult:
    """Outcome of one kernel run over blocks x scenarios.

    Attributes
    ----------
    failed : numpy.ndarray
        ``(B, S)`` bool, the block's SoC fell below ``s_min`` somewhere (eq. fail_prob).
    first_fail_trip : numpy.ndarray
        ``(B, S)`` int, position (0-based ``trip_seq`` order) of the first trip that ends below
        ``s_min``; -1 where the block did not fail.
    first_fail_leg : numpy.ndarray
        ``(B, S)`` int, global leg index of the first leg that ends below ``s_min``; -1 if none.
    deficit_km : numpy.ndarray
        ``(B, S)`` float64 [km], paper eq. deficit with each leg clipped at its own distance.
    min_soc, soc_end : numpy.ndarray
        ``(B, S)`` float64 [1], minimum SoC over all legs and SoC at the end of the block.
    charged_kwh : numpy.ndarray
        ``(B, S)`` float64 [kWh], energy actually put into the battery (after the s_max cap).
    energy_kwh : numpy.ndarray
        ``(B, S)`` float64 [kWh], drawn electric energy of the block (legs + layovers).
    fuel_l : numpy.ndarray
        ``(B, S)`` float64 [L], heater fuel (from the draws; zeros when they carry none).
    """

    failed: np.ndarray
    first_fail_trip: np.ndarray
    first_fail_leg: np.ndarray
    deficit_km: np.ndarray
    min_soc: np.ndarray
    soc_end: np.ndarray
    charged_kwh: np.ndarray
    energy_kwh: np.ndarray
    fuel_l: np.ndarray

    @property
    def failure_probability(self) -> np.ndarray:
        """``(B,)`` share of scenarios in which each block fails (p_hat_b of eq. fail_prob)."""
        return self.failed.mean(axis=1)


def charge_plan(
    tt: Timetable,
    params: Parameters,
    opportunity_charging: np.ndarray,
    buffer: np.ndarray,
    terminal_open: np.ndarray | None = None,
) -> ChargePlan:
    """Charger energy per layover for a per-block opportunity-charging and buffer choice.

    Parameters
    ----------
    tt : Timetable
        The timetable (``lay_*``, ``trip_block``, ``trip_running_s``).
    params : Parameters
        Uses ``opp_charger_kw`` [kW], ``charging_efficiency`` [1], ``charger_connect_s`` [s]
        and ``min_chargeable_layover_s`` [s].
    opportunity_charging : numpy.ndarray
        ``(B,)`` bool, block may charge at open terminals.
    buffer : numpy.ndarray
        ``(B,)`` float >= 1 [1], layover after trip ``k`` lengthened by
        ``(buffer - 1) * trip_running_s[k]``.
    terminal_open : numpy.ndarray or None
        ``(T,)`` bool, terminal has a charger; None = every terminal has one.

    Returns
    -------
    ChargePlan

    Notes
    -----
    A layover is eligible when it exists, its block charges, its terminal is open and its
    buffered duration ``l`` is at least ``min_chargeable_layover_s``; then
    ``E_chg = eta_c * P_chg * (l - charger_connect_s) / 3600`` (numerator of eq. soc, with the
    connect time lost), else 0.
    """
    n_blocks = len(tt.block_ids)
    oc = np.asarray(opportunity_charging, dtype=bool)
    buf = np.asarray(buffer, dtype=np.float64)
    if oc.shape != (n_blocks,) or buf.shape != (n_blocks,):
        raise InputError(
            "charge_plan", "opportunity_charging/buffer", f"expected shape ({n_blocks},) each"
        )
    if not np.all(buf >= 1.0):
        raise InputError("charge_plan", "buffer", "every buffer must be >= 1")
    trip_block = np.asarray(tt.trip_block)
    duration_s = tt.buffered_layover_s(buf)
    term = np.asarray(tt.lay_terminal)
    has_lay = np.asarray(tt.lay_after_trip, dtype=bool) & (term >= 0)
    if terminal_open is None:
        open_ok = has_lay
    else:
        topen = np.asarray(terminal_open, dtype=bool)
        if topen.shape != (len(tt.terminal_ids),):
            raise InputError(
                "charge_plan", "terminal_open", f"expected shape ({len(tt.terminal_ids)},)"
            )
        open_ok = has_lay & topen[np.where(term >= 0, term, 0)]
    eligible = open_ok & oc[trip_block] & (duration_s >= float(params.min_chargeable_layover_s))
    usable_s = np.maximum(0.0, duration_s - float(params.charger_connect_s))
    kwh = float(params.charging_efficiency) * float(params.opp_charger_kw) * usable_s / 3600.0
    return ChargePlan(charge_kwh=np.where(eligible, kwh, 0.0))


def masked_plan(
    tt: Timetable, plan: ChargePlan, block_terminals: list[tuple[int, ...] | None]
) -> ChargePlan:
    """The kernel's plan with each block's layovers outside its terminal subset zeroed
    (``None``: the block does not charge)."""
    term = np.asarray(tt.lay_terminal, dtype=np.int64)
    trip_block = np.asarray(tt.trip_block, dtype=np.int64)
    width = int(max(term.max(initial=0), max((max(ts) for ts in block_terminals if ts),
                                             default=0))) + 2  # fmt: skip
    allowed = np.array([b * width + t for b, ts in enumerate(block_terminals) if ts for t in ts],
                       dtype=np.int64)  # fmt: skip
    keep = (term >= 0) & np.isin(trip_block * width + term, allowed)
    return ChargePlan(charge_kwh=np.where(keep, plan.charge_kwh, 0.0))


def contiguous_chunks(sizes: np.ndarray, per_chunk: int) -> list[tuple[int, int]]:
    """Greedy ranges ``(b0, b1)`` of consecutive items whose ``sizes`` sum to at most
    ``per_chunk`` (an item larger than that gets a range of its own)."""
    chunks: list[tuple[int, int]] = []
    start, acc = 0, 0
    for b, n in enumerate(np.asarray(sizes, dtype=np.int64)):
        if acc and acc + int(n) > per_chunk:
            chunks.append((start, b))
            start, acc = b, 0
        acc += int(n)
    if start < len(sizes):
        chunks.append((start, len(sizes)))
    return chunks


def _block_chunks(
    tt: Timetable | TripTimetable, n_scen: int, chunk_bytes: int
) -> list[tuple[int, int]]:
    """Contiguous block ranges whose legs x scenarios float64 stay below ``chunk_bytes``."""
    n_blocks = len(tt.block_ids)
    first_trip = np.asarray(tt.block_first_trip)
    n_trips = np.asarray(tt.block_n_trips)
    first_leg = np.asarray(tt.trip_first_leg)
    last_leg = np.asarray(tt.trip_last_leg)
    legs_per_block = np.zeros(n_blocks, dtype=np.int64)
    has = n_trips > 0
    legs_per_block[has] = (
        last_leg[first_trip[has] + n_trips[has] - 1] - first_leg[first_trip[has]] + 1
    )
    return contiguous_chunks(legs_per_block, max(1, chunk_bytes // (8 * max(n_scen, 1))))


def _check_inputs(tt: Timetable | TripTimetable, draws: Any, charge: ChargePlan) -> None:
    n_legs, n_trips = len(tt.leg_block), len(tt.trip_block)
    leg_kwh, lay_kwh = draws.leg_kwh, draws.lay_kwh
    if leg_kwh.ndim != 2 or leg_kwh.shape[0] != n_legs:
        raise InputError("simulate", "draws.leg_kwh", f"expected shape ({n_legs}, S)")
    if lay_kwh.shape != (n_trips, leg_kwh.shape[1]):
        raise InputError("simulate", "draws.lay_kwh", f"expected shape ({n_trips}, S)")
    if np.shape(charge.charge_kwh) != (n_trips,):
        raise InputError("simulate", "charge.charge_kwh", f"expected shape ({n_trips},)")
    first, last = np.asarray(tt.trip_first_leg), np.asarray(tt.trip_last_leg)
    contiguous = (
        n_trips > 0
        and first[0] == 0
        and last[-1] == n_legs - 1
        and np.all(first[1:] == last[:-1] + 1)
        and np.all(last >= first)
    )
    if not contiguous:
        raise InputError("simulate", "timetable", "trips must cover the legs contiguously")
    if np.any(np.asarray(tt.block_n_trips) < 1):
        raise InputError("simulate", "timetable", "every block needs at least one trip")


def fuel_by_block(draws: Any, n_blocks: int, n_scen: int) -> np.ndarray:
    """Per-block fuel ``(B, S)`` from the draws' leg and layover fuel (zeros if absent)."""
    fuel = np.zeros((n_blocks, n_scen))
    for name in ("leg_fuel_l", "lay_fuel_l"):
        arr = getattr(draws, name, None)
        if arr is not None and np.shape(arr) == (n_blocks, n_scen):
            fuel += arr
    return fuel


def simulate(
    tt: Timetable | TripTimetable, draws: Any, charge: ChargePlan, params: Parameters
) -> SimResult:
    """Run the SoC recursion of every block under every scenario.

    Parameters
    ----------
    tt : Timetable
        Timetable arrays (``leg_*``, ``trip_*``, ``block_*``, ``lay_after_trip``).
    draws : ScenarioDraws
        ``leg_kwh`` ``(L, S)`` and ``lay_kwh`` ``(K, S)`` [kWh] drawn energies (``>= 0``);
        ``leg_fuel_l``/``lay_fuel_l`` ``(B, S)`` [L] are passed through when present.
    charge : ChargePlan
        ``(K,)`` [kWh] charger energy per layover.
    params : Parameters
        ``battery_usable_kwh`` [kWh], ``soc_max``, ``soc_min`` [1].

    Returns
    -------
    SimResult

    Notes
    -----
    Paper eqs. soc, fail_prob and deficit; see the module docstring for the exactness of the
    trip-end failure test. Deficit per leg ``i`` with start SoC ``s_i``:
    ``d_i * clip((E_i - C (s_i - s_min)) / max(E_i, eps), 0, 1)`` -- the clip at ``d_i`` is a
    documented deviation (the literal formula can exceed the leg's distance once
    ``s_i < s_min``). After a failure the recursion continues (the bus is assumed to finish
    the block below reserve), so later legs count their full distance until a charge lifts
    the SoC back above ``s_min``.
    """
    _check_inputs(tt, draws, charge)
    n_blocks = len(tt.block_ids)
    n_scen = draws.leg_kwh.shape[1]
    cap = float(params.battery_usable_kwh)
    s_max, s_min = float(params.soc_max), float(params.soc_min)
    s0 = depot_start_soc(tt.block_span_s, params)  # (B,): s_max unless the depot window is short
    out = {
        "failed": np.zeros((n_blocks, n_scen), dtype=bool),
        "first_fail_trip": np.full((n_blocks, n_scen), -1, dtype=np.int64),
        "first_fail_leg": np.full((n_blocks, n_scen), -1, dtype=np.int64),
        "deficit_km": np.zeros((n_blocks, n_scen)),
        "min_soc": np.repeat(s0[:, None], n_scen, axis=1),
        "soc_end": np.zeros((n_blocks, n_scen)),
        "charged_kwh": np.zeros((n_blocks, n_scen)),
        "energy_kwh": np.zeros((n_blocks, n_scen)),
    }
    first_trip = np.asarray(tt.block_first_trip, dtype=np.int64)
    n_trips = np.asarray(tt.block_n_trips, dtype=np.int64)
    first_leg = np.asarray(tt.trip_first_leg, dtype=np.int64)
    last_leg = np.asarray(tt.trip_last_leg, dtype=np.int64)
    has_lay = np.asarray(tt.lay_after_trip, dtype=bool)
    chg = np.asarray(charge.charge_kwh, dtype=np.float64)
    trip_km = np.add.reduceat(np.asarray(tt.leg_distance_km, dtype=np.float64), first_leg)
    for b0, b1 in _block_chunks(tt, n_scen, CHUNK_BYTES):
        k0 = int(first_trip[b0])
        k1 = int(first_trip[b1 - 1] + n_trips[b1 - 1])
        trip_kwh = trip_sums(draws.leg_kwh, first_leg, last_leg, k0, k1)
        lay_kwh = np.asarray(draws.lay_kwh[k0:k1], dtype=np.float64)
        soc_start, soc_after = _soc_recursion(
            first_trip[b0:b1] - k0, n_trips[b0:b1], trip_kwh, lay_kwh, chg[k0:k1],
            has_lay[k0:k1], cap, s_max, s_min, {k: v[b0:b1] for k, v in out.items()}, s0[b0:b1],
        )  # fmt: skip
        deficit(
            tt, draws.leg_kwh, soc_start, soc_after, k0, cap, s_min, trip_km,
            out["deficit_km"], out["first_fail_trip"], out["first_fail_leg"],
        )  # fmt: skip
    return SimResult(**out, fuel_l=fuel_by_block(draws, n_blocks, n_scen))


def _soc_recursion(
    first_trip: np.ndarray,
    n_trips: np.ndarray,
    trip_kwh: np.ndarray,
    lay_kwh: np.ndarray,
    chg: np.ndarray,
    has_lay: np.ndarray,
    cap: float,
    s_max: float,
    s_min: float,
    out: dict[str, np.ndarray],
    s_start: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Loop over trip position for one block chunk; fill ``out`` views in place.

    Returns the SoC at the start and at the end of every trip of the chunk, ``(Kc, S)``.
    """
    n_scen = trip_kwh.shape[1]
    soc_start = np.empty_like(trip_kwh)
    soc_after = np.empty_like(trip_kwh)
    soc = np.repeat(np.asarray(s_start, dtype=np.float64)[:, None], n_scen, axis=1)
    for p in range(int(n_trips.max())):
        act = np.nonzero(n_trips > p)[0]
        k = first_trip[act] + p
        s = soc[act]
        soc_start[k] = s
        s = s - trip_kwh[k] / cap
        soc_after[k] = s
        out["energy_kwh"][act] += trip_kwh[k]
        below = s < s_min
        new_fail = below & ~out["failed"][act]
        ff = out["first_fail_trip"][act]
        ff[new_fail] = p
        out["first_fail_trip"][act] = ff
        out["failed"][act] |= below
        out["min_soc"][act] = np.minimum(out["min_soc"][act], s)
        lay = has_lay[k]
        if lay.any():
            kl = k[lay]
            drained = s[lay] - lay_kwh[kl] / cap
            charged = np.minimum(s_max, drained + chg[kl][:, None] / cap)
            out["charged_kwh"][act[lay]] += np.maximum(charged - drained, 0.0) * cap
            out["energy_kwh"][act[lay]] += lay_kwh[kl]
            s[lay] = charged
        soc[act] = s
        last = n_trips[act] == p + 1
        out["soc_end"][act[last]] = soc[act[last]]
    return soc_start, soc_after
