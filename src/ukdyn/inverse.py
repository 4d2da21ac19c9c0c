"""Inverse dynamics: prescribed motion as virtual constraints, control as constraint force.

Section 2.3 and 3.5 of the paper.  The physical constraints of the plant are
first replaced by their Udwadia–Kalaba force Q_r (Eq. (51)), so that the total
applied force is Q_b = Q_σ + Q_r (Eq. (69)).  The underactuation becomes the UEP
constraint N_uᵀ (M q'' - Q_b) = 0 (Eqs. (33)–(35)), the prescribed motion the
virtual constraints f_t(q, t) = 0 (Eq. (76)).  Together A_t q'' = b_t
(Eqs. (78)–(80)), and the Udwadia–Kalaba constraint force is the control
Q_t (Eq. (81)); the inputs follow from B_u u = Q_t (Eq. (84)).

This elimination of the physical constraints is exact when the actuators do no
work against them, A_p M⁻¹ B_u = 0 (then Q_r does not depend on u, as for the
rolling unicycle); :func:`~ukdyn.tracking_derivation.choose_formulation` checks
it and otherwise treats the physical constraint forces as further unknowns.

:class:`TrackingLaw` is the entry point.  The symbolic derivation lives in
:mod:`ukdyn.tracking_derivation`, its numeric evaluation (and how singular
configurations are handled) in :mod:`ukdyn.tracking_numeric`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import Callable, Mapping, Sequence

import numpy as np
import sympy as sp

from .constraints import Constraint, IndexOneForm
from .errors import ArgumentError
from .expressions import as_matrix
from .model import MechanicalSystem
from .tracking_derivation import TrackingDerivation
from .tracking_numeric import NumericTrackingLaw, TrackingController
from .validation import as_bool, as_float, as_tolerance, refuses_text

__all__ = ["TrackingLaw", "Reference"]

Reference = Callable[[float], Mapping[str, Sequence[float]]]
"""``reference(t) -> {name: [value, d/dt, d²/dt², ...]}`` for every prescribed function."""


@refuses_text(text=("formulation",))
@dataclass(frozen=True, eq=False)
class TrackingLaw:
    """UEP + Udwadia–Kalaba inverse-dynamics tracking law (Eqs. (67)–(88)).

    The entry point of inverse dynamics, in three parts with one job each:
    :attr:`derivation`, the frozen symbolic derivation
    (:class:`~ukdyn.tracking_derivation.TrackingDerivation`: formulation,
    Q_r, Q_b, N_u, h_t, A_t q'' = b_t, Q_t, u_t, reference signals);
    :attr:`numeric`, the compiled numeric law
    (:class:`~ukdyn.tracking_numeric.NumericTrackingLaw`: :meth:`control`,
    :meth:`constraint_terms`, :meth:`applied_force`, :meth:`reference_vector`);
    and :meth:`controller`, which binds the numeric law to a reference
    (:class:`~ukdyn.tracking_numeric.TrackingController`).  The attributes
    below read through to those parts.

    Parameters
    ----------
    system : MechanicalSystem
        The plant with physical constraints and an input matrix B_u.
    trajectory : sequence of Constraint
        Virtual constraints of the prescribed motion, e.g.
        ``HolonomicConstraint([x - xi(t), theta - phi(t)])`` (Eq. (77)), with
        the prescribed functions written as undefined SymPy functions of t.
    null_space : sympy.Matrix, optional
        Basis of ker(B_uᵀ) to use (default :func:`input_null_space`, Eq. (72)).
    singular_rtol : float
        Pseudoinverse tolerance on the singular values of the row-equilibrated
        K (see :mod:`ukdyn.tracking_numeric`).
    input_rtol : float
        Relative residual allowed in B_u u = Q_t.
    on_manifold : bool
        Write Q_r in its on-manifold form (terms that vanish where the
        physical constraints hold are dropped), as the paper's Eq. (51).
    formulation : {"auto", "eliminate", "augmented"}
        ``"eliminate"`` is the paper's: physical constraints replaced by Q_r
        (valid when A_p M⁻¹ B_u = 0).  ``"augmented"`` treats the physical
        constraint forces as further unknown inputs: B_ext = [B_u, A_pᵀ],
        UEP with N = ker(B_extᵀ), constraints [A_p; Nᵀ M; A_v] q'' = [b_p;
        Nᵀ Q_b; b_v], and u from B_ext w = Q_c.  ``"auto"`` picks
        ``"eliminate"`` when it applies.  After construction the attribute
        holds the formulation in use.

    Attributes
    ----------
    derivation : TrackingDerivation
        The symbolic derivation, built (and checked) at construction.
    numeric : NumericTrackingLaw
        The numeric law, built on first use.

    Raises
    ------
    ModelError
        Missing actuators, malformed constraints, or ``"eliminate"`` where
        the actuators act against the physical constraints.
    UnrealizableTrajectoryError
        When the virtual and underactuation constraints outnumber the
        coordinates (more prescribed coordinates than the inputs can impose).
    """

    system: MechanicalSystem
    trajectory: tuple[Constraint, ...]
    null_space: sp.Matrix | None = None
    singular_rtol: float = 1e-12
    input_rtol: float = 1e-8
    on_manifold: bool = True
    formulation: str = "auto"
    derivation: TrackingDerivation = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if not isinstance(self.system, MechanicalSystem):
            raise ArgumentError(f"system must be a MechanicalSystem, got {type(self.system).__name__}")
        if self.null_space is not None:
            object.__setattr__(self, "null_space", as_matrix(self.null_space, "null_space"))
        object.__setattr__(self, "singular_rtol", as_tolerance(self.singular_rtol, "singular_rtol"))
        object.__setattr__(self, "input_rtol", as_float(self.input_rtol, "input_rtol", low=0.0))
        object.__setattr__(self, "on_manifold", as_bool(self.on_manifold, "on_manifold"))
        d = TrackingDerivation(
            system=self.system,
            trajectory=self.trajectory,
            null_space=self.null_space,
            on_manifold=self.on_manifold,
            formulation=self.formulation,
        )
        object.__setattr__(self, "derivation", d)
        object.__setattr__(self, "trajectory", d.trajectory)
        object.__setattr__(self, "formulation", d.formulation)

    @cached_property
    def numeric(self) -> NumericTrackingLaw:
        """The compiled numeric law of :attr:`derivation` with this law's tolerances."""
        return NumericTrackingLaw(self.derivation, singular_rtol=self.singular_rtol, input_rtol=self.input_rtol)

    # ---------------------------------------------------------------- symbolic (the derivation)
    @property
    def physical_constraint_force(self) -> sp.Matrix:
        """Q_r: Udwadia–Kalaba force of the physical constraints, Eq. (51)
        (zero in the augmented formulation, where it is an unknown input)."""
        return self.derivation.physical_constraint_force

    @property
    def total_force(self) -> sp.Matrix:
        """Q_b = applied forces + Q_r, Eq. (69)."""
        return self.derivation.total_force

    @property
    def extended_input_matrix(self) -> sp.Matrix:
        """B_u, or [B_u, A_pᵀ] in the augmented formulation."""
        return self.derivation.extended_input_matrix

    @property
    def kernel(self) -> sp.Matrix:
        """N_u = ker(B_uᵀ), Eq. (72) (ker(B_extᵀ) in the augmented formulation)."""
        return self.derivation.kernel

    @property
    def underactuation(self) -> Constraint | None:
        """UEP constraint h_t = N_uᵀ (M q'' - Q_b) = 0, Eq. (75); None if fully actuated."""
        return self.derivation.underactuation

    @property
    def index_one(self) -> IndexOneForm:
        """A_t q'' = b_t: UEP rows then trajectory rows, Eqs. (78)–(80)
        (physical rows first in the augmented formulation)."""
        return self.derivation.index_one

    @property
    def inputs(self) -> sp.Matrix:
        """Closed-form inputs u_t with B_u u_t = Q_t (least squares), Eq. (87)."""
        return self.derivation.inputs

    @property
    def control_force(self) -> sp.Matrix:
        """Closed-form Q_t = A_tᵀ K⁺ (b_t - A_t M⁻¹ Q_b), Eq. (81) (B_u u_t when augmented)."""
        return self.derivation.control_force

    @property
    def signals(self) -> tuple[tuple[str, int], ...]:
        """Reference signals (function name, derivative order) the law needs."""
        return self.derivation.signals

    def closed_forms(self) -> dict[str, sp.Basic]:
        """The derived closed forms keyed by the paper's equation labels."""
        return self.derivation.closed_forms()

    def __repr__(self) -> str:
        names = [c.name for c in self.trajectory]
        return (
            f"TrackingLaw(system={self.system.name!r}, trajectory={names}, formulation={self.formulation!r}, "
            f"signals={[f'd^{k} {nm}' if k else nm for nm, k in self.signals]})"
        )

    # ---------------------------------------------------------------- numeric (the numeric law)
    def reference_vector(self, reference: Reference, t: float) -> np.ndarray:
        """Values of :attr:`signals` at t from a reference provider
        (:meth:`NumericTrackingLaw.reference_vector`)."""
        return self.numeric.reference_vector(reference, t)

    def constraint_terms(self, t: float, q: np.ndarray, qd: np.ndarray, reference: Reference) -> tuple[np.ndarray, np.ndarray]:
        """Numeric A_t, shape (n_c, n), and b_t, shape (n_c,), of Eq. (78) at (t, q, q')."""
        return self.numeric.constraint_terms(t, q, qd, reference)

    def applied_force(self, t: float, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Numeric Q_b = applied forces + Q_r (Eq. (69)), shape (n,)."""
        return self.numeric.applied_force(t, q, qd)

    def control(
        self, t: float, q: np.ndarray, qd: np.ndarray, reference: Reference, *, on_singular: str = "raise"
    ) -> tuple[np.ndarray, np.ndarray]:
        """Numeric Q_t and u at (t, q, q'), Eqs. (81), (84).

        Parameters
        ----------
        t, q, qd
            Time and state.
        reference : callable
            Reference provider (:data:`Reference`).
        on_singular : {"raise", "least_squares"}
            At an inconsistent A_t q'' = b_t (or an unrealizable Q_t): raise, or
            apply the least-squares solution (see :meth:`NumericTrackingLaw.control`).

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
        return self.numeric.control(t, q, qd, reference, on_singular=on_singular)

    def controller(self, reference: "Reference | object") -> Callable[[float, np.ndarray, np.ndarray], np.ndarray]:
        """A controller ``u = law(t, q, qd)`` for :func:`ukdyn.simulate`
        (a :class:`~ukdyn.tracking_numeric.TrackingController`).

        ``reference`` is a reference provider, or any object with a
        ``reference`` method (a :class:`ukdyn.Plan`).
        """
        return TrackingController(self.numeric, reference)  # type: ignore[arg-type]
