"""Extended Kalman filter on the model's own discretized dynamics.

Prediction uses one RK4 step of the model z' = N(z, u) (Eq. (92)) with the
input held, and its exact Jacobian Φ = ∂z_{k+1}/∂z_k (chain rule through the
stages, from the symbolic Jacobians of :class:`ParametricPlant`).  Updates use
any stack of :class:`Sensor` objects active at a step (Joseph form).  On a
linear system the filter reduces to the linear Kalman filter.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from .errors import EstimatorError, ObservabilityError
from ..validation import refuses_text

__all__ = ["Sensor", "pose_sensor", "odometry_sensor", "ExtendedKalmanFilter", "observability_matrix"]

MeasureFn = Callable[[float, np.ndarray], tuple[np.ndarray, np.ndarray]]
StepFn = Callable[[float, np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]


@refuses_text(text=("name",))
@dataclass(frozen=True, eq=False)
class Sensor:
    """A measurement y = h(t, z) + v, v ~ N(0, diag(sigma²)), taken every ``every`` steps.

    Attributes
    ----------
    name : str
    h : callable ``(t, z) -> (y, H)``
        Prediction y, shape (m,), and Jacobian H = ∂h/∂z, shape (m, 2n).
    sigma : ndarray, shape (m,)
        Noise standard deviations (> 0).
    every : int
        Sampling period in simulation steps (1 = every step).
    """

    name: str
    h: MeasureFn
    sigma: np.ndarray
    every: int = 1

    def __post_init__(self) -> None:
        s = np.atleast_1d(np.asarray(self.sigma, dtype=float))
        if s.ndim != 1 or not np.all(np.isfinite(s)) or np.any(s <= 0):
            raise EstimatorError(
                f"sensor {self.name!r}: sigma must be positive and finite, got {s.tolist()} "
                "(a zero noise level makes R singular; use a tiny positive value)"
            )
        if not isinstance(self.every, (int, np.integer)) or self.every < 1:
            raise EstimatorError(f"sensor {self.name!r}: every must be an integer >= 1, got {self.every!r}")
        object.__setattr__(self, "sigma", s)

    @property
    def R(self) -> np.ndarray:
        """Measurement noise covariance, shape (m, m)."""
        return np.diag(self.sigma**2)


@refuses_text(text=("name",))
def pose_sensor(
    n: int, *, sigma: Sequence[float], indices: Sequence[int] | None = None, every: int = 1, name: str = "pose"
) -> Sensor:
    """Direct noisy measurement of some generalized coordinates (default all q).

    Parameters
    ----------
    n : int
        Number of generalized coordinates (the state has 2n entries).
    sigma : sequence of float, shape (m,)
    indices : sequence of int, optional
        Which entries of z = [q; q'] are measured (default 0..n-1).
    every : int
        Sampling period in integration steps.
    name : str
        Name of the sensor in the filter's diagnostics.
    """
    idx = list(range(n)) if indices is None else [int(i) for i in indices]
    H = np.zeros((len(idx), 2 * n))
    H[np.arange(len(idx)), idx] = 1.0
    if len(np.atleast_1d(sigma)) != len(idx):
        raise EstimatorError(f"sensor {name!r}: {len(np.atleast_1d(sigma))} noise levels for {len(idx)} measured entries")

    def h(t: float, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return z[idx], H

    return Sensor(name=name, h=h, sigma=np.asarray(sigma, float), every=every)


@refuses_text(text=("name",))
def odometry_sensor(*, L: float, R: float, sigma: float, every: int = 1, name: str = "odometry") -> Sensor:
    """Unicycle wheel odometry: wheel rates ω_{R,L} = (v ± L θ̇)/R, v = cos θ ẋ + sin θ ẏ.

    Alone it leaves x, y, θ unobservable; combine it with a (slower) pose sensor.

    Parameters
    ----------
    L : float
        Half the distance between the wheels (m).
    R : float
        Wheel radius (m).
    sigma : float
        Standard deviation of each measured wheel rate (rad/s).
    every : int
        Sampling period in integration steps.
    name : str
        Name of the sensor in the filter's diagnostics.
    """

    def h(t: float, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        th, xd, yd, thd = z[2], z[3], z[4], z[5]
        c, s = np.cos(th), np.sin(th)
        v = c * xd + s * yd
        dv_dth = -s * xd + c * yd
        y = np.array([(v + L * thd) / R, (v - L * thd) / R])
        H = np.zeros((2, 6))
        H[:, 2] = dv_dth / R
        H[:, 3] = c / R
        H[:, 4] = s / R
        H[0, 5], H[1, 5] = L / R, -L / R
        return y, H

    return Sensor(name=name, h=h, sigma=np.full(2, float(sigma)), every=every)


@refuses_text()
def observability_matrix(Phi: np.ndarray, H: np.ndarray) -> np.ndarray:
    """O = [H; H Φ; …; H Φ^{N−1}], shape (N m, N), of a discrete linearization.

    Parameters
    ----------
    Phi : ndarray, shape (N, N)
        State transition matrix Φ of one step.
    H : ndarray, shape (m, N)
        Measurement Jacobian.
    """
    N = Phi.shape[0]
    rows, M = [], H.copy()
    for _ in range(N):
        rows.append(M)
        M = M @ Phi
    return np.vstack(rows)


@refuses_text()
@dataclass(frozen=True, eq=False)
class ExtendedKalmanFilter:
    """EKF with a discrete model step and a set of sensors.

    Parameters
    ----------
    step : callable ``(t, x, u) -> (x_next, Phi)``
        Discretized model and its Jacobian Φ = ∂x_next/∂x, shape (N, N).
    sensors : sequence of Sensor
    process_cov : ndarray, shape (N, N)
        Covariance Q_d of the process noise per step (symmetric PSD).

    Notes
    -----
    Stateless: ``predict`` and ``update`` return new (x, P).
    """

    step: StepFn
    sensors: tuple[Sensor, ...]
    process_cov: np.ndarray

    def __post_init__(self) -> None:
        Q = np.asarray(self.process_cov, dtype=float)
        if Q.ndim != 2 or Q.shape[0] != Q.shape[1]:
            raise EstimatorError(f"process_cov must be square, got shape {Q.shape}")
        if not np.allclose(Q, Q.T, atol=1e-14 * max(1.0, np.abs(Q).max())):
            raise EstimatorError("process_cov must be symmetric")
        if np.linalg.eigvalsh(Q)[0] < -1e-12 * max(1.0, np.abs(Q).max()):
            raise EstimatorError(
                f"process_cov must be positive semi-definite, smallest eigenvalue {np.linalg.eigvalsh(Q)[0]:.3e}"
            )
        if not self.sensors:
            raise ObservabilityError("no sensors: the state is unobservable; add a pose sensor")
        object.__setattr__(self, "sensors", tuple(self.sensors))
        object.__setattr__(self, "process_cov", Q)

    def check_observable(self, t: float, x: np.ndarray, u: np.ndarray, *, rtol: float = 1e-9) -> None:
        """Raise :class:`ObservabilityError` if the linearization at (t, x, u) with all
        sensors stacked is not observable (rank of the observability matrix)."""
        _, Phi = self.step(t, x, u)
        H = np.vstack([s.h(t, x)[1] for s in self.sensors])
        O = observability_matrix(Phi, H)
        sv = np.linalg.svd(O / max(np.abs(O).max(), 1e-300), compute_uv=False)
        N = Phi.shape[0]
        rank = int(np.sum(sv > rtol * sv[0])) if sv.size else 0
        if rank < N:
            _, _, Vt = np.linalg.svd(O)
            null = Vt[rank:]
            worst = [int(np.argmax(np.abs(v))) for v in null]
            raise ObservabilityError(
                f"the measurement set {[s.name for s in self.sensors]} leaves the state unobservable: rank "
                f"{rank} of {N} for the observability matrix; unobservable directions are dominated by state "
                f"entries {sorted(set(worst))}. Add a sensor of those entries (e.g. a pose sensor)"
            )

    def predict(self, t: float, x: np.ndarray, P: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """x⁻ = F(x, u), P⁻ = Φ P Φᵀ + Q_d."""
        xn, Phi = self.step(t, x, u)
        Pn = Phi @ P @ Phi.T + self.process_cov
        return xn, 0.5 * (Pn + Pn.T)

    def update(
        self, t: float, x: np.ndarray, P: np.ndarray, y: np.ndarray, active: Sequence[int]
    ) -> tuple[np.ndarray, np.ndarray]:
        """Measurement update with the stacked sensors ``active`` (indices); y is their stack."""
        if not len(active):
            return x, P
        preds = [self.sensors[i].h(t, x) for i in active]
        yhat = np.concatenate([p[0] for p in preds])
        H = np.vstack([p[1] for p in preds])
        R = np.diag(np.concatenate([self.sensors[i].sigma ** 2 for i in active]))
        S = H @ P @ H.T + R
        K = np.linalg.solve(S, H @ P).T
        xn = x + K @ (y - yhat)
        IKH = np.eye(x.size) - K @ H
        Pn = IKH @ P @ IKH.T + K @ R @ K.T
        return xn, 0.5 * (Pn + Pn.T)
