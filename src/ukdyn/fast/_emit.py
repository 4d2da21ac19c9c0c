"""Straight-line code emission for small dense linear algebra with structural zeros.

A matrix entry is either the text of a scalar Python expression (a variable
name or a literal) or ``None`` for an entry that is zero by construction
(known from the symbolic model).  Every routine here emits unrolled scalar
statements and skips the products with a structural zero, so a diagonal mass
matrix costs n square roots and a block-sparse constraint matrix costs only its
nonzero products.  The emitted code runs unchanged under numba and CPython.

Every routine writes two versions at once: the scalar text (``Emitter.lines``,
with early ``return CODE`` on a failure and the pseudoinverse fallback) and a
branch-free text for the SIMD batch kernel (``Emitter.vlines``, flat
``name = expr`` assignments): each failure or fallback test only clears the
lane flag ``OK`` (the batch then reruns that rollout with the scalar code), so
both texts evaluate the same operations in the same order on the lanes that
stay valid.
"""

from __future__ import annotations

import re
from typing import Optional, Sequence, overload

Val = Optional[str]


OK = "_ok"  # the lane flag of the vector text: True while the scalar code would take its fast path

_IDENT = re.compile(r"[A-Za-z_][A-Za-z_0-9]*")
_BUILTIN = {
    "math",
    "sqrt",
    "sin",
    "cos",
    "tan",
    "exp",
    "log",
    "atan2",
    "floor",
    "abs",
    "if",
    "else",
    "and",
    "or",
    "not",
    "pi",
    "e",
    "asin",
    "acos",
    "atan",
    "sinh",
    "cosh",
    "tanh",
    "fabs",
    "pow",
}


class Emitter:
    """Collects indented source lines and hands out fresh variable names.

    Assignments at the top level whose right-hand side uses only *static*
    names (parameters and earlier static values) go to ``pre`` instead:
    they are evaluated once per rollout by the generated ``prepare``.
    """

    def __init__(self, prefix: str = "_w", indent: int = 1, static: set[str] | None = None) -> None:
        self.lines: list[str] = []
        self.pre: list[str] = []
        self.static: set[str] = set(static or ())
        self.hoisted: list[str] = []
        self.prefix = prefix
        self.level = indent
        self.base = indent
        self._n = 0
        # pivot name -> name of its reciprocal, bound right after the pivot (same scope),
        # so triangular solves multiply instead of dividing (divisions dominate the cost)
        self.recips: dict[str, str] = {}
        # appended to every ``return CODE`` emitted into ``lines`` (the function returns a tuple)
        self.ret_tail = ""
        # sizes m of the pseudoinverse fallbacks called (``_pinv{m}`` helpers of the module)
        self.pinv_sizes: set[int] = set()
        # the branch-free text of the SIMD kernel (no indentation); > 0 inside scalar-only code
        self.vlines: list[str] = []
        self.scalar_only = 0

    def sline(self, text: str) -> None:
        """A line of the scalar text only (control flow, fallback)."""
        self.lines.append("    " * self.level + text)

    def vline(self, text: str) -> None:
        """A line of the vector text only."""
        if not self.scalar_only:
            self.vlines.append(text)

    def flag_unless(self, cond: str) -> None:
        """Vector text: clear the lane flag unless ``cond`` holds."""
        self.vline(f"{OK} = {OK} & ({cond})")

    def fail(self, text: str) -> None:
        """Emit a failure statement such as ``return 4`` (with :attr:`ret_tail`)."""
        self.sline(text + self.ret_tail if text.startswith("return") else text)

    def pivot(self, d: str) -> str:
        """``sqrt(d)`` bound to a name, with its reciprocal recorded in ``recips``."""
        piv = self.assign(f"math.sqrt({d})")
        self.recips[piv] = self.assign(f"1.0 / {piv}")
        return piv

    def div(self, s: str, d: str) -> str:
        """Text of ``s / d``, as a product when the reciprocal of ``d`` is known."""
        r = self.recips.get(d)
        return f"({s}) * {r}" if r is not None else f"({s}) / {d}"

    def is_static(self, expr: str) -> bool:
        if self.level != self.base:
            return False
        ids = set(_IDENT.findall(expr)) - _BUILTIN
        return all(i in self.static for i in ids)

    def assign_any(self, name: str, expr: str) -> None:
        """``name = expr``, hoisted to ``pre`` when static."""
        if self.is_static(expr):
            self.pre.append("    " + f"{name} = {expr}")
            self.static.add(name)
            self.hoisted.append(name)
        else:
            self.line(f"{name} = {expr}")

    def fresh(self) -> str:
        self._n += 1
        return f"{self.prefix}{self._n}"

    def line(self, text: str) -> None:
        """A line of both texts."""
        self.lines.append("    " * self.level + text)
        self.vline(text)

    @overload
    def assign(self, expr: str, name: str | None = None) -> str: ...

    @overload
    def assign(self, expr: None, name: str | None = None) -> None: ...

    @overload
    def assign(self, expr: Val, name: str | None = None) -> Val: ...

    def assign(self, expr: Val, name: str | None = None) -> Val:
        """Bind ``expr`` to a new variable (or return None for a structural zero)."""
        if expr is None:
            return None
        name = name or self.fresh()
        self.assign_any(name, expr)
        return name


def mul(a: Val, b: Val) -> Val:
    if a is None or b is None:
        return None
    return f"{a} * {b}"


def total(terms: Sequence[Val]) -> Val:
    t = [x for x in terms if x is not None]
    if not t:
        return None
    return " + ".join(t)


def minus(a: Val, b: Val) -> Val:
    if b is None:
        return a
    if a is None:
        return f"-({b})"
    return f"{a} - ({b})"


def _flag_pivot(em: Emitter, d: str, flag: str) -> None:
    """Pivot ``d`` not positive: ``flag = False`` and ``d = 1`` (the straight-line code stays finite);
    vector text: the lane flag is cleared."""
    em.sline(f"if not {d} > 0.0:")
    em.sline(f"    {flag} = False")
    em.sline(f"    {d} = 1.0")
    em.flag_unless(f"{d} > 0.0")
    em.vline(f"{d} = {d} if {d} > 0.0 else 1.0")


def _diag(L: list[list[Val]], i: int) -> str:
    """The pivot ``L[i][i]`` of a Cholesky factor from :func:`cholesky`.

    Never a structural zero: :func:`cholesky` binds every diagonal entry with
    :meth:`Emitter.pivot` (a structurally zero pivot fails or is replaced first).
    """
    d = L[i][i]
    assert d is not None, "a Cholesky factor has no structurally zero pivot"
    return d


def cholesky(em: Emitter, M: list[list[Val]], fail: str | None = None, *, flag: str | None = None) -> list[list[Val]]:
    """Lower Cholesky factor L of symmetric M (M = L Lᵀ).

    At a pivot that is not positive either ``fail`` is emitted (e.g.
    ``return 1``), or, with ``flag``, the statement ``flag = False`` and the
    pivot is replaced by 1 so that the straight-line code stays finite.
    """
    n = len(M)
    L: list[list[Val]] = [[None] * n for _ in range(n)]
    for j in range(n):
        s = minus(M[j][j], total([mul(L[j][k], L[j][k]) for k in range(j)]))
        if s is None:
            if flag is not None:
                em.sline(f"{flag} = False  # structurally zero pivot")
                s = "1.0"
            else:
                em.sline("# structurally zero pivot")
                em.fail(str(fail))
                s = "0.0"
            em.vline(f"{OK} = False")
        d = em.assign(s)
        if flag is not None:
            _flag_pivot(em, str(d), flag)
        elif d in em.static:
            em.pre.append(f"    if not {d} > 0.0:")
            em.pre.append(f"        {fail}")
        else:
            fail_if(em, f"not {d} > 0.0", str(fail))
            em.vline(f"{d} = {d} if {d} > 0.0 else 1.0")  # a failed lane stays finite
        L[j][j] = em.pivot(d)
        for i in range(j + 1, n):
            s = minus(M[i][j], total([mul(L[i][k], L[j][k]) for k in range(j)]))
            L[i][j] = em.assign(None if s is None else em.div(s, _diag(L, j)))
    return L


def forward(em: Emitter, L: list[list[Val]], v: Sequence[Val]) -> list[Val]:
    """y = L⁻¹ v for lower-triangular L."""
    n = len(L)
    y: list[Val] = []
    for i in range(n):
        s = minus(v[i], total([mul(L[i][k], y[k]) for k in range(i)]))
        y.append(em.assign(None if s is None else em.div(s, _diag(L, i))))
    return y


def backward(em: Emitter, L: list[list[Val]], y: Sequence[Val]) -> list[Val]:
    """x = L⁻ᵀ y for lower-triangular L."""
    n = len(L)
    x: list[Val] = [None] * n
    for i in reversed(range(n)):
        s = minus(y[i], total([mul(L[k][i], x[k]) for k in range(i + 1, n)]))
        x[i] = em.assign(None if s is None else em.div(s, _diag(L, i)))
    return x


def cho_solve(em: Emitter, L: list[list[Val]], v: Sequence[Val]) -> list[Val]:
    """x = (L Lᵀ)⁻¹ v."""
    return backward(em, L, forward(em, L, v))


def matvec(em: Emitter, A: list[list[Val]], x: Sequence[Val]) -> list[Val]:
    return [em.assign(total([mul(A[i][j], x[j]) for j in range(len(x))])) for i in range(len(A))]


def gram(em: Emitter, G: list[list[Val]]) -> list[list[Val]]:
    """K = G Gᵀ (symmetric, both triangles filled)."""
    m = len(G)
    K: list[list[Val]] = [[None] * m for _ in range(m)]
    for i in range(m):
        for j in range(i + 1):
            K[i][j] = K[j][i] = em.assign(total([mul(G[i][k], G[j][k]) for k in range(len(G[i]))]))
    return K


def zero(v: Val) -> str:
    return "0.0" if v is None else v


def sumsq(xs: Sequence[Val]) -> str:
    """Text of the sum of squares of the nonzero entries."""
    return zero(total([mul(x, x) for x in xs]))


def fail_if(em: Emitter, cond: str, fail: str) -> None:
    """Scalar: ``if cond: fail``; vector: the lane flag is cleared when ``cond`` holds."""
    em.flag_unless(f"not ({cond})")
    em.sline(f"if {cond}:")
    em.level += 1
    em.fail(fail)
    em.level -= 1


def ldl(em: Emitter, K: list[list[Val]], flag: str) -> tuple[list[list[Val]], list[str]]:
    """K = L D Lᵀ (L unit lower triangular, its diagonal not stored) without square roots.

    Returns L and the names of the reciprocal pivots 1/d_j.  A pivot that is not positive
    emits ``flag = False`` and is replaced by 1 so that the straight-line code stays finite
    (vector text: the lane flag is cleared).  With W_ij = L_ij d_j:
    W_ij = K_ij - Σ_{k<j} W_ik L_jk, L_ij = W_ij / d_j, d_i = K_ii - Σ_{k<i} W_ik L_ik.
    """
    m = len(K)
    L: list[list[Val]] = [[None] * m for _ in range(m)]
    W: list[list[Val]] = [[None] * m for _ in range(m)]
    r: list[str] = []
    for j in range(m):
        s = minus(K[j][j], total([mul(W[j][k], L[j][k]) for k in range(j)]))
        if s is None:
            em.sline(f"{flag} = False  # structurally zero pivot")
            em.vline(f"{OK} = False")
            s = "1.0"
        d = str(em.assign(s))
        _flag_pivot(em, d, flag)
        r.append(str(em.assign(f"1.0 / {d}")))
        for i in range(j + 1, m):
            W[i][j] = _bind(em, minus(K[i][j], total([mul(W[i][k], L[j][k]) for k in range(j)])))
            L[i][j] = em.assign(mul(W[i][j], r[j]))
    return L, r


def _bind(em: Emitter, expr: Val) -> Val:
    """``expr`` itself when it is a name or a literal, else a new variable bound to it."""
    return expr if expr is None or re.fullmatch(r"[A-Za-z_][A-Za-z_0-9]*|[0-9.e+-]+", expr) else em.assign(expr)


def ldl_solve(em: Emitter, L: list[list[Val]], r: Sequence[str], v: Sequence[Val]) -> list[Val]:
    """x = (L D Lᵀ)⁻¹ v: unit forward substitution, scaling by 1/d, unit backward substitution."""
    m = len(L)
    y: list[Val] = []
    for i in range(m):
        y.append(_bind(em, minus(v[i], total([mul(L[i][k], y[k]) for k in range(i)]))))
    z = [em.assign(mul(y[i], r[i])) for i in range(m)]
    x: list[Val] = [None] * m
    for i in reversed(range(m)):
        x[i] = _bind(em, minus(z[i], total([mul(L[k][i], x[k]) for k in range(i + 1, m)])))
    return x


TUPLE_MAX = 1000
"""numba's limit on the length of one tuple: a larger K goes to the pseudoinverse row by row."""

SELECTED_MIN = 8
"""Smallest K (rows) whose rank certificate uses :func:`selected_trace`; smaller ones keep the
explicit L⁻¹ (the paper's closed loop, m = 2 and 3, is unchanged bit for bit)."""


def selected_trace(em: Emitter, L: list[list[Val]], r: Sequence[str]) -> str | None:
    """Text of 2·trace(K⁻¹) = 2·||R⁻¹||_F² from K = L D Lᵀ on the structure of L only.

    Takahashi's recurrence for the entries of Z = K⁻¹ on the (chordal) pattern of the factor:
    for i = m-1 … 0 and S_i = {k > i : L_ki ≠ 0},
    Z_ij = -Σ_{k∈S_i} L_ki Z_kj (j ∈ S_i) and Z_ii = 1/d_i - Σ_{k∈S_i} L_ki Z_ki.
    The cost is Σ_i |S_i|², O(m b²) for a band of width b (a chain's K), where the explicit
    L⁻¹ is dense, O(m² b).  The factor 2 covers the rounding of the recurrence (the
    certificate only decides fast path or pseudoinverse; a doubtful K takes the pseudoinverse).
    Returns None when a needed Z_kj is outside the pattern (not chordal: never for a factor
    whose fill the emitter tracked), and the caller keeps the explicit inverse.
    """
    m = len(L)
    S = [[k for k in range(i + 1, m) if L[k][i] is not None] for i in range(m)]
    for i in range(m):
        for a in S[i]:
            for b in S[i]:
                if a > b and L[a][b] is None:
                    return None
    Z: dict[tuple[int, int], Val] = {}

    def z(a: int, b: int) -> Val:
        return Z[(max(a, b), min(a, b))]

    diag: list[str] = []
    for i in reversed(range(m)):
        for j in reversed(S[i]):
            s = total([mul(L[k][i], z(k, j)) for k in S[i]])
            Z[(j, i)] = em.assign(None if s is None else f"-({s})")
        Z[(i, i)] = em.assign(minus(r[i], total([mul(L[k][i], Z[(k, i)]) for k in S[i]])))
        diag.append(str(Z[(i, i)]))
    return "2.0 * (" + " + ".join(reversed(diag)) + ")"


def psd_solve(em: Emitter, K: list[list[Val]], v: Sequence[Val], rtol: float, *, sqrt_free: bool = True) -> tuple[list[str], str]:
    """w = K⁺ v for symmetric positive semi-definite K.

    Fast path: a Cholesky factorization K = R Rᵀ, accepted only when it *proves* that
    no eigenvalue of K falls under the pseudoinverse threshold ``rtol · λ_max``:
    λ_min ≥ 1 / ||R⁻¹||_F² and λ_max ≤ trace K, so ``||R⁻¹||_F² · trace K · rtol < 1``
    is sufficient.  With ``sqrt_free`` the factorization is K = L D Lᵀ (:func:`ldl`,
    R = L D^½, no square root on the dependency chain of the pivots) and
    ||R⁻¹||_F² = Σ_i (1/d_i) Σ_j (L⁻¹)_ij²; else the square-root Cholesky.  Otherwise
    (rank lost or in doubt) the generated code calls ``_sym_pinv_apply``: a Jacobi
    eigen-decomposition and the Moore–Penrose pseudoinverse with the same rule as
    :func:`ukdyn.udwadia_kalaba`.

    Returns the names of w and of the boolean flag set when the fallback ran.
    """
    m = len(K)
    fb = em.fresh()
    w = [em.fresh() for _ in range(m)]
    structural = any(K[i][i] is None for i in range(m))
    if not structural:
        ok = em.fresh()
        em.sline(f"{ok} = True")
        if sqrt_free:
            L, r = ldl(em, K, ok)
            sel = selected_trace(em, L, r) if m >= SELECTED_MIN else None
            if sel is not None:
                fro = sel
            else:
                # X = L⁻¹ (unit lower triangular): X_ij = -(L_ij + Σ_{j<k<i} L_ik X_kj)
                X: list[list[Val]] = [[None] * m for _ in range(m)]
                for i in range(m):
                    for j in range(i):
                        s = total([L[i][j]] + [mul(L[i][k], X[k][j]) for k in range(j + 1, i)])
                        X[i][j] = em.assign(None if s is None else f"-({s})")
                fro = " + ".join(
                    r[i] if (sq := total([mul(X[i][j], X[i][j]) for j in range(i)])) is None else f"{r[i]} * (1.0 + {sq})"
                    for i in range(m)
                )
        else:
            R = cholesky(em, K, flag=ok)
            # X = R⁻¹ (lower triangular)
            X = [[None] * m for _ in range(m)]
            for i in range(m):
                X[i][i] = em.recips[_diag(R, i)]
                for j in range(i):
                    s = total([mul(R[i][k], X[k][j]) for k in range(j, i)])
                    X[i][j] = em.assign(None if s is None else f"-({s}) * {em.recips[_diag(R, i)]}")
            fro = str(total([mul(X[i][j], X[i][j]) for i in range(m) for j in range(i + 1)]))
        tr = total([K[i][i] for i in range(m)])
        em.sline(f"if {ok} and not (({fro}) * ({tr}) * {rtol!r} < 1.0):")
        em.sline(f"    {ok} = False")
        em.flag_unless(f"({fro}) * ({tr}) * {rtol!r} < 1.0")
        em.sline(f"if {ok}:")
        em.level += 1
        em.line(f"{fb} = False")
        sol = ldl_solve(em, L, r, v) if sqrt_free else cho_solve(em, R, v)
        for i in range(m):
            em.line(f"{w[i]} = {zero(sol[i])}")
        em.level -= 1
        em.sline("else:")
        em.level += 1
    else:
        em.vline(f"{OK} = False")
        for x in w:
            em.vline(f"{x} = 0.0")
    em.scalar_only += 1
    em.line(f"{fb} = True")
    em.pinv_sizes.add(m)
    if m * m < TUPLE_MAX:
        Kt = ", ".join(zero(K[i][j]) for i in range(m) for j in range(m))
    else:  # numba refuses tuples of 1000 or more items: K as a tuple of its rows
        Kt = ", ".join("(" + ", ".join(zero(K[i][j]) for j in range(m)) + ",)" for i in range(m))
    vt = ", ".join(zero(v[i]) for i in range(m))
    em.line(f"{', '.join(w)}, = _pinv{m}(({Kt},), ({vt},), {rtol!r})")
    em.scalar_only -= 1
    if not structural:
        em.level -= 1
    return w, fb


def udwadia_kalaba(
    em: Emitter,
    L: list[list[Val]],
    Q: Sequence[Val],
    A: list[list[Val]],
    b: Sequence[Val],
    *,
    rtol: float,
    equilibrate: bool,
    consistency_rtol: float,
    fail_inconsistent: str,
    need_qdd: bool,
) -> tuple[list[Val], list[Val] | None]:
    """Unrolled Udwadia–Kalaba solve, Eqs. (22)–(27), mirroring
    :func:`ukdyn.udwadia_kalaba` (Cholesky of M, G = A L⁻ᵀ, optional row
    equilibration, pseudoinverse of K = G Gᵀ with relative tolerance ``rtol``).

    Returns Q_c and (if ``need_qdd``) q''.
    """
    n = len(L)
    m = len(A)
    a_b = cho_solve(em, L, Q)  # Eq. (23)
    if m == 0:
        return [None] * n, (a_b if need_qdd else None)
    e = [em.assign(minus(zero(b[i]), total([mul(A[i][j], a_b[j]) for j in range(n)]))) for i in range(m)]  # Eq. (24)
    G = [forward(em, L, A[i]) for i in range(m)]  # rows of A L⁻ᵀ
    d: list[Val] | None = None
    if equilibrate:
        d = []
        Gs, es = [], []
        for i in range(m):
            nz = [g for g in G[i] if g is not None]
            # sqrt(fl(x²)) == |x| exactly in IEEE arithmetic: no square root for a one-entry row
            rn = em.assign(f"abs({nz[0]})" if len(nz) == 1 else f"math.sqrt({zero(total([mul(g, g) for g in G[i]]))})")
            di = em.assign(f"(1.0 / {rn} if {rn} > 0.0 else 1.0)")
            d.append(di)
            Gs.append([em.assign(mul(g, di)) for g in G[i]])
            es.append(em.assign(mul(e[i], di)))
    else:
        Gs, es = G, e
    K = gram(em, Gs)
    w, fb = psd_solve(em, K, es, rtol)
    lam = [em.assign(f"-{w[i]}" if d is None else f"{d[i]} * (-{w[i]})") for i in range(m)]  # Eq. (22)
    Qc = [
        em.assign(None if (s := total([mul(A[i][j], lam[i]) for i in range(m)])) is None else f"-({s})") for j in range(n)
    ]  # Eq. (26)

    def accelerations() -> list[Val]:
        a_c = cho_solve(em, L, Qc)  # Eq. (27)
        return [em.assign(total([a_b[j], a_c[j]])) for j in range(n)]

    def residual_check(qdd: list[Val]) -> None:
        # ||r|| > rtol (||A||_F (||a_b|| + ||q''||) + ||b||) of :func:`ukdyn.udwadia_kalaba.consistency_scale`,
        # in squares (no square roots): (x + y + z)² ≥ x² + y² + z², so this flags every case the
        # unsquared test flags (at most √3 tighter).  Only where the pseudoinverse fallback ran: the
        # certified factorization proves rank(K) = n_c, and then A q'' = b always has a solution.
        r = [em.assign(minus(total([mul(A[i][j], qdd[j]) for j in range(n)]), b[i])) for i in range(m)]
        nA2 = em.assign(sumsq([A[i][j] for i in range(m) for j in range(n)]))
        fail_if(
            em, f"{sumsq(r)} > {consistency_rtol**2!r} * ({nA2} * ({sumsq(qdd)} + {sumsq(a_b)}) + {sumsq(b)})", fail_inconsistent
        )

    qdd = accelerations() if need_qdd else None
    # only after the fallback, which the vector text never takes (the lane flag is cleared)
    em.sline(f"if {fb}:")
    em.level += 1
    em.scalar_only += 1
    residual_check(qdd if qdd is not None else accelerations())
    em.scalar_only -= 1
    em.level -= 1
    return Qc, qdd


def recover_inputs(em: Emitter, B: list[list[Val]], Qt: Sequence[Val], *, rtol: float, atol: float, fail: str) -> list[str]:
    """u with B u = Q_t in least squares (normal equations, pseudoinverse fallback), Eq. (84);
    ``fail`` runs when ||B u - Q_t|| > atol + rtol ||Q_t||."""
    n = len(B)
    nu = len(B[0])
    Bt = [[B[i][j] for i in range(n)] for j in range(nu)]
    BtB = gram(em, Bt)
    rhs = matvec(em, Bt, Qt)
    eps = 2.220446049250313e-16
    # square-root Cholesky here: an LDLᵀ changes u by ulps, and the paper ellipse's y_RMS moves by
    # ~3e-8 relative per ulp of u near cos θ = 0 (benchmarks/paper_rollout.py keeps 1e-8 to NumPy)
    u, _ = psd_solve(em, BtB, rhs, max(n, nu) * eps, sqrt_free=False)
    r = [em.assign(minus(total([mul(B[i][j], u[j]) for j in range(nu)]), Qt[i])) for i in range(n)]
    # ||r|| > atol + rtol ||Q_t|| in squares: flags every case the unsquared test flags (at most √2 tighter)
    fail_if(em, f"{sumsq(r)} > {atol**2!r} + {rtol**2!r} * ({sumsq(Qt)})", fail)
    return u
