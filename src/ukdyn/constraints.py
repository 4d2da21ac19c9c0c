"""Holonomic, velocity and acceleration constraints and their index-one form.

Every constraint is brought to the acceleration level A q'' = b:

* holonomic f(q, t) = 0:   A_f = f_q,  b_f = -(f_q q')_q q' - 2 f_qt q' - f_tt   (Eqs. 13–14)
* velocity g(q, q', t) = 0: A_g = g_q', b_g = -g_q q' - g_t                      (Eqs. 15–16)
* acceleration h = A_h q'' - b_h = 0, linear in q''                               (Eq. 12)

and the groups are stacked in that order (Eq. 18).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable, Literal, Sequence

import numpy as np
import sympy as sp

from .coordinates import Coordinates
from .errors import ConstraintError, NotLinearInAccelerationError
from .expressions import as_expr, as_matrix
from .validation import as_groups, check_instance, refuses_text

__all__ = [
    "Constraint",
    "HolonomicConstraint",
    "VelocityConstraint",
    "AccelerationConstraint",
    "IndexOneForm",
    "index_one_form",
    "stack_index_one",
]

Kind = Literal["holonomic", "velocity", "acceleration"]
KIND_ORDER = {"holonomic": 0, "velocity": 1, "acceleration": 2}
"""Stacking order of the constraint kinds in A q'' = b (holonomic first, Eq. (18))."""


def _as_column(exprs: object, what: str) -> sp.Matrix:
    if isinstance(exprs, (sp.MatrixBase, np.ndarray, list, tuple)):
        mat = as_matrix(exprs, what)
        if mat.shape[1] != 1:
            if mat.shape[0] == 1:
                mat = mat.T
            else:
                raise ConstraintError(f"{what} must be a vector of expressions, got a {mat.shape} matrix")
        return mat
    if isinstance(exprs, sp.Basic):
        return sp.Matrix([exprs])
    as_expr(exprs, what)  # text and other non-SymPy values: the conversion's own message
    raise ConstraintError(f"{what} must be a SymPy expression or a list of them, got {type(exprs).__name__}")


def jacobian(exprs: sp.MatrixBase, variables: sp.MatrixBase) -> sp.Matrix:
    """∂exprs/∂variables, differentiating only by the variables an entry contains.

    Same result as ``Matrix.jacobian``; multibody constraint matrices are sparse
    (an N-link chain's joint rows touch two bodies), and skipping the structural
    zeros makes building a model with hundreds of coordinates practical.
    """
    e = as_matrix(exprs, "exprs")
    v = list(as_matrix(variables, "variables"))
    e = e.reshape(e.shape[0] * e.shape[1], 1)
    out = sp.zeros(e.shape[0], len(v))
    index = {x: j for j, x in enumerate(v)}
    for i, ex in enumerate(e):
        for x in ex.free_symbols & index.keys():
            out[i, index[x]] = sp.diff(ex, x)
    return out


@refuses_text(text=("groups",))
@dataclass(frozen=True)
class IndexOneForm:
    """A q'' = b for a group of constraints (Eq. 17).

    Attributes
    ----------
    A : sympy.Matrix, shape (m, n)
    b : sympy.Matrix, shape (m, 1)
    groups : tuple of (str, int)
        Name and number of rows of each stacked group.
    """

    A: sp.Matrix
    b: sp.Matrix
    groups: tuple[tuple[str, int], ...]

    def __post_init__(self) -> None:
        object.__setattr__(self, "A", as_matrix(self.A, "A"))
        object.__setattr__(self, "b", as_matrix(self.b, "b"))
        object.__setattr__(self, "groups", as_groups(self.groups, "groups"))

    @property
    def n_constraints(self) -> int:
        return int(self.A.shape[0])


@refuses_text(text=("name", "kind"))
@dataclass(frozen=True)
class Constraint:
    """Base of the three constraint kinds; use the concrete subclasses.

    Parameters
    ----------
    exprs : sympy.Matrix, shape (k, 1)
        The constraint functions that must vanish (a list or a scalar expression
        becomes a column).
    name : str
        Group name of these rows in A q'' = b (Eq. (18)); unique within a system.
    kind : {"holonomic", "velocity", "acceleration"}
        f(q, t) = 0 (Eq. (2)), g(q, q', t) = 0 (Eq. (3)) or h(q, q', q'', t) = 0
        (Eq. (4)).
    """

    exprs: sp.Matrix
    name: str
    kind: Kind = "holonomic"

    def __post_init__(self) -> None:
        if not isinstance(self.kind, str) or self.kind not in KIND_ORDER:
            raise ConstraintError(f"constraint kind must be one of {list(KIND_ORDER)}, got {self.kind!r:.60}")
        object.__setattr__(self, "exprs", _as_column(self.exprs, f"constraint {self.name!r}"))

    @property
    def size(self) -> int:
        return int(self.exprs.shape[0])

    def check_variables(self, coords: Coordinates) -> list[str]:
        """Problems with the variables this constraint uses (empty if none)."""
        free = self.exprs.free_symbols
        problems = []
        if self.kind == "holonomic":
            bad = free & (set(coords.qd) | set(coords.qdd))
            if bad:
                problems.append(
                    f"holonomic constraint {self.name!r} (Eq. 2) depends on velocities or "
                    f"accelerations {sorted(map(str, bad))}; declare it as a VelocityConstraint "
                    "or AccelerationConstraint"
                )
        elif self.kind == "velocity":
            bad = free & set(coords.qdd)
            if bad:
                problems.append(
                    f"velocity constraint {self.name!r} (Eq. 3) depends on accelerations "
                    f"{sorted(map(str, bad))}; declare it as an AccelerationConstraint"
                )
        return problems

    def check_linear(self, coords: Coordinates, A: sp.Matrix | None = None) -> list[str]:
        """Problems with the linearity in q'' of an acceleration constraint (empty if none, Eq. (12)).

        Parameters
        ----------
        coords : Coordinates
        A : sympy.Matrix, optional
            dh/dq'' when already computed.
        """
        if self.kind != "acceleration":
            return []
        first = jacobian(self.exprs, coords.qdd_vec) if A is None else A
        nonlinear = [s for s in jacobian(first, coords.qdd_vec) if sp.simplify(s) != 0]  # every d²h_i/dq''²
        if not nonlinear:
            return []
        return [
            f"acceleration constraint {self.name!r} is not linear in q'' "
            f"(Eq. 12 requires h = A_h q'' - b_h); e.g. d²h/dq''² contains {nonlinear[0]}. "
            "Rewrite it so that q'' appears only linearly"
        ]

    def index_one(self, coords: Coordinates) -> IndexOneForm:
        """A and b of this constraint at the acceleration level (Eqs. 12–16)."""
        problems = self.check_variables(coords)
        if problems:
            raise ConstraintError("; ".join(problems))
        q, qd, qdd, t = coords.q_vec, coords.qd_vec, coords.qdd_vec, coords.t
        e = self.exprs
        if self.kind == "holonomic":
            f_q = jacobian(e, q)
            A = f_q
            b = -jacobian(f_q * qd, q) * qd - 2 * f_q.diff(t) * qd - e.diff(t, 2)  # Eq. (14)
        elif self.kind == "velocity":
            A = jacobian(e, qd)
            b = -jacobian(e, q) * qd - e.diff(t)  # Eq. (16)
        else:
            A = jacobian(e, qdd)
            nonlinear = self.check_linear(coords, A)
            if nonlinear:
                raise NotLinearInAccelerationError("; ".join(nonlinear))
            zero = {s: 0 for s in coords.qdd}
            b = -e.subs(zero)  # h = A_h q'' - b_h
        return IndexOneForm(A=sp.Matrix(A), b=sp.Matrix(b), groups=((self.name, self.size),))


@refuses_text(text=("name",))
def HolonomicConstraint(f: object, name: str = "f") -> Constraint:
    """Holonomic constraint f(q, t) = 0, Eq. (2); rheonomic when f depends on t.

    Parameters
    ----------
    f : sympy expression, list of expressions or sympy.Matrix, shape (n_f,)
        The functions f(q, t) of the coordinates and time that must vanish.
    name : str
        Group name of the rows (unique within a system).
    """
    return Constraint(exprs=f, name=name, kind="holonomic")  # type: ignore[arg-type]


@refuses_text(text=("name",))
def VelocityConstraint(g: object, name: str = "g") -> Constraint:
    """Velocity (nonholonomic) constraint g(q, q', t) = 0, Eq. (3); may be nonlinear in q'.

    Parameters
    ----------
    g : sympy expression, list of expressions or sympy.Matrix, shape (n_g,)
        The functions g(q, q', t) of coordinates, velocities and time that must vanish.
    name : str
        Group name of the rows (unique within a system).
    """
    return Constraint(exprs=g, name=name, kind="velocity")  # type: ignore[arg-type]


@refuses_text(text=("name",))
def AccelerationConstraint(h: object, name: str = "h") -> Constraint:
    """Acceleration constraint h(q, q', q'', t) = 0 linear in q'', Eqs. (4), (12).

    Parameters
    ----------
    h : sympy expression, list of expressions or sympy.Matrix, shape (n_h,)
        The functions h(q, q', q'', t), linear in the accelerations, that must vanish.
    name : str
        Group name of the rows (unique within a system).
    """
    return Constraint(exprs=h, name=name, kind="acceleration")  # type: ignore[arg-type]


def stack_index_one(forms: Sequence[IndexOneForm], n: int) -> IndexOneForm:
    """Stack index-one forms into one A q'' = b (Eq. 18)."""
    if not forms:
        return IndexOneForm(A=sp.zeros(0, n), b=sp.zeros(0, 1), groups=())
    A = sp.Matrix.vstack(*[f.A for f in forms])
    b = sp.Matrix.vstack(*[f.b for f in forms])
    groups = tuple(g for f in forms for g in f.groups)
    return IndexOneForm(A=A, b=b, groups=groups)


@refuses_text()
def index_one_form(constraints: Iterable[Constraint], coords: Coordinates) -> IndexOneForm:
    """Index-one form of a list of constraints, ordered f, g, h as in Eq. (18).

    Constraints of the same kind keep their given order.  Group names must be
    unique.

    Parameters
    ----------
    constraints : iterable of Constraint
        Holonomic, velocity and acceleration constraints in any order.
    coords : Coordinates
        The coordinates q, q', q'' and time t the constraints are written in.

    Returns
    -------
    IndexOneForm
        A (n_c, n) and b (n_c, 1) of A q'' = b with the rows of each group.
    """
    check_instance(coords, Coordinates, "coords")
    constraints = list(constraints)
    for c in constraints:
        check_instance(c, Constraint, "constraints[]")
    cons = sorted(constraints, key=lambda c: KIND_ORDER[c.kind])
    names = [c.name for c in cons]
    dup = {n for n in names if names.count(n) > 1}
    if dup:
        raise ConstraintError(f"constraint names must be unique, repeated: {sorted(dup)}")
    return stack_index_one([c.index_one(coords) for c in cons], coords.n)
