"""Import a model built with ``sympy.physics.mechanics``.

A formed :class:`~sympy.physics.mechanics.LagrangesMethod`,
:class:`~sympy.physics.mechanics.KanesMethod` or
:class:`~sympy.physics.mechanics.System` becomes a
:class:`~ukdyn.MechanicalSystem` M(q, t) q'' = Q_b(q, q', t) (+ B_u u) with its
constraints (Eqs. (1)–(4)): the dynamic symbols q_i(t), q_i'(t), q_i''(t) are
replaced by the symbols of :func:`ukdyn.coordinates`, the inputs named in
``inputs`` are split off as B_u = ∂F/∂u (Eq. (29); F must be affine in them).

What is imported
----------------
* **LagrangesMethod**, with or without ``hol_coneqs`` / ``nonhol_coneqs``: the
  dynamic part (without the Lagrange multipliers) is the unconstrained model;
  ``hol_coneqs`` become holonomic constraints, ``nonhol_coneqs`` velocity
  constraints, and the Udwadia–Kalaba solve supplies the multipliers' forces.
* **KanesMethod** with any kinematic differential equations
  K_u(q, t) u + K_q'(q, t) q' + f_k(q, t) = 0 and with dependent coordinates
  and speeds (``configuration_constraints``, ``velocity_constraints``).
  ukdyn's models are in q, q', q''; the generalized speeds are *expressed in
  the coordinates' derivatives*, u = W(q, t) q' + w(q, t) with
  W = -K_u⁻¹ K_q' (a division when K_u is diagonal, the usual ``u_i - ... = 0``
  form, an LU solve when it is triangular, else adj(K_u) / det(K_u), so that no
  spurious pivot such as the cos θ of a rotation block is divided by), and Kane's unconstrained equations
  M_u u' = F_u become

      (Wᵀ M_u W) q'' = Wᵀ (F_u - M_u (W' q' + w')),

  Kane's equations projected on the partial velocities of the q' (the same
  Gauss function, so the same constrained accelerations, since
  u' = W q'' + W' q' + w').  This keeps M symmetric positive definite and every
  other part of ukdyn (constraints in q, inverse dynamics, UEP, compiled
  kernels) unchanged, where carrying both q and u as coordinates would double
  n and make M singular.  With dependent speeds, sympy's formed equations are
  already reduced to the independent speeds (Fr + A_rsᵀ Fr_dep), from which
  the unconstrained M_u cannot be recovered, so the equations are formed once
  more with every speed independent, from the method's own frame, bodies,
  loads and kinematic equations.  Auxiliary speeds are set to zero.
  Configuration constraints become holonomic constraints, velocity
  constraints (written in u) velocity constraints in q'.
* **System** (sympy ≥ 1.13) after ``form_eoms()``: its ``eom_method``.

A velocity constraint that is, at generic random states, a combination of the
time derivatives of the holonomic ones (sympy's ``System`` and the usual rolling
contact give the derivative of the contact height as a velocity constraint too)
is not enforced twice: it is kept as a monitored constraint, whose drift
simulations record.

Further constraints may be added on the ukdyn side (``constraints=``), written
either in ukdyn's symbols or in the mechanics dynamic symbols.

Example
-------
>>> import sympy as sp
>>> from sympy.physics import mechanics as me
>>> x, y = me.dynamicsymbols("x y")
>>> m, g = sp.symbols("m g")
>>> N = me.ReferenceFrame("N"); O = me.Point("O"); P = O.locatenew("P", x * N.x + y * N.y)
>>> P.set_vel(N, P.pos_from(O).dt(N))
>>> lm = me.LagrangesMethod(me.Lagrangian(N, me.Particle("p", P, m)), [x, y],
...                         forcelist=[(P, -m * g * N.y)], frame=N)
>>> _ = lm.form_lagranges_equations()
>>> sysm = from_mechanics(lm, parameters={"m": 1.0, "g": 9.81, "l": 1.0},
...                       constraints=[("holonomic", x**2 + y**2 - sp.Symbol("l")**2)])
>>> sysm.n
2
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Iterable, Mapping, Sequence

import numpy as np
import sympy as sp

from ..constraints import (
    AccelerationConstraint,
    Constraint,
    HolonomicConstraint,
    VelocityConstraint,
)
from ..coordinates import Coordinates, coordinates
from ..errors import ModelError
from ..expressions import as_expr
from ..lambdify import numeric_function
from ..model import MechanicalSystem

__all__ = ["from_mechanics", "mechanics_substitution"]

_MAKERS = {"holonomic": HolonomicConstraint, "velocity": VelocityConstraint, "acceleration": AccelerationConstraint}


def _name(f: sp.Basic) -> str:
    return f.func.__name__ if isinstance(f, sp.core.function.AppliedUndef) else str(f)


def mechanics_substitution(q: Sequence[sp.Basic], coords: Coordinates, speeds: Sequence[sp.Basic] | None = None) -> dict:
    """Mapping from mechanics dynamic symbols to ukdyn symbols.

    q_i(t) → q_i, q_i'(t) → q_i', q_i''(t) → q_i'', the Kane speeds u_i(t) → q_i'
    and u_i'(t) → q_i'' (only meaningful when u = q'), and the mechanics time
    symbol → t.
    """
    from sympy.physics.mechanics import dynamicsymbols

    t_me = dynamicsymbols._t
    rep: dict = {}
    for i, qi in enumerate(q):
        rep[qi.diff(t_me, 2)] = coords.qdd[i]
        rep[qi.diff(t_me)] = coords.qd[i]
        if speeds is not None:
            rep[speeds[i].diff(t_me)] = coords.qdd[i]
            rep[speeds[i]] = coords.qd[i]
    for i, qi in enumerate(q):
        rep[qi] = coords.q[i]
    rep[t_me] = coords.t
    return rep


def _apply(expr: sp.Basic, rep: dict) -> sp.Basic:
    # derivatives first: xreplace matches whole nodes top-down, so Derivative(q(t), t)
    # is replaced before q(t) inside it would be
    out = as_expr(expr, "model expression").xreplace({k: v for k, v in rep.items() if isinstance(k, sp.Derivative)})
    return out.xreplace({k: v for k, v in rep.items() if not isinstance(k, sp.Derivative)})


@dataclass(frozen=True)
class _Imported:
    """The unconstrained model and its constraints, in mechanics dynamic symbols."""

    q: list
    M: sp.Matrix  # in q'' form: M q'' = F
    F: sp.Matrix
    holonomic: list  # f(q, t)
    velocity: list  # g(q, q', t)


def _zero_dynamic(exprs: sp.MatrixBase, syms: Sequence[sp.Basic]) -> sp.Matrix:
    """Set dynamic symbols (auxiliary speeds) and their derivatives to zero."""
    from sympy.physics.mechanics import dynamicsymbols

    if not syms:
        return sp.Matrix(exprs)
    t = dynamicsymbols._t
    d = {s.diff(t): 0 for s in syms}
    return sp.Matrix(exprs).xreplace(d).xreplace({s: 0 for s in syms})


def _from_lagrange(lm: Any) -> _Imported:
    if getattr(lm, "eom", None) is None:
        raise ModelError("LagrangesMethod is not formed: call form_lagranges_equations() first")
    q = list(lm.q)
    n_hol = len(getattr(lm, "_hol_coneqs", sp.Matrix()))
    coneqs = list(lm.coneqs) if lm.coneqs else []
    hol = list(getattr(lm, "_hol_coneqs", sp.Matrix())) if n_hol else []
    # without multipliers: the dynamic part m_d q'' = f_d (sympy's mass_matrix has the λ columns appended)
    M = sp.Matrix(lm.mass_matrix)[:, : len(q)]
    F = sp.Matrix(lm.forcing)
    return _Imported(q=q, M=M, F=F, holonomic=hol, velocity=coneqs[n_hol:])


def _solve_small(A: sp.Matrix, B: sp.Matrix) -> sp.Matrix:
    """A⁻¹ B with no division by anything but what A's singularity needs.

    Diagonal A (the usual ``u_i - ... = 0``): division by the diagonal; triangular A:
    the LU solve, whose pivots are the diagonal.  Otherwise adj(A) B / det(A): a
    symbolic LU solve pivots on the first entry that is not identically zero, e.g.
    cos θ of a rotation block, and leaves 1/cos θ factors that cancel only in exact
    arithmetic (a knife edge's y'' was 0.1 instead of 0.5 at θ = π/2 exactly).
    """
    if A.is_diagonal():
        return sp.Matrix(B.shape[0], B.shape[1], lambda i, j: B[i, j] / A[i, i])
    if A.is_lower or A.is_upper:
        return A.LUsolve(B)
    det = A.det(method="berkowitz")
    det = sp.trigsimp(det) if det.has(sp.sin, sp.cos) else det
    return (A.adjugate(method="berkowitz") * B) / det


def _kane_kinematics(km: Any) -> tuple[sp.Matrix, sp.Matrix, sp.Matrix]:
    """(K_u, K_q', f_k) of K_u u + K_q' q' + f_k = 0 as the user wrote them."""
    if getattr(km, "_k_ku_implicit", None) is not None and len(km._k_ku_implicit):
        return sp.Matrix(km._k_ku_implicit), sp.Matrix(km._k_kqdot_implicit), sp.Matrix(km._f_k_implicit)
    # sympy < 1.12 keeps only the explicit form q' = -(k_ku u + f_k)
    return sp.Matrix(km._k_ku), sp.Matrix(km._k_kqdot), sp.Matrix(km._f_k)


def _complete_kinematics(Ku: sp.Matrix, u: Sequence[sp.Basic]) -> list[int]:
    """Indices k of speeds whose unit rows e_k complete K_u (n × o, rank n) to a regular o × o matrix."""
    from ..symbolic import generic_rank

    rows = Ku
    chosen: list[int] = []
    r = generic_rank(rows)
    for k in range(len(u)):
        if len(chosen) == len(u) - Ku.shape[0]:
            break
        trial = rows.col_join(sp.Matrix([[1 if j == k else 0 for j in range(len(u))]]))
        rk = generic_rank(trial)
        if rk > r:
            rows, r = trial, rk
            chosen.append(k)
    return chosen


def _from_kane(km: Any) -> _Imported:
    from sympy.physics.mechanics import KanesMethod, dynamicsymbols

    if getattr(km, "_fr", None) is None:
        raise ModelError("KanesMethod is not formed: call kanes_equations(bodies, loads) first")
    t = dynamicsymbols._t
    q, u = list(km.q), list(km.u)
    if len(u) < len(q):
        raise ModelError(
            f"KanesMethod with {len(u)} generalized speeds {u} for {len(q)} coordinates {q}: its kinematic "
            "equations embed velocity constraints, and Kane's equations give no dynamics in the directions "
            "they exclude, which the Udwadia–Kalaba form needs; declare one speed per coordinate (dependent "
            "ones with velocity_constraints=) instead"
        )
    uaux = list(getattr(km, "_uaux", []) or [])
    udep = list(getattr(km, "_udep", []) or [])
    Ku, Kq, fk = _kane_kinematics(km)
    kd_user = list(Ku * sp.Matrix(u) + Kq * sp.Matrix([qi.diff(t) for qi in q]) + fk)
    q_model = list(q)
    if len(u) > len(q):
        # speeds without a coordinate (e.g. the velocity of a rolling disc's centre when its position is
        # not tracked): each gets an ignorable coordinate s_k with s_k' = u_k, completing the kinematics
        extra = _complete_kinematics(Ku, u)
        for k in extra:
            sk = dynamicsymbols(f"{_name(u[k])}_int")
            q_model.append(sk)
            Ku = Ku.col_join(sp.Matrix([[1 if j == k else 0 for j in range(len(u))]]))
            Kq = Kq.row_join(sp.zeros(Kq.shape[0], 1)).col_join(sp.Matrix([[0] * Kq.shape[1] + [-1]]))
            fk = fk.col_join(sp.zeros(1, 1))
    qd = [qi.diff(t) for qi in q_model]
    # u = W q' + w from K_u u + K_q' q' + f_k = 0
    u_expr = -_solve_small(Ku, Kq * sp.Matrix(qd) + fk)
    u_expr = _zero_dynamic(u_expr, uaux)
    W = u_expr.jacobian(qd)
    from ..symbolic import generic_rank

    if generic_rank(W) < len(q_model):
        raise ModelError(
            f"the kinematic differential equations of the KanesMethod do not determine the "
            f"speeds {u} from the coordinates' derivatives {qd} (W = ∂u/∂q' is singular at "
            "generic states)"
        )
    if udep:
        # sympy's equations are reduced to the independent speeds: form the unconstrained ones
        bodies = getattr(km, "bodies", None) or getattr(km, "bodylist", None)
        loads = getattr(km, "loads", None) or getattr(km, "forcelist", None)
        if not bodies:
            raise ModelError(
                "the KanesMethod has dependent speeds but no bodies stored; construct it "
                "with bodies= or call kanes_equations(bodies, loads)"
            )
        free = KanesMethod(km._inertial, q_ind=q, u_ind=u, kd_eqs=kd_user)
        free.kanes_equations(bodies, loads if loads else None)
        Mu, Fu = sp.Matrix(free.mass_matrix), sp.Matrix(free.forcing)
    else:
        Mu, Fu = sp.Matrix(km.mass_matrix), sp.Matrix(km.forcing)
    Mu, Fu = _zero_dynamic(Mu, uaux), _zero_dynamic(Fu, uaux)
    udot = [ui.diff(t) for ui in u]
    stray = sorted({str(s) for s in Fu.atoms(sp.Derivative) if s in udot})
    if stray:
        raise ModelError(f"the Kane forcing depends on speed derivatives {stray}; it must not")
    hol = list(getattr(km, "_f_h", sp.Matrix()) or [])
    k_nh, f_nh = getattr(km, "_k_nh", sp.Matrix()), getattr(km, "_f_nh", sp.Matrix())
    vel_u = list(sp.Matrix(k_nh) * sp.Matrix(u) + sp.Matrix(f_nh)) if len(k_nh) else []
    vel_u = list(_zero_dynamic(sp.Matrix(vel_u), uaux)) if vel_u else []
    q = q_model
    if all(u_expr[i] == qd[i] for i in range(len(q))):
        # u = q': Kane's equations are already in q''
        to_q = {**{ud: q2 for ud, q2 in zip(udot, (qi.diff(t, 2) for qi in q))}, **dict(zip(u, qd))}

        def sub(m: sp.MatrixBase) -> sp.Matrix:
            d = {k: v for k, v in to_q.items() if isinstance(k, sp.Derivative)}
            return sp.Matrix(m).xreplace(d).xreplace({k: v for k, v in to_q.items() if k not in d})

        return _Imported(q=q, M=sub(Mu), F=sub(Fu), holonomic=hol, velocity=list(sub(sp.Matrix(vel_u))) if vel_u else [])
    to_qd = dict(zip(u, u_expr))
    Fu_q = Fu.xreplace(to_qd)
    # u' = W q'' + zeta, zeta = W' q' + w'
    qdd_zero = {qi.diff(t, 2): 0 for qi in q}
    zeta = u_expr.diff(t).xreplace(qdd_zero)
    MW = Mu * W
    M = W.T * MW
    F = W.T * (Fu_q - Mu * zeta)
    vel = list(sp.Matrix(vel_u).xreplace(to_qd)) if vel_u else []
    return _Imported(q=q, M=M, F=F, holonomic=hol, velocity=vel)


def _split_redundant(
    coords: Coordinates, hol: list, vel: list, parameters: Mapping[str, float], *, points: int = 3, seed: int = 0
) -> tuple[list[int], list[int]]:
    """Indices of the velocity constraints to enforce and of those implied by the holonomic ones.

    Greedy numeric rank test of the velocity-level constraint rows [f_q; g_q']
    at random states (coordinates, speeds and time uniform in [0.5, 1.5],
    parameters at their values where given, others uniform too): a velocity
    row that raises the rank at no point is redundant.  The Jacobians are
    taken numerically by the complex step, Im f(x + i h e_k) / h with
    h = 1e-30 (exact to rounding for analytic f, no symbolic differentiation).
    """
    if not vel:
        return [], []
    c = coords
    exprs = sp.Matrix([*hol, *vel])
    syms = sorted(exprs.free_symbols - set(c.q) - set(c.qd) - {c.t}, key=str)
    values = {s: parameters[s.name] for s in syms if s.name in parameters}
    rest = [s for s in syms if s not in values]
    fn = numeric_function([c.t, *c.q, *c.qd, *rest], exprs, cse=True, values=values)
    n, nh = c.n, len(hol)
    h = 1e-30
    rng = np.random.default_rng(seed)
    mats = []
    for _ in range(points):
        t0, q0, v0 = rng.uniform(0.5, 1.5), rng.uniform(0.5, 1.5, n), rng.uniform(0.5, 1.5, n)
        pv = rng.uniform(0.5, 1.5, len(rest))
        J = np.empty((nh + len(vel), n))
        try:
            with np.errstate(all="ignore"):
                for k in range(n):
                    dq = q0.astype(complex)
                    dq[k] += 1j * h
                    col_q = np.asarray(fn(t0, *dq, *v0, *pv), dtype=complex).reshape(-1).imag / h
                    dv = v0.astype(complex)
                    dv[k] += 1j * h
                    col_v = np.asarray(fn(t0, *q0, *dv, *pv), dtype=complex).reshape(-1).imag / h
                    J[:nh, k], J[nh:, k] = col_q[:nh], col_v[nh:]
        except Exception:  # noqa: BLE001, S112 - undefined at this point: use the other points
            continue
        if np.all(np.isfinite(J)):
            mats.append(J)
    if not mats:
        return list(range(len(vel))), []

    def rank(idx: list[int]) -> int:
        return max(np.linalg.matrix_rank(m[idx], tol=1e-9 * max(np.abs(m).max(), 1.0)) if idx else 0 for m in mats)

    keep_rows = list(range(len(hol)))
    r = rank(keep_rows)
    keep, drop = [], []
    for k in range(len(vel)):
        trial = keep_rows + [len(hol) + k]
        rk = rank(trial)
        if rk > r:
            keep_rows, r = trial, rk
            keep.append(k)
        else:
            drop.append(k)
    return keep, drop


def from_mechanics(
    method: object,
    *,
    parameters: Mapping[str, float] | None = None,
    inputs: Sequence[sp.Basic] = (),
    input_names: Sequence[str] | None = None,
    constraints: Iterable[Constraint | tuple[str, object]] = (),
    name: str = "mechanics model",
) -> MechanicalSystem:
    """A :class:`~ukdyn.MechanicalSystem` from a formed Lagrange or Kane method or a System.

    Parameters
    ----------
    method : LagrangesMethod, KanesMethod or System
        Already formed (``form_lagranges_equations()`` / ``kanes_equations()`` /
        ``System.form_eoms()``).  Lagrange: with or without ``hol_coneqs`` and
        ``nonhol_coneqs``.  Kane: any kinematic differential equations, with or
        without dependent coordinates and speeds (see the module docstring for
        how u ≠ q' is imported).
    parameters : mapping of str to float
        Values of every other symbol (checked: unknown names are rejected).
    inputs : sequence of sympy symbols or dynamic symbols
        Actuator inputs that appear affinely in the forcing; B_u = ∂F/∂u (Eq. (29)).
    input_names : sequence of str, optional
        Default: the inputs' names.
    constraints : iterable
        Further :class:`~ukdyn.Constraint` objects in ukdyn symbols, or
        ``(kind, exprs)`` pairs with kind in {"holonomic", "velocity",
        "acceleration"} and expressions in the mechanics dynamic symbols.
    name : str

    Returns
    -------
    MechanicalSystem
        Coordinates named after the q_i(t) (independent then dependent, in
        the method's order); the method's holonomic constraints first, then its
        velocity constraints, then ``constraints``.

    Raises
    ------
    ModelError
        Unformed method, fewer Kane speeds than coordinates, kinematic equations
        that do not determine u from q', loads with unknown dynamic symbols
        (e.g. constraint forces brought into evidence: the Udwadia–Kalaba solve
        computes those), forcing not affine in the inputs, unknown constraint kind.
    """
    from sympy.physics.mechanics import KanesMethod, LagrangesMethod

    try:  # sympy >= 1.13
        from sympy.physics.mechanics import System
    except ImportError:  # pragma: no cover - older sympy
        System = None
    if System is not None and isinstance(method, System):
        if method.eom_method is None:
            raise ModelError("the System has no equations of motion yet: call system.form_eoms() first")
        method = method.eom_method
    if isinstance(method, LagrangesMethod):
        imp = _from_lagrange(method)
    elif isinstance(method, KanesMethod):
        imp = _from_kane(method)
    else:
        raise ModelError(
            f"expected a sympy.physics.mechanics LagrangesMethod or KanesMethod (or a System), got {type(method).__name__}"
        )
    q = imp.q
    names = [_name(qi) for qi in q]
    coords = coordinates(names)
    rep = mechanics_substitution(q, coords)
    M = imp.M.applyfunc(lambda e: _apply(e, rep))
    F = imp.F.applyfunc(lambda e: _apply(e, rep))
    u_syms = [_apply(u, rep) for u in inputs]
    u_plain = [sp.Symbol(f"__u{i}") for i in range(len(u_syms))]
    F = F.xreplace(dict(zip(u_syms, u_plain)))
    stray = sorted(
        {
            str(f)
            for f in (
                M.atoms(sp.Derivative)
                | F.atoms(sp.Derivative)
                | M.atoms(sp.core.function.AppliedUndef)
                | F.atoms(sp.core.function.AppliedUndef)
            )
        }
    )
    if stray:
        raise ModelError(
            f"the equations contain dynamic symbols that are neither coordinates, speeds nor inputs: {stray}. "
            "Pass actuator inputs as inputs=; constraint forces brought into evidence (e.g. with auxiliary "
            "speeds) must be left out of the loads, the Udwadia–Kalaba solve computes them"
        )
    B = None
    if u_plain:
        B = F.jacobian(u_plain)
        if any(sp.simplify(e.diff(w)) != 0 for e in B if e.has(*u_plain) for w in u_plain):
            raise ModelError(
                f"the forcing is not affine in the inputs {list(inputs)}; B_u = ∂F/∂u must not depend on u (Eq. (29))"
            )
        F = F.xreplace({u: 0 for u in u_plain})
    hol = [_apply(h, rep) for h in imp.holonomic]
    vel = [_apply(g, rep) for g in imp.velocity]
    cons: list[Constraint] = []
    mons: list[Constraint] = []
    if hol:
        cons.append(HolonomicConstraint(hol, name="configuration"))
    keep, drop = _split_redundant(coords, hol, vel, dict(parameters or {}))
    if keep:
        cons.append(VelocityConstraint([vel[k] for k in keep], name="velocity"))
    if drop:
        mons.append(VelocityConstraint([vel[k] for k in drop], name="velocity (implied by configuration)"))
    for k, con in enumerate(constraints):
        if isinstance(con, Constraint):
            cons.append(con)
            continue
        try:
            kind, exprs = con  # type: ignore[misc]
        except (TypeError, ValueError):
            raise ModelError(f"constraint {k} must be a Constraint or a (kind, exprs) pair, got {con!r}") from None
        if kind not in _MAKERS:
            raise ModelError(f"constraint {k}: unknown kind {kind!r}; use one of {sorted(_MAKERS)}")
        ex = exprs if isinstance(exprs, (list, tuple, sp.MatrixBase)) else [exprs]
        cons.append(_MAKERS[kind]([_apply(e, rep) for e in ex], name=f"{kind}_{k}"))
    if input_names is None:
        input_names = [_name(u) for u in inputs]
    return MechanicalSystem(
        coords=coords,
        mass_matrix=M,
        forces=F,
        parameters=dict(parameters or {}),
        constraints=tuple(cons),
        input_matrix=B,
        monitored=tuple(mons),
        input_names=tuple(input_names) if B is not None else (),
        name=name,
    )
