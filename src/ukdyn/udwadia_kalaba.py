"""The numeric Udwadia–Kalaba solve, Eqs. (22)–(28), and its diagnostics.

Steps
-----
:func:`udwadia_kalaba` runs, in order: :func:`check_inputs` (shapes and
finiteness of Eq. (19)), :func:`factor_mass` (Cholesky factor of M, or None when
singular) and :func:`augment_singular_mass` (Eq. (28)), a_b and e (Eqs. (23),
(24)), :func:`scaled_constraint_matrix` (G = A L⁻ᵀ, optional row
equilibration), :func:`kinetic_pseudoinverse` (F = K⁺, Eq. (25)),
:func:`constraint_forces` (λ, Q_c, a_c, q'', Eqs. (21)–(27)) and
:func:`check_consistency` (residual and verdict).  Each is usable alone.

Pseudoinverse policy
--------------------
The constraint feedback matrix F = K⁺ of Eq. (25) is the Moore–Penrose
pseudoinverse of the kinetic matrix K = A M⁻¹ Aᵀ.  It is never formed from an
explicitly computed K: with the Cholesky factor M = L Lᵀ we take the SVD of the
scaled constraint matrix G = A L⁻ᵀ = U S Vᵀ, so that K = U S² Uᵀ.  A singular
value σᵢ(K) = sᵢ² is treated as zero when

    σᵢ(K) <= rtol · σ_max(K),   rtol = max(n_c, n) · ε  by default,

which is the resolution at which K itself is known in double precision.  The
rank of K is the number of singular values kept.  The SVD is taken only where
the rank is in doubt: a Cholesky factor K = R Rᵀ with
||R⁻¹||_F² · trace K · rtol < 1 proves λ_min(K) > rtol · λ_max(K), and then
K⁺ = K⁻¹ is applied through R directly (same answer, several times faster for
large systems).  Redundant constraints
(repeated or dependent rows, also across the f / g / h levels) therefore give
exactly the q'' of the non-redundant set, and the minimum-norm λ.

Consistency
-----------
When rank(K) < n_c the system A q'' = b may have no solution.  The result always
reports ``residual = ||A q'' - b||``; when rank(K) < n_c and the residual exceeds
``consistency_rtol · (||A||·(||a_b|| + ||q''||) + ||b||)`` (the size of the terms
that A q'' - b actually sums, see :func:`consistency_scale`) the constraints are
inconsistent and, by default, :class:`~ukdyn.errors.InconsistentConstraintsError`
is raised.  With rank(K) = n_c a solution always exists, so inconsistency is never
reported: a residual there is rounding.

Singular mass matrix
--------------------
A positive semi-definite, singular M is accepted when the constraint control
matrix C = [M; A] of Eq. (28) has full column rank (Udwadia & Phohomsiri 2006,
the paper's ref. [55]).  Because A q'' = b, the pair (q'', λ) of Eq. (19) also
solves the augmented problem with M̃ = M + α AᵀA and Q̃ = Q + α Aᵀb, and M̃ is
positive definite exactly when C has full column rank; the solve is done with
(M̃, Q̃).  ``a_b`` and ``K`` then refer to the augmented system.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from functools import cached_property
from typing import Literal, Mapping, Sequence

import numpy as np

from .errors import (
    ArgumentError,
    InconsistentConstraintsError,
    MassMatrixError,
    NonFiniteError,
    ShapeError,
)
from .validation import as_float, as_float_array, as_groups, as_tolerance

__all__ = [
    "UKResult",
    "udwadia_kalaba",
    "InconsistencyPolicy",
    "consistency_scale",
    "check_inputs",
    "factor_mass",
    "augment_singular_mass",
    "scaled_constraint_matrix",
    "kinetic_pseudoinverse",
    "constraint_forces",
    "check_consistency",
]

InconsistencyPolicy = Literal["raise", "warn", "ignore"]

_EPS = np.finfo(float).eps


@dataclass(frozen=True, eq=False)
class UKResult:
    """Result of one Udwadia–Kalaba solve.

    Attributes
    ----------
    qdd : ndarray, shape (n,)
        Constrained generalized acceleration q'' = a_b + a_c, Eq. (22).
    lam : ndarray, shape (n_c,)
        Lagrange multipliers λ = -F e, Eq. (22); Q_c = -Aᵀλ, Eq. (21).
    Qc : ndarray, shape (n,)
        Generalized constraint force Q_c = Aᵀ K⁺ (b - A a_b), Eq. (26).
    a_b : ndarray, shape (n,)
        Unconstrained acceleration M⁻¹ Q_b, Eq. (23).
    a_c : ndarray, shape (n,)
        Acceleration caused by the constraints M⁻¹ Q_c, Eq. (27).
    e : ndarray, shape (n_c,)
        Acceleration error b - A a_b, Eq. (24).
    K : ndarray, shape (n_c, n_c)
        Kinetic matrix A M⁻¹ Aᵀ, Eq. (25).
    F : ndarray, shape (n_c, n_c)
        Constraint feedback matrix K⁺, Eq. (25).
    rank : int
        Numerical rank of K under ``rtol``.
    sv : ndarray or None
        Singular values of K from the SVD path (None when the certified
        Cholesky path was taken; see :attr:`singular_values`).
    residual : float
        Consistency residual ||A q'' - b||.
    rtol : float
        Relative tolerance used for the rank decision on K.
    groups : dict of str to slice
        Rows of A (and entries of λ) that belong to each named constraint group,
        in the order of Eq. (18) / Eq. (20).
    mass_singular : bool
        True when M was singular and the augmented solve was used.
    M : ndarray, shape (n, n)
        The mass matrix the solve was given.
    A : ndarray, shape (n_c, n)
        The constraint matrix the solve was given.
    K_solved : ndarray, shape (n_c, n_c), or None
        The row-equilibrated K whose pseudoinverse was taken, when it differs
        from K (``equilibrate=True``).
    """

    qdd: np.ndarray
    lam: np.ndarray
    Qc: np.ndarray
    a_b: np.ndarray
    a_c: np.ndarray
    e: np.ndarray
    K: np.ndarray
    F: np.ndarray
    rank: int
    sv: np.ndarray | None
    residual: float
    rtol: float
    groups: Mapping[str, slice] = field(default_factory=dict)
    mass_singular: bool = False
    M: np.ndarray = field(default=None, repr=False)  # type: ignore[arg-type]
    A: np.ndarray = field(default=None, repr=False)  # type: ignore[arg-type]
    K_solved: np.ndarray | None = field(default=None, repr=False)
    """The (row-equilibrated) K whose pseudoinverse was taken, when it differs from K."""

    @property
    def n_constraints(self) -> int:
        """Number of constraint rows n_c = n_f + n_g + n_h, Eq. (5)."""
        return int(self.e.shape[0])

    @cached_property
    def singular_values(self) -> np.ndarray:
        """Singular values of K, largest first (length min(n_c, n); K has
        n_c - n further zero singular values when n_c > n)."""
        if self.sv is not None:
            return self.sv
        K = self.K if self.K_solved is None else self.K_solved
        w = np.linalg.eigvalsh(0.5 * (K + K.T)) if K.size else np.zeros(0)
        return np.clip(w[::-1], 0.0, None)

    @property
    def cond(self) -> float:
        """Condition number of K, σ_max / σ_min (inf when K is singular)."""
        n_c = self.n_constraints
        if n_c == 0:
            return 1.0
        s = self.singular_values
        if s.size < n_c or self.rank < n_c or s[-1] <= 0.0:  # singular under rtol
            return float("inf")
        return float(s[0] / s[-1])

    @cached_property
    def rank_C(self) -> int:
        """Rank of the constraint control matrix C = [M; A], Eq. (28)."""
        C = np.vstack([self.M, self.A]) if self.A.size else self.M
        s = np.linalg.svd(C, compute_uv=False)
        tol = max(C.shape) * _EPS * (s[0] if s.size else 0.0)
        return int(np.sum(s > tol))

    def lam_group(self, name: str) -> np.ndarray:
        """λ of one constraint group (λ_f, λ_g or λ_h of Eq. (20))."""
        return self.lam[self.groups[name]]

    @cached_property
    def Qc_groups(self) -> dict[str, np.ndarray]:
        """Split Q_c = Σ_group -A_groupᵀ λ_group, Eq. (6)-(8)."""
        return {k: -self.A[s].T @ self.lam[s] for k, s in self.groups.items()}


def _as_float_array(x: object, name: str, ndim: int | None = None) -> np.ndarray:
    a = x if isinstance(x, np.ndarray) and x.dtype == np.float64 else as_float_array(x, name, finite=False)
    if ndim is not None and a.ndim != ndim:
        raise ShapeError(f"{name} must be a {ndim}-D array, got shape {a.shape}")
    return a


def _check_finite(a: np.ndarray, name: str) -> None:
    if not np.all(np.isfinite(a)):
        bad = np.argwhere(~np.isfinite(a))[:5].tolist()
        raise NonFiniteError(
            f"{name} contains NaN or inf at index/indices {bad}; check the state and the model functions that produced it"
        )


def _groups_to_slices(groups: Mapping[str, int] | Sequence[tuple[str, int]] | None, m: int) -> dict[str, slice]:
    if groups is None:
        return {"constraints": slice(0, m)} if m else {}
    items = list(as_groups(groups, "groups"))
    out: dict[str, slice] = {}
    start = 0
    for name, size in items:
        out[str(name)] = slice(start, start + int(size))
        start += int(size)
    if start != m:
        raise ShapeError(f"constraint groups cover {start} rows but A has {m} rows: {items}")
    return out


def _certified_cholesky(K: np.ndarray, rtol: float) -> tuple[np.ndarray, np.ndarray] | None:
    """(R⁻¹, R) with K = R Rᵀ when every eigenvalue of K provably exceeds rtol·λ_max.

    λ_min ≥ 1/||R⁻¹||_F² and λ_max ≤ trace K, so ||R⁻¹||_F² · trace K · rtol < 1
    certifies that the rank decision of the SVD path would keep every singular
    value; then K⁺ = K⁻¹ and the SVD is skipped (it is used only where rank is in
    doubt).  Returns None otherwise.
    """
    try:
        R = np.linalg.cholesky(K)
    except np.linalg.LinAlgError:
        return None
    Rinv = np.linalg.solve(R, np.eye(K.shape[0]))
    if not np.all(np.isfinite(Rinv)):
        return None
    if float(np.sum(Rinv * Rinv)) * float(np.trace(K)) * rtol < 1.0:
        return Rinv, R
    return None


def _cho_solve(L: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(L Lᵀ)⁻¹ v by two triangular solves (numpy's gesv: far less call overhead than
    scipy's wrappers for the small systems of a simulation loop)."""
    if _is_diagonal(L):
        return v / (np.diag(L) ** 2)
    return np.linalg.solve(L.T, np.linalg.solve(L, v))


def _is_diagonal(L: np.ndarray) -> bool:
    # no off-diagonal nonzero: as many nonzeros as on the diagonal (cheaper than index arrays)
    return L.shape[0] < 2 or np.count_nonzero(L) == np.count_nonzero(np.diagonal(L))


def _solve_lower(L: np.ndarray, B: np.ndarray) -> np.ndarray:
    """L⁻¹ B (a diagonal L, common for multibody models in absolute coordinates, is a scaling)."""
    if _is_diagonal(L):
        d = np.diag(L)
        return B / (d[:, None] if B.ndim == 2 else d)
    return np.linalg.solve(L, B)


def factor_mass(M: np.ndarray, symmetry_rtol: float) -> np.ndarray | None:
    """Lower Cholesky factor L of M = L Lᵀ, or None when M is singular positive semi-definite.

    Parameters
    ----------
    M : ndarray, shape (n, n)
        Mass matrix of Eq. (1).
    symmetry_rtol : float
        Largest accepted max |M - Mᵀ| relative to max |M|.

    Returns
    -------
    ndarray, shape (n, n), or None
        None when a pivot of the factor is at the noise level n·ε·|M|·1e3 (M
        singular to working precision; see :func:`augment_singular_mass`).

    Raises
    ------
    MassMatrixError
        When M is not symmetric, or indefinite beyond that noise level.
    """
    n = M.shape[0]
    scale = float(np.max(np.abs(M))) if M.size else 0.0
    if scale == 0.0:
        return None
    asym = float(np.max(np.abs(M - M.T)))
    if asym > symmetry_rtol * scale:
        raise MassMatrixError(
            f"mass matrix M is not symmetric: max |M - Mᵀ| = {asym:.3e} "
            f"(relative {asym / scale:.3e} > {symmetry_rtol:.1e}); a mass matrix "
            "comes from a kinetic energy ½ q'ᵀ M q' and must be symmetric"
        )
    try:
        L = np.linalg.cholesky(M)
    except np.linalg.LinAlgError:
        L = None
    if L is not None:
        d = np.abs(np.diag(L))
        # a factor with a tiny pivot means M is singular to working precision; the noise level
        # n·ε·|M|·1e3 is the one below which a negative eigenvalue is also read as zero (below)
        if d.min() ** 2 > 1e3 * n * _EPS * scale:
            return L
    w = np.linalg.eigvalsh(0.5 * (M + M.T))
    if w[0] < -n * _EPS * scale * 1e3:
        raise MassMatrixError(
            f"mass matrix M is indefinite: smallest eigenvalue {w[0]:.3e}, largest "
            f"{w[-1]:.3e}; a kinetic energy cannot be negative, check signs and units"
        )
    return None


def consistency_scale(A: np.ndarray, a_b: np.ndarray, qdd: np.ndarray, b: np.ndarray) -> float:
    """Scale of the terms compared in A q'' = b: ||A||_F (||a_b|| + ||q''||) + ||b||.

    A q'' - b = A a_b + A a_c - b sums terms of size ||A|| ||a_b|| (the unconstrained
    acceleration, Eq. (23)), ||A|| ||a_c|| ≤ ||A|| (||a_b|| + ||q''||) and ||b||, so rounding
    leaves a residual of order ε times this scale.  On a steady motion q'' = 0 and b = 0
    while a_b carries the applied load (a body resting on the ground): the a_b term is what
    keeps the scale honest there.  Never zero (a tiny floor avoids 0/0).
    """
    # vector norms as sqrt(x·x): this gates a check on the hot path of every solve (multibody too)
    nA = float(np.linalg.norm(A))
    return nA * (float(np.sqrt(a_b @ a_b)) + float(np.sqrt(qdd @ qdd))) + float(np.sqrt(b @ b)) + np.finfo(float).tiny


def check_inputs(M: object, Q: object, A: object, b: object) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The four inputs of Eq. (19) as finite float arrays of matching shapes.

    n is read from the square M; an empty A (and b) becomes shape (0, n).  A
    mismatch names the quantity that is wrong: Q when it disagrees with M, M
    when Q and A agree with each other but not with M.

    Parameters
    ----------
    M : array_like, shape (n, n)
        Mass matrix.
    Q : array_like, shape (n,)
        Applied generalized force Q_b.
    A : array_like, shape (n_c, n)
        Constraint matrix of Eq. (17).
    b : array_like, shape (n_c,)
        Right-hand side of Eq. (17).

    Returns
    -------
    M, Q, A, b : ndarray

    Raises
    ------
    ShapeError, NonFiniteError, ArgumentError
    """
    M = _as_float_array(M, "mass matrix M", 2)
    Q = _as_float_array(Q, "force vector Q", 1)
    if M.shape[0] != M.shape[1]:
        raise ShapeError(f"mass matrix M must be square, shape (n, n), got {M.shape}")
    n = M.shape[0]
    A = _as_float_array(A, "constraint matrix A")
    b = _as_float_array(b, "constraint vector b")
    if Q.shape != (n,):
        k = Q.shape[0]
        if A.ndim == 2 and A.size and A.shape[1] == k:
            raise ShapeError(
                f"mass matrix M must have shape ({k}, {k}) to match Q of shape ({k},) and A of shape {A.shape}, got {M.shape}"
            )
        raise ShapeError(f"force vector Q must have shape ({n},) to match M of shape {M.shape}, got {Q.shape}")
    if A.size == 0 and b.size == 0:
        A = np.zeros((0, n))
        b = np.zeros(0)
    if A.ndim != 2 or A.shape[1] != n:
        raise ShapeError(f"constraint matrix A must have shape (n_c, {n}), got {A.shape}")
    if b.shape != (A.shape[0],):
        raise ShapeError(f"constraint vector b must have shape ({A.shape[0]},) to match A {A.shape}, got {b.shape}")
    for arr, name in ((M, "mass matrix M"), (Q, "force vector Q"), (A, "constraint matrix A"), (b, "constraint vector b")):
        _check_finite(arr, name)
    return M, Q, A, b


def augment_singular_mass(M: np.ndarray, Q: np.ndarray, A: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """M̃ = M + α AᵀA and Q̃ = Q + α Aᵀb for a singular M with C = [M; A] of full column rank.

    Since A q'' = b, the (q'', λ) of Eq. (19) also solves the problem with
    (M̃, Q̃), and M̃ is positive definite exactly when C of Eq. (28) has full
    column rank (Udwadia & Phohomsiri 2006).  α matches the scales of M and AᵀA.

    Parameters
    ----------
    M : ndarray, shape (n, n)
        Singular positive semi-definite mass matrix (zero allowed).
    Q : ndarray, shape (n,)
    A : ndarray, shape (n_c, n)
    b : ndarray, shape (n_c,)

    Returns
    -------
    M_aug, Q_aug : ndarray

    Raises
    ------
    MassMatrixError
        When rank C < n: the constrained acceleration is not unique.
    """
    n, m = M.shape[0], A.shape[0]
    C = np.vstack([M, A])
    sC = np.linalg.svd(C, compute_uv=False)
    tolC = max(C.shape) * _EPS * (sC[0] if sC.size else 0.0) * 1e3
    rank_C = int(np.sum(sC > tolC))
    if rank_C < n:
        raise MassMatrixError(
            f"mass matrix M is singular and C = [M; A] (Eq. 28) has rank {rank_C} < n = {n}: "
            "the constrained acceleration is not unique. Add the missing inertia or the "
            f"constraints that fix the massless directions (singular values of C: {sC})"
        )
    # any alpha > 0 works; match the scales of M and AᵀA (M = 0 is allowed: then C = A)
    m_norm = float(np.linalg.norm(M, 2))
    alpha = ((m_norm if m_norm > 0.0 else 1.0) / max(np.linalg.norm(A, 2) ** 2, _EPS)) if m else 1.0
    return M + alpha * (A.T @ A), Q + alpha * (A.T @ b)


def scaled_constraint_matrix(L: np.ndarray, A: np.ndarray, *, equilibrate: bool = False) -> tuple[np.ndarray, np.ndarray | None]:
    """G = A L⁻ᵀ, so that K = A M⁻¹ Aᵀ = G Gᵀ (Eq. (25)) without forming M⁻¹.

    Parameters
    ----------
    L : ndarray, shape (n, n)
        Lower Cholesky factor of M (or of the augmented M̃).
    A : ndarray, shape (n_c, n)
    equilibrate : bool
        Scale every row of G to unit norm (rows of zero norm are kept).

    Returns
    -------
    G : ndarray, shape (n_c, n)
        With the rows scaled when ``equilibrate``.
    d : ndarray, shape (n_c,), or None
        The row scales (G = D A L⁻ᵀ), None without equilibration.
    """
    # np.linalg.solve, not scipy's solve_triangular: the latter
    # is slow per tiny call under multithreaded OpenBLAS on a busy machine (measured)
    G = _solve_lower(L, A.T).T
    if not equilibrate:
        return G, None
    rn = np.linalg.norm(G, axis=1)
    d = np.where(rn > 0, 1.0 / np.where(rn > 0, rn, 1.0), 1.0)
    return G * d[:, None], d


def kinetic_pseudoinverse(G: np.ndarray, rtol: float) -> tuple[np.ndarray, np.ndarray, int, np.ndarray | None]:
    """K = G Gᵀ and its pseudoinverse F = K⁺ (Eq. (25)) under the rank decision σᵢ(K) <= rtol·σ_max(K).

    With n_c <= n a Cholesky factor K = R Rᵀ that certifies λ_min(K) >
    rtol·λ_max(K) gives K⁺ = K⁻¹ directly; otherwise the SVD of G = U S Vᵀ
    gives K⁺ = U_r S_r⁻² U_rᵀ over the singular values kept (module docstring).

    Parameters
    ----------
    G : ndarray, shape (n_c, n)
        Scaled constraint matrix (:func:`scaled_constraint_matrix`), n_c >= 1.
    rtol : float
        Relative tolerance on the singular values of K.

    Returns
    -------
    K : ndarray, shape (n_c, n_c)
    F : ndarray, shape (n_c, n_c)
        K⁺.
    rank : int
        Singular values of K kept.
    sv : ndarray or None
        Singular values of K from the SVD, None on the certified Cholesky path.
    """
    m, n = G.shape
    K = G @ G.T
    chol = _certified_cholesky(K, rtol) if m <= n else None
    if chol is not None:
        # every eigenvalue of K is provably above rtol·λ_max: K⁺ = K⁻¹, no SVD needed
        Rinv, _ = chol
        return K, Rinv.T @ Rinv, m, None
    U, s, _ = np.linalg.svd(G, full_matrices=False)
    sK = s * s
    keep = sK > rtol * sK[0] if sK[0] > 0 else np.zeros_like(sK, dtype=bool)
    Ur = U[:, keep]
    return K, (Ur / sK[keep]) @ Ur.T, int(np.sum(keep)), sK  # K⁺, Eq. (25)


def constraint_forces(
    L: np.ndarray, A: np.ndarray, a_b: np.ndarray, e: np.ndarray, F: np.ndarray, d: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """λ, Q_c, a_c and q'' from the pseudoinverse F of the (scaled) K, Eqs. (21)–(27).

    Parameters
    ----------
    L : ndarray, shape (n, n)
        Lower Cholesky factor of M.
    A : ndarray, shape (n_c, n)
    a_b : ndarray, shape (n,)
        Unconstrained acceleration M⁻¹ Q_b, Eq. (23).
    e : ndarray, shape (n_c,)
        Acceleration error b - A a_b, Eq. (24).
    F : ndarray, shape (n_c, n_c)
        K⁺ of the rows scaled by ``d`` (Eq. (25)).
    d : ndarray, shape (n_c,), optional
        Row scales of the equilibrated solve.

    Returns
    -------
    lam : ndarray, shape (n_c,)
        λ = -F e for the original rows (D F_s D e with scales), Eq. (22).
    Qc : ndarray, shape (n,)
        Q_c = -Aᵀ λ, Eqs. (21) and (26).
    a_c : ndarray, shape (n,)
        M⁻¹ Q_c, Eq. (27).
    qdd : ndarray, shape (n,)
        a_b + a_c, Eq. (22).
    """
    lam = -F @ (e if d is None else e * d)  # Eq. (22)
    if d is not None:  # back to the original rows: λ = D λ_s
        lam = d * lam
    Qc = -A.T @ lam  # Eq. (21), (26)
    a_c = _cho_solve(L, Qc)  # Eq. (27)
    return lam, Qc, a_c, a_b + a_c


def check_consistency(
    A: np.ndarray,
    qdd: np.ndarray,
    b: np.ndarray,
    a_b: np.ndarray,
    rank: int,
    *,
    consistency_rtol: float = 1e-8,
    on_inconsistent: InconsistencyPolicy = "raise",
    stacklevel: int = 2,
) -> float:
    """The residual ||A q'' - b||, and the verdict on it when rank(K) < n_c.

    With rank(K) = n_c a solution always exists and the residual is rounding;
    otherwise a residual above ``consistency_rtol`` times
    :func:`consistency_scale` means A q'' = b (Eq. (17)) has no solution.

    Parameters
    ----------
    A : ndarray, shape (n_c, n)
    qdd : ndarray, shape (n,)
    b : ndarray, shape (n_c,)
    a_b : ndarray, shape (n,)
        Unconstrained acceleration, Eq. (23) (part of the scale).
    rank : int
        rank(K).
    consistency_rtol : float
    on_inconsistent : {"raise", "warn", "ignore"}
    stacklevel : int
        Of the warning (2: the caller of this function).

    Returns
    -------
    float
        ||A q'' - b||.

    Raises
    ------
    InconsistentConstraintsError
        With the residual and the rank, when inconsistent and ``on_inconsistent="raise"``.
    """
    m = A.shape[0]
    residual = float(np.linalg.norm(A @ qdd - b))
    scale = consistency_scale(A, a_b, qdd, b)
    if rank < m and residual > consistency_rtol * scale and on_inconsistent != "ignore":
        msg = (
            f"constraints A q'' = b are inconsistent: least-squares residual ||A q'' - b|| = "
            f"{residual:.3e} (relative {residual / scale:.3e} > {consistency_rtol:.1e}); "
            f"rank(K) = {rank} of n_c = {m} rows. Remove the conflicting constraints, check that "
            "the state satisfies the position/velocity constraints, or pass "
            "on_inconsistent='warn' to accept the least-squares acceleration"
        )
        if on_inconsistent == "raise":
            raise InconsistentConstraintsError(msg)
        warnings.warn(msg, RuntimeWarning, stacklevel=stacklevel)
    return residual


def udwadia_kalaba(
    M: np.ndarray,
    Q: np.ndarray,
    A: np.ndarray,
    b: np.ndarray,
    *,
    rtol: float | None = None,
    groups: Mapping[str, int] | Sequence[tuple[str, int]] | None = None,
    on_inconsistent: InconsistencyPolicy = "raise",
    consistency_rtol: float = 1e-8,
    symmetry_rtol: float = 1e-10,
    equilibrate: bool = False,
) -> UKResult:
    """Constrained acceleration and constraint force by Udwadia–Kalaba.

    Solves the index-one problem of Eq. (19), M q'' = Q - Aᵀλ, A q'' = b, in the
    closed form of Eqs. (22)–(27).

    Parameters
    ----------
    M : array_like, shape (n, n)
        Mass matrix, symmetric positive definite, or positive semi-definite with
        C = [M; A] of full column rank (Eq. (28)).
    Q : array_like, shape (n,)
        Total applied generalized force Q_b (Eq. (1)).
    A : array_like, shape (n_c, n)
        Constraint matrix of A q'' = b, Eq. (17).  ``n_c = 0`` is allowed.
    b : array_like, shape (n_c,)
        Right-hand side of Eq. (17).
    rtol : float, optional
        Relative tolerance on the singular values of K for the pseudoinverse
        (see module docstring).  Default ``max(n_c, n) * eps``.
    groups : mapping or sequence of (name, size), optional
        Names and sizes of consecutive row groups of A (e.g. ``{"f": 2, "g": 1}``)
        used to split λ and Q_c as in Eqs. (6) and (20).
    on_inconsistent : {"raise", "warn", "ignore"}
        What to do when no q'' satisfies A q'' = b.
    consistency_rtol : float
        Relative residual above which the constraints count as inconsistent.
    symmetry_rtol : float
        Relative tolerance of the symmetry check of M.
    equilibrate : bool
        Scale every row of (A, b) to unit norm in the M⁻¹ metric before the
        rank decision, so that ``rtol`` does not depend on how each constraint
        happens to be scaled (e.g. a row multiplied by tan θ).  q'' and Q_c are
        invariant under row scaling; λ is returned for the original rows.

    Returns
    -------
    UKResult
        q'', λ, Q_c, a_b, a_c, e, K, F and the diagnostics rank(K), cond(K),
        rank(C) and the residual ||A q'' - b||.

    Raises
    ------
    ShapeError, NonFiniteError, MassMatrixError, InconsistentConstraintsError
    """
    M, Q, A, b = check_inputs(M, Q, A, b)
    n = M.shape[0]
    m = A.shape[0]
    slices = _groups_to_slices(groups, m)
    rtol = as_tolerance(rtol, "rtol (pseudoinverse tolerance on the singular values of K)", default=max(m, n, 1) * _EPS)
    consistency_rtol = as_float(consistency_rtol, "consistency_rtol", low=0.0)
    symmetry_rtol = as_float(symmetry_rtol, "symmetry_rtol", low=0.0)
    if not isinstance(equilibrate, (bool, np.bool_)):
        raise ArgumentError(f"equilibrate must be True or False, got {type(equilibrate).__name__}")
    if not isinstance(on_inconsistent, str) or on_inconsistent not in ("raise", "warn", "ignore"):
        raise ArgumentError(f"on_inconsistent must be 'raise', 'warn' or 'ignore', got {str(on_inconsistent)[:40]!r}")

    L = factor_mass(M, symmetry_rtol)
    mass_singular = L is None
    Qs = Q
    if L is None:
        Ms, Qs = augment_singular_mass(M, Q, A, b)
        L = np.linalg.cholesky(0.5 * (Ms + Ms.T))

    a_b = _cho_solve(L, Qs)  # Eq. (23)
    e = b - A @ a_b  # Eq. (24)
    if m == 0:
        K = np.zeros((0, 0))
        return UKResult(
            qdd=a_b,
            lam=np.zeros(0),
            Qc=np.zeros(n),
            a_b=a_b,
            a_c=np.zeros(n),
            e=e,
            K=K,
            F=K,
            rank=0,
            sv=np.zeros(0),
            residual=0.0,
            rtol=rtol,
            groups=slices,
            mass_singular=mass_singular,
            M=M,
            A=A,
        )

    G, d = scaled_constraint_matrix(L, A, equilibrate=bool(equilibrate))
    K, F, r, sK = kinetic_pseudoinverse(G, rtol)
    lam, Qc, a_c, qdd = constraint_forces(L, A, a_b, e, F, d)
    K_solved = None
    if d is not None:  # K and F of the original rows: K = D⁻¹ K_s D⁻¹, F = D F_s D
        K_solved = K
        K = K / np.outer(d, d)
        F = F * np.outer(d, d)
    residual = check_consistency(
        A, qdd, b, a_b, r, consistency_rtol=consistency_rtol, on_inconsistent=on_inconsistent, stacklevel=3
    )
    _check_finite(qdd, "constrained acceleration q''")
    return UKResult(
        qdd=qdd,
        lam=lam,
        Qc=Qc,
        a_b=a_b,
        a_c=a_c,
        e=e,
        K=K,
        F=F,
        rank=r,
        sv=sK,
        residual=residual,
        rtol=rtol,
        groups=slices,
        mass_singular=mass_singular,
        M=M,
        A=A,
        K_solved=K_solved,
    )
