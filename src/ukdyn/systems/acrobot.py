"""Acrobot and pendubot: a two-link planar arm with one actuated joint.

q = [θ1, θ2]: shoulder angle from the downward vertical and elbow angle
relative to link 1.  Links with mass m_i, length l_i, centre of mass at l_ci,
inertia I_i about it (Spong's model):

    M11 = I1 + I2 + m1 lc1² + m2 (l1² + lc2² + 2 l1 lc2 cos θ2)
    M12 = I2 + m2 (lc2² + l1 lc2 cos θ2),   M22 = I2 + m2 lc2²
    Q_b = [m2 l1 lc2 sin θ2 (2 θ1' θ2' + θ2'²) - ∂V/∂θ1,  -m2 l1 lc2 sin θ2 θ1'² - ∂V/∂θ2]

B_u = [0, 1]ᵀ (acrobot, elbow torque) or [1, 0]ᵀ (pendubot, shoulder torque),
Eq. (29).  Prescribing the actuated joint ("collocated") is always realizable;
prescribing the unactuated one needs the inertial coupling M12 ≠ 0, and the UEP
law (Eqs. (75)–(84)) reports a singular configuration where M12 = 0.
"""

from __future__ import annotations

from typing import Literal, Mapping

import numpy as np
import sympy as sp

from ..constraints import HolonomicConstraint
from ..coordinates import coordinates
from ..errors import ModelError
from ..inverse import TrackingLaw
from ..model import MechanicalSystem
from ._spec import DemoSpec

__all__ = ["DEFAULTS", "two_link", "joint_tracking", "sine_reference", "coupling", "demo"]

DEFAULTS: dict[str, float] = {"m1": 1.0, "m2": 1.0, "l1": 1.0, "lc1": 0.5, "lc2": 0.5, "I1": 1.0 / 12, "I2": 1.0 / 12, "g": 9.81}

Actuated = Literal["elbow", "shoulder"]


def two_link(actuated: Actuated = "elbow", parameters: Mapping[str, float] | None = None) -> MechanicalSystem:
    """Acrobot (``actuated="elbow"``) or pendubot (``actuated="shoulder"``).

    Parameters
    ----------
    actuated : {"elbow", "shoulder"}
    parameters : mapping, optional
        ``m1, m2, l1, lc1, lc2, I1, I2, g``; default :data:`DEFAULTS`.

    Returns
    -------
    MechanicalSystem
        One input ``tau``.
    """
    if actuated not in ("elbow", "shoulder"):
        raise ModelError(f"actuated must be 'elbow' (acrobot) or 'shoulder' (pendubot), got {actuated!r}")
    c = coordinates("theta1 theta2")
    t1, t2 = c.q
    w1, w2 = c.qd
    m1, m2, l1, lc1, lc2, I1, I2, g = sp.symbols("m1 m2 l1 lc1 lc2 I1 I2 g", positive=True)
    c2 = sp.cos(t2)
    M11 = I1 + I2 + m1 * lc1**2 + m2 * (l1**2 + lc2**2 + 2 * l1 * lc2 * c2)
    M12 = I2 + m2 * (lc2**2 + l1 * lc2 * c2)
    M22 = I2 + m2 * lc2**2
    h = m2 * l1 * lc2 * sp.sin(t2)
    dV1 = m1 * g * lc1 * sp.sin(t1) + m2 * g * (l1 * sp.sin(t1) + lc2 * sp.sin(t1 + t2))
    dV2 = m2 * g * lc2 * sp.sin(t1 + t2)
    Q = sp.Matrix([h * (2 * w1 * w2 + w2**2) - dV1, -h * w1**2 - dV2])
    B = sp.Matrix([0, 1]) if actuated == "elbow" else sp.Matrix([1, 0])
    return MechanicalSystem(
        coords=c,
        mass_matrix=sp.Matrix([[M11, M12], [M12, M22]]),
        forces=Q,
        parameters=dict(DEFAULTS if parameters is None else parameters),
        input_matrix=B,
        input_names=("tau",),
        name="acrobot" if actuated == "elbow" else "pendubot",
    )


def joint_tracking(system: MechanicalSystem, joint: Literal["theta1", "theta2"]) -> TrackingLaw:
    """UEP law for a prescribed motion of one joint: f_t = θ_j - θ_d(t) (Eq. (76)).

    The prescribed function is ``theta_d``.
    """
    names = system.coords.names
    if joint not in names:
        raise ModelError(f"joint must be one of {names}, got {joint!r}")
    qj = system.coords.q[names.index(joint)]
    td = sp.Function("theta_d")(system.coords.t)
    return TrackingLaw(system=system, trajectory=(HolonomicConstraint(qj - td, name=f"{joint}_motion"),))


def sine_reference(amplitude: float, period: float, offset: float = 0.0):
    """θ_d(t) = offset + a sin(2π t / T) with two derivatives, as a reference callable."""
    w = 2 * np.pi / period

    def reference(t: float) -> dict:
        s, c = np.sin(w * t), np.cos(w * t)
        return {"theta_d": [offset + amplitude * s, amplitude * w * c, -amplitude * w * w * s]}

    return reference


def coupling(system: MechanicalSystem, q: np.ndarray) -> float:
    """Inertial coupling M12(q); prescribing the unactuated joint is singular where it is 0."""
    return float(system.numeric.mass_matrix(0.0, np.asarray(q, float))[0, 1])


def demo() -> DemoSpec:
    """Gallery entry: acrobot, elbow follows θ2_d(t) = 1.2 sin(2π t / 3) (collocated UEP law)."""
    s = two_link("elbow")
    law = joint_tracking(s, "theta2")
    ref = sine_reference(1.2, 3.0)
    r0 = ref(0.0)
    q0 = np.array([0.3, r0["theta_d"][0]])
    qd0 = np.array([0.0, r0["theta_d"][1]])
    l1 = DEFAULTS["l1"]
    l2 = 2 * DEFAULTS["lc2"]

    def draw(q: np.ndarray) -> list[np.ndarray]:
        a, b = q
        p1 = l1 * np.array([np.sin(a), -np.cos(a)])
        p2 = p1 + l2 * np.array([np.sin(a + b), -np.cos(a + b)])
        return [np.array([[0.0, 0.0], p1, p2])]

    return DemoSpec(
        name="acrobot",
        description="acrobot, UEP law: elbow follows θ2_d(t), shoulder swings freely",
        system=s,
        q0=q0,
        qd0=qd0,
        draw=draw,
        controller=law.controller(ref),
        reference=ref,
        extent=(-2.2, 2.2, -2.2, 2.2),
        notes={"law": law},
    )
