"""Numeric linearization of constrained systems about any state, Eqs. (19)–(27), (91)–(92).

The state is z = (q, q') and the explicit ODE z' = N(z, u) = (q', q''(z, u)) has the
constrained acceleration of the Udwadia–Kalaba solve (Eq. (22)).  :func:`linearize`
returns A = ∂N/∂z, B = ∂N/∂u, their restriction to the tangent space of the
constraint manifold {f = 0, ḟ = 0, g = 0} and, when the independent coordinates and
speeds are named (as Kane does), the minimal linear model in those variables.

Derivative method
-----------------
q''(z, u) solves M q'' + Aᵀλ = Q, A q'' = b (Eq. (19)).  Differentiating this
identity (not the closed form) gives, for every direction z_j,

    M dq'' + Aᵀ dλ = ∂Q/∂z_j − (∂M/∂z_j) q'' − (∂A/∂z_j)ᵀ λ =: r₁,
    A dq''          = ∂b/∂z_j − (∂A/∂z_j) q''               =: r₂,

which is again a Udwadia–Kalaba problem with the same M and A: with a = M⁻¹ r₁,
dq'' = a + M⁻¹ Aᵀ K⁺ (r₂ − A a) (Eqs. (23)–(27)), using the K⁺ — and so the rank
decision — of the UK solve at the point, for all 2n + n_u right-hand sides at once
(∂q''/∂u_k has r₁ = B_u e_k, r₂ = 0).  Nothing is inverted symbolically; M enters
through linear solves (a singular M goes column by column through
:func:`~ukdyn.udwadia_kalaba`'s augmented solve).  The solve itself — Cholesky,
pseudoinverse rank decision — is never differentiated (a finite difference through it
would cross its rank decisions and, with redundant constraints, leave the constraint
manifold where A q'' = b is only solvable in the least-squares sense).  Only the smooth
terms M, Q, A, b are differentiated, through the residuals r₁, r₂:

* ``"complex-step"`` (default for a :class:`~ukdyn.MechanicalSystem` whose
  expressions are analytic): r = Im R(z + i h e_j) / h with h = 1e-30 evaluates the
  compiled NumPy kernels at complex arguments.  It has no subtractive cancellation,
  so the derivatives are exact to rounding (measured: 5e-16 relative on the
  Cartesian pendulum against its closed-form Jacobian).  The complex numbers never
  reach LAPACK (no complex Cholesky is needed).  It is not used for models with Abs,
  sign, Min/Max, Piecewise, floor, ... (not complex-analytic).
* ``"central"`` (default for a :class:`~ukdyn.NumericSystem`, whose callables may
  cast to float): central differences with one Richardson extrapolation,
  (4 D(h/2) − D(h)) / 3, error O(h⁴) + O(ε/h); with h = 2e-3·max(1, |z_j|) the
  measured error is 3e-14 relative on the pendulum and 5e-13 against complex step on
  the 8-coordinate bicycle.  A NumericSystem may ask for complex step; it is then
  checked against one central difference (callables that cast to float are refused).

Terms that do not contain z_j (known from the symbolic model) are not re-evaluated
along z_j.  One linearization of the 8-coordinate bicycle costs about 11 UK
evaluations (``benchmarks/linearization.py``).

The constraint Jacobian ∂(f, ḟ, g)/∂z that defines the tangent space is
differentiated by the same method.
"""

from __future__ import annotations

import warnings
import weakref
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Literal, cast

import numpy as np
import sympy as sp

from .errors import (
    ArgumentError,
    ConstraintError,
    InconsistentConstraintsError,
    LinearizationError,
    ModelError,
    NonFiniteError,
    ShapeError,
    SingularConfigurationError,
)
from .model import MechanicalSystem, NumericSystem, as_numeric
from .validation import refuses_text
from .udwadia_kalaba import InconsistencyPolicy, udwadia_kalaba

__all__ = ["Linearization", "constraint_jacobian", "linearize"]

Method = Literal["auto", "complex-step", "central"]

_CS_STEP = 1e-30
_FD_STEP = 2e-3
_NONANALYTIC = (
    sp.Abs,
    sp.sign,
    sp.Min,
    sp.Max,
    sp.Piecewise,
    sp.Heaviside,
    sp.floor,
    sp.ceiling,
    sp.re,
    sp.im,
    sp.arg,
    sp.conjugate,
    sp.Mod,
    sp.atan2,
)  # atan2: numpy has no complex arctan2


@dataclass(frozen=True, eq=False)
class Linearization:
    """Linear model δz' = A δz + B δu of z' = N(z, u) at one (t, q, q', u).

    Attributes
    ----------
    t : float
    q, qd : ndarray, shape (n,)
    u : ndarray, shape (n_u,)
        The linearization point.
    A : ndarray, shape (2n, 2n)
        ∂N/∂z with the constrained acceleration of Eq. (22).
    B : ndarray, shape (2n, n_u)
        ∂N/∂u (zero columns when the system has no inputs).
    constraint_jacobian : ndarray, shape (m, 2n)
        Φ = ∂(f, ḟ, g)/∂z of the holonomic (position and velocity level) and
        velocity constraints; (0, 2n) without them.
    T : ndarray, shape (2n, r)
        Orthonormal basis of the tangent space ker Φ of the constraint manifold.
    A_r, B_r : ndarray, shapes (r, r) and (r, n_u)
        The restriction Tᵀ A T and Tᵀ B (δz = T ξ).
    tangent_defect : float
        ||(I − T Tᵀ) A T|| / max(1, ||A||): zero where the linearized flow keeps the
        tangent space (equilibria; steady motions along symmetries).
    state_names : tuple of str
        Names of z: the coordinates, then their speeds (``"x'"``).
    method : str
        Derivative method used (see the module docstring).
    minimal_names : tuple of str or None
        The named independent coordinates and speeds, when given.
    A_min, B_min : ndarray or None, shapes (k, k) and (k, n_u)
        The minimal linear model x' = A_min x + B_min δu in those variables.
    lift : ndarray or None, shape (2n, k)
        δz = lift @ x, the tangent vector of a minimal state (up to ignorable
        directions that do not enter the dynamics).
    """

    t: float
    q: np.ndarray
    qd: np.ndarray
    u: np.ndarray
    A: np.ndarray
    B: np.ndarray
    constraint_jacobian: np.ndarray
    T: np.ndarray
    A_r: np.ndarray
    B_r: np.ndarray
    tangent_defect: float
    state_names: tuple[str, ...]
    method: str
    minimal_names: tuple[str, ...] | None = None
    A_min: np.ndarray | None = None
    B_min: np.ndarray | None = None
    lift: np.ndarray | None = None

    @property
    def z(self) -> np.ndarray:
        """The linearization state z = (q, q'), shape (2n,)."""
        return np.concatenate([self.q, self.qd])

    @property
    def eigenvalues(self) -> np.ndarray:
        """Eigenvalues of A_min when independent variables were named, else of A_r,
        sorted by real part, then imaginary part."""
        M = self.A_min if self.A_min is not None else self.A_r
        w = np.linalg.eigvals(M) if M.size else np.zeros(0, complex)
        return w[np.lexsort((w.imag, w.real))]

    def tangent_feedback(self, K: np.ndarray, *, u0: np.ndarray | None = None) -> Callable:
        """Controller ``u = u0 − K Tᵀ (z − z₀)`` for a gain K designed on (A_r, B_r).

        Parameters
        ----------
        K : ndarray, shape (n_u, r)
        u0 : ndarray, shape (n_u,), optional
            Input at the linearization point (default: its ``u``).

        Returns
        -------
        callable ``(t, q, qd) -> u`` for :func:`ukdyn.simulate`.
        """
        K = np.asarray(K, dtype=float)
        if K.shape != (self.B.shape[1], self.T.shape[1]):
            raise ShapeError(f"K must have shape ({self.B.shape[1]}, {self.T.shape[1]}) (n_u, r), got {K.shape}")
        return _feedback(K @ self.T.T, self.z, self.u if u0 is None else np.asarray(u0, float))

    def minimal_feedback(self, K: np.ndarray, *, u0: np.ndarray | None = None) -> Callable:
        """Controller ``u = u0 − K (x − x₀)`` for a gain K designed on (A_min, B_min),
        x the named independent coordinates and speeds."""
        if self.minimal_names is None:
            raise LinearizationError(
                "no independent coordinates/speeds were named; use tangent_feedback "
                "or linearize(..., independent_coordinates=..., independent_speeds=...)"
            )
        K = np.asarray(K, dtype=float)
        k = len(self.minimal_names)
        if K.shape != (self.B.shape[1], k):
            raise ShapeError(f"K must have shape ({self.B.shape[1]}, {k}), got {K.shape}")
        idx = [self.state_names.index(s) for s in self.minimal_names]
        P = np.eye(self.z.size)[idx]
        return _feedback(K @ P, self.z, self.u if u0 is None else np.asarray(u0, float))


def _feedback(Kz: np.ndarray, z0: np.ndarray, u0: np.ndarray) -> Callable:
    n = z0.size // 2

    def controller(t: float, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        dz = np.concatenate([q, qd]) - z0
        return u0 - Kz @ dz

    controller.__doc__ = f"u = u0 - K (z - z0), z of size {2 * n}"
    return controller


# ---------------------------------------------------------------------------- term evaluation
class _Terms:
    """M, Q, B, A, b, f, (ḟ, g) as functions of z, evaluable at complex z when possible."""

    def __init__(self, system: MechanicalSystem | NumericSystem, t: float, z: np.ndarray):
        self.sysn = as_numeric(system)
        self.n = self.sysn.n
        self.t = t
        self.kernels = system._kernels if isinstance(system, MechanicalSystem) else None
        s = self.sysn
        self.has_f = (self.kernels is not None and "f" in self.kernels) or (
            self.kernels is None and s.position_residual is not None
        )
        self.has_v = (self.kernels is not None and ("fdot" in self.kernels or "g" in self.kernels)) or (
            self.kernels is None and s.velocity_residual is not None
        )
        self.deps: dict[str, set[int]] = {}
        self.base: dict[str, np.ndarray] = {}
        if self.kernels is not None:
            self.deps = _structure(system)[0]  # type: ignore[arg-type]
            self.base = {nm: self._k(nm, z, nm not in ("M", "B", "f")) for nm in self.kernels}

    def _k(self, name: str, z: np.ndarray, velocities: bool = True) -> np.ndarray:
        k = self.kernels[name]  # type: ignore[index]
        n = self.n
        args = [self.t, *z[:n]] + (list(z[n:]) if velocities else [])
        return np.asarray(k.func(*args), dtype=complex if np.iscomplexobj(z) else float).reshape(k.shape)

    def _kj(self, name: str, z: np.ndarray, j: int | None, velocities: bool = True) -> np.ndarray:
        """Kernel ``name`` at z, or its value at the point when it does not depend on z_j
        (its derivative along z_j is then exactly zero; most terms are sparse in z)."""
        if j is not None and j not in self.deps[name]:
            return self.base[name]
        return self._k(name, z, velocities)

    def mqab(self, z: np.ndarray, j: int | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        n = self.n
        q, qd = z[:n], z[n:]
        if self.kernels is not None:
            return (
                self._kj("M", z, j, False),
                self._kj("Q", z, j).reshape(-1),
                self._kj("A", z, j),
                self._kj("b", z, j).reshape(-1),
            )
        s = self.sysn
        if np.iscomplexobj(z):
            dt = complex
            M = np.asarray(s.mass_matrix(self.t, q), dtype=dt)
            Q = np.asarray(s.forces(self.t, q, qd), dtype=dt).reshape(-1)
            if s.constraints is None:
                A, b = np.zeros((0, n), dt), np.zeros(0, dt)
            else:
                A, b = s.constraints(self.t, q, qd)
                A, b = np.asarray(A, dtype=dt), np.asarray(b, dtype=dt).reshape(-1)
            return M, Q, A, b
        tr = s.evaluate(self.t, q, qd)
        return tr.M, tr.Q, tr.A, tr.b

    def manifold(self, z: np.ndarray, j: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(f, velocity-level residuals (ḟ, g)) at z."""
        n = self.n
        dt = complex if np.iscomplexobj(z) else float
        if self.kernels is not None:
            f = self._kj("f", z, j, False).reshape(-1) if "f" in self.kernels else np.zeros(0, dt)
            parts = [self._kj(nm, z, j).reshape(-1) for nm in ("fdot", "g") if nm in self.kernels]
            return f, (np.concatenate(parts) if parts else np.zeros(0, dt))
        s = self.sysn
        f = (
            np.asarray(s.position_residual(self.t, z[:n]), dtype=dt).reshape(-1)
            if s.position_residual is not None
            else np.zeros(0, dt)
        )
        v = (
            np.asarray(s.velocity_residual(self.t, z[:n], z[n:]), dtype=dt).reshape(-1)
            if s.velocity_residual is not None
            else np.zeros(0, dt)
        )
        return f, v


_STRUCTURE: weakref.WeakKeyDictionary[MechanicalSystem, tuple[dict[str, set[int]], bool]] = weakref.WeakKeyDictionary()


def _structure(system: MechanicalSystem) -> tuple[dict[str, set[int]], bool]:
    """(:func:`_dependencies`, :func:`_analytic`) of a model, computed once per model object."""
    got = _STRUCTURE.get(system)
    if got is None:
        got = _STRUCTURE[system] = (_dependencies(system), _analytic(system))
    return got


def _dependencies(system: MechanicalSystem) -> dict[str, set[int]]:
    """Indices of z = (q, q') that each compiled term of the model contains."""
    c = system.coords
    n = c.n
    index = {s: i for i, s in enumerate(c.q)} | {s: n + i for i, s in enumerate(c.qd)}

    def of(*exprs: object) -> set[int]:
        out: set[int] = set()
        for e in exprs:
            out |= {index[s] for s in sp.Matrix(e).free_symbols if s in index}
        return out

    allc = (*system.constraints, *system.monitored)
    hol = [con.exprs for con in allc if con.kind == "holonomic"]
    vel = [con.exprs for con in allc if con.kind == "velocity"]
    fq = of(*hol) if hol else set()
    deps = {
        "M": of(system.mass_matrix),
        "Q": of(system.forces),
        "A": of(system.index_one.A),
        "b": of(system.index_one.b),
        "f": fq,
        "fdot": fq | {i + n for i in fq if i < n},
        "g": of(*vel) if vel else set(),
    }
    if system.input_matrix is not None:
        deps["B"] = of(system.input_matrix)
    return deps


def _jacobian(
    fun: Callable[[np.ndarray, int], np.ndarray], z: np.ndarray, cols: Sequence[int], method: str, f0: np.ndarray | None = None
) -> np.ndarray:
    """∂fun/∂z_j for j in cols (columns), by complex step or Richardson-extrapolated central differences;
    ``fun(z, j)`` may treat every term that does not depend on z_j as constant."""
    out = []
    for j in cols:
        if method == "complex-step":
            zc = z.astype(complex)
            zc[j] += 1j * _CS_STEP
            out.append(np.imag(fun(zc, j)) / _CS_STEP)
        else:
            h = _FD_STEP * max(1.0, abs(z[j]))

            def D(hh: float, j: int = j) -> np.ndarray:
                zp, zm = z.copy(), z.copy()
                zp[j] += hh
                zm[j] -= hh
                return (fun(zp, j) - fun(zm, j)) / (2.0 * hh)

            out.append((4.0 * D(0.5 * h) - D(h)) / 3.0)
    if not out:
        m = (fun(z, -1) if f0 is None else f0).size
        return np.zeros((m, 0))
    return np.column_stack(out)


def _analytic(system: MechanicalSystem) -> bool:
    exprs = [
        system.mass_matrix,
        system.forces,
        system.index_one.A,
        system.index_one.b,
        *(c.exprs for c in (*system.constraints, *system.monitored)),
    ]
    if system.input_matrix is not None:
        exprs.append(system.input_matrix)
    return not any(sp.Matrix(e).has(*_NONANALYTIC) for e in exprs)


def _resolve_names(names: Sequence[str | int] | None, coord_names: tuple[str, ...], what: str) -> list[int]:
    if names is None:
        return []
    if isinstance(names, (str, int, np.integer)):
        names = [names]  # type: ignore[list-item]
    out: list[int] = []
    for nm in names:
        if isinstance(nm, (int, np.integer)) and not isinstance(nm, bool):
            if not 0 <= int(nm) < len(coord_names):
                raise LinearizationError(f"{what}: index {nm} out of range for {len(coord_names)} coordinates")
            out.append(int(nm))
        elif isinstance(nm, str):
            if nm not in coord_names:
                raise LinearizationError(f"{what}: unknown coordinate {nm!r}; coordinates are {list(coord_names)}")
            out.append(coord_names.index(nm))
        else:
            raise TypeError(f"{what} must be coordinate names or indices, got {type(nm).__name__}")
    if len(set(out)) != len(out):
        raise LinearizationError(f"{what} repeats a coordinate: {list(names)}")
    return out


def _row_normalized(P: np.ndarray, rtol: float) -> np.ndarray:
    """Rows scaled to unit norm (the rank decision should not depend on how a constraint is
    scaled); rows below rtol·max(1, largest row norm) are noise of a vanishing gradient: zero."""
    rn = np.linalg.norm(P, axis=1)
    big = rn > rtol * max(1.0, float(rn.max(initial=0.0)))
    return np.where(big[:, None], P / np.where(big, rn, 1.0)[:, None], 0.0)


@refuses_text(text=("method", "on_inconsistent", "independent_coordinates", "independent_speeds"))
def linearize(
    system: MechanicalSystem | NumericSystem,
    q: np.ndarray,
    qd: np.ndarray,
    *,
    t: float = 0.0,
    u: np.ndarray | None = None,
    independent_coordinates: Sequence[str | int] | None = None,
    independent_speeds: Sequence[str | int] | None = None,
    method: Method = "auto",
    manifold_atol: float = 1e-8,
    rank_rtol: float = 1e-9,
    rtol: float | None = None,
    on_inconsistent: InconsistencyPolicy = "raise",
) -> Linearization:
    """Linearize z' = N(z, u), z = (q, q'), of a constrained system at (t, q, q', u).

    N carries the constrained acceleration q'' of the Udwadia–Kalaba equations
    (Eqs. (22)–(27)); z' = N is the explicit ODE of Eqs. (91)–(92).

    Parameters
    ----------
    system : MechanicalSystem or NumericSystem
        With any holonomic, velocity and acceleration constraints.  A NumericSystem
        with constraints needs ``position_residual`` / ``velocity_residual`` (f and
        ḟ, g) for the tangent space.
    q, qd : ndarray, shape (n,)
        The state; it must satisfy f = 0, ḟ = 0, g = 0 to ``manifold_atol``.
    t : float
        Time (for rheonomic constraints and time-dependent forces).
    u : ndarray, shape (n_u,), optional
        Inputs at the point (default zero); B = ∂N/∂u at that u.
    independent_coordinates, independent_speeds : sequence of str or int, optional
        Names (or indices) of the coordinates whose values, and of the coordinates
        whose speeds, are the minimal state x (Kane's independent coordinates and
        speeds); coordinates that are ignorable or dependent are eliminated through
        the constraint Jacobians.  Then ``A_min``, ``B_min`` are returned.
    method : {"auto", "complex-step", "central"}
        Derivative method (module docstring); "auto" is complex step for analytic
        symbolic models, central differences with Richardson extrapolation otherwise.
    manifold_atol : float
        Largest accepted |f|, |ḟ|, |g| at the point.
    rank_rtol : float
        Relative singular-value threshold of the rank decisions (row-normalized Φ,
        the parametrization P T and the closure test of the minimal model).
    rtol, on_inconsistent
        Passed to :func:`ukdyn.udwadia_kalaba`.

    Returns
    -------
    Linearization

    Raises
    ------
    ConstraintError
        The point is off the constraints (the message gives |f|, |ḟ, g|).
    SingularConfigurationError
        The constraint Jacobian Φ loses rank at the point (singular tangent space).
    LinearizationError
        The named independent variables do not parametrize the tangent space (the
        message gives the rank), or their linear model is not closed.
    ModelError
        A NumericSystem with constraints but without residual callables.
    """
    if not isinstance(method, str) or method not in ("auto", "complex-step", "central"):
        raise ArgumentError(f"method must be 'auto', 'complex-step' or 'central', got {method!r}")
    sysn = as_numeric(system)
    n = sysn.n
    q = np.asarray(q, dtype=float).reshape(-1)
    qd = np.asarray(qd, dtype=float).reshape(-1)
    if q.shape != (n,) or qd.shape != (n,):
        raise ShapeError(f"{sysn.name}: q and qd must have shape ({n},), got {q.shape} and {qd.shape}")
    if not (np.all(np.isfinite(q)) and np.all(np.isfinite(qd))):
        raise NonFiniteError(f"{sysn.name}: linearization state contains NaN or inf: q = {q}, qd = {qd}")
    t = float(t)
    bad = (
        ([f"t = {t!r} (must be finite)"] if not np.isfinite(t) else [])
        + ([f"manifold_atol = {manifold_atol!r} (must be >= 0; inf accepts any point)"] if not manifold_atol >= 0.0 else [])
        + ([f"rank_rtol = {rank_rtol!r} (must lie in (0, 1))"] if not 0.0 < rank_rtol < 1.0 else [])
    )
    if bad:  # a NaN t gave NaN Jacobians; a negative manifold_atol called every point off the constraints
        raise ArgumentError(f"{sysn.name}: invalid linearize options: " + "; ".join(bad))
    n_u = sysn.n_inputs
    if u is None:
        u = np.zeros(n_u)
    u = np.asarray(u, dtype=float).reshape(-1)
    if u.shape != (n_u,):
        raise ShapeError(f"{sysn.name}: u must have shape ({n_u},), got {u.shape}")
    auto = method == "auto"
    if auto:
        method = "complex-step" if isinstance(system, MechanicalSystem) and _structure(system)[1] else "central"
    z = np.concatenate([q, qd])
    terms = _Terms(system, t, z)

    # ---- the point: on the manifold?
    f0, v0 = terms.manifold(z)
    if terms.kernels is None and sysn.constraints is not None and not (terms.has_f or terms.has_v):
        raise ModelError(
            f"{sysn.name}: the NumericSystem has constraints but no position_residual / "
            "velocity_residual; give f(t, q) and (ḟ, g)(t, q, qd) so that the tangent space "
            "of the constraint manifold can be computed (with acceleration constraints only, "
            "velocity_residual=lambda t, q, qd: np.zeros(0))"
        )
    ef = float(np.max(np.abs(f0))) if f0.size else 0.0
    ev = float(np.max(np.abs(v0))) if v0.size else 0.0
    if ef > manifold_atol or ev > manifold_atol:
        raise ConstraintError(
            f"{sysn.name}: the linearization point is off the constraint manifold: max |f| = {ef:.3e} "
            f"(holonomic), max |ḟ, g| = {ev:.3e} (velocity level), > manifold_atol = {manifold_atol:.1e}. "
            "Solve f(q) = 0 for the dependent coordinates and the velocity constraints for the dependent "
            "speeds first (or pass a larger manifold_atol)"
        )

    # ---- Jacobians of N: the derivative of the UK solve is a UK solve (module docstring)
    tr = sysn.evaluate(t, q, qd)
    Q0 = tr.Q
    if n_u:
        Bu = sysn.input_influence(t, q)
        Q0 = Q0 + Bu @ u
    else:
        Bu = np.zeros((n, 0))
    res = udwadia_kalaba(tr.M, Q0, tr.A, tr.b, rtol=rtol, groups=tr.groups, on_inconsistent=on_inconsistent)
    qdd, lam = res.qdd, res.lam

    def residuals(zz: np.ndarray, j: int) -> np.ndarray:
        M, Q, A, b = terms.mqab(zz, j)
        if n_u:
            Bz = (
                terms._kj("B", zz, j, False).reshape(n, n_u)
                if terms.kernels is not None
                else np.asarray(cast(Callable, sysn.input_matrix)(t, zz[:n]), dtype=zz.dtype).reshape(n, n_u)
            )
            Q = Q + Bz @ u
        return np.concatenate([Q - M @ qdd - A.T @ lam, b - A @ qdd])

    try:
        R = _jacobian(residuals, z, range(2 * n), method)
    except TypeError:  # a NumPy function without complex support inside the model
        if not (auto and method == "complex-step"):
            raise
        method = "central"
        R = _jacobian(residuals, z, range(2 * n), method)
    if method == "complex-step" and terms.kernels is None:
        _check_complex_step(residuals, z, R, sysn.name)
    m = tr.A.shape[0]
    rhs = np.hstack([R, np.vstack([Bu, np.zeros((m, n_u))])])
    names_z = tuple(sysn.coordinate_names) + tuple(f"{c}'" for c in sysn.coordinate_names)
    dqdd = _derivative_solves(tr.M, tr.A, res, rhs, rtol=rtol, groups=tr.groups)
    if m:
        # consistency of each derivative solve, on the scale of the terms compared,
        # ||A|| ||M⁻¹ r₁|| + ||r₂|| (a derivative can be exactly zero)
        a_b = np.linalg.solve(tr.M, rhs[:n]) if not res.mass_singular else dqdd
        resid = np.linalg.norm(tr.A @ dqdd - rhs[n:], axis=0)
        scale = np.linalg.norm(tr.A) * np.linalg.norm(a_b, axis=0) + np.linalg.norm(rhs[n:], axis=0)
        bad_cols = np.flatnonzero(resid > 1e-8 * scale)
        if bad_cols.size and on_inconsistent != "ignore":
            j = int(bad_cols[0])
            msg = (
                f"{sysn.name}: the derivative of A q'' = b along {(names_z + tuple(sysn.input_names))[j]} is "
                f"inconsistent (residual {resid[j]:.3e}, scale {scale[j]:.3e}): the rank of the constraints "
                "changes at this point; linearize at a regular point"
            )
            if on_inconsistent == "raise":
                raise InconsistentConstraintsError(msg)
            warnings.warn(msg, RuntimeWarning, stacklevel=2)
    A_full = np.zeros((2 * n, 2 * n))
    A_full[:n, n:] = np.eye(n)
    A_full[n:, :] = dqdd[:, : 2 * n]
    B_full = np.zeros((2 * n, n_u))
    B_full[n:, :] = dqdd[:, 2 * n :]

    # ---- tangent space of {f = 0, ḟ = 0, g = 0}
    if f0.size or v0.size:
        nf = f0.size
        Jf = _jacobian(lambda zz, j: terms.manifold(zz, j)[0], z, range(n), method, f0) if nf else np.zeros((0, n))
        Jv = _jacobian(lambda zz, j: terms.manifold(zz, j)[1], z, range(2 * n), method, v0)
        Phi = np.vstack([np.hstack([Jf, np.zeros((nf, n))]), Jv])
        if nf and terms.kernels is None:
            # ∂ḟ/∂q' = f_q: the holonomic gradients must lie in the row space of ∂(velocity residual)/∂q'
            Jvd = Jv[:, n:]
            sv = np.linalg.svd(np.vstack([Jvd, Jf]), compute_uv=False)
            s0 = np.linalg.svd(Jvd, compute_uv=False) if Jvd.size else np.zeros(0)
            tol = 1e-8 * max(1.0, float(sv[0]) if sv.size else 0.0)
            if int(np.sum(sv > tol)) > int(np.sum(s0 > tol)):
                raise ModelError(
                    f"{sysn.name}: velocity_residual must include the holonomic constraints at "
                    "the velocity level, ḟ = f_q q' + f_t, next to g: without them the tangent "
                    "space of {f = 0, ḟ = 0, g = 0} is too large"
                )
    else:
        Phi = np.zeros((0, 2 * n))
    T = _tangent_basis(Phi, terms, z, method, rank_rtol, sysn.name, f0, v0)
    A_r = T.T @ A_full @ T
    B_r = T.T @ B_full
    defect = float(np.linalg.norm(A_full @ T - T @ A_r)) / max(1.0, float(np.linalg.norm(A_full)))
    names = tuple(sysn.coordinate_names) + tuple(f"{c}'" for c in sysn.coordinate_names)
    lin = {
        "t": t,
        "q": q,
        "qd": qd,
        "u": u,
        "A": A_full,
        "B": B_full,
        "constraint_jacobian": Phi,
        "T": T,
        "A_r": A_r,
        "B_r": B_r,
        "tangent_defect": defect,
        "state_names": names,
        "method": method,
    }

    # ---- minimal model in the named independent coordinates and speeds
    ic = _resolve_names(independent_coordinates, sysn.coordinate_names, "independent_coordinates")
    isp = _resolve_names(independent_speeds, sysn.coordinate_names, "independent_speeds")
    if independent_coordinates is not None or independent_speeds is not None:
        idx = ic + [n + i for i in isp]
        if not idx:
            raise LinearizationError("independent_coordinates and independent_speeds are both empty")
        sel = [names[i] for i in idx]
        P = np.eye(2 * n)[idx]
        PT = P @ T
        U, s, Vt = np.linalg.svd(PT) if PT.size else (None, np.zeros(0), np.zeros((T.shape[1],) * 2))
        tol = rank_rtol * (s[0] if s.size and s[0] > 0 else 1.0)
        rk = int(np.sum(s > tol))
        k = len(idx)
        if rk < k:
            raise LinearizationError(
                f"{sysn.name}: the independent variables {sel} do not parametrize the constraint manifold: "
                f"on its tangent space (dimension {T.shape[1]}) they have rank {rk} < {k}, so some of them are "
                "fixed by the others through the constraints (dependent) or by the constraints alone. Name "
                "fewer or other coordinates/speeds"
            )
        pinv = Vt[:k].T @ np.diag(1.0 / s[:k]) @ cast(np.ndarray, U)[:, :k].T  # (P T)⁺; U is set as rk = k > 0
        Ker = Vt[k:].T  # directions of the tangent space that the named variables do not see
        PAT = P @ A_full @ T
        leak = float(np.linalg.norm(PAT @ Ker)) if Ker.size else 0.0
        scale = max(1.0, float(np.linalg.norm(PAT)))
        if leak > 1e3 * rank_rtol * scale:
            raise LinearizationError(
                f"{sysn.name}: the linear model in {sel} is not closed: their derivatives depend on "
                f"{Ker.shape[1]} tangent directions they do not parametrize (||P A T N|| = {leak:.3e}, "
                f"relative {leak / scale:.1e}); name further independent coordinates or speeds (all of Kane's "
                f"independent ones give the full tangent space of dimension {T.shape[1]})"
            )
        lin.update(minimal_names=tuple(sel), A_min=PAT @ pinv, B_min=P @ B_full, lift=T @ pinv)
    return Linearization(**lin)


def _check_complex_step(fun: Callable[[np.ndarray, int], np.ndarray], z: np.ndarray, R: np.ndarray, name: str) -> None:
    """User callables may drop the imaginary part (np.asarray(..., float)): compare the complex-step
    Jacobian along one random direction with a Richardson-extrapolated central difference (four real
    evaluations)."""
    d = np.random.default_rng(1).standard_normal(z.size)
    h = _FD_STEP * max(1.0, float(np.max(np.abs(z))))

    def D(hh: float) -> np.ndarray:
        return (fun(z + hh * d, -1) - fun(z - hh * d, -1)) / (2.0 * hh)

    fd = (4.0 * D(0.5 * h) - D(h)) / 3.0  # Richardson, O(h⁴): one central difference is off by 1e-4 at speed
    cs = R @ d
    err = float(np.max(np.abs(cs - fd)))
    scale = max(float(np.max(np.abs(fd))), float(np.max(np.abs(cs))), 1e-300)
    if err > 1e-4 * scale:
        raise LinearizationError(
            f"{name}: complex-step derivatives disagree with central differences (max difference {err:.3e}, "
            f"relative {err / scale:.1e}): the system's callables do not carry complex arguments through "
            "(e.g. they cast to float). Use method='central'"
        )


def _derivative_solves(
    M: np.ndarray, A: np.ndarray, res: object, rhs: np.ndarray, *, rtol: float | None, groups: tuple
) -> np.ndarray:
    """dq'' for every column (r₁; r₂) of rhs: the UK solution (Eqs. (22)–(27)) with the M and A
    of the point, a_b = M⁻¹ r₁, e = r₂ − A a_b, dq'' = a_b + M⁻¹ Aᵀ K⁺ e, with the K⁺ (and so the
    rank decision) of the solve at the point.  A singular M (augmented solve) goes column by
    column through :func:`udwadia_kalaba`."""
    n = M.shape[0]
    if res.mass_singular:  # type: ignore[attr-defined]
        return (
            np.column_stack(
                [
                    udwadia_kalaba(M, rhs[:n, j], A, rhs[n:, j], rtol=rtol, groups=groups, on_inconsistent="ignore").qdd
                    for j in range(rhs.shape[1])
                ]
            )
            if rhs.shape[1]
            else np.zeros((n, 0))
        )
    a_b = np.linalg.solve(M, rhs[:n])
    if A.shape[0] == 0:
        return a_b
    e = rhs[n:] - A @ a_b
    return a_b + np.linalg.solve(M, A.T @ (res.F @ e))  # type: ignore[attr-defined]


def constraint_jacobian(
    system: MechanicalSystem | NumericSystem, q: np.ndarray, qd: np.ndarray, *, t: float = 0.0, method: Method = "auto"
) -> tuple[np.ndarray, np.ndarray]:
    """Constraint residuals r = (f, ḟ, g) at (t, q, q') and Φ = ∂r/∂z, shape (m, 2n).

    The rows whose null space is the tangent space of the constraint manifold (Eqs. (2)–(3)
    at position and velocity level), differentiated as in :func:`linearize`; the point
    need not satisfy the constraints.
    """
    sysn = as_numeric(system)
    n = sysn.n
    z = np.concatenate([np.asarray(q, dtype=float).reshape(-1), np.asarray(qd, dtype=float).reshape(-1)])
    if z.shape != (2 * n,):
        raise ShapeError(f"{sysn.name}: q and qd must have shape ({n},)")
    if method == "auto":
        method = "complex-step" if isinstance(system, MechanicalSystem) and _structure(system)[1] else "central"
    terms = _Terms(system, float(t), z)
    f0, v0 = terms.manifold(z)
    nf = f0.size
    Jf = _jacobian(lambda zz, j: terms.manifold(zz, j)[0], z, range(n), method, f0) if nf else np.zeros((0, n))
    Jv = _jacobian(lambda zz, j: terms.manifold(zz, j)[1], z, range(2 * n), method, v0) if v0.size else np.zeros((0, 2 * n))
    return np.concatenate([f0, v0]), np.vstack([np.hstack([Jf, np.zeros((nf, n))]), Jv])


def _tangent_basis(
    Phi: np.ndarray, terms: _Terms, z: np.ndarray, method: str, rank_rtol: float, name: str, f0: np.ndarray, v0: np.ndarray
) -> np.ndarray:
    """Orthonormal basis of ker Φ; refuse a point where Φ loses rank (singular tangent space)."""
    N2 = Phi.shape[1]
    if Phi.shape[0] == 0:
        return np.eye(N2)
    Pn = _row_normalized(Phi, rank_rtol)
    _, s, Vt = np.linalg.svd(Pn)
    smax = s[0] if s.size else 0.0
    r = int(np.sum(s > rank_rtol * max(smax, 1.0))) if smax > 0 else 0
    if r > 0 and s[r - 1] < 1e-6 * smax:
        raise SingularConfigurationError(
            f"{name}: the tangent space of the constraint manifold is nearly singular: the row-normalized "
            f"constraint Jacobian ∂(f, ḟ, g)/∂z has singular values down to {s[r - 1]:.3e} "
            f"(largest {smax:.3e}); the constraints are nearly dependent here (a singular configuration)"
        )
    if r < Phi.shape[0]:
        # dependent rows: redundant everywhere (allowed, as in the UK solve) or only here (singular)
        rng = np.random.default_rng(0)
        dz = 1e-4 * rng.standard_normal(N2) * np.maximum(1.0, np.abs(z))
        zz = z + dz
        nf = f0.size
        n = N2 // 2
        # every term evaluated (no sparsity shortcut: the point is not the base point)
        Jf = _jacobian(lambda x, j: terms.manifold(x)[0], zz, range(n), method) if nf else np.zeros((0, n))
        Jv = _jacobian(lambda x, j: terms.manifold(x)[1], zz, range(N2), method) if v0.size else np.zeros((0, N2))
        Phi2 = _row_normalized(np.vstack([np.hstack([Jf, np.zeros((nf, n))]), Jv]), rank_rtol)
        s2 = np.linalg.svd(Phi2, compute_uv=False)
        r2 = int(np.sum(s2 > 1e-6 * max(s2[0], 1.0))) if s2.size else 0
        if r2 > r:
            raise SingularConfigurationError(
                f"{name}: singular tangent space: the constraint Jacobian ∂(f, ḟ, g)/∂z has rank {r} of "
                f"{Phi.shape[0]} rows at the linearization point but rank {r2} nearby; the constraint "
                "manifold is not smooth here (or a constraint has a vanishing gradient, e.g. a squared "
                "constraint f² = 0). Linearize at a regular point or rewrite the constraint"
            )
    return Vt[r:].T.copy()
