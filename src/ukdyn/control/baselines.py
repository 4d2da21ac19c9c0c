"""Classic unicycle tracking laws from the literature, as baselines for the studies.

Both are kinematic laws for the commanded forward speed v and yaw rate ω,
turned into wheel torques by the same computed-torque inner loop through the
model (:func:`computed_torque`), and are plain controllers ``u = law(t, q, qd)``
evaluated, like any continuous law, at every RK stage of
:func:`ukdyn.control.rollout`.

Notation: q = (x, y, θ); v = cos θ ẋ + sin θ ẏ, ω = θ̇; the plan gives
r = (ξ, η), φ and their derivatives; v_r = t_φᵀ ṙ (signed: negative where the
plan runs backwards), ω_r = φ̇.

Kanayama et al. (1990)
----------------------
Y. Kanayama, Y. Kimura, F. Miyazaki, T. Noguchi, "A stable tracking control
method for an autonomous mobile robot", Proc. IEEE ICRA 1990, pp. 384–389.
With the error in the robot frame

    e_x = cos θ (ξ − x) + sin θ (η − y),  e_y = −sin θ (ξ − x) + cos θ (η − y),  e_θ = φ − θ,

    v_c = v_r cos e_θ + K_x e_x,
    ω_c = ω_r + v_r (K_y e_y + K_θ sign(v_r) sin e_θ).

Linearized about e = 0 (ω_r = 0) the lateral pair obeys
s² + |v_r| K_θ s + v_r² K_y = 0: critically damped for K_y = K_θ²/4.  The
defaults :data:`KANAYAMA_GAINS` are the paper's K_x = 10 s⁻¹, K_y = 64 m⁻²,
K_θ = 16 m⁻¹ (critically damped).  The factor sign(v_r) (not in the paper,
which assumes v_r > 0) keeps the damping positive on backward plans such as
the paper's ellipse.

Dynamic feedback linearization (De Luca, Oriolo & Vendittelli 2000)
------------------------------------------------------------------
A. De Luca, G. Oriolo, M. Vendittelli, "Stabilization of the unicycle via
dynamic feedback linearization", IFAC SYROCO 2000.  The flat output p = (x, y)
has p̈ = t_θ v̇ + n_θ v ω; with the forward speed as the compensator state
(ξ = v) the law

    w = r̈ + K_d (ṙ − ṗ) + K_p (r − p),    v̇_c = t_θᵀ w,    ω_c = n_θᵀ w / v

makes p̈ = w: e_p̈ + K_d ė_p + K_p e_p = 0 per axis.  The defaults
:data:`DFL_GAINS` are K_p = ω_n², K_d = 2ω_n with ω_n = 8 rad/s (critically
damped).  The law is singular at v = 0: |v| is floored at :data:`DFL_MIN_SPEED`
(sign of v_r).

Computed-torque inner loop
--------------------------
For commanded (v_c, ω_c) and their derivatives, the desired accelerations are
v̇_d = v̇_c + k_v (v_c − v) and ω̇_d = ω̇_c + k_ω (ω_c − ω) (:data:`INNER_GAINS`),
q̈_d = [cos θ v̇_d − sin θ v ω, sin θ v̇_d + cos θ v ω, ω̇_d], and u solves the
2 × 2 system Tᵀ B_u u = Tᵀ (M q̈_d − Q) with T = [t_θ 0; 0 1] the basis of the
rolling tangent space (B_u of Eq. (60); the component across the wheels is
the rolling constraint's).  On the plan with zero error both laws reduce to the
exact inverse dynamics of the plan.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping

import numpy as np

from ..lambdify import numeric_function
from ..planning import Plan
from ..validation import refuses_text
from .errors import GainDesignError
from .plant import ParametricPlant

__all__ = [
    "KANAYAMA_GAINS",
    "DFL_GAINS",
    "DFL_MIN_SPEED",
    "INNER_GAINS",
    "computed_torque",
    "KanayamaTracking",
    "DFLTracking",
    "reference_velocities",
]

KANAYAMA_GAINS: dict[str, float] = {"K_x": 10.0, "K_y": 64.0, "K_theta": 16.0}
"""Kanayama et al. (1990): K_x (1/s), K_y (1/m²), K_θ (1/m); K_y = K_θ²/4 (critically damped)."""
DFL_GAINS: dict[str, float] = {"K_p": 64.0, "K_d": 16.0}
"""De Luca–Oriolo–Vendittelli DFL: K_p = ω_n² (1/s²), K_d = 2ω_n (1/s), ω_n = 8 rad/s, critically damped."""
DFL_MIN_SPEED = 0.05
"""Floor of |v| (m/s) in ω_c = n_θᵀ w / v of the DFL law."""
INNER_GAINS: dict[str, float] = {"k_v": 50.0, "k_omega": 50.0}
"""Computed-torque velocity loop: first-order rates (1/s) of the forward-speed and yaw-rate errors."""


def _positive(name: str, gains: Mapping[str, float], keys: tuple[str, ...]) -> dict[str, float]:
    unknown = sorted(set(gains) - set(keys))
    if unknown:
        raise GainDesignError(f"{name}: unknown gain(s) {unknown}; the gains are {list(keys)}")
    missing = [k for k in keys if k not in gains]
    if missing:
        raise GainDesignError(f"{name}: missing gain(s) {missing}")
    bad = {
        k: gains[k]
        for k in keys
        if isinstance(gains[k], bool) or not isinstance(gains[k], (int, float)) or not (math.isfinite(gains[k]) and gains[k] > 0)
    }
    if bad:
        raise GainDesignError(f"{name}: gains must be finite and > 0 for stable error dynamics, got {bad}")
    return {k: float(gains[k]) for k in keys}


def _finite_state(q: np.ndarray, qd: np.ndarray) -> bool:
    """Every coordinate and velocity finite (math.cos of an infinite heading raises ValueError)."""
    return bool(np.all(np.isfinite(q)) and np.all(np.isfinite(qd)))


def reference_velocities(plan: Plan, t: float) -> dict[str, float]:
    """Planned pose, v_r, v̇_r, ω_r, ω̇_r and ṙ, r̈ at t (module docstring)."""
    r = plan.evaluate(float(t))
    phi = float(r["phi"])
    c, s = math.cos(phi), math.sin(phi)
    xd, yd, xdd, ydd = (float(r[k]) for k in ("xi_d", "eta_d", "xi_dd", "eta_dd"))
    return {
        "xi": float(r["xi"]),
        "eta": float(r["eta"]),
        "phi": phi,
        "v": c * xd + s * yd,
        "v_d": c * xdd + s * ydd,
        "w": float(r["phi_d"]),
        "w_d": float(r["phi_dd"]),
        "xi_d": xd,
        "eta_d": yd,
        "xi_dd": xdd,
        "eta_dd": ydd,
    }


@refuses_text()
def computed_torque(
    plant: ParametricPlant, t: float, q: np.ndarray, qd: np.ndarray, a_v: float, a_w: float, parameters: np.ndarray | None = None
) -> np.ndarray:
    """Wheel torques u, shape (2,), giving forward acceleration a_v and yaw acceleration a_w.

    Solves Tᵀ B_u u = Tᵀ (M q̈_d − Q) (module docstring) with the model's M, Q, B_u.

    Parameters
    ----------
    plant : ParametricPlant
        The unicycle model (x, y, θ).
    t : float
        Time (s).
    q : ndarray, shape (3,)
        Configuration (x, y, θ) in m, m, rad.
    qd : ndarray, shape (3,)
        Velocities (ẋ, ẏ, θ̇) in m/s, m/s, rad/s.
    a_v : float
        Demanded forward acceleration (m/s²).
    a_w : float
        Demanded yaw acceleration (rad/s²).
    parameters : ndarray, shape (n_p,), optional
        Model parameters in the order of ``plant.parameter_names`` (default nominal).
    """
    p = plant.nominal if parameters is None else parameters
    th = q[2]
    c, s = math.cos(th), math.sin(th)
    v = c * qd[0] + s * qd[1]
    w = qd[2]
    qdd = np.array([c * a_v - s * v * w, s * a_v + c * v * w, a_w])
    z = np.concatenate([q, qd])
    rhs = plant.mass_matrix(t, q, p) @ qdd - plant.forces(t, z, p)
    T = np.array([[c, 0.0], [s, 0.0], [0.0, 1.0]])
    return np.linalg.solve(T.T @ plant.input_matrix(t, q, p), T.T @ rhs)


@refuses_text(keyed=("gains", "inner"))
@dataclass(frozen=True, eq=False)
class KanayamaTracking:
    """Kanayama et al. (1990) kinematic tracking with a computed-torque inner loop (module docstring).

    Parameters
    ----------
    plant : ParametricPlant
        The model (nominal parameters) of the inner loop.
    plan : Plan
    gains : mapping
        ``K_x, K_y, K_theta`` (default :data:`KANAYAMA_GAINS`).
    inner : mapping
        ``k_v, k_omega`` (default :data:`INNER_GAINS`).
    """

    plant: ParametricPlant
    plan: Plan
    gains: Mapping[str, float] = None  # type: ignore[assignment]
    inner: Mapping[str, float] = None  # type: ignore[assignment]

    def __post_init__(self) -> None:
        object.__setattr__(
            self, "gains", _positive("Kanayama", KANAYAMA_GAINS if self.gains is None else self.gains, ("K_x", "K_y", "K_theta"))
        )
        object.__setattr__(
            self, "inner", _positive("inner loop", INNER_GAINS if self.inner is None else self.inner, ("k_v", "k_omega"))
        )

    def commands(self, t: float, q: np.ndarray, qd: np.ndarray) -> tuple[float, float, float, float]:
        """(v_c, ω_c, v̇_c, ω̇_c) of the kinematic law, derivatives along the current motion."""
        g = self.gains
        Kx, Ky, Kt = g["K_x"], g["K_y"], g["K_theta"]
        r = reference_velocities(self.plan, t)
        th = q[2]
        c, s = math.cos(th), math.sin(th)
        v = c * qd[0] + s * qd[1]
        w = qd[2]
        dx, dy = r["xi"] - q[0], r["eta"] - q[1]
        ex, ey = c * dx + s * dy, -s * dx + c * dy
        et = math.remainder(r["phi"] - th, 2 * math.pi)
        vr, vr_d, wr, wr_d = r["v"], r["v_d"], r["w"], r["w_d"]
        sg = 1.0 if vr >= 0 else -1.0
        v_c = vr * math.cos(et) + Kx * ex
        w_c = wr + vr * Ky * ey + abs(vr) * Kt * math.sin(et)
        ex_d = w * ey - v + vr * math.cos(et)
        ey_d = -w * ex + vr * math.sin(et)
        et_d = wr - w
        v_c_d = vr_d * math.cos(et) - vr * math.sin(et) * et_d + Kx * ex_d
        w_c_d = wr_d + Ky * (vr_d * ey + vr * ey_d) + Kt * (sg * vr_d * math.sin(et) + abs(vr) * math.cos(et) * et_d)
        return v_c, w_c, v_c_d, w_c_d

    def __call__(self, t: float, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """u, shape (2,); NaN for a non-finite state (the rollout then stops with ``NON_FINITE``)."""
        if not _finite_state(q, qd):
            return np.full(2, np.nan)
        v_c, w_c, v_c_d, w_c_d = self.commands(t, q, qd)
        th = q[2]
        v = math.cos(th) * qd[0] + math.sin(th) * qd[1]
        k = self.inner
        return computed_torque(self.plant, t, q, qd, v_c_d + k["k_v"] * (v_c - v), w_c_d + k["k_omega"] * (w_c - qd[2]))


@refuses_text(keyed=("gains", "inner"))
@dataclass(frozen=True, eq=False)
class DFLTracking:
    """Dynamic feedback linearization (De Luca, Oriolo & Vendittelli 2000) with computed torque.

    Parameters
    ----------
    plant : ParametricPlant
    plan : Plan
    gains : mapping
        ``K_p, K_d`` (default :data:`DFL_GAINS`).
    inner : mapping
        ``k_v, k_omega``; only k_omega is used: the forward speed is the
        compensator state, its acceleration is assigned directly.
    min_speed : float
        Floor of |v| (default :data:`DFL_MIN_SPEED`).

    Notes
    -----
    The reference jerk r⃛ of the feedforward ω̇_c is the plan's r̈ (Eq. (54))
    differentiated symbolically once more.
    """

    plant: ParametricPlant
    plan: Plan
    gains: Mapping[str, float] = None  # type: ignore[assignment]
    inner: Mapping[str, float] = None  # type: ignore[assignment]
    min_speed: float = DFL_MIN_SPEED
    _jerk_fn: Callable[[float], Any] = field(init=False, repr=False, compare=False)  # set by __post_init__

    def __post_init__(self) -> None:
        object.__setattr__(self, "gains", _positive("DFL", DFL_GAINS if self.gains is None else self.gains, ("K_p", "K_d")))
        object.__setattr__(
            self, "inner", _positive("inner loop", INNER_GAINS if self.inner is None else self.inner, ("k_v", "k_omega"))
        )
        if not (math.isfinite(self.min_speed) and self.min_speed > 0):
            raise GainDesignError(f"min_speed must be > 0 (m/s), got {self.min_speed}")
        import sympy as sp

        tt = self.plan.law.t
        fn = numeric_function(tt, sp.diff(self.plan.rddot, tt), cse=True, shape=(2,))
        object.__setattr__(self, "_jerk_fn", fn)

    def _jerk(self, t: float) -> np.ndarray:
        """r⃛(t), shape (2,)."""
        return self._jerk_fn(float(t))

    def __call__(self, t: float, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """u, shape (2,); NaN for a non-finite state (the rollout then stops with ``NON_FINITE``)."""
        if not _finite_state(q, qd):
            return np.full(2, np.nan)
        Kp, Kd = self.gains["K_p"], self.gains["K_d"]
        r = reference_velocities(self.plan, t)
        th = q[2]
        tv = np.array([math.cos(th), math.sin(th)])
        nv = np.array([-tv[1], tv[0]])
        v = float(tv @ qd[:2])
        w = qd[2]
        p, pd = q[:2], qd[:2]
        rp = np.array([r["xi"], r["eta"]])
        rd = np.array([r["xi_d"], r["eta_d"]])
        rdd = np.array([r["xi_dd"], r["eta_dd"]])
        wlin = rdd + Kd * (rd - pd) + Kp * (rp - p)
        if abs(v) < self.min_speed:
            v = math.copysign(self.min_speed, v if v != 0.0 else (r["v"] or 1.0))
        a_v = float(tv @ wlin)
        w_c = float(nv @ wlin) / v
        wlin_d = self._jerk(t) + Kd * (rdd - wlin) + Kp * (rd - pd)  # p̈ = w on the linearized loop
        w_c_d = (float(nv @ wlin_d) - w * float(tv @ wlin)) / v - float(nv @ wlin) * a_v / v**2
        return computed_torque(self.plant, t, q, qd, a_v, w_c_d + self.inner["k_omega"] * (w_c - w))
