"""Udwadia–Kalaba solve for larger systems (n in tens to hundreds), Eqs. (22)–(27).

``uk_solve``: dense. Cholesky M = L Lᵀ (no inverse), G = L⁻¹Aᵀ by a triangular
solve, K = GᵀG, then Cholesky of K when it *proves* K is far from rank loss
(λ_min ≥ 1/||R⁻¹||_F² > rtol·trace K); only otherwise the symmetric eigen-
decomposition of K and the pseudoinverse with threshold rtol·λ_max (the rule of
:func:`ukdyn.udwadia_kalaba`).  ``uk_solve_sparse``: the same with SciPy sparse
LU factorisations of M and K for block-sparse models (e.g. multibody chains in
absolute coordinates: M block diagonal, A banded).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from ..validation import as_float_array, as_tolerance, refuses_text

__all__ = ["UKSolution", "uk_solve", "uk_solve_sparse"]

_EPS = np.finfo(float).eps


@dataclass(frozen=True, eq=False)
class UKSolution:
    """q'' (Eq. 22), Q_c (Eq. 26), λ (Eq. 22), and whether the pseudoinverse fallback ran.

    Attributes
    ----------
    qdd : ndarray, shape (n,)
        Constrained generalised accelerations q'' = a_b + M⁻¹ Q_c (Eqs. (22), (27)), in the units
        of the coordinates q per second squared (m/s² or rad/s² for SI models).
    Qc : ndarray, shape (n,)
        Generalised constraint force Q_c = -Aᵀ λ (Eq. (26)), in the units of the applied force
        ``Q`` (N or N·m).  All zeros when there are no constraints (m = 0).
    lam : ndarray, shape (m,)
        Lagrange multipliers λ of the rows of A (Eq. (22)); units of ``Q`` divided by those of
        the row of A.  Empty when m = 0.
    fallback : bool
        True when K was not proven far from rank loss and the eigen-decomposition
        pseudoinverse (threshold ``rtol``·λ_max(K)) was used instead of its factorisation.
    """

    qdd: np.ndarray
    Qc: np.ndarray
    lam: np.ndarray
    fallback: bool


def _pinv_apply(K: np.ndarray, v: np.ndarray, rtol: float) -> np.ndarray:
    w, V = np.linalg.eigh(0.5 * (K + K.T))
    wmax = w.max() if w.size else 0.0
    keep = w > rtol * wmax if wmax > 0 else np.zeros_like(w, dtype=bool)
    Vk = V[:, keep]
    return Vk @ ((Vk.T @ v) / w[keep])


def uk_solve(M: np.ndarray, Q: np.ndarray, A: np.ndarray, b: np.ndarray, *, rtol: float | None = None) -> UKSolution:
    """Dense Udwadia–Kalaba solve with Cholesky factorisations and solves only.

    Parameters
    ----------
    M : ndarray, shape (n, n)   symmetric positive definite
    Q : ndarray, shape (n,)
    A : ndarray, shape (m, n)
    b : ndarray, shape (m,)
    rtol : float, optional
        Pseudoinverse threshold on the eigenvalues of K (default max(m, n)·eps).
    """
    M, Q, A, b = (
        x if isinstance(x, np.ndarray) and x.dtype == np.float64 else as_float_array(x, nm)
        for x, nm in ((M, "mass matrix M"), (Q, "force Q"), (A, "constraint matrix A"), (b, "constraint vector b"))
    )
    A = A.reshape(-1, Q.shape[0])
    b = b.reshape(-1)
    n, m = Q.shape[0], A.shape[0]
    rtol = as_tolerance(rtol, "rtol", default=max(m, n, 1) * _EPS)
    L = sla.cholesky(M, lower=True, check_finite=False)
    a_b = sla.cho_solve((L, True), Q, check_finite=False)  # Eq. (23)
    if m == 0:
        return UKSolution(a_b, np.zeros(n), np.zeros(0), False)
    e = b - A @ a_b  # Eq. (24)
    G = sla.solve_triangular(L, A.T, lower=True, check_finite=False)  # L⁻¹Aᵀ, K = GᵀG
    K = G.T @ G
    fallback = False
    try:
        R = sla.cholesky(K, lower=True, check_finite=False)
        Rinv = sla.solve_triangular(R, np.eye(m), lower=True, check_finite=False)
        if not (np.sum(Rinv * Rinv) * np.trace(K) * rtol < 1.0):
            raise np.linalg.LinAlgError("rank in doubt")
        w = sla.cho_solve((R, True), e, check_finite=False)
    except (np.linalg.LinAlgError, ValueError):
        fallback = True
        w = _pinv_apply(K, e, rtol)
    lam = -w
    Qc = -A.T @ lam  # Eq. (26)
    qdd = a_b + sla.cho_solve((L, True), Qc, check_finite=False)  # Eqs. (22), (27)
    return UKSolution(qdd, Qc, lam, fallback)


@refuses_text()
def uk_solve_sparse(M: object, Q: np.ndarray, A: object, b: np.ndarray, *, rtol: float | None = None) -> UKSolution:
    """Sparse Udwadia–Kalaba solve: SciPy sparse LU of M and of K = A M⁻¹ Aᵀ.

    Falls back to the dense pseudoinverse when K is singular (rank in doubt).

    Parameters
    ----------
    M : sparse matrix or array_like, shape (n, n)
        Symmetric positive definite mass matrix (anything :func:`scipy.sparse.csc_matrix`
        accepts), in kg or kg·m² for SI models.
    Q : array_like, shape (n,)
        Applied generalised force (N or N·m), Eq. (23).
    A : sparse matrix or array_like, shape (m, n)
        Constraint matrix of A q'' = b (anything :func:`scipy.sparse.csr_matrix` accepts).
    b : array_like, shape (m,) or any shape of m entries
        Right-hand side of A q'' = b, flattened (units of the row of A times q'').
    rtol : float, optional
        Pseudoinverse threshold on the eigenvalues of K, relative to the largest
        (default max(m, n)·eps), used only by the fallback.

    Returns
    -------
    UKSolution
        q'' (Eq. 22), Q_c (Eq. 26), λ and whether the fallback ran.

    Raises
    ------
    ArgumentError
        For text among the inputs (:class:`~ukdyn.errors.TextNotAllowedError`), or a ``rtol``
        outside [0, 1).
    """
    import scipy.sparse as sps
    import scipy.sparse.linalg as spla

    Ms = sps.csc_matrix(M)
    As = sps.csr_matrix(A)
    Q = as_float_array(Q, "force Q")
    b = as_float_array(b, "constraint vector b").reshape(-1)
    n, m = Q.shape[0], As.shape[0]
    rtol = as_tolerance(rtol, "rtol", default=max(m, n, 1) * _EPS)
    luM = spla.splu(Ms)
    a_b = luM.solve(Q)
    if m == 0:
        return UKSolution(a_b, np.zeros(n), np.zeros(0), False)
    e = b - As @ a_b
    MiAt = luM.solve(As.T.toarray()) if m * n <= 4_000_000 else None
    K = sps.csc_matrix(As @ MiAt)
    K.eliminate_zeros()
    fallback = False
    try:
        with np.errstate(all="raise"):
            w = spla.splu(K).solve(e)
        d = np.abs(K.diagonal())
        if not np.all(np.isfinite(w)) or (
            np.linalg.norm(K @ w - e) > 1e3 * _EPS * (np.linalg.norm(e) + d.max() * np.linalg.norm(w))
        ):
            raise RuntimeError("rank in doubt")
    except (RuntimeError, FloatingPointError):
        fallback = True
        w = _pinv_apply(K.toarray(), e, rtol)
    lam = -w
    Qc = -(As.T @ lam)
    qdd = a_b + luM.solve(Qc)
    return UKSolution(qdd, Qc, lam, fallback)
