"""The symbolic half of inverse dynamics: a tracking problem derived once, frozen.

Given a plant and the virtual constraints of a prescribed motion,
:class:`TrackingDerivation` chooses the formulation and derives, in closed
form, every piece of the tracking law of Sections 2.3 and 3.5 of the paper:

* Q_r, the Udwadia–Kalaba force of the physical constraints (Eq. (51)), and
  Q_b = Q_σ + Q_r (Eq. (69));
* N_u = ker(B_uᵀ) (Eqs. (29)–(32), (72)) and the underactuation constraint
  h_t = N_uᵀ (M q'' - Q_b) = 0 of the UEP (Eqs. (33)–(39), (75));
* the standard form A_t q'' = b_t (Eqs. (17)–(19)) of the UEP rows stacked on
  the virtual constraints (Eqs. (76)–(80));
* the control force of the central equations (Eqs. (22)–(27)),
  Q_t = A_tᵀ K⁺ (b_t - A_t M⁻¹ Q_b) with K = A_t M⁻¹ A_tᵀ (Eq. (81); for the
  unicycle Eqs. (82)–(83)), and the inputs u_t with B_u u_t = Q_t (the
  unicycle's Eqs. (84)–(88));
* the reference signals (prescribed functions of t and their derivative
  orders) that a numeric law must be given.

Nothing here is numeric: evaluating the law is the job of
:class:`ukdyn.tracking_numeric.NumericTrackingLaw`.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import sympy as sp
from sympy.matrices.exceptions import NonInvertibleMatrixError

from .compile import reference_signals
from .constraints import Constraint, IndexOneForm, stack_index_one
from .errors import ArgumentError, ModelError, UnrealizableTrajectoryError
from .expressions import as_matrix
from .model import MechanicalSystem
from .symbolic import simplify_matrix, symbolic_udwadia_kalaba
from .underactuation import input_null_space, underactuation_constraint
from .validation import as_bool, refuses_text

__all__ = ["TrackingDerivation", "choose_formulation", "FORMULATIONS"]

FORMULATIONS = ("auto", "eliminate", "augmented")
"""The formulations a tracking problem may ask for (see :class:`TrackingDerivation`)."""


def choose_formulation(system: MechanicalSystem, requested: str) -> str:
    """The formulation in use for ``requested`` on ``system``: ``"eliminate"`` or ``"augmented"``.

    The paper's elimination of the physical constraints (Q_b = Q_σ + Q_r,
    Eq. (69)) is exact when the actuators do no work against them,
    A_p M⁻¹ B_u = 0: then Q_r (Eq. (51)) does not depend on u.

    Parameters
    ----------
    system : MechanicalSystem
        The plant, with its input matrix B_u.
    requested : {"auto", "eliminate", "augmented"}
        ``"auto"`` gives ``"eliminate"`` where it applies and ``"augmented"``
        elsewhere.

    Raises
    ------
    ModelError
        For ``"eliminate"`` where A_p M⁻¹ B_u ≠ 0.
    """
    if not system.constraints:
        return "eliminate"
    work = simplify_matrix(system.index_one.A * system.mass_matrix.LUsolve(system.input_matrix))
    acts_against = any(e != 0 for e in work)
    if requested == "eliminate" and acts_against:
        raise ModelError(
            "the actuators act against the physical constraints (A_p M⁻¹ B_u ≠ 0: "
            f"{list(work)}), so the constraint force depends on u and the elimination "
            "of Eq. (69) does not apply; use formulation='augmented'"
        )
    if requested == "augmented" or (requested == "auto" and acts_against):
        return "augmented"
    return "eliminate"


@refuses_text(text=("formulation",))
@dataclass(frozen=True, eq=False)
class TrackingDerivation:
    """A tracking problem derived symbolically: UEP + Udwadia–Kalaba (Eqs. (67)–(88)).

    Immutable: the fields are checked once at construction; the derived closed
    forms (every property below) are computed on first access and cached.

    Parameters
    ----------
    system : MechanicalSystem
        The plant with physical constraints and an input matrix B_u.
    trajectory : sequence of Constraint
        Virtual constraints of the prescribed motion (Eqs. (76)–(77)), with
        the prescribed functions written as undefined SymPy functions of t.
    null_space : sympy.Matrix, optional
        Basis of ker(B_uᵀ) to use (default :func:`~ukdyn.underactuation.input_null_space`,
        Eq. (72)).
    on_manifold : bool
        Write Q_r in its on-manifold form (terms that vanish where the
        physical constraints hold are dropped), as the paper's Eq. (51).
    formulation : {"auto", "eliminate", "augmented"}
        ``"eliminate"`` is the paper's: physical constraints replaced by Q_r
        (valid when A_p M⁻¹ B_u = 0).  ``"augmented"`` treats the physical
        constraint forces as further unknown inputs: B_ext = [B_u, A_pᵀ],
        UEP with N = ker(B_extᵀ), constraints [A_p; Nᵀ M; A_v] q'' = [b_p;
        Nᵀ Q_b; b_v], and u from B_ext w = Q_c.  ``"auto"`` picks
        ``"eliminate"`` when it applies (:func:`choose_formulation`).  After
        construction the field holds the formulation in use.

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
    on_manifold: bool = True
    formulation: str = "auto"

    def __post_init__(self) -> None:
        sysm = self.system
        if not isinstance(sysm, MechanicalSystem):
            raise ArgumentError(f"system must be a MechanicalSystem, got {type(sysm).__name__}")
        if self.null_space is not None:
            object.__setattr__(self, "null_space", as_matrix(self.null_space, "null_space"))
        object.__setattr__(self, "on_manifold", as_bool(self.on_manifold, "on_manifold"))
        problems = []
        if sysm.input_matrix is None:
            problems.append(f"system {sysm.name!r} has no input_matrix B_u; inverse dynamics needs actuators")
        traj = tuple(self.trajectory) if not isinstance(self.trajectory, Constraint) else (self.trajectory,)
        for c in traj:
            if not isinstance(c, Constraint):
                problems.append(f"trajectory items must be Constraint objects, got {type(c).__name__}")
            else:
                problems.extend(c.check_variables(sysm.coords))
        if not isinstance(self.formulation, str) or self.formulation not in FORMULATIONS:
            problems.append(f"formulation must be 'auto', 'eliminate' or 'augmented', got {self.formulation!r}")
        if problems:
            raise ModelError("invalid tracking problem:\n  - " + "\n  - ".join(problems))
        object.__setattr__(self, "trajectory", traj)
        chosen = choose_formulation(sysm, self.formulation)
        object.__setattr__(self, "formulation", chosen)
        n = sysm.n
        n_rows = sum(c.size for c in traj) + self.kernel.shape[1]
        if chosen == "augmented":
            n_rows += sysm.index_one.n_constraints
        if n_rows > n:
            raise UnrealizableTrajectoryError(
                f"the prescribed motion over-determines {sysm.name!r}: {sum(c.size for c in traj)} virtual "
                f"constraint(s) + {self.kernel.shape[1]} underactuation constraint(s)"
                + (f" + {sysm.index_one.n_constraints} physical" if chosen == "augmented" else "")
                + f" > n = {n} coordinates. The {sysm.n_inputs} input(s) can impose at most "
                f"{n - n_rows + sum(c.size for c in traj)} independent coordinate(s); prescribe fewer"
            )

    @cached_property
    def physical_constraint_force(self) -> sp.Matrix:
        """Q_r: Udwadia–Kalaba force of the physical constraints, Eq. (51)
        (zero in the augmented formulation, where it is an unknown input)."""
        if self.formulation == "augmented":
            return sp.zeros(self.system.n, 1)
        return self.system.constraint_force(on_manifold=self.on_manifold)

    @cached_property
    def total_force(self) -> sp.Matrix:
        """Q_b = applied forces + Q_r, Eq. (69)."""
        return simplify_matrix(self.system.forces + self.physical_constraint_force)

    @cached_property
    def extended_input_matrix(self) -> sp.Matrix:
        """B_u, or [B_u, A_pᵀ] in the augmented formulation."""
        B = self.system.input_matrix
        if self.formulation == "augmented":
            return sp.Matrix.hstack(B, self.system.index_one.A.T)
        return B

    @cached_property
    def kernel(self) -> sp.Matrix:
        """N_u = ker(B_uᵀ), Eqs. (29)–(32), (72) (ker(B_extᵀ) in the augmented formulation)."""
        if self.null_space is not None:
            return as_matrix(self.null_space, "null_space")
        return input_null_space(self.extended_input_matrix)

    @cached_property
    def underactuation(self) -> Constraint | None:
        """UEP constraint h_t = N_uᵀ (M q'' - Q_b) = 0, Eqs. (33)–(39), (75); None if fully actuated."""
        if self.kernel.shape[1] == 0:
            return None
        s = self.system
        return underactuation_constraint(
            s.mass_matrix, self.total_force, self.extended_input_matrix, s.coords, name="uep", null_space=self.kernel
        )

    @cached_property
    def index_one(self) -> IndexOneForm:
        """A_t q'' = b_t in the standard form of Eqs. (17)–(18): UEP rows then trajectory rows,
        Eqs. (78)–(80) (physical rows first in the augmented formulation)."""
        c = self.system.coords
        forms = [self.system.index_one] if self.formulation == "augmented" else []
        forms += [self.underactuation.index_one(c)] if self.underactuation is not None else []
        forms += [tc.index_one(c) for tc in self.trajectory]
        return stack_index_one(forms, c.n)

    @cached_property
    def _constraint_force(self) -> sp.Matrix:
        """Q_c = A_tᵀ K⁺ (b_t - A_t M⁻¹ Q_b), Eqs. (25)–(26): B_ext w in the augmented formulation."""
        form = self.index_one
        return symbolic_udwadia_kalaba(self.system.mass_matrix, self.total_force, form.A, form.b).Qc

    @cached_property
    def inputs(self) -> sp.Matrix:
        """Closed-form inputs u_t with B_u u_t = Q_t (least squares): for the unicycle the wheel
        torques of Eqs. (87)–(88), from the transformed inputs v_t of Eqs. (84)–(86)."""
        B = self.extended_input_matrix
        try:
            BtB_inv = (B.T * B).inv()
        except NonInvertibleMatrixError:
            what = "B_u" if self.formulation == "eliminate" else "B_ext = [B_u, A_pᵀ]"
            raise ModelError(
                f"the input matrix {what} of {self.system.name!r} has dependent columns: rank "
                f"{B.rank(simplify=True)} < {B.shape[1]} columns, so the inputs u of B_u u = Q_t (Eq. (84)) "
                "are not unique; remove or combine the redundant actuators"
            ) from None
        w = BtB_inv * B.T * self._constraint_force
        return simplify_matrix(w[: self.system.n_inputs, :])

    @cached_property
    def control_force(self) -> sp.Matrix:
        """Closed-form Q_t = A_tᵀ K⁺ (b_t - A_t M⁻¹ Q_b), Eqs. (26), (81)–(83) (B_u u_t when augmented)."""
        if self.formulation == "augmented":
            return simplify_matrix(self.system.input_matrix * self.inputs)
        return self._constraint_force

    @cached_property
    def signals(self) -> tuple[tuple[str, int], ...]:
        """Reference signals (function name, derivative order) that A_t and b_t contain."""
        f = self.index_one
        return reference_signals([*f.A, *f.b], self.system.coords.t)

    def closed_forms(self) -> dict[str, sp.Basic]:
        """The derived closed forms keyed by the paper's equation labels.

        Keys ``"Q_r (51)"``, ``"Q_b (69)"``, ``"N_u (72)"``, ``"h_t (75)"`` (when
        underactuated), ``"A_t (79)"``, ``"b_t (80)"``, ``"Q_t (81)"``, ``"u_t (87)"``.
        """
        form = self.index_one
        out = {"Q_r (51)": self.physical_constraint_force, "Q_b (69)": self.total_force, "N_u (72)": self.kernel}
        if self.underactuation is not None:
            out["h_t (75)"] = self.underactuation.exprs
        out.update({"A_t (79)": form.A, "b_t (80)": form.b, "Q_t (81)": self.control_force, "u_t (87)": self.inputs})
        return out

    def __repr__(self) -> str:
        names = [c.name for c in self.trajectory]
        return f"TrackingDerivation(system={self.system.name!r}, trajectory={names}, formulation={self.formulation!r})"
