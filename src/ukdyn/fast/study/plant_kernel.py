"""A :class:`~ukdyn.control.ParametricPlant` printed to compiled kernels.

:func:`compile_plant` prints the plant's symbolic M(q; p), Q(q, q', t; p), B_u(q; p), the rows
A(q) of its monitored constraints and the Jacobian ∂N/∂z of z' = N(z, u; p) (Eqs. (91)–(92))
to one Python module (SymPy's common subexpressions, the printer of :mod:`ukdyn.fast.printers`),
kept in ukdyn's private kernel cache (:mod:`ukdyn.fast.cache`) and compiled by numba there, so
that a second process loads the machine code from numba's disk cache.  The kernels write into
caller-owned arrays and allocate only small work arrays: they are meant to be called from other
numba code (the study engine, :mod:`ukdyn.fast.study.engine`).
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from types import ModuleType
from typing import Any, Callable, Sequence

import sympy as sp

from ...control.plant import ParametricPlant
from ...errors import ArgumentError
from ...validation import refuses_text
from .. import cache as _cache
from ..codegen import header
from ..printers.scalar import pr
from ..system import available_backends
from . import _solve_src

__all__ = ["PlantKernels", "compile_plant", "plant_source"]

PLANT_CODEGEN_VERSION = "1"


@dataclass(frozen=True, eq=False)
class PlantKernels:
    """Compiled kernels of one :class:`~ukdyn.control.ParametricPlant` (numba dispatchers, or plain
    Python functions of the same text without numba).

    Every kernel writes its result into ``out`` (C-contiguous float arrays); t is a float, z = [q; q']
    has shape (2n,), u (n_u,), p the parameter vector in ``parameter_names`` order, f an extra
    generalized force (n,) (zeros for none).

    Attributes
    ----------
    rhs : callable ``(t, z, u, p, f, out)``
        z' = [q'; M⁻¹ (Q + B_u u + f)], out shape (2n,), Eq. (92); returns False when M is singular.
    mass : callable ``(t, q, p, out)``
        M(q; p), out shape (n, n).
    forces : callable ``(t, z, p, out)``
        Q(q, q', t; p), out shape (n,).
    input_matrix : callable ``(t, q, p, out)``
        B_u(q; p), out shape (n, n_u).
    constraint_matrix : callable ``(t, z, p, out)``
        A(q) of the monitored constraints at velocity level (Eq. (3)), out shape (m, n).
    constrained_force : callable ``(t, z, f, p, out)``
        F − Aᵀ (A M⁻¹ Aᵀ)⁻¹ A M⁻¹ F of :meth:`ParametricPlant.constrained_force`, out shape (n,).
    jacobian_z : callable ``(t, z, u, p, out)``
        ∂N/∂z, out shape (2n, 2n).
    n, n_inputs, n_constraints : int
    parameter_names : tuple of str
    backend : str
        ``"numba"`` or ``"python"``.
    key : str
        Cache key of the printed module.
    module : module
        The generated module.
    """

    rhs: Callable[..., Any]
    mass: Callable[..., Any]
    forces: Callable[..., Any]
    input_matrix: Callable[..., Any]
    constraint_matrix: Callable[..., Any]
    constrained_force: Callable[..., Any]
    jacobian_z: Callable[..., Any]
    n: int
    n_inputs: int
    n_constraints: int
    parameter_names: tuple[str, ...]
    backend: str
    key: str
    module: ModuleType


def _names(plant: ParametricPlant) -> dict[sp.Symbol, sp.Symbol]:
    """The plant's symbols -> the names of the generated text (_t, _q{i}, _v{i}, _u{j}, _p{k})."""
    (t,), z, u, p = plant._symbols
    n = plant.n
    sub: dict[sp.Symbol, sp.Symbol] = {t: sp.Symbol("_t", real=True)}
    for i in range(n):
        sub[z[i]] = sp.Symbol(f"_q{i}", real=True)
        sub[z[n + i]] = sp.Symbol(f"_v{i}", real=True)
    for j, s in enumerate(u):
        sub[s] = sp.Symbol(f"_u{j}", real=True)
    for k, s in enumerate(p):
        sub[s] = sp.Symbol(f"_p{k}", real=True)
    return sub


def _loads(exprs: Sequence[sp.Basic], *, q: str = "z", n: int) -> list[str]:
    """Loads of the inputs the printed expressions use."""
    names = set().union(*(e.free_symbols for e in exprs)) if exprs else set()
    names = {s.name for s in names}
    out = []
    if "_t" in names:
        out.append("    _t = t")
    for i in range(n):
        if f"_q{i}" in names:
            out.append(f"    _q{i} = {q}[{i}]")
        if f"_v{i}" in names:
            out.append(f"    _v{i} = z[{n + i}]")
    for nm in sorted(nm for nm in names if nm.startswith("_u")):
        out.append(f"    {nm} = u[{nm[2:]}]")
    for nm in sorted(nm for nm in names if nm.startswith("_p")):
        out.append(f"    {nm} = p[{nm[2:]}]")
    return out


def _block(exprs: list[sp.Basic], prefix: str) -> tuple[list[str], list[str]]:
    """CSE of ``exprs``: the assignment lines and the text of every expression."""
    if not exprs:
        return [], []
    reps, red = sp.cse(exprs, symbols=sp.numbered_symbols(prefix), order="none")
    lines = [f"    {s} = {pr(v)}" for s, v in reps]
    return lines, [pr(r) for r in red]


def _matrix_function(name: str, args: str, mat: sp.Matrix, *, q: str, n: int, doc: str) -> str:
    exprs = list(mat)
    lines, vals = _block(exprs, "_c")
    body = [f"@_jit\ndef {name}({args}):", f'    """{doc}"""', *_loads(exprs, q=q, n=n), *lines]
    r, c = mat.shape
    for i in range(r):
        for j in range(c):
            v = vals[i * c + j]
            body.append(f"    out[{i}, {j}] = {v}" if mat.shape[1] > 1 or name != "forces" else f"    out[{i}] = {v}")
    body.append("    return True")
    return "\n".join(body) + "\n\n"


def _rhs_function(plant: ParametricPlant, M: sp.Matrix, Q: sp.Matrix, B: sp.Matrix) -> str:
    n, nu = plant.n, plant.n_inputs
    exprs = [*M, *Q, *B]
    lines, vals = _block(exprs, "_c")
    mv, qv, bv = vals[: n * n], vals[n * n : n * n + n], vals[n * n + n :]
    body = [
        "@_jit\ndef rhs(t, z, u, p, f, out):",
        '    """z\' = [q\'; M⁻¹ (Q + B_u u + f)] into out (2n,); False for a singular M."""',
        *_loads(exprs, q="z", n=n),
        *lines,
        f"    a = np.empty(({n}, {n}))",
        f"    b = np.empty({n})",
    ]
    for i in range(n):
        for j in range(n):
            body.append(f"    a[{i}, {j}] = {mv[i * n + j]}")
        bu = " + ".join(f"({bv[i * nu + j]}) * u[{j}]" for j in range(nu)) or "0.0"
        body.append(f"    b[{i}] = ({qv[i]}) + ({bu}) + f[{i}]")
    body.append(f"    ok = _gauss_solve(a, b, {n})")
    for i in range(n):
        body.append(f"    out[{i}] = z[{n + i}]")
        body.append(f"    out[{n + i}] = b[{i}]")
    body.append("    return ok")
    return "\n".join(body) + "\n\n"


def _constrained_function(n: int, m: int) -> str:
    """F − Aᵀ (A M⁻¹ Aᵀ)⁻¹ A M⁻¹ F with the generated ``mass`` and ``constraint_matrix``."""
    if m == 0:
        return (
            "@_jit\ndef constrained_force(t, z, f, p, out):\n"
            '    """F itself (no monitored constraints)."""\n'
            f"    for i in range({n}):\n        out[i] = f[i]\n    return True\n\n"
        )
    return f'''@_jit
def constrained_force(t, z, f, p, out):
    """F − Aᵀ (A M⁻¹ Aᵀ)⁻¹ A M⁻¹ F into out (n,); False for a singular M or A M⁻¹ Aᵀ."""
    M = np.empty(({n}, {n}))
    A = np.empty(({m}, {n}))
    mass(t, z, p, M)
    constraint_matrix(t, z, p, A)
    MiAt = np.empty(({n}, {m}))
    w = np.empty(({n}, {n}))
    col = np.empty({n})
    for c in range({m}):
        for i in range({n}):
            col[i] = A[c, i]
            for j in range({n}):
                w[i, j] = M[i, j]
        if not _gauss_solve(w, col, {n}):
            return False
        for i in range({n}):
            MiAt[i, c] = col[i]
    for i in range({n}):
        col[i] = f[i]
        for j in range({n}):
            w[i, j] = M[i, j]
    if not _gauss_solve(w, col, {n}):
        return False
    S = np.empty(({m}, {m}))
    r = np.empty({m})
    for a in range({m}):
        s = 0.0
        for i in range({n}):
            s += A[a, i] * col[i]
        r[a] = s
        for b in range({m}):
            s = 0.0
            for i in range({n}):
                s += A[a, i] * MiAt[i, b]
            S[a, b] = s
    if not _gauss_solve(S, r, {m}):
        return False
    for i in range({n}):
        s = 0.0
        for a in range({m}):
            s += A[a, i] * r[a]
        out[i] = f[i] - s
    return True

'''


def _constraint_rows(plant: ParametricPlant) -> sp.Matrix:
    s = plant.system
    c = s.coords
    rows = []
    for con in s.monitored:
        if con.kind == "holonomic":
            rows.append(con.exprs.jacobian(c.q_vec))
        elif con.kind == "velocity":
            rows.append(con.exprs.jacobian(c.qd_vec))
    return sp.Matrix.vstack(*rows) if rows else sp.zeros(0, plant.n)


def plant_source(plant: ParametricPlant, backend: str = "numba") -> tuple[str, str]:
    """The generated module text of ``plant`` for ``backend`` and its cache key.

    Parameters
    ----------
    plant : ParametricPlant
        The plant whose symbolic model is printed.
    backend : {"numba", "python"}
        Flavour of the text's header (numba's ``njit`` in the private cache, or the identity).
    """
    if not isinstance(plant, ParametricPlant):
        raise ArgumentError(f"plant must be a ParametricPlant, got {type(plant).__name__}")
    s = plant.system
    if s.input_matrix is None:  # ParametricPlant refuses such a system; for the type checker
        raise ArgumentError(f"system {s.name!r} has no input matrix B_u")
    sub = _names(plant)
    n = plant.n
    M = s.mass_matrix.xreplace(sub)
    Q = s.forces.xreplace(sub)
    B = s.input_matrix.xreplace(sub)
    A = _constraint_rows(plant).xreplace(sub)
    (t,), z, u, _ = plant._symbols
    J = plant.rhs_symbolic.jacobian(sp.Matrix(z)).xreplace(sub)
    parts = [
        PLANT_CODEGEN_VERSION,
        _cache.source_fingerprint(),
        repr(plant.parameter_names),
        *(sp.srepr(x) for x in (M, Q, B, A, J)),
        _solve_src.source(),
    ]
    key = "plant_" + hashlib.sha256("\x1f".join(parts).encode()).hexdigest()[:24]
    text = [
        f'"""Generated by ukdyn.fast.study.plant_kernel (version {PLANT_CODEGEN_VERSION}); key {key}. Do not edit."""',
        "import math",
        "import numpy as np",
        header(backend),
        f"N = {n}",
        f"NU = {plant.n_inputs}",
        f"NC = {A.shape[0]}",
        f"PARAM_NAMES = {plant.parameter_names!r}",
        _solve_src.source(),
        "",
        _matrix_function("mass", "t, q, p, out", M, q="q", n=n, doc="M(q; p) into out (n, n)."),
        _matrix_function("forces", "t, z, p, out", Q, q="z", n=n, doc="Q(q, q', t; p) into out (n,)."),
        _matrix_function("input_matrix", "t, q, p, out", B, q="q", n=n, doc="B_u(q; p) into out (n, n_u)."),
        _matrix_function("constraint_matrix", "t, z, p, out", A, q="z", n=n, doc="A(q) into out (m, n)."),
        _matrix_function("jacobian_z", "t, z, u, p, out", J, q="z", n=n, doc="dN/dz into out (2n, 2n)."),
        _rhs_function(plant, M, Q, B),
        _constrained_function(n, A.shape[0]),
    ]
    return "\n".join(text), key


_MEMO: dict[tuple[ParametricPlant, str], PlantKernels] = {}


@refuses_text(text=("backend",))
def compile_plant(plant: ParametricPlant, *, backend: str = "auto") -> PlantKernels:
    """Compiled kernels of ``plant`` (printed once per process and kept in the private cache).

    Parameters
    ----------
    plant : ParametricPlant
        The plant, e.g. the unicycle of Table 1 with its rolling constraint eliminated (Sect. 3.3).
    backend : {"auto", "numba", "python"}
        ``"auto"``: numba when it is importable, else the same text as plain Python.

    Returns
    -------
    PlantKernels
    """
    if not isinstance(plant, ParametricPlant):
        raise ArgumentError(f"plant must be a ParametricPlant, got {type(plant).__name__}")
    if backend not in ("auto", "numba", "python"):
        raise ArgumentError(f"backend must be 'auto', 'numba' or 'python', got {backend!r:.60}")
    be = ("numba" if "numba" in available_backends() else "python") if backend == "auto" else backend
    memo = _MEMO.get((plant, be))
    if memo is not None:
        return memo
    src, key = plant_source(plant, be)
    mod = _cache.load_module(key, be) or _cache.write_module(key, be, src) or _cache.memory_module(key, be, src)
    m: Any = mod
    out = PlantKernels(
        rhs=m.rhs,
        mass=m.mass,
        forces=m.forces,
        input_matrix=m.input_matrix,
        constraint_matrix=m.constraint_matrix,
        constrained_force=m.constrained_force,
        jacobian_z=m.jacobian_z,
        n=plant.n,
        n_inputs=plant.n_inputs,
        n_constraints=int(m.NC),
        parameter_names=plant.parameter_names,
        backend=be,
        key=key,
        module=mod,
    )
    _MEMO[(plant, be)] = out
    return out
