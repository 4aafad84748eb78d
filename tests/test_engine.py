"""The execution engine: in-process vs a 2-worker LocalCluster on loopback."""

from __future__ import annotations

import os
import time
from collections.abc import Iterator

import numpy as np
import pytest

from wrbus_opt.engine import Engine, TaskError, make_engine
from wrbus_opt.errors import InputError

LOADS = {"n": 0}
"""Per process: how many times a :class:`Counted` was unpickled (read on each worker)."""


class Counted:
    """A large array that counts its own unpickling in the process that unpickles it."""

    def __init__(self, arr: np.ndarray) -> None:
        self.arr = arr

    def __getstate__(self) -> dict:
        return {"arr": self.arr}

    def __setstate__(self, state: dict) -> None:
        LOADS["n"] += 1
        self.arr = state["arr"]


def loads_here() -> int:
    return LOADS["n"]


def score(task: tuple[int, int], shared: Counted) -> tuple[np.ndarray, int]:
    """A numpy task on a slice of the shared array (float64, order-sensitive sums)."""
    start, stop = task
    x = shared.arr[start:stop]
    rng = np.random.default_rng(start)
    w = rng.standard_normal(x.shape[1])
    time.sleep(0.05)  # long enough that both workers get tasks
    return np.cumsum(np.tanh(x @ w)), os.getpid()


def fail_at_three(task: int) -> int:
    if task == 3:
        raise ValueError(f"bad task {task}")
    return task


def input_error_at_two(task: int) -> int:
    if task == 2:
        raise InputError("plan.json", "row 2", "expected a heater flag")
    return task


def _tasks(n_rows: int, n_tasks: int) -> list[tuple[int, int]]:
    edges = np.linspace(0, n_rows, n_tasks + 1).astype(int)
    return [(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:], strict=True)]


@pytest.fixture(scope="module")
def cluster() -> Iterator[Engine]:
    with make_engine(workers=2) as eng:
        yield eng


@pytest.fixture(scope="module")
def data() -> Counted:
    return Counted(np.random.default_rng(1).standard_normal((4000, 64)))


@pytest.mark.parametrize("threads", [1, 3])
def test_in_process_equals_builtin_map(data: Counted, threads: int) -> None:
    eng = make_engine(threads=threads)
    assert eng.n_workers == 1 and eng.kind == "in-process" and eng.client is None
    assert eng.threads == threads
    tasks = _tasks(4000, 5)
    got = eng.map(score, tasks, shared=data)
    want = [score(t, data) for t in tasks]
    for (a, _), (b, _) in zip(got, want, strict=True):
        np.testing.assert_array_equal(a, b)
    assert eng.map(abs, [-1, 2, -3]) == [1, 2, 3]


def test_in_process_threads_run_concurrently_in_task_order() -> None:
    import threading
    import time

    barrier = threading.Barrier(3, timeout=10)  # deadlocks (BrokenBarrierError) unless 3 run at once

    def wait_then_return(i: int) -> tuple[int, int]:
        time.sleep(0.01 * (3 - i))  # later tasks finish first
        barrier.wait()
        return i, threading.get_ident()

    got = make_engine(threads=3).map(wait_then_return, [0, 1, 2])
    assert [i for i, _ in got] == [0, 1, 2]
    assert len({t for _, t in got}) == 3
    assert make_engine().threads == (os.cpu_count() or 1)
    with pytest.raises(InputError, match="threads"):
        make_engine(threads=0)


def test_cluster_identical_to_in_process(cluster: Engine, data: Counted) -> None:
    assert cluster.n_workers == 2 and cluster.kind == "local-cluster"
    tasks = _tasks(4000, 12)
    local = make_engine().map(score, tasks, shared=data)
    remote = cluster.map(score, tasks, shared=data)
    assert len(remote) == len(tasks)
    for (a, _), (b, _) in zip(local, remote, strict=True):
        np.testing.assert_array_equal(a, b)  # same order, bit for bit
    assert len({pid for _, pid in remote}) == 2
    assert all(pid != os.getpid() for _, pid in remote)


def test_shared_sent_to_each_worker_once(cluster: Engine) -> None:
    arr = Counted(np.arange(200_000, dtype=np.float64).reshape(2000, 100))
    before = cluster.client.run(loads_here)
    up0 = cluster.uploads
    tasks = _tasks(2000, 10)
    res = cluster.map(score, tasks, shared=arr)
    after = cluster.client.run(loads_here)
    assert len(res) == 10
    assert cluster.uploads - up0 == 1
    # one unpickling per worker, not one per task (10 tasks, 2 workers)
    assert {w: after[w] - before[w] for w in after} == {w: 1 for w in after}
    # a handle from share() is reused by several calls without another upload
    handle = cluster.share(arr)
    mid = cluster.client.run(loads_here)
    cluster.map(score, tasks, shared=handle)
    cluster.map(score, tasks[:3], shared=handle)
    end = cluster.client.run(loads_here)
    assert cluster.uploads - up0 == 2
    # 13 tasks ran on the handle: per-task shipping would unpickle it ~6 times per worker. Dask
    # may move a replica between workers once (memory management), so allow one per worker.
    assert all(end.get(w, 0) - mid.get(w, 0) <= 1 for w in end)
    assert all(mid[w] - after.get(w, 0) <= 1 for w in mid)


def test_single_thread_env_on_workers(cluster: Engine) -> None:
    env = cluster.client.run(lambda: os.environ.get("OMP_NUM_THREADS"))
    assert set(env.values()) == {"1"}


@pytest.mark.parametrize("where", ["in-process", "threads", "cluster"])
def test_task_error_carries_index(where: str, cluster: Engine) -> None:
    eng = {"cluster": cluster, "threads": make_engine(threads=2)}.get(where, make_engine(threads=1))
    with pytest.raises(TaskError) as info:
        eng.map(fail_at_three, range(6))
    assert info.value.index == 3
    assert isinstance(info.value.__cause__, ValueError)
    assert "bad task 3" in str(info.value)
    with pytest.raises(InputError, match=r"plan\.json: row 2: expected a heater flag \(task 2\)"):
        eng.map(input_error_at_two, range(4))
    assert eng.map(fail_at_three, [0, 1, 2]) == [0, 1, 2]  # usable after an error


def test_bad_arguments() -> None:
    with pytest.raises(InputError, match="--scheduler"):
        make_engine(scheduler="localhost:8786")
    with pytest.raises(InputError, match="cannot reach"):
        make_engine(scheduler="tcp://127.0.0.1:9", connect_timeout_s=1.0)
    with pytest.raises(InputError, match="--workers"):
        make_engine(workers=0)
    with pytest.raises(InputError, match="not both"):
        make_engine(workers=2, scheduler="tcp://127.0.0.1:8786")
