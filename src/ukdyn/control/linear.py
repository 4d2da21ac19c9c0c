"""Linearization about the reference and feedback gains (pole placement, LQR).

The Jacobians come from the symbolic model (:meth:`ParametricPlant.jacobians`).
For a system whose physical constraints were eliminated (Sect. 3.3), the
constrained directions (e.g. the unicycle's lateral velocity) are
uncontrollable modes of the full linearization; gains are therefore designed on
the tangent space of the constraint manifold, δz = T ξ with T an orthonormal
basis of ker(∂g/∂z) (:func:`manifold_basis`).  Riccati and pole-placement
solvers are python-control's (``ukdyn[control]`` extra).
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING, Callable, Sequence, cast

import numpy as np
import scipy.linalg as sla
import sympy as sp

from ..lambdify import numeric_function
from ..planning import Plan
from .errors import GainDesignError
from .plant import Controller, ParametricPlant
from ..validation import refuses_text

if TYPE_CHECKING:  # pragma: no cover
    from ..linearization import Linearization
    from ..model import MechanicalSystem, NumericSystem
    from .ekf import Sensor

__all__ = [
    "linearize",
    "manifold_basis",
    "lqr_gain",
    "dlqr_gain",
    "zoh_discretize",
    "place_gain",
    "LQRTracking",
    "manifold_lqr",
    "uk_ekf_step",
    "constraint_sensor",
]


def _control():
    try:
        import control
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError("gain design needs python-control: pip install 'ukdyn[control]'") from exc
    return control


@refuses_text()
def linearize(
    plant: ParametricPlant, t: float, z: np.ndarray, u: np.ndarray, parameters: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """A = ∂N/∂z, shape (2n, 2n), and B = ∂N/∂u, shape (2n, n_u), of z' = N(z, u) at (t, z, u).

    Parameters
    ----------
    plant : ParametricPlant
        The explicit ODE z' = N(z, u; p), Eq. (92).
    t : float
        Time (s).
    z : ndarray, shape (2n,)
        State [q; q'] of the operating point.
    u : ndarray, shape (n_u,)
        Input of the operating point.
    parameters : ndarray, shape (n_p,), optional
        Parameters in the order of ``plant.parameter_names`` (default nominal).
    """
    p = plant.nominal if parameters is None else parameters
    return plant.jacobians(t, np.asarray(z, float), np.asarray(u, float), p)


_G_CACHE: dict[int, Callable] = {}


@refuses_text()
def manifold_basis(plant: ParametricPlant, t: float, z: np.ndarray, *, rtol: float = 1e-10) -> np.ndarray:
    """Orthonormal basis T, shape (2n, 2n − r), of the tangent space of the monitored constraints.

    r is the rank of G = ∂[f; ḟ; g]/∂z (holonomic at position and velocity
    level, velocity constraints g); T = I if the system monitors none.

    Parameters
    ----------
    plant : ParametricPlant
        The model whose monitored constraints define the manifold.
    t : float
        Time (s).
    z : ndarray, shape (2n,)
        State [q; q'] on the manifold.
    rtol : float
        Relative rank tolerance on the singular values of G.
    """
    s = plant.system
    c = s.coords
    key = id(plant)
    if key not in _G_CACHE:
        rows = []
        for con in s.monitored:
            if con.kind == "holonomic":
                rows.extend(con.exprs)
                rows.extend(con.exprs.jacobian(c.q_vec) * c.qd_vec + con.exprs.diff(c.t))
            elif con.kind == "velocity":
                rows.extend(con.exprs)
        if not rows:
            _G_CACHE[key] = None  # type: ignore[assignment]
        else:
            G = sp.Matrix(rows).jacobian(sp.Matrix([*c.q, *c.qd]))
            psyms = [s.symbol(nm) for nm in plant.parameter_names]
            fn = numeric_function([c.t, *c.q, *c.qd, *psyms], G, cse=False, shape=G.shape)
            _G_CACHE[key] = lambda tt, zz, p, fn=fn: fn(tt, *zz, *p)
    fn = _G_CACHE[key]
    if fn is None:
        return np.eye(2 * plant.n)
    return sla.null_space(fn(t, np.asarray(z, float), plant.nominal), rcond=rtol)


def _check_square_sym(name: str, W: np.ndarray, size: int, *, definite: bool) -> np.ndarray:
    W = np.atleast_2d(np.asarray(W, dtype=float))
    if W.shape != (size, size):
        raise GainDesignError(f"{name} must have shape ({size}, {size}), got {W.shape}")
    if not np.all(np.isfinite(W)):
        raise GainDesignError(f"{name} contains NaN or inf")
    if not np.allclose(W, W.T, rtol=1e-10, atol=1e-12 * max(1.0, np.abs(W).max())):
        raise GainDesignError(f"{name} must be symmetric")
    ev = np.linalg.eigvalsh(W)
    tol = 1e-12 * max(1.0, np.abs(ev).max())
    if definite and ev[0] <= tol:
        raise GainDesignError(f"{name} must be positive definite, smallest eigenvalue {ev[0]:.3e}")
    if not definite and ev[0] < -tol:
        raise GainDesignError(f"{name} must be positive semi-definite, smallest eigenvalue {ev[0]:.3e}")
    return 0.5 * (W + W.T)


def _check_lq(
    an: str, bn: str, A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Shapes of A (N, N), B (N, n_u); Q symmetric PSD, R symmetric PD."""
    A = np.asarray(A, float)
    B = np.asarray(B, float)
    if A.ndim != 2 or A.shape[0] != A.shape[1] or B.ndim != 2 or B.shape[0] != A.shape[0]:
        raise GainDesignError(f"{an} must be (N, N) and {bn} (N, n_u), got {A.shape} and {B.shape}")
    return (A, B, _check_square_sym("Q", Q, A.shape[0], definite=False), _check_square_sym("R", R, B.shape[1], definite=True))


@refuses_text()
def lqr_gain(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Continuous LQR gain K, shape (n_u, N), for u = −K x (python-control ``lqr``).

    Parameters
    ----------
    A : ndarray, shape (N, N)
        State matrix of x' = A x + B u.
    B : ndarray, shape (N, n_u)
        Input matrix.
    Q : ndarray, shape (N, N)
        State weight, symmetric positive semidefinite.
    R : ndarray, shape (n_u, n_u)
        Input weight, symmetric positive definite.

    Raises
    ------
    GainDesignError
        Q not symmetric PSD, R not symmetric PD, wrong shapes, or (A, B) not
        stabilizable / the Riccati equation without a stabilizing solution.
    """
    A, B, Q, R = _check_lq("A", "B", A, B, Q, R)
    ct = _control()
    try:
        K, _, E = ct.lqr(A, B, Q, R)
    except Exception as exc:  # python-control raises ControlArgument / LinAlgError / ValueError
        raise GainDesignError(
            f"LQR design failed: {exc}; check that (A, B) is stabilizable and "
            "(Q, A) has no unobservable mode on the imaginary axis"
        ) from exc
    if np.any(np.real(E) >= 0):
        raise GainDesignError(f"LQR closed loop is not stable, eigenvalues {np.asarray(E).tolist()}")
    return np.asarray(K, float)


@refuses_text()
def zoh_discretize(A: np.ndarray, B: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold discretization: A_d = e^{A Δt}, B_d = ∫_0^Δt e^{A s} ds B (one matrix exponential).

    Parameters
    ----------
    A : ndarray, shape (N, N)
        Continuous state matrix.
    B : ndarray, shape (N, n_u)
        Continuous input matrix.
    dt : float
        Sample time Δt (s), > 0.

    Raises
    ------
    GainDesignError
        For Δt ≤ 0 or not finite, or mismatched shapes.
    """
    A = np.asarray(A, float)
    B = np.asarray(B, float)
    if not (isinstance(dt, (int, float)) and np.isfinite(dt) and dt > 0):
        raise GainDesignError(f"the sampling period must be > 0 and finite, got {dt!r}")
    if A.ndim != 2 or A.shape[0] != A.shape[1] or B.ndim != 2 or B.shape[0] != A.shape[0]:
        raise GainDesignError(f"A must be (N, N) and B (N, n_u), got {A.shape} and {B.shape}")
    N, m = B.shape
    M = np.zeros((N + m, N + m))
    M[:N, :N], M[:N, N:] = A, B
    E = sla.expm(M * float(dt))
    return E[:N, :N], E[:N, N:]


@refuses_text()
def dlqr_gain(Ad: np.ndarray, Bd: np.ndarray, Q: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Discrete LQR gain K, shape (n_u, N), for u_k = −K x_k (python-control ``dlqr``).

    Parameters
    ----------
    Ad : ndarray, shape (N, N)
        Discrete state matrix of x_{k+1} = A_d x_k + B_d u_k.
    Bd : ndarray, shape (N, n_u)
        Discrete input matrix.
    Q : ndarray, shape (N, N)
        State weight, symmetric positive semidefinite.
    R : ndarray, shape (n_u, n_u)
        Input weight, symmetric positive definite.

    Raises
    ------
    GainDesignError
        As :func:`lqr_gain`, or a closed loop with an eigenvalue on or outside
        the unit circle.
    """
    Ad, Bd, Q, R = _check_lq("A_d", "B_d", Ad, Bd, Q, R)
    ct = _control()
    try:
        K, _, E = ct.dlqr(Ad, Bd, Q, R)
    except Exception as exc:
        raise GainDesignError(f"discrete LQR design failed: {exc}; check that (A_d, B_d) is stabilizable") from exc
    if np.any(np.abs(E) >= 1.0):
        raise GainDesignError(f"discrete LQR closed loop is not stable, eigenvalues {np.asarray(E).tolist()}")
    return np.asarray(K, float)


@refuses_text()
def place_gain(A: np.ndarray, B: np.ndarray, poles: Sequence[complex]) -> np.ndarray:
    """Pole-placement gain K, shape (n_u, N), for u = −K x (python-control ``place``).

    Parameters
    ----------
    A : ndarray, shape (N, N)
        State matrix of x' = A x + B u.
    B : ndarray, shape (N, n_u)
        Input matrix.
    poles : sequence of complex, length N
        Closed-loop poles (1/s), in the open left half-plane and closed under conjugation.

    Raises
    ------
    GainDesignError
        Poles not in the open left half-plane, wrong number, not closed under
        conjugation, or not assignable.
    """
    A = np.asarray(A, float)
    B = np.asarray(B, float)
    p = np.asarray(poles, dtype=complex)
    if p.shape != (A.shape[0],):
        raise GainDesignError(f"need {A.shape[0]} poles, got {p.size}")
    rhp = p[np.real(p) >= 0]
    if rhp.size:
        raise GainDesignError(f"poles {rhp.tolist()} are not in the open left half-plane; the closed loop would be unstable")
    if not np.allclose(np.sort_complex(p), np.sort_complex(np.conj(p))):
        raise GainDesignError(f"poles {p.tolist()} are not closed under complex conjugation")
    ct = _control()
    try:
        K = ct.place(A, B, p)
    except Exception as exc:
        raise GainDesignError(
            f"pole placement failed: {exc}; (A, B) may be uncontrollable or a pole multiplicity exceeds the number of inputs"
        ) from exc
    return np.asarray(K, float)


@refuses_text()
def manifold_lqr(lin: Linearization, Q: np.ndarray, R: np.ndarray, *, minimal: bool = False) -> tuple[np.ndarray, Controller]:
    """LQR on a constrained linearization from :func:`ukdyn.linearize`.

    Parameters
    ----------
    lin : ukdyn.Linearization
    Q : ndarray
        State weight: on z = (q, q'), shape (2n, 2n), projected to Tᵀ Q T on the tangent
        space; with ``minimal=True`` on the named independent variables, shape (k, k).
    R : ndarray, shape (n_u, n_u)
    minimal : bool
        Design on (A_min, B_min) instead of (A_r, B_r).

    Returns
    -------
    K : ndarray, shape (n_u, r) or (n_u, k)
    controller : callable ``(t, q, qd) -> u`` for :func:`ukdyn.simulate`, u = u₀ − K (· − ·₀).
    """
    if minimal:
        if lin.A_min is None:
            raise GainDesignError("minimal=True needs a linearization with independent_coordinates/_speeds")
        K = lqr_gain(lin.A_min, cast(np.ndarray, lin.B_min), Q, R)  # set together with A_min
        return K, lin.minimal_feedback(K)
    Q = _check_square_sym("Q", Q, lin.A.shape[0], definite=False)
    Qr = lin.T.T @ Q @ lin.T
    K = lqr_gain(lin.A_r, lin.B_r, 0.5 * (Qr + Qr.T), R)
    return K, lin.tangent_feedback(K)


@refuses_text(text=("method",))
def uk_ekf_step(
    system: MechanicalSystem | NumericSystem, dt: float, *, method: str = "auto"
) -> Callable[[float, np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]:
    """EKF model step ``(t, z, u) -> (z_next, Φ)`` of a constrained system, for
    :class:`~ukdyn.control.ExtendedKalmanFilter`, with no constraint elimination.

    z_next is one RK4 step (Eq. (94)) of the UK ODE z' = N(z, u) (Eqs. (91)–(92)) with u
    held; Φ = exp(A Δt), A = ∂N/∂z from :func:`ukdyn.linearize`.  An estimate drifts off
    the constraint manifold, so the linearization point is not checked against it here.

    Parameters
    ----------
    system : MechanicalSystem or NumericSystem
        The constrained model.
    dt : float
        Step length Δt (s).
    method : {"auto", "complex-step", "central"}
        Derivative method of :func:`ukdyn.linearize` for A.
    """
    from ..dynamics import state_function
    from ..integrators import rk_step
    from ..linearization import linearize as uk_linearize
    from ..model import as_numeric

    if not (isinstance(dt, (int, float)) and np.isfinite(dt) and dt > 0):
        raise GainDesignError(f"the step dt must be > 0 and finite, got {dt!r}")
    if not isinstance(method, str) or method not in ("auto", "complex-step", "central"):
        raise GainDesignError(f"method must be 'auto', 'complex-step' or 'central', got {method!r}")
    n = as_numeric(system).n

    def step(t: float, z: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        z = np.asarray(z, dtype=float)
        u = np.asarray(u, dtype=float).reshape(-1)
        N = state_function(system, controller=(lambda tt, q, qd: u) if u.size else None)
        lin = uk_linearize(
            system,
            z[:n],
            z[n:],
            t=t,
            u=u if u.size else None,
            method=method,  # type: ignore[arg-type]
            manifold_atol=np.inf,
            on_inconsistent="ignore",
        )
        return rk_step(N, t, z, float(dt)), sla.expm(lin.A * float(dt))

    return step


@refuses_text(text=("name",))
def constraint_sensor(system: MechanicalSystem | NumericSystem, *, sigma: float = 1e-6, name: str = "constraints") -> Sensor:
    """A pseudo-measurement of the constraints, y = (f, ḟ, g)(z) = 0 with noise σ, that keeps an
    EKF estimate on the constraint manifold; feed it ``y = 0`` (size m) in every update.
    H = ∂(f, ḟ, g)/∂z from :func:`ukdyn.linearization.constraint_jacobian`.

    Parameters
    ----------
    system : MechanicalSystem or NumericSystem
        The model whose monitored constraints are measured.
    sigma : float
        Standard deviation of the pseudo-measurement (units of each residual).
    name : str
        Name of the sensor in the filter's diagnostics.
    """
    from ..linearization import constraint_jacobian
    from ..model import as_numeric
    from .ekf import Sensor

    n = as_numeric(system).n
    r0, _ = constraint_jacobian(system, np.zeros(n), np.zeros(n))

    def h(t: float, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return constraint_jacobian(system, z[:n], z[n:], t=t)

    return Sensor(name=name, h=h, sigma=np.full(r0.size, float(sigma)))


def _one_blas_thread() -> contextlib.AbstractContextManager[object]:
    """BLAS on one thread while a gain schedule is designed: its ~100 Riccati solves of 6 x 6
    matrices gain nothing from threads, and on a busy machine OpenBLAS's spinning threads made each
    triangular solve take milliseconds (threadpoolctl, with the control extra; else unchanged)."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover - threadpoolctl comes with the control extra
        return contextlib.nullcontext()
    return threadpool_limits(limits=1, user_api="blas")


@refuses_text()
@dataclass(frozen=True, eq=False)
class LQRTracking:
    """u = u_ff(t) − K(t) (z − z_ref(t)) with a frozen-time LQR gain schedule on the manifold.

    Parameters
    ----------
    plant : ParametricPlant
        Model used for the linearization.
    feedforward : callable ``(t, q, qd) -> u``
        Inverse-dynamics law, evaluated on the reference state (exact feedforward).
    plan : Plan
    Q : ndarray, shape (2n, 2n)
        State weight (projected on the manifold: Tᵀ Q T).
    R : ndarray, shape (n_u, n_u)
    t_final : float
    schedule_dt : float
        Spacing of the gain schedule (linear interpolation between gains).
    sample_time : float, optional
        Design for a sampled controller with this period: the projected
        linearization is discretized with a zero-order hold
        (:func:`zoh_discretize`) and the gain is the discrete LQR's
        (:func:`dlqr_gain`).  Use with :class:`~ukdyn.control.SampledFeedback`
        and the integration step as period; a continuous-time design held over
        the period can be unstable.
    """

    plant: ParametricPlant
    feedforward: Controller
    plan: Plan
    Q: np.ndarray
    R: np.ndarray
    t_final: float
    schedule_dt: float = 0.05
    sample_time: float | None = None

    def reference_state(self, t: float) -> np.ndarray:
        """z_ref(t) = [ξ, η, φ, ξ̇, η̇, φ̇], shape (6,)."""
        r = self.plan.reference(t)
        return np.array([r["xi"][0], r["eta"][0], r["phi"][0], r["xi"][1], r["eta"][1], r["phi"][1]])

    @cached_property
    def gains(self) -> tuple[np.ndarray, np.ndarray]:
        """Schedule times, shape (m,), and full-state gains K T Tᵀ, shape (m, n_u, 2n)."""
        with _one_blas_thread():
            return self._design()

    def _design(self) -> tuple[np.ndarray, np.ndarray]:
        ts = np.arange(self.plan.t0, self.t_final + self.schedule_dt / 2, self.schedule_dt)
        Ks = []
        for t in ts:
            z = self.reference_state(t)
            n = self.plant.n
            u = np.asarray(self.feedforward(t, z[:n], z[n:]), float)
            A, B = linearize(self.plant, t, z, u)
            T = manifold_basis(self.plant, t, z)
            Qr = T.T @ np.asarray(self.Q, float) @ T
            Qr = 0.5 * (Qr + Qr.T)  # symmetric up to rounding
            if self.sample_time is None:
                Kr = lqr_gain(T.T @ A @ T, T.T @ B, Qr, self.R)
            else:
                Kr = dlqr_gain(*zoh_discretize(T.T @ A @ T, T.T @ B, self.sample_time), Qr, self.R)
            Ks.append(Kr @ T.T)
        return ts, np.array(Ks)

    def gain(self, t: float) -> np.ndarray:
        """Full-state gain K(t), shape (n_u, 2n): the schedule interpolated linearly at t."""
        ts, Ks = self.gains
        j = int(np.clip(np.searchsorted(ts, t) - 1, 0, len(ts) - 2)) if len(ts) > 1 else 0
        w = 0.0 if len(ts) == 1 else float(np.clip((t - ts[j]) / (ts[j + 1] - ts[j]), 0.0, 1.0))
        return Ks[j] if len(ts) == 1 else (1 - w) * Ks[j] + w * Ks[j + 1]

    def __call__(self, t: float, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        K = self.gain(t)
        z = self.reference_state(t)
        n = self.plant.n
        u_ff = np.asarray(self.feedforward(t, z[:n], z[n:]), float)
        return u_ff - K @ (np.concatenate([q, qd]) - z)
