"""Inverse dynamics of floating-base robots by the Underactuation Equivalence Principle.

A floating-base robot has six unactuated base coordinates: B_u = [0; I]
(Eq. (29)).  Contacts A_c v̇ = b_c act with forces f, M v̇ + h = B_u u + A_cᵀ f.
Both the motors and the contacts can only produce generalized forces in the
range of B = [B_u, A_cᵀ]; the UEP (Eqs. (30)–(35)) turns that into the
acceleration constraint

    N_uᵀ (M v̇ - Q_b) = 0,   N_u = ker(Bᵀ),   Q_b = -h,

stacked with the contacts and the prescribed motion A_t v̇ = b_t (joint or task
space, Eq. (76)) into A v̇ = b, which the Udwadia–Kalaba solve answers (Eq. (78)).
The required force Q_t = M v̇ - Q_b (= Q_c of that solve) is then split into
contact forces and joint torques (Eq. (84)): the base rows N_bᵀ Q_t = N_bᵀ A_cᵀ f
(N_b = ker(B_uᵀ)) give the minimum-norm f, and B_u u = Q_t - A_cᵀ f gives u.

When the contacts cannot balance the base wrench of the prescribed motion, A v̇ = b
has no solution: the :class:`~ukdyn.feasibility.FeasibilityReport` carries the
residuals, as for the cart-pole.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
from scipy.linalg.lapack import dpotrf as _dpotrf
from scipy.linalg.lapack import dpotrs as _dpotrs
from scipy.linalg.lapack import dsyev as _dsyev
from scipy.linalg.lapack import dtrtri as _dtrtri

from ..errors import ShapeError
from ..feasibility import FeasibilityReport
from ..errors import MassMatrixError
from ..udwadia_kalaba import UKResult, consistency_scale
from ..underactuation import input_null_space_numeric
from .constraints import ConstraintSet, FrameConstraint
from .dynamics import uk_from_inverse_products
from .model import RobotModel

__all__ = ["FloatingBaseInverseDynamics", "inverse_dynamics"]

_EPS = np.finfo(float).eps


@dataclass(frozen=True, eq=False)
class FloatingBaseInverseDynamics:
    """Joint torques and contact forces that produce a prescribed motion.

    Attributes
    ----------
    vdot : ndarray, shape (nv,)
        The acceleration of the prescribed motion (UEP + contacts + tasks).
    u : ndarray, shape (n_u,)
        Inputs, B_u u = Q_t - A_cᵀ f (joint torques for B_u = [0; I]).
    contact_forces : dict of str to ndarray
        Force (3) or wrench (6) of each contact on the robot, world axes.
    f : ndarray, shape (n_c,)
        All contact forces stacked.
    Q_t : ndarray, shape (nv,)
        Generalized force the motion needs, M v̇ + h.
    uk : UKResult
        The Udwadia–Kalaba solve of the stacked constraints.
    report : FeasibilityReport
        Residuals ||A v̇ - b|| and ||B_u u + A_cᵀ f - Q_t||, rank, verdict.
    n_uep : int
        Number of UEP rows (dimension of ker([B_u, A_cᵀ]ᵀ)).
    """

    vdot: np.ndarray
    u: np.ndarray
    contact_forces: dict
    f: np.ndarray
    Q_t: np.ndarray
    uk: UKResult
    report: FeasibilityReport
    n_uep: int

    @property
    def feasible(self) -> bool:
        return self.report.feasible

    def __repr__(self) -> str:  # the dataclass repr printed the whole UK solve (K, F, A: hundreds of numbers)
        rel = float(np.max(self.report.relative_residual)) if self.report.relative_residual.size else 0.0
        return (
            f"FloatingBaseInverseDynamics(feasible={self.feasible}, relative residual {rel:.1e}, "
            f"|u|_max={float(np.max(np.abs(self.u), initial=0.0)):.4g}, contacts={list(self.contact_forces)}, "
            f"rank {self.uk.rank} of {self.uk.lam.size} rows, n_uep={self.n_uep})"
        )


def _selection_columns(B: np.ndarray) -> np.ndarray | None:
    """Row indices hit by B when B is a selection matrix (distinct unit columns), else None."""
    if B.shape[1] == 0 or not np.all((B == 0.0) | (B == 1.0)) or not np.all(B.sum(axis=0) == 1.0):
        return None
    rows = np.argmax(B, axis=0)
    return rows if np.unique(rows).size == rows.size else None


def _null_spaces(
    B: np.ndarray, Ac: np.ndarray, rows: np.ndarray | None = None, un: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """N = ker([B, A_cᵀ]ᵀ) (Eq. (30) with the contacts as inputs) and N_b = ker(Bᵀ).

    For a selection B (e.g. [0; I]) both are found on the unactuated coordinates only:
    N = [ker(A_c,u); 0] with A_c,u the columns of A_c on those coordinates.
    """
    n = B.shape[0]
    rows = _selection_columns(B) if rows is None else rows
    if rows is None:
        return input_null_space_numeric(np.hstack([B, Ac.T])), input_null_space_numeric(B)
    if un is None:
        un = np.setdiff1d(np.arange(n), rows)
    Nb = np.zeros((n, un.size))
    Nb[un, np.arange(un.size)] = 1.0
    if Ac.shape[0] == 0:
        return Nb, Nb
    Acu = Ac[:, un]
    # common case first: the contacts reach every unactuated direction (Gram matrix certified
    # positive definite, λ_min > n ε λ_max) and N is empty; otherwise the SVD decides
    G = Acu.T @ Acu
    R, info = _dpotrf(G, lower=1)
    if info == 0:
        Rinv, info = _dtrtri(R, lower=1)
        if info == 0 and float(np.sum(Rinv * Rinv)) * float(np.trace(G)) * G.shape[0] * _EPS < 1.0:
            return np.zeros((n, 0)), Nb
    _, s, Vt = np.linalg.svd(Acu)
    tol = max(Acu.shape) * _EPS * (s[0] if s.size else 0.0)
    r = int(np.sum(s > tol))
    return Nb @ Vt[r:].T, Nb


def _psd_pinv_solve(S: np.ndarray, y: np.ndarray) -> np.ndarray:
    """S⁺ y for a small symmetric PSD S (eigenvalues <= n ε λ_max read as zero)."""
    w, U, info = _dsyev(S)
    if info != 0:
        w, U = np.linalg.eigh(S)
    keep = w > S.shape[0] * _EPS * max(w[-1], 0.0) if w.size else w > 0
    Uk = U[:, keep]
    return Uk @ ((Uk.T @ y) / w[keep])


def inverse_dynamics(
    robot: RobotModel,
    q: np.ndarray,
    v: np.ndarray,
    *,
    contacts: ConstraintSet | Sequence[FrameConstraint] = (),
    tasks: Sequence[FrameConstraint] = (),
    B_u: np.ndarray | None = None,
    t: float = 0.0,
    rtol: float = 1e-8,
    check: bool = True,
) -> FloatingBaseInverseDynamics:
    """UEP inverse dynamics: torques and contact forces for a prescribed motion, Eqs. (29)–(39), (76)–(84).

    Parameters
    ----------
    robot : RobotModel
    q : ndarray, shape (nq,)
    v : ndarray, shape (nv,)
    contacts : ConstraintSet or sequence of FrameConstraint
        Physical constraints whose forces are unknown (feet, welds, loops).
    tasks : ConstraintSet or sequence of FrameConstraint
        The prescribed motion (:class:`~ukdyn.multibody.tasks.JointTask`,
        :class:`~ukdyn.multibody.tasks.FrameTask`, or any frame constraint).
    B_u : ndarray, shape (nv, n_u), optional
        Input matrix; default ``robot.input_matrix()`` ([0; I] for a floating base).
        With dependent columns (two inputs acting on the same direction) the
        inputs are not unique and ``u`` is the least-squares minimum-norm one.
    t : float
    rtol : float
        Relative residual above which the motion counts as not realizable.
    check : bool
        Validate q and v.

    Returns
    -------
    FloatingBaseInverseDynamics

    Raises
    ------
    ShapeError
        B_u without nv rows.
    """
    if check:
        q = robot.check_configuration(q)
        v = robot.check_velocity(v)
    nv = robot.nv
    B = robot.input_matrix() if B_u is None else np.asarray(B_u, dtype=float)
    if B.ndim != 2 or B.shape[0] != nv:
        base = f" (6 base + joint velocities; default [0; I] of shape ({nv}, {nv - 6}))" if robot.floating_base else ""
        raise ShapeError(f"{robot.name}: B_u must have shape (nv, n_u) with nv = {nv} rows{base}, got {B.shape}")
    if not np.all(np.isfinite(B)):
        raise ShapeError(f"{robot.name}: B_u has NaN/inf entries")
    cc = contacts if isinstance(contacts, ConstraintSet) else ConstraintSet(robot, contacts)
    ct = tasks if isinstance(tasks, ConstraintSet) else ConstraintSet(robot, tasks)
    kin = robot.kinematics(q, v)
    Tc = cc.terms(kin, v, t)
    Tt = ct.terms(kin, v, t)
    M = robot.mass_matrix(q)
    Qb = -robot.bias_force(q, v)
    sel = robot.actuated_velocity_indices if B_u is None else _selection_columns(B)
    N, Nb = _null_spaces(B, Tc.A, sel, robot.unactuated_velocity_indices if B_u is None else None)
    A = np.vstack([Tc.A, Tt.A, N.T @ M])  # Eq. (35) rows last
    b = np.concatenate([Tc.b, Tt.b, N.T @ Qb])
    groups = [("contacts", Tc.A.shape[0]), ("tasks", Tt.A.shape[0]), ("uep", N.shape[1])]
    # Udwadia–Kalaba on the stacked rows (Eq. (78)); M⁻¹ products by one Cholesky factor of M
    L, info = _dpotrf(M, lower=1)
    if info != 0:
        raise MassMatrixError(
            f"{robot.name}: M(q) is not positive definite at this configuration (LAPACK "
            f"dpotrf info {info}); check the inertias of the robot description"
        )
    MiQ, _ = _dpotrs(L, np.column_stack([Qb, A.T]), lower=1)
    uk = uk_from_inverse_products(MiQ[:, 0], MiQ[:, 1:], A, b, groups=groups, on_inconsistent="ignore", equilibrate=True)
    Qt = uk.Qc  # = M v̇ - Q_b
    # split Q_t: the base rows fix the contact forces (minimum norm), then the motors
    nc = Tc.A.shape[0]
    if nc and Nb.shape[1]:
        C = Nb.T @ Tc.A.T  # contact forces seen by the unactuated rows
        f = C.T @ _psd_pinv_solve(C @ C.T, Nb.T @ Qt)  # minimum-norm solution of C f = N_bᵀ Q_t
    else:
        f = np.zeros(nc)
    rest = Qt - Tc.A.T @ f
    if sel is not None:  # B_u = [0; I]: u is read off, the residual is what is left on the base rows
        u = rest[sel]
        rv = rest.copy()
        rv[sel] = 0.0
    else:
        u = np.linalg.lstsq(B, rest, rcond=None)[0]
        rv = B @ u - rest
    in_res = float(np.sqrt(rv @ rv))
    scale = consistency_scale(A, uk.a_b, uk.qdd, b)
    rel = max(uk.residual / scale, in_res / (float(np.linalg.norm(Qt)) + np.finfo(float).tiny))
    report = FeasibilityReport(
        t=np.array([t]),
        residual=np.array([uk.residual]),
        relative_residual=np.array([rel]),
        input_residual=np.array([in_res]),
        rank=np.array([uk.rank]),
        n_constraints=int(A.shape[0]),
        rtol=rtol,
    )
    forces, start = {}, 0
    for c in cc.constraints:
        forces[c.name] = f[start : start + c.n_rows]
        start += c.n_rows
    return FloatingBaseInverseDynamics(
        vdot=uk.qdd, u=u, contact_forces=forces, f=f, Q_t=Qt, uk=uk, report=report, n_uep=int(N.shape[1])
    )
