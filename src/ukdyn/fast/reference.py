"""The reference signals of the closed loop as closed-form expressions of t."""

from __future__ import annotations

from typing import Mapping, Sequence

import sympy as sp

from ..compile import reference_signals
from ..expressions import as_expr

__all__ = ["signal_expressions", "used_signals"]


def signal_expressions(
    reference: object, signals: Sequence[tuple[str, int]], t: sp.Symbol
) -> tuple[dict[tuple[str, int], sp.Expr], dict[str, sp.Expr]]:
    """Expressions in ``t`` of each reference signal ``(name, k)`` = d^k name/dt^k.

    ``reference`` is a :class:`ukdyn.Plan` (signals ``xi, eta, phi``; ``phi`` is
    the continuous heading of Eq. (55), unwrapped in the generated code) or a
    mapping ``{name: sympy expression of a symbol named t}``.

    Returns the derivative expressions and, for angle signals used at order 0,
    the raw (wrapped) angle expression.
    """
    from ..planning import Plan

    base: dict[str, sp.Expr] = {}
    angle_raw: dict[str, sp.Expr] = {}
    derivs: dict[str, sp.Expr] = {}
    if isinstance(reference, Plan):
        pt = reference.law.t
        on = {reference.path.gamma: reference.law.gamma}
        base["xi"] = reference.path.xi.subs(on).xreplace({pt: t})
        base["eta"] = reference.path.eta.subs(on).xreplace({pt: t})
        xi_p = sp.diff(reference.path.xi, reference.path.gamma)
        eta_p = sp.diff(reference.path.eta, reference.path.gamma)
        angle_raw["phi"] = sp.atan2(eta_p, xi_p).subs(on).xreplace({pt: t})
        derivs["phi"] = reference.phidot.xreplace({pt: t})  # Eq. (56)
    elif isinstance(reference, Mapping):
        for name, e in reference.items():
            e = as_expr(e, f"reference {name!r}")
            ts = [s for s in e.free_symbols if isinstance(s, sp.Symbol)]
            bad = [s for s in ts if s.name != t.name]
            if bad:
                raise ValueError(f"reference {name!r} may depend on t only, found {sorted(map(str, bad))}")
            base[str(name)] = e.xreplace({s: t for s in ts})
    elif reference is not None:
        raise TypeError(f"reference must be a Plan or a mapping of name to SymPy expression of t, got {type(reference).__name__}")
    out: dict[tuple[str, int], sp.Expr] = {}
    angles: dict[str, sp.Expr] = {}
    for name, k in signals:
        if name in angle_raw:
            if k == 0:
                angles[name] = angle_raw[name]
                out[(name, k)] = sp.Symbol(f"_ang_{name}", real=True)
            else:
                out[(name, k)] = sp.diff(derivs[name], t, k - 1)
        elif name in base:
            out[(name, k)] = sp.diff(base[name], t, k) if k else base[name]
        else:
            have = sorted(set(base) | set(angle_raw))
            raise ValueError(f"the reference gives no signal {name!r} (has {have})")
    return out, angles


def used_signals(exprs: Sequence[sp.Basic], t: sp.Symbol) -> tuple[tuple[str, int], ...]:
    """Signals that really appear (a bare f(t) inside a Derivative does not count)."""
    found = set(reference_signals(exprs, t))
    keep = set()
    for name, k in found:
        f = sp.Function(name)(t)
        target = f.diff(t, k) if k else f
        for e in exprs:
            e = as_expr(e, "model expression")
            if k:
                if target in e.atoms(sp.Derivative):
                    keep.add((name, k))
                    break
            else:
                stripped = e.replace(lambda x: isinstance(x, sp.Derivative), lambda x: sp.Integer(0))
                if target in stripped.atoms(sp.core.function.AppliedUndef):
                    keep.add((name, k))
                    break
    return tuple(sorted(keep))
