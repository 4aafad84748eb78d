"""Random numbers of the leg-level draws (:mod:`wrbus_opt.scenarios.leg_draws`).

Scenario ``(day, r)`` reads its own stream ``default_rng(draw_seed(seed, day, r))``
(:mod:`wrbus_opt.scenarios.spec`) in a fixed order: offset normal, member uniform
(:func:`~wrbus_opt.scenarios.spec.realisation_numbers`), ``L`` cabin normals, ``L`` traction
normals, ``K`` layover normals (float32). :func:`scenario_noise` generates them for a whole
spec (threaded by draw; identical whatever the threads) and :func:`spec_noise` keeps one such
set between calls (common random numbers for every policy at no cost).
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from datetime import date

import numpy as np

from wrbus_opt.errors import InputError
from wrbus_opt.scenarios.spec import ScenarioSpec, draw_seed, realisation_numbers


@dataclass(frozen=True, eq=False)
class ScenarioNormals:
    """The policy-independent random numbers of one scenario ``(day, r)``."""

    offset_z: float
    member_u: float
    leg_z: np.ndarray  # (L,) float32, cabin noise
    leg_y: np.ndarray  # (L,) float32, traction noise
    lay_z: np.ndarray  # (K,) float32, layover noise


def scenario_normals(seed: int, day: date, draw: int, n_legs: int, n_trips: int) -> ScenarioNormals:
    """Random numbers of scenario ``(day, draw)``; depend only on ``(seed, day, draw)``.

    Draw order: offset normal, member uniform, ``n_legs`` cabin normals, ``n_legs`` traction
    normals, ``n_trips`` layover normals (float32).
    """
    rng = np.random.default_rng(draw_seed(seed, day, draw))
    offset_z, member_u = realisation_numbers(rng)
    return ScenarioNormals(
        offset_z=offset_z,
        member_u=member_u,
        leg_z=rng.standard_normal(n_legs, dtype=np.float32),
        leg_y=rng.standard_normal(n_legs, dtype=np.float32),
        lay_z=rng.standard_normal(n_trips, dtype=np.float32),
    )


@dataclass(frozen=True, eq=False)
class ScenarioNoise:
    """All policy-independent random numbers of a :class:`ScenarioSpec` (scenario-major).

    Row ``s`` equals :func:`scenario_normals` of scenario ``s``; build once with
    :func:`scenario_noise` and pass to :func:`draw_scenarios` for every policy to skip the
    generation (common random numbers at no cost).

    Attributes
    ----------
    key : tuple
        ``(seed, days, draws_per_day, n_legs, n_trips)`` the numbers belong to.
    offset_z, member_u : numpy.ndarray (S,) float64
    leg_z, leg_y : numpy.ndarray (S, L) float32
    lay_z : numpy.ndarray (S, K) float32
    """

    key: tuple
    offset_z: np.ndarray
    member_u: np.ndarray
    leg_z: np.ndarray
    leg_y: np.ndarray
    lay_z: np.ndarray

    @property
    def nbytes(self) -> int:
        """Memory held [bytes]."""
        return int(self.leg_z.nbytes + self.leg_y.nbytes + self.lay_z.nbytes)


def noise_key(spec: ScenarioSpec, n_legs: int, n_trips: int) -> tuple:
    return (int(spec.seed), tuple(spec.days), int(spec.draws_per_day), n_legs, n_trips)


def fill_normals(
    seed: int, day: date, draws: range, rows: tuple[np.ndarray, ...], workers: int | None = None
) -> None:
    """Write the numbers of :func:`scenario_normals` of ``draws`` of one day into ``rows``.

    ``rows = (offset_z (n,), member_u (n,), leg_z (n, L), leg_y (n, L), lay_z (n, K))``; row
    ``i`` belongs to draw ``draws[i]``. Every draw has its own generator, so the draws are
    filled by ``workers`` threads (NumPy fills arrays without the GIL) with identical results.
    """
    off, uni, z, y, w = rows

    def one(i: int) -> None:
        rng = np.random.default_rng(draw_seed(seed, day, draws[i]))
        off[i], uni[i] = realisation_numbers(rng)
        rng.standard_normal(dtype=np.float32, out=z[i])
        rng.standard_normal(dtype=np.float32, out=y[i])
        rng.standard_normal(dtype=np.float32, out=w[i])

    n_workers = thread_count(workers, len(draws))
    if n_workers <= 1:
        for i in range(len(draws)):
            one(i)
        return
    with ThreadPoolExecutor(n_workers) as ex:
        list(ex.map(one, range(len(draws))))


def thread_count(workers: int | None, n_tasks: int) -> int:
    n = (os.cpu_count() or 1) if workers is None else int(workers)
    return max(1, min(n, n_tasks))


def noise_rows(n: int, n_legs: int, n_trips: int) -> tuple[np.ndarray, ...]:
    return (np.empty(n), np.empty(n), np.empty((n, n_legs), dtype=np.float32),
            np.empty((n, n_legs), dtype=np.float32), np.empty((n, n_trips), dtype=np.float32))  # fmt: skip


def scenario_noise(
    spec: ScenarioSpec, n_legs: int, n_trips: int, workers: int | None = None
) -> ScenarioNoise:
    """Generate every scenario's random numbers (same streams as :func:`scenario_normals`).

    Memory: ``S (2 L + K) 4`` bytes (Durham, 8 days x 50 draws: about 0.3 GB).
    ``workers``: threads (None = one per CPU); the numbers do not depend on it.
    """
    rows = noise_rows(spec.n_scenarios, n_legs, n_trips)
    n_r = spec.draws_per_day
    for d, day in enumerate(spec.days):
        sl = slice(d * n_r, (d + 1) * n_r)
        fill_normals(spec.seed, day, range(n_r), tuple(x[sl] for x in rows), workers)
    return ScenarioNoise(noise_key(spec, n_legs, n_trips), *rows)


NOISE_CACHE_BYTES = 1 << 30
"""Largest :class:`ScenarioNoise` that :func:`spec_noise` keeps between calls (one entry;
the benchmark draws the same spec for every policy)."""

_NOISE_CACHE: dict[tuple, ScenarioNoise] = {}


def clear_noise_cache() -> None:
    """Forget the cached :class:`ScenarioNoise` (benchmarks time the generation)."""
    _NOISE_CACHE.clear()


def day_noise(
    spec: ScenarioSpec,
    noise: ScenarioNoise | None,
    d: int,
    r0: int,
    r1: int,
    buf: tuple[np.ndarray, ...] | None,
    workers: int | None,
) -> tuple[np.ndarray, ...]:
    """Random numbers of draws ``r0 .. r1 - 1`` of day ``d`` (views of ``noise`` or ``buf``)."""
    if noise is not None:
        sl = slice(d * spec.draws_per_day + r0, d * spec.draws_per_day + r1)
        return noise.offset_z[sl], noise.member_u[sl], noise.leg_z[sl], noise.leg_y[sl], \
            noise.lay_z[sl]  # fmt: skip
    if buf is None:
        raise ValueError("day_noise: buf is required when noise is None")
    rows = tuple(x[: r1 - r0] for x in buf)
    fill_normals(spec.seed, spec.days[d], range(r0, r1), rows, workers)
    return rows


def spec_noise(
    spec: ScenarioSpec,
    n_legs: int,
    n_trips: int,
    noise: ScenarioNoise | None = None,
    workers: int | None = None,
) -> ScenarioNoise | None:
    """The random numbers :func:`~wrbus_opt.scenarios.leg_draws.draw_scenarios` reads.

    ``noise`` when given (checked against the spec and sizes), else the cached entry of the
    same spec and sizes, else newly generated (and cached) when at most
    :data:`NOISE_CACHE_BYTES`; None when larger (the caller generates chunk by chunk with
    :func:`day_noise`).
    """
    key = noise_key(spec, n_legs, n_trips)
    if noise is not None and noise.key != key:
        raise InputError("draw_scenarios", "noise", "random numbers of a different spec or size")
    if noise is None:
        noise = _NOISE_CACHE.get(key)
    if noise is None and spec.n_scenarios * (2 * n_legs + n_trips) * 4 <= NOISE_CACHE_BYTES:
        noise = scenario_noise(spec, n_legs, n_trips, workers)
        _NOISE_CACHE.clear()
        _NOISE_CACHE[key] = noise
    return noise
