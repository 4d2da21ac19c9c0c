"""Drift and blow-up monitor of a simulation: a diverged run ends with status BLOWUP or DRIFT, never 0.

The index-one form (Eqs. (13)–(17)) only keeps f'' = 0 and g' = 0, so the
integration error makes f and g drift; with too large a step an explicit
Runge–Kutta method is unstable and the state grows without bound (a 1 m
pendulum integrated with dt = 100 s puts its bob 10¹³ m away).  The monitor
checks, at every grid point t^i,

* the state: ``||z(t^i)||_2 <= blowup * max(1, ||z(t0)||_2)``;
* the position residuals: ``max_k |f_k(q, t) - f_k(q0, t0)| <= drift_tol * max(1, ||q0||_2)``;
* the velocity-level residuals: ``max_k |g_k(q, q', t) - g_k(q0, q'0, t0)| <= drift_tol * max(1, ||q'0||_2)``.

The scales are those of the initial-state check of :func:`ukdyn.simulate`
(``initial_atol``); differences to the initial values leave a violation that
the user asked for (``check_initial=False``) alone, since the index-one form
keeps it constant.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import NonFiniteError
from .model import NumericSystem
from .status import Status

__all__ = ["DEFAULT_DRIFT_TOL", "DEFAULT_BLOWUP", "Divergence", "DivergenceMonitor"]
DEFAULT_DRIFT_TOL = 1e-2
DEFAULT_BLOWUP = 1e8


@dataclass(frozen=True)
class Divergence:
    """Where and why a run diverged: grid index, time, quantity, its value and its limit."""

    index: int
    t: float
    quantity: str
    value: float
    limit: float

    @property
    def status(self) -> Status:
        """:attr:`Status.BLOWUP` for the state norm, :attr:`Status.DRIFT` for a constraint residual."""
        return Status.BLOWUP if self.quantity.startswith("||z||") else Status.DRIFT


def _positive(name: str, value: float | None) -> float | None:
    if value is None:
        return None
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise TypeError(f"{name} must be a positive number or None, got {type(value).__name__}")
    v = float(value)
    if not (math.isfinite(v) and v > 0):
        raise ValueError(f"{name} must be positive and finite (or None to switch the check off), got {value!r}")
    return v


class DivergenceMonitor:
    """Checks every grid state of one run (see the module docstring) and keeps f, g for the result.

    Parameters
    ----------
    system : NumericSystem
    t0 : float
    q0, qd0 : ndarray, shape (n,)
    drift_tol : float or None
        Relative tolerance of the constraint residuals; None switches the drift check off.
    blowup : float or None
        Growth factor of ||z|| that counts as a blow-up; None switches it off.
    """

    def __init__(
        self, system: NumericSystem, t0: float, q0: np.ndarray, qd0: np.ndarray, *, drift_tol: float | None, blowup: float | None
    ) -> None:
        self.system = system
        self.drift_tol = _positive("drift_tol", drift_tol)
        self.blowup = _positive("blowup", blowup)
        if self.blowup is not None and self.blowup <= 1.0:
            raise ValueError(f"blowup is a growth factor of ||z|| and must be greater than 1 (or None), got {blowup!r}")
        n = system.n
        self.n = n
        z0 = np.concatenate([q0, qd0])
        self.z_limit = None if self.blowup is None else self.blowup * max(1.0, float(np.linalg.norm(z0)))
        self.f0 = self.g0 = None
        if self.drift_tol is not None:
            if system.position_residual is not None:
                self.f0 = np.asarray(system.position_residual(t0, q0), dtype=float).reshape(-1)
            if system.velocity_residual is not None:
                self.g0 = np.asarray(system.velocity_residual(t0, q0, qd0), dtype=float).reshape(-1)
            self.f_limit = self.drift_tol * max(1.0, float(np.linalg.norm(q0)))
            self.g_limit = self.drift_tol * max(1.0, float(np.linalg.norm(qd0)))
        self.f_rows: list[np.ndarray] = []
        self.g_rows: list[np.ndarray] = []

    @property
    def active(self) -> bool:
        return self.z_limit is not None or self.drift_tol is not None

    def check(self, i: int, t: float, z: np.ndarray) -> Divergence | None:
        """The divergence at grid point i (state z at time t), or None.

        Raises
        ------
        NonFiniteError
            For a NaN/inf state (as :func:`ukdyn.simulate` always did).
        """
        if not np.all(np.isfinite(z)):
            raise NonFiniteError(f"state became NaN/inf at t = {t:.6g}; try a smaller dt")
        if self.z_limit is not None:
            nz = float(np.linalg.norm(z))
            if nz > self.z_limit:
                return Divergence(i, float(t), "||z|| (the state blew up)", nz, self.z_limit)
        if self.drift_tol is None:
            return None
        q, qd = z[: self.n], z[self.n :]
        s = self.system
        if self.f0 is not None:
            raw = s.position_residual(t, q)  # type: ignore[misc]
            self.f_rows.append(raw)  # as returned: the result's residual_f row
            f = np.asarray(raw, dtype=float).reshape(-1)
            d = float(np.max(np.abs(f - self.f0))) if f.size else 0.0
            if not d <= self.f_limit:
                k = int(np.argmax(np.abs(f - self.f0)))
                return Divergence(i, float(t), f"|f| (position constraint {k})", d, self.f_limit)
        if self.g0 is not None:
            raw = s.velocity_residual(t, q, qd)  # type: ignore[misc]
            self.g_rows.append(raw)  # as returned: the result's residual_g row
            g = np.asarray(raw, dtype=float).reshape(-1)
            d = float(np.max(np.abs(g - self.g0))) if g.size else 0.0
            if not d <= self.g_limit:
                k = int(np.argmax(np.abs(g - self.g0)))
                return Divergence(i, float(t), f"|g| (velocity-level constraint {k})", d, self.g_limit)
        return None

    def residuals(self, rows: int) -> tuple[np.ndarray | None, np.ndarray | None]:
        """f and g of the first ``rows`` checked grid points, when every one of them was recorded."""
        f = np.array(self.f_rows[:rows]) if self.f0 is not None and len(self.f_rows) >= rows else None
        g = np.array(self.g_rows[:rows]) if self.g0 is not None and len(self.g_rows) >= rows else None
        return f, g

    def message(self, div: Divergence, *, dt: float, method: str) -> str:
        """What happened, when, the quantity, and what to try."""
        what = f"{div.quantity} = {div.value:.3g} exceeds {div.limit:.3g} at t = {div.t:.6g}"
        if div.quantity.startswith("||z||"):
            rule = f"blowup = {self.blowup:g} times max(1, ||z0||)"
            hint = (
                f"The {method} step dt = {dt:g} is too large for these dynamics: try a smaller dt "
                "(or an adaptive method such as method='RK45'); pass blowup=None to switch this check off"
            )
        else:
            rule = (
                f"drift_tol = {self.drift_tol:g} times max(1, ||q0||)"
                if div.quantity.startswith("|f|")
                else f"drift_tol = {self.drift_tol:g} times max(1, ||q'0||)"
            )
            hint = (
                f"Try a smaller dt (now {dt:g}), or constraint stabilization "
                "(ukdyn.stabilization.baumgarte_system or simulate_projected), or a larger drift_tol"
            )
        return f"the run diverged: {what} ({rule}); the result ends there. {hint}"
