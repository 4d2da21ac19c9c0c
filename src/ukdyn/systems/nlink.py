"""Planar N-link chain in absolute coordinates with revolute joints.

Link i (i = 1…N) is a uniform rod of length L, mass m, I = m L²/12, with
absolute coordinates (x_i, y_i, φ_i) of its centre of mass and its angle from
the downward vertical; n = 3N.  With e(φ) = [sin φ, -cos φ] its ends are
s_i = r_i - (L/2) e(φ_i) and t_i = r_i + (L/2) e(φ_i).  The 2N holonomic joint
constraints (Eq. (2)) are

    s_1 = 0 (pin to the ground),    s_{i+1} - t_i = 0,  i = 1…N-1.

Two builders:

* :func:`nlink_chain` — a symbolic :class:`~ukdyn.MechanicalSystem` (index-one
  form by Eqs. (13)–(14)); practical up to N ≈ 100, see
  ``benchmarks/nlink_scaling.py``.
* :func:`nlink_chain_numeric` — a :class:`~ukdyn.NumericSystem` that assembles
  M, Q_b, A, b of the same model with vectorized NumPy (no SymPy), for large N.
"""

from __future__ import annotations

from typing import Mapping

import numpy as np
import sympy as sp

from ..constraints import HolonomicConstraint
from ..coordinates import coordinates
from ..errors import ModelError, ParameterError
from ..model import MechanicalSystem, NumericSystem
from ._spec import DemoSpec, kinetic_energy

__all__ = ["DEFAULTS", "nlink_chain", "nlink_chain_numeric", "chain_state", "demo"]

DEFAULTS: dict[str, float] = {"m": 1.0, "L": 0.5, "g": 9.81}


def _check_N(N: object) -> int:
    if isinstance(N, bool) or not isinstance(N, (int, np.integer)) or not (1 <= int(N) <= 10_000):
        raise ModelError(f"number of links N must be an integer in 1…10000, got {N!r}")
    return int(N)


def _params(parameters: Mapping[str, float] | None) -> dict[str, float]:
    p = dict(DEFAULTS if parameters is None else parameters)
    unknown = sorted(set(p) - set(DEFAULTS))
    missing = sorted(set(DEFAULTS) - set(p))
    if unknown or missing:
        raise ParameterError(
            f"N-link chain parameters: unknown {unknown}, missing {missing}; expected exactly {sorted(DEFAULTS)}"
        )
    return {k: float(v) for k, v in p.items()}


def nlink_chain(N: int, parameters: Mapping[str, float] | None = None) -> MechanicalSystem:
    """Symbolic N-link pendulum chain, q = [x_1, y_1, φ_1, …, x_N, y_N, φ_N].

    Parameters
    ----------
    N : int
        Number of links.
    parameters : mapping, optional
        ``m`` (kg per link), ``L`` (m per link), ``g``; default :data:`DEFAULTS`.

    Returns
    -------
    MechanicalSystem
        n = 3N coordinates, one holonomic group ``"joints"`` of 2N rows.
    """
    N = _check_N(N)
    p = _params(parameters)
    names = [f"{v}{i}" for i in range(1, N + 1) for v in ("x", "y", "phi")]
    c = coordinates(names)
    m, L, g = sp.symbols("m L g", positive=True)
    half = L / 2

    def end(i: int, sign: int) -> sp.Matrix:
        x, y, ph = c.q[3 * i : 3 * i + 3]
        return sp.Matrix([x + sign * half * sp.sin(ph), y - sign * half * sp.cos(ph)])

    f = [*end(0, -1)]
    for i in range(N - 1):
        f.extend(end(i + 1, -1) - end(i, +1))
    Mdiag = [m, m, m * L**2 / 12] * N
    Q = [e for _ in range(N) for e in (0, -m * g, 0)]
    return MechanicalSystem(
        coords=c,
        mass_matrix=sp.diag(*Mdiag),
        forces=sp.Matrix(Q),
        parameters=p,
        constraints=(HolonomicConstraint(f, name="joints"),),
        name=f"{N}-link chain",
    )


def nlink_chain_numeric(N: int, parameters: Mapping[str, float] | None = None) -> NumericSystem:
    """The same chain as :func:`nlink_chain`, assembled with vectorized NumPy.

    Returns
    -------
    NumericSystem
        M (3N, 3N), Q_b (3N,), A (2N, 3N), b (2N,) of Eqs. (13)–(14).
    """
    N = _check_N(N)
    p = _params(parameters)
    m, L, g = p["m"], p["L"], p["g"]
    n = 3 * N
    M = np.diag(np.tile([m, m, m * L * L / 12.0], N))
    Q = np.tile([0.0, -m * g, 0.0], N)
    rows = np.arange(N)
    h = 0.5 * L

    def constraints(t: float, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        ph, w = q[2::3], qd[2::3]
        s, c = np.sin(ph), np.cos(ph)
        A = np.zeros((2 * N, n))
        b = np.zeros(2 * N)
        # start point of link i (rows of joint i): r_i - h e(φ_i); a = r'' - h (e' φ'' + e'' φ'²)
        A[2 * rows, 3 * rows] = 1.0
        A[2 * rows + 1, 3 * rows + 1] = 1.0
        A[2 * rows, 3 * rows + 2] = -h * c
        A[2 * rows + 1, 3 * rows + 2] = -h * s
        b[2 * rows] = -h * s * w**2
        b[2 * rows + 1] = h * c * w**2
        # minus the end point of link i-1: r + h e(φ)
        k = rows[1:]
        j = k - 1
        A[2 * k, 3 * j] = -1.0
        A[2 * k + 1, 3 * j + 1] = -1.0
        A[2 * k, 3 * j + 2] = -h * c[j]
        A[2 * k + 1, 3 * j + 2] = -h * s[j]
        b[2 * k] += -h * s[j] * w[j] ** 2
        b[2 * k + 1] += h * c[j] * w[j] ** 2
        return A, b

    def f(t: float, q: np.ndarray) -> np.ndarray:
        x, y, ph = q[0::3], q[1::3], q[2::3]
        start = np.stack([x - h * np.sin(ph), y + h * np.cos(ph)], axis=1)
        stop = np.stack([x + h * np.sin(ph), y - h * np.cos(ph)], axis=1)
        out = start.copy()
        out[1:] -= stop[:-1]
        return out.reshape(-1)

    def fdot(t: float, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        return constraints(t, q, qd)[0] @ qd

    names = tuple(f"{v}{i}" for i in range(1, N + 1) for v in ("x", "y", "phi"))
    return NumericSystem(
        n=n,
        mass_matrix=lambda t, q: M,
        forces=lambda t, q, qd: Q,
        constraints=constraints,
        groups=(("joints", 2 * N),),
        position_residual=f,
        velocity_residual=fdot,
        coordinate_names=names,
        name=f"{N}-link chain (numeric)",
    )


def chain_state(N: int, phi: np.ndarray, omega: np.ndarray, L: float = DEFAULTS["L"]) -> tuple[np.ndarray, np.ndarray]:
    """Consistent absolute (q, q') from link angles φ (shape (N,)) and rates ω (shape (N,)).

    Returns
    -------
    q, qd : ndarray, shape (3N,)
    """
    phi = np.asarray(phi, float).reshape(-1)
    omega = np.asarray(omega, float).reshape(-1)
    if phi.shape != (N,) or omega.shape != (N,):
        raise ModelError(f"phi and omega must have shape ({N},), got {phi.shape}, {omega.shape}")
    e = np.stack([np.sin(phi), -np.cos(phi)], axis=1)
    de = np.stack([np.cos(phi), np.sin(phi)], axis=1) * omega[:, None]
    joints = np.vstack([np.zeros(2), np.cumsum(L * e, axis=0)])
    djoints = np.vstack([np.zeros(2), np.cumsum(L * de, axis=0)])
    r = joints[:-1] + 0.5 * L * e
    v = djoints[:-1] + 0.5 * L * de
    q = np.column_stack([r, phi]).reshape(-1)
    qd = np.column_stack([v, omega]).reshape(-1)
    return q, qd


def demo(N: int = 5) -> DemoSpec:
    """Gallery entry: an N-link chain released horizontal at rest."""
    s = nlink_chain(N)
    L = DEFAULTS["L"]
    q0, qd0 = chain_state(N, np.full(N, np.pi / 2), np.zeros(N), L)
    mg = DEFAULTS["m"] * DEFAULTS["g"]

    def draw(q: np.ndarray) -> list[np.ndarray]:
        x, y, ph = q[0::3], q[1::3], q[2::3]
        pts = [[0.0, 0.0]] + [[xi + 0.5 * L * np.sin(p), yi - 0.5 * L * np.cos(p)] for xi, yi, p in zip(x, y, ph)]
        return [np.array(pts)]

    R = N * L * 1.05
    return DemoSpec(
        name="nlink",
        description=f"{N}-link chain in absolute coordinates, revolute joints",
        system=s,
        q0=q0,
        qd0=qd0,
        draw=draw,
        dt=0.005,
        energy=lambda t, q, qd: kinetic_energy(s, t, q, qd) + mg * np.sum(q[1::3]),
        extent=(-R, R, -R, 0.3 * R),
    )
