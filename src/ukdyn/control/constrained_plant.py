"""A numeric plant that keeps its constraints: the Udwadia–Kalaba solve as the closed-loop model.

:class:`ConstrainedPlant` is the :class:`~ukdyn.control.Plant` of a
:class:`~ukdyn.MechanicalSystem` (or :class:`~ukdyn.NumericSystem`) with holonomic,
velocity and acceleration constraints, for models whose constraints cannot be
eliminated symbolically in reasonable time (a vehicle with a dense 8×8 mass matrix):

* the right-hand side z' = N(z, u; p) = (q', q'') has the constrained acceleration
  of the numeric Udwadia–Kalaba solve, Eqs. (19)–(27) (:func:`ukdyn.udwadia_kalaba`);
* its Jacobians ∂N/∂z, ∂N/∂u come from :func:`ukdyn.linearize` (Eqs. (91)–(92));
* the model parameters p (masses, inertias, geometry: every parameter symbol of
  the model) are run-time arguments of kernels compiled once, so that the runs of a
  Monte-Carlo study with a mismatched plant need no symbolic work;
* an extra force (process noise, a push) acts through the constraints, since it
  enters the same solve.

:func:`consistent_state` completes a perturbed state so that it satisfies the
constraints (the dependent coordinates and speeds solved from them).
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass, field
from typing import Any, Callable, Literal, Mapping, Sequence, cast

import numpy as np
import sympy as sp

from ..compile import compile_kernel
from ..constraints import jacobian
from ..integrators import rk4_step as _rk4
from ..errors import ArgumentError, ConstraintError, ModelError, ParameterError, ShapeError
from ..linearization import _NONANALYTIC, constraint_jacobian, linearize
from ..model import MechanicalSystem, NumericSystem, SystemTerms
from ..udwadia_kalaba import udwadia_kalaba
from ..validation import refuses_text

__all__ = ["ConstrainedPlant", "consistent_state"]

_CACHE = 16  # parameter vectors whose numeric model is kept (true plant and nominal model of a run, ...)


def _parameter_vector(
    names: tuple[str, ...], nominal: np.ndarray, overrides: Mapping[str, float] | None, scale: Mapping[str, float] | None
) -> np.ndarray:
    p = nominal.copy()
    for what, mapping in (("override", overrides), ("scale", scale)):
        for k, v in (mapping or {}).items():
            if k not in names:
                raise ParameterError(f"{what} of unknown parameter {k!r}; the model's parameters are {list(names)}")
            v = float(v)
            if not np.isfinite(v):
                raise ParameterError(f"{what} of parameter {k!r} must be finite, got {v}")
            i = names.index(k)
            p[i] = v if what == "override" else p[i] * v
    return p


@refuses_text(text=("method",), keyed=("values",))
@dataclass(frozen=True, eq=False)
class ConstrainedPlant:
    """Plant z' = N(z, u; p) with the constraints enforced by the Udwadia–Kalaba solve.

    M(q; p) q'' = Q_b(q, q', t; p) + B_u(q; p) u + F + Q_c with A q'' = b (Eqs. (19), (22)),
    no elimination: it works for any model that :func:`ukdyn.forward_dynamics` solves.

    Parameters
    ----------
    system : MechanicalSystem or NumericSystem
        The constrained model with an input matrix B_u (Eq. (29)).  Of a
        MechanicalSystem every parameter symbol (``system.parameters``) becomes a
        run-time parameter; a NumericSystem has none unless ``family`` is given.
    family : callable ``mapping of str to float -> NumericSystem or MechanicalSystem``, optional
        For a NumericSystem: the model at other parameter values (called once per
        distinct parameter vector); ``values`` are the nominal ones.
    values : mapping of str to float
        Nominal parameter values of ``family``.
    method : {"auto", "complex-step", "central"}
        Derivative method of :func:`ukdyn.linearize` for the Jacobians; ``"auto"``
        is complex step for a MechanicalSystem with complex-analytic expressions
        and central differences otherwise.
    rtol : float, optional
        Pseudoinverse tolerance of the Udwadia–Kalaba solve.

    Attributes
    ----------
    parameter_names : tuple of str
        Order of the parameter vector p.
    nominal : ndarray, shape (n_p,)
        The model's own parameter values.
    """

    system: MechanicalSystem | NumericSystem
    family: Callable[[Mapping[str, float]], MechanicalSystem | NumericSystem] | None = None
    values: Mapping[str, float] = field(default_factory=dict)
    method: Literal["auto", "complex-step", "central"] = "auto"
    rtol: float | None = None
    parameter_names: tuple[str, ...] = field(init=False)
    nominal: np.ndarray = field(init=False)
    _models: OrderedDict = field(init=False, repr=False)

    def __post_init__(self) -> None:
        s = self.system
        if not isinstance(s, (MechanicalSystem, NumericSystem)):
            raise ArgumentError(f"ConstrainedPlant needs a MechanicalSystem or NumericSystem, got {type(s).__name__}")
        if not isinstance(self.method, str) or self.method not in ("auto", "complex-step", "central"):
            raise ArgumentError(f"method must be 'auto', 'complex-step' or 'central', got {self.method!r}")
        if s.input_matrix is None:
            raise ModelError(f"system {s.name!r} has no input matrix B_u; a plant needs actuators")
        if self.family is not None and not callable(self.family):
            raise ArgumentError(f"family must be callable (parameter values -> system), got {type(self.family).__name__}")
        if not isinstance(self.values, Mapping):
            raise ArgumentError(f"values must be a mapping of parameter names to numbers, got {type(self.values).__name__}")
        if isinstance(s, MechanicalSystem):
            if self.family is not None or self.values:
                raise ArgumentError(
                    "family and values are for a NumericSystem; the parameters of a "
                    "MechanicalSystem are its own (system.parameters)"
                )
            syms = sorted(s._parameter_symbols, key=lambda x: x.name)
            names = tuple(x.name for x in syms)
            nominal = np.array([float(s._parameter_symbols[x]) for x in syms])
        else:
            if self.values and self.family is None:
                raise ArgumentError(
                    "values without family: a NumericSystem's parameters are run-time only "
                    "through family(values) -> NumericSystem"
                )
            names = tuple(str(k) for k in self.values)
            nominal = _parameter_vector(names, np.zeros(len(names)), self.values, None)
        object.__setattr__(self, "parameter_names", names)
        object.__setattr__(self, "nominal", nominal)
        object.__setattr__(self, "_models", OrderedDict())

    # ------------------------------------------------------------ parameters
    @property
    def n(self) -> int:
        return self.system.n

    @property
    def n_inputs(self) -> int:
        return self.system.n_inputs

    def parameters(self, overrides: Mapping[str, float] | None = None, *, scale: Mapping[str, float] | None = None) -> np.ndarray:
        """Parameter vector, shape (n_p,): nominal values with some replaced or scaled.

        Parameters
        ----------
        overrides : mapping of str to float, optional
            New values of some parameters.
        scale : mapping of str to float, optional
            Factors applied to some parameters (after ``overrides``).

        Raises
        ------
        ParameterError
            For a name that is not a parameter of the model, or a non-finite value.
        """
        return _parameter_vector(self.parameter_names, self.nominal, overrides, scale)

    # ------------------------------------------------------------ compiled model
    def _kernels(self) -> dict[str, Callable[..., np.ndarray]]:
        k = self.__dict__.get("_kernel_cache")
        if k is None:
            k = _compile(cast(MechanicalSystem, self.system), self.parameter_names)
            self.__dict__["_kernel_cache"] = k
        return k

    @property
    def jacobian_method(self) -> str:
        """The derivative method the Jacobians use (``method`` with ``"auto"`` resolved)."""
        if self.method != "auto":
            return self.method
        got = self.__dict__.get("_method")
        if got is None:
            got = "central"
            if isinstance(self.system, MechanicalSystem):
                s = self.system
                exprs = [
                    s.mass_matrix,
                    s.forces,
                    s.index_one.A,
                    s.index_one.b,
                    s.input_matrix,
                    *(c.exprs for c in (*s.constraints, *s.monitored)),
                ]
                got = "central" if any(sp.Matrix(e).has(*_NONANALYTIC) for e in exprs) else "complex-step"
            self.__dict__["_method"] = got
        return got

    def model(self, p: np.ndarray) -> NumericSystem | MechanicalSystem:
        """The numeric model at the parameter vector p, shape (n_p,) (built once per distinct p).

        Parameters
        ----------
        p : ndarray, shape (n_p,)
            Parameter values in the order of ``parameter_names``.
        """
        p = np.asarray(p, dtype=float).reshape(-1)
        if p.shape != self.nominal.shape:
            raise ShapeError(
                f"parameter vector must have shape {self.nominal.shape} ({list(self.parameter_names)}), got {p.shape}"
            )
        key = p.tobytes()
        got = self._models.get(key)
        if got is not None:
            self._models.move_to_end(key)
            return got
        if not np.all(np.isfinite(p)):
            raise ParameterError(f"parameter vector must be finite, got {p.tolist()}")
        s = self.system
        if isinstance(s, MechanicalSystem):
            got = _bind(s, self._kernels(), p)
        elif self.family is None or np.array_equal(p, self.nominal):
            got = s
        else:
            got = self.family(dict(zip(self.parameter_names, map(float, p))))
            if not isinstance(got, (MechanicalSystem, NumericSystem)) or got.n != s.n or got.n_inputs != s.n_inputs:
                raise ModelError(
                    f"family must return a system with n = {s.n} and {s.n_inputs} inputs, like "
                    f"the nominal model, got {type(got).__name__}"
                )
        self._models[key] = got
        if len(self._models) > _CACHE:
            self._models.popitem(last=False)
        return got

    def _terms(self, t: float, z: np.ndarray, p: np.ndarray) -> tuple[NumericSystem | MechanicalSystem, SystemTerms]:
        m = self.model(p)
        n = self.n
        return m, m.evaluate(t, z[:n], z[n:])

    # ------------------------------------------------------------ numeric
    def rhs(self, t: float, z: np.ndarray, u: np.ndarray, p: np.ndarray, extra_force: np.ndarray | None = None) -> np.ndarray:
        """z' = N(z, u; p) = (q', q''), shape (2n,), q'' from the Udwadia–Kalaba solve (Eq. (22));
        ``extra_force`` (n,) is added to Q before the solve (so it acts through the constraints).

        Parameters
        ----------
        t : float
        z : ndarray, shape (2n,)
        u : ndarray, shape (n_u,)
        p : ndarray, shape (n_p,)
        extra_force : ndarray, shape (n,), optional
        """
        n = self.n
        m, tr = self._terms(t, z, p)
        Q = tr.Q + m.input_influence(t, z[:n]) @ np.asarray(u, dtype=float)
        if extra_force is not None:
            Q = Q + extra_force
        res = udwadia_kalaba(tr.M, Q, tr.A, tr.b, rtol=self.rtol, groups=tr.groups)
        return np.concatenate([z[n:], res.qdd])

    def jacobians(self, t: float, z: np.ndarray, u: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """∂N/∂z, shape (2n, 2n), and ∂N/∂u, shape (2n, n_u), by :func:`ukdyn.linearize` (any state:
        an estimate off the constraint manifold is accepted).

        Parameters
        ----------
        t : float
        z : ndarray, shape (2n,)
        u : ndarray, shape (n_u,)
        p : ndarray, shape (n_p,)
        """
        n = self.n
        s = self.system
        # at the nominal parameters a MechanicalSystem's own kernels serve (linearize then skips the
        # terms that do not depend on z_j); elsewhere the model bound to p
        m = s if isinstance(s, MechanicalSystem) and np.array_equal(p, self.nominal) else self.model(p)
        lin = linearize(
            m,
            z[:n],
            z[n:],
            t=t,
            u=np.asarray(u, dtype=float),
            method=cast(Any, self.jacobian_method),
            rtol=self.rtol,
            manifold_atol=np.inf,
            on_inconsistent="ignore",
        )
        return lin.A, lin.B

    def input_matrix(self, t: float, q: np.ndarray, p: np.ndarray) -> np.ndarray:
        """B_u(q; p), shape (n, n_u), Eq. (29).

        Parameters
        ----------
        t : float
        q : ndarray, shape (n,)
        p : ndarray, shape (n_p,)
        """
        return self.model(p).input_influence(t, q)

    def mass_matrix(self, t: float, q: np.ndarray, p: np.ndarray) -> np.ndarray:
        """M(q; p), shape (n, n), Eq. (1).

        Parameters
        ----------
        t : float
        q : ndarray, shape (n,)
        p : ndarray, shape (n_p,)
        """
        return self.model(p).evaluate(t, q, np.zeros(self.n)).M

    def forces(self, t: float, z: np.ndarray, p: np.ndarray) -> np.ndarray:
        """Applied force Q_b(q, q', t; p), shape (n,), Eq. (1) (the constraint force is not included).

        Parameters
        ----------
        t : float
        z : ndarray, shape (2n,)
        p : ndarray, shape (n_p,)
        """
        return self._terms(t, z, p)[1].Q

    def constraint_matrix(self, t: float, z: np.ndarray, p: np.ndarray) -> np.ndarray:
        """A(q, q'), shape (m, n), of the index-one constraints A q'' = b (Eq. (17)); (0, n) if none.

        Parameters
        ----------
        t : float
        z : ndarray, shape (2n,)
        p : ndarray, shape (n_p,)
        """
        return self._terms(t, z, p)[1].A

    def constrained_force(self, t: float, z: np.ndarray, force: np.ndarray, p: np.ndarray) -> np.ndarray:
        """The part F − Aᵀ (A M⁻¹ Aᵀ)⁺ A M⁻¹ F of an extra force F, shape (n,), that the constraints let act.

        :meth:`rhs` gives the same q'' for F and for this part (the Udwadia–Kalaba
        reaction to F is the removed term, Eq. (26)); it is provided for
        :func:`~ukdyn.control.rollout`, which passes the projected force.

        Parameters
        ----------
        t : float
        z : ndarray, shape (2n,)
        force : ndarray, shape (n,)
        p : ndarray, shape (n_p,)
        """
        F = np.asarray(force, dtype=float)
        tr = self._terms(t, z, p)[1]
        if tr.A.shape[0] == 0:
            return F
        MiAt = np.linalg.solve(tr.M, tr.A.T)
        lam = np.linalg.lstsq(tr.A @ MiAt, tr.A @ np.linalg.solve(tr.M, F), rcond=None)[0]
        return F - tr.A.T @ lam

    def rk4_step(
        self, t: float, z: np.ndarray, u: np.ndarray, p: np.ndarray, dt: float, *, jacobian: bool = False
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """One RK4 step (Eq. (94)) of z' = N(z, u; p) with u held, and optionally its Jacobian.

        Parameters
        ----------
        t : float
        z : ndarray, shape (2n,)
        u : ndarray, shape (n_u,)
        p : ndarray, shape (n_p,)
        dt : float
        jacobian : bool
            Also return Φ = ∂z_next/∂z (chain rule through the four stages, one
            :func:`ukdyn.linearize` per stage).

        Returns
        -------
        z_next : ndarray, shape (2n,)
        Phi : ndarray, shape (2n, 2n) or None
        """
        h = float(dt)
        z_next, (_, z2, z3, z4) = _rk4(lambda _s, tt, zz: self.rhs(tt, zz, u, p), t, z, h)
        if not jacobian:
            return z_next, None
        I = np.eye(z.size)
        J1 = self.jacobians(t, z, u, p)[0]
        J2 = self.jacobians(t + 0.5 * h, z2, u, p)[0] @ (I + 0.5 * h * J1)
        J3 = self.jacobians(t + 0.5 * h, z3, u, p)[0] @ (I + 0.5 * h * J2)
        J4 = self.jacobians(t + h, z4, u, p)[0] @ (I + h * J3)
        return z_next, I + h / 6.0 * (J1 + 2 * J2 + 2 * J3 + J4)


def _compile(s: MechanicalSystem, names: tuple[str, ...]) -> dict[str, Callable[..., np.ndarray]]:
    """Kernels ``(t, *q[, *qd], *p)`` of M, Q_b, B_u, A, b, f, ḟ, g, the parameters p trailing.

    The parameters enter :func:`ukdyn.compile.compile_kernel` as constant signals (its trailing
    arguments), substituted only after every time derivative was taken; the raw printed function
    is kept, so complex arguments stay complex (complex-step derivatives).
    """
    c = s.coords
    psyms = [s.symbol(nm) for nm in names]
    as_signal = {p: sp.Function(p.name)(c.t) for p in psyms}
    signals = [(p.name, 0) for p in psyms]
    form = s.index_one
    exprs: dict[str, tuple[sp.Matrix, bool]] = {
        "M": (s.mass_matrix, False),
        "Q": (s.forces, True),
        "B": (cast(sp.Matrix, s.input_matrix), False),
        "A": (form.A, True),
        "b": (form.b, True),
    }
    allc = (*s.constraints, *s.monitored)
    hol = [e for con in allc if con.kind == "holonomic" for e in con.exprs]
    vel = [e for con in allc if con.kind == "velocity" for e in con.exprs]
    if hol:
        fm = sp.Matrix(hol)
        exprs["f"] = (fm, False)
        exprs["fdot"] = (jacobian(fm, c.q_vec) * c.qd_vec + fm.diff(c.t), True)
    if vel:
        exprs["g"] = (sp.Matrix(vel), True)
    allowed = {c.t, *c.q, *c.qd, *psyms}
    out: dict[str, Callable[..., np.ndarray]] = {}
    for nm, (e, velocities) in exprs.items():
        e = sp.Matrix(e)
        extra = {x for x in e.free_symbols if x not in allowed}
        if extra or e.atoms(sp.core.function.AppliedUndef):
            raise ModelError(
                f"model {s.name!r}: {nm} contains {sorted(map(str, extra)) or 'functions of time'} "
                "besides the coordinates and parameters; a plant cannot evaluate it"
            )
        k = compile_kernel(e.xreplace(as_signal), c, {}, velocities=velocities, signals=signals)
        out[nm] = _shaped(k.func, k.shape)
    return out


def _shaped(fn: Callable[..., object], shape: tuple[int, ...]) -> Callable[..., np.ndarray]:
    def call(*a: Any) -> np.ndarray:
        return np.asarray(fn(*a)).reshape(shape)

    return call


def _bind(s: MechanicalSystem, k: dict[str, Callable[..., np.ndarray]], p: np.ndarray) -> NumericSystem:
    """The NumericSystem of the compiled kernels at the parameter vector p (complex arguments kept)."""
    pv = [float(x) for x in p]
    f_k, fd_k, g_k = k.get("f"), k.get("fdot"), k.get("g")
    M_k, Q_k, B_k, A_k, b_k = k["M"], k["Q"], k["B"], k["A"], k["b"]

    def vel_res(t: float, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        parts = [kk(t, *q, *qd, *pv).reshape(-1) for kk in (fd_k, g_k) if kk is not None]
        return np.concatenate(parts)

    return NumericSystem(
        n=s.n,
        mass_matrix=lambda t, q: M_k(t, *q, *pv),
        forces=lambda t, q, qd: Q_k(t, *q, *qd, *pv).reshape(-1),
        constraints=(
            (lambda t, q, qd: (A_k(t, *q, *qd, *pv), b_k(t, *q, *qd, *pv).reshape(-1))) if s.index_one.n_constraints else None
        ),
        groups=s.index_one.groups,
        input_matrix=lambda t, q: B_k(t, *q, *pv),
        position_residual=(lambda t, q: f_k(t, *q, *pv).reshape(-1)) if f_k is not None else None,
        velocity_residual=vel_res if (fd_k is not None or g_k is not None) else None,
        coordinate_names=s.coords.names,
        input_names=s.input_names,
        name=s.name,
    )


@refuses_text(text=("independent_coordinates", "independent_speeds"))
def consistent_state(
    system: MechanicalSystem | NumericSystem,
    q: np.ndarray,
    qd: np.ndarray,
    *,
    independent_coordinates: Sequence[str | int] = (),
    independent_speeds: Sequence[str | int] = (),
    t: float = 0.0,
    tol: float = 1e-12,
    max_iter: int = 30,
) -> tuple[np.ndarray, np.ndarray]:
    """A state on the constraint manifold with the named coordinates and speeds as given.

    The other coordinates are corrected by Gauss–Newton on f(q) = 0 (Eq. (2)), the other
    speeds by the least-norm solution of the velocity-level constraints ḟ = 0, g = 0
    (Eq. (3)), starting from ``q``, ``qd``: e.g. a vehicle with a perturbed lean and
    steer, its pitch and dependent speeds solved from the contact constraints.

    Parameters
    ----------
    system : MechanicalSystem or NumericSystem
    q, qd : ndarray, shape (n,)
        The state to complete.
    independent_coordinates, independent_speeds : sequence of str or int
        Coordinates and speeds kept fixed (names or indices).
    t : float
    tol : float
        Stop when max |f| and max |ḟ, g| are below ``tol``.
    max_iter : int

    Returns
    -------
    q, qd : ndarray, shape (n,)

    Raises
    ------
    ConstraintError
        If the iteration does not reach ``tol`` (the fixed values leave no solution nearby).
    """
    from ..model import as_numeric

    sysn = as_numeric(system)
    n = sysn.n
    q = np.array(q, dtype=float).reshape(-1)
    qd = np.array(qd, dtype=float).reshape(-1)
    if q.shape != (n,) or qd.shape != (n,):
        raise ShapeError(f"{sysn.name}: q and qd must have shape ({n},), got {q.shape} and {qd.shape}")
    names = list(sysn.coordinate_names)

    def index(items: Sequence[str | int], what: str) -> list[int]:
        if isinstance(items, str):
            raise ArgumentError(f"{what} must be a sequence of names or indices, got the string {items!r}")
        out = []
        for it in items:
            if isinstance(it, (int, np.integer)) and not isinstance(it, bool) and 0 <= int(it) < n:
                out.append(int(it))
            elif isinstance(it, str) and it in names:
                out.append(names.index(it))
            else:
                raise ArgumentError(f"{what}: {it!r} is not a coordinate of {sysn.name!r} ({names})")
        return out

    free_q = [i for i in range(n) if i not in index(independent_coordinates, "independent_coordinates")]
    free_s = [i for i in range(n) if i not in index(independent_speeds, "independent_speeds")]
    for _ in range(max_iter):
        r, Phi = constraint_jacobian(system, q, qd, t=t)
        nf = 0 if sysn.position_residual is None else np.asarray(sysn.position_residual(t, q)).size
        f, v = r[:nf], r[nf:]
        ef = float(np.max(np.abs(f))) if nf else 0.0
        ev = float(np.max(np.abs(v))) if v.size else 0.0
        if ef <= tol and ev <= tol:
            return q, qd
        if ef > tol:
            q[free_q] -= np.linalg.lstsq(Phi[:nf][:, free_q], f, rcond=None)[0]
        else:
            qd[free_s] -= np.linalg.lstsq(Phi[nf:][:, [n + i for i in free_s]], v, rcond=None)[0]
    raise ConstraintError(
        f"{sysn.name}: no consistent state near the given one within {max_iter} iterations: "
        f"max |f| = {ef:.3e}, max |ḟ, g| = {ev:.3e} > tol = {tol:.1e}; free more coordinates "
        "or speeds, or start closer to the constraint manifold"
    )
