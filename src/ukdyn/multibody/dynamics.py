"""Constrained forward dynamics of a robot by Udwadia–Kalaba, Eqs. (22)–(27).

M(q) v̇ = Q_b + Q_c with Q_b = τ - h(q, v) (Eq. (1)) and the constraint force
Q_c = Aᵀ K⁺ (b - A a_b) (Eq. (26)) of the stacked frame constraints A v̇ = b.

Two evaluations of the same closed form:

* ``method="dense"`` hands M (CRBA) and Q_b (RNEA) to :func:`ukdyn.udwadia_kalaba`:
  Cholesky of M, SVD/certified Cholesky of K, rank, residual, redundant rows;
* ``method="aba"`` never forms M: a_b = M⁻¹ Q_b (Eq. (23)) and the n_c columns
  of M⁻¹ Aᵀ come from the articulated-body algorithm, O(N) each for a tree of
  N bodies, so a chain with a few constraint rows costs O(N) per evaluation
  instead of the O(N³) Cholesky of the dense M.  K = A (M⁻¹ Aᵀ) is n_c × n_c and
  its pseudoinverse follows the same policy as the dense path (rank decision
  σᵢ(K) ≤ rtol σ_max(K), certified Cholesky when K is well conditioned, the
  consistency residual ||A v̇ - b||).
"""

from __future__ import annotations

import warnings
from typing import Literal, Sequence

import numpy as np
from scipy.linalg.lapack import dpotrf as _dpotrf
from scipy.linalg.lapack import dsyev as _dsyev
from scipy.linalg.lapack import dtrtri as _dtrtri

from ..errors import InconsistentConstraintsError
from ..udwadia_kalaba import InconsistencyPolicy, UKResult, _check_finite, _groups_to_slices, consistency_scale, udwadia_kalaba
from .constraints import ConstraintSet, FrameConstraint
from .model import RobotModel

__all__ = ["forward_dynamics", "as_constraint_set", "uk_from_inverse_products"]

Method = Literal["dense", "aba"]
_EPS = np.finfo(float).eps


def as_constraint_set(robot: RobotModel, constraints: ConstraintSet | Sequence[FrameConstraint] | None) -> ConstraintSet:
    """A :class:`ConstraintSet` from a set, a sequence of constraints, or None."""
    if isinstance(constraints, ConstraintSet):
        if constraints.robot is not robot:
            raise ValueError(f"the constraint set belongs to model {constraints.robot.name!r}, not {robot.name!r}")
        return constraints
    return ConstraintSet(robot, () if constraints is None else constraints)


def uk_from_inverse_products(
    a_b: np.ndarray,
    MinvAT: np.ndarray,
    A: np.ndarray,
    b: np.ndarray,
    *,
    rtol: float | None = None,
    groups=None,
    on_inconsistent: InconsistencyPolicy = "raise",
    consistency_rtol: float = 1e-8,
    equilibrate: bool = False,
) -> UKResult:
    """The Udwadia–Kalaba solve from a_b = M⁻¹ Q_b and M⁻¹ Aᵀ (no M needed), Eqs. (22)–(27).

    Parameters
    ----------
    a_b : ndarray, shape (n,)
        Unconstrained acceleration, Eq. (23).
    MinvAT : ndarray, shape (n, n_c)
        M⁻¹ Aᵀ.
    A : ndarray, shape (n_c, n)
    b : ndarray, shape (n_c,)
    rtol, groups, on_inconsistent, consistency_rtol, equilibrate
        As in :func:`ukdyn.udwadia_kalaba` (``equilibrate`` scales each row of A to unit
        norm in the M⁻¹ metric, i.e. K to unit diagonal, before the rank decision).

    Returns
    -------
    UKResult
        With ``M`` left unset (``rank_C`` is not available on this path).
    """
    n = a_b.shape[0]
    m = A.shape[0]
    slices = (
        groups
        if isinstance(groups, dict) and all(isinstance(x, slice) for x in groups.values())
        else _groups_to_slices(groups, m)
    )
    if rtol is None:
        rtol = max(m, n, 1) * _EPS
    e = b - A @ a_b  # Eq. (24)
    if m == 0:
        Z = np.zeros((0, 0))
        return UKResult(
            qdd=a_b,
            lam=np.zeros(0),
            Qc=np.zeros(n),
            a_b=a_b,
            a_c=np.zeros(n),
            e=e,
            K=Z,
            F=Z,
            rank=0,
            sv=np.zeros(0),
            residual=0.0,
            rtol=rtol,
            groups=slices,
            A=A,
        )
    K = A @ MinvAT  # Eq. (25), n_c x n_c
    K = 0.5 * (K + K.T)
    Ks, es = K, e
    if equilibrate:
        dk = np.sqrt(np.clip(np.diag(K), 0.0, None))
        d = np.where(dk > 0, 1.0 / np.where(dk > 0, dk, 1.0), 1.0)
        Ks, es = K * np.outer(d, d), e * d
    # the rank rule of ukdyn.udwadia_kalaba: a Cholesky factor Ks = R Rᵀ with
    # ||R⁻¹||_F² · trace Ks · rtol < 1 proves λ_min > rtol λ_max (then K⁺ = K⁻¹); otherwise the
    # eigen-decomposition of the symmetric PSD Ks (its SVD) with σᵢ <= rtol σ_max read as zero.
    # Raw LAPACK calls: for tiny matrices numpy's wrappers cost more than the factorization
    R, info = _dpotrf(Ks, lower=1)
    F = None
    if info == 0:
        Rinv, info = _dtrtri(R, lower=1)
        if info == 0 and float(np.sum(Rinv * Rinv)) * float(np.trace(Ks)) * rtol < 1.0:
            F = Rinv.T @ Rinv
            r, w = m, None
    if F is None:
        w, U, info = _dsyev(Ks)
        if info != 0:
            w, U = np.linalg.eigh(Ks)
        wmax = w[-1]
        keep = w > rtol * wmax if wmax > 0 else np.zeros(m, dtype=bool)
        r = int(np.count_nonzero(keep))
        F = (U[:, keep] / w[keep]) @ U[:, keep].T  # K⁺, Eq. (25)
    lam = -F @ es  # Eq. (22)
    if equilibrate:  # back to the original rows: λ = D λ_s, F = D F_s D
        lam = d * lam
        F = F * np.outer(d, d)
    Qc = -A.T @ lam  # Eq. (26)
    a_c = -MinvAT @ lam  # Eq. (27)
    qdd = a_b + a_c
    res_vec = A @ qdd - b
    residual = float(np.sqrt(res_vec @ res_vec))
    # the core's rule: a full-rank K always has a solution, so inconsistency is tested only when
    # rank(K) < n_c, relative to the terms A v̇ - b sums (a_b included: v̇ = b = 0 at a locked state)
    scale = consistency_scale(A, a_b, qdd, b)
    if r < m and residual > consistency_rtol * scale and on_inconsistent != "ignore":
        msg = (
            f"constraints A v̇ = b are inconsistent: least-squares residual ||A v̇ - b|| = {residual:.3e} "
            f"(relative {residual / scale:.3e} > {consistency_rtol:.1e}); rank(K) = {r} of n_c = {m} rows. "
            "Remove the conflicting constraints or check that the state satisfies them"
        )
        if on_inconsistent == "raise":
            raise InconsistentConstraintsError(msg)
        warnings.warn(msg, RuntimeWarning, stacklevel=3)
    if not np.isfinite(residual):
        _check_finite(qdd, "constrained acceleration v̇")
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
        sv=None if w is None else np.clip(w[::-1], 0.0, None),
        residual=residual,
        rtol=rtol,
        groups=slices,
        A=A,
        K_solved=Ks if equilibrate else None,
    )


def forward_dynamics(
    robot: RobotModel,
    q: np.ndarray,
    v: np.ndarray,
    tau: np.ndarray | None = None,
    constraints: ConstraintSet | Sequence[FrameConstraint] | None = None,
    *,
    t: float = 0.0,
    method: Method = "dense",
    rtol: float | None = None,
    on_inconsistent: InconsistencyPolicy = "raise",
    consistency_rtol: float = 1e-8,
    equilibrate: bool = False,
    check: bool = True,
) -> UKResult:
    """Constrained acceleration v̇ and constraint force of a robot, Eqs. (19)–(27).

    Parameters
    ----------
    robot : RobotModel
    q : ndarray, shape (nq,)
        Configuration (unit quaternions checked when ``check``).
    v : ndarray, shape (nv,)
    tau : ndarray, shape (nv,), optional
        Generalized applied force (joint torques; for a floating base the first
        6 entries are a wrench on the base, usually 0).  Default 0.
    constraints : ConstraintSet or sequence of FrameConstraint, optional
    t : float
    method : {"dense", "aba"}
        Dense Cholesky of M, or O(N) articulated-body products (module docstring).
    rtol, on_inconsistent, consistency_rtol
        The pseudoinverse and consistency policies of :func:`ukdyn.udwadia_kalaba`.
    equilibrate : bool
        Row equilibration of the dense path.
    check : bool
        Validate q and v.

    Returns
    -------
    UKResult
        ``qdd`` is v̇ (size nv), ``lam`` the multipliers (Q_c = -Aᵀ λ), ``rank``,
        ``residual`` and the groups named after the constraints.
    """
    cs = as_constraint_set(robot, constraints)
    if check:
        q = robot.check_configuration(q)
        v = robot.check_velocity(v)
        tau = np.zeros(robot.nv) if tau is None else robot.check_velocity(tau, "generalized force tau")
    else:
        tau = np.zeros(robot.nv) if tau is None else np.asarray(tau, float)
    if method not in ("dense", "aba"):
        raise ValueError(f"method must be 'dense' or 'aba', got {method!r}")
    if on_inconsistent not in ("raise", "warn", "ignore"):  # a typo once fell through to 'warn'
        raise ValueError(f"on_inconsistent must be 'raise', 'warn' or 'ignore', got {on_inconsistent!r}")
    if cs.n_rows:
        terms = cs.terms(robot.kinematics(q, v), v, t)
        A, b = terms.A, terms.b
    else:
        A, b = np.zeros((0, robot.nv)), np.zeros(0)
    if method == "dense":
        M = robot.mass_matrix(q)
        Qb = tau - robot.bias_force(q, v)
        return udwadia_kalaba(
            M,
            Qb,
            A,
            b,
            rtol=rtol,
            groups=cs.groups or None,
            on_inconsistent=on_inconsistent,
            consistency_rtol=consistency_rtol,
            equilibrate=equilibrate,
        )
    a_b = robot.aba(q, v, tau)
    MinvAT = robot.minv_times(q, A.T) if A.shape[0] else np.zeros((robot.nv, 0))
    return uk_from_inverse_products(
        a_b, MinvAT, A, b, rtol=rtol, groups=cs.slices, on_inconsistent=on_inconsistent, consistency_rtol=consistency_rtol
    )
