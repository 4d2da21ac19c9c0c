"""The entry points of a generated module: the single rollout and the batch drivers.

Written here as ordinary Python (linted, readable); :func:`source` gives their text, which the
generator appends to every module with the lane count ``VW`` written in as a number.  They call
the functions that the printers generate into the same module (``_run``, ``_runv``, the sizes
``NU``, ``NY``, numba's ``_jit`` and ``_nthreads``); the stand-ins below only name them here.
"""

import functools
import inspect
import re

import numpy as np

from .layout import VW

__all__ = ["source"]

NU = 0  # stand-ins for the names of the generated module (see the module docstring)
NY = 0


def _jit(f):
    return f


def _nthreads():
    return 1


def _run(*args):
    raise NotImplementedError("the generated module defines _run")


def _runv(*args):
    raise NotImplementedError("the generated module defines _runv")


def rollout(z0, p, s, t0, dt, nsteps, Z, U, acc):
    # ``record`` a run-time bool (not a literal): the compile of _run for this call serves _batch too
    return _run(z0, p, s, t0, dt, nsteps, Z, U, acc, True, np.empty(z0.shape[0]))


@_jit
def _batch(Z0, P, S0, t0, dt, nsteps, Zf, acc, status, fail_step, g0, g1):
    # chunks g0 .. g1 - 1 of VW rollouts on the SIMD lanes (_runv); a flagged rollout (failure or
    # pseudoinverse fallback) is rerun alone by _run, which reports the error code and step
    nb = Z0.shape[0]
    dummy = np.empty((1, 1))
    for g in range(g0, g1):
        b0 = VW * g
        nl = min(VW, nb - b0)
        _runv(Z0, P, S0, t0, dt, nsteps, Zf, acc, status, b0, nl)
        for b in range(b0, b0 + nl):
            if status[b] != 0:
                a = np.zeros(NY if NY > 0 else 1)
                code, step = _run(Z0[b], P[b], S0.copy(), t0, dt, nsteps, dummy, dummy, a, nsteps < 0, Zf[b])
                status[b] = code
                fail_step[b] = step
                for r in range(NY):
                    acc[b, r] = a[r]
            else:
                fail_step[b] = nsteps
    return 0


@_jit
def _batch_all(Z0, P, S0, t0, dt, nsteps, Zf, acc, status, fail_step, b0, b1):
    # rollouts b0 .. b1 - 1, whole trajectories into Zf (B, nsteps + 1, 2n)
    U = np.empty((nsteps + 1, NU if NU > 0 else 1))
    for b in range(b0, b1):
        a = np.zeros(NY if NY > 0 else 1)
        code, step = _run(Z0[b], P[b], S0.copy(), t0, dt, nsteps, Zf[b], U, a, nsteps >= 0, Zf[b, nsteps])
        status[b] = code
        fail_step[b] = step
        for r in range(NY):
            acc[b, r] = a[r]
    return 0


def _parallel(kernel, n, args):
    # kernel(*args, i0, i1) on pieces of range(n), on numba's threads (the kernels release the GIL);
    # no parallel loop for numba to compile around the kernels
    nt = min(_nthreads(), n)
    if nt <= 1:
        return kernel(*args, 0, n)
    from concurrent.futures import ThreadPoolExecutor
    k = max(1, n // (4 * nt))
    with ThreadPoolExecutor(nt) as ex:
        for f in [ex.submit(kernel, *args, i, min(i + k, n)) for i in range(0, n, k)]:
            f.result()
    return 0


def rollout_batch(Z0, P, S0, t0, dt, nsteps, Zf, acc, status, fail_step):
    return _parallel(_batch, (Z0.shape[0] + VW - 1) // VW, (Z0, P, S0, t0, dt, nsteps, Zf, acc, status, fail_step))


def rollout_batch_all(Z0, P, S0, t0, dt, nsteps, Zf, acc, status, fail_step):
    return _parallel(_batch_all, Z0.shape[0], (Z0, P, S0, t0, dt, nsteps, Zf, acc, status, fail_step))


_FUNCTIONS = (rollout, _batch, _batch_all, _parallel, rollout_batch, rollout_batch_all)


@functools.lru_cache(maxsize=None)
def source(lanes: int = VW) -> str:
    """The text of the drivers for the generated module, ``VW`` replaced by ``lanes``."""
    texts = [re.sub(r"\bVW\b", str(lanes), inspect.getsource(f)) for f in _FUNCTIONS]
    return "\n\n" + "\n\n".join(texts)
