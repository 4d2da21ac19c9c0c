"""Feedforward along the plan plus feedback sampled once per control period.

The paper's law (Eq. (81)/(84)) evaluated on the *planned* state z_r(t) is a
pure feedforward u_ff(t): on a perfect model it reproduces the planned motion.
A stabilized law u(t, z) (e.g. :func:`ukdyn.control.regular_law`) adds
feedback.  :class:`SampledFeedback` combines them the way a digital controller
does: at each sampling instant t_k it evaluates the correction

    Δu_k = u(t_k, ẑ_k) − u(t_k, z_r(t_k))

on the current (estimated) state ẑ_k and holds it until t_k+1, while the
feedforward follows the plan continuously:

    u(t) = u_ff(t) + Δu_k = u(t, z_r(t)) + Δu_k,     t ∈ [t_k, t_k+1).

On the plan Δu_k = 0 and u(t) is the paper's control; as the period goes to
zero u(t) tends to the continuous law u(t, z).  With the integrator's step as
period, the feedback no longer enters the RK4 stages (whose states deviate
from the solution by O(Δt²)), so the stage errors are not amplified by the
gains: on the paper's trajectories the ideal-case error drops 20–40×
(see the README's closed-loop table).
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from ..errors import UkdynError
from .plant import Controller

__all__ = ["SampledFeedback", "SamplingError"]


class SamplingError(UkdynError, RuntimeError):
    """A sampled controller was evaluated before its first sample."""


class SampledFeedback:
    """u(t) = u(t, z_r(t)) + [u(t_k, ẑ_k) − u(t_k, z_r(t_k))] for t in [t_k, t_k+1).

    Parameters
    ----------
    law : callable ``(t, q, qd) -> u``
        The stabilized law, e.g. ``FastLaw(regular_law(...), plan.reference)``.
        On the planned state its feedback terms vanish and it is the UK/UEP
        inverse dynamics of Eq. (81).
    reference_state : callable ``t -> (q_r, qd_r)``
        Planned state, e.g. :meth:`ukdyn.Plan.state`.

    Notes
    -----
    :func:`ukdyn.control.rollout` calls :meth:`sample` at the start of every
    step (the sampling period is the step Δt) with the state the controller
    sees (the EKF estimate when an estimator is in the loop), then calls the
    object at every RK stage.  The feedforward is cached for the last few
    times, since RK4 stages share them.
    """

    def __init__(self, law: Controller, reference_state: Callable[[float], tuple[np.ndarray, np.ndarray]]) -> None:
        if not callable(law) or not callable(reference_state):
            raise TypeError("SampledFeedback needs a callable law (t, q, qd) -> u and reference_state t -> (q, qd)")
        self.law = law
        self.reference_state = reference_state
        self._held: np.ndarray | None = None
        self._t_sample = float("nan")
        self._cache: dict[float, np.ndarray] = {}

    def reset(self) -> None:
        """Forget the held correction (a new run starts)."""
        self._held, self._t_sample = None, float("nan")
        self._cache.clear()

    def feedforward(self, t: float) -> np.ndarray:
        """u_ff(t) = u(t, z_r(t)), shape (n_u,): the paper's control on the planned state."""
        t = float(t)
        u = self._cache.get(t)
        if u is None:
            q_r, qd_r = self.reference_state(t)
            u = np.asarray(self.law(t, q_r, qd_r), dtype=float)
            if len(self._cache) >= 4:
                self._cache.pop(next(iter(self._cache)))
            self._cache[t] = u
        return u

    def sample(self, t: float, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Evaluate and hold Δu_k = u(t_k, q, qd) − u_ff(t_k) at the sampling instant t_k.

        Returns
        -------
        ndarray, shape (n_u,)
            The held correction Δu_k.
        """
        u = np.asarray(self.law(float(t), np.asarray(q, float), np.asarray(qd, float)), dtype=float)
        self._held = u - self.feedforward(t)
        self._t_sample = float(t)
        return self._held

    @property
    def held(self) -> np.ndarray | None:
        """The correction Δu_k held since the last :meth:`sample` (None before the first)."""
        return self._held

    def __call__(self, t: float, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """u(t) = u_ff(t) + Δu_k; q and qd are not used between samples.

        Raises
        ------
        SamplingError
            Before the first :meth:`sample` or for t earlier than the last sample.
        """
        if self._held is None:
            raise SamplingError("SampledFeedback was called before sample(t_k, q, qd); call sample at every "
                                "sampling instant (ukdyn.control.rollout does this at each step start)")
        if float(t) < self._t_sample - 1e-12 * max(1.0, abs(self._t_sample)):
            raise SamplingError(f"SampledFeedback evaluated at t = {t:.6g} before its last sample "
                                f"t_k = {self._t_sample:.6g}; sample again before going back in time")
        return self.feedforward(t) + self._held
