"""Import a model built with ``sympy.physics.mechanics``.

A formed :class:`~sympy.physics.mechanics.LagrangesMethod` or
:class:`~sympy.physics.mechanics.KanesMethod` gives the mass matrix and the
forcing vector of M(q, t) q'' = F(q, q', t, u) (Eq. (1)).  They become a
:class:`~ukdyn.MechanicalSystem`: the dynamic symbols q_i(t), q_i'(t) (or the
Kane speeds u_i = q_i') are replaced by the symbols of :func:`ukdyn.coordinates`,
the inputs named in ``inputs`` are split off as B_u = ∂F/∂u (Eq. (29); F must be
affine in them), and constraints are added on the ukdyn side (holonomic,
velocity or acceleration, Eqs. (2)–(4)), written either in ukdyn's symbols or in
the mechanics dynamic symbols.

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

from typing import Iterable, Mapping, Sequence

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
from ..model import MechanicalSystem

__all__ = ["from_mechanics", "mechanics_substitution"]

_MAKERS = {"holonomic": HolonomicConstraint, "velocity": VelocityConstraint,
           "acceleration": AccelerationConstraint}


def _name(f: sp.Basic) -> str:
    return f.func.__name__ if isinstance(f, sp.core.function.AppliedUndef) else str(f)


def mechanics_substitution(q: Sequence[sp.Basic], coords: Coordinates,
                           speeds: Sequence[sp.Basic] | None = None) -> dict:
    """Mapping from mechanics dynamic symbols to ukdyn symbols.

    q_i(t) → q_i, q_i'(t) → q_i', q_i''(t) → q_i'', the Kane speeds u_i(t) → q_i'
    and u_i'(t) → q_i'', and the mechanics time symbol → t.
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


def from_mechanics(method: object, *, parameters: Mapping[str, float] | None = None,
                   inputs: Sequence[sp.Basic] = (), input_names: Sequence[str] | None = None,
                   constraints: Iterable[Constraint | tuple[str, object]] = (),
                   name: str = "mechanics model") -> MechanicalSystem:
    """A :class:`~ukdyn.MechanicalSystem` from a formed Lagrange or Kane method.

    Parameters
    ----------
    method : LagrangesMethod or KanesMethod
        Already formed (``form_lagranges_equations()`` / ``kanes_equations()``),
        without its own constraints (add them here instead) and, for Kane, with
        the kinematic equations u_i = q_i'.
    parameters : mapping of str to float
        Values of every other symbol (checked: unknown names are rejected).
    inputs : sequence of sympy symbols or dynamic symbols
        Actuator inputs that appear affinely in the forcing; B_u = ∂F/∂u.
    input_names : sequence of str, optional
        Default: the inputs' names.
    constraints : iterable
        :class:`~ukdyn.Constraint` objects in ukdyn symbols, or ``(kind, exprs)``
        pairs with kind in {"holonomic", "velocity", "acceleration"} and
        expressions in the mechanics dynamic symbols.
    name : str

    Returns
    -------
    MechanicalSystem
        Coordinates named after the q_i(t).

    Raises
    ------
    ModelError
        Unformed method, constrained method, Kane speeds that are not q', forcing
        not affine in the inputs, unknown constraint kind.
    """
    from sympy.physics.mechanics import KanesMethod, LagrangesMethod, dynamicsymbols

    t_me = dynamicsymbols._t
    problems: list[str] = []
    if isinstance(method, LagrangesMethod):
        if getattr(method, "eom", None) is None:
            raise ModelError("LagrangesMethod is not formed: call form_lagranges_equations() first")
        if len(getattr(method, "lam_vec", [])):
            problems.append("the LagrangesMethod has its own constraints (Lagrange multipliers "
                            f"{list(method.lam_vec)}); build it without them and pass them as constraints=")
        q = list(method.q)
        speeds = None
        M, F = sp.Matrix(method.mass_matrix), sp.Matrix(method.forcing)
    elif isinstance(method, KanesMethod):
        if getattr(method, "_fr", None) is None:
            raise ModelError("KanesMethod is not formed: call kanes_equations(bodies, loads) first")
        q = list(method.q)
        speeds = list(method.u)
        if len(speeds) != len(q) or len(getattr(method, "_udep", [])) or len(getattr(method, "_qdep", [])):
            problems.append("KanesMethod with dependent speeds/coordinates or len(u) != len(q) is not "
                            "supported; use u_i = q_i' and pass constraints here")
        else:
            kd = method.kindiffdict()
            for qi, ui in zip(q, speeds):
                if sp.simplify(kd.get(qi.diff(t_me), sp.nan) - ui) != 0:
                    problems.append(f"kinematic equation {qi.diff(t_me)} = {kd.get(qi.diff(t_me))} is not "
                                    f"{qi.diff(t_me)} = {ui}; only u = q' is supported")
        M, F = sp.Matrix(method.mass_matrix), sp.Matrix(method.forcing)
    else:
        raise ModelError(f"expected a sympy.physics.mechanics LagrangesMethod or KanesMethod, "
                         f"got {type(method).__name__}")
    if problems:
        raise ModelError("cannot import the mechanics model:\n  - " + "\n  - ".join(problems))
    names = [_name(qi) for qi in q]
    coords = coordinates(names)
    rep = mechanics_substitution(q, coords, speeds)
    M = M.applyfunc(lambda e: _apply(e, rep))
    F = F.applyfunc(lambda e: _apply(e, rep))
    u_syms = [_apply(u, rep) for u in inputs]
    u_plain = [sp.Symbol(f"__u{i}") for i in range(len(u_syms))]
    F = F.xreplace(dict(zip(u_syms, u_plain)))
    B = None
    if u_plain:
        B = F.jacobian(u_plain)
        if any(sp.simplify(e) != 0 for e in B.jacobian(u_plain)):
            raise ModelError(f"the forcing is not affine in the inputs {list(inputs)}; B_u = ∂F/∂u "
                             "must not depend on u (Eq. (29))")
        F = F.xreplace({u: 0 for u in u_plain})
    cons: list[Constraint] = []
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
    return MechanicalSystem(coords=coords, mass_matrix=M, forces=F, parameters=dict(parameters or {}),
                            constraints=tuple(cons), input_matrix=B,
                            input_names=tuple(input_names) if B is not None else (), name=name)
