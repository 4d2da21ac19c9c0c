"""Time integration on the configuration manifold (Lie group) and drift stabilization.

A configuration with a free-flyer base is not a vector: q ⊕ v (Pinocchio
``integrate``) replaces q + v.  :func:`lie_rk_step` is the Runge–Kutta–Munthe-Kaas
form of any explicit tableau (ukdyn's :data:`~ukdyn.RK4` by default): the stages
live in the tangent space at qⁱ, qᵢ = qⁱ ⊕ θᵢ, and the velocity vᵢ at qᵢ is
pulled back by the inverse of ∂(q ⊕ θ)/∂θ (Pinocchio ``dIntegrate``), so the
method keeps its classical order (4 for RK4) on SE(3) × ℝⁿ.  For a model
whose joints are all 1-D revolute/prismatic the step is the ordinary one.

:func:`project_state` is the kinetic-energy-metric projection of
:mod:`ukdyn.stabilization` on the manifold: positions by Gauss–Newton
Δ = -M⁻¹ A_pᵀ (A_p M⁻¹ A_pᵀ)⁺ φ(q), q ← q ⊕ Δ, then velocities onto A v = c.
"""

from __future__ import annotations

import time
from typing import Callable, Literal, Sequence

import numpy as np

from ..dynamics import Controller
from ..errors import NonFiniteError, ShapeError, UkdynError
from ..integrators import RK4, ButcherTableau
from ..simulate import SimulationResult, time_grid
from ..stabilization import _weighted_correction
from ..status import Status
from .constraints import ConstraintSet, FrameConstraint
from .dynamics import Method, as_constraint_set, forward_dynamics
from .model import RobotModel

__all__ = ["lie_rk_step", "project_state", "simulate"]

Accel = Callable[[float, np.ndarray, np.ndarray], np.ndarray]


def lie_rk_step(
    robot: RobotModel, accel: Accel, t: float, q: np.ndarray, v: np.ndarray, dt: float, tableau: ButcherTableau = RK4
) -> tuple[np.ndarray, np.ndarray]:
    """One explicit Runge–Kutta–Munthe-Kaas step (qⁱ, vⁱ) → (qⁱ⁺¹, vⁱ⁺¹), Eq. (94) on the manifold.

    Parameters
    ----------
    robot : RobotModel
    accel : callable ``(t, q, v) -> v̇``
    t, dt : float
    q : ndarray, shape (nq,)
    v : ndarray, shape (nv,)
    tableau : ButcherTableau

    Returns
    -------
    q, v : ndarray
    """
    s = tableau.stages
    a, bw, c = tableau.a, tableau.b, tableau.c
    kth: list[np.ndarray] = []
    kv: list[np.ndarray] = []
    euclid = robot.is_euclidean
    for i in range(s):
        th = np.zeros(robot.nv)
        vi = v.copy()
        for j in range(i):
            if a[i, j] != 0.0:
                th = th + dt * a[i, j] * kth[j]
                vi = vi + dt * a[i, j] * kv[j]
        qi = robot.integrate(q, th) if i else q
        kth.append(vi if (euclid or i == 0) else np.linalg.solve(robot.integrate_jacobian(q, th), vi))
        kv.append(np.asarray(accel(t + c[i] * dt, qi, vi), dtype=float))
    th = np.asarray(sum(dt * bw[i] * kth[i] for i in range(s) if bw[i] != 0.0), dtype=float)
    vn = v + sum(dt * bw[i] * kv[i] for i in range(s) if bw[i] != 0.0)
    return robot.integrate(q, th), vn


def project_state(
    robot: RobotModel,
    cs: ConstraintSet | Sequence[FrameConstraint],
    t: float,
    q: np.ndarray,
    v: np.ndarray,
    *,
    tol: float = 1e-12,
    max_iter: int = 5,
) -> tuple[np.ndarray, np.ndarray]:
    """Project (q, v) onto the position and velocity constraints (kinetic-energy metric).

    Parameters
    ----------
    robot : RobotModel
    cs : ConstraintSet or sequence of FrameConstraint
    t : float
    q : ndarray, shape (nq,)
    v : ndarray, shape (nv,)
    tol : float
        Target max |φ(q)| of the position constraints.
    max_iter : int
        Gauss–Newton steps at most.

    Returns
    -------
    q, v : ndarray
        With ||φ(q)|| ≤ tol (or after ``max_iter`` Gauss–Newton steps) and A v = c.

    Examples
    --------
    ``q0, v0 = project_state(robot, [contact], 0.0, q, v)`` gives a consistent
    initial state for :func:`simulate`.
    """
    cs = as_constraint_set(robot, cs)
    q, v = robot.check_configuration(q), robot.check_velocity(v)
    if not len(cs):
        return q, v
    rows = cs.position_rows()
    z = np.zeros(robot.nv)
    for _ in range(max_iter):
        kin = robot.kinematics(q, z)
        phi = cs.position_residual(q, t, kin=kin)
        if phi.size == 0 or float(np.max(np.abs(phi))) <= tol:
            break
        Ap = cs.terms(kin, z, t).A[rows]
        q = robot.integrate(q, _weighted_correction(robot.mass_matrix(q), Ap, phi))
    kin = robot.kinematics(q, v)
    A = cs.terms(kin, v, t).A
    r = A @ v - cs.velocity_target(t)
    if r.size and float(np.max(np.abs(r))) > 0.0:
        v = v + _weighted_correction(robot.mass_matrix(q), A, r)
    return q, v


def simulate(
    robot: RobotModel,
    q0: np.ndarray,
    v0: np.ndarray,
    *,
    constraints: ConstraintSet | Sequence[FrameConstraint] | None = None,
    t_final: float,
    dt: float,
    t0: float = 0.0,
    controller: Controller | None = None,
    tableau: ButcherTableau = RK4,
    stabilization: Literal["none", "projection"] = "none",
    method: Method = "dense",
    rtol: float | None = None,
    check_initial: bool = True,
    initial_atol: float = 1e-8,
) -> SimulationResult:
    """Simulate a constrained robot with Lie-group RK4 and the Udwadia–Kalaba dynamics.

    Parameters
    ----------
    robot : RobotModel
    q0 : ndarray, shape (nq,)
    v0 : ndarray, shape (nv,)
    constraints : ConstraintSet or sequence of FrameConstraint, optional
    t_final, dt, t0 : float
        Horizon and fixed step (T - t0 a multiple of dt, Eq. (93)).
    controller : callable ``(t, q, v) -> tau``, optional
        Generalized force (size nv) at every stage.
    tableau : ButcherTableau
        Explicit method (RK4 by default), applied in Munthe-Kaas form.
    stabilization : {"none", "projection"}
        Project onto the constraint manifold after every step.
    method : {"dense", "aba"}
        Evaluation of the UK solve (see :func:`forward_dynamics`).
    rtol : float, optional
        Pseudoinverse tolerance.
    check_initial : bool
        Refuse an initial state that violates the constraints by more than ``initial_atol``.
    initial_atol : float
        Largest accepted |position| and |velocity| residual of the initial state
        (units of each residual: m, rad, m/s, rad/s).

    Returns
    -------
    SimulationResult
        ``q`` has nq columns, ``qd`` and ``qdd`` nv (v and v̇); ``residual_f`` the
        position residuals, ``residual_g`` A v - c; ``info`` holds ``nq``, ``nv``,
        ``configuration_names`` (the nq columns of ``q``; ``coordinate_names`` name
        the nv velocity columns), ``seconds`` and ``constraint_groups``.

    Raises
    ------
    ConstraintError
        The initial state violates the constraints.
    UkdynError
        Any model or constraint error, with the time it occurred.
    """
    cs = as_constraint_set(robot, constraints)
    q0 = robot.check_configuration(q0)
    v0 = robot.check_velocity(v0)
    if stabilization not in ("none", "projection"):
        raise ValueError(f"stabilization must be 'none' or 'projection', got {stabilization!r}")
    n_steps = time_grid(t_final, dt, t0=t0)
    if check_initial and len(cs):
        from ..errors import ConstraintError

        f0 = cs.position_residual(q0, t0)
        g0 = cs.velocity_residual(q0, v0, t0)
        bad = [f"position residual max {np.max(np.abs(f0)):.3e}"] if f0.size and np.max(np.abs(f0)) > initial_atol else []
        if g0.size and np.max(np.abs(g0)) > initial_atol:
            bad.append(f"velocity residual max {np.max(np.abs(g0)):.3e}")
        if bad:
            raise ConstraintError(
                f"{robot.name}: the initial state violates the constraints ({'; '.join(bad)}, "
                f"tolerance {initial_atol:.0e}); start on the constraint manifold (e.g. with "
                "ukdyn.multibody.project_state) or pass check_initial=False"
            )

    def tau_of(t, q, v):
        if controller is None:
            return None
        tau = np.asarray(controller(t, q, v), dtype=float)
        if tau.shape != (robot.nv,):
            raise ShapeError(
                f"{robot.name}: the controller returned a generalized force of shape {tau.shape}; "
                f"it must return shape ({robot.nv},) (nv, one entry per velocity "
                f"{robot.velocity_names[:4]}...; for a floating base the first 6 are the base wrench)"
            )
        return tau

    def accel(t, q, v):
        return forward_dynamics(robot, q, v, tau_of(t, q, v), cs, t=t, method=method, rtol=rtol, check=False).qdd

    T = t0 + dt * np.arange(n_steps + 1)
    Q = np.empty((n_steps + 1, robot.nq))
    V = np.empty((n_steps + 1, robot.nv))
    Q[0], V[0] = q0, v0
    tic = time.perf_counter()
    q, v = q0, v0
    for i in range(n_steps):
        try:
            q, v = lie_rk_step(robot, accel, T[i], q, v, dt, tableau)
            if not (np.all(np.isfinite(q)) and np.all(np.isfinite(v))):
                raise NonFiniteError(f"state became NaN/inf at t = {T[i + 1]:.6g}; try a smaller dt")
            if stabilization == "projection":
                q, v = project_state(robot, cs, T[i + 1], q, v)
        except UkdynError as exc:
            if str(exc).startswith("at t = "):
                raise
            raise type(exc)(f"at t = {T[i]:.6g}: {exc}") from exc
        Q[i + 1], V[i + 1] = q, v
    seconds = time.perf_counter() - tic
    return _record(robot, cs, T, Q, V, tau_of, method, rtol, tableau.name, seconds, stabilization)


def _record(robot, cs, T, Q, V, tau_of, method, rtol, name, seconds, stabilization) -> SimulationResult:
    N = T.size
    qdd = np.empty((N, robot.nv))
    Qc = np.empty((N, robot.nv))
    lam = np.empty((N, cs.n_rows))
    racc = np.empty(N)
    rf = np.empty((N, len(cs.position_rows())))
    rg = np.empty((N, cs.n_rows))
    U = []
    for i in range(N):
        tau = tau_of(T[i], Q[i], V[i])
        res = forward_dynamics(
            robot, Q[i], V[i], tau, cs, t=T[i], method=method, rtol=rtol, check=False, on_inconsistent="ignore"
        )
        qdd[i], Qc[i], lam[i], racc[i] = res.qdd, res.Qc, res.lam, res.residual
        if len(cs):
            rf[i] = cs.position_residual(Q[i], T[i])
            rg[i] = cs.velocity_residual(Q[i], V[i], T[i])
        if tau is not None:
            U.append(tau)
    return SimulationResult(
        t=T,
        q=Q,
        qd=V,
        qdd=qdd,
        lam=lam,
        Qc=Qc,
        u=np.array(U) if U else None,
        residual_f=rf if len(cs) else None,
        residual_g=rg if len(cs) else None,
        residual_acc=racc,
        status=Status.SUCCESS,
        message="integration finished",
        method=f"Lie-group {name}",
        coordinate_names=robot.velocity_names,
        input_names=robot.velocity_names if U else (),
        info={
            "nq": robot.nq,
            "nv": robot.nv,
            "configuration_names": robot.configuration_names,
            "seconds": seconds,
            "stabilization": stabilization,
            "constraint_groups": dict(cs.groups),
        },
    )
