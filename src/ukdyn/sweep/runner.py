"""``run_sweep``: validate, resume, run the missing chunks, stream them to disk, summarize."""

from __future__ import annotations

import os
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from ..errors import UkdynError
from .backends import DaskBackend, LocalBackend, dask_available
from .engines import engine_notes, get_job, semantic_problems
from .layout import layout_of
from .progress import Progress
from .schema import Scenario, load_scenario
from .storage import ChunkStore, require_pyarrow

__all__ = ["SweepError", "SweepOutcome", "run_sweep", "validate"]

_SMALL_KERNEL_RUN = 50_000
"""Up to this many compiled rollouts ``backend="auto"`` stays in this process: the batch kernels
use every core through numba's threads, and a few seconds of work do not pay for starting a cluster."""


class SweepError(UkdynError, RuntimeError):
    """A sweep stopped before all chunks were computed (the chunks on disk are kept)."""


@dataclass(frozen=True)
class SweepOutcome:
    """What :func:`run_sweep` did.

    Attributes
    ----------
    out : Path
    results : Path
        ``results.parquet``.
    rollouts : int
        Rows of the study.
    computed_chunks, resumed_chunks : int
        Chunks computed now, and found on disk from an earlier run.
    seconds : float
        Wall time of the chunk phase.
    rate : float
        Rollouts per second computed now.
    backend : str
    summary : dict
    """

    out: Path
    results: Path
    rollouts: int
    computed_chunks: int
    resumed_chunks: int
    seconds: float
    rate: float
    backend: str
    summary: dict


def validate(scenario: Scenario) -> None:
    """The checks that need the model (names of parameters and coordinates, sizes).

    Parameters
    ----------
    scenario : Scenario
        A parsed scenario (:func:`parse_scenario`, :func:`load_scenario`).

    Raises
    ------
    ScenarioError
        Every problem, with key path and line.
    """
    problems = semantic_problems(scenario.data)
    if problems:
        raise scenario.error(problems)


def run_sweep(
    scenario: Scenario | str | os.PathLike,
    out: str | os.PathLike,
    *,
    backend: str = "auto",
    scheduler: str | None = None,
    workers: int | None = None,
    processes: bool | None = None,
    client=None,
    chunk_size: int | None = None,
    overwrite: bool = False,
    progress: bool = True,
    figures: bool = True,
    retries: int = 2,
    kernel_threads: int | None = None,
) -> SweepOutcome:
    """Run (or resume) a sweep into ``out``.

    Parameters
    ----------
    scenario : Scenario or path
        A validated scenario, a scenario file, or a built-in name.
    out : path
        Output directory; an earlier run of the same scenario there is resumed.
    backend : {"auto", "dask", "local"}
        ``"auto"``: Dask when ``scheduler``/``client`` is given, or when
        dask.distributed is installed and the work is not small (more than
        one chunk, and for compiled rollouts more than 50,000); otherwise
        this process.
    scheduler : str, optional
        Address of an existing Dask scheduler.
    workers : int, optional
        Workers of the local Dask cluster (default: the cores); with the local
        backend, processes forked for a robustness study's Python rollouts
        (default 1: this process).
    processes : bool, optional
        Workers of the local Dask cluster as processes (True) or as threads of
        this process (False).  Default: threads for studies of compiled batch
        kernels (they release the GIL, so threads use every core with nothing
        to start or serialize), processes for Python rollouts (robustness
        studies, Python controllers), which hold the GIL.  Ask for processes
        to keep a crashing worker from taking the sweep down with it (the
        chunks on disk are kept either way).  Worker processes start from a
        fork server and import the calling script as ``__mp_main__`` (as
        multiprocessing's spawn and forkserver methods do), so a script that
        calls ``run_sweep`` with processes must do so under
        ``if __name__ == "__main__":``.
    client : distributed.Client, optional
    chunk_size : int, optional
        Cases per chunk (default: the scenario's, else chosen from the study size).
    overwrite : bool
        Replace a different sweep found in ``out``.
    progress, figures : bool
    retries : int
        Dask retries of a chunk whose task raised.
    kernel_threads : int, optional
        numba threads of the batch kernels (local default: all; Dask default: 1).

    Returns
    -------
    SweepOutcome

    Raises
    ------
    ScenarioError
        Before any work, listing every problem of the scenario.
    OutputExistsError
        ``out`` holds something else.
    SweepError
        A chunk failed after its retries or the cluster was lost; the chunks
        on disk are kept and the same call resumes; also when called while a worker process
        imports the calling script (a call not under ``if __name__ == "__main__":``).
    """
    import multiprocessing

    if getattr(multiprocessing.current_process(), "_inheriting", False):  # multiprocessing's own check
        raise SweepError(
            "run_sweep was called while a worker process was importing the calling script (as __mp_main__): "
            'call run_sweep under `if __name__ == "__main__":` in the script (worker processes import it)'
        )
    if backend not in ("auto", "dask", "local"):
        raise ValueError(f"backend must be 'auto', 'dask' or 'local', got {backend!r}")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise ValueError(f"workers must be a positive integer, got {workers!r}")
    if chunk_size is not None and (isinstance(chunk_size, bool) or not isinstance(chunk_size, int) or chunk_size < 1):
        raise ValueError(f"chunk_size must be a positive integer, got {chunk_size!r}")
    if isinstance(retries, bool) or not isinstance(retries, int) or retries < 0:
        raise ValueError(f"retries must be an integer >= 0, got {retries!r}")
    if processes is not None and not isinstance(processes, bool):
        raise ValueError(f"processes must be True, False or None, got {processes!r}")
    sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario, full=False)
    require_pyarrow()
    if backend == "local" and (scheduler is not None or client is not None):
        raise ValueError("--scheduler needs the Dask backend; drop --backend local")
    layout = layout_of(sc.data, chunk_size=chunk_size)

    def wants_dask(chunks: list[int]) -> bool:
        rows = sum(layout.rows_in_chunk(c) for c in chunks)
        small = len(chunks) <= 1 or (layout.kind == "tracking" and rows <= _SMALL_KERNEL_RUN)
        return backend == "dask" or (
            backend == "auto" and (scheduler is not None or client is not None or (dask_available() and not small))
        )

    def dask_backend(procs: bool) -> DaskBackend:
        return DaskBackend(
            scheduler=scheduler,
            workers=workers,
            processes=procs,
            client=client,
            retries=retries,
            kernel_threads=kernel_threads or 1,
        )

    # a cluster of processes (or the connection to one) starts in the background while the model is derived
    # and checked here; a tracking study waits for its model: compiled kernels run on worker threads, which
    # start at once
    procs = processes if processes is not None else (True if sc.kind != "tracking" else None)
    early = (
        dask_backend(bool(procs))
        if wants_dask(list(range(layout.n_chunks))) and (scheduler is not None or client is not None or procs)
        else None
    )
    try:
        validate(sc)
        store = ChunkStore(out, sc, layout, overwrite=overwrite)
    except BaseException:
        if early is not None:
            early.close()
        raise
    done = store.done()
    missing = [c for c in range(layout.n_chunks) if c not in done]
    use_dask = wants_dask(missing)
    if early is not None and not (missing and use_dask):  # resumed: little or nothing left to compute
        early.close()
        early = None
    done_rows = sum(layout.rows_in_chunk(c) for c in done)
    t0 = time.perf_counter()
    be_name = "nothing to compute"
    closer: threading.Thread | None = None
    if missing:
        if procs is None and use_dask:  # threads for the batch kernels, processes for Python rollouts
            procs = not getattr(get_job(sc.data, sc.fingerprint).model, "compiled", False)
        be: DaskBackend | LocalBackend = (
            early
            if early is not None
            else dask_backend(bool(procs))
            if use_dask
            else LocalBackend(kernel_threads=kernel_threads, workers=workers)
        )
        bar = Progress(layout.n_rows, done=done_rows, enabled=progress)
        if progress and store.resumed:
            bar.stream.write(
                f"  resuming {store.out}: {len(done)} of {layout.n_chunks} chunks on disk, {len(missing)} to compute\n"
            )
        try:
            for c, cols in be.run(sc.data, sc.fingerprint, layout.chunk_size, missing, bar.partial):
                store.write_chunk(c, cols)
                bar.chunk_done(c, layout.rows_in_chunk(c))
        except BaseException as exc:
            bar.close()
            be.close()
            store.abort()
            if isinstance(exc, OSError) or not isinstance(exc, Exception):  # Ctrl-C, a full disk: as they are
                raise
            # a chunk that failed after its retries, a lost cluster
            on_disk = len(store.done())
            hint = ""
            if procs and "Nanny failed to start" in str(exc):  # the workers re-ran an unguarded script
                hint = (
                    " (worker processes import the calling script as __mp_main__: a script must call "
                    'run_sweep under `if __name__ == "__main__":`, or pass processes=False)'
                )
            raise SweepError(
                f"the sweep stopped: {type(exc).__name__}: {exc}{hint}. {on_disk} of {layout.n_chunks} "
                f"chunks are on disk in {store.out}; rerun the same command to compute the rest"
            ) from exc
        bar.close()
        be_name = be.describe()
        # the cluster shuts down (seconds of waiting for its processes) while this process writes the
        # final table and the summary
        closer = threading.Thread(target=be.close, name="ukdyn-sweep-close", daemon=True)
        closer.start()
    seconds = time.perf_counter() - t0
    try:
        computed = sum(layout.rows_in_chunk(c) for c in missing)
        notes = engine_notes(sc.data, sc.fingerprint)
        store.manifest["run"] = {
            "backend": be_name,
            "seconds": round(seconds, 3),
            "computed_rollouts": computed,
            "rate_per_s": round(computed / seconds, 1) if seconds > 0 and computed else None,
            "resumed_chunks": len(done),
        }
        results = store.finalize(notes)
        from .report import write_report

        summary = write_report(store.out, figures=figures)
    finally:
        if closer is not None:
            closer.join()
    return SweepOutcome(
        out=store.out,
        results=results,
        rollouts=layout.n_rows,
        computed_chunks=len(missing),
        resumed_chunks=len(done),
        seconds=seconds,
        rate=computed / seconds if seconds > 0 else 0.0,
        backend=be_name,
        summary=summary,
    )
