"""Python source generation for the closed loop of a symbolic model.

The generated module holds one state function ``rhs(t, z, p, s, out, u)`` of
the closed loop (plant forces + tracking law + reference), a fixed-step
Runge–Kutta rollout and a batched rollout.  Every model expression goes through
one common-subexpression elimination (``sympy.cse``); the linear algebra of
the Udwadia–Kalaba solves is unrolled with the structural zeros of the model
skipped (see :mod:`ukdyn.fast._emit`).  The same text runs under numba
(``_jit = numba.njit``) or as plain Python (``_jit`` = identity): the two
backends evaluate the same operations in the same order.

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

from dataclasses import dataclass, field
from typing import Mapping, Sequence

import sympy as sp
from sympy.printing.pycode import PythonCodePrinter

from ..compile import reference_signals
from ..expressions import as_expr
from ..integrators import RK4, ButcherTableau
from . import _emit as E

__all__ = ["ClosedLoopSpec", "ERRORS", "generate_source", "CODEGEN_VERSION"]

CODEGEN_VERSION = "5"
_EPS = 2.220446049250313e-16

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
}


class _Printer(PythonCodePrinter):
    """Python/numba printer: ``math.*`` functions, floats printed exactly."""

    def _print_Float(self, expr: sp.Float) -> str:  # noqa: N802 (sympy API)
        return repr(float(expr))


_PRINTER = _Printer({"fully_qualified_modules": True, "standard": "python3"})


def _pr(e: sp.Basic) -> str:
    return _PRINTER.doprint(e)


@dataclass
class ClosedLoopSpec:
    """Everything the generator needs, already in plain symbols.

    All expressions use ``_t``, ``_q{i}``, ``_v{i}`` (q'), ``_p{j}`` and
    ``_a{k}`` (unwrapped angle signals).
    """

    n: int
    param_names: list[str]
    plant_M: sp.Matrix
    plant_Q: sp.Matrix
    plant_A: sp.Matrix
    plant_b: sp.Matrix
    plant_B: sp.Matrix | None
    law: dict | None = None  # keys M, Q, A, b, B, singular_rtol, input_rtol
    angles: list[tuple[str, sp.Expr]] = field(default_factory=list)  # (name, raw angle expr of _t)
    outputs: list[tuple[str, sp.Expr]] = field(default_factory=list)
    tableau: ButcherTableau = RK4
    key: str = ""

    @property
    def n_inputs(self) -> int:
        if self.law is None or self.plant_B is None:
            return 0
        return int(self.plant_B.shape[1])


# ---------------------------------------------------------------- symbolic preparation
def signal_expressions(reference: object, signals: Sequence[tuple[str, int]], t: sp.Symbol
                       ) -> tuple[dict[tuple[str, int], sp.Expr], dict[str, sp.Expr]]:
    """Expressions in ``t`` of each reference signal ``(name, k)`` = d^k name/dt^k.

    ``reference`` is a :class:`ukdyn.Plan` (signals ``xi, eta, phi``; ``phi`` is
    the continuous heading of Eq. (55), unwrapped in the generated code) or a
    mapping ``{name: sympy expression of a symbol named t}``.

    Returns the derivative expressions and, for angle signals used at order 0,
    the raw (wrapped) angle expression.
    """
    from ..planning import Plan

    base: dict[str, sp.Expr] = {}
    angle_raw: dict[str, sp.Expr] = {}
    derivs: dict[str, sp.Expr] = {}
    if isinstance(reference, Plan):
        pt = reference.law.t
        on = {reference.path.gamma: reference.law.gamma}
        base["xi"] = reference.path.xi.subs(on).xreplace({pt: t})
        base["eta"] = reference.path.eta.subs(on).xreplace({pt: t})
        xi_p = sp.diff(reference.path.xi, reference.path.gamma)
        eta_p = sp.diff(reference.path.eta, reference.path.gamma)
        angle_raw["phi"] = sp.atan2(eta_p, xi_p).subs(on).xreplace({pt: t})
        derivs["phi"] = reference.phidot.xreplace({pt: t})  # Eq. (56)
    elif isinstance(reference, Mapping):
        for name, e in reference.items():
            e = as_expr(e, f"reference {name!r}")
            ts = [s for s in e.free_symbols if isinstance(s, sp.Symbol)]
            bad = [s for s in ts if s.name != t.name]
            if bad:
                raise ValueError(f"reference {name!r} may depend on t only, found {sorted(map(str, bad))}")
            base[str(name)] = e.xreplace({s: t for s in ts})
    elif reference is not None:
        raise TypeError(f"reference must be a Plan or a mapping of name to SymPy expression of t, "
                        f"got {type(reference).__name__}")
    out: dict[tuple[str, int], sp.Expr] = {}
    angles: dict[str, sp.Expr] = {}
    for name, k in signals:
        if name in angle_raw:
            if k == 0:
                angles[name] = angle_raw[name]
                out[(name, k)] = sp.Symbol(f"_ang_{name}", real=True)
            else:
                out[(name, k)] = sp.diff(derivs[name], t, k - 1)
        elif name in base:
            out[(name, k)] = sp.diff(base[name], t, k) if k else base[name]
        else:
            have = sorted(set(base) | set(angle_raw))
            raise ValueError(f"the reference gives no signal {name!r} (has {have})")
    return out, angles


def replace_signals(e: sp.Basic, t: sp.Symbol, values: Mapping[tuple[str, int], sp.Expr]) -> sp.Basic:
    """Substitute d^k f(t)/dt^k by the given expressions, highest orders first."""
    for (name, k) in sorted(values, key=lambda nk: -nk[1]):
        f = sp.Function(name)(t)
        e = e.xreplace({(f.diff(t, k) if k else f): values[(name, k)]})
    return e


def used_signals(exprs: Sequence[sp.Basic], t: sp.Symbol) -> tuple[tuple[str, int], ...]:
    """Signals that really appear (a bare f(t) inside a Derivative does not count)."""
    found = set(reference_signals(exprs, t))
    keep = set()
    for name, k in found:
        f = sp.Function(name)(t)
        target = f.diff(t, k) if k else f
        for e in exprs:
            e = as_expr(e, "model expression")
            if k:
                if target in e.atoms(sp.Derivative):
                    keep.add((name, k))
                    break
            else:
                stripped = e.replace(lambda x: isinstance(x, sp.Derivative), lambda x: sp.Integer(0))
                if target in stripped.atoms(sp.core.function.AppliedUndef):
                    keep.add((name, k))
                    break
    return tuple(sorted(keep))


# ---------------------------------------------------------------- source
_HEADERS = {
    "numba": (
        "import numba as _nb\n"
        "_jit = _nb.njit(cache=True, nogil=True, error_model=\"numpy\")\n"
        "_pjit = _nb.njit(cache=True, nogil=True, parallel=True, error_model=\"numpy\")\n"
        "prange = _nb.prange\n"
    ),
    "python": (
        "def _jit(f):\n    return f\n\n"
        "_pjit = _jit\n"
        "prange = range\n"
    ),
}

_PINV = '''
@_jit
def _sym_pinv_apply(K, v, rtol):
    """K⁺ v for symmetric PSD K by cyclic Jacobi; eigenvalues <= rtol·λ_max count as zero."""
    m = K.shape[0]
    a = K.copy()
    V = np.eye(m)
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
    x = np.zeros(m)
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
'''


def _matrix_vals(mat: sp.Matrix | None, table: dict[sp.Basic, str]) -> list[list[E.Val]]:
    if mat is None:
        return []
    return [[table.get(mat[i, j]) if mat[i, j] != 0 else None for j in range(mat.shape[1])]
            for i in range(mat.shape[0])]


def _vec_vals(mat: sp.Matrix | None, table: dict[sp.Basic, str]) -> list[E.Val]:
    if mat is None:
        return []
    return [table.get(e) if e != 0 else None for e in mat]


def _cse_block(em: E.Emitter, exprs: list[sp.Basic], prefix: str) -> dict[sp.Basic, str]:
    """Emit one CSE block; map each distinct nonzero expression to source text."""
    uniq: list[sp.Basic] = []
    seen = set()
    for e in exprs:
        if e != 0 and e not in seen:
            seen.add(e)
            uniq.append(e)
    if not uniq:
        return {}
    reps, red = sp.cse(uniq, symbols=sp.numbered_symbols(prefix), order="none")
    for s, v in reps:
        em.assign_any(str(s), _pr(v))
    table: dict[sp.Basic, str] = {}
    for e, r in zip(uniq, red):
        if r.is_Symbol or r.is_Number:
            table[e] = _pr(r)
        else:
            table[e] = em.assign(_pr(r))  # type: ignore[assignment]
    return table


def _prologue(em: E.Emitter, spec: ClosedLoopSpec, free: set[sp.Symbol], params: bool) -> None:
    names = {s.name for s in free}
    n = spec.n
    for i in range(n):
        if f"_q{i}" in names:
            em.line(f"_q{i} = z[{i}]")
        if f"_v{i}" in names:
            em.line(f"_v{i} = z[{n + i}]")
    for j in range(len(spec.param_names)):
        if params and f"_p{j}" in names:
            em.line(f"_p{j} = p[{j}]")
    em.line("_t = t")
    for k, (name, raw) in enumerate(spec.angles):
        if f"_ang_{name}" in names:
            em.line(f"_ang_{name} = {_pr(raw)} + s[1]")
            em.line(f"_ang_{name} = _ang_{name} + 6.283185307179586 * math.floor((s[0] - _ang_{name}) "
                    "/ 6.283185307179586 + 0.5)")
            em.line(f"s[0] = _ang_{name}")


def _rhs_source(spec: ClosedLoopSpec) -> str:
    n = spec.n
    em = E.Emitter(prefix="_w", static={f"_p{j}" for j in range(len(spec.param_names))})
    law = spec.law
    mats: list[sp.Matrix] = [spec.plant_M, spec.plant_Q, spec.plant_A, spec.plant_b]
    if spec.plant_B is not None:
        mats.append(spec.plant_B)
    if law is not None:
        mats += [law["M"], law["Q"], law["A"], law["b"], law["B"]]
    exprs = [e for m in mats for e in m]
    free = set().union(*(as_expr(e).free_symbols for e in exprs)) if exprs else set()
    _prologue(em, spec, free, params=False)
    table = _cse_block(em, exprs, "_c")
    Lp = E.cholesky(em, _matrix_vals(spec.plant_M, table), "return 4")
    u: list[str] = []
    if law is not None:
        same_M = law["M"] == spec.plant_M
        Ll = Lp if same_M else E.cholesky(em, _matrix_vals(law["M"], table), "return 1")
        Qt, _ = E.udwadia_kalaba(em, Ll, _vec_vals(law["Q"], table), _matrix_vals(law["A"], table),
                                 _vec_vals(law["b"], table), rtol=float(law["singular_rtol"]), equilibrate=True,
                                 consistency_rtol=1e-8, fail_inconsistent="return 2", need_qdd=False)
        u = E.recover_inputs(em, _matrix_vals(law["B"], table), Qt, rtol=float(law["input_rtol"]),
                             atol=1e-10, fail="return 3")
        for j, uj in enumerate(u):
            em.line(f"u[{j}] = {uj}")
    Qp = _vec_vals(spec.plant_Q, table)
    if u:
        Bp = _matrix_vals(spec.plant_B, table)
        Bu = [E.total([E.mul(Bp[i][j], u[j]) for j in range(len(u))]) for i in range(n)]
        Qp = [em.assign(E.total([Qp[i], None if Bu[i] is None else f"({Bu[i]})"])) for i in range(n)]
    m = spec.plant_A.shape[0]
    _, qdd = E.udwadia_kalaba(em, Lp, Qp, _matrix_vals(spec.plant_A, table), _vec_vals(spec.plant_b, table),
                              rtol=max(m, n, 1) * _EPS, equilibrate=False, consistency_rtol=1e-8,
                              fail_inconsistent="return 5", need_qdd=True)
    for i in range(n):
        em.line(f"out[{i}] = z[{n + i}]")
        em.line(f"out[{n + i}] = {E.zero(qdd[i])}")  # type: ignore[index]
    em.line("return 0")
    used = set(E._IDENT.findall("\n".join(em.lines)))
    head = [f"    _p{j} = p[{j}]" for j in range(len(spec.param_names)) if f"_p{j}" in used]
    keep = [h for h in em.hoisted if h in used]
    head += [f"    {h} = pp[{k}]" for k, h in enumerate(keep)]
    pre = [f"    _p{j} = p[{j}]" for j in range(len(spec.param_names))] + em.pre
    pre += [f"    pp[{k}] = {h}" for k, h in enumerate(keep)] + ["    return 0"]
    return (f"NPP = {max(len(keep), 1)}\n\n\n@_jit\ndef prepare(p, pp):\n"
            "    \"\"\"Parameter-only subexpressions (e.g. the Cholesky factor of a constant M), once per rollout.\"\"\"\n"
            + "\n".join(pre) + "\n\n\n@_jit\ndef rhs(t, z, p, pp, s, out, u):\n" + "\n".join(head + em.lines) + "\n")


def _outputs_source(spec: ClosedLoopSpec) -> str:
    em = E.Emitter(prefix="_o")
    exprs = [e for _, e in spec.outputs]
    free = set().union(*(as_expr(e).free_symbols for e in exprs)) if exprs else set()
    _prologue(em, spec, free, params=True)
    table = _cse_block(em, exprs, "_d")
    for k, e in enumerate(exprs):
        em.line(f"y[{k}] = {table.get(e, '0.0') if e != 0 else '0.0'}")
    em.line("return 0")
    return "@_jit\ndef outputs(t, z, p, s, y):\n" + "\n".join(em.lines) + "\n"


def _rollout_source(spec: ClosedLoopSpec) -> str:
    """Fixed-step explicit RK rollout mirroring :func:`ukdyn.integrators.rk_step`
    operation by operation (same Butcher coefficients, same summation order)."""
    tab = spec.tableau
    st = tab.stages
    L = []
    w = L.append
    w("@_jit")
    w("def _run(z0, p, s, t0, dt, nsteps, Z, U, acc, record, zout):")
    w("    nz = z0.shape[0]")
    w("    z = z0.copy()")
    w("    zi = np.empty(nz)")
    w("    znew = np.empty(nz)")
    w(f"    k = np.empty(({st}, nz))")
    w("    u = np.zeros(NU if NU > 0 else 1)")
    w("    y = np.empty(NY if NY > 0 else 1)")
    w("    pp = np.empty(NPP)")
    w("    code = prepare(p, pp)")
    w("    if code != 0:")
    w("        return code, 0")
    w("    if record:")
    w("        Z[0, :] = z")
    for i in range(st):
        for j in range(i):
            if tab.a[i, j] != 0.0:
                w(f"    ha{i}{j} = dt * {float(tab.a[i, j])!r}")
    for i in range(st):
        if tab.b[i] != 0.0:
            w(f"    hb{i} = dt * {float(tab.b[i])!r}")
    for i in range(st):
        w(f"    hc{i} = {float(tab.c[i])!r} * dt")
    w("    for n in range(nsteps):")
    w("        t = t0 + dt * n")
    for i in range(st):
        terms = [j for j in range(i) if tab.a[i, j] != 0.0]
        src = "z"
        if terms:
            w("        for r in range(nz):")
            acc_expr = "z[r]"
            for j in terms:
                acc_expr = f"({acc_expr} + ha{i}{j} * k[{j}, r])"
            w(f"            zi[r] = {acc_expr}")
            src = "zi"
        w(f"        code = rhs(t + hc{i}, {src}, p, pp, s, k[{i}], u)")
        w("        if code != 0:")
        w("            return code, n")
        if i == 0:
            w("        if record and NU > 0:")
            w("            for r in range(NU):")
            w("                U[n, r] = u[r]")
    w("        for r in range(nz):")
    acc_expr = "z[r]"
    for i in range(st):
        if tab.b[i] != 0.0:
            acc_expr = f"({acc_expr} + hb{i} * k[{i}, r])"
    w(f"            znew[r] = {acc_expr}")
    w("        for r in range(nz):")
    w("            if not math.isfinite(znew[r]):")
    w("                return 6, n")
    w("            z[r] = znew[r]")
    w("        if record:")
    w("            Z[n + 1, :] = z")
    w("        if NY > 0:")
    w("            outputs(t0 + dt * (n + 1), z, p, s, y)")
    w("            for r in range(NY):")
    w("                acc[r] += y[r] * y[r]")
    w("    if record and NU > 0:")
    w("        code = rhs(t0 + dt * nsteps, z, p, pp, s, k[0], u)")
    w("        if code != 0:")
    w("            return code, nsteps")
    w("        for r in range(NU):")
    w("            U[nsteps, r] = u[r]")
    w("    for r in range(nz):")
    w("        zout[r] = z[r]")
    w("    return 0, nsteps")
    w("")
    w("")
    w("@_jit")
    w("def rollout(z0, p, s, t0, dt, nsteps, Z, U, acc):")
    w("    return _run(z0, p, s, t0, dt, nsteps, Z, U, acc, True, np.empty(z0.shape[0]))")
    w("")
    w("")
    w("@_pjit")
    w("def rollout_batch(Z0, P, S0, t0, dt, nsteps, Zf, acc, status, fail_step):")
    w("    nb = Z0.shape[0]")
    w("    dummy = np.empty((1, 1))")
    w("    for b in prange(nb):")
    w("        s = S0.copy()")
    w("        a = np.zeros(NY if NY > 0 else 1)")
    w("        code, step = _run(Z0[b], P[b], s, t0, dt, nsteps, dummy, dummy, a, False, Zf[b])")
    w("        status[b] = code")
    w("        fail_step[b] = step")
    w("        for r in range(NY):")
    w("            acc[b, r] = a[r]")
    w("    return 0")
    w("")
    w("")
    w("@_pjit")
    w("def rollout_batch_all(Z0, P, S0, t0, dt, nsteps, Zf, acc, status, fail_step):")
    w("    nb = Z0.shape[0]")
    w("    for b in prange(nb):")
    w("        s = S0.copy()")
    w("        a = np.zeros(NY if NY > 0 else 1)")
    w("        Z = np.empty((nsteps + 1, Z0.shape[1]))")
    w("        U = np.empty((nsteps + 1, NU if NU > 0 else 1))")
    w("        code, step = _run(Z0[b], P[b], s, t0, dt, nsteps, Z, U, a, True, Z[nsteps])")
    w("        status[b] = code")
    w("        fail_step[b] = step")
    w("        Zf[b, :, :] = Z")
    w("        for r in range(NY):")
    w("            acc[b, r] = a[r]")
    w("    return 0")
    return "\n".join(L) + "\n"


def generate_source(spec: ClosedLoopSpec, backend: str) -> str:
    """The full module text for ``backend`` in {"numba", "python"}."""
    head = [
        f'"""Generated by ukdyn.fast (codegen {CODEGEN_VERSION}); key {spec.key}. Do not edit."""',
        "import math",
        "import numpy as np",
        _HEADERS[backend],
        f"KEY = {spec.key!r}",
        f"N = {spec.n}",
        f"NU = {spec.n_inputs}",
        f"NY = {len(spec.outputs)}",
        f"PARAM_NAMES = {tuple(spec.param_names)!r}",
        f"ANGLES = {tuple(a for a, _ in spec.angles)!r}",
        f"OUTPUT_NAMES = {tuple(o for o, _ in spec.outputs)!r}",
        "",
    ]
    return "\n".join(head) + _PINV + "\n\n" + _rhs_source(spec) + "\n\n" + _outputs_source(spec) + "\n\n" + \
        _rollout_source(spec)


