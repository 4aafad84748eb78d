"""The options of every block and how they are scored (formulations/menu.md, "Options").

Every option of a block is scored by the simulator kernel on the scenario draws of its
(heater, buffer) policy applied to every block (blocks are independent and the draws use
common random numbers, so block ``b``'s energies depend only on its own heater and buffer),
once per charging variant (no charging; charging at every eligible terminal; or, with siting,
the ``j``-th terminal subset of every block). The optimiser never re-implements the SoC
recursion: it assembles the menu from these scores (:mod:`wrbus_opt.optimise.options`). The
scoring itself -- streamed, chunked by day and block, on trip-level draws -- is
:mod:`wrbus_opt.simulate.scoring`; :func:`score_draw_fn` scores explicit draws in process
(synthetic cases, tests).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from itertools import combinations
from typing import TYPE_CHECKING, Any

import numpy as np

from wrbus_opt.simulate.kernel import charge_plan, masked_plan
from wrbus_opt.simulate.scoring import (
    SCORING_TASK_BYTES,
    PolicyScores,
    ScoringTask,
    as_trip_draws,
    chunk_tasks,
    score_trip_draws,
)

if TYPE_CHECKING:
    from wrbus_opt.energy.context import EnergyContext
    from wrbus_opt.energy.timetable import Timetable
    from wrbus_opt.parameters import Parameters
    from wrbus_opt.scenarios.spec import ScenarioSpec


DrawFn = Callable[[np.ndarray, np.ndarray], Any]
"""``draw_fn(heater (B,) bool, buffer (B,) float)`` -> draws on fixed scenarios: trip-level
(:class:`~wrbus_opt.scenarios.trip_draws.TripScenarioDraws`) or leg-level
(:class:`~wrbus_opt.scenarios.leg_draws.ScenarioDraws`)."""


@dataclass(frozen=True)
class OptionSpace:
    """Which options are enumerated per block.

    Attributes
    ----------
    buffer_levels : tuple of float
        Buffer levels [1] (default 1.0, 1.05, 1.1, 1.2).
    heater_choices : tuple of bool
    site_chargers : bool
        Options also fix the subset of the block's eligible terminals it charges at.
    max_terminal_subsets : int
        Cap on subsets per block (see :func:`terminal_subsets`).
    """

    buffer_levels: tuple[float, ...] = (1.0, 1.05, 1.1, 1.2)
    heater_choices: tuple[bool, ...] = (False, True)
    site_chargers: bool = False
    max_terminal_subsets: int = 8


def terminal_subsets(terminals: tuple[int, ...], cap: int) -> list[tuple[int, ...]]:
    """Non-empty charging subsets of a block's eligible terminals, at most ``cap``.

    All ``2^n - 1`` subsets when that fits; otherwise the full set, then every single
    terminal, then every "all but one", then pairs, in that order, until ``cap``.
    """
    terms = tuple(sorted(terminals))
    n = len(terms)
    if n == 0:
        return []
    if 2**n - 1 <= cap:
        return [c for r in range(n, 0, -1) for c in combinations(terms, r)]
    order = [terms] + [(t,) for t in terms] + list(combinations(terms, n - 1))
    order += list(combinations(terms, 2))
    out: list[tuple[int, ...]] = []
    for c in order:
        if c not in out:
            out.append(c)
        if len(out) >= cap:
            break
    return out


def option_intervals(
    tt: Timetable, b: int, buffer: float, charge_kwh: np.ndarray, terminals: tuple[int, ...]
) -> list[tuple[int, float, float]]:
    """Charger-occupancy intervals ``(terminal, start_s, end_s)`` of block ``b``'s charging
    layovers under a buffer level (chargers.md).

    The layover after trip ``k`` lasts ``duration + (buffer-1) running_k``; later trips slide
    by the extensions of the earlier layovers; the bus holds the charger the whole layover.
    """
    if not terminals:  # the option does not charge: no occupancy
        return []
    k0, n_k = int(tt.block_first_trip[b]), int(tt.block_n_trips[b])
    out: list[tuple[int, float, float]] = []
    shift = 0.0
    ext = tt.layover_extension_s(buffer, slice(k0, k0 + n_k))
    for k in range(k0, k0 + n_k):
        extra = float(ext[k - k0])
        t = int(tt.lay_terminal[k])
        if charge_kwh[k] > 0 and t in terminals:
            start = float(tt.lay_start_s[k]) + shift
            out.append((t, start, start + float(tt.lay_duration_s[k]) + extra))
        shift += extra
    return out


@dataclass(frozen=True)
class MenuLayout:
    """Which options exist and which kernel run scores each (no scenario data).

    Attributes
    ----------
    policies : tuple of (bool, float)
        ``(heater, buffer)`` pairs, each applied to every block in one draw.
    charge_kwh : tuple of numpy.ndarray
        Per policy ``(V, K)`` float64 [kWh]: row 0 no charging, row ``1 + j`` the ``j``-th
        terminal subset of every block (:func:`masked_plan`).
    option_block, option_policy, option_variant : numpy.ndarray
        ``(N,)`` int: block, policy and charging variant (row of ``charge_kwh``) of option
        ``o``; options sorted by (block, OC, heater, buffer, terminals).
    opportunity_charging, heater : numpy.ndarray
        ``(N,)`` bool.
    buffer : numpy.ndarray
        ``(N,)`` float [1].
    option_terminals : tuple of tuple of int
    option_intervals : tuple of list of (int, float, float)
        Charger-occupancy intervals of each option (:func:`option_intervals`).
    """

    policies: tuple[tuple[bool, float], ...]
    charge_kwh: tuple[np.ndarray, ...]
    option_block: np.ndarray
    option_policy: np.ndarray
    option_variant: np.ndarray
    opportunity_charging: np.ndarray
    heater: np.ndarray
    buffer: np.ndarray
    option_terminals: tuple[tuple[int, ...], ...]
    option_intervals: tuple[list[tuple[int, float, float]], ...]

    @property
    def n_options(self) -> int:
        return len(self.option_block)


def menu_layout(
    tt: Timetable, params: Parameters, space: OptionSpace = OptionSpace()
) -> MenuLayout:
    """Enumerate every block's options (menu.md, "Options") and their scoring runs."""
    n_b = len(tt.block_ids)
    first_trip = np.asarray(tt.block_first_trip)
    n_trips = np.asarray(tt.block_n_trips)
    ones, zeros = np.ones(n_b, bool), np.zeros(n_b, bool)
    # eligible terminals per block: any layover the kernel would charge at the largest buffer
    full = charge_plan(tt, params, ones, np.full(n_b, max(space.buffer_levels)))
    elig = [
        tuple(sorted({int(tt.lay_terminal[k]) for k in range(first_trip[b], first_trip[b] + n_trips[b])
                      if full.charge_kwh[k] > 0}))
        for b in range(n_b)
    ]  # fmt: skip
    if space.site_chargers:
        subsets = [terminal_subsets(e, space.max_terminal_subsets) for e in elig]
    else:
        subsets = [[e] if e else [] for e in elig]
    n_sub = max((len(s) for s in subsets), default=0)
    policies: list[tuple[bool, float]] = []
    charges: list[np.ndarray] = []
    rows: list[tuple] = []
    for heater in space.heater_choices:
        for buf in space.buffer_levels:
            p = len(policies)
            policies.append((bool(heater), float(buf)))
            bv = np.full(n_b, float(buf))
            plan_oc = charge_plan(tt, params, ones, bv)
            variants = [charge_plan(tt, params, zeros, bv)] + [
                masked_plan(tt, plan_oc, [s[j] if j < len(s) else None for s in subsets])
                for j in range(n_sub)
            ]
            charges.append(np.stack([v.charge_kwh for v in variants]))
            for v, plan in enumerate(variants):
                j = v - 1
                for b in range(n_b):
                    if j >= 0 and j >= len(subsets[b]):
                        continue
                    ts = () if j < 0 else subsets[b][j]
                    iv = option_intervals(tt, b, float(buf), plan.charge_kwh, ts)
                    rows.append((b, j >= 0, bool(heater), float(buf), ts, p, v, iv))
    rows.sort(key=lambda r: r[:5])
    return MenuLayout(
        policies=tuple(policies),
        charge_kwh=tuple(charges),
        option_block=np.array([r[0] for r in rows], dtype=np.int64),
        option_policy=np.array([r[5] for r in rows], dtype=np.int64),
        option_variant=np.array([r[6] for r in rows], dtype=np.int64),
        opportunity_charging=np.array([r[1] for r in rows], dtype=bool),
        heater=np.array([r[2] for r in rows], dtype=bool),
        buffer=np.array([r[3] for r in rows], dtype=float),
        option_terminals=tuple(tuple(r[4]) for r in rows),
        option_intervals=tuple(r[7] for r in rows),
    )


def score_draw_fn(
    tt: Timetable,
    draw_fn: DrawFn,
    params: Parameters,
    layout: MenuLayout,
    keep_energies: bool = True,
) -> PolicyScores:
    """Scores from a ``draw_fn`` on fixed scenarios (in process; synthetic cases, tests)."""
    n_b = len(tt.block_ids)
    fail, fuel, trip, lay = {}, {}, {}, {}
    n_s = 0
    for i, (h, buf) in enumerate(layout.policies):
        tds = as_trip_draws(tt, draw_fn(np.full(n_b, h), np.full(n_b, float(buf))))
        fail[(h, buf)], fuel[(h, buf)] = score_trip_draws(tt, tds, layout.charge_kwh[i], params)
        if keep_energies:
            trip[(h, buf)] = tds.leg_kwh
            lay[(h, buf)] = np.asarray(tds.lay_kwh, dtype=np.float64)
        n_s = fail[(h, buf)].shape[2]
    return PolicyScores(n_s, fail, fuel, trip if keep_energies else None,
                        lay if keep_energies else None)  # fmt: skip


def option_fail(layout: MenuLayout, scores: PolicyScores) -> np.ndarray:
    """``(N, S)`` bool failure row of every option (its block under its policy and variant)."""
    out = np.empty((layout.n_options, scores.n_scenarios), dtype=bool)
    for o in range(layout.n_options):
        key = layout.policies[layout.option_policy[o]]
        out[o] = scores.fail[key][layout.option_variant[o], layout.option_block[o]]
    return out


def scoring_tasks(
    ctx: EnergyContext,
    spec: ScenarioSpec,
    layout: MenuLayout,
    policies: list[int] | None = None,
    keep_energies: bool = False,
    task_bytes: int = SCORING_TASK_BYTES,
    keep_fuel: bool = True,
) -> list[ScoringTask]:
    """:func:`~wrbus_opt.simulate.scoring.chunk_tasks` of the ``policies`` of ``layout``
    (indices into ``layout.policies``; default all) and their charging variants."""
    pol = range(len(layout.policies)) if policies is None else list(policies)
    return chunk_tasks(
        ctx, spec, [layout.policies[p] for p in pol], [layout.charge_kwh[p] for p in pol],
        keep_energies, task_bytes, keep_fuel,
    )  # fmt: skip
