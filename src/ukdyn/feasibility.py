"""Feasibility of a prescribed motion for an underactuated system (UEP), and a
tracking simulation that refuses to run an unrealizable one.

With the UEP rows N_uᵀ (M q'' - Q_b) = 0 (Eqs. (33)–(35)) stacked on the
virtual constraints of the prescribed motion (Eq. (76)), A_t q'' = b_t
(Eqs. (78)–(80)) has a solution exactly when the inputs can produce the motion.
The least-squares residual ||A_t q'' - b_t|| of the Udwadia–Kalaba solve, and
||B_u u - Q_t|| of the input recovery (Eq. (84)), measure how far the motion is
from realizable; both are reported, and a positive verdict is required before a
simulation is run with the law's forces.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from .errors import ShapeError, UnrealizableTrajectoryError
from .inverse import Reference, TrackingLaw
from .simulate import SimulationResult, simulate
from .status import Status
from .udwadia_kalaba import udwadia_kalaba

__all__ = ["FeasibilityReport", "tracking_residual", "check_feasibility", "prescribed_motion_report", "simulate_tracking"]


@dataclass(frozen=True, eq=False)
class FeasibilityReport:
    """Realizability of a prescribed motion at sample states.

    Attributes
    ----------
    t : ndarray, shape (N,)
    residual : ndarray, shape (N,)
        Least-squares ||A_t q'' - b_t|| of UEP + trajectory constraints.
    relative_residual : ndarray, shape (N,)
        residual / (||A_t||·||q''|| + ||b_t||).
    input_residual : ndarray, shape (N,)
        ||B_u u - Q_t|| of the least-squares input recovery, Eq. (84).
    rank : ndarray of int, shape (N,)
        Numerical rank of K_t = A_t M⁻¹ A_tᵀ.
    n_constraints : int
        Rows of A_t (UEP rows + trajectory rows).
    rtol : float
        Relative residual above which a sample is infeasible.
    """

    t: np.ndarray
    residual: np.ndarray
    relative_residual: np.ndarray
    input_residual: np.ndarray
    rank: np.ndarray
    n_constraints: int
    rtol: float

    @property
    def feasible(self) -> bool:
        return bool(np.all(self.relative_residual <= self.rtol))

    @property
    def status(self) -> Status:
        """:attr:`~ukdyn.status.Status.SUCCESS` when realizable, else ``UNREALIZABLE`` (the status of
        the same failure during a run, :mod:`ukdyn.status`)."""
        return Status.SUCCESS if self.feasible else Status.UNREALIZABLE

    @property
    def success(self) -> bool:
        """Same as :attr:`feasible` (the name every result uses)."""
        return self.feasible

    @property
    def worst(self) -> int:
        """Index of the sample with the largest relative residual."""
        return int(np.argmax(self.relative_residual))

    @property
    def message(self) -> str:
        i = self.worst
        verdict = "realizable" if self.feasible else "NOT realizable with these inputs"
        return (
            f"prescribed motion is {verdict}: max relative residual {self.relative_residual[i]:.3e} "
            f"(||A_t q'' - b_t|| = {self.residual[i]:.3e}, ||B_u u - Q_t|| = "
            f"{self.input_residual[i]:.3e}) at t = {self.t[i]:.6g}; rank(K_t) = {self.rank[i]} of "
            f"{self.n_constraints} rows; tolerance {self.rtol:.1e}"
        )

    def raise_if_infeasible(self) -> None:
        """Raise :class:`~ukdyn.errors.UnrealizableTrajectoryError` unless feasible."""
        if not self.feasible:
            raise UnrealizableTrajectoryError(
                self.message + ". Prescribe fewer coordinates (one per input) or a motion compatible with the unactuated dynamics"
            )


def tracking_residual(
    law: TrackingLaw, reference: Reference, t: float, q: np.ndarray, qd: np.ndarray
) -> tuple[float, float, float, int]:
    """Residuals of the tracking constraints at one state.

    Returns
    -------
    residual, relative_residual, input_residual : float
    rank : int
    """
    s = law.system
    A, b = law.constraint_terms(t, q, qd, reference)
    M = s.numeric.mass_matrix(t, q)
    Qb = law.applied_force(t, q, qd)
    res = udwadia_kalaba(M, Qb, A, b, rtol=law.singular_rtol, equilibrate=True, on_inconsistent="ignore")
    scale = float(np.linalg.norm(A) * np.linalg.norm(res.qdd) + np.linalg.norm(b)) + np.finfo(float).tiny
    B = s.numeric.input_influence(t, q)
    u, *_ = np.linalg.lstsq(B, res.Qc, rcond=None)
    return res.residual, res.residual / scale, float(np.linalg.norm(B @ u - res.Qc)), res.rank


def check_feasibility(
    law: TrackingLaw, reference: Reference, t: Sequence[float], q: np.ndarray, qd: np.ndarray, *, rtol: float = 1e-8
) -> FeasibilityReport:
    """Evaluate the realizability of the prescribed motion at sample states.

    Parameters
    ----------
    law : TrackingLaw
    reference : callable ``t -> {name: [value, d/dt, d²/dt²]}``
    t : array_like, shape (N,)
    q, qd : ndarray, shape (N, n)
        Sample states (e.g. the reference itself, or a simulated trajectory).
    rtol : float
        Relative residual tolerance.

    Returns
    -------
    FeasibilityReport
    """
    ts = np.atleast_1d(np.asarray(t, dtype=float))
    n = law.system.n
    q = np.asarray(q, dtype=float).reshape(-1, n)
    qd = np.asarray(qd, dtype=float).reshape(-1, n)
    if not (q.shape[0] == qd.shape[0] == ts.shape[0]):
        raise ShapeError(f"t {ts.shape}, q {q.shape}, qd {qd.shape} must have the same number of samples")
    rows = [tracking_residual(law, reference, ti, qi, vi) for ti, qi, vi in zip(ts, q, qd)]
    a = np.array([r[:3] for r in rows], dtype=float).reshape(-1, 3)
    return FeasibilityReport(
        t=ts,
        residual=a[:, 0],
        relative_residual=a[:, 1],
        input_residual=a[:, 2],
        rank=np.array([r[3] for r in rows], dtype=int),
        n_constraints=int(law.index_one.n_constraints),
        rtol=rtol,
    )


def prescribed_motion_report(
    system, t: Sequence[float], q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, *, rtol: float = 1e-8
) -> FeasibilityReport:
    """Realizability of a fully prescribed motion q_d(t) (every coordinate given).

    The generalized force the motion needs is Q_t = M q_d'' - Q_b (Eq. (29));
    it is realizable when B_u u = Q_t has a solution (Eq. (84)), i.e. when
    N_uᵀ Q_t = 0 (the UEP, Eq. (33)).

    Parameters
    ----------
    system : MechanicalSystem without physical constraints, with B_u
    t : array_like, shape (N,)
    q, qd, qdd : ndarray, shape (N, n)

    Returns
    -------
    FeasibilityReport
        ``residual`` = ``input_residual`` = ||B_u u - Q_t||, ``relative_residual``
        = that / ||Q_t||, ``rank`` = rank(B_u), ``n_constraints`` = n.
    """
    num = system.numeric
    n = num.n
    ts = np.atleast_1d(np.asarray(t, dtype=float))
    q, qd, qdd = (np.asarray(a, dtype=float).reshape(-1, n) for a in (q, qd, qdd))
    if not (q.shape[0] == qd.shape[0] == qdd.shape[0] == ts.shape[0]):
        raise ShapeError(f"t {ts.shape}, q {q.shape}, qd {qd.shape}, qdd {qdd.shape} must have the same number of samples")
    res, rel, rank = [], [], []
    for ti, qi, vi, ai in zip(ts, q, qd, qdd):
        terms = num.evaluate(ti, qi, vi)
        if terms.A.shape[0]:
            raise ShapeError("prescribed_motion_report needs a system without physical constraints")
        Qt = terms.M @ ai - terms.Q
        B = num.input_influence(ti, qi)
        u, *_ = np.linalg.lstsq(B, Qt, rcond=None)
        r = float(np.linalg.norm(B @ u - Qt))
        res.append(r)
        rel.append(r / max(float(np.linalg.norm(Qt)), np.finfo(float).tiny))
        rank.append(int(np.linalg.matrix_rank(B)))
    a = np.array(res)
    return FeasibilityReport(
        t=ts, residual=a, relative_residual=np.array(rel), input_residual=a, rank=np.array(rank), n_constraints=n, rtol=rtol
    )


def simulate_tracking(
    law: TrackingLaw,
    reference: Reference,
    q0: np.ndarray,
    qd0: np.ndarray,
    *,
    t_final: float,
    dt: float,
    rtol: float = 1e-8,
    **simulate_options,
) -> SimulationResult:
    """Simulate the plant under the UEP tracking law, checking realizability at every stage.

    Before every use of the law's force the residual of A_t q'' = b_t is checked;
    an unrealizable motion raises instead of being simulated with wrong forces.

    Raises
    ------
    UnrealizableTrajectoryError
        With t, the residuals and the rank of K_t.
    """
    law_u = law.controller(reference)

    def controller(t: float, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        rep = check_feasibility(law, reference, [t], q[None, :], qd[None, :], rtol=rtol)
        rep.raise_if_infeasible()
        return law_u(t, q, qd)

    return simulate(law.system, q0, qd0, t_final=t_final, dt=dt, controller=controller, **simulate_options)
