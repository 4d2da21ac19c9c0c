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
gains: on the paper's trajectories the ideal-case error drops 6–36×
(see the README's closed-loop table).
"""

from __future__ import annotations

import math
from typing import Callable, Sequence, cast

import numpy as np

from ..dynamics import is_sampled, uncallable_law_hint
from ..errors import UkdynError
from ..integrators import rk4_step
from .plant import Controller
from ..errors import ArgumentError
from ..validation import refuses_text

__all__ = ["SampledFeedback", "SamplingError", "SamplingDesignError", "is_sampled"]


class SamplingError(UkdynError, TypeError):
    """A sampled controller was used as a plain ``u(t, q, qd)`` controller."""


class SamplingDesignError(UkdynError, ValueError):
    """A sampled controller is configured inconsistently (delay without a predictor, ...)."""


@refuses_text()
class SampledFeedback:
    """u(t) = u(t, z_r(t)) + Δu_k,  Δu_k = u(t_k, ẑ_k) − u(t_k, z_r(t_k)),  t in [t_k, t_k+1).

    Parameters
    ----------
    law : callable ``(t, q, qd) -> u``
        The stabilized law, e.g. ``FastLaw(regular_law(...), plan.reference)``.
        On the planned state its feedback terms vanish and it is the UK/UEP
        inverse dynamics of Eq. (81).
    reference_state : callable ``t -> (q_r, qd_r)``
        Planned state, e.g. :meth:`ukdyn.Plan.state`.
    bound : CorrectionBound, optional
        Saturation-aware correction (:mod:`ukdyn.control.saturation`): channel
        caps at the sample, authority scaling under a declared torque limit at
        every stage.  Default: the correction as the law gives it.
    delay_steps : int
        Declared actuation delay d (steps of length ``sample_time``).  With
        d > 0 the controller issues at t_k the command for t_k + dΔt: the
        feedforward u_ff(t + dΔt) (known in advance) and the correction of the
        state predicted d steps ahead by the model ``predictor`` with the
        corrections still in the pipe (``pending``, passed by
        :func:`ukdyn.control.rollout`).  For a linear model and a quadratic
        cost this is the optimal delayed LQ control (the LQR gain on the
        predicted state equals the discrete LQR of the state augmented with the
        d previous inputs).
    predictor : ParametricPlant, optional
        Model of the prediction (needed for d > 0), nominal parameters.
    sample_time : float, optional
        Δt of the prediction (needed for d > 0).

    Notes
    -----
    The object holds no run state: :meth:`sample` returns the correction and
    the caller keeps it until the next sample, passing it to :meth:`apply`.
    :func:`ukdyn.control.rollout` and :func:`ukdyn.simulate` (fixed step) do
    this with the step Δt as sampling period, sampling the state the
    controller sees (the EKF estimate when an estimator is in the loop).
    The feedforward of the last few times is memoized, since RK4 stages share
    them.

    The held correction is a zero-order hold: the law's gains must suit the
    period Δt (closed-loop rates |s| Δt of a few tenths at most; the regular
    law's ω = 40 rad/s at Δt = 5 ms is 0.2).  A law designed in continuous
    time with faster poles (e.g. :class:`~ukdyn.control.LQRTracking` with
    Q = diag(1e4, 1e4, 1e3, 10, 10, 10), R = I) is stable evaluated at every
    stage but diverges when held; design such gains for the sampled system
    (``LQRTracking(..., sample_time=Δt)``: discrete LQR on the zero-order-hold
    discretization) or lower their bandwidth.
    """

    def __init__(
        self,
        law: Controller,
        reference_state: Callable[[float], tuple[np.ndarray, np.ndarray]],
        *,
        bound=None,
        delay_steps: int = 0,
        predictor=None,
        sample_time: float | None = None,
    ) -> None:
        if not callable(law) or not callable(reference_state):
            hint = uncallable_law_hint(law)
            raise ArgumentError(
                "SampledFeedback needs a callable law (t, q, qd) -> u and reference_state "
                f"t -> (q, qd), got {type(law).__name__} and {type(reference_state).__name__}{hint}"
            )
        if isinstance(delay_steps, bool) or not isinstance(delay_steps, int) or delay_steps < 0:
            raise SamplingDesignError(f"delay_steps must be an integer >= 0, got {delay_steps!r}")
        if delay_steps and (predictor is None or sample_time is None or not (math.isfinite(sample_time) and sample_time > 0)):
            raise SamplingDesignError(
                f"a declared delay of {delay_steps} step(s) needs predictor= (a ParametricPlant) "
                f"and sample_time= (> 0) to predict the state, got {predictor!r}, {sample_time!r}"
            )
        self.law = law
        self.reference_state = reference_state
        self.bound = bound
        self.delay_steps = int(delay_steps)
        self.predictor = predictor
        self.sample_time = None if sample_time is None else float(sample_time)
        self._memo: dict[float, np.ndarray] = {}

    def feedforward(self, t: float) -> np.ndarray:
        """u_ff(t) = u(t, z_r(t)), shape (n_u,): the paper's control on the planned state."""
        t = float(t)
        u = self._memo.get(t)
        if u is None:
            q_r, qd_r = self.reference_state(t)
            u = np.asarray(self.law(t, q_r, qd_r), dtype=float)
            if len(self._memo) >= 8:
                self._memo.pop(next(iter(self._memo)))
            self._memo[t] = u
        return u.copy()

    def _lead(self) -> float:
        # __init__ refuses a delay without a sample time
        return self.delay_steps * cast(float, self.sample_time) if self.delay_steps else 0.0

    def predict(self, t: float, q: np.ndarray, qd: np.ndarray, pending: Sequence[np.ndarray] = ()) -> np.ndarray:
        """State z, shape (2n,), predicted at t + dΔt from (q, qd) at t (RK4 of the model).

        ``pending`` are the last corrections issued (oldest first); during the
        j-th step ahead the input u_ff(τ) + Δu_{k−d+j} acts (zero correction
        where ``pending`` is shorter than d).
        """
        z = np.concatenate([np.asarray(q, float), np.asarray(qd, float)])
        d = self.delay_steps
        if not d:
            return z
        pl, h = self.predictor, cast(float, self.sample_time)  # set whenever d > 0 (checked in __init__)
        p = pl.nominal
        given = list(pending)[-d:]
        pend: list[np.ndarray | None] = [None] * (d - len(given)) + given
        for j in range(d):
            du = pend[j]
            t0 = float(t) + j * h

            def rhs(_stage: int, tt: float, zz: np.ndarray, du: np.ndarray | None = du) -> np.ndarray:
                uf = self.feedforward(tt)
                u = uf if du is None else uf + (du if self.bound is None else self.bound.scale(uf, du))
                return pl.rhs(tt, zz, u, p)

            z = rk4_step(rhs, t0, z, h)[0]
        return z

    def sample(self, t: float, q: np.ndarray, qd: np.ndarray, *, pending: Sequence[np.ndarray] = ()) -> np.ndarray:
        """Δu_k = u(t_k, q, qd) − u_ff(t_k) at the sampling instant t_k, shape (n_u,).

        With a declared delay d: Δu_k = u(t_k + dΔt, ẑ) − u_ff(t_k + dΔt) on the
        predicted state ẑ (:meth:`predict`); with a ``bound``, its channel caps.
        """
        t = float(t)
        tl = t + self._lead()
        if self.delay_steps:
            z = self.predict(t, q, qd, pending)
            n = z.size // 2
            u = np.asarray(self.law(tl, z[:n], z[n:]), dtype=float) - self.feedforward(tl)
        else:
            u = np.asarray(self.law(t, np.asarray(q, float), np.asarray(qd, float)), dtype=float) - self.feedforward(t)
        if self.bound is None:
            return u
        speed = float(np.linalg.norm(np.asarray(self.reference_state(tl)[1], float)[:2]))
        return self.bound.cap(u, self.feedforward(tl), speed)

    def apply(self, t: float, held: np.ndarray) -> np.ndarray:
        """u(t) = u_ff(t) + Δu_k for t in [t_k, t_k+1), shape (n_u,).

        With a declared delay the feedforward leads by dΔt: u_ff(t + dΔt) + Δu_k;
        with a bound under a declared torque limit, Δu_k is scaled to the
        authority u_ff leaves (:meth:`CorrectionBound.scale`).

        Raises
        ------
        SamplingError
            If ``held`` is None (no sample taken yet).
        """
        if held is None:
            raise SamplingError("SampledFeedback.apply needs the correction returned by sample(t_k, q, qd)")
        uf = self.feedforward(float(t) + self._lead())
        return uf + (held if self.bound is None else self.bound.scale(uf, held))

    def __call__(self, t: float, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        raise SamplingError(
            "SampledFeedback is a sampled controller: call sample(t_k, q, qd) once per period and "
            "apply(t, held) in between, or pass it to ukdyn.control.rollout / ukdyn.simulate (RK4), "
            "which do that with the step as period"
        )
