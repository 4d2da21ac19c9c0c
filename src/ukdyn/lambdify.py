"""The one place where SymPy expressions become Python callables (``sympy.lambdify``).

Every numeric function that ukdyn builds from a symbolic expression goes
through :func:`numeric_function`, so that the choices are made once:

* **modules** — NumPy (``"numpy"``) for everything that runs in a simulation;
  mpmath (``"mpmath"``) only for the extended-precision checks of a model
  (e.g. the symmetry of M(q, t), Eq. (1));
* **common subexpressions** — ``cse`` is stated by every caller (CSE makes
  large matrices fast to evaluate; small scalar laws are printed as they are);
* **values** — parameter symbols are replaced by ``sympy.Float`` values
  (:func:`substitute_values`) before printing, never passed as text;
* **shape and dtype** — with ``shape`` the callable returns an ndarray of that
  shape and dtype (an empty shape gives zeros without printing anything);
  without it, what the printed function returns (scalars, lists or arrays
  shaped like array arguments), for callers that broadcast over time grids or
  evaluate at complex points.

This module depends on nothing but SymPy, NumPy and :mod:`ukdyn.errors`; it
is the leaf of the compile layer (:mod:`ukdyn.compile` builds the kernels of a model on it).
"""

from __future__ import annotations

from typing import Any, Callable, Literal, Mapping, Sequence

import numpy as np
import sympy as sp

from .errors import ArgumentError

__all__ = ["numeric_function", "substitute_values"]

Backend = Literal["numpy", "mpmath"]
_BACKENDS = ("numpy", "mpmath")


def substitute_values(expr: sp.Basic, values: Mapping[sp.Symbol, float]) -> sp.Basic:
    """``expr`` with every symbol of ``values`` replaced by its ``sympy.Float``.

    Parameters
    ----------
    expr : sympy expression or Matrix
    values : mapping of sympy.Symbol to float
        Numeric values of parameters (e.g. m, I_zz of Table 1).

    Returns
    -------
    sympy expression or Matrix
        Same type and shape as ``expr``.
    """
    return expr.xreplace({k: sp.Float(v) for k, v in values.items()})


def numeric_function(
    args: sp.Symbol | Sequence[sp.Symbol],
    expr: sp.Basic | Sequence[Any],
    *,
    cse: bool,
    shape: tuple[int, ...] | None = None,
    dtype: type = float,
    values: Mapping[sp.Symbol, float] | None = None,
    backend: Backend = "numpy",
) -> Callable[..., Any]:
    """A Python callable ``f(*args)`` that evaluates ``expr`` numerically.

    Parameters
    ----------
    args : sympy.Symbol or sequence of sympy.Symbol
        The positional arguments of the callable, in order (one symbol gives a
        function of one argument, e.g. f(t) of a time law).
    expr : sympy expression, Matrix, or (nested) list of them
        What the callable evaluates.
    cse : bool
        Extract common subexpressions before printing.
    shape : tuple of int, optional
        Output shape: the callable returns ``ndarray`` of this shape and
        ``dtype``.  Without it the printed function is returned as it is.
    dtype : type
        Element type of the shaped output (``float``, or ``complex`` for
        complex-step derivatives); ignored without ``shape``.
    values : mapping of sympy.Symbol to float, optional
        Parameter values substituted before printing (:func:`substitute_values`).
    backend : {"numpy", "mpmath"}
        Numeric module the expression is printed for.

    Returns
    -------
    callable
    """
    if backend not in _BACKENDS:
        raise ArgumentError(
            f"backend must be one of {_BACKENDS} (NumPy for simulation, mpmath for "
            f"extended-precision checks), got {backend!r:.60}"
        )
    if values:
        expr = substitute_values(expr, values)  # type: ignore[arg-type]
    if shape is not None and int(np.prod(shape)) == 0:
        return lambda *a: np.zeros(shape, dtype=dtype)
    fn = sp.lambdify(args, expr, modules=backend, cse=cse)
    if shape is None:
        return fn

    def shaped(*a: Any) -> np.ndarray:
        return np.asarray(fn(*a), dtype=dtype).reshape(shape)

    return shaped
