"""Compiled closed-loop systems: single and batched fixed-step rollouts."""

from __future__ import annotations

import math
import os
import sys
import threading
import time
import warnings
from dataclasses import dataclass, field
from types import ModuleType
from typing import TYPE_CHECKING, Callable, Mapping, Sequence

import numpy as np
import sympy as sp

from .. import errors as _errors
from ..integrators import RK4, ButcherTableau
from ..inverse import TrackingLaw
from ..model import MechanicalSystem
from ..results import TimeHistory
from ..status import Status
from ..simulate import time_grid
from ..validation import as_float, as_float_array
from . import cache as _cache
from .build import angle_state, build_spec, cache_key, parameter_table
from .codegen import ERRORS, generate_source, header
from ..errors import ArgumentError
from ..validation import refuses_text

if TYPE_CHECKING:
    from .cbackend import CRollout

__all__ = ["CompiledSystem", "FastResult", "BatchResult", "compile_system", "available_backends", "BackendNotice"]


class BackendNotice(UserWarning):
    """Issued once when the requested compiled backend is missing and the pure path is used."""


_NOTICED: set[str] = set()
_NUMBA_LOAD_LOCK = threading.RLock()  # the lazy numba flavour of a CompiledSystem is loaded under it

C_BATCH_STEPS = 1_000_000
"""After ``backend="auto"`` chose the C rollout, a batch of fewer rollout steps than this (B × N)
runs on the C kernel's threads, a larger one on numba's SIMD kernel.  The C kernel takes about
0.5 µs (paper model) to 5 µs (bicycle) per step, under a few seconds for such a batch, against
5–40 s for numba's first compile of the SIMD kernel, which is 2–4× faster per rollout afterwards
(and kept in numba's disk cache).  Either way each result equals its single rollout bit for bit."""


def available_backends() -> tuple[str, ...]:
    """Backends usable in this environment: ``("numba", "python")`` or ``("python",)``."""
    try:
        import numba  # noqa: F401
    except Exception:  # any import failure (missing, broken llvmlite, numpy mismatch) means unavailable
        return ("python",)
    return ("numba", "python")


def _resolve_backend(backend: str, cache: bool = True) -> str:
    """The backend of the single rollout: ``"c"``, ``"numba"`` or ``"python"``.

    ``"auto"`` is ``"c"`` when a C compiler is on the machine and the cache is on (the library
    lives in the private cache); numba's import is then left to the first batch.
    """
    if not isinstance(backend, str) or backend not in ("auto", "numba", "python", "c"):
        raise ArgumentError(f"backend must be 'auto', 'numba', 'python' or 'c', got {backend!r}")
    if backend == "python":
        return "python"
    if backend in ("c", "auto"):
        from . import cbackend

        if cbackend.c_compiler() is not None and (cache or backend == "c"):
            return "c"
        if backend == "c" and "c" not in _NOTICED:
            _NOTICED.add("c")
            warnings.warn(
                "ukdyn.fast: no C compiler found ($CC, cc, gcc); the single rollout is compiled by numba instead (same numbers)",
                BackendNotice,
                stacklevel=3,
            )
    if "numba" in available_backends():
        return "numba"
    if "numba" not in _NOTICED:
        _NOTICED.add("numba")
        warnings.warn(
            "ukdyn.fast: numba is not installed, using the pure-Python/NumPy kernels "
            "(same numbers, slower); pip install 'ukdyn[fast]' for the compiled path",
            BackendNotice,
            stacklevel=3,
        )
    return "python"


def _fallback_backend() -> str:
    return "numba" if "numba" in available_backends() else "python"


def _flavour(mod: ModuleType, frm: str, key: str, backend: str, cache: bool) -> ModuleType:
    """The generated module ``mod`` of backend ``frm`` (its verified text) for another ``backend``:
    the two texts differ in their header only (:func:`ukdyn.fast.codegen.generate_source`)."""
    src = str(mod._UKDYN_SOURCE)
    old = header(frm)
    if old not in src:
        raise RuntimeError("ukdyn.fast: the generated module has no header of its backend")
    new_src = src.replace(old, header(backend), 1)
    out = (_cache.load_module(key, backend) or _cache.write_module(key, backend, new_src)) if cache else None
    return out if out is not None else _cache.memory_module(key, backend, new_src)


@dataclass(frozen=True, eq=False, kw_only=True)
class FastResult(TimeHistory):
    """One compiled rollout (time-major arrays).

    Attributes
    ----------
    t : ndarray, shape (N+1,)
        Grid times (s); a failed rollout ends at the grid point of its failure.
    q, qd : ndarray, shape (N+1, n)
    u : ndarray, shape (N+1, n_u) or None
        Inputs of the tracking law at the grid points (NaN at the last point of a failed rollout).
    rms : dict of str to float
        RMS over t^1..t^N of each requested output (Eq. (100) for ``y - eta(t)``); NaN when
        the rollout failed.
    status : Status
        :attr:`~ukdyn.status.Status.SUCCESS` (0), else the member of the kernel's error code
        (:data:`ukdyn.fast.codegen.ERRORS`: e.g. ``BLOWUP`` 7, ``DRIFT`` 8).
    message : str
        ``"integration finished"``, or the failure with its time, state and what to try.
    backend : str
    """

    q: np.ndarray
    qd: np.ndarray
    u: np.ndarray | None
    rms: dict[str, float]
    backend: str

    @property
    def z(self) -> np.ndarray:
        """State z = [q; q'] (Eq. (91)), shape (N+1, 2n)."""
        return np.hstack([self.q, self.qd])

    @classmethod
    def _of(cls, **fields: object) -> FastResult:
        """The result of a successful run, every field given (``status`` a :class:`Status` already):
        what the frozen dataclass's ``__init__`` and ``__post_init__`` would store, without their cost."""
        r = object.__new__(cls)
        r.__dict__.update(fields)
        return r


@dataclass(frozen=True, eq=False)
class BatchResult:
    """Many rollouts of one compiled system.

    Attributes
    ----------
    t : ndarray, shape (N+1,)
        The time grid t^0..t^N in seconds, shared by every rollout.
    z_final : ndarray, shape (B, 2n)
        Final state [q, q'] of each rollout (NaN where it failed), in the units of the
        coordinates and of their rates.
    z : ndarray, shape (B, N+1, 2n) or None
        Full trajectories (``store="all"``); None with ``store="final"``.
    rms : dict of str to ndarray (B,)
        RMS over t^1..t^N of each requested output per rollout, in the output's units
        (Eq. (100) for ``y - eta(t)``); NaN where the rollout failed.
    status : ndarray of int, shape (B,)
        The :class:`~ukdyn.status.Status` code of each rollout: 0 on success, else the error
        code of :data:`ukdyn.fast.codegen.ERRORS` (:meth:`statuses` gives the members).
    fail_time : ndarray, shape (B,)
        Time of the failed step in seconds (NaN for successful rollouts).
    params : ndarray, shape (B, n_p)
        The parameter vector of each rollout, columns in ``parameter_names`` order.
    parameter_names : tuple of str
        Names of the n_p parameters (the columns of ``params``).
    wall_time : float
        Seconds spent in the batched loop.
    messages : dict of int to str
        The text of every status code present in ``status`` (``"integration finished"`` for 0).
    """

    t: np.ndarray
    z_final: np.ndarray
    z: np.ndarray | None
    rms: dict[str, np.ndarray]
    status: np.ndarray
    fail_time: np.ndarray
    params: np.ndarray
    parameter_names: tuple[str, ...]
    wall_time: float
    messages: dict[int, str] = field(default_factory=dict)

    @property
    def success(self) -> np.ndarray:
        return self.status == 0

    def statuses(self) -> list[Status]:
        """The :class:`~ukdyn.status.Status` member of every rollout, in batch order."""
        return [Status(int(c)) for c in self.status]


_DONE = "integration finished"


def _message(code: int) -> str:
    return _DONE if code == 0 else ERRORS[code][1]


def _failure_text(code: int, t: float, z: np.ndarray) -> str:
    return f"at t = {t:.6g}: {ERRORS[code][1]} (state z = {np.asarray(z).tolist()})"


def _raise(code: int, t: float, z: np.ndarray) -> None:
    cls = getattr(_errors, ERRORS[code][0])
    raise cls(_failure_text(code, t, z))


@refuses_text(text=("backend", "key", "source_path"), keyed=("defaults", "timings"))
class CompiledSystem:
    """A closed loop compiled from its symbolic model (see :func:`compile_system`).

    Built by :func:`compile_system`; the constructor is not meant to be called directly.

    Parameters
    ----------
    module : module
        The generated kernel module (``rollout``, ``rhs``, ``prepare``, ``NU``, ``PARAM_NAMES``,
        ``OUTPUT_NAMES``, ...), loaded from the cache or from memory.
    backend : {"numba", "python", "c"}
        Backend of the single rollout (``"c"`` with ``c_rollout``).
    key : str
        Cache key of the symbolic inputs (24 hex digits, :func:`ukdyn.fast.build.cache_key`).
    n : int
        Number of generalised coordinates of the plant (the state z = [q, q'] has 2n entries).
    defaults : mapping of str to float
        Default value of every parameter named by the module, in the model's units.
    angle0 : ndarray, shape (2,)
        Initial angle-unwrapping state [φ(t0), branch offset], both in rad, of a Plan
        reference (zeros otherwise); each rollout starts from a copy.
    from_cache : bool
        True when the generated module was found on disk.
    build_time : float
        Seconds spent in :func:`compile_system`.
    source_path : str
        File of the generated module (``"<memory>"`` without one).
    tableau : ButcherTableau
        Explicit Runge–Kutta tableau of the generated loop (Eqs. (94)–(95) for RK4).
    timings : mapping of str to float, optional
        Seconds per build phase so far (see the ``timings`` attribute).
    c_rollout : CRollout, optional
        The single rollout of the C library of :mod:`ukdyn.fast.cbackend` (``backend="c"``).

    Attributes
    ----------
    backend : str
        ``"numba"``, ``"python"`` or ``"c"`` (single rollout from the C library of
        :mod:`ukdyn.fast.cbackend`; :meth:`rhs` through the numba flavour of the generated module,
        loaded on first use, or the pure one without numba; batches on the C kernel's threads, or on
        numba's SIMD kernel for a large batch when ``compile_system`` was given ``backend="auto"``).
    key : str
        Cache key.
    parameter_names : tuple of str
    default_parameters : ndarray, shape (n_p,)
    from_cache : bool
        True when the generated module was found on disk.
    build_time : float
        Seconds spent in :func:`compile_system` (symbolic derivation, code
        generation, compile or cache load; numba's JIT finishes on first call).
    timings : dict of str to float
        Seconds per phase: ``"key"`` (cache key of the symbolic inputs), ``"spec"``
        (symbolic derivation: ukdyn's index-one forms and the tracking law's forces),
        ``"codegen"`` (source generation), ``"load"`` (write/verify/import the module),
        ``"cc"`` and ``"c_load"`` (C compiler and library load, C path only), then,
        filled by the first call of each, ``"jit_rollout"`` and ``"jit_batch"`` (numba's
        compile, or its disk-cache load, plus that first short run) and, on the C path,
        ``"load_numba"`` (the numba flavour of the module, on the first :meth:`rhs` or
        numba batch).  A module found in the cache has no ``"spec"``/``"codegen"`` entries.
    """

    def __init__(
        self,
        module: object,
        *,
        backend: str,
        key: str,
        n: int,
        defaults: Mapping[str, float],
        angle0: np.ndarray,
        from_cache: bool,
        build_time: float,
        source_path: str,
        tableau: ButcherTableau,
        timings: Mapping[str, float] | None = None,
        c_rollout: CRollout | None = None,
    ) -> None:
        import types

        if not isinstance(module, types.ModuleType):
            raise ArgumentError(
                f"module must be a generated kernel module (CompiledSystem is built by "
                f"compile_system), got {type(module).__name__}"
            )
        if not isinstance(backend, str) or backend not in ("numba", "python", "c"):
            raise ArgumentError(f"backend must be 'numba', 'python' or 'c', got {backend!r:.60}")
        self._m = module
        self._c = c_rollout
        self._rollout = c_rollout if c_rollout is not None else module.rollout  # type: ignore[attr-defined]
        self.timings: dict[str, float] = dict(timings or {})
        self.backend = backend
        self.key = key
        self.n = n
        self.n_inputs = int(module.NU)  # type: ignore[attr-defined]
        self.parameter_names: tuple[str, ...] = tuple(module.PARAM_NAMES)  # type: ignore[attr-defined]
        self.output_names: tuple[str, ...] = tuple(module.OUTPUT_NAMES)  # type: ignore[attr-defined]
        missing = [nm for nm in self.parameter_names if nm not in defaults]
        if missing:
            raise _errors.ParameterError(f"no values for parameters {missing}")
        self.default_parameters = np.array([defaults[nm] for nm in self.parameter_names], dtype=float)
        self._angle0 = np.asarray(angle0, dtype=float)
        self.from_cache = from_cache
        self.build_time = build_time
        self.source_path = source_path
        self.tableau = tableau
        self._module_backend = backend  # of the module (batches, rhs); ``backend`` becomes "c" with a C rollout
        # with the C rollout the module is the pure-Python text (no numba import on a cached start); the
        # numba flavour of the same text serves rhs() and, after backend="auto", the batches: built on first use
        self._numba_loader: Callable[[], ModuleType | None] | None = None
        self._numba_mod: ModuleType | None = module if backend == "numba" else None  # type: ignore[assignment]
        self._batch_numba = False  # backend="auto" with the C rollout: batches on numba's SIMD kernel
        self._grids: dict[tuple[object, object, object], tuple[int, np.ndarray]] = {}  # see _grid

    def _numba_module(self) -> ModuleType | None:
        """The numba flavour of the generated module (loaded on first use), or None without numba."""
        if self._numba_mod is None and self._numba_loader is not None:
            with _NUMBA_LOAD_LOCK:  # threads sharing this system (a threaded Dask worker) load it once
                loader = self._numba_loader
                if self._numba_mod is None and loader is not None:
                    w0 = time.perf_counter()
                    self._numba_mod = loader()
                    self._numba_loader = None
                    self.timings["load_numba"] = time.perf_counter() - w0
        return self._numba_mod

    def __repr__(self) -> str:
        return (
            f"CompiledSystem(n={self.n}, n_u={self.n_inputs}, backend={self.backend!r}, key={self.key!r}, "
            f"parameters={self.parameter_names})"
        )

    # ------------------------------------------------------------- helpers
    def parameters(self, params: Mapping[str, float] | Sequence[float] | np.ndarray | None = None) -> np.ndarray:
        """Parameter vector in :attr:`parameter_names` order; a mapping overrides some defaults.

        Raises
        ------
        ParameterError
            For an unknown name (no silent fallback to a default).
        """
        if params is None:
            return self.default_parameters.copy()
        if isinstance(params, Mapping):
            unknown = sorted(set(params) - set(self.parameter_names))
            if unknown:
                raise _errors.ParameterError(f"unknown parameters {unknown}; the model has {self.parameter_names}")
            p = self.default_parameters.copy()
            for i, nm in enumerate(self.parameter_names):
                if nm in params:
                    p[i] = as_float(params[nm], f"parameter {nm!r}", finite=False)  # inf: a run-time failure code
            return p
        # a writable C copy: the compiled rollout is then typed once (as for the batch's reruns)
        p = np.array(as_float_array(params, "params", finite=False), dtype=float).reshape(-1)
        if p.shape != self.default_parameters.shape:
            raise _errors.ShapeError(
                f"params must have shape {self.default_parameters.shape} (order {self.parameter_names}), got {p.shape}"
            )
        return p

    def _check_initial(self, t0: float, z0: np.ndarray, p: np.ndarray, atol: float) -> None:
        posres = getattr(self._m, "posres", None)
        if posres is None or getattr(self._m, "NF", 1) == 0:  # NF: number of holonomic constraints f
            return
        # the plain-Python text of the generated function: no JIT compile for a one-off check
        f = np.asarray(getattr(posres, "py_func", posres)(t0, z0, p), dtype=float).reshape(-1)
        tol = atol * max(1.0, float(np.linalg.norm(z0[: self.n])))
        if f.size and np.max(np.abs(f)) > tol:
            raise _errors.ConstraintError(
                f"the initial state violates the plant's position constraints: f(q0) = {f.tolist()} "
                f"(tolerance {tol:.1e}), q0 = {z0[: self.n].tolist()}. The index-one form (Eqs. 13-17) keeps "
                "a violation constant, it never removes it: start on the constraint manifold, or pass "
                "check_initial=False to integrate the violated case on purpose"
            )

    def _z0(self, q0: object, qd0: object) -> np.ndarray:
        n = self.n
        if (
            type(q0) is np.ndarray
            and type(qd0) is np.ndarray
            and q0.dtype == np.float64
            and qd0.dtype == np.float64
            and q0.shape == (n,)
            and qd0.shape == (n,)
        ):
            # the common case, checked cheaply: a NaN or inf entry makes the sum NaN or inf (finite
            # entries whose sum overflows take the full check below, which accepts them)
            z = np.concatenate((q0, qd0))
            if math.isfinite(sum(z.tolist())):
                return z
        return self._z0_checked(q0, qd0)

    def _z0_checked(self, q0: object, qd0: object) -> np.ndarray:
        q0 = as_float_array(q0, "q0").reshape(-1)
        qd0 = as_float_array(qd0, "qd0").reshape(-1)
        if q0.shape != (self.n,) or qd0.shape != (self.n,):
            raise _errors.ShapeError(f"q0 and qd0 must have shape ({self.n},), got {q0.shape} and {qd0.shape}")
        return np.concatenate([q0, qd0])

    # ------------------------------------------------------------- evaluation
    def rhs(
        self, t: float, z: np.ndarray, params: Mapping[str, float] | Sequence[float] | np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """z' = N(z, t) of the closed loop (Eq. (92)) and the inputs u at one state.

        Note: angle reference signals are unwrapped from the plan's initial
        heading, so evaluate at times near t0 or in increasing order.
        """
        out = np.empty(2 * self.n)
        u = np.zeros(max(self.n_inputs, 1))
        s = self._angle0.copy()
        p = self.parameters(params)
        m = self._numba_module() or self._m
        pp = np.empty(m.NPP)  # type: ignore[attr-defined]
        code = m.prepare(p, pp)  # type: ignore[attr-defined]
        if not code:
            code = m.rhs(float(t), np.ascontiguousarray(z, dtype=float), p, pp, s, out, u)  # type: ignore[attr-defined]
        if code:
            _raise(int(code), float(t), z)
        return out, u[: self.n_inputs]

    def rollout(
        self,
        q0: object,
        qd0: object,
        *,
        t_final: float,
        dt: float,
        t0: float = 0.0,
        params: Mapping[str, float] | Sequence[float] | np.ndarray | None = None,
        check_initial: bool = True,
        initial_atol: float = 1e-8,
    ) -> FastResult:
        """One fixed-step rollout, entirely inside the generated (compiled) loop.

        Parameters
        ----------
        q0, qd0 : array_like, shape (n,)
            Initial state.
        t_final, dt, t0 : float
            Final time, step and initial time (s); (t_final − t0)/dt must be a whole number.
        params : mapping, sequence or ndarray, optional
            Run-time parameter values (default: the model's).
        check_initial : bool
            Refuse an initial state off the plant's holonomic constraints, as
            :func:`ukdyn.simulate` does: the index-one form keeps a violation constant,
            it never removes it.  (Velocity-level constraints are not checked here.)
        initial_atol : float
            Tolerance of that check, scaled by max(1, ||q0||).

        Returns
        -------
        FastResult
            A failure during the run does not raise (the policy of :mod:`ukdyn.status`, as
            :func:`ukdyn.simulate`): the result ends at the grid point of the failure, with the
            kernel's code as its :class:`~ukdyn.status.Status` and the message of
            :data:`ukdyn.fast.codegen.ERRORS` with the time and the state;
            ``result.raise_for_status()`` raises the domain error instead.

        Raises
        ------
        UkdynError
            Bad input, before the run: shapes, parameters, an initial state off the constraints.
        """
        nsteps, t = self._grid(t_final, dt, t0)
        z0 = self._z0(q0, qd0)
        p = self.parameters(params)
        if check_initial:
            self._check_initial(float(t0), z0, p, float(initial_atol))
        Z = np.empty((nsteps + 1, 2 * self.n))
        U = np.empty((nsteps + 1, max(self.n_inputs, 1)))
        acc = np.zeros(max(len(self.output_names), 1))
        w0 = time.perf_counter()
        code, step = self._rollout(z0, p, self._angle0.copy(), float(t0), float(dt), int(nsteps), Z, U, acc)  # type: ignore[operator]
        if "jit_rollout" not in self.timings:
            self.timings["jit_rollout"] = time.perf_counter() - w0
        if code:
            # the grid points up to the failure (Z holds them; step 0 when prepare() failed)
            k = int(step)
            Z[0] = z0
            U[k:] = np.nan  # the inputs at the failing grid point were not (all) evaluated
            return FastResult(
                t=t[: k + 1],
                q=Z[: k + 1, : self.n],
                qd=Z[: k + 1, self.n :],
                u=U[: k + 1] if self.n_inputs else None,
                rms={nm: float("nan") for nm in self.output_names},
                status=Status(int(code)),
                message=_failure_text(int(code), float(t[k]), Z[k]),
                backend=self.backend,
            )
        rms = {nm: math.sqrt(acc[i] / nsteps) for i, nm in enumerate(self.output_names)}
        return FastResult._of(
            t=t,
            q=Z[:, : self.n],
            qd=Z[:, self.n :],
            u=U if self.n_inputs else None,
            rms=rms,
            status=Status.SUCCESS,
            message=_DONE,
            backend=self.backend,
        )

    def _grid(self, t_final: object, dt: object, t0: object) -> tuple[int, np.ndarray]:
        """N of :func:`ukdyn.simulate.time_grid` and the grid t^i = t0 + i·dt (Eq. (93)), a fresh array.

        Both are remembered for the last few float (t_final, dt, t0): a repeated call only copies the grid.
        """
        key = (t_final, dt, t0)
        hit = self._grids.get(key) if type(t_final) is float and type(dt) is float and type(t0) is float else None
        if hit is None:
            nsteps = time_grid(t_final, dt, t0=t0)  # type: ignore[arg-type]
            t = t0 + dt * np.arange(nsteps + 1)  # type: ignore[operator]
            if type(t_final) is float and type(dt) is float and type(t0) is float:
                if len(self._grids) >= 8:
                    self._grids.clear()
                self._grids[key] = hit = (nsteps, t)
            else:
                return nsteps, t
        return hit[0], hit[1].copy()

    def rollout_batch(
        self, q0: object, qd0: object, *, t_final: float, dt: float, t0: float = 0.0, params: object = None, store: str = "final"
    ) -> BatchResult:
        """Many rollouts at once, in parallel over the batch (numba's threads, all cores).

        With ``backend="c"`` every rollout runs the C kernel of :meth:`rollout` (threads, no
        numba compile); else numba's SIMD kernel.  After ``backend="auto"`` with a C compiler,
        a batch of fewer than :data:`C_BATCH_STEPS` rollout steps (B × N) runs the C kernel and
        a larger one numba's SIMD kernel (compiled on first use).  Either way each result equals
        its single rollout bit for bit.

        Parameters
        ----------
        q0, qd0 : array_like, shape (B, n) or (n,)
            Initial conditions (broadcast against the parameter sets).
        params : None, mapping of name to scalar or (B,) array, or ndarray (B, n_p) / (n_p,)
        store : {"final", "all"}
            Keep only final states (default, O(B) memory) or whole trajectories.

        Returns
        -------
        BatchResult
            Failed rollouts do not raise: see ``status`` and ``fail_time``.
        """
        if store not in ("final", "all"):
            raise ArgumentError(f"store must be 'final' or 'all', got {store!r}")
        nsteps = time_grid(t_final, dt, t0=t0)
        n = self.n
        Q0 = np.atleast_2d(as_float_array(q0, "q0", finite=False))  # a failed member gets a status code
        QD0 = np.atleast_2d(as_float_array(qd0, "qd0", finite=False))
        if isinstance(params, Mapping):
            unknown = sorted(set(params) - set(self.parameter_names))
            if unknown:
                raise _errors.ParameterError(f"unknown parameters {unknown}; the model has {self.parameter_names}")
            cols = [
                as_float_array(params.get(nm, d), f"parameter {nm!r}", finite=False).reshape(-1)
                for nm, d in zip(self.parameter_names, self.default_parameters)
            ]
            B = max([Q0.shape[0], QD0.shape[0], *(c.shape[0] for c in cols)])
            P = np.column_stack([np.broadcast_to(c, (B,)) for c in cols]) if cols else np.zeros((B, 0))
        elif params is None:
            B = max(Q0.shape[0], QD0.shape[0])
            P = np.broadcast_to(self.default_parameters, (B, self.default_parameters.size))
        else:
            P = np.atleast_2d(as_float_array(params, "params", finite=False))
            if P.shape[1] != self.default_parameters.size:
                raise _errors.ShapeError(
                    f"params must have {self.default_parameters.size} columns {self.parameter_names}, got {P.shape}"
                )
            B = max(Q0.shape[0], QD0.shape[0], P.shape[0])
        try:
            Z0 = np.hstack([np.broadcast_to(Q0, (B, n)), np.broadcast_to(QD0, (B, n))])
            # always a writable C copy: a read-only view (a broadcast B = 1 batch) would make numba
            # compile the whole rollout kernel a second time for read-only parameters
            P = np.array(np.broadcast_to(P, (B, P.shape[1])), dtype=float, order="C")
        except ValueError as exc:
            raise _errors.ShapeError(
                f"cannot broadcast q0 {Q0.shape}, qd0 {QD0.shape}, params {P.shape} to one batch: {exc}"
            ) from exc
        Z0 = np.ascontiguousarray(Z0)
        ny = max(len(self.output_names), 1)
        acc = np.zeros((B, ny))
        status = np.zeros(B, dtype=np.int64)
        fail = np.zeros(B, dtype=np.int64)
        Zall = np.empty((B, nsteps + 1, 2 * n)) if store == "all" else np.empty((1, 1, 1))
        Zf = np.zeros((B, 2 * n))
        w0 = time.perf_counter()
        big = B * nsteps >= C_BATCH_STEPS
        nbm = self._numba_module() if (self._c is None or (self._batch_numba and big)) else None
        if nbm is not None:
            fn = nbm.rollout_batch_all if store == "all" else nbm.rollout_batch  # type: ignore[attr-defined]
            fn(Z0, P, self._angle0.copy(), float(t0), float(dt), int(nsteps), Zall if store == "all" else Zf, acc, status, fail)
            zf = Zf
        elif self._c is not None:
            # the C library: each rollout by the scalar kernel of the single rollout, on threads
            nb = sys.modules.get("numba")
            nt = int(nb.get_num_threads()) if nb is not None else (os.cpu_count() or 1)
            self._c.batch(
                Z0,
                P,
                self._angle0.copy(),
                float(t0),
                float(dt),
                int(nsteps),
                Zall if store == "all" else Zf,
                store == "all",
                acc,
                status,
                fail,
                nt,
            )
            zf = Zf
        else:
            zf = np.empty((B, 2 * n))
            for b in range(B):
                Zb = np.empty((nsteps + 1, 2 * n))
                Ub = np.empty((nsteps + 1, max(self.n_inputs, 1)))
                a = np.zeros(ny)
                code, step = self._m.rollout(
                    Z0[b],
                    P[b],
                    self._angle0.copy(),
                    float(t0),
                    float(dt),
                    int(nsteps),  # type: ignore[attr-defined]
                    Zb,
                    Ub,
                    a,
                )
                status[b], fail[b], acc[b] = code, step, a
                zf[b] = Zb[-1]
                if store == "all":
                    Zall[b] = Zb
        wall = time.perf_counter() - w0
        self.timings.setdefault("jit_batch", wall)
        t = t0 + dt * np.arange(nsteps + 1)
        ok = status == 0
        if store == "all":
            z_final = Zall[:, -1, :].copy()
        else:
            z_final = zf
        z_final[~ok] = np.nan
        rms = {nm: np.where(ok, np.sqrt(acc[:, i] / nsteps), np.nan) for i, nm in enumerate(self.output_names)}
        fail_time = np.where(ok, np.nan, t0 + dt * fail)
        msgs = {int(c): _message(int(c)) for c in np.unique(status)}
        return BatchResult(
            t=t,
            z_final=z_final,
            z=Zall if store == "all" else None,
            rms=rms,
            status=status,
            fail_time=fail_time,
            params=P,
            parameter_names=self.parameter_names,
            wall_time=wall,
            messages=msgs,
        )


@refuses_text(text=("backend", "solve"), keyed=("outputs", "reference"))
def compile_system(
    system: MechanicalSystem,
    *,
    law: TrackingLaw | None = None,
    reference: object = None,
    outputs: Mapping[str, sp.Basic] | None = None,
    method: ButcherTableau = RK4,
    backend: str = "auto",
    cache: bool = True,
    solve: str = "uk",
) -> CompiledSystem:
    """Compile a symbolic plant (and optionally its tracking law and reference) into fast kernels.

    Parameters
    ----------
    system : MechanicalSystem
        The plant, e.g. ``tr.system.eliminate_constraints(on_manifold=True)``;
        remaining physical constraints are enforced by a generated UK solve.
    law : TrackingLaw, optional
        UEP + Udwadia–Kalaba tracking law (Eqs. (67)–(88)) closing the loop
        through the plant's B_u.
    reference : Plan or mapping of name to SymPy expression of t, optional
        The prescribed functions of the law (and of ``outputs``), compiled
        from their symbolic expressions.
    outputs : mapping of name to SymPy expression, optional
        Expressions of q, q', t and reference functions whose RMS over the
        grid points t^1..t^N is accumulated in the loop, e.g.
        ``{"y": y - sp.Function("eta")(t)}`` for Eq. (100).
    method : ButcherTableau
        Explicit Runge–Kutta tableau (classical RK4 by default, Eqs. (94)–(95)).
    backend : {"auto", "numba", "python", "c"}
        ``"auto"`` compiles the single rollout with the machine's C compiler when
        there is one (``$CC``, ``cc`` or ``gcc``) and ``cache=True``, as ``"c"``
        does, but runs batches of :data:`C_BATCH_STEPS` rollout steps or more
        on numba's SIMD kernel (compiled on the first such batch, then kept in
        numba's disk cache); without a compiler (or with
        ``cache=False``) it is ``"numba"``, and the pure path when numba is
        missing, with a one-line :class:`BackendNotice`.  ``"c"`` compiles the
        single rollout ahead of time with the C compiler
        (:mod:`ukdyn.fast.cbackend`: no numba JIT on a cold start, the
        same numbers bit for bit) and runs batches on the same scalar C kernel
        on threads (no numba compile at all; numba's SIMD batch kernel is
        several times faster per rollout once compiled).  Needs ``cache=True``
        (the library lives in the private cache).  Without a C compiler it
        falls back to numba with a notice.  Every choice gives the same numbers.
    cache : bool
        Reuse/keep the generated module in :func:`ukdyn.fast.cache_dir`, a
        private directory (mode 0700) whose entries are authenticated before
        they run; a directory writable by others is refused with a
        :class:`~ukdyn.fast.CacheWarning` (see :mod:`ukdyn.fast.cache`).
    solve : {"uk", "closed"}
        How the tracking law's inputs are evaluated.  ``"uk"`` (default): the
        UEP + Udwadia–Kalaba solve of Eqs. (78)–(84) at every stage (rank
        certificate, pseudoinverse where the rank is in doubt).  ``"closed"``:
        the closed-form inputs u_t of Eq. (87) (:attr:`ukdyn.TrackingLaw.inputs`,
        derived symbolically at code generation: seconds more on a cold start),
        wherever every state-dependent factor of their denominators (cos θ for
        the paper's law) exceeds :data:`ukdyn.fast.printers.closed_loop.CLOSED_GUARD`
        in magnitude, and the UK solve elsewhere (so the behaviour at a singular
        configuration, e.g. the paper's t = 0, and the failure codes are those of
        ``"uk"``).  The numbers then differ from ``"uk"`` by rounding; batches
        still equal their single rollouts bit for bit.  Ignored without a law.

    Returns
    -------
    CompiledSystem
    """
    w0 = time.perf_counter()
    if not isinstance(system, MechanicalSystem):
        raise ArgumentError(f"system must be a symbolic MechanicalSystem, got {type(system).__name__}")
    if law is not None and not isinstance(law, TrackingLaw):
        raise ArgumentError(f"law must be a TrackingLaw, got {type(law).__name__}")
    if not isinstance(solve, str) or solve not in ("uk", "closed"):
        raise ArgumentError(f"solve must be 'uk' or 'closed', got {solve!r:.60}")
    if law is None:
        solve = "uk"
    be = _resolve_backend(backend, cache)
    c_path = be == "c"
    # the C rollout loads the pure-Python text of the module (no numba import); numba's flavour follows on demand
    mod_be = "python" if c_path else be
    timings: dict[str, float] = {}
    key = cache_key(system, law, reference, outputs, method, solve)
    w1 = time.perf_counter()
    timings["key"] = w1 - w0
    mod = _cache.load_module(key, mod_be) if cache else None
    from_cache = mod is not None
    spec = src = None
    if mod is None:
        spec = build_spec(system, law, reference, outputs, method, key=key, solve=solve)
        w2 = time.perf_counter()
        timings["spec"] = w2 - w1
        src = generate_source(spec, mod_be)
        w1 = time.perf_counter()
        timings["codegen"] = w1 - w2
        if cache:
            # None when the cache directory is refused (a CacheWarning says why): run the source uncached
            mod = _cache.write_module(key, mod_be, src)
        if mod is None:
            mod = _cache.memory_module(key, mod_be, src)
    timings["load"] = time.perf_counter() - w1
    crun = None
    if c_path:
        from .cbackend import load_or_build

        w1 = time.perf_counter()
        crun, tcc, _ = load_or_build(key, None, None, system.n) if cache else (None, 0.0, False)
        if crun is None and cache:
            if spec is None:
                spec = build_spec(system, law, reference, outputs, method, key=key, solve=solve)
                src = generate_source(spec, mod_be)
            crun, tcc, _ = load_or_build(key, spec, src, system.n)
        timings["cc"] = tcc
        timings["c_load"] = time.perf_counter() - w1 - tcc
        if crun is None:
            be = _fallback_backend()
            if backend == "c":
                why = (
                    "cache=False (the C library lives in the private cache directory)"
                    if not cache
                    else "the C kernel could not be built or the cache directory was refused"
                )
                warnings.warn(
                    f"ukdyn.fast: backend='c' not used: {why}; the single rollout runs on {be}", BackendNotice, stacklevel=2
                )
            if be != mod_be:
                w1 = time.perf_counter()
                mod = _flavour(mod, mod_be, key, be, cache)
                timings["load"] += time.perf_counter() - w1
        else:
            be = "python"
    defaults = parameter_table(system, law)
    t0 = reference.t0 if hasattr(reference, "t0") else 0.0
    cs = CompiledSystem(
        mod,
        backend=be,
        key=key,
        n=system.n,
        defaults=defaults,
        angle0=angle_state(reference, t0),
        from_cache=from_cache,
        build_time=time.perf_counter() - w0,
        source_path=str(getattr(mod, "__file__", "<memory>")),
        tableau=method,
        timings=timings,
        c_rollout=crun,
    )
    if crun is not None:
        cs.backend = "c"
        cs._batch_numba = backend == "auto"
        pure = mod

        def numba_flavour() -> ModuleType | None:
            return _flavour(pure, "python", key, "numba", cache) if "numba" in available_backends() else None

        cs._numba_loader = numba_flavour
    return cs
