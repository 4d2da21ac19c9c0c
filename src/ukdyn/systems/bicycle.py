"""The Whipple bicycle, nonlinear, in 8 coordinates, with the benchmark parameters of
Meijaard, Papadopoulos, Ruina & Schwab (2007), Proc. R. Soc. A 463, 1955–1982.

Four rigid bodies — rear wheel R, rear frame with rider B, front frame (fork and
handlebar) H, front wheel F — on a flat ground, knife-edge wheels rolling without
slipping.  Axes as in the paper: x forward, y to the right, z down.  Coordinates

    q = [x, y, psi, phi, theta_R, pitch, delta, theta_F]

(rear contact point x, y; yaw ψ; roll φ; rear wheel angle; rear frame pitch; steer
δ about the steer axis; front wheel angle).  The rear frame is turned by ψ about
the vertical, rolled by φ about the new x axis and pitched about the rear axle; in
the upright reference configuration (q = 0) the rear frame axes are the ground
axes and the steer axis is tilted back by λ from the vertical.

Constraints (enforced by the Udwadia–Kalaba solve, Eqs. (2)–(3)):

* holonomic: the lowest point of the front wheel is on the ground, f(φ, pitch, δ) = 0
  (it fixes the pitch);
* velocity: the material contact points of both wheels have no horizontal
  velocity (4 rolling constraints; the vertical ones follow from the geometry and
  from ḟ = 0).

The kinematics (frames, points, velocities, angular velocities) are built with
``sympy.physics.mechanics`` with the speeds u = q' and no constraint inside it; the
mass matrix and the applied forces follow from the velocity Jacobians v_G = J_v q',
ω = J_ω q' of the four bodies (Lagrange's equations, M = ∂²T/∂q'²):
M = Σ m J_vᵀ J_v + J_ωᵀ I J_ω, Q_b = Σ J_vᵀ m (g − a₀) − J_ωᵀ (I ω̇₀ + Ω × I ω), where
a₀, ω̇₀ are the accelerations at q'' = 0.  M is symmetric by construction and is never
inverted; the constraints are added on the ukdyn side.  Differentiating
T = ½ q'ᵀ M q' twice instead gives the same M, far more slowly for this model.
Inputs: a lean torque on the rear frame and the steer torque between the rear
and front frames, the paper's T_φ and T_δ.

:func:`benchmark_linear_model` linearizes it with :func:`ukdyn.linearize` about the
upright straight-ahead motion at speed v with roll and steer as independent
coordinates and speeds: the 4-state model of the paper's linearized equations
M q̈ + v C1 q̇ + (g K0 + v² K2) q = f, q = (φ, δ), f = (T_φ, T_δ).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import lru_cache
from typing import Callable, cast

import numpy as np
import sympy as sp

from ..constraints import HolonomicConstraint, VelocityConstraint
from ..coordinates import coordinates
from ..errors import ParameterError
from ..model import MechanicalSystem
from .mechanics_interop import mechanics_substitution

__all__ = [
    "BENCHMARK",
    "BENCHMARK_MATRICES",
    "BENCHMARK_SPEEDS",
    "BenchmarkModel",
    "benchmark_linear_model",
    "benchmark_matrices",
    "bicycle",
    "critical_speeds",
    "eigenvalues",
    "upright_state",
]

BENCHMARK: dict[str, float] = {
    # Meijaard et al. (2007), Table 1
    "w": 1.02,
    "c": 0.08,
    "lam": np.pi / 10,
    "g": 9.81,
    "r_R": 0.3,
    "m_R": 2.0,
    "I_Rxx": 0.0603,
    "I_Ryy": 0.12,
    "x_B": 0.3,
    "z_B": -0.9,
    "m_B": 85.0,
    "I_Bxx": 9.2,
    "I_Byy": 11.0,
    "I_Bzz": 2.8,
    "I_Bxz": 2.4,
    "x_H": 0.9,
    "z_H": -0.7,
    "m_H": 4.0,
    "I_Hxx": 0.05892,
    "I_Hyy": 0.06,
    "I_Hzz": 0.00708,
    "I_Hxz": -0.00756,
    "r_F": 0.35,
    "m_F": 3.0,
    "I_Fxx": 0.1405,
    "I_Fyy": 0.28,
}
"""The benchmark parameters (SI units; the wheels are axisymmetric, I_zz = I_xx)."""

BENCHMARK_MATRICES: dict[str, np.ndarray] = {
    # Meijaard et al. (2007), the benchmark's M, C1, K0, K2 as printed (14 digits)
    "M": np.array([[80.81722, 2.31941332208709], [2.31941332208709, 0.29784188199686]]),
    "C1": np.array([[0.0, 33.86641391492494], [-0.85035641456978, 1.68540397397560]]),
    "K0": np.array([[-80.95, -2.59951685249872], [-2.59951685249872, -0.80329488458618]]),
    "K2": np.array([[0.0, 76.59734589573222], [0.0, 2.65431523794604]]),
}
"""The paper's published coefficient matrices of the linearized equations."""

BENCHMARK_SPEEDS: dict[str, float] = {"weave": 4.292382536, "capsize": 6.024262015}
"""The paper's weave and capsize speeds (m/s)."""

COORDINATES = ("x", "y", "psi", "phi", "theta_R", "pitch", "delta", "theta_F")


@lru_cache(maxsize=4)
def _derive(values: tuple[tuple[str, float], ...], symbolic: tuple[str, ...] = ()) -> tuple:
    """M, Q_b, B_u and the constraints for the given parameter values.

    The geometric and inertial values enter as numbers from the start (only g and the
    names in ``symbolic`` stay symbols): the expressions are then several times smaller,
    and so quicker to derive and compile.
    """
    import sympy.physics.mechanics as me

    qs = me.dynamicsymbols(" ".join(COORDINATES))
    x, y, psi, phi, thR, pitch, delta, thF = qs
    P = {k: (sp.Symbol(k, real=True) if k == "g" or k in symbolic else sp.Float(v)) for k, v in values}
    w, c, lam, g = P["w"], P["c"], P["lam"], P["g"]
    rR, rF = P["r_R"], P["r_F"]
    tphi, tdelta = sp.symbols("T_phi T_delta", real=True)

    N = me.ReferenceFrame("N")
    Y = N.orientnew("Y", "Axis", (psi, N.z))
    Rf = Y.orientnew("Rf", "Axis", (phi, Y.x))  # rolled frame: the rear wheel plane
    B = Rf.orientnew("B", "Axis", (pitch, Rf.y))
    es = sp.sin(lam) * B.x + sp.cos(lam) * B.z  # steer axis, pointing down-forward
    H = B.orientnew("H", "Axis", (delta, es))
    WR = Rf.orientnew("WR", "Axis", (thR, Rf.y))
    WF = H.orientnew("WF", "Axis", (thF, H.y))

    O = me.Point("O")
    O.set_vel(N, 0)
    Pr = O.locatenew("Pr", x * N.x + y * N.y)  # rear contact point
    CR = Pr.locatenew("CR", -rR * Rf.z)  # rear wheel centre
    GB = CR.locatenew("GB", P["x_B"] * B.x + (P["z_B"] + rR) * B.z)
    S = CR.locatenew("S", (w + c) * B.x + rR * B.z)  # steer axis meets the ground at q = 0
    CF = S.locatenew("CF", -c * H.x - rF * H.z)  # front wheel centre
    GH = S.locatenew("GH", (P["x_H"] - w - c) * H.x + P["z_H"] * H.z)
    a = H.y  # front axle
    down = N.z - a.dot(N.z) * a  # in the front wheel plane, towards the ground
    Pf = CF.locatenew("Pf", rF * down / sp.sqrt(1 - a.dot(N.z) ** 2))  # front contact point

    # (mass, centre, frame of ω and of the inertia, ω, inertia matrix about the centre)
    bodies = [
        (P["m_R"], CR, Rf, WR.ang_vel_in(N), sp.diag(P["I_Rxx"], P["I_Ryy"], P["I_Rxx"])),
        (
            P["m_B"],
            GB,
            B,
            B.ang_vel_in(N),
            sp.Matrix([[P["I_Bxx"], 0, P["I_Bxz"]], [0, P["I_Byy"], 0], [P["I_Bxz"], 0, P["I_Bzz"]]]),
        ),
        (
            P["m_H"],
            GH,
            H,
            H.ang_vel_in(N),
            sp.Matrix([[P["I_Hxx"], 0, P["I_Hxz"]], [0, P["I_Hyy"], 0], [P["I_Hxz"], 0, P["I_Hzz"]]]),
        ),
        (P["m_F"], CF, H, WF.ang_vel_in(N), sp.diag(P["I_Fxx"], P["I_Fyy"], P["I_Fxx"])),
    ]

    # rolling: material points of the wheels at the contacts have no horizontal velocity
    def contact_velocity(center, wheel, contact):
        return center.pos_from(O).dt(N) + wheel.ang_vel_in(N).cross(contact.pos_from(center))

    vR = contact_velocity(CR, WR, Pr)
    vF = contact_velocity(CF, WF, Pf)
    g_rows = [vR.dot(N.x), vR.dot(N.y), vF.dot(N.x), vF.dot(N.y)]
    f_row = Pf.pos_from(O).dot(N.z)
    # virtual power of the inputs: lean torque on the rear frame (about the roll axis, its
    # generalized force is on phi) and the steer torque between B and H
    power = tphi * Rf.ang_vel_in(Y).dot(Y.x) + tdelta * (H.ang_vel_in(N) - B.ang_vel_in(N)).dot(es)

    co = coordinates(" ".join(COORDINATES))
    rep = mechanics_substitution(qs, co)

    def conv(e):
        d = {k: v for k, v in rep.items() if isinstance(k, sp.Derivative)}
        o = {k: v for k, v in rep.items() if not isinstance(k, sp.Derivative)}
        return e.xreplace(d).xreplace(o)

    power = conv(power)
    f_row = conv(f_row)
    g_rows = [conv(e) for e in g_rows]
    n = len(COORDINATES)
    qd = sp.Matrix(co.qd)

    def rate(e: sp.Matrix) -> sp.Matrix:
        """d/dt of e(q, q') with q'' = 0 (e linear in q'): Σ_k ∂e/∂q_k q_k'."""
        return sum((sp.diff(e, qk) * vk for qk, vk in zip(co.q, co.qd)), sp.zeros(*e.shape))

    # Lagrange's equations by the velocity Jacobians (u = q'):  v_G = J_v q', ω = J_ω q' give
    # M = Σ m J_vᵀ J_v + J_ωᵀ I J_ω and Q_b = Σ J_vᵀ (m g − m a₀) − J_ωᵀ (I J̇_ω q' + Ω × I ω),
    # v in the yawed frame Y (a₀ = J̇_v q' + Ω_Y × v),
    # ω and I in a frame turning with Ω in which I is constant (the body's; a wheel's fork/rear frame)
    Mm = sp.zeros(n, n)
    Qb = sp.zeros(n, 1)
    gvec = sp.Matrix([0, 0, g])
    OmY = conv(Y.ang_vel_in(N).to_matrix(Y))
    for m, G, frame, om, I in bodies:
        v = conv(G.pos_from(O).dt(N).to_matrix(Y))  # in the yawed frame: shorter than in N
        w_ = conv(om.to_matrix(frame))
        Om = conv(frame.ang_vel_in(N).to_matrix(frame))  # the frame of I turns with Ω (= ω but for a wheel)
        Jv, Jw = v.jacobian(qd), w_.jacobian(qd)
        Mm += m * Jv.T * Jv + Jw.T * I * Jw
        Qb += Jv.T * (m * gvec - m * (rate(v) + OmY.cross(v))) - Jw.T * (I * rate(w_) + Om.cross(I * w_))
    Mm = sp.Matrix(n, n, lambda i, j: Mm[min(i, j), max(i, j)])  # symmetric by construction
    Bu = sp.Matrix([[sp.diff(sp.diff(power, tq), v) for tq in (tphi, tdelta)] for v in co.qd])
    return co, Mm, Qb, Bu, f_row, g_rows


def _check_parameters(p: Mapping[str, float]) -> None:
    """Collect every non-physical value (finite numbers, positive masses, radii and wheelbase,
    semidefinite inertias, steer axis tilt |λ| < π/2) and raise one ParameterError."""
    bad = [f"{k} = {v!r} is not finite" for k, v in p.items() if not np.isfinite(v)]
    bad += [
        f"{k} = {p[k]!r} must be > 0"
        for k in ("w", "r_R", "r_F", "m_R", "m_B", "m_H", "m_F")
        if np.isfinite(p[k]) and not p[k] > 0.0
    ]
    bad += [f"{k} = {p[k]!r} must be >= 0" for k in ("g", "I_Rxx", "I_Ryy", "I_Fxx", "I_Fyy") if np.isfinite(p[k]) and p[k] < 0.0]
    if np.isfinite(p["lam"]) and not abs(p["lam"]) < np.pi / 2:
        bad.append(f"lam = {p['lam']!r} must satisfy |lam| < pi/2 (steer axis tilt from the vertical, rad)")
    for b in ("B", "H"):
        xx, yy, zz, xz = (p[f"I_{b}{a}"] for a in ("xx", "yy", "zz", "xz"))
        if np.all(np.isfinite([xx, yy, zz, xz])):
            eig = np.linalg.eigvalsh(np.array([[xx, 0.0, xz], [0.0, yy, 0.0], [xz, 0.0, zz]]))
            if eig[0] < -1e-12 * max(1.0, abs(eig[-1])):
                bad.append(
                    f"inertia of {b} (I_{b}xx, I_{b}yy, I_{b}zz, I_{b}xz) is not positive semidefinite "
                    f"(eigenvalues {np.round(eig, 10).tolist()})"
                )
    if bad:
        raise ParameterError("invalid bicycle parameters: " + "; ".join(bad))


def bicycle(
    parameters: Mapping[str, float] | None = None, *, inputs: bool = True, symbolic: Sequence[str] = ()
) -> MechanicalSystem:
    """The nonlinear Whipple bicycle (module docstring).

    Parameters
    ----------
    parameters : mapping of str to float, optional
        Default :data:`BENCHMARK` (Meijaard et al. 2007, Table 1).  A partial mapping
        overrides single values.
    inputs : bool
        Include the lean and steer torques (T_phi, T_delta) as inputs B_u.
    symbolic : sequence of str
        Parameters kept as symbols (with their values in ``parameters`` of the model)
        besides g, e.g. the rider's mass and inertia, so that they can be changed
        without a new derivation (:class:`ukdyn.control.ConstrainedPlant`).  Every
        symbol makes the expressions larger.

    Returns
    -------
    MechanicalSystem
        n = 8, one holonomic and four velocity constraints.

    Raises
    ------
    ParameterError
        An unknown name, or non-physical values (all of them listed): non-finite,
        non-positive masses, radii or wheelbase, negative g or wheel inertias, a
        body inertia that is not positive semidefinite, |lam| ≥ π/2.
    """
    p = dict(BENCHMARK)
    if parameters is not None:
        unknown = sorted(set(parameters) - set(BENCHMARK))
        if unknown:
            raise ParameterError(f"unknown bicycle parameters {unknown}; known: {sorted(BENCHMARK)}")
        p.update({k: float(v) for k, v in parameters.items()})
    if isinstance(symbolic, str) or not set(symbolic) <= set(BENCHMARK):
        raise ParameterError(f"symbolic must be a sequence of parameter names from {sorted(BENCHMARK)}, got {symbolic!r}")
    _check_parameters(p)
    sym = tuple(sorted(set(symbolic) - {"g"}))
    co, Mm, Qb, Bu, f_row, g_rows = _derive(tuple(sorted(p.items())), sym)
    cons = (HolonomicConstraint([f_row], name="front_contact"), VelocityConstraint(g_rows, name="rolling"))
    return MechanicalSystem(
        coords=co,
        mass_matrix=Mm,
        forces=Qb,
        parameters={"g": p["g"], **{k: p[k] for k in sym}},
        constraints=cons,
        input_matrix=Bu if inputs else None,
        input_names=("T_phi", "T_delta") if inputs else (),
        name="Whipple bicycle",
    )


def upright_state(system: MechanicalSystem, v: float) -> tuple[np.ndarray, np.ndarray]:
    """Upright, straight-ahead motion at forward speed v: (q, q'), shape (8,) each.

    q = 0; x' = v, roll and steer rates zero, and the dependent speeds (y', ψ', θ_R',
    pitch', θ_F') solved from the velocity-level constraints (ḟ = 0, g = 0, linear in
    q'): θ_R' = −v / r_R, θ_F' = −v / r_F (axles along +y, z down), the others zero.
    """
    if not (isinstance(v, (int, float, np.floating, np.integer)) and np.isfinite(v)):
        raise ParameterError(f"forward speed v must be a finite number (m/s), got {v!r}")
    vel = cast(Callable, system.numeric.velocity_residual)  # the bicycle has rolling constraints
    q = np.zeros(8)
    G = np.column_stack([vel(0.0, q, e) for e in np.eye(8)])  # the residual is G(q) q'
    ind, dep = [0, 3, 6], [1, 2, 4, 5, 7]
    qd = np.zeros(8)
    qd[0] = v
    qd[dep] = np.linalg.solve(G[:, dep], -G[:, ind] @ qd[ind])
    return q, qd


@dataclass(frozen=True, eq=False)
class BenchmarkModel:
    """The 4-state lean/steer model x = (φ, δ, φ', δ') at one speed.

    Attributes
    ----------
    v : float
    A : ndarray, shape (4, 4)
    B : ndarray, shape (4, 2)
        Input columns of the lean and steer torques.
    eigenvalues : ndarray, shape (4,)
    """

    v: float
    A: np.ndarray
    B: np.ndarray
    eigenvalues: np.ndarray


def benchmark_linear_model(system: MechanicalSystem, v: float, *, method: str = "auto") -> BenchmarkModel:
    """:func:`ukdyn.linearize` of the bicycle about upright straight-ahead motion at speed v,
    with roll and steer as the independent coordinates and speeds."""
    from ..linearization import linearize

    q, qd = upright_state(system, v)
    lin = linearize(system, q, qd, independent_coordinates=("phi", "delta"), independent_speeds=("phi", "delta"), method=method)  # type: ignore[arg-type]
    return BenchmarkModel(v=float(v), A=lin.A_min, B=lin.B_min, eigenvalues=lin.eigenvalues)  # type: ignore[arg-type]


def benchmark_matrices(system: MechanicalSystem, *, speeds: tuple[float, float] = (0.0, 1.0)) -> dict[str, np.ndarray]:
    """M, C1, K0, K2 of the paper's linearized equations, recovered from the ukdyn linearization.

    With the torques as inputs, B = [0; M⁻¹], and the lower blocks of A are
    −M⁻¹(g K0 + v² K2) and −v M⁻¹ C1; two speeds separate K0 from K2.
    """
    g = float(system.parameters[system.symbol("g")])
    m0, m1 = (benchmark_linear_model(system, v) for v in speeds)
    Mb = np.linalg.inv(m0.B[2:])  # 2x2 numeric inverse of the input block
    v0, v1 = speeds
    S0, S1 = -Mb @ m0.A[2:, :2], -Mb @ m1.A[2:, :2]  # g K0 + v² K2
    K2 = (S1 - S0) / (v1**2 - v0**2)
    K0 = (S0 - v0**2 * K2) / g
    C1 = -Mb @ m1.A[2:, 2:] / v1
    return {"M": Mb, "C1": C1, "K0": K0, "K2": K2}


def eigenvalues(system: MechanicalSystem, speeds: np.ndarray) -> np.ndarray:
    """Eigenvalues of the lean/steer model at each speed, shape (len(speeds), 4)."""
    return np.array([benchmark_linear_model(system, float(v)).eigenvalues for v in np.atleast_1d(speeds)])


def critical_speeds(system: MechanicalSystem, *, xtol: float = 1e-12) -> dict[str, float]:
    """Weave and capsize speeds: where the largest real part of the eigenvalues crosses
    zero, below and above the self-stable range (brentq on [3, 5] and [5, 8] m/s)."""
    from scipy.optimize import brentq

    def growth(v: float) -> float:
        return float(np.max(benchmark_linear_model(system, v).eigenvalues.real))

    return {"weave": brentq(growth, 3.0, 5.0, xtol=xtol), "capsize": brentq(growth, 5.0, 8.0, xtol=xtol)}
