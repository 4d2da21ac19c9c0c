"""Explicit Runge–Kutta integration from checked Butcher tableaux, Eqs. (93)–(95).

Two step functions, one method each:

* :func:`rk_step` — any explicit tableau (:data:`RK4` by default), the sums
  formed stage by stage as the tableau reads; :func:`ukdyn.simulate` and
  :func:`integrate_fixed_step` use it.
* :func:`rk4_step` — the classical RK4 of Eqs. (94)–(95) in the textbook
  arithmetic ``z + h/6 (k1 + 2 k2 + 2 k3 + k4)``, with the stage index passed
  to the right-hand side (a closed loop holds its inputs per stage) and the
  stage states returned; the closed-loop rollouts, the plant's step and its
  Jacobian and the delay predictor of a sampled law use it.

Both are the same method; the two sums differ at rounding level only, and
each path keeps its own so that its pinned values stay bit for bit.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from .errors import ArgumentError
from .validation import (
    MAX_STEPS,
    as_float,
    as_float_array,
    as_int,
    check_callable,
    check_instance,
    refuses_text,
)

__all__ = ["ButcherTableau", "RK4", "rk_step", "rk4_step", "integrate_fixed_step"]


@refuses_text(text=("name",))
@dataclass(frozen=True, eq=False)
class ButcherTableau:
    """Coefficients (c, a, b) of an explicit Runge–Kutta method.

    The invariants Σ b = 1, row sums of a equal c, and a strictly lower
    triangular are checked on construction.

    Parameters
    ----------
    c : ndarray, shape (s,)
    a : ndarray, shape (s, s)
    b : ndarray, shape (s,)
    order : int
        Classical order of accuracy.
    name : str
    """

    c: np.ndarray
    a: np.ndarray
    b: np.ndarray
    order: int
    name: str = "rk"

    def __post_init__(self) -> None:
        c = np.asarray(self.c, dtype=float)
        a = np.asarray(self.a, dtype=float)
        b = np.asarray(self.b, dtype=float)
        s = b.shape[0]
        problems = []
        if c.shape != (s,) or a.shape != (s, s):
            problems.append(f"shapes c {c.shape}, a {a.shape}, b {b.shape} do not agree")
        else:
            if not np.isclose(b.sum(), 1.0, rtol=0, atol=1e-14):
                problems.append(f"sum of b is {b.sum()!r}, must be 1")
            if not np.allclose(a.sum(axis=1), c, rtol=0, atol=1e-14):
                problems.append(f"row sums of a {a.sum(axis=1)} differ from c {c}")
            if np.any(np.triu(a) != 0):
                problems.append("a must be strictly lower triangular for an explicit method")
        if problems:
            raise ValueError(f"invalid Butcher tableau {self.name!r}: " + "; ".join(problems))
        for k, v in (("c", c), ("a", a), ("b", b)):
            v.setflags(write=False)
            object.__setattr__(self, k, v)

    @property
    def stages(self) -> int:
        return int(self.b.shape[0])


RK4 = ButcherTableau(
    c=np.array([0.0, 0.5, 0.5, 1.0]),
    a=np.array([[0, 0, 0, 0], [0.5, 0, 0, 0], [0, 0.5, 0, 0], [0, 0, 1.0, 0]], dtype=float),
    b=np.array([1, 2, 2, 1], dtype=float) / 6.0,
    order=4,
    name="classical RK4",
)
"""The classical fourth-order Runge–Kutta method of Eqs. (94)–(95)."""


@refuses_text()
def rk_step(
    f: Callable[[float, np.ndarray], np.ndarray], t: float, z: np.ndarray, dt: float, tableau: ButcherTableau = RK4
) -> np.ndarray:
    """One explicit Runge–Kutta step z^{i+1} from z^i (Eq. (94) for RK4).

    Parameters
    ----------
    f : callable ``(t, z) -> ndarray``
        Right-hand side z' = f(t, z), returning shape (len(z),).
    t : float
        Time t^i at the start of the step (s).
    z : ndarray, shape (n_z,)
        State z^i at t^i.
    dt : float
        Step length Δt (s).
    tableau : ButcherTableau
        The explicit method (default classical RK4, Eqs. (94)–(95)).

    Returns
    -------
    ndarray, shape (n_z,)
        z^{i+1} at t^i + Δt.
    """
    check_callable(f, "f")
    check_instance(tableau, ButcherTableau, "tableau")
    return _rk_step(f, as_float(t, "t"), as_float_array(z, "z"), as_float(dt, "dt"), tableau)


def _rk_step(
    f: Callable[[float, np.ndarray], np.ndarray], t: float, z: np.ndarray, dt: float, tableau: ButcherTableau
) -> np.ndarray:
    k: list[np.ndarray] = []
    for i in range(tableau.stages):
        zi = z
        for j in range(i):
            if tableau.a[i, j] != 0.0:
                zi = zi + dt * tableau.a[i, j] * k[j]
        k.append(f(t + tableau.c[i] * dt, zi))
    out = z
    for i in range(tableau.stages):
        if tableau.b[i] != 0.0:
            out = out + dt * tableau.b[i] * k[i]
    return out


def rk4_step(
    f: Callable[[int, float, np.ndarray], np.ndarray], t: float, z: np.ndarray, h: float
) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]:
    """One classical RK4 step, Eqs. (94)–(95), in the textbook arithmetic.

    z^{i+1} = z + h/6 (k1 + 2 k2 + 2 k3 + k4) with k_s = f(s, t + c_s h, Z_s),
    c = (0, 1/2, 1/2, 1) and stage states Z_1 = z, Z_2 = z + h/2 k1,
    Z_3 = z + h/2 k2, Z_4 = z + h k3.  The same method as :func:`rk_step` with
    :data:`RK4`, whose sums are formed in another order (they differ at
    rounding level).  No argument checks: this is the inner loop of the
    closed-loop rollouts.

    Parameters
    ----------
    f : callable ``(stage, t, z) -> ndarray``
        Right-hand side z' = f(t, z); ``stage`` is 0..3, so that a closed loop
        can hold an input per stage (a sampled controller).
    t : float
        Time t^i at the start of the step (s).
    z : ndarray
        State z^i (any shape f accepts, e.g. a matrix for a variational
        equation).
    h : float
        Step length Δt (s).

    Returns
    -------
    z_next : ndarray
        z^{i+1} at t^i + h.
    stages : tuple of 4 ndarray
        The stage states (Z_1, Z_2, Z_3, Z_4), e.g. for the step's Jacobian.
    """
    k1 = f(0, t, z)
    z2 = z + 0.5 * h * k1
    k2 = f(1, t + 0.5 * h, z2)
    z3 = z + 0.5 * h * k2
    k3 = f(2, t + 0.5 * h, z3)
    z4 = z + h * k3
    k4 = f(3, t + h, z4)
    return z + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4), (z, z2, z3, z4)


@refuses_text()
def integrate_fixed_step(
    f: Callable[[float, np.ndarray], np.ndarray],
    z0: np.ndarray,
    *,
    t0: float,
    dt: float,
    n_steps: int,
    tableau: ButcherTableau = RK4,
    progress: Callable[[int, int], None] | None = None,
    before_step: Callable[[float, np.ndarray], None] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Integrate z' = f(t, z) on the grid t^i = t0 + i Δt, Eq. (93).

    ``before_step(t^i, z^i)``, if given, is called at the start of every step
    (e.g. to sample a digital controller, :class:`ukdyn.control.SampledFeedback`).

    Parameters
    ----------
    f : callable ``(t, z) -> ndarray``
        Right-hand side z' = f(t, z), returning shape (len(z0),).
    z0 : ndarray, shape (n_z,)
        State at t0.
    t0 : float
        Initial time (s).
    dt : float
        Step length Δt (s).
    n_steps : int
        Number of steps; the grid has n_steps + 1 points.
    tableau : ButcherTableau
        The explicit method (default classical RK4, Eqs. (94)–(95)).
    progress : callable ``(done, total) -> None``, optional
        Called with the number of steps done so far, about every 1 % of the run.
    before_step : callable ``(t, z) -> None``, optional
        Called at the start of every step with t^i and z^i.

    Returns
    -------
    t : ndarray, shape (n_steps + 1,)
    z : ndarray, shape (n_steps + 1, len(z0))
        Time-major trajectory.
    """
    check_callable(f, "f")
    z0 = as_float_array(z0, "z0", (None,))
    t0, dt = as_float(t0, "t0"), as_float(dt, "dt", low=0.0, low_open=True)
    n_steps = as_int(n_steps, "n_steps", low=0)
    if n_steps > MAX_STEPS:
        raise ArgumentError(f"n_steps = {n_steps} is more than the limit of {MAX_STEPS:.0e}")
    check_instance(tableau, ButcherTableau, "tableau")
    check_callable(progress, "progress", optional=True)
    check_callable(before_step, "before_step", optional=True)
    Z = np.empty((n_steps + 1, z0.shape[0]))
    Z[0] = z0
    t = t0 + dt * np.arange(n_steps + 1)
    every = max(1, n_steps // 100)
    for i in range(n_steps):
        if before_step is not None:
            before_step(t[i], Z[i])
        Z[i + 1] = _rk_step(f, t[i], Z[i], dt, tableau)
        if progress is not None and (i + 1) % every == 0:
            progress(i + 1, n_steps)
    return t, Z
