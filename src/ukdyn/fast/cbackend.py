"""Optional ahead-of-time C path for the single rollout: the generated kernels, printed as C.

numba's compile of the generated module is most of a cold start (its type inference and
lowering grow with the size of the straight-line closed loop).  When a C compiler is on the
machine (``$CC``, else ``cc`` or ``gcc``), ``compile_system(..., backend="c")`` prints the same
functions (``prepare``, ``timeblock``, ``_rhs``, ``outputs``, ``posres``, the Jacobi pseudoinverse
and the RK rollout ``_run``) as C from the generated Python text (its syntax tree), compiles them
with ``-O2 -ffp-contract=off`` (no fused multiply-add, no fast-math: every operation is the IEEE
operation of the Python text, integer powers by numba's square-and-multiply), and runs the rollout
through :mod:`ctypes`; the numbers are those of the numba path, bit for bit.  The C text is
printed by :mod:`ukdyn.fast.printers.c`; this module builds, caches and loads it.  Without a compiler,
``backend="c"`` falls back to numba with a :class:`~ukdyn.fast.BackendNotice`.

The shared library lives in the private cache directory next to the module, with an index record
(SHA-256 of the library, HMAC under the cache secret, as :mod:`ukdyn.fast.cache`) that is checked
before the library is loaded.
"""

from __future__ import annotations

import ctypes
import hashlib
import hmac
import json
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np

from . import cache as _cache
from .printers.c import c_source
from .spec import ClosedLoopSpec

__all__ = ["c_compiler", "c_source", "CRollout", "load_or_build"]

CFLAGS = ("-O2", "-fPIC", "-shared", "-ffp-contract=off", "-fno-fast-math", "-fno-math-errno", "-std=c99")


def c_compiler() -> str | None:
    """Path of the C compiler (``$CC``, ``cc`` or ``gcc``), or None."""
    for cand in (os.environ.get("CC"), "cc", "gcc"):
        if cand:
            path = shutil.which(cand)
            if path:
                return path
    return None


# ---------------------------------------------------------------- build, cache, load
_DP = ctypes.POINTER(ctypes.c_double)


class CRollout:
    """``rollout(z0, p, s, t0, dt, nsteps, Z, U, acc) -> (code, step)`` of the C library."""

    def __init__(self, lib: ctypes.CDLL, n: int) -> None:
        self._lib = lib
        self._f = lib.ukdyn_rollout
        self._f.restype = ctypes.c_int
        self._f.argtypes = [
            _DP,
            _DP,
            _DP,
            ctypes.c_double,
            ctypes.c_double,
            ctypes.c_long,
            _DP,
            _DP,
            _DP,
            ctypes.c_int,
            _DP,
            ctypes.POINTER(ctypes.c_long),
        ]
        self._nz = 2 * n
        self._fb = lib.ukdyn_rollout_batch
        self._fb.restype = ctypes.c_int
        lp = ctypes.POINTER(ctypes.c_int64)
        self._fb.argtypes = [
            _DP,
            _DP,
            _DP,
            ctypes.c_double,
            ctypes.c_double,
            ctypes.c_long,
            _DP,
            ctypes.c_int,
            _DP,
            lp,
            lp,
            ctypes.c_long,
            ctypes.c_long,
        ]

    def batch(
        self,
        Z0: np.ndarray,
        P: np.ndarray,
        S0: np.ndarray,
        t0: float,
        dt: float,
        nsteps: int,
        Zout: np.ndarray,
        store_all: bool,
        acc: np.ndarray,
        status: np.ndarray,
        fail: np.ndarray,
        threads: int,
    ) -> None:
        """Rollouts of the batch on ``threads`` threads (ctypes releases the GIL); ``Zout`` (B, 2n) of
        final states or (B, N+1, 2n) of trajectories, ``acc`` (B, n_y), ``status`` and ``fail`` int64 (B,)."""
        for a in (status, fail):
            if a.dtype != np.int64 or not a.flags.c_contiguous:
                raise ValueError("C batch: status and fail must be C-contiguous int64")
        Z0 = np.ascontiguousarray(Z0, dtype=float)
        P = np.ascontiguousarray(P, dtype=float)
        S0 = np.ascontiguousarray(S0, dtype=float)
        B = Z0.shape[0]
        lp = ctypes.POINTER(ctypes.c_int64)
        args = (
            Z0.ctypes.data_as(_DP),
            P.ctypes.data_as(_DP) if P.size else ctypes.cast(0, _DP),
            S0.ctypes.data_as(_DP),
            t0,
            dt,
            nsteps,
            self._ptr(Zout),
            int(store_all),
            self._ptr(acc),
            status.ctypes.data_as(lp),
            fail.ctypes.data_as(lp),
        )
        nt = max(1, min(threads, B))
        if nt == 1:
            if self._fb(*args, 0, B) != 0:
                raise MemoryError("C batch: no memory for the input scratch")
            return
        from concurrent.futures import ThreadPoolExecutor

        k = max(1, B // (4 * nt))
        with ThreadPoolExecutor(nt) as ex:
            for f in [ex.submit(self._fb, *args, i, min(i + k, B)) for i in range(0, B, k)]:
                if f.result() != 0:
                    raise MemoryError("C batch: no memory for the input scratch")

    @staticmethod
    def _ptr(a: np.ndarray) -> object:
        if a.dtype != np.float64 or not a.flags.c_contiguous or not a.flags.writeable:
            raise ValueError("C rollout: arrays must be writable C-contiguous float64")
        return a.ctypes.data_as(_DP)

    def __call__(
        self,
        z0: np.ndarray,
        p: np.ndarray,
        s: np.ndarray,
        t0: float,
        dt: float,
        nsteps: int,
        Z: np.ndarray,
        U: np.ndarray,
        acc: np.ndarray,
    ) -> tuple[int, int]:
        z0 = np.ascontiguousarray(z0, dtype=float).copy()
        p = np.ascontiguousarray(p, dtype=float).copy()
        zout = np.empty(self._nz)
        step = ctypes.c_long(0)
        code = self._f(
            self._ptr(z0),
            self._ptr(p),
            self._ptr(s),
            t0,
            dt,
            nsteps,
            self._ptr(Z),
            self._ptr(U),
            self._ptr(acc),
            1,
            self._ptr(zout),
            ctypes.byref(step),
        )
        return int(code), int(step.value)


def _compile(cc: str, src: str, out: Path) -> None:
    with tempfile.TemporaryDirectory(dir=out.parent, prefix=".tmp-c") as tmp:
        cfile = Path(tmp) / "k.c"
        cfile.write_text(src)
        so = Path(tmp) / "k.so"
        r = subprocess.run([cc, *CFLAGS, "-o", str(so), str(cfile), "-lm"], capture_output=True, text=True)
        if r.returncode != 0:
            raise RuntimeError(f"C compiler failed ({cc}): {r.stderr[-2000:]}")
        os.chmod(so, 0o600)
        os.replace(so, out)


def load_or_build(key: str, spec: ClosedLoopSpec | None, py_source: str | None, n: int) -> tuple[CRollout | None, float, bool]:
    """The C rollout of cache entry ``key`` (built when missing and ``spec`` is given).

    Returns (rollout or None, seconds spent in the C compiler, loaded from the cache).  None when
    there is no C compiler, no private cache directory, or the printer/compiler refuses (the caller
    keeps the numba path).
    """
    import time

    cc = c_compiler()
    d = _cache.private_cache_dir(warn=False)
    if cc is None or d is None:
        return None, 0.0, False
    so, idx = d / f"k_{key}_c.so", d / f"k_{key}_c.idx"
    if os.path.exists(so) and os.path.exists(idx):
        try:
            data = _cache._read_private(so)
            rec = json.loads(_cache._read_private(idx).decode("utf-8"))
            digest = hashlib.sha256(data).hexdigest()
            ok = (
                isinstance(rec, dict)
                and rec.get("key") == key
                and hmac.compare_digest(str(rec.get("hmac", "")), _cache._tag(_cache._secret(d), key, "c", digest))
                and hmac.compare_digest(digest, str(rec.get("sha256", "")))
            )
            if ok:
                return CRollout(ctypes.CDLL(str(so)), n), 0.0, True
            _cache._warn(f"discarding the cached C kernel {so.name}: its index record does not match; it is rebuilt")
        except (OSError, ValueError) as exc:
            _cache._warn(f"discarding the cached C kernel {so.name}: {exc}; it is rebuilt")
        _cache._remove(d, so.name, idx.name)
    if spec is None or py_source is None:
        return None, 0.0, False
    try:
        src = c_source(spec, py_source)
    except (ValueError, KeyError):
        return None, 0.0, False
    w = time.perf_counter()
    try:
        _compile(cc, src, so)
    except (RuntimeError, OSError) as exc:
        _cache._warn(f"the C kernel did not build ({exc}); using numba")
        return None, time.perf_counter() - w, False
    dt = time.perf_counter() - w
    digest = hashlib.sha256(_cache._read_private(so)).hexdigest()
    rec = {"key": key, "backend": "c", "sha256": digest, "hmac": _cache._tag(_cache._secret(d), key, "c", digest)}
    _cache._write_private(d, idx.name, json.dumps(rec).encode("utf-8"))
    return CRollout(ctypes.CDLL(str(so)), n), dt, False
