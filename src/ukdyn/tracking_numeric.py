"""The numeric half of inverse dynamics: a derived tracking law compiled and evaluated.

:class:`NumericTrackingLaw` compiles the closed forms of a
:class:`~ukdyn.tracking_derivation.TrackingDerivation` (A_t, b_t of
Eq. (78), Q_b of Eq. (69), B_u) and evaluates the control of Eqs. (81)
and (84) at a state; :class:`TrackingController` binds it to a reference as a
controller ``u = law(t, q, qd)``.

Singular configurations
-----------------------
The numeric law never divides by a configuration-dependent quantity: it solves
A_t q'' = b_t by the pseudoinverse of Eq. (25) with tolerance
``singular_rtol`` on the singular values of K.  Where K loses rank and the
constraints stay consistent (a removable 0/0, e.g. cos θ = 0 on the unicycle's
reference), the Gauss-minimal solution is used: no force is applied along the
direction the constraints no longer determine.  Where they become inconsistent
(a genuine singularity: the required force is unbounded),
:class:`~ukdyn.errors.SingularConfigurationError` is raised with t and the state.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING, Callable

import numpy as np

from .compile import Kernel, compile_kernel
from .errors import (
    ArgumentError,
    ConstraintError,
    InconsistentConstraintsError,
    SingularConfigurationError,
    UnrealizableTrajectoryError,
)
from .tracking_derivation import TrackingDerivation
from .udwadia_kalaba import udwadia_kalaba
from .underactuation import recover_inputs
from .validation import as_choice, as_float, as_tolerance, refuses_text

if TYPE_CHECKING:
    from .inverse import Reference

__all__ = ["NumericTrackingLaw", "TrackingController"]


@refuses_text()
@dataclass(frozen=True, eq=False)
class NumericTrackingLaw:
    """The tracking law of a :class:`TrackingDerivation`, evaluated numerically (Eqs. (78)–(84)).

    The kernels of A_t, b_t (Eqs. (78)–(80)), Q_b (Eq. (69)) and B_u (B_ext
    when augmented) are compiled on first use.

    Parameters
    ----------
    derivation : TrackingDerivation
        The derived closed forms.
    singular_rtol : float
        Pseudoinverse tolerance on the singular values of the row-equilibrated
        K of Eq. (25) (see the module docstring).
    input_rtol : float
        Relative residual allowed in B_u u = Q_t (Eq. (84)).
    """

    derivation: TrackingDerivation
    singular_rtol: float = 1e-12
    input_rtol: float = 1e-8

    def __post_init__(self) -> None:
        if not isinstance(self.derivation, TrackingDerivation):
            raise ArgumentError(f"derivation must be a TrackingDerivation, got {type(self.derivation).__name__}")
        object.__setattr__(self, "singular_rtol", as_tolerance(self.singular_rtol, "singular_rtol"))
        object.__setattr__(self, "input_rtol", as_float(self.input_rtol, "input_rtol", low=0.0))

    @property
    def signals(self) -> tuple[tuple[str, int], ...]:
        """Reference signals (function name, derivative order) the law needs, in the order of
        :meth:`reference_vector`."""
        return self.derivation.signals

    @cached_property
    def kernels(self) -> dict[str, Kernel]:
        """Compiled ``"A"``, ``"b"`` (A_t, b_t, Eq. (78)), ``"Q"`` (Q_b, Eq. (69)) and ``"B"`` (B_u or B_ext)."""
        d = self.derivation
        s = d.system
        c, p = s.coords, s.parameters
        f = d.index_one
        return {
            "A": compile_kernel(f.A, c, p, signals=self.signals),
            "b": compile_kernel(f.b, c, p, signals=self.signals),
            "Q": compile_kernel(d.total_force, c, p),
            "B": compile_kernel(d.extended_input_matrix, c, p, velocities=False),
        }

    def reference_vector(self, reference: Reference, t: float) -> np.ndarray:
        """Values of :attr:`signals` at t from a reference provider.

        Parameters
        ----------
        reference : callable
            ``reference(t) -> {name: [value, d/dt, d²/dt², ...]}``.
        t : float
            Time (s).

        Returns
        -------
        ndarray, shape (n_signals,)
        """
        vals = reference(t)
        out = np.empty(len(self.signals))
        for i, (name, k) in enumerate(self.signals):
            try:
                out[i] = vals[name][k]
            except (KeyError, IndexError) as exc:
                raise ConstraintError(f"the reference gives no value for d^{k} {name}/dt^{k} (has {sorted(vals)})") from exc
        return out

    def constraint_terms(self, t: float, q: np.ndarray, qd: np.ndarray, reference: Reference) -> tuple[np.ndarray, np.ndarray]:
        """Numeric A_t, shape (n_c, n), and b_t, shape (n_c,), of Eq. (78) at (t, q, q').

        Parameters
        ----------
        t : float
            Time (s).
        q, qd : ndarray, shape (n,)
            Coordinates and velocities.
        reference : callable
            Reference provider, as for :meth:`reference_vector`.
        """
        k = self.kernels
        r = self.reference_vector(reference, t)
        return k["A"](t, q, qd, r), k["b"](t, q, qd, r).reshape(-1)

    def applied_force(self, t: float, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Numeric Q_b = applied forces + Q_r (Eq. (69)), shape (n,).

        Parameters
        ----------
        t : float
            Time (s).
        q, qd : ndarray, shape (n,)
            Coordinates and velocities.
        """
        return self.kernels["Q"](t, q, qd).reshape(-1)

    def control(
        self, t: float, q: np.ndarray, qd: np.ndarray, reference: Reference, *, on_singular: str = "raise"
    ) -> tuple[np.ndarray, np.ndarray]:
        """Numeric Q_t and u at (t, q, q'), Eqs. (81), (84).

        Parameters
        ----------
        t : float
            Time (s).
        q, qd : ndarray, shape (n,)
            Coordinates and velocities.
        reference : callable
            Reference provider, as for :meth:`reference_vector`.
        on_singular : {"raise", "least_squares"}
            At an inconsistent A_t q'' = b_t (or an unrealizable Q_t): raise, or
            apply the least-squares solution (a Monte-Carlo study of a law that
            is expected to fail uses this to record the torque it demands).

        Returns
        -------
        Q_t : ndarray, shape (n,)
        u : ndarray, shape (n_u,)

        Raises
        ------
        SingularConfigurationError
            Where A_t q'' = b_t is inconsistent (unbounded control force).
        UnrealizableTrajectoryError
            Where the inputs cannot produce Q_t.
        """
        if on_singular not in ("raise", "least_squares"):
            raise ValueError(f"on_singular must be 'raise' or 'least_squares', got {on_singular!r}")
        lsq = on_singular == "least_squares"
        k = self.kernels
        s = self.derivation.system
        A, b = self.constraint_terms(t, q, qd, reference)
        M = s.numeric.mass_matrix(t, q)
        Qb = self.applied_force(t, q, qd)
        try:
            res = udwadia_kalaba(
                M, Qb, A, b, rtol=self.singular_rtol, equilibrate=True, on_inconsistent="ignore" if lsq else "raise"
            )
        except InconsistentConstraintsError as exc:
            raise SingularConfigurationError(
                f"the tracking constraints are singular at t = {t:.6g}, q = {np.asarray(q).tolist()}, "
                f"qd = {np.asarray(qd).tolist()}: the prescribed motion needs an unbounded control force "
                f"there ({exc}). Choose a trajectory that avoids this configuration or a regular "
                "formulation of the virtual constraints"
            ) from exc
        # Q_t = M q'' - Q_b is a difference of terms of size ||M q''|| + ||Q_b||, computed
        # through a solve with condition number cond(K): judge B_u u = Q_t on that scale
        scale = float(np.linalg.norm(M @ res.qdd) + np.linalg.norm(Qb))
        cond = res.cond if np.isfinite(res.cond) else 1.0 / self.singular_rtol
        atol = (self.input_rtol + 10.0 * np.finfo(float).eps * cond) * scale
        try:
            rec = recover_inputs(k["B"](t, q), res.Qc, rtol=self.input_rtol, atol=np.inf if lsq else atol)
        except UnrealizableTrajectoryError as exc:
            raise UnrealizableTrajectoryError(f"at t = {t:.6g}, q = {np.asarray(q).tolist()}: {exc}") from exc
        if self.derivation.formulation == "augmented":  # w = [u; -λ_p]: keep the actuator part
            u = rec.u[: s.n_inputs]
            return s.numeric.input_influence(t, q) @ u, u
        return res.Qc, rec.u


@refuses_text(text=("on_singular",))
@dataclass(frozen=True, eq=False)
class TrackingController:
    """A tracking law bound to its reference: the controller ``u = law(t, q, qd)`` of Eq. (84).

    Parameters
    ----------
    law : NumericTrackingLaw
        Anything with the ``control(t, q, qd, reference, on_singular=...)`` method of
        :class:`NumericTrackingLaw` (a :class:`ukdyn.TrackingLaw` too).
    reference : callable or Plan
        A reference provider ``t -> {name: [value, d/dt, d²/dt²]}``, or any
        object with a ``reference`` method (a :class:`ukdyn.Plan`).
    on_singular : {"raise", "least_squares"}
        Passed to :meth:`NumericTrackingLaw.control`: at an inconsistent A_t q'' = b_t
        raise, or apply the least-squares force (it shows up as a torque spike
        instead of an exception, so that a Monte-Carlo study can record it).

    Raises
    ------
    ArgumentError
        When ``reference`` is neither callable nor has a callable ``reference``
        (a ``TypeError``), or ``on_singular`` is not one of the two choices.
    """

    law: NumericTrackingLaw
    reference: Callable[..., object]
    on_singular: str = "raise"

    def __post_init__(self) -> None:
        reference = self.reference
        provider = getattr(reference, "reference", None)
        if not callable(reference) and callable(provider):
            reference = provider
        if not callable(reference):
            raise ArgumentError(
                f"reference must be callable t -> {{name: [value, d/dt, d2/dt2]}} or a Plan, got {type(reference).__name__}"
            )
        object.__setattr__(self, "reference", reference)
        object.__setattr__(self, "on_singular", as_choice(self.on_singular, "on_singular", ("raise", "least_squares")))

    def force(self, t: float, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Q_t, shape (n,), Eq. (81), at (t, q, q').

        Parameters
        ----------
        t : float
            Time (s).
        q, qd : ndarray, shape (n,)
            Coordinates and velocities.
        """
        return self.law.control(t, q, qd, self.reference, on_singular=self.on_singular)[0]  # type: ignore[arg-type]

    def __call__(self, t: float, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """u, shape (n_u,), with B_u u = Q_t (Eq. (84)) at (t, q, q')."""
        return self.law.control(t, q, qd, self.reference, on_singular=self.on_singular)[1]  # type: ignore[arg-type]
