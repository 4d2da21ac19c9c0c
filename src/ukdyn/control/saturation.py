"""Bounded feedback corrections: no wind-up, no unbounded torque demands under saturation.

A sampled controller (:class:`~ukdyn.control.SampledFeedback`) applies
u(t) = u_ff(t) + Δu_k.  When the actuators saturate, clipping each wheel
torque separately changes the *direction* of the correction (the ratio of
forward force to yaw moment that the feedback asked for) and lets the linear
feedback keep demanding torques far beyond what is applied: with a large start
offset and a 2 N m limit the discrete LQR's demands grew to 10⁵–10⁹ N m and the
runs diverged.  :class:`CorrectionBound` bounds the correction itself, in two
stages:

1. **Channel caps** (at the sample): the correction is expressed in physical
   channels Δv = V Δu (for the unicycle V = Tᵀ B_u = [[1/R, 1/R], [L/R, −L/R]]:
   forward force and yaw moment) and each channel is clipped to its cap,
   |Δv_i| ≤ c_i + ρ |V u_ff|_i: a fixed part for offsets and noise, and a
   part proportional to the feedforward (ρ = :data:`RELATIVE_CAP`) for the
   force errors of a parameter mismatch, which scale with the planned forces.
   The fixed part grows with the planned speed as max(1, (v_r / v_0)²)
   (v_0 = :data:`CAP_SPEED`): correcting a lateral offset e at speed v takes
   yaw accelerations ~ (v κ)² e, so a cap that is gentle at 1 m/s would make
   a 3 m/s plan lose a 20 cm start.  The tangential and heading loops of the regular law act on
   separate channels, so this is a nested saturation in the sense of Teel
   (1992): every loop keeps its sign and its small-signal gain, and the
   large-signal demand is bounded by the caps, whatever the offset.
2. **Authority scaling** (at every stage, when a torque limit is declared):
   Δu is scaled by the largest α ∈ [0, 1] with |u_ff(t) + α Δu|_i ≤ margin ·
   limit, so the applied input equals the demanded one (no clipping in the
   actuator, the controller knows exactly what acts) and the correction keeps
   its direction.  Where the feedforward alone exceeds the limit the plan is
   infeasible for the actuators: α = 0 and the actuator clips the feedforward.

Why not an MPC on the linearized error dynamics: a QP per 5 ms step in Python
would multiply the cost of a study by ~10², and the two stages above already
give bounded demands with the designed gains near the plan; a reference
governor would need the invariant sets of the gain schedule along every plan.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from ..validation import refuses_text
from .errors import GainDesignError

__all__ = [
    "CorrectionBound",
    "UNICYCLE_CORRECTION_CAPS",
    "RELATIVE_CAP",
    "CAP_SPEED",
    "unicycle_channels",
    "authority_scale",
    "LateralErrorBound",
    "LQR_HEADING_CORRECTION",
]

CAP_SPEED = 1.0
"""v_0 (m/s) of the speed scaling max(1, (v_r / v_0)²) of the fixed caps."""
RELATIVE_CAP = 0.5
"""ρ of the caps c_i + ρ |V u_ff|_i: a correction may add up to 50 % of the planned force and moment
(covers ±30 % mass and inertia errors with margin)."""

UNICYCLE_CORRECTION_CAPS: tuple[float, float] = (25.0, 10.0)
"""Default caps of the unicycle's correction: forward force 25 N and yaw moment 10 N m (with Table 1's
R, L: at most 0.31 + 0.83 N m per wheel).  Measured after a 20 cm / 0.3 rad start
(benchmarks/closed_loop_generalization.py, T = 2.5 s): on the circle, rounded square, spiral and S
``regular-bounded`` asks 1.2–2.6 N m where Kanayama asks 3.9–5.3 N m and settles in 0.32–0.44 s
against 0.48–0.59 s; on the paper's ellipse and eight too.  The earlier (60 N, 8 N m) settled 25 ms
after Kanayama on the rounded square.  Measured there: a smaller force cap settles sooner with less
torque (40 / 30 / 20 N at 10 N m: 0.455 / 0.435 / 0.395 s, 3.0 / 2.7 / 2.4 N m), a larger moment cap
sooner with more (60 N at 10 / 12 / 16 N m: 0.485 / 0.465 / 0.445 s, 3.6 / 3.9 / 4.7 N m); 25 N keeps a
margin for forward disturbances, and above 10 N m the slow path asks more than Kanayama (13 N m: 1.21
against 1.15 N m)."""


@refuses_text()
def unicycle_channels(R: float, L: float) -> np.ndarray:
    """V = Tᵀ B_u = [[1/R, 1/R], [L/R, −L/R]], shape (2, 2): wheel torques → (forward force, yaw moment).

    Parameters
    ----------
    R : float
        Wheel radius (m).
    L : float
        Half the distance between the wheels (m).
    """
    if not (R > 0 and L > 0):
        raise GainDesignError(f"wheel radius R and half track L must be > 0, got R = {R}, L = {L}")
    return np.array([[1.0 / R, 1.0 / R], [L / R, -L / R]])


def authority_scale(u_ff: np.ndarray, du: np.ndarray, limit: float, *, margin: float = 1.0) -> float:
    """Largest α ∈ [0, 1] with |u_ff + α du|_i ≤ margin · limit for every i (0 if u_ff alone exceeds it)."""
    lim = margin * limit
    alpha = 1.0
    for a, b in zip(np.asarray(u_ff, float), np.asarray(du, float)):
        if abs(a) >= lim:
            return 0.0
        if b > 0:
            alpha = min(alpha, (lim - a) / b)
        elif b < 0:
            alpha = min(alpha, (-lim - a) / b)
    return max(0.0, min(1.0, alpha))


@refuses_text()
@dataclass(frozen=True, eq=False)
class CorrectionBound:
    """Channel caps and authority scaling of a feedback correction (module docstring).

    Parameters
    ----------
    channels : ndarray, shape (n_c, n_u), optional
        V of Δv = V Δu (default the identity: caps on the inputs themselves).
    caps : sequence of float, shape (n_c,), optional
        Caps c_i > 0 (inf for none); default no channel caps.
    torque_limit : float, optional
        Declared actuator limit |u_i| ≤ limit (N m); enables the authority scaling.
    margin : float
        Fraction of the limit the scaled input may use (0 < margin ≤ 1).
    relative : float
        ρ ≥ 0 of the caps c_i + ρ |V u_ff|_i (default 0: fixed caps).
    speed_scale : float, optional
        v_0 (m/s): the fixed caps are multiplied by max(1, (v_r / v_0)²) for
        a planned speed v_r (default: not scaled).
    """

    channels: np.ndarray | None = None
    caps: Sequence[float] | np.ndarray | None = None
    torque_limit: float | None = None
    margin: float = 0.98
    relative: float = 0.0
    speed_scale: float | None = None
    _Vinv: np.ndarray | None = field(init=False, default=None, repr=False)

    def __post_init__(self) -> None:
        problems = []
        if self.caps is not None:
            c = np.asarray(self.caps, float)
            if c.ndim != 1 or np.any(np.isnan(c)) or np.any(c <= 0):
                problems.append(f"caps must be a 1-D sequence of values > 0 (inf for none), got {self.caps!r}")
            object.__setattr__(self, "caps", c)
        if self.channels is not None:
            V = np.atleast_2d(np.asarray(self.channels, float))
            if V.ndim != 2 or V.shape[0] != V.shape[1] or not np.all(np.isfinite(V)):
                problems.append(f"channels must be a finite square matrix, got shape {V.shape}")
            elif abs(np.linalg.det(V)) < 1e-12 * max(1.0, np.abs(V).max()) ** V.shape[0]:
                problems.append("channels must be invertible (one channel per input)")
            else:
                object.__setattr__(self, "_Vinv", np.linalg.inv(V))
            object.__setattr__(self, "channels", V)
            if self.caps is not None and not problems and np.asarray(self.caps).shape != (V.shape[0],):
                problems.append(f"need {V.shape[0]} caps for {V.shape[0]} channels, got {np.size(self.caps)}")
        if self.torque_limit is not None and not (math.isfinite(self.torque_limit) and self.torque_limit > 0):
            problems.append(f"torque_limit must be > 0 (N m), got {self.torque_limit}")
        if self.speed_scale is not None and not (math.isfinite(self.speed_scale) and self.speed_scale > 0):
            problems.append(f"speed_scale must be > 0 (m/s), got {self.speed_scale}")
        if not (math.isfinite(self.relative) and self.relative >= 0):
            problems.append(f"relative must be >= 0, got {self.relative}")
        if not (0 < self.margin <= 1):
            problems.append(f"margin must be in (0, 1], got {self.margin}")
        if problems:
            raise GainDesignError("invalid correction bound: " + "; ".join(problems))

    def cap(self, du: np.ndarray, u_ff: np.ndarray | None = None, speed: float | None = None) -> np.ndarray:
        """Stage 1: Δu with every channel V Δu clipped to s c_i + ρ |V u_ff|_i, shape (n_u,).

        s = max(1, (speed / v_0)²) with ``speed_scale`` v_0 and a planned ``speed``, else 1.
        """
        du = np.asarray(du, float)
        if self.caps is None:
            return du
        V = np.eye(du.size) if self.channels is None else self.channels
        c = np.asarray(self.caps, float)  # already a float array (__post_init__): no copy
        if self.speed_scale is not None and speed is not None:
            c = c * max(1.0, (float(speed) / self.speed_scale) ** 2)
        if u_ff is not None and self.relative:
            c = c + self.relative * np.abs(V @ u_ff)
        if self.channels is None:
            return np.clip(du, -c, c)
        return self._Vinv @ np.clip(V @ du, -c, c)

    def scale(self, u_ff: np.ndarray, du: np.ndarray) -> np.ndarray:
        """Stage 2: α Δu with the authority left by u_ff under the declared limit, shape (n_u,)."""
        if self.torque_limit is None:
            return du
        return authority_scale(u_ff, du, self.torque_limit, margin=self.margin) * du


LQR_HEADING_CORRECTION = 1.0
"""c (rad) of :class:`LateralErrorBound`: the lateral error the ``lqr-bounded`` design sees is clipped
so that the heading correction it implies, k_n e_n / k_θ, is at most 1 rad (on the 0.1 m/s circle 1.3 rad
already diverges after a 20 cm start, 0.5 rad settles slower on every plan)."""


@refuses_text()
class LateralErrorBound:
    """A gain-scheduled tracking law that sees its lateral error clipped: the inner saturation of Teel's nesting.

    For the unicycle the moment channel of a linear design acts as
    −(k_n e_n + k_θ e_θ + …): a lateral offset e_n is corrected by turning
    the robot to the heading error −(k_n / k_θ) e_n.  For a large offset that
    heading is far outside the linearization (with the ``lqr`` weights
    k_n / k_θ ≈ 13–22 rad/m: 20 cm ask for ~4 rad), and once the moment
    channel saturates the heading loop winds up and the run diverges.  With
    the position error split along the planned tangent t_φ and normal n_φ,
    this wrapper clips

        e_n → clip(e_n, ±c k_θ / k_n),   k_n = ‖K(t) [n_φ; 0]‖,  k_θ = ‖K(t) e_θ‖,

    so the implied heading correction is at most c, and passes the state with
    the clipped error to the law.  Inside |e_n| ≤ c k_θ / k_n the law is
    evaluated on the true state (bit for bit), on the plan it is the
    feedforward.

    Parameters
    ----------
    law : LQRTracking
        The linear design (its :meth:`~ukdyn.control.LQRTracking.gain` and
        ``reference_state``); coordinates (x, y, θ).
    max_heading_correction : float
        c (rad, 0 < c < π/2), default :data:`LQR_HEADING_CORRECTION`.
    """

    def __init__(self, law, *, max_heading_correction: float = LQR_HEADING_CORRECTION) -> None:
        c = max_heading_correction
        if isinstance(c, bool) or not isinstance(c, (int, float)) or not 0 < c < math.pi / 2:
            raise GainDesignError(f"max_heading_correction must be in (0, π/2) rad, got {c!r}")
        if not (callable(law) and hasattr(law, "gain") and hasattr(law, "reference_state")):
            raise GainDesignError(f"LateralErrorBound needs a gain-scheduled law such as LQRTracking, got {type(law).__name__}")
        self.law = law
        self.max_heading_correction = float(c)

    def bound(self, t: float) -> float:
        """The clip c k_θ / k_n (m) of the lateral error at t."""
        K = self.law.gain(t)
        phi = float(self.law.reference_state(t)[2])
        k_n = float(np.linalg.norm(K[:, 0] * -math.sin(phi) + K[:, 1] * math.cos(phi)))
        k_th = float(np.linalg.norm(K[:, 2]))
        return math.inf if k_n == 0.0 else self.max_heading_correction * k_th / k_n

    def __call__(self, t: float, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """u, shape (n_u,): the law on the state with the clipped lateral error."""
        z = self.law.reference_state(t)
        phi = float(z[2])
        nx, ny = -math.sin(phi), math.cos(phi)
        q = np.asarray(q, float)
        e_n = nx * (q[0] - z[0]) + ny * (q[1] - z[1])
        b = self.bound(t)
        if abs(e_n) > b:
            q = q.copy()
            shift = math.copysign(b, e_n) - e_n
            q[0] += shift * nx
            q[1] += shift * ny
        return self.law(t, q, qd)
