"""Where chunks run: in this process, or on a Dask cluster.

Both backends take the scenario data and a list of chunk numbers and yield
``(chunk, columns)`` as chunks finish (any order); the caller writes them to
disk.  Rows depend on the scenario and the chunk's cases only (see
:mod:`ukdyn.sweep.layout`), so the backend, the number of workers and the
cluster never change a number.

:class:`DaskBackend` ships one task per chunk (``retries=`` for a task that
raised; a worker that dies mid-chunk is rescheduled by the scheduler onto
another worker), keeps a bounded number of chunks in flight (memory stays
flat in the number of rollouts), and forwards the workers' partial progress
through Dask events.  The ``sweep`` extra installs it:
``pip install 'ukdyn[sweep]'``.

The local cluster it starts runs its workers as threads of this process when
the chunks are compiled batch kernels (they release the GIL: no worker
processes to start, no study to rebuild and no result to serialize per worker)
and as processes when they are Python rollouts (which hold the GIL), forked from a
fork server that imported ukdyn, numba and dask.distributed once (POSIX; a
spawned worker imports them itself, about 2.5 s of CPU each); Dask's
statistical profiler and its 20 ms event-loop checks are off or slowed on it
(:data:`QUIET`), as they cost a few per cent of a core per process for the
whole run.
"""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Callable, Iterator, Sequence

from .engines import get_job, model_blob, run_chunk

__all__ = ["QUIET", "DaskBackend", "LocalBackend", "dask_available", "machine_workers"]

QUIET = {
    "distributed.worker.profile.enabled": False,  # samples every thread's stack every 10 ms
    "distributed.admin.tick.interval": "1s",  # event-loop health check, default every 20 ms
    "distributed.worker.memory.monitor-interval": "1s",  # default 100 ms
    "distributed.admin.system-monitor.interval": "2s",  # default 500 ms
}
"""Dask settings of the local cluster :class:`DaskBackend` starts (idle, the default settings cost
about 5 % of a core per process; these about 0.6 %)."""

Partial = Callable[[int, int], None] | None

_PRELOAD = ("distributed", "numpy", "scipy.special", "numba", "ukdyn.sweep.engines")
"""Modules the worker processes of the local cluster inherit from a fork server instead of each
importing them (about 2.5 s of CPU per worker process)."""


def _process_settings() -> dict:
    """Dask settings for the local cluster's worker processes: forked from a fork server that has
    imported :data:`_PRELOAD` once (POSIX), instead of spawned fresh interpreters that each import
    them; ``{}`` where there is no fork server."""
    import multiprocessing

    if "forkserver" not in multiprocessing.get_all_start_methods():  # pragma: no cover - Windows
        return {}
    import dask
    from distributed.utils import get_mp_context

    with dask.config.set({"distributed.worker.multiprocessing-method": "forkserver"}):
        ctx = get_mp_context()  # distributed's own preload list is set on the first call; ours replaces it
    ctx.set_forkserver_preload(list(_PRELOAD))  # (no effect once the fork server runs: it keeps its modules)
    return {"distributed.worker.multiprocessing-method": "forkserver"}


def dask_available() -> bool:
    try:
        import distributed  # noqa: F401
    except ImportError:
        return False
    return True


def machine_workers() -> int:
    """Cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


class LocalBackend:
    """Chunks in this process (no Dask needed), or in processes forked from it.

    The batch kernels still use every core through numba's threads
    (``kernel_threads`` limits them).  Python rollouts (robustness studies) run
    on one core each: with ``workers`` > 1 their chunks go to a pool of
    processes forked from this one (:func:`ukdyn.parallel.fork_map`), which
    inherit the study built here instead of re-deriving it; chunks come back in
    order, so results do not depend on ``workers``.
    """

    name = "local"

    def __init__(self, *, kernel_threads: int | None = None, workers: int | None = None) -> None:
        self.kernel_threads = kernel_threads
        self.workers = workers or 1

    def describe(self) -> str:
        if self.workers > 1:
            return f"in-process (local backend, {self.workers} forked workers)"
        return "in-process (local backend)"

    def run(
        self, data: dict, fingerprint: str, chunk_size: int, chunks: Sequence[int], partial: Partial = None
    ) -> Iterator[tuple[int, dict]]:
        def here(c: int) -> dict:
            rep = (lambda n, c=c: partial(c, n)) if partial is not None else None
            return run_chunk(data, fingerprint, c, chunk_size, kernel_threads=self.kernel_threads, report=rep)

        if self.workers <= 1 or data["study"]["kind"] != "robustness" or len(chunks) <= 1:
            for c in chunks:
                yield c, here(c)
            return
        from ..parallel import fork_map
        from .layout import layout_of

        global _FORK_JOB
        # the chunk of each trajectory's first case runs here: the laws finish their lazy derivation in it
        # and the forked workers inherit that (as ukdyn.control.robustness_study does)
        get_job(data, fingerprint)  # built once here, inherited by the forks
        layout = layout_of(data, chunk_size=chunk_size)
        first = {(j * layout.per_trajectory) // chunk_size for j in range(layout.n_trajectories)}
        warm = [c for c in chunks if c in first]
        for c in warm:
            yield c, here(c)
        rest = [c for c in chunks if c not in first]
        _FORK_JOB = (data, fingerprint, chunk_size, self.kernel_threads)
        try:
            yield from zip(rest, fork_map(_forked_chunk, rest, self.workers))
        finally:
            _FORK_JOB = None

    def close(self) -> None:
        return None


_FORK_JOB: tuple | None = None  # (data, fingerprint, chunk_size, kernel_threads), read by the forked workers


def _forked_chunk(c: int) -> dict:
    """One chunk in a forked worker of :class:`LocalBackend` (module-level: sent by name)."""
    if _FORK_JOB is None:
        raise RuntimeError("_forked_chunk called outside LocalBackend.run")
    data, fingerprint, chunk_size, kernel_threads = _FORK_JOB
    return run_chunk(data, fingerprint, c, chunk_size, kernel_threads=kernel_threads)


def _dask_chunk(
    data: dict, fingerprint: str, chunk: int, chunk_size: int, kernel_threads: int | None, topic: str, model: bytes | None = None
) -> dict:
    """The Dask task of one chunk: :func:`run_chunk` with progress events (at most ~2 per second)."""
    from distributed import get_worker

    try:
        worker = get_worker()
    except ValueError:  # pragma: no cover - run outside a worker
        worker = None
    last = [0.0]

    def report(n: int) -> None:
        now = time.monotonic()
        if worker is not None and now - last[0] > 0.5:
            last[0] = now
            worker.log_event(topic, (chunk, n))

    return run_chunk(data, fingerprint, chunk, chunk_size, kernel_threads=kernel_threads, report=report, model=model)


class DaskBackend:
    """Chunks as tasks on a Dask cluster.

    Parameters
    ----------
    scheduler : str, optional
        Address of an existing scheduler (``tcp://host:8786``); the study runs
        there unchanged.  Default: a ``LocalCluster`` sized to this machine
        (one single-threaded worker per core), closed at the end.
    workers : int, optional
        Workers of the local cluster (default: the cores).
    processes : bool
        Workers of the local cluster as processes (True: needed for Python
        rollouts, which hold the GIL, and to survive a worker that crashes) or
        as threads of this process (False: for the batch kernels, which release
        the GIL; nothing to start or serialize).
    client : distributed.Client, optional
        Use this client (tests, notebooks); it is not closed.
    retries : int
        Retries of a chunk whose task raised (``Client.submit(retries=)``).
    kernel_threads : int
        numba threads per task (default 1: the workers are the parallelism).
    """

    name = "dask"

    def __init__(
        self,
        *,
        scheduler: str | None = None,
        workers: int | None = None,
        processes: bool = True,
        client=None,
        retries: int = 2,
        kernel_threads: int | None = 1,
    ) -> None:
        try:
            from distributed import Client, LocalCluster
        except ImportError as exc:
            from .storage import MissingDependencyError

            raise MissingDependencyError(
                "the Dask backend needs dask.distributed: pip install 'ukdyn[sweep]' (or run with --backend local)"
            ) from exc
        self._own = client is None
        self.cluster = None
        self._client = client
        self._error: BaseException | None = None
        self._starter: threading.Thread | None = None
        self.processes = bool(processes) if scheduler is None and client is None else True
        if client is None:  # start (or connect) in the background while this process prepares the study

            def start() -> None:
                try:
                    if scheduler is not None:
                        self._client = Client(scheduler)
                    else:
                        import dask

                        n = workers or machine_workers()
                        # threads: one process, so Dask's per-worker memory limit would count the client's
                        # memory too; the sweep bounds the chunks in flight instead
                        mem = {} if self.processes else {"memory_limit": 0}
                        settings = {**QUIET, **(_process_settings() if self.processes else {})}
                        with dask.config.set(settings):  # read when the servers start (and sent to worker processes)
                            self.cluster = LocalCluster(
                                n_workers=n,
                                threads_per_worker=1,
                                processes=self.processes,
                                dashboard_address=None,
                                silence_logs=40,
                                **mem,
                            )
                        self._client = Client(self.cluster)
                except BaseException as exc:  # noqa: BLE001 - re-raised by the first use
                    self._error = exc

            self._starter = threading.Thread(target=start, name="ukdyn-sweep-cluster-start", daemon=True)
            self._starter.start()
        self.retries = retries
        self.kernel_threads = kernel_threads

    @property
    def client(self):
        """The Dask client (waits for the cluster started in the background)."""
        if self._starter is not None:
            self._starter.join()
            self._starter = None
        if self._error is not None:
            raise self._error
        return self._client

    def describe(self) -> str:
        try:
            nt = self.client.nthreads()
        except Exception:  # noqa: BLE001 - description only
            nt = {}
        where = (
            f"local cluster ({'processes' if self.processes else 'threads'})"
            if self.cluster is not None
            else f"cluster {self.client.scheduler.address}"
        )
        return f"Dask {where}: {len(nt)} workers, {sum(nt.values())} threads"

    def n_threads(self) -> int:
        try:
            return max(1, sum(self.client.nthreads().values()))
        except Exception:  # noqa: BLE001 - a scheduler that does not answer: assume one
            return 1

    def run(
        self, data: dict, fingerprint: str, chunk_size: int, chunks: Sequence[int], partial: Partial = None
    ) -> Iterator[tuple[int, dict]]:
        from distributed import as_completed

        # the model derived here (while the cluster started), a few kB: workers compile from it (kernels
        # from the disk cache) instead of each repeating the symbolic derivation; threads of this process
        # share the study built here
        blob = model_blob(data, fingerprint, pickled=self.processes)
        topic = f"ukdyn-sweep-{fingerprint}-{os.getpid()}"
        if partial is not None:

            def handler(event) -> None:
                _, (c, n) = event
                partial(int(c), int(n))

            self.client.subscribe_topic(topic, handler)
        payload = data  # a few kB of plain data per task (scatter would tie it to workers that may die)
        todo = list(chunks)
        inflight = max(2, 3 * self.n_threads())
        keyof: dict = {}

        def submit(c: int):
            f = self.client.submit(
                _dask_chunk,
                payload,
                fingerprint,
                c,
                chunk_size,
                self.kernel_threads,
                topic,
                blob,
                key=f"ukdyn-sweep-{fingerprint}-{chunk_size}-{c}",
                retries=self.retries,
                pure=False,
            )
            keyof[f.key] = c
            return f

        pending = as_completed([submit(todo.pop(0)) for _ in range(min(inflight, len(todo)))])
        try:
            for fut in pending:
                c = keyof.pop(fut.key)
                cols = fut.result()
                fut.release()
                if todo:
                    pending.add(submit(todo.pop(0)))
                yield c, cols
        finally:
            if partial is not None:
                try:
                    self.client.unsubscribe_topic(topic)
                except Exception:  # noqa: BLE001 - closing anyway
                    pass

    def close(self) -> None:
        if self._starter is not None:
            self._starter.join()
            self._starter = None
        if self._own:
            if self._client is not None:
                self._client.close()
            if self.cluster is not None:
                self.cluster.close()
