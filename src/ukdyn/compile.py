"""From symbolic models to numeric kernels (NumPy, printed by :mod:`ukdyn.lambdify`).

:func:`compile_kernel` turns one symbolic vector or matrix into a
:class:`Kernel` ``(t, q, qd[, r]) -> ndarray``; :func:`system_kernels` and
:func:`numeric_system` compile every term of a :class:`~ukdyn.MechanicalSystem`
(M, Q_b, A, b, B_u and the constraint residuals) and assemble its
:class:`~ukdyn.NumericSystem` view (what ``MechanicalSystem.numeric`` returns).
The model itself knows nothing of compilation.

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

from .constraints import jacobian
from .coordinates import Coordinates
from .errors import ModelError, ParameterError
from .expressions import as_expr, as_matrix
from .lambdify import numeric_function, substitute_values
from .model import MechanicalSystem, NumericSystem

__all__ = ["Kernel", "compile_kernel", "reference_signals", "system_kernels", "numeric_system"]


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

    def __call__(self, t: float, q: np.ndarray, qd: np.ndarray | None = None, r: np.ndarray | None = None) -> np.ndarray:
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
    mat = substitute_values(mat, parameters)
    mat = mat.applyfunc(lambda e: _replace_signals(e, coords.t, signals))
    args = [coords.t, *coords.q]
    if velocities:
        args.extend(coords.qd)
    args.extend(_signal_symbol(n, k) for n, k in signals)
    if mat.shape[0] * mat.shape[1] == 0:
        zeros = np.zeros(shape)
        return Kernel(func=lambda *a: zeros, shape=shape, signals=tuple(signals))
    fn = numeric_function(args, mat, cse=True)
    return Kernel(func=fn, shape=shape or (1,), signals=tuple(signals))


def system_kernels(system: MechanicalSystem) -> dict[str, Kernel]:
    """Kernels of every term of a symbolic system, Eqs. (1)–(4) and (13)–(18).

    Parameters
    ----------
    system : MechanicalSystem

    Returns
    -------
    dict of str to Kernel
        ``M``, ``Q``, ``A``, ``b``; ``B`` with inputs; ``f`` and ``fdot`` (f and
        f' = f_q q' + f_t of the holonomic constraints, enforced and monitored)
        and ``g`` (velocity constraints) when there are any.

    Raises
    ------
    ModelError
        If a term contains prescribed functions of time (those belong in the
        virtual constraints of inverse dynamics).
    """
    c, p = system.coords, system._parameter_symbols
    form = system.index_one
    k = {
        "M": compile_kernel(system.mass_matrix, c, p, velocities=False),
        "Q": compile_kernel(system.forces, c, p),
        "A": compile_kernel(form.A, c, p),
        "b": compile_kernel(form.b, c, p),
    }
    if system.input_matrix is not None:
        k["B"] = compile_kernel(system.input_matrix, c, p, velocities=False)
    allc = (*system.constraints, *system.monitored)
    hol = [e for con in allc if con.kind == "holonomic" for e in con.exprs]
    vel = [e for con in allc if con.kind == "velocity" for e in con.exprs]
    if hol:
        k["f"] = compile_kernel(sp.Matrix(hol), c, p, velocities=False)
        fm = sp.Matrix(hol)
        k["fdot"] = compile_kernel(jacobian(fm, c.q_vec) * c.qd_vec + fm.diff(c.t), c, p)
    if vel:
        k["g"] = compile_kernel(sp.Matrix(vel), c, p)
    for name, kern in k.items():
        if kern.signals:
            raise ModelError(
                f"model {system.name!r}: {name} contains prescribed functions of time {kern.signals}; "
                "those belong in virtual constraints of inverse dynamics, not in the physical model"
            )
    return k


def numeric_system(system: MechanicalSystem) -> NumericSystem:
    """The :class:`~ukdyn.NumericSystem` of a symbolic system, from its kernels.

    Parameters
    ----------
    system : MechanicalSystem

    Returns
    -------
    NumericSystem
        M, Q_b, (A, b), B_u and the position/velocity residuals as compiled
        NumPy functions of (t, q[, q']).
    """
    k = system._kernels
    n = system.n
    A_k, b_k = k["A"], k["b"]
    f_k, fd_k, g_k = k.get("f"), k.get("fdot"), k.get("g")

    def constraints(t: float, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return A_k(t, q, qd), b_k(t, q, qd).reshape(-1)

    def pos_res(t: float, q: np.ndarray) -> np.ndarray:
        return f_k(t, q).reshape(-1)  # type: ignore[misc]  # only used when f_k is not None

    def vel_res(t: float, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        parts = []
        if fd_k is not None:
            parts.append(fd_k(t, q, qd).reshape(-1))
        if g_k is not None:
            parts.append(g_k(t, q, qd).reshape(-1))
        return np.concatenate(parts)

    M_k, Q_k = k["M"], k["Q"]
    B_k = k.get("B")
    return NumericSystem(
        n=n,
        mass_matrix=lambda t, q: M_k(t, q),
        forces=lambda t, q, qd: Q_k(t, q, qd).reshape(-1),
        constraints=constraints if system.index_one.n_constraints else None,
        groups=system.index_one.groups,
        input_matrix=(lambda t, q: B_k(t, q)) if B_k is not None else None,
        position_residual=pos_res if f_k is not None else None,
        velocity_residual=vel_res if (fd_k is not None or g_k is not None) else None,
        coordinate_names=system.coords.names,
        input_names=system.input_names,
        name=system.name,
    )
