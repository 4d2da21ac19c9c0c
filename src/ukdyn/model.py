"""Mechanical system descriptions: symbolic (SymPy) and numeric (callables).

A model is a frozen description (convention 2 of the style guide): it never
stores a state.  Both kinds expose the same numeric evaluation
``evaluate(t, q, qd) -> SystemTerms``, which is what the Udwadia–Kalaba solve,
the simulator and the controllers consume.
"""

from __future__ import annotations

from contextvars import ContextVar
from dataclasses import dataclass, field, fields, replace
from functools import cached_property
from typing import TYPE_CHECKING, Callable, Mapping, cast

import numpy as np
import sympy as sp

from .constraints import Constraint, IndexOneForm, index_one_form, jacobian
from .coordinates import Coordinates
from .errors import (
    ArgumentError,
    ConstraintError,
    InvalidSystemError,
    ModelError,
    NotLinearInAccelerationError,
    ParameterError,
    ShapeError,
    UkdynError,
    invalid_system_error,
)
from .expressions import refuse_text
from .expressions import as_matrix
from .lambdify import numeric_function
from .parameters import resolve_parameters
from .validation import as_groups, refuses_text

if TYPE_CHECKING:
    from .compile import Kernel

__all__ = [
    "MechanicalSystem",
    "ModelProblem",
    "NumericSystem",
    "SystemTerms",
    "as_numeric",
    "asymmetric_entries",
    "validate_system",
]

# names of MechanicalSystem checks that with_() may skip (the fields they read are unchanged)
_TRUSTED: ContextVar[frozenset[str]] = ContextVar("ukdyn_model_trusted", default=frozenset())


def asymmetric_entries(M: sp.MatrixBase, *, points: int = 3, seed: int = 0, rtol: float = 1e-9) -> list[tuple[int, int]]:
    """The index pairs (i, j), i < j, where M[i, j] ≢ M[j, i].

    Numbers first: each difference d_ij = M[i, j] - M[j, i] that is not
    structurally zero is evaluated, together with |M[i, j]| + |M[j, i]|, at
    ``points`` random values (uniform in [0.5, 1.5]) of every free symbol
    (coordinates, time and parameters alike).  A pair whose difference is
    below ``rtol`` of that scale at every point is symmetric; one above
    ``1e3 * rtol`` at a point where everything is finite is not.  Only the
    pairs in between, or where an evaluation is not finite or real, go to
    ``sympy.simplify`` (a nonzero expression that vanishes at three random
    points to nine digits is not expected).

    Parameters
    ----------
    M : sympy.Matrix, shape (n, n)
    points : int
        Number of random evaluation points.
    seed : int
        Seed of the evaluation points (the check is deterministic).
    rtol : float

    Returns
    -------
    list of (int, int)
    """
    import mpmath

    n = M.shape[0]
    pairs = [(i, j) for i in range(n) for j in range(i + 1, n) if (M[i, j] - M[j, i]) != 0]
    if not pairs:
        return []
    syms = sorted(set().union(*(M[i, j].free_symbols | M[j, i].free_symbols for i, j in pairs)), key=str)
    rng = np.random.default_rng(seed)
    diffs = [M[i, j] - M[j, i] for i, j in pairs]
    scales = [abs(M[i, j]) + abs(M[j, i]) for i, j in pairs]
    try:
        fn = numeric_function(syms, [diffs, scales], cse=True, backend="mpmath")
    except Exception:  # noqa: BLE001 - an expression mpmath cannot print: decide symbolically
        return sorted(p for p, d in zip(pairs, diffs) if sp.simplify(d) != 0)
    doubtful: list[int] = []
    out: list[tuple[int, int]] = []
    verdict = [0] * len(pairs)  # 0 zero so far, 1 nonzero, 2 in doubt
    with mpmath.workdps(30):
        for _ in range(points):
            vals = [mpmath.mpf(float(v)) for v in rng.uniform(0.5, 1.5, len(syms))]
            try:
                d, sc = fn(*vals)
            except Exception:  # noqa: BLE001 - any failure to evaluate leaves the pairs in doubt
                verdict = [2 if v == 0 else v for v in verdict]
                continue
            for k, (dk, sk) in enumerate(zip(d, sc)):
                if verdict[k] == 1:
                    continue
                try:
                    dk, sk = complex(dk), float(abs(complex(sk)))
                except (TypeError, ValueError):
                    verdict[k] = 2
                    continue
                if not (np.isfinite(dk.real) and np.isfinite(dk.imag) and np.isfinite(sk)):
                    verdict[k] = 2
                elif abs(dk) > 1e3 * rtol * max(sk, 1e-300):
                    verdict[k] = 1
                elif abs(dk) > rtol * sk:
                    verdict[k] = 2
    for k, pair in enumerate(pairs):
        if verdict[k] == 1:
            out.append(pair)
        elif verdict[k] == 2:
            doubtful.append(k)
    for k in doubtful:
        if sp.simplify(diffs[k]) != 0:
            out.append(pairs[k])
    return sorted(out)


@dataclass(frozen=True, eq=False)
class SystemTerms:
    """Numeric terms of Eq. (19) at one (t, q, q').

    Attributes
    ----------
    M : ndarray, shape (n, n)
        Mass matrix.
    Q : ndarray, shape (n,)
        Applied generalized force Q_b.
    A : ndarray, shape (n_c, n)
    b : ndarray, shape (n_c,)
        Index-one constraints A q'' = b (Eq. 17).
    groups : tuple of (str, int)
        Row groups of A.
    """

    M: np.ndarray
    Q: np.ndarray
    A: np.ndarray
    b: np.ndarray
    groups: tuple[tuple[str, int], ...]


@refuses_text(text=("name", "coordinate_names", "input_names", "groups"))
@dataclass(frozen=True, eq=False)
class NumericSystem:
    """A mechanical system given by plain numeric callables.

    Parameters
    ----------
    n : int
        Number of generalized coordinates.
    mass_matrix : callable ``(t, q) -> ndarray (n, n)``
        M(q, t).
    forces : callable ``(t, q, qd) -> ndarray (n,)``
        Applied generalized force Q_b(q, q', t).
    constraints : callable ``(t, q, qd) -> (A, b)``, optional
        Index-one constraints A (n_c, n), b (n_c,), Eq. (17).
    groups : sequence of (str, int), optional
        Names and row counts of the constraint groups returned by ``constraints``.
    input_matrix : callable ``(t, q) -> ndarray (n, n_u)``, optional
        Input influence matrix B_u(q, t) of Eq. (29).
    position_residual : callable ``(t, q) -> ndarray``, optional
        f(q, t) for drift monitoring.
    velocity_residual : callable ``(t, q, qd) -> ndarray``, optional
        g(q, q', t) for drift monitoring (holonomic f_q q' + f_t included if wanted).
    coordinate_names : sequence of str, optional
    input_names : sequence of str, optional
    name : str
    """

    n: int
    mass_matrix: Callable[[float, np.ndarray], np.ndarray]
    forces: Callable[[float, np.ndarray, np.ndarray], np.ndarray]
    constraints: Callable[[float, np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]] | None = None
    groups: tuple[tuple[str, int], ...] = ()
    input_matrix: Callable[[float, np.ndarray], np.ndarray] | None = None
    position_residual: Callable[[float, np.ndarray], np.ndarray] | None = None
    velocity_residual: Callable[[float, np.ndarray, np.ndarray], np.ndarray] | None = None
    coordinate_names: tuple[str, ...] = ()
    input_names: tuple[str, ...] = ()
    name: str = "system"

    def __post_init__(self) -> None:
        problems, normalized = _numeric_checks(self)
        if problems:
            raise _invalid(f"invalid NumericSystem {self.name!r}", problems)
        for attr, value in normalized.items():
            object.__setattr__(self, attr, value)

    @property
    def n_inputs(self) -> int:
        """n_u: the number of input names, else the columns of B_u(0, 0) (0 without B_u)."""
        if self.input_names:
            return len(self.input_names)
        if self.input_matrix is None:
            return 0
        try:
            B = np.asarray(self.input_matrix(0.0, np.zeros(self.n)), dtype=float)
        except Exception as exc:
            raise ModelError(
                f"system {self.name!r}: cannot size the inputs from input_matrix(0, 0) ({exc}); give input_names"
            ) from exc
        if B.ndim != 2 or B.shape[0] != self.n:
            raise ShapeError(f"input_matrix of {self.name!r} must return shape ({self.n}, n_u), got {B.shape}")
        return int(B.shape[1])

    def evaluate(self, t: float, q: np.ndarray, qd: np.ndarray) -> SystemTerms:
        """M, Q_b, A, b at (t, q, q'), with shapes checked."""
        n = self.n
        M = np.asarray(self.mass_matrix(t, q), dtype=float)
        Q = np.asarray(self.forces(t, q, qd), dtype=float).reshape(-1)
        if M.shape != (n, n):
            raise ShapeError(f"{self.name}: mass_matrix returned shape {M.shape}, expected ({n}, {n})")
        if Q.shape != (n,):
            raise ShapeError(f"{self.name}: forces returned shape {Q.shape}, expected ({n},)")
        if self.constraints is None:
            A, b = np.zeros((0, n)), np.zeros(0)
        else:
            A, b = self.constraints(t, q, qd)
            A = np.asarray(A, dtype=float)
            b = np.asarray(b, dtype=float).reshape(-1)
            if A.ndim != 2 or A.shape[1] != n or b.shape != (A.shape[0],):
                raise ShapeError(f"{self.name}: constraints returned A {A.shape}, b {b.shape}; expected (n_c, {n}) and (n_c,)")
        groups = self.groups or ((("constraints", A.shape[0]),) if A.shape[0] else ())
        return SystemTerms(M=M, Q=Q, A=A, b=b, groups=groups)

    def input_influence(self, t: float, q: np.ndarray) -> np.ndarray:
        """B_u(q, t), shape (n, n_u), Eq. (29)."""
        if self.input_matrix is None:
            raise ModelError(f"{self.name}: no input_matrix (B_u) was given, the system has no actuators")
        B = np.asarray(self.input_matrix(t, q), dtype=float)
        if B.ndim != 2 or B.shape[0] != self.n:
            raise ShapeError(f"{self.name}: input_matrix returned shape {B.shape}, expected ({self.n}, n_u)")
        return B


# no @refuses_text: validate_system refuses text in every field itself, listed with the other problems
@dataclass(frozen=True, eq=False)
class MechanicalSystem:
    """A symbolic mechanical system M(q,t) q'' = Q_b(q,q',t) + Q_c (+ B_u u).

    Parameters
    ----------
    coords : Coordinates
        q, q', q'', t (see :func:`ukdyn.coordinates`).
    mass_matrix : sympy.Matrix, shape (n, n)
        M(q, t), Eq. (1).
    forces : sympy.Matrix, shape (n, 1)
        Applied generalized force Q_b(q, q', t), Eq. (1).
    parameters : mapping of Symbol or str to float
        Values of every other symbol.  Unknown names are rejected.
    constraints : sequence of Constraint
        Physical constraints of the three kinds, Eqs. (2)–(4).
    input_matrix : sympy.Matrix, shape (n, n_u), optional
        Input influence matrix B_u(q, t), Eq. (29).
    input_names : sequence of str, optional
        Names of the n_u inputs (default u1, u2, ...).
    name : str
    monitored : sequence of Constraint
        Constraints that are not enforced but whose residuals a simulation
        records (set by :meth:`eliminate_constraints`).
    """

    coords: Coordinates
    mass_matrix: sp.Matrix
    forces: sp.Matrix
    parameters: Mapping[sp.Symbol | str, float] = field(default_factory=dict)
    constraints: tuple[Constraint, ...] = ()
    input_matrix: sp.Matrix | None = None
    input_names: tuple[str, ...] = ()
    name: str = "system"
    monitored: tuple[Constraint, ...] = ()

    def __post_init__(self) -> None:
        problems, normalized = _mechanical_checks(
            self.coords,
            self.mass_matrix,
            self.forces,
            self.parameters,
            self.constraints,
            self.input_matrix,
            self.input_names,
            self.monitored,
        )
        if problems:
            raise _invalid(f"invalid model {self.name!r}", problems)
        for attr, value in normalized.items():
            object.__setattr__(self, attr, value)

    # ------------------------------------------------------------------ symbolic
    @property
    def n(self) -> int:
        return self.coords.n

    @property
    def n_inputs(self) -> int:
        return 0 if self.input_matrix is None else int(self.input_matrix.shape[1])

    @cached_property
    def index_one(self) -> IndexOneForm:
        """Stacked A q'' = b of the physical constraints, Eqs. (13)–(18)."""
        return index_one_form(self.constraints, self.coords)

    def velocity_level_constraints(self) -> list[sp.Expr]:
        """Physical constraints at the velocity level: f_q q' + f_t and g."""
        c = self.coords
        out: list[sp.Expr] = []
        for con in self.constraints:
            if con.kind == "holonomic":
                out.extend(jacobian(con.exprs, c.q_vec) * c.qd_vec + con.exprs.diff(c.t))
            elif con.kind == "velocity":
                out.extend(con.exprs)
        return out

    def constraint_force(self, *, on_manifold: bool = False, simplify: bool = True) -> sp.Matrix:
        """Closed-form force of the physical constraints Q_c, Eq. (26) (Eq. (51)).

        Parameters
        ----------
        on_manifold : bool
            Drop the terms of the acceleration error that vanish where the
            velocity-level constraints hold (the form printed in the paper, see
            :func:`ukdyn.symbolic.drop_manifold_terms`).
        simplify : bool
        """
        from .symbolic import symbolic_udwadia_kalaba

        form = self.index_one
        if form.n_constraints == 0:
            return sp.zeros(self.n, 1)
        om = (self.velocity_level_constraints(), self.coords.qd) if on_manifold else None
        return symbolic_udwadia_kalaba(self.mass_matrix, self.forces, form.A, form.b, simplify=simplify, on_manifold=om).Qc

    def eliminate_constraints(self, *, on_manifold: bool = False, simplify: bool = True) -> "MechanicalSystem":
        """The explicit-ODE form M q'' = Q_b + Q_c with Q_c in closed form (Sect. 3.3).

        The returned system has no enforced constraints; the original ones are
        kept in ``monitored`` so that simulations record their drift.  Q_c is
        built from LU solves with M and K, never their inverses
        (:func:`ukdyn.symbolic.symbolic_udwadia_kalaba`).

        Parameters
        ----------
        on_manifold : bool
            See :meth:`constraint_force`.
        simplify : bool
            Simplify Q_c entry by entry (the closed forms of the paper); turn
            off for large models, where ``sympy.simplify`` dominates.

        Raises
        ------
        ModelError
            When the closed form is too large for symbolic use (dense M with
            several constraints, e.g. a vehicle); keep the constraints and use
            the numeric path then (see
            :func:`ukdyn.symbolic.symbolic_udwadia_kalaba`).
        """
        Qc = self.constraint_force(on_manifold=on_manifold, simplify=simplify)
        return self.with_(
            forces=self.forces + Qc,
            constraints=(),
            monitored=self.monitored + self.constraints,
            name=f"{self.name} (constraints eliminated)",
        )

    def with_(self, **changes: object) -> "MechanicalSystem":
        """A copy with some fields replaced (e.g. ``parameters``, ``constraints``).

        Only what the changes can affect is validated again: the checks of the
        mass matrix (shape, symmetry, dependence) are not repeated when neither
        ``mass_matrix`` nor ``coords`` changes, nor those of the constraints when
        ``constraints``, ``monitored`` and ``coords`` are kept; the parameters are
        resolved again only when they or an expression changed.  Derived results
        that depend on unchanged fields only (the index-one form) are carried over.
        """
        unknown = set(changes) - {f.name for f in fields(self)}
        if unknown:
            raise ModelError(f"with_() got unknown field(s) {sorted(unknown)}; fields are {[f.name for f in fields(self)]}")
        if "parameters" in changes:
            changes["parameters"] = {
                **{k.name: v for k, v in self._parameter_symbols.items()},
                **{(k.name if isinstance(k, sp.Symbol) else k): v for k, v in dict(cast(Mapping, changes["parameters"])).items()},
            }
        changed = set(changes)
        trusted: set[str] = set()
        if not changed & {"coords", "mass_matrix"}:
            trusted.add("mass_matrix")
        if not changed & {"coords", "constraints", "monitored"}:
            trusted.add("constraints")
        if not changed & {"coords", "mass_matrix", "forces", "constraints", "monitored", "input_matrix", "parameters"}:
            trusted.add("parameters")
        token = _TRUSTED.set(frozenset(trusted))
        try:
            new = replace(self, **changes)  # type: ignore[arg-type]
        finally:
            _TRUSTED.reset(token)
        if not changed & {"coords", "constraints"} and "index_one" in self.__dict__:
            new.__dict__["index_one"] = self.__dict__["index_one"]
        return new

    @property
    def _parameter_symbols(self) -> Mapping[sp.Symbol, float]:
        """``parameters`` as ``__post_init__`` resolved them: keyed by symbols only."""
        return cast("Mapping[sp.Symbol, float]", self.parameters)

    def symbol(self, name: str) -> sp.Symbol:
        """The parameter symbol called ``name``."""
        for s in self._parameter_symbols:
            if s.name == name:
                return s
        raise ParameterError(f"no parameter named {name!r}; parameters are {sorted(s.name for s in self._parameter_symbols)}")

    # ------------------------------------------------------------------ numeric
    @cached_property
    def _kernels(self) -> dict[str, "Kernel"]:
        from .compile import system_kernels  # the compile layer builds on the model, not the reverse

        return system_kernels(self)

    @cached_property
    def numeric(self) -> NumericSystem:
        """The same system as a :class:`NumericSystem` of compiled NumPy kernels (:func:`ukdyn.compile.numeric_system`)."""
        from .compile import numeric_system

        return numeric_system(self)

    def evaluate(self, t: float, q: np.ndarray, qd: np.ndarray) -> SystemTerms:
        """Numeric M, Q_b, A, b at (t, q, q')."""
        return self.numeric.evaluate(t, q, qd)

    def input_influence(self, t: float, q: np.ndarray) -> np.ndarray:
        """Numeric B_u(q, t)."""
        return self.numeric.input_influence(t, q)


@dataclass(frozen=True)
class ModelProblem:
    """One problem of a system description, as :func:`validate_system` reports it.

    Attributes
    ----------
    quantity : str
        The field it concerns: ``"coords"``, ``"mass_matrix"`` (M, Eq. (1)),
        ``"forces"`` (Q_b, Eq. (1)), ``"constraints"`` (Eqs. (2)–(4)),
        ``"input_matrix"`` (B_u, Eq. (29)), ``"input_names"``, ``"parameters"``, ...
    message : str
        What is wrong, with the values, and what to do.
    error : type
        The error this problem alone is (:class:`~ukdyn.ModelError`,
        :class:`~ukdyn.ParameterError`, :class:`~ukdyn.TextNotAllowedError`, ...).
    """

    quantity: str
    message: str
    error: type = ModelError

    def __str__(self) -> str:
        return self.message


def _invalid(head: str, problems: list[ModelProblem]) -> InvalidSystemError:
    """One error listing every problem; an instance of each problem's error type too."""
    return invalid_system_error(
        head + ":\n  - " + "\n  - ".join(p.message for p in problems), tuple(problems), tuple(p.error for p in problems)
    )


def _numeric_checks(s: NumericSystem) -> tuple[list[ModelProblem], dict[str, object]]:
    """Problems of a NumericSystem's fields, and the normalized ``groups`` and ``coordinate_names``."""
    problems: list[ModelProblem] = []
    out: dict[str, object] = {}
    try:
        out["groups"] = groups = as_groups(s.groups, f"groups of NumericSystem {s.name!r}")
    except UkdynError as exc:
        problems.append(ModelProblem("groups", str(exc), type(exc)))
        groups = ()
    if isinstance(s.n, (bool, np.bool_)) or not isinstance(s.n, (int, np.integer)) or s.n < 1:
        problems.append(ModelProblem("n", f"n must be a positive integer, got {s.n!r}"))
    for attr in ("mass_matrix", "forces"):
        if not callable(getattr(s, attr)):
            problems.append(ModelProblem(attr, f"{attr} must be callable"))
    for attr in ("constraints", "input_matrix", "position_residual", "velocity_residual"):
        v = getattr(s, attr)
        if v is not None and not callable(v):
            problems.append(ModelProblem(attr, f"{attr} must be callable or None"))
    if s.constraints is None and groups:
        problems.append(ModelProblem("groups", "groups given but no constraints callable"))
    n_ok = int(s.n) if isinstance(s.n, (int, np.integer)) else 0
    names = tuple(s.coordinate_names) or tuple(f"q{i}" for i in range(n_ok))
    if len(names) != s.n:
        problems.append(ModelProblem("coordinate_names", f"{len(names)} coordinate names for n = {s.n}"))
    out["coordinate_names"] = names
    return problems, out


def _refused(value: object, quantity: str, problems: list[ModelProblem]) -> bool:
    """Record text anywhere in ``value`` as a problem (it is never evaluated)."""
    try:
        refuse_text(value, f"MechanicalSystem: argument {quantity}")
    except UkdynError as exc:
        problems.append(ModelProblem(quantity, str(exc), type(exc)))
        return True
    return False


def _parsed(value: object, quantity: str, problems: list[ModelProblem]) -> sp.Matrix | None:
    """``value`` as a SymPy matrix, or None with the reason recorded (text, wrong type, ...)."""
    try:
        return as_matrix(value, quantity)
    except UkdynError as exc:
        problems.append(ModelProblem(quantity, str(exc), type(exc)))
        return None


def _term_problems(c: Coordinates, M: sp.Matrix | None, Q: sp.Matrix | None, *, mass_checked: bool) -> list[ModelProblem]:
    """Shapes of M and Q_b (Eq. (1)), symmetry of M, and the variables each may depend on."""
    n = c.n
    out: list[ModelProblem] = []
    if M is not None and M.shape != (n, n):
        out.append(ModelProblem("mass_matrix", f"mass_matrix has shape {M.shape}, expected ({n}, {n}) for coordinates {c.names}"))
    if Q is not None and Q.shape != (n, 1):
        out.append(ModelProblem("forces", f"forces has shape {Q.shape}, expected ({n}, 1)"))
    if M is not None and M.shape == (n, n) and not mass_checked:
        asym = asymmetric_entries(M)
        if asym:
            out.append(ModelProblem("mass_matrix", f"mass_matrix is not symmetric at entries {asym}"))
        bad = M.free_symbols & (set(c.qd) | set(c.qdd))
        if bad:
            out.append(ModelProblem("mass_matrix", f"mass_matrix may depend on q and t only, found {sorted(map(str, bad))}"))
    if Q is not None:
        bad = Q.free_symbols & set(c.qdd)
        if bad:
            out.append(ModelProblem("forces", f"forces may not depend on accelerations, found {sorted(map(str, bad))}"))
    return out


def _input_matrix_problems(c: Coordinates, B: sp.Matrix) -> list[ModelProblem]:
    """Shape of B_u (Eq. (29)) and the variables it may depend on."""
    out: list[ModelProblem] = []
    if B.shape[0] != c.n:
        out.append(ModelProblem("input_matrix", f"input_matrix has shape {B.shape}, expected ({c.n}, n_u)"))
    bad = B.free_symbols & (set(c.qd) | set(c.qdd))
    if bad:
        out.append(ModelProblem("input_matrix", f"input_matrix may depend on q and t only, found {sorted(map(str, bad))}"))
    return out


def _constraint_problems(c: Coordinates | None, cons: tuple[object, ...], mons: tuple[object, ...]) -> list[ModelProblem]:
    """Constraint objects, each at its level (Eqs. (2)–(4)), linear in q'' (Eq. (12)), unique names."""
    out: list[ModelProblem] = []
    for con in (*cons, *mons):
        if not isinstance(con, Constraint):
            out.append(ModelProblem("constraints", f"constraints must be Constraint objects, got {type(con).__name__}"))
        elif c is not None:
            out.extend(ModelProblem("constraints", msg) for msg in con.check_variables(c))
    enforced = [con for con in cons if isinstance(con, Constraint)]
    if c is not None:
        out.extend(
            ModelProblem("constraints", msg, NotLinearInAccelerationError) for con in enforced for msg in con.check_linear(c)
        )
    names = [con.name for con in enforced]
    dup = sorted({nm for nm in names if names.count(nm) > 1})
    if dup:
        out.append(ModelProblem("constraints", f"constraint names must be unique, repeated: {dup}", ConstraintError))
    return out


def _mechanical_checks(
    coords: object,
    mass_matrix: object,
    forces: object,
    parameters: object,
    constraints: object,
    input_matrix: object,
    input_names: object,
    monitored: object,
) -> tuple[list[ModelProblem], dict[str, object]]:
    """Every problem of the fields of a MechanicalSystem, and the normalized fields.

    Text anywhere is one of the problems (refused, never evaluated).  The
    checks that ``with_()`` marked as trusted (fields carried over from a
    validated model) are skipped.
    """
    problems: list[ModelProblem] = []
    trusted = _TRUSTED.get()  # fields that with_() carried over unchanged from an already validated model
    c = coords if isinstance(coords, Coordinates) else None
    if c is None and not _refused(coords, "coords", problems):
        problems.append(
            ModelProblem(
                "coords", f"coords must be Coordinates (see ukdyn.coordinates), got {type(coords).__name__}", ArgumentError
            )
        )
    if not isinstance(parameters, Mapping):
        problems.append(
            ModelProblem(
                "parameters", f"parameters must be a mapping of names to numbers, got {type(parameters).__name__}", ArgumentError
            )
        )
    M = _parsed(mass_matrix, "mass_matrix", problems)
    Q = _parsed(forces, "forces", problems)
    B = _parsed(input_matrix, "input_matrix", problems) if input_matrix is not None else None
    if c is not None and Q is not None and Q.shape == (1, c.n) and c.n > 1:
        Q = Q.T
    if c is not None:
        problems += _term_problems(c, M, Q, mass_checked="mass_matrix" in trusted)
    seqs: dict[str, tuple[object, ...]] = {}
    for quantity, value in (("constraints", constraints), ("monitored", monitored)):
        if _refused(value, quantity, problems):
            continue
        try:
            seqs[quantity] = tuple(cast("tuple[object, ...]", value))
        except TypeError:
            problems.append(
                ModelProblem(quantity, f"{quantity} must be a sequence of Constraint objects, got {type(value).__name__}")
            )
    cons, mons = seqs.get("constraints", ()), seqs.get("monitored", ())
    if "constraints" not in trusted:
        problems += _constraint_problems(c, cons, mons)
    if c is not None and B is not None:
        problems += _input_matrix_problems(c, B)
    names = tuple(cast("tuple[str, ...]", input_names))
    if B is not None and not names:
        names = tuple(f"u{i + 1}" for i in range(B.shape[1]))
    if B is not None and len(names) != B.shape[1]:
        problems.append(ModelProblem("input_names", f"{len(names)} input names for {B.shape[1]} input columns"))
    if input_matrix is None and names:
        problems.append(ModelProblem("input_names", "input_names given without input_matrix"))
    out: dict[str, object] = {
        "mass_matrix": M,
        "forces": Q,
        "constraints": cons,
        "monitored": mons,
        "input_matrix": B,
        "input_names": names,
    }
    # the parameters are judged against the expressions, so only when every one of them was read
    complete = (
        M is not None
        and Q is not None
        and (B is not None or input_matrix is None)
        and len(seqs) == 2
        and all(isinstance(k, Constraint) for k in (*cons, *mons))
    )
    if "parameters" in trusted or c is None or not isinstance(parameters, Mapping) or not complete:
        return problems, out
    exprs = [
        *cast(sp.Matrix, M),
        *cast(sp.Matrix, Q),
        *(e for k in (*cons, *mons) for e in cast(Constraint, k).exprs),
        *(B if B is not None else []),
    ]
    try:
        out["parameters"] = resolve_parameters(exprs, parameters, c.all_symbols())
    except ParameterError as exc:
        problems.append(ModelProblem("parameters", str(exc), ParameterError))
    return problems, out


@refuses_text(text=("input_names",), keyed=("parameters",))
def validate_system(
    coords: Coordinates,
    mass_matrix: sp.Matrix,
    forces: sp.Matrix,
    *,
    parameters: Mapping[sp.Symbol | str, float] | None = None,
    constraints: tuple[Constraint, ...] = (),
    input_matrix: sp.Matrix | None = None,
    input_names: tuple[str, ...] = (),
    monitored: tuple[Constraint, ...] = (),
) -> list[ModelProblem]:
    """Every problem of a symbolic model description, without raising.

    The checks :class:`MechanicalSystem` runs on construction (it raises one
    :class:`~ukdyn.errors.InvalidSystemError` listing all of them): the shapes
    of M (n, n), Q_b (n, 1) and B_u (n, n_u) of Eqs. (1) and (29), the symmetry
    of M, M and B_u depending on q and t only, Q_b free of q'', each constraint
    at its level (Eqs. (2)–(4)), acceleration constraints linear in q''
    (Eq. (12)), unique constraint names, the number of input names, and every
    free symbol having a value (unknown or misspelt parameters).  Text in an
    argument is refused before any check (the constructor lists it with the
    other problems instead).

    Parameters
    ----------
    coords : Coordinates
    mass_matrix : sympy.Matrix, shape (n, n)
        M(q, t), Eq. (1).
    forces : sympy.Matrix, shape (n, 1)
        Q_b(q, q', t), Eq. (1).
    parameters : mapping of Symbol or str to float, optional
    constraints : sequence of Constraint
        Eqs. (2)–(4).
    input_matrix : sympy.Matrix, shape (n, n_u), optional
        B_u(q, t), Eq. (29).
    input_names : sequence of str
    monitored : sequence of Constraint

    Returns
    -------
    list of ModelProblem
        In the order of the fields; empty for a valid description.
    """
    return _mechanical_checks(
        coords, mass_matrix, forces, {} if parameters is None else parameters, constraints, input_matrix, input_names, monitored
    )[0]


def as_numeric(system: "MechanicalSystem | NumericSystem") -> NumericSystem:
    """The numeric view of a symbolic or numeric system."""
    if isinstance(system, MechanicalSystem):
        return system.numeric
    if isinstance(system, NumericSystem):
        return system
    raise ArgumentError(f"system must be a MechanicalSystem or NumericSystem, got {type(system).__name__}")
