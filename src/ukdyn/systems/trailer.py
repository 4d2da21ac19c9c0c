"""Differential-drive robot towing a trailer: two bodies in absolute coordinates.

q = [x1, y1, θ1, x2, y2, θ2]: axle midpoint and heading of the robot (its
centre of mass), trailer centre of mass and heading.  The trailer is hitched at
the robot's axle midpoint and its wheel axle is at distance d behind the
hitch, its centre of mass at distance c behind it.  Constraints:

* hitch (holonomic, Eq. (2)):   [x2 + c cos θ2 - x1,  y2 + c sin θ2 - y1] = 0
* no side slip of the robot wheels and of the trailer wheels (Eq. (3)):
  -sin θ1 x1' + cos θ1 y1' = 0,   -sin θ2 x2' + cos θ2 y2' - (d - c) θ2' = 0

M = diag(m1, m1, I1, m2, m2, I2), wheel torques u = [u_r, u_l] with the
unicycle's B_u (Eq. (60)) acting on the robot, viscous damping σ on both bodies.
"""

from __future__ import annotations

from typing import Mapping

import numpy as np
import sympy as sp

from ..constraints import HolonomicConstraint, VelocityConstraint
from ..coordinates import coordinates
from ..model import MechanicalSystem
from ._spec import DemoSpec

__all__ = ["DEFAULTS", "robot_with_trailer", "trailer_state", "demo"]

DEFAULTS: dict[str, float] = {
    "m1": 3.0,
    "I1": 0.0625,
    "m2": 2.0,
    "I2": 0.05,
    "c": 0.3,
    "d": 0.4,
    "L": 0.15,
    "R": 0.025,
    "sigma": 0.1,
}


def robot_with_trailer(parameters: Mapping[str, float] | None = None) -> MechanicalSystem:
    """The towing robot: 6 coordinates, 2 holonomic + 2 nonholonomic constraints, 2 inputs.

    Parameters
    ----------
    parameters : mapping, optional
        ``m1, I1, m2, I2, c, d, L, R, sigma``; default :data:`DEFAULTS`.

    Returns
    -------
    MechanicalSystem
    """
    co = coordinates("x1 y1 theta1 x2 y2 theta2")
    x1, y1, t1, x2, y2, t2 = co.q
    v = co.qd
    m1, I1, m2, I2, c, d, L, R = sp.symbols("m1 I1 m2 I2 c d L R", positive=True)
    sigma = sp.Symbol("sigma", nonnegative=True)
    hitch = HolonomicConstraint([x2 + c * sp.cos(t2) - x1, y2 + c * sp.sin(t2) - y1], name="hitch")
    slip = VelocityConstraint(
        [-sp.sin(t1) * v[0] + sp.cos(t1) * v[1], -sp.sin(t2) * v[3] + sp.cos(t2) * v[4] - (d - c) * v[5]], name="no_slip"
    )
    M = sp.diag(m1, m1, I1, m2, m2, I2)
    Q = sp.Matrix([-sigma * v[0], -sigma * v[1], 0, -sigma * v[3], -sigma * v[4], 0])
    B = sp.Matrix([[sp.cos(t1) / R, sp.cos(t1) / R], [sp.sin(t1) / R, sp.sin(t1) / R], [L / R, -L / R], [0, 0], [0, 0], [0, 0]])
    return MechanicalSystem(
        coords=co,
        mass_matrix=M,
        forces=Q,
        parameters=dict(DEFAULTS if parameters is None else parameters),
        constraints=(hitch, slip),
        input_matrix=B,
        input_names=("u_r", "u_l"),
        name="robot with trailer",
    )


def trailer_state(
    system: MechanicalSystem, x: float, y: float, theta1: float, theta2: float, v: float, omega: float
) -> tuple[np.ndarray, np.ndarray]:
    """Consistent (q, q') from the robot pose, trailer heading, robot speed v and yaw rate ω.

    The trailer's yaw rate follows from its no-slip condition:
    θ2' = v sin(θ1 - θ2) / d.

    Returns
    -------
    q, qd : ndarray, shape (6,)
    """
    p = {k.name: val for k, val in system._parameter_symbols.items()}
    c, d = p["c"], p["d"]
    e1 = np.array([np.cos(theta1), np.sin(theta1)])
    e2 = np.array([np.cos(theta2), np.sin(theta2)])
    w2 = v * np.sin(theta1 - theta2) / d
    vh = v * e1
    r2 = np.array([x, y]) - c * e2
    v2 = vh + c * w2 * np.array([np.sin(theta2), -np.cos(theta2)])
    return (np.array([x, y, theta1, r2[0], r2[1], theta2]), np.array([vh[0], vh[1], omega, v2[0], v2[1], w2]))


def demo() -> DemoSpec:
    """Gallery entry: constant unequal wheel torques, the robot turns and the trailer follows."""
    s = robot_with_trailer()
    q0, qd0 = trailer_state(s, 0.0, 0.0, 0.0, 0.3, 0.2, 0.0)
    p = {k.name: val for k, val in s._parameter_symbols.items()}

    def draw(q: np.ndarray) -> list[np.ndarray]:
        x1, y1, t1, x2, y2, t2 = q
        out = []
        for x, y, t, a, b in ((x1, y1, t1, 0.2, 0.15), (x2, y2, t2, 0.15, 0.12)):
            e, n = np.array([np.cos(t), np.sin(t)]), np.array([-np.sin(t), np.cos(t)])
            C = np.array([x, y])
            out.append(np.array([C + a * e + b * n, C + a * e - b * n, C - a * e - b * n, C - a * e + b * n, C + a * e + b * n]))
        out.append(
            np.array(
                [
                    [x1, y1],
                    [x2 + p["c"] * np.cos(t2), y2 + p["c"] * np.sin(t2)],
                    [x2 - (p["d"] - p["c"]) * np.cos(t2), y2 - (p["d"] - p["c"]) * np.sin(t2)],
                ]
            )
        )
        return out

    return DemoSpec(
        name="trailer",
        description="differential-drive robot towing a trailer (2 bodies, 4 constraints)",
        system=s,
        q0=q0,
        qd0=qd0,
        draw=draw,
        controller=lambda t, q, qd: np.array([0.010, 0.009]),
    )
