"""Tracking formulations for the unicycle: the paper's (Eq. (77)) and a regular one.

Paper's formulation
-------------------
f_t = [x − ξ(t), θ − φ(t)] with the UEP constraint written with
N_u = [−tan θ, 1, 0]ᵀ (Eq. (72)): A_t of Eq. (79) has the row [−m tan θ, m, 0],
singular at cos θ = 0, and y is never fed back.

Regular formulation
-------------------
With pure rolling the unicycle is differentially flat in p = (x, y).  With the
robot's own tangent t_θ = [cos θ, sin θ] and the reference normal
n_φ = [−sin φ, cos φ], the virtual constraints are

    f_1 = t_θᵀ (p − r)                                    (tangential error)
    f_2 = θ − φ(t) + atan(κ d · n_φᵀ (p − r))             (heading, corrected by the lateral error)

stabilized by Baumgarte (``stabilized_constraint``), together with the UEP constraint
written with the bounded basis N_u = [−sin θ, cos θ, 0]ᵀ.  The rows of A_t are
[−m sin θ, m cos θ, 0], [cos θ, sin θ, e_n], [∂f_2/∂x, ∂f_2/∂y, 1]: the first two
are orthogonal for every θ and the third carries θ, so A_t is regular
everywhere.  On f_2 = 0 the lateral error obeys ė_n ≈ −|v| κ e_n (d = sign of
the planned longitudinal speed), so y is tracked as well as x.
"""

from __future__ import annotations

import math
from typing import Mapping, Sequence, cast

import numpy as np
import sympy as sp

from ..constraints import HolonomicConstraint
from ..inverse import TrackingLaw
from ..planning import Plan
from ..control.errors import GainDesignError
from ..control.stabilized import check_second_order_gains, stabilized_constraint
from .unicycle import unicycle
from ..validation import refuses_text

__all__ = ["paper_law", "regular_law", "travel_direction"]


@refuses_text()
def travel_direction(plan: Plan) -> int:
    """d = sign of the planned longitudinal speed t_φᵀ ṙ at t0 (+1 forward, −1 backward).

    Parameters
    ----------
    plan : Plan
        The planned motion, read at ``plan.t0``.
    """
    r = plan.reference(plan.t0)
    phi = r["phi"][0]
    v = math.cos(phi) * r["xi"][1] + math.sin(phi) * r["eta"][1]
    if v == 0.0:
        r = plan.reference(plan.t0 + 1e-6)
        v = math.cos(r["phi"][0]) * r["xi"][1] + math.sin(r["phi"][0]) * r["eta"][1]
    return 1 if v >= 0 else -1


@refuses_text(text=("omega", "zeta"), keyed=("parameters",))
def paper_law(
    parameters: Mapping[str, float] | None = None,
    *,
    omega: float | Sequence[float] | None = None,
    zeta: float | Sequence[float] = 1.0,
) -> TrackingLaw:
    """The paper's law, f_t = [x − ξ, θ − φ] (Eq. (77)), optionally Baumgarte-stabilized.

    Parameters
    ----------
    parameters : mapping, optional
        Model parameters (default Table 1).
    omega : float or sequence of float, optional
        If given, the constraints are stabilized with ω (rad/s) and ζ; the
        singularity of Eq. (79) at cos θ = 0 remains.
    zeta : float or sequence of float
        Damping ratio ζ of the stabilized error dynamics (dimensionless, one per
        constraint row or one for all); checked even when ``omega`` is None.
    """
    s = unicycle(parameters)
    x, _, th = s.coords.q
    t = s.coords.t
    xi, phi = sp.Function("xi")(t), sp.Function("phi")(t)
    f = HolonomicConstraint([x - xi, th - phi], name="trajectory")
    if omega is not None:
        f = stabilized_constraint(f, s.coords, omega=omega, zeta=zeta)
    else:  # zeta unused, still checked: no silently ignored bad value
        check_second_order_gains(1.0, zeta, 1 if np.ndim(zeta) == 0 else len(cast(Sequence[float], zeta)))
    return TrackingLaw(system=s, trajectory=(f,))


@refuses_text(text=("omega", "zeta"), keyed=("parameters",))
def regular_law(
    parameters: Mapping[str, float] | None = None,
    *,
    direction: int = 1,
    omega: float | Sequence[float] = 40.0,
    zeta: float | Sequence[float] = 1.0,
    kappa: float = 8.0,
    max_heading_correction: float | None = None,
    tangent_blend: float = 1.0,
) -> TrackingLaw:
    """The regular tangential/heading formulation (module docstring), stabilized; see :func:`_regular_law`.

    The derivation depends only on the arguments, so it is done once per distinct set (the law is frozen).

    Parameters
    ----------
    parameters : mapping, optional
        Model parameters (default Table 1).
    direction : {+1, −1}
        Sign of the planned longitudinal speed (:func:`travel_direction`).
    omega : float or (float, float)
        Natural frequency (rad/s) of the constraint errors (tangential, heading).
    zeta : float or (float, float)
        Damping ratio (dimensionless).
    kappa : float
        Lateral gain κ (1/m): heading correction atan(κ e_n).
    max_heading_correction : float, optional
        Bound c (rad, 0 < c < π/2) of the heading correction (default π/2).
    tangent_blend : float
        λ ∈ [0, 1] (dimensionless): the tangential error is measured along
        t_ψ, ψ = φ + λ (θ − φ); 1 (default) is the robot's tangent t_θ, 0 the
        reference tangent t_φ (see :func:`_regular_law`).
    """
    _check_tangent_blend(tangent_blend)  # before the cache: True == 1.0 would find the λ = 1 law
    key = (
        None if parameters is None else tuple(sorted(dict(parameters).items())),
        direction,
        tuple(omega) if isinstance(omega, (list, tuple)) else omega,
        tuple(zeta) if isinstance(zeta, (list, tuple)) else zeta,
        kappa,
        max_heading_correction,
        tangent_blend,
    )

    def build() -> TrackingLaw:
        return _regular_law(
            parameters,
            direction=direction,
            omega=omega,
            zeta=zeta,
            kappa=kappa,
            max_heading_correction=max_heading_correction,
            tangent_blend=tangent_blend,
        )

    try:
        hash(key)
    except TypeError:  # unhashable options: built every time, not cached
        return build()
    law = _LAWS.get(key)
    if law is None:
        law = _LAWS[key] = build()
    return law


_LAWS: dict = {}


def _check_tangent_blend(lam: object) -> float:
    """λ of the tangential error, checked: a number in [0, 1] (not a bool)."""
    if isinstance(lam, bool) or not isinstance(lam, (int, float)) or not 0.0 <= lam <= 1.0:
        raise GainDesignError(f"tangent_blend must be in [0, 1] (1: robot's tangent, 0: reference tangent), got {lam!r}")
    return float(lam)


def _regular_law(
    parameters: Mapping[str, float] | None = None,
    *,
    direction: int = 1,
    omega: float | Sequence[float] = 40.0,
    zeta: float | Sequence[float] = 1.0,
    kappa: float = 8.0,
    max_heading_correction: float | None = None,
    tangent_blend: float = 1.0,
) -> TrackingLaw:
    """The regular tangential/heading formulation (module docstring), stabilized.

    Parameters
    ----------
    parameters : mapping, optional
        Model parameters (default Table 1).
    direction : {+1, −1}
        Sign of the planned longitudinal speed (:func:`travel_direction`).
    omega : float or (float, float)
        Natural frequency (rad/s) of the constraint errors (tangential, heading).
    zeta : float or (float, float)
        Damping ratio.
    kappa : float
        Lateral gain κ (1/m): heading correction atan(κ e_n); the lateral
        error decays at the rate |v| κ.
    max_heading_correction : float, optional
        Bound c (rad, 0 < c < π/2) of the heading correction, which becomes
        (2c/π) atan(π κ e_n / (2c)): the same slope κ at e_n = 0, at most c
        for large lateral offsets (limits the torque of the initial transient
        when κ is high).  Default: atan(κ e_n), bounded by π/2.
    tangent_blend : float
        λ ∈ [0, 1] (dimensionless) of the tangential error f_1 = t_ψᵀ (p − r),
        ψ = φ + λ (θ − φ).  λ = 1 (default, the module docstring's t_θ): on
        f = 0 the robot sits ahead of r by e_n tan γ (γ the heading
        correction), and the lateral error decays at |v| κ / (1 + 2 κ² e_n²)
        for the atan correction: a large offset is corrected at most at
        ≈ |v|/(2√2) (m/s), whatever κ.  λ = 0 (t_φ, the along-track error):
        f_1 = 0 keeps the robot abreast of r, it drives at |v| / cos γ and
        e_n decays at |v| tan γ = |v| κ e_n for any offset (bounded by
        |v| tan c).  A_t stays regular while |(1 − λ)(θ − φ)| < π/2 (the
        first two rows' determinant is m cos((1 − λ)(θ − φ))): λ < 1 needs
        a bounded heading error, so it suits a bounded correction c.

    Returns
    -------
    TrackingLaw
        Its reference signals are ``xi, eta, phi`` and their first two derivatives.

    Raises
    ------
    GainDesignError
        For ω, ζ, κ ≤ 0, a direction other than ±1 or λ outside [0, 1].
    """
    if direction not in (1, -1):
        raise GainDesignError(f"direction must be +1 or -1, got {direction!r}")
    if isinstance(kappa, bool) or not isinstance(kappa, (int, float)) or not (math.isfinite(kappa) and kappa > 0):
        raise GainDesignError(
            f"kappa must be finite and > 0 (a negative lateral gain makes ė_n = +|v|κ e_n unstable), got {kappa}"
        )
    c = max_heading_correction
    if c is not None and not (isinstance(c, (int, float)) and 0 < c < math.pi / 2):
        raise GainDesignError(f"max_heading_correction must be in (0, π/2) rad, got {c!r}")
    lam = _check_tangent_blend(tangent_blend)
    s = unicycle(parameters)
    x, y, th = s.coords.q
    t = s.coords.t
    xi, eta, phi = (sp.Function(nm)(t) for nm in ("xi", "eta", "phi"))
    if lam == 1.0:  # the robot's tangent t_θ (the same expression as before the option)
        e_t = sp.cos(th) * (x - xi) + sp.sin(th) * (y - eta)
    else:
        psi = phi + sp.Float(lam) * (th - phi) if lam else phi
        e_t = sp.cos(psi) * (x - xi) + sp.sin(psi) * (y - eta)
    e_n = -sp.sin(phi) * (x - xi) + sp.cos(phi) * (y - eta)
    if c is None:
        correction = sp.atan(sp.Float(kappa * direction) * e_n)
    else:
        a = 2.0 * c / math.pi
        correction = sp.Float(a) * sp.atan(sp.Float(kappa * direction / a) * e_n)
    f = HolonomicConstraint([e_t, th - phi + correction], name="regular")
    stab = stabilized_constraint(f, s.coords, omega=omega, zeta=zeta)
    N = sp.Matrix([-sp.sin(th), sp.cos(th), 0])
    return TrackingLaw(system=s, trajectory=(stab,), null_space=N)
