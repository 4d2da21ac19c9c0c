"""Fast numeric plants with the parameters as run-time arguments, and a lean
numeric tracking law.

:class:`ParametricPlant` compiles the explicit ODE of a constraint-free
:class:`~ukdyn.MechanicalSystem` (e.g. ``system.eliminate_constraints(on_manifold=True)``,
Sect. 3.3) once, with the model parameters (m, I_zz, σ, R, L, ...) as
arguments, so that Monte-Carlo runs with a mismatched plant need no symbolic
work.  It also provides the symbolic Jacobians of z' = N(z, u) (Eqs. (91)–(92))
used by the linearization and by the EKF.

:class:`FastLaw` binds a :class:`~ukdyn.TrackingLaw` (Eq. (81)) to its reference as the
:class:`~ukdyn.TrackingController` that applies the least-squares force at a singular
configuration instead of raising; it is what the closed-loop rollouts call at every RK stage.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import Callable, Mapping, Sequence

import numpy as np
import sympy as sp

from ..dynamics import Controller
from ..errors import ModelError, ParameterError
from ..integrators import rk4_step
from ..inverse import TrackingLaw
from ..lambdify import numeric_function
from ..model import MechanicalSystem
from ..tracking_numeric import TrackingController
from ..errors import ArgumentError
from ..validation import refuses_text

__all__ = ["ParametricPlant", "FastLaw", "Controller"]


def _compiled(args: Sequence[sp.Symbol], expr: sp.Matrix) -> Callable[..., np.ndarray]:
    return numeric_function(args, expr, cse=True, shape=expr.shape)


@refuses_text()
@dataclass(frozen=True, eq=False)
class ParametricPlant:
    """Explicit ODE M(q) q'' = Q(q, q', t; p) + B_u(q; p) u with run-time parameters p.

    Parameters
    ----------
    system : MechanicalSystem
        A system without enforced constraints (use
        ``eliminate_constraints(on_manifold=True)`` first); its ``monitored``
        velocity-level constraints define the manifold used by
        :func:`ukdyn.control.manifold_basis`.

    Attributes
    ----------
    parameter_names : tuple of str
        Order of the parameter vector.
    nominal : ndarray, shape (n_p,)
        The system's own parameter values.
    """

    system: MechanicalSystem
    parameter_names: tuple[str, ...] = field(init=False)
    nominal: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        s = self.system
        if not isinstance(s, MechanicalSystem):
            raise ArgumentError(f"ParametricPlant needs a MechanicalSystem, got {type(s).__name__}")
        if s.constraints:
            raise ModelError(
                f"system {s.name!r} still enforces constraints {[c.name for c in s.constraints]}; "
                "pass system.eliminate_constraints(on_manifold=True) (the explicit ODE of Sect. 3.3)"
            )
        if s.input_matrix is None:
            raise ModelError(f"system {s.name!r} has no input matrix B_u")
        names = tuple(sorted(p.name for p in s._parameter_symbols))
        object.__setattr__(self, "parameter_names", names)
        object.__setattr__(self, "nominal", np.array([s.parameters[s.symbol(nm)] for nm in names]))

    # ------------------------------------------------------------ parameters
    @property
    def n(self) -> int:
        return self.system.n

    @property
    def n_inputs(self) -> int:
        return self.system.n_inputs

    def parameters(self, overrides: Mapping[str, float] | None = None, *, scale: Mapping[str, float] | None = None) -> np.ndarray:
        """Parameter vector, shape (n_p,): nominal values with some replaced or scaled.

        Raises
        ------
        ParameterError
            For a name that is not a parameter of the model.
        """
        p = self.nominal.copy()
        for what, mapping in (("override", overrides), ("scale", scale)):
            for k, v in (mapping or {}).items():
                if k not in self.parameter_names:
                    raise ParameterError(
                        f"{what} of unknown parameter {k!r}; the model's parameters are {list(self.parameter_names)}"
                    )
                i = self.parameter_names.index(k)
                p[i] = float(v) if what == "override" else p[i] * float(v)
        return p

    # ------------------------------------------------------------ symbolic
    @cached_property
    def _symbols(self) -> tuple[list[sp.Symbol], list[sp.Symbol], list[sp.Symbol], list[sp.Symbol]]:
        s = self.system
        c = s.coords
        psyms = [s.symbol(nm) for nm in self.parameter_names]
        usyms = [sp.Symbol(f"__u{i}", real=True) for i in range(s.n_inputs)]
        return [c.t], [*c.q, *c.qd], usyms, psyms

    @cached_property
    def rhs_symbolic(self) -> sp.Matrix:
        """N(z, u) = [q'; M⁻¹ (Q + B_u u)], shape (2n, 1), Eq. (92)."""
        s = self.system
        _, _, usyms, _ = self._symbols
        u = sp.Matrix(usyms)
        qdd = s.mass_matrix.LUsolve(s.forces + s.input_matrix * u)
        return sp.Matrix.vstack(s.coords.qd_vec, qdd)

    @cached_property
    def _kernels(self) -> dict[str, Callable[..., np.ndarray]]:
        s = self.system
        t, z, u, p = self._symbols
        c = s.coords
        args_q = [*t, *c.q, *p]
        args = [*t, *z, *p]
        N = self.rhs_symbolic
        zs = sp.Matrix(z)
        return {
            "M": _compiled(args_q, s.mass_matrix),
            "Q": _compiled(args, s.forces),
            "B": _compiled(args_q, s.input_matrix),
            "Jz": _compiled([*t, *z, *u, *p], N.jacobian(zs)),
            "Ju": _compiled([*t, *z, *u, *p], N.jacobian(sp.Matrix(u))),
        }

    # ------------------------------------------------------------ numeric
    def rhs(self, t: float, z: np.ndarray, u: np.ndarray, p: np.ndarray, extra_force: np.ndarray | None = None) -> np.ndarray:
        """z' = N(z, u; p), shape (2n,), Eq. (92); ``extra_force`` (n,) is added to Q."""
        n = self.n
        q = z[:n]
        k = self._kernels
        M = k["M"](t, *q, *p)
        Q = k["Q"](t, *z, *p).reshape(-1) + k["B"](t, *q, *p) @ u
        if extra_force is not None:
            Q = Q + extra_force
        return np.concatenate([z[n:], np.linalg.solve(M, Q)])

    def jacobians(self, t: float, z: np.ndarray, u: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """∂N/∂z, shape (2n, 2n), and ∂N/∂u, shape (2n, n_u), from the symbolic model."""
        k = self._kernels
        return k["Jz"](t, *z, *u, *p), k["Ju"](t, *z, *u, *p)

    def input_matrix(self, t: float, q: np.ndarray, p: np.ndarray) -> np.ndarray:
        """B_u(q; p), shape (n, n_u), Eq. (29)."""
        return self._kernels["B"](t, *q, *p)

    def mass_matrix(self, t: float, q: np.ndarray, p: np.ndarray) -> np.ndarray:
        """M(q; p), shape (n, n), Eq. (43) for the unicycle."""
        return self._kernels["M"](t, *q, *p)

    def forces(self, t: float, z: np.ndarray, p: np.ndarray) -> np.ndarray:
        """Q(q, q', t; p), shape (n,): applied plus eliminated constraint forces (Sect. 3.3)."""
        return self._kernels["Q"](t, *z, *p).reshape(-1)

    @cached_property
    def _constraint_rows(self) -> Callable[..., np.ndarray] | None:
        s = self.system
        c = s.coords
        rows = []
        for con in s.monitored:
            if con.kind == "holonomic":
                rows.append(con.exprs.jacobian(c.q_vec))
            elif con.kind == "velocity":
                rows.append(con.exprs.jacobian(c.qd_vec))
        if not rows:
            return None
        _, _, _, p = self._symbols
        return _compiled([c.t, *c.q, *c.qd, *p], sp.Matrix.vstack(*rows))

    def constraint_matrix(self, t: float, z: np.ndarray, p: np.ndarray) -> np.ndarray:
        """A(q), shape (m, n), of the monitored constraints at velocity level (A q' = b, Eq. (3)).

        Holonomic rows contribute ∂f/∂q, velocity rows ∂g/∂q'; shape (0, n) if none.
        """
        fn = self._constraint_rows
        if fn is None:
            return np.zeros((0, self.n))
        return fn(t, *z, *p)

    def constrained_force(self, t: float, z: np.ndarray, force: np.ndarray, p: np.ndarray) -> np.ndarray:
        """The part of an extra generalized force F, shape (n,), that the constraints let act.

        The eliminated model's constraint force Q_c (Sect. 3.3) was derived for
        the model's own forces; an extra force F gets its own Udwadia–Kalaba
        reaction, linear in F (Eq. (13) with b = A M⁻¹ F removed):

            F_eff = F − Aᵀ (A M⁻¹ Aᵀ)⁻¹ A M⁻¹ F,

        so that A q'' is unchanged by F: the unicycle does not skid under a
        lateral push (its lateral component is carried by the wheels).
        """
        F = np.asarray(force, float)
        A = self.constraint_matrix(t, z, p)
        if A.shape[0] == 0:
            return F
        M = self.mass_matrix(t, z[: self.n], p)
        MiAt = np.linalg.solve(M, A.T)
        lam = np.linalg.solve(A @ MiAt, A @ np.linalg.solve(M, F))
        return F - A.T @ lam

    def rk4_step(
        self, t: float, z: np.ndarray, u: np.ndarray, p: np.ndarray, dt: float, *, jacobian: bool = False
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """One RK4 step of z' = N(z, u) with u held, and optionally its exact Jacobian.

        Returns
        -------
        z_next : ndarray, shape (2n,)
        Phi : ndarray, shape (2n, 2n) or None
            ∂z_next/∂z (chain rule through the four stages).
        """
        z_next, stages = rk4_step(lambda _s, tt, zz: self.rhs(tt, zz, u, p), t, z, dt)
        if not jacobian:
            return z_next, None
        # the same RK4 on the variational equation Φ' = ∂N/∂z(t, z(t)) Φ, Φ(t) = I, with z at the stages
        Phi, _ = rk4_step(lambda s, tt, P: self.jacobians(tt, stages[s], u, p)[0] @ P, t, np.eye(z.size), dt)
        return z_next, Phi


@refuses_text()
@dataclass(frozen=True, eq=False)
class FastLaw(TrackingController):
    """A :class:`~ukdyn.TrackingLaw` bound to its reference, as ``u = law(t, q, qd)``, that does
    not stop at a singular configuration.

    The :class:`~ukdyn.TrackingController` with ``on_singular="least_squares"``: where the paper's
    constraints become inconsistent, the least-squares force is applied and shows up as a torque
    spike instead of an exception, so a Monte-Carlo study can record it.  ``force`` gives Q_t of
    Eq. (81), the call u of Eq. (84).

    Parameters
    ----------
    law : TrackingLaw
        The tracking law (Eqs. (78)–(84)).
    reference : callable or Plan
        ``t -> {name: [value, d/dt, d2/dt2]}``, or a :class:`ukdyn.Plan`.
    """

    law: TrackingLaw  # type: ignore[assignment]
    on_singular: str = field(default="least_squares", init=False)
