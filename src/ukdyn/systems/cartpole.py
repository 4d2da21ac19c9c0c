"""Cart-pole: one input (the cart force), two degrees of freedom.

q = [x, θ], θ the pole angle from the downward vertical, point mass m at the
pole tip (length l), cart mass m_c:

    M = [[m_c + m, m l cos θ], [m l cos θ, m l²]],   Q_b = [m l θ'² sin θ - c_x x', -m g l sin θ]

and B_u = [1, 0]ᵀ (Eq. (29)), so N_u = [0, 1]ᵀ (Eq. (30)) and the UEP constraint
(Eq. (35)) is the pole equation m l cos θ x'' + m l² θ'' + m g l sin θ = 0.
Prescribing θ = θ_d(t) (Eq. (76)) leaves x free: the UEP fixes x'' and the cart
force follows from B_u u = Q_t (Eq. (84)).  It is singular where cos θ = 0
(the cart cannot accelerate a horizontal pole).
"""

from __future__ import annotations

from typing import Mapping

import numpy as np
import sympy as sp

from ..constraints import HolonomicConstraint
from ..coordinates import coordinates
from ..inverse import TrackingLaw
from ..model import MechanicalSystem
from ._spec import DemoSpec

__all__ = ["DEFAULTS", "cartpole", "pole_tracking", "cart_and_pole_tracking", "cart_and_pole_report", "swing_reference", "demo"]

DEFAULTS: dict[str, float] = {"m_c": 1.0, "m": 0.3, "l": 0.6, "g": 9.81, "c_x": 0.0}


def cartpole(parameters: Mapping[str, float] | None = None) -> MechanicalSystem:
    """The cart-pole in minimal coordinates q = [x, θ] with the cart force as input.

    Parameters
    ----------
    parameters : mapping, optional
        ``m_c, m, l, g, c_x`` (cart viscous damping, kg/s); default :data:`DEFAULTS`.

    Returns
    -------
    MechanicalSystem
    """
    c = coordinates("x theta")
    _, th = c.q
    xd, thd = c.qd
    mc, m, l, g = sp.symbols("m_c m l g", positive=True)
    cx = sp.Symbol("c_x", nonnegative=True)
    M = sp.Matrix([[mc + m, m * l * sp.cos(th)], [m * l * sp.cos(th), m * l**2]])
    Q = sp.Matrix([m * l * thd**2 * sp.sin(th) - cx * xd, -m * g * l * sp.sin(th)])
    return MechanicalSystem(
        coords=c,
        mass_matrix=M,
        forces=Q,
        parameters=dict(DEFAULTS if parameters is None else parameters),
        input_matrix=sp.Matrix([1, 0]),
        input_names=("F",),
        name="cart-pole",
    )


def pole_tracking(system: MechanicalSystem | None = None) -> TrackingLaw:
    """UEP law that makes the pole follow θ_d(t): f_t = θ - θ_d(t) (Eq. (76)).

    The prescribed function is ``theta_d``; feed it ``{"theta_d": [θ_d, θ_d', θ_d'']}``.
    """
    s = cartpole() if system is None else system
    th = s.coords.q[1]
    td = sp.Function("theta_d")(s.coords.t)
    return TrackingLaw(system=s, trajectory=(HolonomicConstraint(th - td, name="pole"),))


def cart_and_pole_tracking(system: MechanicalSystem | None = None) -> TrackingLaw:
    """Over-prescribed motion: x = x_d(t) and θ = θ_d(t) with one input.

    3 constraint rows on 2 coordinates: :class:`~ukdyn.TrackingLaw` rejects it
    with :class:`~ukdyn.errors.UnrealizableTrajectoryError`; the residual of the
    required force is given by :func:`cart_and_pole_report`.
    """
    s = cartpole() if system is None else system
    x, th = s.coords.q
    t = s.coords.t
    traj = HolonomicConstraint([x - sp.Function("x_d")(t), th - sp.Function("theta_d")(t)], name="motion")
    return TrackingLaw(system=s, trajectory=(traj,))


def cart_and_pole_report(reference, t, system: MechanicalSystem | None = None, *, rtol: float = 1e-8):
    """Realizability of x = x_d(t), θ = θ_d(t) (both prescribed) with the single cart force.

    Returns
    -------
    ukdyn.feasibility.FeasibilityReport
        Residual ||B_u u - Q_t|| with Q_t = M q_d'' - Q_b: the pole torque the
        motion needs and no actuator provides.
    """
    from ..feasibility import prescribed_motion_report

    s = cartpole() if system is None else system
    t = np.atleast_1d(np.asarray(t, dtype=float))
    r = [reference(ti) for ti in t]
    q = np.array([[ri["x_d"][0], ri["theta_d"][0]] for ri in r])
    qd = np.array([[ri["x_d"][1], ri["theta_d"][1]] for ri in r])
    qdd = np.array([[ri["x_d"][2], ri["theta_d"][2]] for ri in r])
    return prescribed_motion_report(s, t, q, qd, qdd, rtol=rtol)


def swing_reference(amplitude: float = 0.6, period: float = 2.0, *, x_amplitude: float = 0.0):
    """θ_d(t) = a sin(2π t / T) (and x_d(t) = b sin(2π t / T)) with two derivatives.

    Returns
    -------
    callable ``t -> {"theta_d": [..], "x_d": [..]}``
    """
    w = 2 * np.pi / period

    def reference(t: float) -> dict:
        s, c = np.sin(w * t), np.cos(w * t)
        return {
            "theta_d": [amplitude * s, amplitude * w * c, -amplitude * w * w * s],
            "x_d": [x_amplitude * s, x_amplitude * w * c, -x_amplitude * w * w * s],
        }

    return reference


def demo() -> DemoSpec:
    """Gallery entry: the pole swings ±0.6 rad with a 2 s period, cart force by UEP."""
    law = pole_tracking()
    s = law.system
    ref = swing_reference()
    r0 = ref(0.0)
    q0 = np.array([0.0, r0["theta_d"][0]])
    qd0 = np.array([0.0, r0["theta_d"][1]])
    l = float(s.parameters[s.symbol("l")])

    def draw(q: np.ndarray) -> list[np.ndarray]:
        x, th = q
        cart = np.array([[x - 0.2, -0.1], [x + 0.2, -0.1], [x + 0.2, 0.1], [x - 0.2, 0.1], [x - 0.2, -0.1]])
        return [cart, np.array([[x, 0.0], [x + l * np.sin(th), -l * np.cos(th)]])]

    return DemoSpec(
        name="cartpole",
        description="cart-pole, UEP inverse dynamics: pole follows θ_d(t)",
        system=s,
        q0=q0,
        qd0=qd0,
        draw=draw,
        controller=law.controller(ref),
        reference=ref,
        notes={"law": law},
    )
