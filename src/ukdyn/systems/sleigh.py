"""Chaplygin sleigh: a rigid body on a plane with a knife edge behind its centre of mass.

q = [x, y, θ]: centre of mass G and heading.  The knife edge at P = G - a e(θ),
e = [cos θ, sin θ], cannot slide sideways (a nonholonomic velocity constraint,
Eq. (3)):

    g = -sin θ x' + cos θ y' - a θ' = 0,

with M = diag(m, m, I_G) and no applied force.  The constraint force is a lateral
force at P: Q_c = F [-sin θ, cos θ, -a]ᵀ (Eq. (26)); it does no work, so the
kinetic energy is conserved.
"""

from __future__ import annotations

from typing import Mapping

import numpy as np
import sympy as sp

from ..constraints import VelocityConstraint
from ..coordinates import coordinates
from ..model import MechanicalSystem
from ._spec import DemoSpec, kinetic_energy

__all__ = ["DEFAULTS", "chaplygin_sleigh", "sleigh_state", "demo"]

DEFAULTS: dict[str, float] = {"m": 2.0, "I_G": 0.05, "a": 0.3}


def chaplygin_sleigh(parameters: Mapping[str, float] | None = None) -> MechanicalSystem:
    """The Chaplygin sleigh with its knife-edge constraint.

    Parameters
    ----------
    parameters : mapping, optional
        ``m`` (kg), ``I_G`` (kg m²), ``a`` (m, distance from G back to the edge);
        default :data:`DEFAULTS`.

    Returns
    -------
    MechanicalSystem
    """
    c = coordinates("x y theta")
    _, _, th = c.q
    xd, yd, thd = c.qd
    m, I, a = sp.symbols("m I_G a", positive=True)
    g = VelocityConstraint(-sp.sin(th) * xd + sp.cos(th) * yd - a * thd, name="knife")
    return MechanicalSystem(
        coords=c,
        mass_matrix=sp.diag(m, m, I),
        forces=sp.zeros(3, 1),
        parameters=dict(DEFAULTS if parameters is None else parameters),
        constraints=(g,),
        name="Chaplygin sleigh",
    )


def sleigh_state(
    system: MechanicalSystem, x: float, y: float, theta: float, v: float, omega: float
) -> tuple[np.ndarray, np.ndarray]:
    """Consistent (q, q') from the forward speed v of G and the yaw rate ω.

    The lateral speed of G is then a ω (the edge does not slide).

    Returns
    -------
    q, qd : ndarray, shape (3,)
    """
    a = float(system.parameters[system.symbol("a")])
    e = np.array([np.cos(theta), np.sin(theta)])
    n = np.array([-np.sin(theta), np.cos(theta)])
    vG = v * e + a * omega * n
    return np.array([x, y, theta]), np.array([vG[0], vG[1], omega])


def demo() -> DemoSpec:
    """Gallery entry: the sleigh launched with forward speed and yaw; it settles on a line."""
    s = chaplygin_sleigh()
    q0, qd0 = sleigh_state(s, 0.0, 0.0, 0.0, 0.5, 3.0)
    a = float(s.parameters[s.symbol("a")])

    def draw(q: np.ndarray) -> list[np.ndarray]:
        x, y, th = q
        e, n = np.array([np.cos(th), np.sin(th)]), np.array([-np.sin(th), np.cos(th)])
        G = np.array([x, y])
        body = np.array(
            [
                G + 0.15 * e + 0.08 * n,
                G + 0.15 * e - 0.08 * n,
                G - (a + 0.05) * e - 0.08 * n,
                G - (a + 0.05) * e + 0.08 * n,
                G + 0.15 * e + 0.08 * n,
            ]
        )
        P = G - a * e
        return [body, np.array([P - 0.06 * e, P + 0.06 * e])]

    return DemoSpec(
        name="sleigh",
        description="Chaplygin sleigh, knife edge behind the centre of mass",
        system=s,
        q0=q0,
        qd0=qd0,
        draw=draw,
        energy=lambda t, q, qd: kinetic_energy(s, t, q, qd),
    )
