"""Parameter values of a symbolic model: names or symbols to floats, checked once.

:func:`resolve_parameters` is the single check behind ``MechanicalSystem(parameters=...)``:
every free symbol that is not a coordinate, speed or time needs a real, finite
value, and a name that appears in no expression is refused (with the closest
name as a hint).  Values are never parsed from text.
"""

from __future__ import annotations

import difflib
from typing import Iterable, Mapping

import numpy as np
import sympy as sp

from .errors import ParameterError
from .expressions import as_expr

__all__ = ["resolve_parameters"]


def resolve_parameters(
    exprs: Iterable[sp.Basic],
    parameters: Mapping[sp.Symbol | str, float],
    allowed: set[sp.Symbol],
) -> dict[sp.Symbol, float]:
    """Map parameter names/symbols to values, checking every free symbol has one.

    Parameters
    ----------
    exprs : iterable of sympy expressions
        Every expression of the model (M, Q_b, constraints, B_u).
    parameters : mapping of sympy.Symbol or str to float
        The values given by the user.
    allowed : set of sympy.Symbol
        Symbols that need no value (t, q, q', q'').

    Returns
    -------
    dict of sympy.Symbol to float
        Keyed by the symbols found in ``exprs``.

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
            close = difflib.get_close_matches(name, list(by_name), n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            problems.append(f"parameter {name!r} appears in no expression of the model{hint}")
            continue
        sym_number = isinstance(val, sp.Basic) and bool(val.is_number) and val.is_real is not False
        if not sym_number and (
            isinstance(val, (str, bytes, bool, np.bool_)) or not isinstance(val, (int, float, np.integer, np.floating))
        ):
            shown = str(val)[:60] if isinstance(val, (str, bytes)) else type(val).__name__
            problems.append(
                f"parameter {name!r} has non-numeric value {shown!r} (a real number is needed; text is never evaluated)"
            )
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
