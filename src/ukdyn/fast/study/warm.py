"""A study's compiled kernels built in parallel before its first rollout, when the kernel cache is cold.

:func:`precompile` splits the kernels of a study's controllers over forked workers: the loop of
each plant (:mod:`.engine`, with the plant kernels and the controller ports it calls), compiled by
a one-step :func:`~.engine.fast_rollout`, and each compiled law (:func:`.law_kernel.compile_law`).
The workers write them to ukdyn's private kernel cache (numba's disk cache inside it,
:mod:`ukdyn.fast._numba_cache`); the study then loads them from there.  Only job numbers and
timings pass between the processes (the workers inherit the controllers by ``fork``); no code is
sent or pickled by ukdyn.
"""

from __future__ import annotations

import time
from typing import Any, Sequence

import numpy as np

from ...control.plant import FastLaw, ParametricPlant
from ...control.sampled import SampledFeedback
from ...errors import ArgumentError
from ...parallel import fork_map, resolve_workers
from ...validation import refuses_text

__all__ = ["precompile", "LAST_TIMINGS"]

LAST_TIMINGS: dict[str, float] = {}
"""Seconds per job of the last :func:`precompile` that compiled (``"loop ..."``, ``"law ..."``) and
``"wall"``, its elapsed time; empty when it had nothing to do."""

_JOBS: list[tuple] | None = None  # read by the forked workers (set only while precompile runs)


def _compiled_law(controller: object) -> FastLaw | None:
    """The FastLaw whose ``rhs`` the controller's kernel compiles (itself, its law, its LQR's feedforward)."""
    if isinstance(controller, FastLaw):
        return controller
    if isinstance(controller, SampledFeedback):
        law: Any = controller.law
        if isinstance(law, FastLaw):
            return law
        lqr = getattr(law, "law", law)  # a LateralErrorBound around an LQRTracking
        ff = getattr(lqr, "feedforward", None)
        return ff if isinstance(ff, FastLaw) else None
    return None


def _module_inputs(law: FastLaw, plant: ParametricPlant) -> tuple[int, int, int]:
    """Identity of the law's generated module: the objects :func:`.law_kernel.compile_law` compiles
    (the plant's system, the tracking law, its plan); FastLaws that wrap the same share one module."""
    from .law_kernel import law_plan

    return id(plant.system), id(law.law), id(law_plan(law))


def _disk_cached(dispatcher: Any) -> bool:
    """True when numba's disk cache holds a compiled version of ``dispatcher``."""
    cache = getattr(dispatcher, "_cache", None)
    try:
        return bool(cache._cache_file._load_index())  # type: ignore[union-attr]
    except Exception:  # no disk cache (refused directory, in-memory module): nothing to share between processes
        return True


def _loop_cached(plant: ParametricPlant) -> bool:
    """True when numba's disk cache already holds the plant's loop."""
    from .engine import _engine
    from .plant_kernel import compile_plant

    return _disk_cached(_engine(compile_plant(plant)).rollout_kernel)


def _law_cached(law: FastLaw, plant: ParametricPlant) -> bool:
    """True when the law's generated module is in the private cache and numba's disk cache holds its rhs."""
    from .. import cache as _cache
    from .law_kernel import _MEMO, law_cache_key

    if (id(law), id(plant)) in _MEMO:  # compiled in this process already
        return True
    mod = _cache.load_module(law_cache_key(law, plant), "numba")
    return mod is not None and _disk_cached(mod.rhs)


def _run_job(i: int) -> tuple[str, float]:
    """Job ``i`` of :data:`_JOBS` (module-level, for the forked workers): its label and seconds."""
    from .engine import fast_rollout
    from .law_kernel import compile_law

    assert _JOBS is not None
    job = _JOBS[i]
    w0 = time.perf_counter()
    if job[0] == "loop":
        _, plant, controller, q0, qd0, t0, dt = job
        fast_rollout(plant, controller, q0, qd0, t_final=t0 + dt, dt=dt, **({"t0": t0} if t0 else {}))
    else:
        _, plant, law = job
        compile_law(law, plant)
    return f"{i}: {_label(job)}", time.perf_counter() - w0


def _label(job: tuple) -> str:
    if job[0] == "loop":
        return f"loop, plant and ports, with the {type(job[2]).__name__}'s law"
    return f"law {type(job[2].law).__name__}"


@refuses_text()
def precompile(
    items: Sequence[tuple[Any, ...]],
    *,
    dt: float,
    workers: int | None = None,
) -> dict[str, float]:
    """Compile the kernels of a study's controllers in ``workers`` forked processes when the cache is cold.

    Does nothing when numba is missing, one worker is asked for, or fewer than two kernels are
    missing from the caches: each plant's loop is checked in numba's disk cache and each law's
    generated module in the private cache and its ``rhs`` in numba's (a warm loop does not mean a
    new plan's laws are compiled).  Kernels found there load on first use, as without this call.
    Results do not depend on it: the kernels are the ones the study would compile, loaded from
    the private cache instead.

    Parameters
    ----------
    items : sequence of (plant, controller, q0, qd0, t0)
        Every controller of the study with its model (:class:`~ukdyn.control.ParametricPlant`),
        an initial state q0, q'0 (ndarray, shape (n,)) on which one step of the loop runs (the
        plan's initial state) and the initial time t0 (s).  Controllers that
        :func:`~.engine.coverage` refuses are skipped.
    dt : float
        Step Δt (s) of the study.
    workers : int, optional
        Processes (default ``os.cpu_count()``, at most the number of kernels).

    Returns
    -------
    dict of str to float
        :data:`LAST_TIMINGS`: seconds per compiled kernel and the elapsed ``"wall"`` time (empty
        when there was nothing to do).

    Raises
    ------
    ArgumentError
        For a step ``dt`` that is not a number > 0.
    """
    global _JOBS
    from .engine import coverage

    if isinstance(dt, bool) or not isinstance(dt, (int, float)) or not float(dt) > 0 or not np.isfinite(dt):
        raise ArgumentError(f"dt must be a number > 0 (s), the study's step, got {dt!r}")
    dt = float(dt)
    LAST_TIMINGS.clear()
    loops: dict[int, tuple] = {}
    laws: dict[tuple[int, int, int], tuple] = {}
    for plant, controller, q0, qd0, t0 in items:
        if coverage(controller) is not None:
            continue
        law = _compiled_law(controller)
        best = loops.get(id(plant))
        if best is None or (law is None and _compiled_law(best[2]) is not None):
            loops[id(plant)] = ("loop", plant, controller, q0, qd0, float(t0), dt)  # prefer one without a law
        if law is not None:  # one job per generated module: the inputs of compile_system
            laws.setdefault(_module_inputs(law, plant), ("law", plant, law))
    if resolve_workers(workers, len(loops) + len(laws)) < 2:
        return {}
    cold = [job for job in loops.values() if not _loop_cached(job[1])]
    for job in cold:  # a cold loop's own controller compiles its law in the loop's job
        own = _compiled_law(job[2])
        if own is not None:
            laws.pop(_module_inputs(own, job[1]), None)
    # laws not yet compiled: a warm loop does not mean that a new plan's laws are (each is checked)
    jobs = cold + [job for job in laws.values() if not _law_cached(job[2], job[1])]  # the longest (loops) first
    n = resolve_workers(workers, len(jobs))
    if n < 2:
        return {}
    w0 = time.perf_counter()
    _JOBS = jobs
    try:
        for label, sec in fork_map(_run_job, list(range(len(jobs))), n):
            LAST_TIMINGS[label] = sec
    finally:
        _JOBS = None
    LAST_TIMINGS["wall"] = time.perf_counter() - w0
    return dict(LAST_TIMINGS)
