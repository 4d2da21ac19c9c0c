"""Python source generation for the closed loop of a symbolic model.

The generated module holds one state function ``rhs(t, z, p, s, out, u)`` of
the closed loop (plant forces + tracking law + reference), a fixed-step
Runge–Kutta rollout and a batched rollout.  Every model expression goes through
one common-subexpression elimination (``sympy.cse``); the linear algebra of
the Udwadia–Kalaba solves is unrolled with the structural zeros of the model
skipped (see :mod:`ukdyn.fast._emit`).  The same text runs under numba
(``_jit = numba.njit``) or as plain Python (``_jit`` = identity): the two
backends evaluate the same operations in the same order.

This module assembles the text: the header (:func:`header`), the Jacobi
pseudoinverse (:mod:`ukdyn.fast.jacobi`), the closed loop
(:mod:`ukdyn.fast.printers.closed_loop`), the RK rollout
(:mod:`ukdyn.fast.printers.rk`), the SIMD batch kernel
(:mod:`ukdyn.fast.printers.simd`) and the drivers (:mod:`ukdyn.fast.drivers`),
with the offsets of :mod:`ukdyn.fast.layout`.

Arguments of the generated functions
------------------------------------
t : float
z : ndarray (2n,)     state [q; q'] (Eq. (91))
p : ndarray (n_p,)    parameter values in the order ``PARAM_NAMES``
s : ndarray (2,)      angle-unwrapping scratch [last angle, branch offset]
out : ndarray (2n,)   z' (Eq. (92))
u : ndarray (n_u,)    inputs applied by the tracking law
``rhs`` returns 0 or one of the error codes of ``ERRORS``.
"""

from __future__ import annotations

from . import drivers, jacobi
from .layout import VW, Layout
from .printers.closed_loop import closed_loop_source
from .printers.rk import run_source
from .printers.simd import vector_source
from .spec import ClosedLoopSpec

__all__ = ["ERRORS", "BLOWUP", "DRIFT_TOL", "generate_source", "CODEGEN_VERSION"]

CODEGEN_VERSION = "13"

ERRORS = {
    1: ("MassMatrixError", "the mass matrix of the tracking law is not positive definite"),
    2: ("SingularConfigurationError", "the tracking constraints A_t q'' = b_t are inconsistent: the prescribed "
        "motion needs an unbounded control force here. Choose a trajectory that avoids this configuration"),
    3: ("UnrealizableTrajectoryError", "the actuators cannot produce the required control force (B_u u ≠ Q_t); "
        "add the underactuation constraint (UEP) or prescribe fewer coordinates"),
    4: ("MassMatrixError", "the mass matrix of the plant is not positive definite (the compiled path has no "
        "singular-mass augmentation; use ukdyn.simulate)"),
    5: ("InconsistentConstraintsError", "the physical constraints A q'' = b of the plant are inconsistent"),
    6: ("NonFiniteError", "the state became NaN/inf; try a smaller dt"),
    7: ("DivergenceError", "the state blew up: ||z|| grew beyond BLOWUP = 1e8 times max(1, ||z0||), the "
        "explicit Runge-Kutta step is unstable for these dynamics; try a smaller dt (or ukdyn.simulate with "
        "constraint stabilization)"),
    8: ("DivergenceError", "constraint drift: max |f(q, t) - f(q0, t0)| grew beyond DRIFT_TOL = 1e-2 times "
        "max(1, ||q0||) (the tolerance of ukdyn.simulate); try a smaller dt, or ukdyn.simulate with "
        "constraint stabilization"),
}
DRIFT_TOL = 1e-2
"""Drift of the plant's holonomic constraints f that ends a compiled rollout with code 8 (as the
``drift_tol`` of :func:`ukdyn.simulate`), checked once per step after the blow-up test."""
BLOWUP = 1e8
"""Growth factor of ||z|| (2-norm, over max(1, ||z0||)) that ends a compiled rollout with code 7,
checked once per step with the non-finite test (code 6); the step reported for code 7 is the grid
point of the blown-up state (``Z`` holds it)."""


def header(backend: str) -> str:
    """The backend's ``_jit`` (numba's ``njit`` in ukdyn's private cache, or the identity),
    ``_ijit`` (inlined) and ``_nthreads`` for ``backend`` in {"numba", "python"}."""
    if backend == "numba":
        return ("import numba as _nb\n"
                "from ukdyn.fast._numba_cache import njit as _pnjit\n"
                "# numba's disk cache only inside ukdyn's verified private cache directory (ukdyn.fast._numba_cache)\n"
                "_jit = _pnjit(nogil=True, error_model=\"numpy\")\n"
                "_ijit = _pnjit(nogil=True, error_model=\"numpy\", forceinline=True)\n"
                "_nthreads = _nb.get_num_threads\n")
    if backend == "python":
        return ("def _jit(f):\n    return f\n\n"
                "_ijit = _jit\n\n\n"
                "def _nthreads():\n    return 1\n")
    raise ValueError(f"backend must be 'numba' or 'python', got {backend!r}")


def _constants(spec: ClosedLoopSpec, layout: Layout) -> list[str]:
    """Module constants: cache key, limits, sizes and names."""
    return [
        f"KEY = {spec.key!r}",
        f"BLOWUP2 = {BLOWUP * BLOWUP!r}",
        f"DRIFT_TOL = {DRIFT_TOL!r}",
        f"N = {layout.n}",
        f"NU = {layout.n_inputs}",
        f"NY = {layout.n_outputs}",
        f"NF = {layout.n_residuals}",
        f"PARAM_NAMES = {layout.param_names!r}",
        f"ANGLES = {layout.angle_names!r}",
        f"OUTPUT_NAMES = {layout.output_names!r}",
        "",
    ]


def generate_source(spec: ClosedLoopSpec, backend: str) -> str:
    """The full module text for ``backend`` in {"numba", "python"}."""
    layout = Layout.of(spec)
    body, vec = closed_loop_source(spec, layout)
    head = [
        f'"""Generated by ukdyn.fast (codegen {CODEGEN_VERSION}); key {spec.key}. Do not edit."""',
        "import math",
        "import numpy as np",
        header(backend),
        *_constants(spec, layout),
    ]
    rollout = (run_source(layout, spec.tableau) + "\n\n" + vector_source(layout, spec.tableau, vec)
               + drivers.source(VW))
    return "\n".join(head) + jacobi.source() + "\n\n" + body + "\n\n" + rollout
