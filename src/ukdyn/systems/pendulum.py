"""Simple and double pendulum in absolute (Cartesian) coordinates.

Point masses in the vertical plane (y up), rigid massless rods as holonomic
constraints f(q) = 0 (Eq. (2)); Udwadia–Kalaba gives q'' and the rod forces
Q_c = -A_fᵀ λ_f (Eqs. (21), (26)).

* simple:  q = [x, y],            f = ½ (x² + y² - l²)
* double:  q = [x1, y1, x2, y2],  f = ½ [x1² + y1² - l1², (x2-x1)² + (y2-y1)² - l2²]
"""

from __future__ import annotations

from typing import Mapping

import numpy as np
import sympy as sp

from ..constraints import HolonomicConstraint
from ..coordinates import coordinates
from ..model import MechanicalSystem
from ._spec import DemoSpec, kinetic_energy

__all__ = [
    "SIMPLE_DEFAULTS",
    "DOUBLE_DEFAULTS",
    "simple_pendulum",
    "double_pendulum",
    "simple_pendulum_state",
    "double_pendulum_state",
    "simple_demo",
    "double_demo",
]

SIMPLE_DEFAULTS: dict[str, float] = {"m": 1.0, "l": 1.0, "g": 9.81}
DOUBLE_DEFAULTS: dict[str, float] = {"m1": 1.0, "m2": 0.7, "l1": 1.0, "l2": 0.8, "g": 9.81}


def simple_pendulum(parameters: Mapping[str, float] | None = None) -> MechanicalSystem:
    """Point-mass pendulum, q = [x, y] (Cartesian), one holonomic rod constraint.

    Parameters
    ----------
    parameters : mapping, optional
        ``m`` (kg), ``l`` (m), ``g`` (m/s²); default :data:`SIMPLE_DEFAULTS`.

    Returns
    -------
    MechanicalSystem
        M = m I₂, Q_b = [0, -m g] (Eq. (1)), f = ½(x² + y² - l²) (Eq. (2)).
    """
    c = coordinates("x y")
    x, y = c.q
    m, l, g = sp.symbols("m l g", positive=True)
    rod = HolonomicConstraint(sp.Rational(1, 2) * (x**2 + y**2 - l**2), name="rod")
    return MechanicalSystem(
        coords=c,
        mass_matrix=sp.diag(m, m),
        forces=sp.Matrix([0, -m * g]),
        parameters=dict(SIMPLE_DEFAULTS if parameters is None else parameters),
        constraints=(rod,),
        name="simple pendulum",
    )


def double_pendulum(parameters: Mapping[str, float] | None = None) -> MechanicalSystem:
    """Two point masses, q = [x1, y1, x2, y2] (Cartesian), two rod constraints.

    Parameters
    ----------
    parameters : mapping, optional
        ``m1, m2, l1, l2, g``; default :data:`DOUBLE_DEFAULTS`.

    Returns
    -------
    MechanicalSystem
    """
    c = coordinates("x1 y1 x2 y2")
    x1, y1, x2, y2 = c.q
    m1, m2, l1, l2, g = sp.symbols("m1 m2 l1 l2 g", positive=True)
    half = sp.Rational(1, 2)
    rods = HolonomicConstraint([half * (x1**2 + y1**2 - l1**2), half * ((x2 - x1) ** 2 + (y2 - y1) ** 2 - l2**2)], name="rods")
    return MechanicalSystem(
        coords=c,
        mass_matrix=sp.diag(m1, m1, m2, m2),
        forces=sp.Matrix([0, -m1 * g, 0, -m2 * g]),
        parameters=dict(DOUBLE_DEFAULTS if parameters is None else parameters),
        constraints=(rods,),
        name="double pendulum",
    )


def _p(system: MechanicalSystem, name: str) -> float:
    return float(system.parameters[system.symbol(name)])


def simple_pendulum_state(system: MechanicalSystem, theta: float, omega: float) -> tuple[np.ndarray, np.ndarray]:
    """Consistent Cartesian (q, q') from the angle θ from the downward vertical and θ'.

    Returns
    -------
    q, qd : ndarray, shape (2,)
    """
    l = _p(system, "l")
    q = np.array([l * np.sin(theta), -l * np.cos(theta)])
    qd = np.array([l * np.cos(theta), l * np.sin(theta)]) * omega
    return q, qd


def double_pendulum_state(system: MechanicalSystem, theta: np.ndarray, omega: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Consistent (q, q') from absolute rod angles θ = [θ1, θ2] (from the downward
    vertical) and rates ω = [θ1', θ2'].

    Returns
    -------
    q, qd : ndarray, shape (4,)
    """
    l1, l2 = _p(system, "l1"), _p(system, "l2")
    t1, t2 = theta
    w1, w2 = omega
    p1 = np.array([l1 * np.sin(t1), -l1 * np.cos(t1)])
    p2 = p1 + np.array([l2 * np.sin(t2), -l2 * np.cos(t2)])
    v1 = l1 * w1 * np.array([np.cos(t1), np.sin(t1)])
    v2 = v1 + l2 * w2 * np.array([np.cos(t2), np.sin(t2)])
    return np.concatenate([p1, p2]), np.concatenate([v1, v2])


def simple_demo() -> DemoSpec:
    """Gallery entry: simple pendulum released from 60° at rest."""
    s = simple_pendulum()
    q0, qd0 = simple_pendulum_state(s, np.pi / 3, 0.0)
    m, g = _p(s, "m"), _p(s, "g")
    return DemoSpec(
        name="pendulum",
        description="simple pendulum, Cartesian coordinates, one rod constraint",
        system=s,
        q0=q0,
        qd0=qd0,
        draw=lambda q: [np.array([[0.0, 0.0], [q[0], q[1]]])],
        energy=lambda t, q, qd: kinetic_energy(s, t, q, qd) + m * g * q[1],
        extent=(-1.2, 1.2, -1.2, 0.4),
    )


def double_demo() -> DemoSpec:
    """Gallery entry: double pendulum released from (90°, 135°) at rest (chaotic)."""
    s = double_pendulum()
    q0, qd0 = double_pendulum_state(s, np.array([np.pi / 2, 3 * np.pi / 4]), np.zeros(2))
    m1, m2, g = _p(s, "m1"), _p(s, "m2"), _p(s, "g")
    return DemoSpec(
        name="double-pendulum",
        description="double pendulum, Cartesian coordinates, two rod constraints",
        system=s,
        q0=q0,
        qd0=qd0,
        draw=lambda q: [np.array([[0.0, 0.0], [q[0], q[1]], [q[2], q[3]]])],
        energy=lambda t, q, qd: kinetic_energy(s, t, q, qd) + g * (m1 * q[1] + m2 * q[3]),
        extent=(-2.0, 2.0, -2.0, 1.0),
    )
