"""Constraint stabilization for any :class:`~ukdyn.MechanicalSystem`.

The index-one form A q'' = b (Eqs. (13)–(18)) only keeps f'' = 0 and g' = 0, so
f and g drift with the integration error.  Two standard remedies:

* **Baumgarte** (acceleration level).  Replace f'' = 0 by
  f'' + 2α f' + β² f = 0 and g' = 0 by g' + 2α g = 0, i.e.

      A_f q'' = b_f - 2α (f_q q' + f_t) - β² f,      A_g q'' = b_g - 2α g.

  :func:`baumgarte_system` returns a :class:`~ukdyn.NumericSystem` that any
  :func:`ukdyn.simulate` call accepts.

* **Projection** onto the constraint manifold after every step.  Positions by
  Gauss–Newton with the M-weighted minimum-norm correction
  Δq = -M⁻¹ f_qᵀ (f_q M⁻¹ f_qᵀ)⁺ f, then velocities onto the velocity-level
  constraints J q' = c (J = [f_q; g_q'], linear in q' at fixed q) by
  Δq' = -M⁻¹ Jᵀ (J M⁻¹ Jᵀ)⁺ (J q' - c), the kinetic-energy-metric projection
  (the same Gauss principle as the Udwadia–Kalaba solve).
  :func:`simulate_projected` integrates with RK4 and projects after each step.
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass
from functools import cached_property

import numpy as np
import sympy as sp

from .constraints import KIND_ORDER
from .dynamics import forward_dynamics
from .errors import ConstraintError, ModelError, NonFiniteError, UkdynError
from .integrators import RK4, rk_step
from .lambdify import numeric_function
from .model import MechanicalSystem, NumericSystem
from .simulate import SimulationResult, time_grid
from .status import Status

__all__ = ["ConstraintFunctions", "constraint_functions", "baumgarte_system", "project", "simulate_projected", "drift"]


def _compiled(expr: sp.Matrix, args: list, params: dict):
    return numeric_function(args, expr, cse=True, shape=expr.shape, values=params)


@dataclass(frozen=True, eq=False)
class ConstraintFunctions:
    """Numeric f, f_q, f_t, g, g_q' of the physical constraints of one system.

    Rows follow the order of the system's A (holonomic first, Eq. (18)).
    """

    system: MechanicalSystem

    @cached_property
    def _parts(self) -> dict:
        s = self.system
        c = s.coords
        cons = sorted(s.constraints, key=lambda k: KIND_ORDER[k.kind])
        hol = [e for k in cons if k.kind == "holonomic" for e in k.exprs]
        vel = [e for k in cons if k.kind == "velocity" for e in k.exprs]
        f = sp.Matrix(hol) if hol else sp.zeros(0, 1)
        g = sp.Matrix(vel) if vel else sp.zeros(0, 1)
        argq = [c.t, *c.q]
        argv = [c.t, *c.q, *c.qd]
        p = dict(s.parameters)
        return {
            "n_f": f.shape[0],
            "n_g": g.shape[0],
            "f": _compiled(f, argq, p),
            "f_q": _compiled(f.jacobian(c.q_vec) if hol else sp.zeros(0, c.n), argq, p),
            "f_t": _compiled(f.diff(c.t), argq, p),
            "g": _compiled(g, argv, p),
            "g_qd": _compiled(g.jacobian(c.qd_vec) if vel else sp.zeros(0, c.n), argv, p),
        }

    @property
    def n_f(self) -> int:
        return int(self._parts["n_f"])

    @property
    def n_g(self) -> int:
        return int(self._parts["n_g"])

    def f(self, t: float, q: np.ndarray) -> np.ndarray:
        """f(q, t), shape (n_f,), Eq. (2)."""
        return self._parts["f"](t, *q).reshape(-1)

    def f_q(self, t: float, q: np.ndarray) -> np.ndarray:
        """Jacobian f_q, shape (n_f, n)."""
        return self._parts["f_q"](t, *q)

    def fdot(self, t: float, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """f' = f_q q' + f_t, shape (n_f,)."""
        return self.f_q(t, q) @ qd + self._parts["f_t"](t, *q).reshape(-1)

    def g(self, t: float, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """g(q, q', t), shape (n_g,), Eq. (3)."""
        return self._parts["g"](t, *q, *qd).reshape(-1)

    def g_qd(self, t: float, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """g_q', shape (n_g, n)."""
        return self._parts["g_qd"](t, *q, *qd)


_CACHE: "weakref.WeakKeyDictionary[MechanicalSystem, ConstraintFunctions]" = weakref.WeakKeyDictionary()


def constraint_functions(system: MechanicalSystem) -> ConstraintFunctions:
    """Numeric constraint functions of a symbolic system (for drift and projection).

    Compiled once per system (cached while the system is alive).
    """
    if not isinstance(system, MechanicalSystem):
        raise ModelError(f"constraint stabilization needs a MechanicalSystem (symbolic constraints), got {type(system).__name__}")
    try:
        return _CACHE[system]
    except KeyError:
        cf = _CACHE[system] = ConstraintFunctions(system)
        return cf


def drift(system: MechanicalSystem, result: SimulationResult) -> dict[str, np.ndarray]:
    """Constraint drift along a simulation.

    Returns
    -------
    dict
        ``"f"``: ||f(q, t)||₂, shape (N+1,); ``"g"``: ||[f'; g]||₂, shape (N+1,)
        (the velocity-level residuals).
    """
    cf = constraint_functions(system)
    nf = np.array([np.linalg.norm(cf.f(t, q)) for t, q in zip(result.t, result.q)])
    ng = np.array(
        [np.linalg.norm(np.concatenate([cf.fdot(t, q, v), cf.g(t, q, v)])) for t, q, v in zip(result.t, result.q, result.qd)]
    )
    return {"f": nf, "g": ng}


def baumgarte_system(system: MechanicalSystem, *, alpha: float, beta: float | None = None) -> NumericSystem:
    """The system with Baumgarte-stabilized physical constraints (acceleration level).

    Not to be confused with :func:`ukdyn.control.stabilized_constraint`, which
    stabilizes one virtual constraint of a tracking law.

    Parameters
    ----------
    system : MechanicalSystem
    alpha : float
        Damping rate 1/s: f'' + 2α f' + β² f = 0 and g' + 2α g = 0.
    beta : float, optional
        Stiffness rate 1/s (default ``alpha``: critical damping).

    Returns
    -------
    NumericSystem
        Same M, Q_b, B_u and residual monitors; b replaced by the stabilized one.
    """
    beta = alpha if beta is None else beta
    for nm, v in (("alpha", alpha), ("beta", beta)):
        if not (np.isfinite(v) and v >= 0):
            raise ConstraintError(f"Baumgarte {nm} must be finite and >= 0, got {v}")
    base = system.numeric
    cf = constraint_functions(system)
    nf, ng = cf.n_f, cf.n_g
    base_constraints = base.constraints
    if base_constraints is None:
        raise ConstraintError(f"system {system.name!r} has no constraints to stabilize")

    def constraints(t: float, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        A, b = base_constraints(t, q, qd)
        b = np.array(b, dtype=float).reshape(-1)
        if nf:
            b[:nf] -= 2.0 * alpha * cf.fdot(t, q, qd) + beta**2 * cf.f(t, q)
        if ng:
            b[nf : nf + ng] -= 2.0 * alpha * cf.g(t, q, qd)
        return A, b

    return NumericSystem(
        n=base.n,
        mass_matrix=base.mass_matrix,
        forces=base.forces,
        constraints=constraints,
        groups=base.groups,
        input_matrix=base.input_matrix,
        position_residual=base.position_residual,
        velocity_residual=base.velocity_residual,
        coordinate_names=base.coordinate_names,
        input_names=base.input_names,
        name=f"{base.name} (Baumgarte α={alpha:g}, β={beta:g})",
    )


def _weighted_correction(M: np.ndarray, J: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Δ = -M⁻¹ Jᵀ (J M⁻¹ Jᵀ)⁺ r (minimum kinetic-energy-norm correction)."""
    L = np.linalg.cholesky(M)
    # numpy's solve, not scipy's triangular wrappers (their per-call overhead dominates these tiny solves)
    G = np.linalg.solve(L, J.T).T  # J L^-T
    y = np.linalg.lstsq(G @ G.T, r, rcond=max(G.shape) * np.finfo(float).eps * 10)[0]
    return -np.linalg.solve(L.T, np.linalg.solve(L, J.T @ y))


def project(
    system: MechanicalSystem, t: float, q: np.ndarray, qd: np.ndarray, *, tol: float = 1e-13, max_iter: int = 20
) -> tuple[np.ndarray, np.ndarray]:
    """Project (q, q') onto f = 0 and [f'; g] = 0 in the metric of M.

    Parameters
    ----------
    system : MechanicalSystem
    t : float
    q, qd : ndarray, shape (n,)
    tol : float
        Stop when ||f|| and ||[f'; g]|| are below ``tol``.
    max_iter : int

    Returns
    -------
    q, qd : ndarray, shape (n,)

    Raises
    ------
    ConstraintError
        If the Gauss–Newton iteration does not reach ``tol``.
    """
    cf = constraint_functions(system)
    num = system.numeric
    q = np.array(q, dtype=float)
    qd = np.array(qd, dtype=float)
    if cf.n_f:
        for _ in range(max_iter):
            f = cf.f(t, q)
            if np.linalg.norm(f) <= tol:
                break
            q = q + _weighted_correction(num.mass_matrix(t, q), cf.f_q(t, q), f)
        else:
            raise ConstraintError(
                f"position projection did not converge at t = {t:.6g}: ||f|| = {np.linalg.norm(cf.f(t, q)):.3e} > {tol:.1e}"
            )
    if cf.n_f + cf.n_g:
        M = num.mass_matrix(t, q)
        for _ in range(max_iter):
            r = np.concatenate([cf.fdot(t, q, qd), cf.g(t, q, qd)])
            if np.linalg.norm(r) <= tol:
                break
            J = np.vstack([cf.f_q(t, q), cf.g_qd(t, q, qd)])
            qd = qd + _weighted_correction(M, J, r)
        else:
            raise ConstraintError(
                f"velocity projection did not converge at t = {t:.6g}: ||[f'; g]|| = {np.linalg.norm(r):.3e} > {tol:.1e}"
            )
    return q, qd


def simulate_projected(
    system: MechanicalSystem,
    q0: np.ndarray,
    qd0: np.ndarray,
    *,
    t_final: float,
    dt: float,
    t0: float = 0.0,
    controller=None,
    tol: float = 1e-13,
) -> SimulationResult:
    """RK4 simulation with projection onto the constraint manifold after each step.

    Parameters
    ----------
    system : MechanicalSystem
    q0, qd0 : ndarray, shape (n,)
        Initial state; projected first.
    t_final, dt, t0 : float
        As in :func:`ukdyn.simulate` (T a multiple of Δt, Eq. (93)).
    controller : callable ``(t, q, qd) -> u``, optional
    tol : float
        Projection tolerance on ||f|| and ||[f'; g]||.

    Returns
    -------
    SimulationResult
        ``method`` is ``"classical RK4 + projection"``.
    """
    num = system.numeric
    n = num.n
    n_steps = time_grid(t_final, dt, t0=t0)
    t = t0 + dt * np.arange(n_steps + 1)

    def rhs(ti: float, z: np.ndarray) -> np.ndarray:
        q, qd = z[:n], z[n:]
        u = controller(ti, q, qd) if controller is not None else None
        return np.concatenate([qd, forward_dynamics(num, ti, q, qd, u=u).qdd])

    Z = np.empty((n_steps + 1, 2 * n))
    q, qd = project(system, t0, np.asarray(q0, float), np.asarray(qd0, float), tol=tol)
    Z[0] = np.concatenate([q, qd])
    for i in range(n_steps):
        try:
            z = rk_step(rhs, t[i], Z[i], dt, RK4)
            if not np.all(np.isfinite(z)):
                raise NonFiniteError(f"state became NaN/inf; try a smaller dt (dt = {dt})")
            q, qd = project(system, t[i + 1], z[:n], z[n:], tol=tol)
        except UkdynError as exc:
            raise type(exc)(f"at t = {t[i]:.6g}: {exc}") from exc
        Z[i + 1] = np.concatenate([q, qd])
    Q = Z[:, :n]
    V = Z[:, n:]
    rows = []
    for i in range(n_steps + 1):
        u = controller(t[i], Q[i], V[i]) if controller is not None else None
        rows.append((forward_dynamics(num, t[i], Q[i], V[i], u=u), u))
    rf = np.array([num.position_residual(ti, qi) for ti, qi in zip(t, Q)]) if num.position_residual else None
    rg = np.array([num.velocity_residual(ti, qi, vi) for ti, qi, vi in zip(t, Q, V)]) if num.velocity_residual else None
    us = [u for _, u in rows if u is not None]
    return SimulationResult(
        t=t,
        q=Q,
        qd=V,
        qdd=np.array([r.qdd for r, _ in rows]),
        lam=np.array([r.lam for r, _ in rows]).reshape(n_steps + 1, -1),
        Qc=np.array([r.Qc for r, _ in rows]),
        u=np.array(us) if us else None,
        residual_f=rf,
        residual_g=rg,
        residual_acc=np.array([r.residual for r, _ in rows]),
        status=Status.SUCCESS,
        message="integration finished (projected onto the constraint manifold every step)",
        method="classical RK4 + projection",
        coordinate_names=num.coordinate_names,
        input_names=num.input_names,
    )
