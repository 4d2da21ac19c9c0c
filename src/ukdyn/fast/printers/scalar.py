"""Scalar SymPy expressions as Python text: the printer, CSE blocks, the loads of the inputs."""

from __future__ import annotations

from typing import Sequence

import sympy as sp
from sympy.printing.pycode import PythonCodePrinter

from ...expressions import as_expr
from .. import _emit as E
from ..layout import Layout
from ..spec import ClosedLoopSpec
from .signals import angle_lines

__all__ = ["pr", "cse_block", "matrix_vals", "vec_vals", "free_symbols", "prologue"]


class _Printer(PythonCodePrinter):
    """Python/numba printer: ``math.*`` functions, floats printed exactly."""

    def _print_Float(self, expr: sp.Float) -> str:  # noqa: N802 (sympy API)
        return repr(float(expr))


_PRINTER = _Printer({"fully_qualified_modules": True, "standard": "python3"})


def pr(e: sp.Basic) -> str:
    """Python text of the SymPy expression ``e``."""
    return _PRINTER.doprint(e)


def matrix_vals(mat: sp.Matrix | None, table: dict[sp.Basic, str]) -> list[list[E.Val]]:
    """Entries of ``mat`` as their text in ``table`` (None for a structural zero)."""
    if mat is None:
        return []
    return [[table.get(mat[i, j]) if mat[i, j] != 0 else None for j in range(mat.shape[1])] for i in range(mat.shape[0])]


def vec_vals(mat: sp.Matrix | None, table: dict[sp.Basic, str]) -> list[E.Val]:
    """Entries of the vector ``mat`` as their text in ``table`` (None for a structural zero)."""
    if mat is None:
        return []
    return [table.get(e) if e != 0 else None for e in mat]


def cse_block(
    em: E.Emitter, exprs: list[sp.Basic], prefix: str, calls: dict[sp.Basic, sp.Symbol] | None = None
) -> dict[sp.Basic, str]:
    """Emit one CSE block; map each distinct nonzero expression to source text.

    With ``calls`` (a dict, filled here) the block's named function calls of the inputs alone
    (``cos(_q2)``, ...) are recorded by expression, for a later block to reuse (:func:`reuse_calls`).
    """
    uniq: list[sp.Basic] = []
    seen = set()
    for e in exprs:
        if e != 0 and e not in seen:
            seen.add(e)
            uniq.append(e)
    if not uniq:
        return {}
    reps, red = sp.cse(uniq, symbols=sp.numbered_symbols(prefix), order="none")
    for s, v in reps:
        em.assign_any(str(s), pr(v))
        if calls is not None and isinstance(v, sp.Function) and all(a.is_Symbol for a in v.args):
            calls.setdefault(v, s)
    table: dict[sp.Basic, str] = {}
    for e, r in zip(uniq, red):
        if r.is_Symbol or r.is_Number:
            table[e] = pr(r)
        else:
            table[e] = em.assign(pr(r))  # type: ignore[assignment]
    return table


def free_symbols(exprs: Sequence[sp.Basic]) -> set[sp.Symbol]:
    return set().union(*(as_expr(e).free_symbols for e in exprs)) if exprs else set()


def prologue(
    em: E.Emitter, layout: Layout, spec: ClosedLoopSpec, free: set[sp.Symbol], *, params: bool, angles: bool = False
) -> None:
    """Loads of the inputs that ``free`` uses: q, q' from ``z``, parameters from ``p`` (if ``params``),
    time-only values from ``T``, ``_t``; with ``angles`` the unwrapped angle signals."""
    names = {s.name for s in free}
    n = layout.n
    for i in range(n):
        if f"_q{i}" in names:
            em.sline(f"_q{i} = z[{layout.q_slot(i)}]")
        if f"_v{i}" in names:
            em.sline(f"_v{i} = z[{layout.v_slot(i)}]")
    for j in range(layout.n_params):
        if params and f"_p{j}" in names:
            em.sline(f"_p{j} = p[{j}]")
    for k in sorted((s.name for s in free if s.name.startswith("_T")), key=lambda x: int(x[2:])):
        em.sline(f"{k} = T[{k[2:]}]")
    if "_t" in names or angles:
        em.sline("_t = t")
    for name, raw in spec.angles if angles else ():
        if f"_ang_{name}" in names:
            for line in angle_lines(layout, name, pr(raw)):
                em.sline(line)
