"""One execution layer for embarrassingly parallel tasks: in-process or on a Dask cluster.

``make_engine(workers, scheduler)`` picks where tasks run:

- neither: in-process (no Dask import), tasks on ``threads`` threads of this process (default
  one per CPU; the scoring kernels are compiled and release the GIL), results in task order;
- ``workers=N``: a ``dask.distributed.LocalCluster`` of N single-threaded worker processes on
  loopback (dashboard off, logs silenced);
- ``scheduler="tcp://HOST:PORT"``: an existing Dask cluster.

:meth:`Engine.map` returns results in task order whatever order they finish in, so a
deterministic reducer downstream gives identical results in-process, on 1 worker or on N. Large
read-only inputs (scenario arrays) go in ``shared``: scattered to every worker once
(``client.scatter(..., broadcast=True)``) and passed to each task as a future, never per task.

Every worker runs one thread per task: ``OMP_NUM_THREADS`` and friends are 1 in the worker
processes' environment (LocalCluster) and a worker plugin limits BLAS/OpenMP pools
(threadpoolctl) and torch's intra-op pool to one thread (any cluster). HiGHS gets one thread from
the solver profile (``threads = 1``, the default).
"""

from __future__ import annotations

import logging
import os
import re
import sys
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

from wrbus_opt.errors import InputError

THREAD_ENV: dict[str, str] = {
    "OMP_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
    "OPENBLAS_NUM_THREADS": "1",
    "NUMEXPR_NUM_THREADS": "1",
    "VECLIB_MAXIMUM_THREADS": "1",
}
"""Environment of every worker process: one BLAS/OpenMP thread per task."""

SCHEDULER_RE = re.compile(r"^(tcp|tls)://(\[[0-9a-fA-F:]+\]|[A-Za-z0-9_.-]+):(\d{1,5})$")

_NO_SHARED = object()


class TaskError(RuntimeError):
    """A task raised: ``index`` is its position in the task list; the cause is chained.

    Attributes
    ----------
    index : int
    error : BaseException
    """

    def __init__(self, index: int, error: BaseException) -> None:
        self.index = int(index)
        self.error = error
        super().__init__(f"task {self.index} failed: {type(error).__name__}: {error}")

    def __reduce__(self) -> tuple:
        return (TaskError, (self.index, self.error))


class _RemoteInputError(Exception):
    """An :class:`InputError` in a picklable form (its constructor takes all its args)."""

    def __init__(self, source: str | None, where: str | None, message: str) -> None:
        super().__init__(source, where, message)


def _as_task_error(index: int, exc: BaseException) -> Exception:
    if isinstance(exc, _RemoteInputError):
        source, where, message = exc.args
        return InputError(source, where, f"{message} (task {index})")
    if isinstance(exc, InputError):
        return InputError(exc.source, exc.where, f"{exc.message} (task {index})")
    return TaskError(index, exc)


_LIMITS: list[Any] = []


def limit_threads() -> None:
    """One thread for BLAS/OpenMP pools and torch in this process (idempotent, cheap)."""
    os.environ.update(THREAD_ENV)
    if not _LIMITS:
        try:
            from threadpoolctl import threadpool_limits

            _LIMITS.append(threadpool_limits(limits=1))
        except ImportError:  # pragma: no cover - threadpoolctl ships with scikit-learn
            _LIMITS.append(None)
    torch = sys.modules.get("torch")
    if torch is not None and torch.get_num_threads() != 1:
        torch.set_num_threads(1)


def _run_task(task: Any, fn: Callable, shared: Any = _NO_SHARED) -> Any:
    """Worker-side wrapper: single-thread limits, then ``fn(task[, shared])``."""
    limit_threads()
    try:
        return fn(task) if shared is _NO_SHARED else fn(task, shared)
    except InputError as exc:
        raise _RemoteInputError(exc.source, exc.where, exc.message) from None


class _SingleThreadPlugin:
    """Worker plugin (dask.distributed ``WorkerPlugin`` protocol): :func:`limit_threads`."""

    name = "wrbus-single-thread"

    def setup(self, worker: Any) -> None:  # noqa: ARG002 - plugin protocol
        limit_threads()

    def teardown(self, worker: Any) -> None:  # noqa: ARG002 - plugin protocol
        return None


@dataclass(frozen=True)
class Shared:
    """Read-only data uploaded once (:meth:`Engine.share`) and reused by several ``map`` calls.

    Attributes
    ----------
    value : Any
        The object itself (in-process) or its Dask future (on a cluster).
    remote : bool
    """

    value: Any
    remote: bool


class Engine:
    """Where embarrassingly parallel tasks run (context manager; see the module docstring).

    Attributes
    ----------
    n_workers : int
        Worker processes (1 in-process).
    threads : int
        Threads running in-process tasks (ignored on a cluster).
    kind : str
        ``in-process``, ``local-cluster`` or ``scheduler``.
    uploads : int
        Number of shared-data uploads (scatters) made so far.
    """

    def __init__(
        self, client: Any = None, cluster: Any = None, progress: bool = False, threads: int = 1
    ) -> None:
        self.client = client
        self.cluster = cluster
        self.progress = progress
        self.threads = max(1, int(threads))
        self.uploads = 0
        if client is None:
            self.kind = "in-process"
        else:
            self.kind = "local-cluster" if cluster is not None else "scheduler"

    @property
    def n_workers(self) -> int:
        if self.client is None:
            return 1
        return len(self.client.scheduler_info()["workers"])

    def __enter__(self) -> Engine:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Close the client and the cluster this engine started (never an external one)."""
        if self.client is not None:
            self.client.close()
            self.client = None
        if self.cluster is not None:
            self.cluster.close()
            self.cluster = None

    def share(self, data: Any) -> Shared:
        """Upload ``data`` to every worker once; pass the handle as ``shared`` to :meth:`map`."""
        if self.client is None:
            return Shared(data, remote=False)
        [future] = self.client.scatter([data], broadcast=True, hash=False)
        self.uploads += 1
        return Shared(future, remote=True)

    def map(
        self,
        fn: Callable,
        tasks: Iterable[Any],
        shared: Any = _NO_SHARED,
        desc: str | None = None,
    ) -> list[Any]:
        """``[fn(t) for t in tasks]`` (or ``fn(t, shared)``), results in task order.

        Parameters
        ----------
        fn : callable
            A module-level (picklable) pure function.
        tasks : iterable
            Small task descriptions (indices, slices, parameters).
        shared : Any or Shared, optional
            Large read-only input for every task: uploaded to each worker once for this call
            (or once for many calls with :meth:`share`), never per task.
        desc : str, optional
            Progress-bar label (shown when the engine was made with ``progress=True``).

        Raises
        ------
        TaskError
            A task raised; ``.index`` is its position, the worker's exception is chained.
        InputError
            A task raised InputError (message ends with ``(task i)``).
        """

        tasks = list(tasks)
        if self.client is None:
            value = shared.value if isinstance(shared, Shared) else shared
            return self._map_local(fn, tasks, value, desc)
        handle = None
        if shared is not _NO_SHARED:
            handle = shared if isinstance(shared, Shared) else self.share(shared)
        return self._map_remote(fn, tasks, handle, desc, owned=not isinstance(shared, Shared))

    def _map_local(self, fn: Callable, tasks: list, value: Any, desc: str | None) -> list[Any]:
        from concurrent.futures import ThreadPoolExecutor

        from tqdm.auto import tqdm

        def call(task: Any) -> Any:
            return fn(task) if value is _NO_SHARED else fn(task, value)

        out: list[Any] = []
        bar = tqdm(total=len(tasks), desc=desc, disable=not self.progress)
        try:
            if self.threads <= 1 or len(tasks) <= 1:
                for i, task in enumerate(tasks):
                    try:
                        out.append(call(task))
                    except Exception as exc:
                        raise _as_task_error(i, exc) from exc
                    bar.update(1)
                return out
            with ThreadPoolExecutor(min(self.threads, len(tasks))) as ex:
                futures = [ex.submit(call, t) for t in tasks]
                for i, fut in enumerate(futures):  # in task order
                    try:
                        out.append(fut.result())
                    except Exception as exc:
                        for f in futures[i + 1 :]:
                            f.cancel()
                        raise _as_task_error(i, exc) from exc
                    bar.update(1)
            return out
        finally:
            bar.close()

    def _map_remote(
        self, fn: Callable, tasks: list, handle: Shared | None, desc: str | None, owned: bool
    ) -> list[Any]:
        from distributed import as_completed
        from tqdm.auto import tqdm

        kwargs: dict[str, Any] = {"fn": fn}
        if handle is not None:
            kwargs["shared"] = handle.value
        futures = self.client.map(_run_task, tasks, pure=False, **kwargs)
        index = {f.key: i for i, f in enumerate(futures)}
        out: list[Any] = [None] * len(tasks)
        bar = tqdm(total=len(tasks), desc=desc, disable=not self.progress)
        try:
            done = as_completed(
                futures, with_results=True, raise_errors=False, loop=self.client.loop
            )
            for fut, result in done:
                i = index[fut.key]
                if fut.status == "error":
                    exc = fut.exception()
                    self.client.cancel(futures)
                    raise _as_task_error(i, exc) from exc
                out[i] = result
                bar.update(1)
        finally:
            bar.close()
            del futures
            if owned and handle is not None:
                handle.value.release()
        return out


def _connect(address: str, timeout_s: float) -> Any:
    from distributed import Client

    if not SCHEDULER_RE.match(address):
        raise InputError("--scheduler", None, f"expected tcp://HOST:PORT, got {address!r}")
    try:
        client = Client(address, timeout=timeout_s, set_as_default=False)
    except (OSError, TimeoutError) as exc:
        raise InputError(
            "--scheduler", None, f"cannot reach a Dask scheduler at {address}: {exc}"
        ) from None
    client.register_plugin(_as_worker_plugin())
    return client


def _as_worker_plugin() -> Any:
    from distributed.diagnostics.plugin import WorkerPlugin

    class SingleThreadPlugin(_SingleThreadPlugin, WorkerPlugin):
        pass

    return SingleThreadPlugin()


def _local_cluster(n_workers: int) -> tuple[Any, Any]:
    import dask
    from distributed import Client, LocalCluster

    # Dask's default pre-spawn MALLOC_TRIM_THRESHOLD_ switches off glibc's dynamic mmap
    # threshold: every large temporary of the kernel is then mmapped and page-faulted afresh
    # (measured: the kernel 1.5x slower). Unset it for the workers we start.
    with dask.config.set({"distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None}):
        cluster = LocalCluster(
            n_workers=n_workers,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address=None,
            # no dashboard; its bare HTTP endpoint on a free loopback port, never 8787
            scheduler_kwargs={"dashboard": False, "dashboard_address": "127.0.0.1:0"},
            silence_logs=logging.CRITICAL,
            env=dict(THREAD_ENV),
        )
    try:
        client = Client(cluster, set_as_default=False)
        client.register_plugin(_as_worker_plugin())
    except BaseException:
        cluster.close()
        raise
    return cluster, client


def make_engine(
    workers: int | None = None,
    scheduler: str | None = None,
    progress: bool = False,
    connect_timeout_s: float = 10.0,
    threads: int | None = None,
) -> Engine:
    """The engine for ``--workers N`` / ``--scheduler tcp://HOST:PORT`` (neither: in-process
    on ``threads`` threads, default one per CPU).

    Raises
    ------
    InputError
        Both given, ``workers < 1``, a malformed address or an unreachable scheduler.
    """
    if workers is not None and scheduler is not None:
        raise InputError("--workers", None, "give --workers or --scheduler, not both")
    if scheduler is not None:
        return Engine(client=_connect(str(scheduler), connect_timeout_s), progress=progress)
    if workers is None:
        n = (os.cpu_count() or 1) if threads is None else threads
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise InputError("--threads", None, f"expected an integer >= 1, got {threads!r}")
        return Engine(progress=progress, threads=n)
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise InputError("--workers", None, f"expected an integer >= 1, got {workers!r}")
    cluster, client = _local_cluster(workers)
    return Engine(client=client, cluster=cluster, progress=progress)
