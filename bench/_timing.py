"""The timed ``map_fn`` every bench shares (no import of wrbus_opt at module level, so the
baseline revision's runner of ``bench_frontier_scale.py`` can use it beside old code)."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable
from typing import Any


class TimedMap:
    """A ``map_fn`` around another one (default: the in-process engine's ``map``, one thread
    per CPU) that sums the wall time of its calls [s] and their task counts, per scenario seed
    of the tasks (``seconds``, ``tasks``: the in-sample and out-of-sample scoring of a solve
    have different seeds) and in all (``total_s``, ``calls``)."""

    def __init__(self, inner: Callable[[Callable, Any], Iterable[Any]] | None = None) -> None:
        if inner is None:
            from wrbus_opt.engine import make_engine

            inner = make_engine().map
        self.inner = inner
        self.seconds: dict[int, float] = {}
        self.tasks: dict[int, int] = {}
        self.total_s = 0.0
        self.calls = 0

    def __call__(self, fn: Callable, tasks: Iterable[Any]) -> list[Any]:
        tasks = list(tasks)
        t0 = time.perf_counter()
        out = list(self.inner(fn, tasks))
        dt = time.perf_counter() - t0
        self.total_s += dt
        self.calls += 1
        seed = getattr(getattr(tasks[0], "spec", None), "seed", None) if tasks else None
        if seed is not None:
            self.seconds[int(seed)] = self.seconds.get(int(seed), 0.0) + dt
            self.tasks[int(seed)] = self.tasks.get(int(seed), 0) + len(tasks)
        return out
