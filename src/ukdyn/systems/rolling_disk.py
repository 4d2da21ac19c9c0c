"""Vertical rolling disk in 3D on an inclined plane (two rolling constraints).

q = [x, y, θ, φ]: contact point on the plane, heading θ (about the plane
normal) and spin φ (about the disk axle).  The disk stays vertical and rolls
without slipping:

    g = [x' - R cos θ φ',  y' - R sin θ φ'] = 0          (Eq. (3)),

M = diag(m, m, I_d, I_a) (thin disk: I_d = m R²/4 about a diameter, I_a = m R²/2
about the axle), Q_b = [m g sin α, 0, 0, 0] for a plane inclined by α along x.
"""

from __future__ import annotations

from typing import Mapping

import numpy as np
import sympy as sp

from ..constraints import VelocityConstraint
from ..coordinates import coordinates
from ..model import MechanicalSystem
from ._spec import DemoSpec, kinetic_energy

__all__ = ["DEFAULTS", "rolling_disk", "disk_state", "demo"]

DEFAULTS: dict[str, float] = {"m": 1.0, "R": 0.3, "g": 9.81, "alpha": 0.1}


def rolling_disk(parameters: Mapping[str, float] | None = None) -> MechanicalSystem:
    """The vertical rolling disk.

    Parameters
    ----------
    parameters : mapping, optional
        ``m`` (kg), ``R`` (m), ``g`` (m/s²), ``alpha`` (rad, plane slope along x);
        default :data:`DEFAULTS`.

    Returns
    -------
    MechanicalSystem
    """
    c = coordinates("x y theta phi")
    _, _, th, _ = c.q
    xd, yd, _, phd = c.qd
    m, R, g = sp.symbols("m R g", positive=True)
    alpha = sp.Symbol("alpha", real=True)
    roll = VelocityConstraint([xd - R * sp.cos(th) * phd, yd - R * sp.sin(th) * phd], name="rolling")
    M = sp.diag(m, m, m * R**2 / 4, m * R**2 / 2)
    Q = sp.Matrix([m * g * sp.sin(alpha), 0, 0, 0])
    return MechanicalSystem(
        coords=c,
        mass_matrix=M,
        forces=Q,
        parameters=dict(DEFAULTS if parameters is None else parameters),
        constraints=(roll,),
        name="rolling disk",
    )


def disk_state(
    system: MechanicalSystem, x: float, y: float, theta: float, phi: float, omega: float, spin: float
) -> tuple[np.ndarray, np.ndarray]:
    """Consistent (q, q') from the heading rate ω = θ' and the spin rate φ'.

    Returns
    -------
    q, qd : ndarray, shape (4,)
    """
    R = float(system.parameters[system.symbol("R")])
    return (np.array([x, y, theta, phi]), np.array([R * np.cos(theta) * spin, R * np.sin(theta) * spin, omega, spin]))


def demo() -> DemoSpec:
    """Gallery entry: a spinning, turning disk rolling on a gentle slope (top view)."""
    s = rolling_disk()
    q0, qd0 = disk_state(s, 0.0, 0.0, 0.0, 0.0, 0.8, 6.0)
    p = {k.name: v for k, v in s._parameter_symbols.items()}
    R = p["R"]

    def draw(q: np.ndarray) -> list[np.ndarray]:
        x, y, th, ph = q
        e = np.array([np.cos(th), np.sin(th)])
        C = np.array([x, y])
        mark = C + R * np.cos(ph) * e  # a point of the rim, projected on the plane
        return [np.array([C - R * e, C + R * e]), np.array([C, mark])]

    def energy(t: float, q: np.ndarray, qd: np.ndarray) -> float:
        return kinetic_energy(s, t, q, qd) - p["m"] * p["g"] * np.sin(p["alpha"]) * q[0]

    return DemoSpec(
        name="rolling-disk",
        description="vertical rolling disk on an inclined plane (top view)",
        system=s,
        q0=q0,
        qd0=qd0,
        draw=draw,
        energy=energy,
    )
