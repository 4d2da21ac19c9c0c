"""Stabilized virtual constraints inside the Udwadia–Kalaba framework.

The paper's virtual constraints f(q, t) = 0 (Eq. (76)) enter the UK solve as
f̈ = 0 (Eqs. (13)–(14)): exact on a perfect model, neutral to any error.
Replacing them by the acceleration constraints (Baumgarte)

    h = f̈ + 2 ζ ω ḟ + ω² f = 0                       (holonomic f)
    h = ġ + 2 ζ ω g = 0                               (velocity-level g)

keeps A_t unchanged (the rows f_q, resp. g_q') and adds the feedback terms to
b_t, so the UK force of Eq. (81) drives each constraint error like a damped
oscillator of natural frequency ω and damping ζ.  On the reference the
feedback terms vanish and the law is the paper's feedforward.
"""

from __future__ import annotations

import warnings
from typing import Sequence

import numpy as np
import sympy as sp

from ..constraints import AccelerationConstraint, Constraint
from ..coordinates import Coordinates
from ..errors import TextNotAllowedError
from ..expressions import refuse_text
from .errors import GainDesignError
from ..validation import refuses_text

__all__ = ["stabilized_constraint", "check_second_order_gains"]


@refuses_text(text=("omega", "zeta"))  # refused below with a GainDesignError
def check_second_order_gains(
    omega: float | Sequence[float], zeta: float | Sequence[float], size: int
) -> tuple[np.ndarray, np.ndarray]:
    """Validate natural frequencies ω > 0 and damping ζ > 0, broadcast to ``size``.

    Parameters
    ----------
    omega : float or sequence of float
        Natural frequencies ω (rad/s), one or one per row.
    zeta : float or sequence of float
        Damping ratios ζ (dimensionless), one or one per row.
    size : int
        Number of constraint rows to broadcast to.

    Returns
    -------
    omega, zeta : ndarray, shape (size,)

    Raises
    ------
    GainDesignError
        For ω ≤ 0 or ζ ≤ 0 (poles -ζω ± ω√(ζ²-1) on or right of the imaginary
        axis), non-finite values or a wrong length.
    """
    for nm, v in (("omega", omega), ("zeta", zeta)):
        try:
            refuse_text(v, nm)
        except TextNotAllowedError:
            raise GainDesignError(f"{nm} must be a number or a sequence of numbers, got {str(v)[:60]!r}") from None
        try:
            np.asarray(v, dtype=float)
        except (TypeError, ValueError):
            raise GainDesignError(f"{nm} must be a number or a sequence of numbers, got {str(v)[:60]!r}") from None
    w = np.broadcast_to(np.asarray(omega, dtype=float), (size,)) if np.ndim(omega) == 0 else np.asarray(omega, float)
    z = np.broadcast_to(np.asarray(zeta, dtype=float), (size,)) if np.ndim(zeta) == 0 else np.asarray(zeta, float)
    problems = []
    for nm, arr in (("omega", w), ("zeta", z)):
        if arr.shape != (size,):
            problems.append(f"{nm} must be a scalar or have {size} entries, got shape {arr.shape}")
        elif not np.all(np.isfinite(arr)):
            problems.append(f"{nm} must be finite, got {arr.tolist()}")
        elif np.any(arr <= 0):
            given = omega if nm == "omega" else zeta
            problems.append(
                f"{nm} must be > 0 for stable error dynamics (poles -ζω ± ω√(ζ²-1) in the open left half-plane), got {given!r}"
            )
    if problems:
        raise GainDesignError("invalid stabilization gains: " + "; ".join(problems))
    return w.copy(), z.copy()


@refuses_text(text=("name", "omega", "zeta"))
def stabilized_constraint(
    constraint: Constraint,
    coords: Coordinates,
    *,
    omega: float | Sequence[float],
    zeta: float | Sequence[float] = 1.0,
    name: str | None = None,
) -> Constraint:
    """Stabilized version of a virtual constraint as an acceleration constraint (Baumgarte).

    Not to be confused with :func:`ukdyn.stabilization.baumgarte_system`, which
    stabilizes the physical constraints of a whole system.

    Parameters
    ----------
    constraint : Constraint
        Holonomic f(q, t) (Eq. (2)) or velocity-level g(q, q', t) (Eq. (3)); the
        prescribed functions are undefined SymPy functions of t.
    coords : Coordinates
    omega : float or sequence of float, shape (m,)
        Natural frequency ω (rad/s) of each row's error dynamics.
    zeta : float or sequence of float, shape (m,)
        Damping ratio ζ of each row (holonomic); for velocity constraints the
        first-order rate is 2ζω.
    name : str, optional
        Name of the new constraint (default ``"<name>_stab"``).

    Returns
    -------
    Constraint
        ``AccelerationConstraint(f̈ + 2ζω ḟ + ω² f)`` resp. ``(ġ + 2ζω g)``;
        its index-one form has A = f_q (resp. g_q') and b = b_f − 2ζω ḟ − ω² f.

    Raises
    ------
    GainDesignError
        For non-positive ω or ζ.
    """
    if constraint.kind == "acceleration":
        raise GainDesignError(
            f"constraint {constraint.name!r} is already at the acceleration level; "
            "there is no position or velocity error to stabilize"
        )
    w, z = check_second_order_gains(omega, zeta, constraint.size)
    q, qd, qdd, t = coords.q_vec, coords.qd_vec, coords.qdd_vec, coords.t
    e = constraint.exprs
    rows = []
    for i in range(constraint.size):
        f = e[i]
        if constraint.kind == "holonomic":
            fd = (sp.Matrix([f]).jacobian(q) * qd)[0] + sp.diff(f, t)
            fdd = (sp.Matrix([fd]).jacobian(q) * qd)[0] + (sp.Matrix([fd]).jacobian(qd) * qdd)[0] + sp.diff(fd, t)
            rows.append(fdd + 2 * sp.Float(z[i] * w[i]) * fd + sp.Float(w[i] ** 2) * f)
        else:
            gd = (sp.Matrix([f]).jacobian(q) * qd)[0] + (sp.Matrix([f]).jacobian(qd) * qdd)[0] + sp.diff(f, t)
            rows.append(gd + 2 * sp.Float(z[i] * w[i]) * f)
    return AccelerationConstraint(rows, name=name or f"{constraint.name}_stab")


@refuses_text(text=("name", "omega", "zeta"))
def baumgarte(
    constraint: Constraint,
    coords: Coordinates,
    *,
    omega: float | Sequence[float],
    zeta: float | Sequence[float] = 1.0,
    name: str | None = None,
) -> Constraint:
    """Deprecated name of :func:`stabilized_constraint` (the same call).

    Parameters
    ----------
    constraint : Constraint
    coords : Coordinates
    omega : float or sequence of float
    zeta : float or sequence of float
    name : str, optional
    """
    warnings.warn(
        "ukdyn.control.baumgarte is deprecated: use ukdyn.control.stabilized_constraint (the same function)",
        DeprecationWarning,
        stacklevel=2,
    )
    return stabilized_constraint(constraint, coords, omega=omega, zeta=zeta, name=name)
