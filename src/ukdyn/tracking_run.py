"""One tracking simulation with its reference, and the RMS deviations of Eq. (100).

Generic: any plan and any system.  The paper's study
(:mod:`ukdyn.robots.paper_study`) builds these; plotting and export read them
without loading the case study (the unicycle's files: :mod:`ukdyn.robots.paper_outputs`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .planning import Plan
from .simulate import SimulationResult
from .status import Status

__all__ = ["TrackingRun", "rms_all_samples", "rms_deviation"]


@dataclass(frozen=True, eq=False)
class TrackingRun:
    """One closed-loop tracking simulation with its reference.

    Attributes
    ----------
    name : str
    plan : Plan
    result : SimulationResult
        Plant states, inputs u = [u1, u2] (Eq. (87)) on the grid t^i.
    reference : dict of str to ndarray
        Planned ξ, η, φ, γ, ... on the same grid (:meth:`Plan.evaluate`).
    v : ndarray, shape (N+1, 2)
        v = B_vu u: longitudinal force v1 and moment v2 (Eqs. (61), (85)).
    x_rms, y_rms : float
        RMS deviations of Eq. (100).

    The time-history properties of :class:`ukdyn.results.TimeHistory` (``t``, ``q``, ``qd``, ``z``,
    ``status``, ``message``, ``success``, ``raise_for_status``) are those of ``result``.
    """

    name: str
    plan: Plan
    result: SimulationResult
    reference: dict[str, np.ndarray]
    v: np.ndarray
    x_rms: float
    y_rms: float

    @property
    def t(self) -> np.ndarray:
        """Grid times t^i (s) of the simulation."""
        return self.result.t

    @property
    def q(self) -> np.ndarray:
        """Coordinates q, shape (N+1, n)."""
        return self.result.q

    @property
    def qd(self) -> np.ndarray:
        """Rates q', shape (N+1, n)."""
        return self.result.qd

    @property
    def z(self) -> np.ndarray:
        """State z = [q; q'] (Eq. (91)), shape (N+1, 2n)."""
        return self.result.z

    @property
    def status(self) -> Status:
        """The simulation's :class:`~ukdyn.status.Status`."""
        return self.result.status

    @property
    def message(self) -> str:
        """The simulation's message."""
        return self.result.message

    @property
    def success(self) -> bool:
        """True when the simulation finished."""
        return self.result.success

    def raise_for_status(self) -> None:
        """Raise the exception of a failed simulation (:meth:`ukdyn.results.TimeHistory.raise_for_status`)."""
        self.result.raise_for_status()


def rms_deviation(actual: np.ndarray, desired: np.ndarray) -> float:
    """sqrt( (1/N) Σ_{n=1..N} (a(t^n) - d(t^n))² ), Eq. (100) (the sample at t^0 is excluded)."""
    a = np.asarray(actual, dtype=float)
    d = np.asarray(desired, dtype=float)
    if a.shape != d.shape or a.ndim != 1 or a.size < 2:
        raise ValueError(f"rms_deviation needs two equal 1-D histories of length >= 2, got {a.shape} and {d.shape}")
    return float(math.sqrt(np.mean((a[1:] - d[1:]) ** 2)))


def rms_all_samples(actual: np.ndarray, desired: np.ndarray) -> float:
    """sqrt( (1/(N+1)) Σ_{n=0..N} (a(t^n) - d(t^n))² ): Eq. (100) over every sample, t^0 included.

    This variant reproduces all four values of Tables 4–5 to every printed
    digit (the paper's code presumably averaged over the whole time grid);
    it differs from Eq. (100) by the factor sqrt(N/(N+1)) (5.0e-4 for N = 1000).
    """
    a = np.asarray(actual, dtype=float)
    d = np.asarray(desired, dtype=float)
    if a.shape != d.shape or a.ndim != 1 or a.size < 1:
        raise ValueError(f"rms_all_samples needs two equal 1-D histories, got {a.shape} and {d.shape}")
    return float(math.sqrt(np.mean((a - d) ** 2)))
