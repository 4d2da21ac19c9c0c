"""The Jacobi pseudoinverse that every generated module carries (its text is copied there).

``_sym_pinv_apply`` is the fallback of the generated Udwadia–Kalaba solves when the certified
factorization of K = G Gᵀ fails (rank lost or in doubt, :func:`ukdyn.fast._emit.psd_solve`).
It is written here as ordinary Python, so that it is linted and can be run and tested alone;
:func:`source` gives its text, which the generator puts into the module unchanged (under numba's
``_jit`` there, the identity here).  The C printer mirrors it operation for operation.
"""

import functools
import inspect
import math

import numpy as np

__all__ = ["source"]


def _jit(f):
    return f


@_jit
def _sym_pinv_apply(a, v, rtol):
    """K⁺ v for symmetric PSD K = ``a`` (overwritten) by cyclic Jacobi; eigenvalues <= rtol·λ_max
    count as zero.  Plain loops and ``np.empty`` only (no np.eye/copy/zeros: less for numba to compile)."""
    m = a.shape[0]
    V = np.empty((m, m))
    for i in range(m):
        for j in range(m):
            V[i, j] = 0.0
        V[i, i] = 1.0
    for _sweep in range(60):
        off = 0.0
        diag = 0.0
        for i in range(m):
            diag += a[i, i] * a[i, i]
            for j in range(i + 1, m):
                off += a[i, j] * a[i, j]
        if off <= 1e-36 * diag or off == 0.0:
            break
        for i in range(m - 1):
            for j in range(i + 1, m):
                if a[i, j] != 0.0:
                    theta = (a[j, j] - a[i, i]) / (2.0 * a[i, j])
                    tt = (1.0 if theta >= 0.0 else -1.0) / (abs(theta) + math.sqrt(theta * theta + 1.0))
                    c = 1.0 / math.sqrt(tt * tt + 1.0)
                    sn = tt * c
                    for k in range(m):
                        aki = a[k, i]
                        akj = a[k, j]
                        a[k, i] = c * aki - sn * akj
                        a[k, j] = sn * aki + c * akj
                    for k in range(m):
                        aik = a[i, k]
                        ajk = a[j, k]
                        a[i, k] = c * aik - sn * ajk
                        a[j, k] = sn * aik + c * ajk
                    for k in range(m):
                        vki = V[k, i]
                        vkj = V[k, j]
                        V[k, i] = c * vki - sn * vkj
                        V[k, j] = sn * vki + c * vkj
    wmax = 0.0
    for i in range(m):
        if a[i, i] > wmax:
            wmax = a[i, i]
    x = np.empty(m)
    for i in range(m):
        x[i] = 0.0
    if wmax <= 0.0:
        return x
    for k in range(m):
        if a[k, k] > rtol * wmax:
            c = 0.0
            for i in range(m):
                c += V[i, k] * v[i]
            c = c / a[k, k]
            for i in range(m):
                x[i] += c * V[i, k]
    return x


@functools.lru_cache(maxsize=None)
def source() -> str:
    """The text of :func:`_sym_pinv_apply` for the generated module (with its ``@_jit`` decorator)."""
    return "\n" + inspect.getsource(_sym_pinv_apply)
