"""The execution engine: in-process vs a 2-worker LocalCluster on loopback."""

from __future__ import annotations

import os
import threading
import uuid
from collections.abc import Iterator

import numpy as np
import pytest

from wrbus_opt.engine import Engine, TaskError, make_engine
from wrbus_opt.errors import InputError

LOADS = {"n": 0}
"""Per process: how many times a :class:`Counted` was unpickled (read on each worker)."""


class Counted:
    """A large array that counts its own unpickling in the process that unpickles it; each
    unpickled copy carries its serial (``copy``), so a task can tell which copy it was given."""

    def __init__(self, arr: np.ndarray) -> None:
        self.arr = arr
        self.copy = 0  # the original

    def __getstate__(self) -> dict:
        return {"arr": self.arr}

    def __setstate__(self, state: dict) -> None:
        LOADS["n"] += 1
        self.arr = state["arr"]
        self.copy = LOADS["n"]


def loads_here() -> int:
    return LOADS["n"]


def score(task: tuple[int, int], shared: Counted) -> tuple[np.ndarray, int]:
    """A numpy task on a slice of the shared array (float64, order-sensitive sums)."""
    start, stop = task
    x = shared.arr[start:stop]
    rng = np.random.default_rng(start)
    w = rng.standard_normal(x.shape[1])
    return np.cumsum(np.tanh(x @ w)), os.getpid()


def copy_seen(task: int, shared: Counted) -> tuple[int, int, int]:
    """(task, worker pid, serial of the copy of ``shared`` this task was handed)."""
    return task, os.getpid(), shared.copy


def last_finishes_first(task: tuple[int, int, str]) -> tuple[int, int]:
    """Task ``i < n - 1`` returns only after task ``n - 1`` has run (a cluster-wide Event), so
    the completion order is never the task order. The waiting task leaves its worker's thread
    pool (``secede``) so that the last task can run on the same worker: no deadlock whatever
    the placement."""
    from distributed import Event, rejoin, secede

    i, n, name = task
    if i == n - 1:
        Event(name).set()
    else:
        secede()
        ok = Event(name).wait(timeout=60)
        rejoin()
        if not ok:
            raise RuntimeError("the last task never ran")
    return i, os.getpid()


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
    """Task i waits until task i + 1 has finished: they complete in reverse order (2, 1, 0),
    which can only happen if all three run at once, and the results still come back in task
    order. No sleeps: the order is forced by events; the timeout only turns a serial engine
    into a failure instead of a hang."""
    done = [threading.Event() for _ in range(3)]
    finished: list[int] = []

    def after_next(i: int) -> tuple[int, int]:
        if i + 1 < len(done) and not done[i + 1].wait(timeout=30):
            raise RuntimeError(f"task {i + 1} did not run alongside task {i}")
        finished.append(i)
        done[i].set()
        return i, threading.get_ident()

    got = make_engine(threads=3).map(after_next, [0, 1, 2])
    assert finished == [2, 1, 0]  # completion order
    assert [i for i, _ in got] == [0, 1, 2]  # result order
    assert len({t for _, t in got}) == 3
    assert make_engine().threads == (os.cpu_count() or 1)
    with pytest.raises(InputError, match="threads"):
        make_engine(threads=0)
    # one thread: the same results, serially
    assert make_engine(threads=1).map(abs, [-3, 2, -1]) == [3, 2, 1]


def test_cluster_identical_to_in_process(cluster: Engine, data: Counted) -> None:
    assert cluster.n_workers == 2 and cluster.kind == "local-cluster"
    tasks = _tasks(4000, 12)
    local = make_engine().map(score, tasks, shared=data)
    remote = cluster.map(score, tasks, shared=data)
    assert len(remote) == len(tasks)
    for (a, _), (b, _) in zip(local, remote, strict=True):
        np.testing.assert_array_equal(a, b)  # same order, bit for bit
    assert all(pid != os.getpid() for _, pid in remote)  # ran on the workers


def test_cluster_results_in_task_order_when_completion_is_not(cluster: Engine) -> None:
    n = 6
    name = f"wrbus-test-last-done-{uuid.uuid4().hex}"
    tasks = [(i, n, name) for i in range(n)]
    got = cluster.map(last_finishes_first, tasks)
    assert [i for i, _ in got] == list(range(n))
    assert all(pid != os.getpid() for _, pid in got)


def test_shared_sent_to_each_worker_once(cluster: Engine) -> None:
    """Each task reports which unpickled copy of the shared object it was handed: one copy per
    worker per upload, whatever the placement of the tasks. Per-task shipping would hand every
    task its own copy."""
    arr = Counted(np.arange(200_000, dtype=np.float64).reshape(2000, 100))
    workers = set(cluster.client.scheduler_info()["workers"])
    up0 = cluster.uploads
    before = cluster.client.run(loads_here)
    res = cluster.map(copy_seen, range(10), shared=arr)
    after = cluster.client.run(loads_here)
    assert [t for t, _, _ in res] == list(range(10))
    assert cluster.uploads - up0 == 1
    copies: dict[int, set[int]] = {}
    for _, pid, copy in res:
        copies.setdefault(pid, set()).add(copy)
    assert all(len(c) == 1 for c in copies.values()), copies  # one copy per worker
    assert all(0 not in c for c in copies.values())  # a copy, not this process's object
    # the broadcast reached every worker: each unpickled it (at least) once, not per task
    assert set(after) == workers
    assert all(after[w] - before[w] >= 1 for w in workers)
    assert sum(after[w] - before[w] for w in workers) < len(res)
    # a handle from share() is reused by several calls: one upload, the same copy on a worker
    handle = cluster.share(arr)
    first = cluster.map(copy_seen, range(10), shared=handle)
    second = cluster.map(copy_seen, range(3), shared=handle)
    assert cluster.uploads - up0 == 2
    reused: dict[int, set[int]] = {}
    for _, pid, copy in first + second:
        reused.setdefault(pid, set()).add(copy)
    assert all(len(c) == 1 for c in reused.values()), reused
    # a new upload: on a worker that served both, a later copy than the first call's
    assert all(min(reused[p]) > max(copies[p]) for p in reused.keys() & copies.keys())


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


@pytest.mark.slow
def test_bad_arguments() -> None:
    with pytest.raises(InputError, match="--scheduler"):
        make_engine(scheduler="localhost:8786")
    with pytest.raises(InputError, match="cannot reach"):
        make_engine(scheduler="tcp://127.0.0.1:9", connect_timeout_s=1.0)
    with pytest.raises(InputError, match="--workers"):
        make_engine(workers=0)
    with pytest.raises(InputError, match="not both"):
        make_engine(workers=2, scheduler="tcp://127.0.0.1:8786")
