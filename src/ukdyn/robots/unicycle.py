"""The unicycle-like mobile robot of Section 3, built only from the public API.

q = [x, y, θ] (Eq. (41)); M and Q_σ of Eq. (43); pure rolling g_r of Eq. (47);
inputs u = [u1, u2] (right and left wheel torques) with B_u of Eq. (60).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property, lru_cache
from typing import Mapping

import sympy as sp

from ..constraints import HolonomicConstraint, VelocityConstraint
from ..coordinates import coordinates
from ..errors import ParameterError
from ..inverse import TrackingLaw
from ..model import MechanicalSystem
from ..planning import Plan
from ..symbolic import simplify_matrix
from ..underactuation import ratio_constraint
from ..validation import refuses_text

__all__ = ["TABLE1", "unicycle", "UnicycleTracking", "unicycle_tracking"]

TABLE1: dict[str, float] = {"L": 0.15, "H": 0.25, "R": 0.025, "m": 3.0, "I_zz": 0.0625, "sigma": 0.1}
"""Table 1: half axle track L (m), half chassis width H (m), wheel radius R (m),
mass m (kg), moment of inertia I_zz (kg m²), viscous damping σ (kg/s).
H does not enter the dynamics."""


@refuses_text(keyed=("parameters",))
def unicycle(parameters: Mapping[str, float] | None = None) -> MechanicalSystem:
    """The unicycle robot with pure rolling and two wheel torques.

    Parameters
    ----------
    parameters : mapping, optional
        Values for ``L, R, m, I_zz, sigma`` (and optionally ``H``); defaults to
        :data:`TABLE1`.  Unknown names are rejected.

    Returns
    -------
    MechanicalSystem
        M (Eq. 43), Q_σ (Eq. 43), rolling constraint g_r (Eq. 47), B_u (Eq. 60).
    """
    c = coordinates("x y theta")
    x, y, th = c.q
    xd, yd, thd = c.qd
    L, R, m, Izz, sigma = sp.symbols("L R m I_zz sigma", positive=True)
    M = sp.diag(m, m, Izz)  # Eq. (43)
    Q_sigma = sp.Matrix([-sigma * xd, -sigma * yd, 0])  # Eq. (43)
    g_r = VelocityConstraint(-sp.sin(th) * xd + sp.cos(th) * yd, name="rolling")  # Eq. (47)
    B_u = sp.Matrix([[sp.cos(th) / R, sp.cos(th) / R], [sp.sin(th) / R, sp.sin(th) / R], [L / R, -L / R]])  # Eq. (60)
    p = dict(TABLE1 if parameters is None else parameters)
    p.pop("H", None)  # geometric only: not in the dynamics
    bad = [
        f"{k} = {v!r} (must be > 0)"
        for k, v in p.items()
        if k in ("L", "R", "m", "I_zz") and not (isinstance(v, (int, float)) and v > 0)
    ]
    if "sigma" in p and not (isinstance(p["sigma"], (int, float)) and p["sigma"] >= 0):
        bad.append(f"sigma = {p['sigma']!r} (must be >= 0: a negative damping feeds energy in)")
    if bad:
        raise ParameterError("invalid unicycle parameters: " + "; ".join(bad))
    return MechanicalSystem(
        coords=c,
        mass_matrix=M,
        forces=Q_sigma,
        parameters=p,
        constraints=(g_r,),
        input_matrix=B_u,
        input_names=("u1", "u2"),
        name="unicycle",
    )


@refuses_text()
@dataclass(frozen=True, eq=False)
class UnicycleTracking:
    """The paper's tracking problem: x and θ prescribed (Eq. (77)).

    Attributes
    ----------
    system : MechanicalSystem
    law : TrackingLaw
        UEP + Udwadia–Kalaba law; its closed forms are Eqs. (51), (69), (72),
        (75), (79)–(81), (87).
    """

    system: MechanicalSystem
    law: TrackingLaw

    @cached_property
    def plant(self) -> MechanicalSystem:
        """M q'' = Q_σ + Q_r + Q_u with the rolling force Q_r in closed form (Eqs. (51), (58)).

        ``system.eliminate_constraints(on_manifold=True)``, derived once and cached.
        """
        return self.system.eliminate_constraints(on_manifold=True)

    @cached_property
    def B_vu(self) -> sp.Matrix:
        """Change of inputs v = B_vu u, Eqs. (61)–(62)."""
        return sp.Matrix([[1, 1], [1, -1]])

    @cached_property
    def B_v(self) -> sp.Matrix:
        """B_v = B_u B_vu⁻¹, Eq. (64)."""
        return simplify_matrix(self.system.input_matrix * self.B_vu.inv())

    @cached_property
    def ratio_form(self) -> sp.Matrix:
        """UEP constraint by the ratio of Eq. (68); Eq. (70) once expanded."""
        s = self.system
        h = ratio_constraint(s.mass_matrix, self.law.total_force, self.B_v, s.coords, rows=(0, 1), column=0)
        return h.exprs

    @cached_property
    def v_inputs(self) -> sp.Matrix:
        """v_t = B_vu u_t: longitudinal force v1 and moment v2, Eqs. (85)–(86)."""
        return simplify_matrix(self.B_vu * self.law.inputs)

    def closed_forms(self) -> dict[str, sp.Basic]:
        """Every derived closed form, keyed by the paper's equation label."""
        out = self.law.closed_forms()
        out["B_v (64)"] = self.B_v
        out["h_t ratio form (70)"] = self.ratio_form
        Qt = self.law.control_force
        out["a_1t, a_2t (83)"] = sp.Matrix([Qt[0], Qt[2]])
        out["v_t (85)"] = self.v_inputs
        return out

    def controller(self, plan: Plan):
        """Tracking law of Eq. (88) for a plan, as ``u = law(t, q, qd)``."""
        return self.law.controller(plan.reference)


@refuses_text(keyed=("parameters",))
def unicycle_tracking(parameters: Mapping[str, float] | None = None, *, null_space: sp.Matrix | None = None) -> UnicycleTracking:
    """Build the paper's tracking law for the unicycle (Section 3.5).

    The prescribed functions are ``xi(t)`` and ``phi(t)``: f_t = [x - ξ, θ - φ]
    (Eq. (77)); feed them from a :class:`ukdyn.Plan`.  Models are immutable, so
    the result is cached per parameter set (the symbolic derivation runs once).

    Parameters
    ----------
    parameters : mapping of str to float, optional
        Model parameters by name (default Table 1, SI units).
    null_space : sympy.Matrix, shape (3, 1), optional
        A basis of ker(B_uᵀ) for the UEP constraint instead of the default
        [-tan θ, 1, 0]ᵀ of Eq. (72) (e.g. [-sin θ, cos θ, 0]ᵀ, regular everywhere).
    """
    key = tuple(sorted((TABLE1 if parameters is None else dict(parameters)).items()))
    if null_space is None:
        return _cached_tracking(key)
    return _build_tracking(dict(key), null_space)


@lru_cache(maxsize=16)
def _cached_tracking(key: tuple[tuple[str, float], ...]) -> UnicycleTracking:
    return _build_tracking(dict(key), None)


def _build_tracking(parameters: Mapping[str, float], null_space: sp.Matrix | None) -> UnicycleTracking:
    s = unicycle(parameters)
    x, _, th = s.coords.q
    t = s.coords.t
    xi, phi = sp.Function("xi")(t), sp.Function("phi")(t)
    traj = HolonomicConstraint([x - xi, th - phi], name="trajectory")  # Eq. (77)
    return UnicycleTracking(system=s, law=TrackingLaw(system=s, trajectory=(traj,), null_space=null_space))
