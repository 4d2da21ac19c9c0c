"""Closed-form (symbolic) Udwadia–Kalaba equations, Eqs. (22)–(27)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Iterable, Sequence

import sympy as sp

from .errors import ConstraintError
from .expressions import as_expr, as_matrix
from .lambdify import numeric_function
from .validation import as_bool, refuses_text

__all__ = [
    "SymbolicUK",
    "symbolic_udwadia_kalaba",
    "simplify_matrix",
    "drop_manifold_terms",
    "generic_rank",
    "expression_tree_size",
]


def simplify_matrix(m: sp.MatrixBase) -> sp.Matrix:
    """Entry-wise ``sympy.simplify`` (trigonometric identities included)."""
    return as_matrix(m, "matrix").applyfunc(lambda e: sp.simplify(sp.trigsimp(sp.cancel(e))))


@dataclass(frozen=True, eq=False)
class SymbolicUK:
    """Closed-form constrained dynamics.

    Attributes
    ----------
    qdd : sympy.Matrix (n, 1)
        q'' = a_b + a_c, Eq. (22).
    Qc : sympy.Matrix (n, 1)
        Aᵀ K⁺ (b - A M⁻¹ Q_b), Eq. (26).
    lam : sympy.Matrix (n_c, 1)
        λ = -K⁺ e, Eq. (22).
    K : sympy.Matrix (n_c, n_c)
        A M⁻¹ Aᵀ, Eq. (25).
    e : sympy.Matrix (n_c, 1)
        b - A a_b, Eq. (24).
    a_b : sympy.Matrix (n, 1)
        M⁻¹ Q_b, Eq. (23).
    """

    qdd: sp.Matrix
    Qc: sp.Matrix
    lam: sp.Matrix
    K: sp.Matrix
    e: sp.Matrix
    a_b: sp.Matrix


def drop_manifold_terms(e: sp.MatrixBase, constraints: Sequence[sp.Expr], velocities: Sequence[sp.Symbol]) -> sp.Matrix:
    """Remove from each entry of e its part that vanishes on g = 0.

    Only the part of degree one in the velocities is examined: when it equals
    Σ c_i(q, t) g_i for the homogeneous linear velocity constraints g_i (the
    c_i free of velocities), it is dropped.  This is how the paper writes the
    rolling force of Eq. (51): there A_r M⁻¹ Q_σ = -(σ/m) g_r is zero on the
    constraint manifold and does not appear.
    """
    e = as_matrix(e, "e")
    v = [as_expr(vi, "velocities[]") for vi in velocities]
    if not all(isinstance(vi, sp.Symbol) for vi in v):
        raise ConstraintError(f"velocities must be SymPy symbols, got {v}")
    gs = []
    for g in (as_expr(g, "on-manifold constraint") for g in constraints):
        poly = sp.Poly(sp.expand(g), *v)
        if poly.total_degree() != 1 or any(sum(m) != 1 for m in poly.monoms()):
            continue  # only homogeneous linear velocity constraints
        gs.append(sp.Matrix([sp.diff(g, vi) for vi in v]))
    if not gs:
        return e
    G = sp.Matrix.hstack(*gs)  # (n, k): columns are constraint gradients
    out = []
    for entry in e:
        ex = sp.expand(entry)
        poly = sp.Poly(ex, *v)
        lin = sp.Add(*[coef * sp.Mul(*[vi**k for vi, k in zip(v, mon)]) for mon, coef in poly.terms() if sum(mon) == 1])
        if lin == 0:
            out.append(entry)
            continue
        ev = sp.Matrix([sp.diff(lin, vi) for vi in v])
        c = (G.T * G).LUsolve(G.T * ev)
        rest = (ev - G * c).applyfunc(lambda z: sp.simplify(sp.trigsimp(z)))
        if all(z == 0 for z in rest) and not (set(c.free_symbols) & set(v)):
            out.append(ex - lin)
        else:
            out.append(entry)
    return sp.Matrix(out)


def expression_tree_size(exprs: Iterable[sp.Basic]) -> int:
    """Number of nodes of the expressions written out as trees.

    SymPy shares equal subexpressions, so an LU solve of a dense symbolic
    matrix is a small graph whose tree is exponentially larger; tree-walking
    operations (``free_symbols``, ``xreplace``, ``simplify``, printing) pay
    for the tree.  Counted on the graph with memoization, in time linear in
    its number of distinct nodes.
    """
    memo: dict[sp.Basic, int] = {}

    def size(e: sp.Basic) -> int:
        stack = [(e, False)]
        while stack:
            node, done = stack.pop()
            if node in memo:
                continue
            if done:
                memo[node] = 1 + sum(memo[a] for a in node.args)
            else:
                stack.append((node, True))
                stack.extend((a, False) for a in node.args if a not in memo)
        return memo[e]

    return sum(size(as_expr(e, "expression")) for e in exprs)


def generic_rank(K: sp.MatrixBase, *, points: int = 3, seed: int = 0, rtol: float = 1e-10) -> int:
    """The rank of a symbolic matrix at generic values of its symbols.

    K is evaluated at ``points`` random values (uniform in [0.5, 1.5]) of its
    free symbols and the largest numerical rank found (singular values above
    ``rtol`` times the largest) is returned.  Where no evaluation is finite,
    the symbolic rank of the simplified determinant decides (full rank if
    det K ≢ 0), as before.

    Parameters
    ----------
    K : sympy.Matrix
    points : int
    seed : int
    rtol : float

    Returns
    -------
    int
    """
    import numpy as np

    K = sp.Matrix(K)
    r, c = K.shape
    if r * c == 0:
        return 0
    syms = sorted(K.free_symbols, key=str)
    rng = np.random.default_rng(seed)
    best = -1
    fn: Callable[..., Any] | None
    try:
        fn = numeric_function(syms, K, cse=True)
    except Exception:  # noqa: BLE001 - not printable to NumPy: decide symbolically
        fn = None
    for _ in range(points):
        if fn is None:
            break
        with np.errstate(all="ignore"):
            try:
                val = np.asarray(fn(*rng.uniform(0.5, 1.5, len(syms))), dtype=float)
            except Exception:  # noqa: BLE001, S112 - complex or undefined at this point: try another
                continue
        if val.shape != (r, c) or not np.all(np.isfinite(val)):
            continue
        sv = np.linalg.svd(val, compute_uv=False)
        best = max(best, int(np.sum(sv > rtol * max(sv[0], 1e-300))) if sv[0] > 0 else 0)
    if best >= 0:
        return best
    if r == c:
        return r if sp.simplify(K.det()) != 0 else r - 1
    return K.rank(simplify=True)


@refuses_text()
def symbolic_udwadia_kalaba(
    M: sp.MatrixBase,
    Q: sp.MatrixBase,
    A: sp.MatrixBase,
    b: sp.MatrixBase,
    *,
    simplify: bool = True,
    on_manifold: tuple[Sequence[sp.Expr], Sequence[sp.Symbol]] | None = None,
    max_tree_size: int = 2_000_000,
) -> SymbolicUK:
    """Closed-form Udwadia–Kalaba solution for a symbolic model.

    K⁺ is the regular inverse when K is generically nonsingular (the case
    rank(K) = n_c of the paper, decided by :func:`generic_rank` of A, which
    equals that of K = A M⁻¹ Aᵀ for a positive definite M) and SymPy's
    Moore–Penrose pseudoinverse otherwise.  No inverse is formed: M⁻¹ Q_b,
    M⁻¹ Aᵀ and K⁻¹ e are LU solves.  The formula is valid where K keeps its generic rank; use the
    numeric :func:`ukdyn.udwadia_kalaba` at singular configurations.

    Parameters
    ----------
    M : sympy.Matrix, shape (n, n)
        Mass matrix M(q, t).
    Q : sympy.Matrix, shape (n, 1)
        Applied generalized force Q_b(q, q', t).
    A : sympy.Matrix, shape (n_c, n)
        Constraint matrix of A q'' = b, Eq. (18).
    b : sympy.Matrix, shape (n_c, 1)
        Right-hand side of A q'' = b, Eq. (18).
    simplify : bool
        Simplify every entry of the results.
    on_manifold : (constraints, velocities), optional
        Velocity constraints g_i and the velocity symbols: terms of the
        acceleration error e (Eq. (24)) that vanish on g = 0 are dropped
        (:func:`drop_manifold_terms`), giving the form the paper prints.
    max_tree_size : int
        Largest closed form accepted, in nodes of its expression tree
        (:func:`expression_tree_size`).  Beyond it no symbolic step on the result
        would finish (an 8-coordinate vehicle with five constraints gives
        ~1.8e12 nodes from 1816 distinct subexpressions), so an error says so at
        once instead.

    Raises
    ------
    ConstraintError
        Shapes that do not agree.
    ModelError
        A closed form larger than ``max_tree_size``.

    Returns
    -------
    SymbolicUK
    """
    M, Q, A, b = as_matrix(M, "M"), as_matrix(Q, "Q"), as_matrix(A, "A"), as_matrix(b, "b")
    simplify = as_bool(simplify, "simplify")
    n = M.shape[0]
    if A.shape[1] != n or b.shape != (A.shape[0], 1) or Q.shape != (n, 1):
        raise ConstraintError(f"shapes do not agree: M {M.shape}, Q {Q.shape}, A {A.shape}, b {b.shape}")
    # no symbolic inverse: M⁻¹[Q_b, Aᵀ] and K⁻¹ e by LU solves
    MiQA = M.LUsolve(sp.Matrix.hstack(Q, A.T))
    a_b, MiAT = MiQA[:, 0], MiQA[:, 1:]
    e = b - A * a_b
    if on_manifold is not None:
        if not (isinstance(on_manifold, (tuple, list)) and len(on_manifold) == 2):
            raise ConstraintError(f"on_manifold must be a pair (constraints, velocities), got {type(on_manifold).__name__}")
        e = drop_manifold_terms(e, *on_manifold)
    K = A * MiAT
    if K.shape[0] == 0:
        lam = sp.zeros(0, 1)
    elif generic_rank(A) == K.shape[0]:  # rank(A M⁻¹ Aᵀ) = rank(A) for M positive definite
        lam = -K.LUsolve(e)
    else:
        lam = -K.pinv() * e
    Qc = -A.T * lam
    size = expression_tree_size(Qc)
    if size > max_tree_size:
        from .errors import ModelError

        raise ModelError(
            f"the closed-form constraint force Q_c (Eq. (26)) would have {size:.2g} operations written out "
            f"(n = {n}, n_c = {A.shape[0]}; limit max_tree_size = {max_tree_size:.2g}): too large for any symbolic "
            "step. Keep the constraints and use the numeric Udwadia-Kalaba solve (forward_dynamics, simulate) "
            "and a numeric linearization of the constrained system instead of eliminating them symbolically"
        )
    qdd = a_b - MiAT * lam
    if simplify:
        qdd, Qc, lam, K, e, a_b = (simplify_matrix(x) for x in (qdd, Qc, lam, K, e, a_b))
    return SymbolicUK(qdd=qdd, Qc=Qc, lam=lam, K=K, e=e, a_b=a_b)
