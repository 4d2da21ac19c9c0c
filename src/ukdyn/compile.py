"""From symbolic expressions to numeric kernels (NumPy via ``sympy.lambdify``).

Reference signals
-----------------
Virtual constraints of inverse dynamics contain prescribed functions of time,
written as undefined SymPy functions, e.g. ``xi(t)``.  Their values and time
derivatives are not known symbolically; each ``Derivative(xi(t), (t, k))`` is
replaced by a plain symbol and the compiled kernel takes the vector of those
values as its last argument.  :func:`reference_signals` lists them in a fixed
order, each as ``(function name, derivative order)``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Iterable, Mapping, Sequence

import numpy as np
import sympy as sp

from .coordinates import Coordinates
from .errors import ParameterError
from .expressions import as_expr, as_matrix

__all__ = ["Kernel", "compile_kernel", "reference_signals", "resolve_parameters"]


def reference_signals(exprs: Iterable[sp.Basic], t: sp.Symbol) -> tuple[tuple[str, int], ...]:
    """Undefined functions of t (and their derivatives) that appear in exprs.

    Returns
    -------
    tuple of (str, int)
        ``(name, k)`` for each ``d^k name(t)/dt^k`` found, sorted.
    """
    found: set[tuple[str, int]] = set()
    for e in exprs:
        e = as_expr(e)
        for d in e.atoms(sp.Derivative):
            if isinstance(d.expr, sp.core.function.AppliedUndef) and d.expr.args == (t,):
                found.add((d.expr.func.__name__, int(d.derivative_count)))
        for f in e.atoms(sp.core.function.AppliedUndef):
            if f.args == (t,):
                found.add((f.func.__name__, 0))
            else:
                raise ParameterError(
                    f"undefined function {f} must be a function of time {t} alone to be used as a reference signal"
                )
    return tuple(sorted(found))


def _signal_symbol(name: str, k: int) -> sp.Symbol:
    return sp.Symbol(f"__ref_{name}_{k}", real=True)


def _replace_signals(e: sp.Basic, t: sp.Symbol, signals: Sequence[tuple[str, int]]) -> sp.Basic:
    from .signals import replace_signals

    if not signals or not isinstance(e, sp.Basic):
        return e
    return replace_signals(e, t, {(name, k): _signal_symbol(name, k) for name, k in signals})


def resolve_parameters(
    exprs: Iterable[sp.Basic],
    parameters: Mapping[sp.Symbol | str, float],
    allowed: set[sp.Symbol],
) -> dict[sp.Symbol, float]:
    """Map parameter names/symbols to values, checking every free symbol has one.

    Raises
    ------
    ParameterError
        For a parameter name that appears in no expression (likely misspelled)
        or for a free symbol without a value.  All problems are listed.
    """
    free: set[sp.Symbol] = set()
    for e in exprs:
        free |= {s for s in as_expr(e).free_symbols if isinstance(s, sp.Symbol)}
    free -= allowed
    free = {s for s in free if not s.name.startswith("__ref_")}
    by_name = {s.name: s for s in free}
    out: dict[sp.Symbol, float] = {}
    problems = []
    seen: set[str] = set()
    for key, val in parameters.items():
        name = key.name if isinstance(key, sp.Symbol) else str(key)
        if name in seen:
            problems.append(f"parameter {name!r} is given twice (as a symbol and as a name)")
            continue
        seen.add(name)
        if name not in by_name:
            import difflib

            close = difflib.get_close_matches(name, list(by_name), n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            problems.append(f"parameter {name!r} appears in no expression of the model{hint}")
            continue
        sym_number = isinstance(val, sp.Basic) and bool(val.is_number) and val.is_real is not False
        if not sym_number and (isinstance(val, (str, bytes, bool, np.bool_))
                               or not isinstance(val, (int, float, np.integer, np.floating))):
            shown = str(val)[:60] if isinstance(val, (str, bytes)) else type(val).__name__
            problems.append(f"parameter {name!r} has non-numeric value {shown!r} (a real number is needed; "
                            "text is never evaluated)")
            continue
        v = float(val)
        if not np.isfinite(v):
            problems.append(f"parameter {name!r} has non-finite value {v}")
        out[by_name[name]] = v
    missing = sorted(s.name for s in free if s not in out)
    if missing:
        problems.append(f"symbols without a value: {missing}; pass them in parameters=")
    if problems:
        raise ParameterError("invalid parameters: " + "; ".join(problems))
    return out


@dataclass(frozen=True, eq=False)
class Kernel:
    """A compiled function ``(t, q, qd[, r]) -> ndarray`` of fixed output shape.

    Attributes
    ----------
    shape : tuple of int
        Output shape.
    signals : tuple of (str, int)
        Reference signals expected in ``r`` (empty if none).
    """

    func: Callable[..., object]
    shape: tuple[int, ...]
    signals: tuple[tuple[str, int], ...]

    def __call__(self, t: float, q: np.ndarray, qd: np.ndarray | None = None,
                 r: np.ndarray | None = None) -> np.ndarray:
        args = [t, *q]
        if qd is not None:
            args.extend(qd)
        if self.signals:
            if r is None:
                raise ValueError(f"this kernel needs reference signals {self.signals}")
            args.extend(r)
        out = np.asarray(self.func(*args), dtype=float)
        return out.reshape(self.shape)


def compile_kernel(
    expr: sp.MatrixBase | sp.Basic,
    coords: Coordinates,
    parameters: Mapping[sp.Symbol, float],
    *,
    velocities: bool = True,
    signals: Sequence[tuple[str, int]] | None = None,
) -> Kernel:
    """Compile a symbolic vector or matrix into a NumPy kernel.

    Parameters
    ----------
    expr : sympy.Matrix or expression
    coords : Coordinates
    parameters : dict of sympy.Symbol to float
        Values substituted before compilation.
    velocities : bool
        Whether the kernel takes q' (False for M(q, t), B_u(q, t), f(q, t)).
    signals : sequence of (str, int), optional
        Reference signals; by default those found in ``expr``.

    Returns
    -------
    Kernel
    """
    mat = as_matrix(expr, "expr") if isinstance(expr, sp.MatrixBase) else sp.Matrix([as_expr(expr, "expr")])
    shape = tuple(int(s) for s in (expr.shape if isinstance(expr, sp.MatrixBase) else ()))
    if signals is None:
        signals = reference_signals(list(mat), coords.t)
    mat = mat.xreplace({k: sp.Float(v) for k, v in parameters.items()})
    mat = mat.applyfunc(lambda e: _replace_signals(e, coords.t, signals))
    args = [coords.t, *coords.q]
    if velocities:
        args.extend(coords.qd)
    args.extend(_signal_symbol(n, k) for n, k in signals)
    if mat.shape[0] * mat.shape[1] == 0:
        zeros = np.zeros(shape)
        return Kernel(func=lambda *a: zeros, shape=shape, signals=tuple(signals))
    fn = sp.lambdify(args, mat, modules="numpy", cse=True)
    return Kernel(func=fn, shape=shape or (1,), signals=tuple(signals))
