"""The reference block: time-only values of the closed loop and the unwrapped angle signals."""

from __future__ import annotations

from typing import Sequence

import sympy as sp

from ...expressions import as_expr
from ..layout import Layout

__all__ = ["split_time", "angle_lines"]


def _is_time_name(name: str) -> bool:
    return name == "_t" or name.startswith("_ang_")


def split_time(exprs: Sequence[sp.Basic]) -> tuple[list[sp.Basic], list[tuple[sp.Symbol, sp.Basic]]]:
    """Replace every maximal subexpression of t (and parameters) alone by a symbol ``_T{k}``.

    Time-only parts (the reference's closed forms, sin 2t, cos 2t, ...) are then
    evaluated by the generated ``timeblock`` once per distinct stage time (RK4:
    twice per step, t_n + dt/2 and t_n + dt, the latter reused at t_{n+1})
    instead of once per right-hand side.  Time-only terms of a sum or product
    are grouped into one symbol.  Returns the new expressions and the
    (symbol, expression) pairs in order of first use.
    """
    found: dict[sp.Basic, sp.Symbol] = {}
    kinds: dict[sp.Basic, int] = {}
    walked: dict[sp.Basic, sp.Basic] = {}

    def kind(e: sp.Basic) -> int:
        # 0: no time; 1: time and parameters only; 2: depends on the state.  From the arguments,
        # memoized over the DAG (free_symbols at every node was quadratic in the expression's size)
        k = kinds.get(e)
        if k is None:
            if e.is_Symbol:
                k = 2 if e.name.startswith(("_q", "_v")) else (1 if _is_time_name(e.name) else 0)
            elif not e.args:
                k = 0
            else:
                k = max(kind(a) for a in e.args)
            kinds[e] = k
        return k

    def sym(e: sp.Basic) -> sp.Symbol:
        if e not in found:
            found[e] = sp.Symbol(f"_T{len(found)}", real=True)
        return found[e]

    def walk(e: sp.Basic) -> sp.Basic:
        r = walked.get(e)
        if r is None:
            r = walked[e] = _walk(e)
        return r

    def _walk(e: sp.Basic) -> sp.Basic:
        if e.is_Symbol and e.name.startswith("_ang_"):
            return sym(e)
        if e.is_Atom:
            return e
        k = kind(e)
        if k == 0:
            return e
        if k == 1:
            return sym(e)
        if e.is_Add or e.is_Mul:
            timed = [x for x in e.args if not x.is_Atom and kind(x) == 1]
            if len(timed) > 1:
                rest = [walk(x) for x in e.args if x.is_Atom or kind(x) != 1]
                return e.func(sym(e.func(*timed)), *rest)
        return e.func(*[walk(x) for x in e.args])

    out = [walk(as_expr(e)) if e != 0 else e for e in exprs]
    return out, [(v, k) for k, v in found.items()]


def angle_lines(layout: Layout, name: str, raw: str) -> list[str]:
    """Lines that unwrap the angle signal ``name`` (raw, wrapped value ``raw``) against the
    scratch ``s``: add the branch offset, move by the multiple of 2π nearest to the last angle,
    and keep the result as the last angle."""
    last, off = layout.ANGLE_LAST, layout.ANGLE_OFFSET
    a = f"_ang_{name}"
    return [
        f"{a} = {raw} + s[{off}]",
        f"{a} = {a} + 6.283185307179586 * math.floor((s[{last}] - {a}) / 6.283185307179586 + 0.5)",
        f"s[{last}] = {a}",
    ]
