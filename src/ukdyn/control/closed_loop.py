"""Closed-loop rollouts with disturbances and an optional EKF in the loop.

The plant (:class:`ParametricPlant` with the *true* parameters) and, when an
estimator is used, the estimate ẑ (the *model* with nominal parameters, driven
by the same input) are integrated together by RK4 with step Δt; the controller
is evaluated at every stage on ẑ (on z without an estimator), so that with no
noise and no mismatch ẑ ≡ z and the loop is the paper's continuous law.  A
sampled controller (:class:`~ukdyn.control.SampledFeedback`) is additionally
sampled once at every step start, like a digital controller with period Δt.  At
every step end the EKF corrects ẑ with the active sensors (continuous–discrete
EKF).  Process noise is a random generalized force held over each step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Mapping, Sequence, cast

import numpy as np

from ..divergence import DEFAULT_BLOWUP
from ..errors import ArgumentError
from ..integrators import rk4_step
from ..planning import Plan
from ..results import TimeHistory, split_state
from ..status import Status, status_of_exception
from ..simulate import time_grid
from ..dynamics import SampledController, uncallable_law_hint
from ..validation import as_float_array, as_positive_float
from .ekf import ExtendedKalmanFilter, Sensor, pose_sensor
from .errors import EstimatorError
from .plant import Controller, ParametricPlant
from .metrics import SETTLING_ERROR, TrackingMetrics, tracking_metrics
from .sampled import is_sampled
from .plant_protocol import Plant
from ..validation import refuses_text

__all__ = [
    "Disturbances",
    "Rollout",
    "rollout",
    "perturbed_initial_state",
    "tracking_metrics",
    "make_ekf",
    "DIVERGENCE_ERROR",
    "SETTLING_ERROR",
    "TrackingMetrics",
]


DIVERGENCE_ERROR = 1.0
"""Default divergence threshold (m): a run whose position error ||p − r|| exceeds it counts as diverged."""


@refuses_text(keyed=("parameter_scale",))
@dataclass(frozen=True)
class Disturbances:
    """Everything that makes the plant differ from the model (all default to none).

    Attributes
    ----------
    parameter_scale : mapping of str to float
        Plant parameter = model value × scale (e.g. ``{"m": 1.1, "I_zz": 1.1}``).
        ``"R"`` and ``"L"`` are a wheel radius and track mismatch: the plant's
        wheels turn the commanded torques into forces with its own R and L
        while the controllers keep the model's.
    lateral, longitudinal : float
        Initial position offset (m) along the planned normal and tangent at t0.
    heading : float
        Initial heading offset (rad).
    position_noise, heading_noise : float
        Standard deviation of the pose measurement noise (m, rad); > 0 puts
        the EKF in the loop.
    position_bias : (float, float)
        Constant bias of the measured position (m), world frame; needs the pose sensor (noise > 0).
    heading_bias : float
        Constant bias of the measured heading (rad); needs the pose sensor.
    measure_every : int
        Pose sampling period in steps.
    process_noise : sequence of float, shape (n,)
        Standard deviation of a random generalized force per coordinate
        (N, N, N m), redrawn every step; it acts through the rolling
        constraint (:meth:`ParametricPlant.constrained_force`).
    external_force : (float, float)
        Constant force (Fx, Fy) in N, world frame, on the body at ``force_arm``
        ahead of the axle midpoint.  It acts through the rolling constraint
        (no skidding): its component across the wheels is carried by them, its
        component along the heading and its moment a·(−sin θ Fx + cos θ Fy) move the robot.
    force_arm : float
        Point of application of ``external_force`` along the body axis (m).
    delay_steps : int
        Actuation delay in integration steps: the plant receives at step k the
        command issued at step k − d (see :func:`rollout` for the first d steps).
    torque_limit : float, optional
        Actuator saturation |u_i| ≤ limit (N m).
    divergence_error : float
        A run whose position error exceeds this (m) counts as diverged and
        stops (status ``DIVERGED``, −2); default :data:`DIVERGENCE_ERROR`.
    divergence_torque : float
        A demanded input above this (N m) marks the run as diverged and stops it
        (status ``DIVERGED``, −2), before the numbers overflow.
    """

    parameter_scale: Mapping[str, float] = field(default_factory=dict)
    lateral: float = 0.0
    longitudinal: float = 0.0
    heading: float = 0.0
    position_noise: float = 0.0
    heading_noise: float = 0.0
    measure_every: int = 1
    process_noise: Sequence[float] = ()
    torque_limit: float | None = None
    position_bias: Sequence[float] = (0.0, 0.0)
    heading_bias: float = 0.0
    external_force: Sequence[float] = (0.0, 0.0)
    force_arm: float = 0.0
    delay_steps: int = 0
    divergence_error: float = DIVERGENCE_ERROR
    divergence_torque: float = 1e9

    def __post_init__(self) -> None:
        problems = []
        for nm in ("lateral", "longitudinal", "heading", "position_noise", "heading_noise", "heading_bias", "force_arm"):
            v = getattr(self, nm)
            if not math.isfinite(v):
                problems.append(f"{nm} must be finite, got {v}")
        if self.position_noise < 0 or self.heading_noise < 0:
            problems.append("noise levels must be >= 0")
        if (self.position_noise > 0) != (self.heading_noise > 0):
            problems.append(
                "give both position_noise and heading_noise (> 0) or neither: with one of them zero the EKF's R is singular"
            )
        if self.torque_limit is not None and not self.torque_limit > 0:
            problems.append(f"torque_limit must be > 0, got {self.torque_limit}")
        if any(s < 0 for s in self.process_noise):
            problems.append("process_noise must be >= 0")
        for k, v in self.parameter_scale.items():
            if not (math.isfinite(v) and v > 0):
                problems.append(f"parameter_scale[{k!r}] must be > 0, got {v}")
        for nm, size in (("position_bias", 2), ("external_force", 2)):
            v = tuple(getattr(self, nm))
            if len(v) != size or not all(isinstance(x, (int, float)) and math.isfinite(x) for x in v):
                problems.append(f"{nm} must be {size} finite numbers, got {v!r}")
        if (any(self.position_bias) or self.heading_bias) and not self.position_noise > 0:
            problems.append("a sensor bias needs the pose sensor in the loop: give position_noise and heading_noise > 0")
        if isinstance(self.delay_steps, bool) or not isinstance(self.delay_steps, int) or self.delay_steps < 0:
            problems.append(f"delay_steps must be an integer >= 0, got {self.delay_steps!r}")
        if not (self.divergence_error > 0):
            problems.append(f"divergence_error must be > 0 (m), got {self.divergence_error}")
        if not (self.divergence_torque > 0):
            problems.append(f"divergence_torque must be > 0 (N m), got {self.divergence_torque}")
        if problems:
            raise ArgumentError("invalid disturbances: " + "; ".join(problems))

    @property
    def estimated(self) -> bool:
        """Whether the controller runs on an EKF estimate."""
        return self.position_noise > 0

    @property
    def measurement_bias(self) -> np.ndarray:
        """Bias of the pose measurement (x, y, θ), shape (3,)."""
        return np.array([*map(float, self.position_bias), float(self.heading_bias)])

    def external_generalized_force(self, t: float, z: np.ndarray) -> np.ndarray | None:
        """Generalized force of ``external_force`` on (x, y, θ), shape (3,), before the constraint
        reaction; None without a force."""
        Fx, Fy = map(float, self.external_force)
        if Fx == 0.0 and Fy == 0.0:
            return None
        th = z[2]
        return np.array([Fx, Fy, self.force_arm * (-math.sin(th) * Fx + math.cos(th) * Fy)])


@dataclass(frozen=True, eq=False, kw_only=True)
class Rollout(TimeHistory):
    """Result of one closed-loop rollout (time-major arrays).

    Attributes
    ----------
    t : ndarray, shape (N+1,)
    z : ndarray, shape (N+1, 2n)
        True plant state [q; q'] (``q`` and ``qd`` are its halves).
    zhat : ndarray, shape (N+1, 2n)
        State used by the controller (estimate, or z without an estimator).
    u : ndarray, shape (N+1, n_u)
        Inputs at the start of each step (after saturation).
    u_demand : ndarray, shape (N+1, n_u)
        Inputs the controller asked for.
    saturated : ndarray of bool, shape (N+1,)
    status : Status
        :attr:`~ukdyn.status.Status.SUCCESS` (0), ``DIVERGED`` (-2: the run left the plan by
        more than ``divergence_error`` or demanded more than ``divergence_torque``), ``BLOWUP``
        (7), the member of a run-time error (``NON_FINITE``, ``SINGULAR_CONFIGURATION``, ...),
        or ``FAILED`` (-1, e.g. a failed factorization); the arrays after the failure are NaN.
    message : str
    """

    z: np.ndarray
    zhat: np.ndarray
    u: np.ndarray
    u_demand: np.ndarray
    saturated: np.ndarray

    @property
    def q(self) -> np.ndarray:
        """Coordinates q, shape (N+1, n): the first half of ``z``."""
        return split_state(self.z)[0]

    @property
    def qd(self) -> np.ndarray:
        """Rates q', shape (N+1, n): the second half of ``z``."""
        return split_state(self.z)[1]


class _Stopped(Exception):
    """Ends the loop of :func:`rollout` with a status (never leaves it)."""

    def __init__(self, status: Status, text: str) -> None:
        super().__init__(text)
        self.status = status


@refuses_text()
def perturbed_initial_state(plan: Plan, dist: Disturbances) -> tuple[np.ndarray, np.ndarray]:
    """Plant initial state consistent with rolling, shape (6,) each for z0 = (q0, q'0).

    p0 = r0 + lateral·n_φ + longitudinal·t_φ, θ0 = φ0 + heading, q'0 = v0 [cos θ0, sin θ0, φ̇0].

    Parameters
    ----------
    plan : Plan
        The planned motion; its state at ``plan.t0`` is perturbed.
    dist : Disturbances
        Supplies the offsets ``lateral``, ``longitudinal`` (m) and ``heading`` (rad).
    """
    r = plan.reference(plan.t0)
    phi = r["phi"][0]
    t_ = np.array([math.cos(phi), math.sin(phi)])
    n_ = np.array([-math.sin(phi), math.cos(phi)])
    p = np.array([r["xi"][0], r["eta"][0]]) + dist.lateral * n_ + dist.longitudinal * t_
    v = float(t_ @ np.array([r["xi"][1], r["eta"][1]]))
    th = phi + dist.heading
    return np.array([p[0], p[1], th]), np.array([v * math.cos(th), v * math.sin(th), r["phi"][1]])


@refuses_text()
def make_ekf(
    plant: ParametricPlant | Plant,
    dt: float,
    dist: Disturbances,
    *,
    accel_std: float = 20.0,
    sensors: Sequence[Sensor] | None = None,
) -> ExtendedKalmanFilter:
    """EKF on the nominal model, pose sensor from ``dist`` unless ``sensors`` are given.

    Parameters
    ----------
    plant : ParametricPlant or ConstrainedPlant
        The model the filter predicts with (its nominal parameters).
    dt : float
        Prediction step (s), the integration step of the loop.
    dist : Disturbances
        Supplies the pose sensor's noise (m, rad) and sampling period.
    accel_std : float
        Standard deviation of the unmodelled generalized acceleration (m/s², rad/s²)
        per coordinate; Q_d follows from a piecewise-constant white acceleration.
    sensors : sequence of Sensor, optional
        The measurements to fuse instead of the pose sensor built from ``dist``.
    """
    n = plant.n
    p = plant.nominal
    if sensors is None:
        sensors = [pose_sensor(n, sigma=[dist.position_noise, dist.position_noise, dist.heading_noise], every=dist.measure_every)]
    G = np.vstack([0.5 * dt**2 * np.eye(n), dt * np.eye(n)])
    Qd = (accel_std**2) * (G @ G.T)

    I = np.eye(2 * n)

    def step(t: float, x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        # RK4 of the model for the mean; Φ = I + J Δt + (J Δt)²/2 (J at x) for the covariance
        xn, _ = plant.rk4_step(t, x, u, p, dt)
        J = plant.jacobians(t, x, u, p)[0] * dt
        return xn, I + J + 0.5 * J @ J

    return ExtendedKalmanFilter(step=step, sensors=tuple(sensors), process_cov=Qd)


@refuses_text()
def rollout(
    plant: ParametricPlant | Plant,
    controller: Controller,
    q0: np.ndarray,
    qd0: np.ndarray,
    *,
    t_final: float,
    dt: float,
    t0: float = 0.0,
    true_parameters: np.ndarray | None = None,
    estimator: ExtendedKalmanFilter | None = None,
    zhat0: np.ndarray | None = None,
    P0: np.ndarray | None = None,
    sensor_noise: np.ndarray | None = None,
    process_force: np.ndarray | None = None,
    torque_limit: float | None = None,
    divergence_torque: float = 1e9,
    external_force: Callable | None = None,
    delay_steps: int = 0,
    measurement_bias: np.ndarray | None = None,
    reference_path: np.ndarray | None = None,
    divergence_error: float | None = None,
    blowup: float | None = DEFAULT_BLOWUP,
) -> Rollout:
    """Integrate the closed loop by RK4 (module docstring).

    Parameters
    ----------
    plant : ParametricPlant or ConstrainedPlant
    controller : callable ``(t, q, qd) -> u``
        Evaluated at every RK stage (on ẑ with an estimator).  A sampled
        controller (:class:`~ukdyn.control.SampledFeedback`) is sampled once at
        the start of every step (period Δt) and applied at the stages with the
        held correction.
    q0, qd0 : ndarray, shape (n,)
        True initial state.
    t_final, dt, t0 : float
    true_parameters : ndarray, shape (n_p,), optional
        Plant parameters (default the model's); the model keeps ``plant.nominal``.
    estimator : ExtendedKalmanFilter, optional
    zhat0 : ndarray, shape (2n,), optional
        Initial estimate (default the true state).
    P0 : ndarray, shape (2n, 2n), optional
        Initial covariance.
    sensor_noise : ndarray, shape (N+1, m_total), optional
        Pre-drawn standardized noise (multiplied by each sensor's sigma), so that
        several controllers see the same case.
    process_force : ndarray, shape (N, n), optional
        Pre-drawn generalized force per step, applied through the constraints
        (:meth:`ParametricPlant.constrained_force`).
    torque_limit : float, optional
    divergence_torque : float
        A demanded input above this (N m) stops the run as diverged (status ``DIVERGED``, -2).
    external_force : callable ``(t, z) -> ndarray (n,) or None``, optional
        Generalized force on the plant (e.g.
        :meth:`Disturbances.external_generalized_force`), applied through the
        constraints: no skidding.
    delay_steps : int
        Actuation delay d: during step k the plant receives, stage by stage,
        what the controller issued during step k − d.  During the first d
        steps the pipe holds the plan's feedforward u_ff(t) for a controller
        that has one (``feedforward``, e.g. :class:`SampledFeedback`: the robot
        was following the plan before t0), else the command at t0, held.  A controller with a ``delay_steps``
        attribute > 0 (a delay-aware :class:`~ukdyn.control.SampledFeedback`)
        is sampled with its last d corrections (``pending``) so that it can
        predict the state at which its command will act.  The estimate is
        propagated with the inputs actually applied.
    measurement_bias : ndarray, shape (m_total,), optional
        Constant bias added to the stacked measurements of every sensor.
    reference_path : ndarray, shape (N+1, 2), optional
        Planned position at the steps; with ``divergence_error`` a run that
        leaves the plan by more than it stops (status ``DIVERGED``, -2).
    divergence_error : float, optional
    blowup : float or None
        The run stops with status ``BLOWUP`` (7) when ||z|| exceeds
        ``blowup * max(1, ||z0||)`` (default 1e8, as :func:`ukdyn.simulate`); None switches
        the check off.

    Returns
    -------
    Rollout
        A failure during the run does not raise (the policy of :mod:`ukdyn.status`, shared
        with :func:`ukdyn.simulate`): the run stops with the :class:`~ukdyn.status.Status` of
        the failure (``DIVERGED``, ``BLOWUP``, ``NON_FINITE``, the member of a ukdyn error such
        as a singular configuration, ``FAILED`` for a failed factorization or an overflow) and
        a ``message`` with the time; the arrays after it are NaN.

    Raises
    ------
    TypeError
        For a controller that is not callable (a :class:`~ukdyn.TrackingLaw`
        must be wrapped: ``FastLaw(law, plan.reference)``).
    UkdynError
        Bad input: arguments and shapes before the run; a controller that returns the
        wrong shape or text during it (:data:`ukdyn.status.INPUT_ERRORS`).
    Exception
        Any other exception from the controller (a programming error) is
        raised, not reported as a failed run.
    """
    if not callable(controller) and not is_sampled(controller):
        hint = uncallable_law_hint(controller)
        raise ArgumentError(
            f"controller must be callable (t, q, qd) -> u or a sampled controller, got {type(controller).__name__}{hint}"
        )
    if not isinstance(plant, Plant):  # ParametricPlant, ConstrainedPlant
        raise ArgumentError(f"plant must be a ParametricPlant or ConstrainedPlant, got {type(plant).__name__}")
    if isinstance(delay_steps, bool) or not isinstance(delay_steps, (int, np.integer)) or delay_steps < 0:
        raise ArgumentError(f"delay_steps must be an integer >= 0, got {delay_steps!r}")
    d = int(delay_steps)
    n = plant.n
    N = time_grid(t_final, dt, t0=t0)
    t0, dt = float(t0), float(dt)
    q0 = as_float_array(q0, "q0", (n,))
    qd0 = as_float_array(qd0, "qd0", (n,))
    divergence_torque = as_positive_float(divergence_torque, "divergence_torque")
    if blowup is not None:
        blowup = as_positive_float(blowup, "blowup")
        if not blowup > 1.0:
            raise ArgumentError(f"blowup is a growth factor of ||z|| and must be greater than 1 (or None), got {blowup!r}")
    if torque_limit is not None:
        torque_limit = as_positive_float(torque_limit, "torque_limit")
    p_true = plant.nominal if true_parameters is None else as_float_array(true_parameters, "true_parameters", plant.nominal.shape)
    if process_force is not None:
        process_force = as_float_array(process_force, "process_force", (N, n))
    if sensor_noise is not None:
        sensor_noise = as_float_array(sensor_noise, "sensor_noise", (N + 1, None))
    p_mod = plant.nominal
    t = t0 + dt * np.arange(N + 1)
    nu = plant.n_inputs
    Z = np.full((N + 1, 2 * n), np.nan)
    ZH = np.full((N + 1, 2 * n), np.nan)
    U = np.full((N + 1, nu), np.nan)
    UD = np.full((N + 1, nu), np.nan)
    sat = np.zeros(N + 1, dtype=bool)
    z = np.concatenate([np.asarray(q0, float), np.asarray(qd0, float)])
    zh = z.copy() if zhat0 is None else as_float_array(zhat0, "zhat0", (2 * n,)).copy()
    P = None
    if estimator is not None:
        P = np.eye(2 * n) * 1e-6 if P0 is None else as_float_array(P0, "P0", (2 * n, 2 * n))
        sizes = [s.sigma.size for s in estimator.sensors]
        if sensor_noise is not None and sensor_noise.shape != (N + 1, sum(sizes)):
            raise EstimatorError(f"sensor_noise must have shape ({N + 1}, {sum(sizes)}), got {sensor_noise.shape}")
        if measurement_bias is not None and np.shape(measurement_bias) != (sum(sizes),):
            raise EstimatorError(f"measurement_bias must have shape ({sum(sizes)},), got {np.shape(measurement_bias)}")
        offs = np.cumsum([0, *sizes])
    lim = torque_limit
    sampled = is_sampled(controller)  # SampledFeedback: sampled once per step, the correction held here
    sampler = cast(SampledController, controller)  # used only when sampled
    wants_pending = sampled and int(getattr(controller, "delay_steps", 0) or 0) > 0
    held = None
    helds: list[np.ndarray] = []
    # issued[k][s]: the controller's demand at stage s (0..3) of step k; replayed d steps later
    issued = np.full((N + 1 if d else 0, 4, nu), np.nan)
    u_first: np.ndarray | None = None

    def demand(tt: float, zz: np.ndarray) -> np.ndarray:
        return np.asarray(sampler.apply(tt, held) if sampled else controller(tt, zz[:n], zz[n:]), dtype=float)

    def actuate(ud: np.ndarray) -> tuple[np.ndarray, bool]:
        if lim is None:
            return ud, False
        uc = np.clip(ud, -lim, lim)
        return uc, bool(np.any(uc != ud))

    def applied(k: int, s: int, tt: float, zz: np.ndarray) -> np.ndarray:
        """Input the plant receives at stage s of step k (the controller sees zz)."""
        ud = demand(tt, zz)
        if not d:
            return actuate(ud)[0]
        issued[k, s] = ud
        return actuate(issued[k - d, s] if k >= d else prime(tt))[0]

    def prime(tt: float) -> np.ndarray:
        """What the pipe holds during the first d steps: the plan's feedforward (the robot was following
        the plan before t0) for a controller that has one, else its command at t0."""
        ff = getattr(controller, "feedforward", None)
        return np.asarray(ff(tt), dtype=float) if callable(ff) else cast(np.ndarray, u_first)  # set at k = 0

    def push(tt: float, zz: np.ndarray, w: np.ndarray | None) -> np.ndarray | None:
        f = None if external_force is None else external_force(tt, zz)
        if w is not None:
            f = w if f is None else f + w
        return None if f is None else plant.constrained_force(tt, zz, f, p_true)

    status, message = Status.SUCCESS, "closed loop finished"
    z_limit = None if blowup is None else blowup * max(1.0, float(np.linalg.norm(z)))
    err_state = np.seterr(all="ignore")  # a diverging run is reported by status, not by warnings
    try:
        for k in range(N + 1):
            Z[k], ZH[k] = z, zh
            if reference_path is not None and divergence_error is not None:
                e_k = math.hypot(z[0] - reference_path[k, 0], z[1] - reference_path[k, 1])
                if not e_k <= divergence_error:
                    raise _Stopped(
                        Status.DIVERGED, f"diverged: position error {e_k:.3g} m > {divergence_error:.3g} m at t = {t[k]:.6g}"
                    )
            if sampled:
                if not np.all(np.isfinite(zh)):
                    raise _Stopped(Status.NON_FINITE, f"state estimate became NaN/inf at t = {t[k]:.6g}")
                if wants_pending:
                    held = sampler.sample(t[k], zh[:n], zh[n:], pending=tuple(helds))
                else:
                    held = sampler.sample(t[k], zh[:n], zh[n:])
                helds = ([*helds, held])[-max(d, 1) :]
            ud = demand(t[k], zh)
            if d and k == 0:
                u_first = ud
            ua = ud if not d else (issued[k - d, 0] if k >= d else prime(t[k]))
            u, s = actuate(ua)
            U[k], UD[k], sat[k] = u, ud, s
            if not (np.all(np.isfinite(z)) and np.all(np.isfinite(zh)) and np.all(np.isfinite(u))):
                raise _Stopped(Status.NON_FINITE, f"state or input became NaN/inf at t = {t[k]:.6g}")
            if np.max(np.abs(ud)) > divergence_torque:
                raise _Stopped(
                    Status.DIVERGED,
                    f"diverged: demanded input {np.max(np.abs(ud)):.3g} N m > {divergence_torque:.1g} at t = {t[k]:.6g}",
                )
            if z_limit is not None and not float(np.linalg.norm(z)) <= z_limit:
                raise _Stopped(
                    Status.BLOWUP,
                    f"the state blew up: ||z|| = {float(np.linalg.norm(z)):.3g} exceeds "
                    f"{z_limit:.3g} (blowup = {blowup:g} times max(1, ||z0||)) at "
                    f"t = {t[k]:.6g}; {Status.BLOWUP.hint}",
                )
            if k == N:
                break
            w = None if process_force is None else process_force[k]
            h, tk = dt, t[k]
            if estimator is None:

                def F(s: int, tt: float, zz: np.ndarray, k: int = k, w: np.ndarray | None = w) -> np.ndarray:
                    uu = applied(k, s, tt, zz)
                    return plant.rhs(tt, zz, uu, p_true, push(tt, zz, w))

                y0 = z
            else:

                def F(s: int, tt: float, zz: np.ndarray, k: int = k, w: np.ndarray | None = w) -> np.ndarray:
                    uu = applied(k, s, tt, zz[2 * n :])
                    return np.concatenate(
                        [plant.rhs(tt, zz[: 2 * n], uu, p_true, push(tt, zz[: 2 * n], w)), plant.rhs(tt, zz[2 * n :], uu, p_mod)]
                    )

                y0 = np.concatenate([z, zh])
            y1 = rk4_step(F, tk, y0, h)[0]
            if estimator is None:
                z = zh = y1
            else:
                z, zh_pred = y1[: 2 * n], y1[2 * n :]
                _, Phi = estimator.step(tk, ZH[k], u)  # Φ of the model at the step start
                P = Phi @ P @ Phi.T + estimator.process_cov
                active = [i for i, sn in enumerate(estimator.sensors) if (k + 1) % sn.every == 0]
                ys = []
                for i in active:
                    sn = estimator.sensors[i]
                    y_true = sn.h(t[k + 1], z)[0]
                    noise = 0.0 if sensor_noise is None else sensor_noise[k + 1, offs[i] : offs[i + 1]] * sn.sigma
                    bias = 0.0 if measurement_bias is None else measurement_bias[offs[i] : offs[i + 1]]
                    ys.append(y_true + noise + bias)
                zh, P = estimator.update(t[k + 1], zh_pred, P, np.concatenate(ys) if ys else np.zeros(0), active)
    except _Stopped as stop:
        status, message = stop.status, f"closed loop failed at t = {t[k]:.6g}: {stop}"
    except Exception as exc:  # noqa: BLE001 - sorted by status_of_exception: run-time failures end the run
        st = status_of_exception(exc)
        if st is None:
            raise
        status, message = st, f"closed loop failed at t = {t[k]:.6g}: {exc}"
    finally:
        np.seterr(**err_state)
    return Rollout(t=t, z=Z, zhat=ZH, u=U, u_demand=UD, saturated=sat, status=status, message=message)
