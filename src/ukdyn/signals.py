"""Replacement of the reference signals d^k f(t)/dt^k in a symbolic expression.

Virtual constraints and outputs contain prescribed functions of time, written as
undefined SymPy functions, e.g. ``xi(t)`` and its derivatives.  Both the NumPy
kernels (:mod:`ukdyn.compile`, which puts a plain symbol per signal) and the
generated fast kernels (:mod:`ukdyn.fast`, which put the signal's closed form in
t) replace them through :func:`replace_signals`.  This module imports SymPy
only (no numba), so both layers can use it.
"""

from __future__ import annotations

from typing import Mapping

import sympy as sp

__all__ = ["replace_signals"]


def replace_signals(e: sp.Basic, t: sp.Symbol, values: Mapping[tuple[str, int], sp.Basic]) -> sp.Basic:
    """Substitute each signal d^k f(t)/dt^k of ``values`` by its value, highest orders first.

    Parameters
    ----------
    e : sympy.Basic
        Expression containing the signals.
    t : sympy.Symbol
        The time symbol the signals are functions of.
    values : mapping of (str, int) to sympy.Basic
        ``(name, k)`` -> the expression (or symbol) that replaces ``d^k name(t)/dt^k``
        (``k = 0``: ``name(t)`` itself).

    Returns
    -------
    sympy.Basic
        ``e`` with every signal of ``values`` replaced.

    Notes
    -----
    The highest derivative orders are replaced first, so that the ``f(t)`` inside a
    ``Derivative(f(t), (t, k))`` is not replaced before its derivative; among
    signals of the same order the order of ``values`` is kept.
    """
    for name, k in sorted(values, key=lambda nk: -nk[1]):
        f = sp.Function(name)(t)
        e = e.xreplace({(f.diff(t, k) if k else f): values[(name, k)]})
    return e
