"""The closed loop's functions: ``prepare``, ``timeblock``, ``_rhs``, ``rhs``, ``posres``, ``outputs``.

``_rhs(t, T, z, p, pp)`` takes the state as a tuple and the time-only values ``T`` of
``timeblock(t, p, pp, s)``; it returns ``(code, q''_0, ..., q''_{n-1}, u_0, ...)``.
``rhs(t, z, p, pp, s, out, u)`` is the same with arrays (for :meth:`CompiledSystem.rhs`).
Parameter-only values of ``timeblock`` and ``_rhs`` are computed once per rollout by ``prepare``.
"""

from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from .. import _emit as E
from ..layout import Layout
from ..spec import ClosedLoopSpec
from .scalar import cse_block, free_symbols, matrix_vals, prologue, vec_vals
from .signals import split_time

__all__ = ["VectorBody", "closed_loop_source", "pinv_helper"]

_EPS = 2.220446049250313e-16

CLOSED_GUARD = 1e-3
"""``solve="closed"``: the closed-form inputs are used where every state factor of their
denominators (:func:`ukdyn.fast.build.singular_factors`) is larger than this in magnitude, the
UK solve (rank certificate, pseudoinverse fallback, failure codes) elsewhere.  For the paper's law
(Eq. (87), the factor cos θ) the certificate of the UK solve fails only for |cos θ| ≲ 3·10⁻⁶."""


@dataclass(frozen=True)
class VectorBody:
    """The branch-free closed loop of ``_rhs`` for the SIMD batch kernel."""

    lines: list[str]  # ``name = expr`` (``E.OK`` cleared where the scalar code fails or falls back)
    qdd: list[str]  # names (or literals) of q''
    hoisted: list[str]  # names held in ``pp`` (in order)
    shared_time: bool  # ``timeblock`` uses no parameter: one evaluation serves every lane
    nt: int  # number of time-only values


def pinv_helper(m: int) -> str:
    """``_pinv{m}(K, v, rtol)``: K⁺ v with K (row major) and v as tuples, the result as a tuple, so
    that the straight-line ``_rhs`` handles no arrays (no reference counting on its hot path)."""
    res = ", ".join(f"x[{i}]" for i in range(m))
    entry = f"K[{m} * i + j]" if m * m < E.TUPLE_MAX else "K[i][j]"  # a tuple of rows for a large K
    return (
        f"@_jit\ndef _pinv{m}(K, v, rtol):\n"
        f"    a = np.empty(({m}, {m}))\n    w = np.empty({m})\n"
        f"    for i in range({m}):\n        w[i] = v[i]\n"
        f"        for j in range({m}):\n            a[i, j] = {entry}\n"
        f"    x = _sym_pinv_apply(a, w, rtol)\n    return ({res},)\n"
    )


def _matrices(spec: ClosedLoopSpec) -> list[sp.Matrix]:
    mats: list[sp.Matrix] = [spec.plant_M, spec.plant_Q, spec.plant_A, spec.plant_b]
    if spec.plant_B is not None:
        mats.append(spec.plant_B)
    if spec.law is not None:
        law = spec.law
        mats += [law["M"], law["Q"], law["A"], law["b"], law["B"]]
    return mats


def _timeblock(
    layout: Layout, spec: ClosedLoopSpec, timed: list[tuple[sp.Symbol, sp.Basic]], static: set[str]
) -> tuple[E.Emitter, list[str]]:
    """The time-only values, once per distinct stage time; returns the emitter and the values."""
    et = E.Emitter(prefix="_x", static=set(static))
    prologue(et, layout, spec, free_symbols([e for _, e in timed]), params=False, angles=True)
    ttab = cse_block(et, [e for _, e in timed], "_e")
    tvals = [ttab[e] for _, e in timed] or ["0.0"]
    et.line(f"return ({', '.join(tvals)},)")
    return et, tvals


def _closed_form(em: E.Emitter, closed: list[sp.Basic], nu: int, calls: dict[sp.Basic, sp.Symbol]) -> tuple[list[str], str]:
    """The closed-form inputs (``solve="closed"``) and their guard.

    Emits the singular factors, the flag that holds when each is larger than :data:`CLOSED_GUARD`
    in magnitude, and ``if flag:`` with the closed form inside (so that it is not evaluated at the
    singular point); returns the names of u and of the flag, the caller writes the ``else:``.  The
    vector text computes the closed form on every lane and clears the lane flag where the guard
    fails (the scalar code redoes that stage).  The calls ``calls`` of the main block (cos θ,
    sin θ) are reused, not evaluated again (the SIMD kernel evaluates such calls lane by lane).
    """
    cl = [e.xreplace(calls) for e in closed]
    gtab = cse_block(em, cl[nu:], "_g")
    g = em.fresh()
    em.sline(f"{g} = True")
    for f in cl[nu:]:
        fv = gtab.get(f, "0.0")
        em.sline(f"if not abs({fv}) > {CLOSED_GUARD!r}:")
        em.sline(f"    {g} = False")
        em.flag_unless(f"abs({fv}) > {CLOSED_GUARD!r}")
    em.sline(f"if {g}:")
    em.level += 1
    utab = cse_block(em, cl[:nu], "_k")
    u = [em.fresh() for _ in range(nu)]
    for uj, e in zip(u, cl[:nu]):
        em.line(f"{uj} = {E.zero(utab.get(e) if e != 0 else None)}")
    em.level -= 1
    return u, g


def _closed_loop(
    layout: Layout,
    spec: ClosedLoopSpec,
    exprs: list[sp.Basic],
    sub: dict[sp.Basic, sp.Basic],
    static: set[str],
    closed: list[sp.Basic] | None = None,
) -> tuple[E.Emitter, list[E.Val]]:
    """``_rhs``: plant forces, tracking law (UEP + UK, Eqs. (67)–(88)), the plant's UK solve; returns
    the emitter and the accelerations q''.  With ``closed`` (the law's closed-form inputs, then the
    singular factors of :func:`ukdyn.fast.build.singular_factors`, time-split) the law's inputs are
    the closed form wherever its guard holds, the UK solve elsewhere."""
    n = layout.n
    law = spec.law

    def sm(m: sp.Matrix | None) -> sp.Matrix | None:
        return None if m is None else m.applyfunc(lambda e: sub.get(e, e))

    em = E.Emitter(prefix="_w", static=set(static))
    em.ret_tail = ", 0.0" * (n + layout.n_inputs)
    prologue(em, layout, spec, free_symbols(exprs + list(closed or [])), params=False)
    calls: dict[sp.Basic, sp.Symbol] = {}
    table = cse_block(em, exprs, "_c", calls if closed is not None else None)
    pM, pQ, pA, pb, pB = (sm(x) for x in (spec.plant_M, spec.plant_Q, spec.plant_A, spec.plant_b, spec.plant_B))
    Lp = E.cholesky(em, matrix_vals(pM, table), "return 4")
    u: list[str] = []
    if law is not None:
        lM, lQ, lA, lb, lB = (sm(law[k]) for k in ("M", "Q", "A", "b", "B"))
        guard = None
        if closed is not None:
            u, guard = _closed_form(em, closed, layout.n_inputs, calls)
            em.sline("else:")
            em.level += 1
            em.scalar_only += 1  # the vector text never runs the UK solve: its lane flag is cleared
        Ll = Lp if lM == pM else E.cholesky(em, matrix_vals(lM, table), "return 1")
        Qt, _ = E.udwadia_kalaba(
            em,
            Ll,
            vec_vals(lQ, table),
            matrix_vals(lA, table),
            vec_vals(lb, table),
            rtol=float(law["singular_rtol"]),
            equilibrate=True,
            consistency_rtol=1e-8,
            fail_inconsistent="return 2",
            need_qdd=False,
        )
        uk = E.recover_inputs(em, matrix_vals(lB, table), Qt, rtol=float(law["input_rtol"]), atol=1e-10, fail="return 3")
        if guard is None:
            u = uk
        else:
            for uj, kj in zip(u, uk):
                em.sline(f"{uj} = {kj}")
            em.scalar_only -= 1
            em.level -= 1
    Qp = vec_vals(pQ, table)
    if u:
        Bp = matrix_vals(pB, table)
        Bu = [E.total([E.mul(Bp[i][j], u[j]) for j in range(len(u))]) for i in range(n)]
        Qp = [em.assign(E.total([Qp[i], None if Bu[i] is None else f"({Bu[i]})"])) for i in range(n)]
    # ClosedLoopSpec.plant_A is always a matrix (possibly with no rows) and sm maps a matrix to a matrix
    assert pA is not None
    m = pA.shape[0]
    _, qdd = E.udwadia_kalaba(
        em,
        Lp,
        Qp,
        matrix_vals(pA, table),
        vec_vals(pb, table),
        rtol=max(m, n, 1) * _EPS,
        equilibrate=False,
        consistency_rtol=1e-8,
        fail_inconsistent="return 5",
        need_qdd=True,
    )
    assert qdd is not None
    em.sline(f"return 0, {', '.join([E.zero(x) for x in qdd] + list(u))}")
    return em, qdd


def _tuple_function(layout: Layout, spec: ClosedLoopSpec, exprs: list[sp.Basic], prefix: str, cse_prefix: str) -> list[str]:
    """Lines of a function returning ``exprs`` as a tuple (parameters loaded from ``p``)."""
    e = E.Emitter(prefix=prefix)
    prologue(e, layout, spec, free_symbols(exprs), params=True)
    tab = cse_block(e, exprs, cse_prefix) if exprs else {}
    vals = [tab.get(x, "0.0") if x != 0 else "0.0" for x in exprs] or ["0.0"]
    e.line(f"return ({', '.join(vals)},)")
    return e.lines


def _rhs_wrapper(layout: Layout) -> str:
    """``rhs``: ``_rhs`` on arrays (for :meth:`CompiledSystem.rhs`)."""
    n = layout.n
    zt = ", ".join(f"z[{i}]" for i in range(layout.nz))
    w = [
        "@_jit",
        "def rhs(t, z, p, pp, s, out, u):",
        "    \"\"\"z' = N(z, t) into ``out`` and the inputs into ``u``; returns the error code.\"\"\"",
        f"    r = _rhs(t, timeblock(t, p, pp, s), ({zt},), p, pp)",
    ]
    w += [f"    out[{i}] = z[{n + i}]\n    out[{n + i}] = r[{1 + i}]" for i in range(n)]
    w += [f"    u[{j}] = r[{1 + n + j}]" for j in range(layout.n_inputs)]
    w.append("    return r[0]")
    return "\n".join(w) + "\n\n\n"


def closed_loop_source(spec: ClosedLoopSpec, layout: Layout) -> tuple[str, VectorBody]:
    """Source of ``prepare``, ``timeblock``, ``_rhs``, ``rhs``, ``posres``, ``outputs`` (and the
    pseudoinverse helpers), and the vector text of the same closed loop (:class:`VectorBody`)."""
    mats = _matrices(spec)
    exprs = [e for m in mats for e in m]
    outs = [e for _, e in spec.outputs]
    # solve="closed": the closed-form inputs and their singular factors, split last (the time-only
    # values of the other expressions keep their numbers)
    closed = [*spec.law["inputs"], *spec.law["guard"]] if spec.law is not None and "inputs" in spec.law else []
    split, timed = split_time(exprs + outs + closed)
    exprs, outs, closed = split[: len(exprs)], split[len(exprs) : len(exprs) + len(outs)], split[len(exprs) + len(outs) :]
    sub = dict(zip([e for m in mats for e in m], exprs))
    static = {f"_p{j}" for j in range(layout.n_params)}
    et, tvals = _timeblock(layout, spec, timed, static)
    em, qdd = _closed_loop(layout, spec, exprs, sub, static, closed or None)
    hoisted = et.hoisted + em.hoisted
    loads = [f"    _p{j} = p[{j}]" for j in range(layout.n_params)]
    pre = loads + et.pre + em.pre + [f"    pp[{k}] = {nm}" for k, nm in enumerate(hoisted)] + ["    return 0"]

    def head(e: E.Emitter) -> list[str]:
        used = set(E._IDENT.findall("\n".join(e.lines)))
        h = [f"    _p{j} = p[{j}]" for j in range(layout.n_params) if f"_p{j}" in used]
        return h + [f"    {nm} = pp[{k}]" for k, nm in enumerate(hoisted) if nm in used]

    src = [f"NPP = {max(len(hoisted), 1)}\nNT = {len(tvals)}\n\n"]
    src += [pinv_helper(k) + "\n\n" for k in sorted(em.pinv_sizes)]
    src.append(
        "@_jit\ndef prepare(p, pp):\n"
        "    \"\"\"Parameter-only subexpressions (e.g. the Cholesky factor of a constant M), once per rollout.\"\"\"\n"
        + "\n".join(pre)
        + "\n\n\n"
    )
    src.append(
        "@_jit\ndef timeblock(t, p, pp, s):\n"
        "    \"\"\"The subexpressions of t (and parameters) alone, as a tuple; unwraps the angle signals.\"\"\"\n"
        + "\n".join(head(et) + et.lines)
        + "\n\n\n"
    )
    # one ``_rhs``, inlined by LLVM wherever it is called (the stages of ``_run``, ``_vfix``, ``rhs``): no
    # call, no spills of the RK state around it, and numba types and lowers the text once (a second,
    # non-inlined copy cost as much JIT time as the inlined one)
    src.append("@_ijit\ndef _rhs(t, T, z, p, pp):\n" + "\n".join(head(em) + em.lines) + "\n\n\n")
    src.append(_rhs_wrapper(layout))
    fs = list(spec.position_residuals)
    src.append(
        "@_jit\ndef posres(t, z, p):\n"
        "    \"\"\"The plant's holonomic constraints f(q, t) (drift monitor, code 8).\"\"\"\n"
        + "\n".join(_tuple_function(layout, spec, fs, "_r", "_h"))
        + "\n\n\n"
    )
    src.append(
        "@_jit\ndef outputs(t, T, z, p):\n"
        "    \"\"\"The outputs at (t, z), given the time-only values T of ``timeblock`` at t.\"\"\"\n"
        + "\n".join(_tuple_function(layout, spec, outs, "_o", "_d"))
        + "\n"
    )
    vec = VectorBody(lines=em.vlines, qdd=[E.zero(x) for x in qdd], hoisted=hoisted, shared_time=not head(et), nt=len(tvals))
    return "".join(src), vec
