"""A tracking law bound to its plan (:class:`~ukdyn.control.FastLaw`) as the compiled ``rhs`` of
:func:`ukdyn.fast.compile_system`, callable from numba code.

The generated module's ``rhs(t, z, p, pp, s, out, u)`` evaluates the closed loop of the plant and
the law (Eqs. (67)–(88)) and returns the law's inputs u at the state z; the study engine calls it on
the state the controller sees, with the model's nominal parameters (the law's own), through the
address of ``rhs`` compiled for :func:`law_signature` (:func:`first_class`): the engine's loop is
compiled once per plant and takes any law of that signature as an argument.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from ...control.plant import FastLaw, ParametricPlant
from ...errors import ArgumentError
from ...planning import Plan
from ...validation import refuses_text

__all__ = ["LawKernel", "compile_law", "law_cache_key", "law_plan", "law_signature", "first_class"]


@dataclass(frozen=True, eq=False)
class LawKernel:
    """The compiled ``rhs`` of a law and the arrays it is called with.

    Attributes
    ----------
    rhs : callable ``(t, z, p, pp, s, out, u) -> int``
        The generated module's ``rhs`` (numba dispatcher): z' into ``out`` (2n,), the law's inputs
        into ``u`` (n_u,); returns an error code of :data:`ukdyn.fast.codegen.ERRORS` (0 = none).
    p : ndarray, shape (n_p,)
        Parameters of the law and the model (nominal values, the module's ``PARAM_NAMES``).
    pp : ndarray
        The module's precomputed values of ``p`` (``prepare``).
    s0 : ndarray, shape (2,)
        Initial angle-unwrapping state of the plan's heading (copied for every rollout).
    key : str
        Cache key of the generated module.
    module : module
        The generated module.
    entry : object
        ``rhs`` as a numba first-class function of :func:`law_signature` (:func:`first_class`), the
        study loop's argument ``law_rhs``.
    """

    rhs: Callable[..., Any]
    p: np.ndarray
    pp: np.ndarray
    s0: np.ndarray
    key: str
    module: Any
    entry: Any = None

    def __call__(self, t: float, z: np.ndarray) -> np.ndarray:
        """u of the law at (t, z), shape (n_u,), with a fresh angle state (for tests and tables)."""
        out = np.empty(np.size(z))
        u = np.empty(int(self.module.NU))
        code = self.rhs(float(t), np.ascontiguousarray(z, dtype=float), self.p, self.pp, self.s0.copy(), out, u)
        if code:
            raise ArgumentError(f"the compiled law failed at t = {t} with code {int(code)}")
        return u


@refuses_text()
def law_plan(law: FastLaw) -> Plan | None:
    """The Plan a FastLaw is bound to (``FastLaw(law, plan)`` or ``FastLaw(law, plan.reference)``), or None.

    Parameters
    ----------
    law : FastLaw
        The bound law.
    """
    ref = getattr(law, "reference", None)
    if isinstance(ref, Plan):
        return ref
    owner = getattr(ref, "__self__", None)
    if isinstance(owner, Plan) and getattr(ref, "__func__", None) is Plan.reference:
        return owner
    return None


def law_signature() -> Any:
    """numba's signature ``int64(float64, float64[::1] × 6)`` of a law's ``rhs(t, z, p, pp, s, out, u)``:
    t, then C-contiguous float arrays z (2n,), p, pp, s (2,), out (2n,) and u (n_u,), as the study
    loop and the Python callers (:meth:`LawKernel.__call__`, the feedforward tables) pass them."""
    from numba import types

    a = types.float64[::1]
    return types.int64(types.float64, a, a, a, a, a, a)


@refuses_text()
def first_class(rhs: Any) -> Any:
    """``rhs`` compiled for :func:`law_signature` as a numba first-class function (called by its address).

    The argument types alone select the compiled version (as a call from Python does), so that a
    version in numba's disk cache is loaded, not compiled again, and the Python calls use the same
    machine code as the loop.

    Parameters
    ----------
    rhs : numba dispatcher
        A generated module's ``rhs`` (numba backend).

    Returns
    -------
    numba.core.types.function_type.CompileResultWAP
        Typed by numba as ``FunctionType(law_signature())``: every law of the plant gives the loop
        the same argument type, so the loop is compiled once.

    Raises
    ------
    ArgumentError
        For a function that is not a numba dispatcher, or whose ``rhs`` does not return int64.
    """
    from numba.core.dispatcher import Dispatcher
    from numba.core.types.function_type import CompileResultWAP

    if not isinstance(rhs, Dispatcher):
        raise ArgumentError(f"first_class needs a numba dispatcher (the generated rhs), got {type(rhs).__name__}")
    sig = law_signature()
    args = tuple(sig.args)
    rhs.compile(args)
    cres = rhs.overloads[args]
    if cres.signature.return_type != sig.return_type:
        raise ArgumentError(f"the compiled law's rhs returns {cres.signature.return_type}, the study loop needs int64")
    return CompileResultWAP(cres)


_MEMO: dict[tuple[int, int], tuple[FastLaw, LawKernel]] = {}


def _bound_plan(law: FastLaw) -> Plan:
    if not isinstance(law, FastLaw):
        raise ArgumentError(f"law must be a FastLaw, got {type(law).__name__}")
    plan = law_plan(law)
    if plan is None:
        raise ArgumentError("the compiled law needs a FastLaw bound to a ukdyn.Plan (FastLaw(law, plan.reference))")
    return plan


@refuses_text()
def law_cache_key(law: FastLaw, plant: ParametricPlant) -> str:
    """Cache key of the module :func:`compile_law` generates for ``law`` on ``plant`` (without generating it).

    Parameters
    ----------
    law : FastLaw
        A :class:`~ukdyn.TrackingLaw` bound to a :class:`~ukdyn.Plan`.
    plant : ParametricPlant
        The model the law was derived for.

    Returns
    -------
    str
        The key of :func:`ukdyn.fast.compile_system` for the same inputs (:attr:`LawKernel.key`).

    Raises
    ------
    ArgumentError
        For a law that is not bound to a Plan.
    """
    from ...integrators import RK4
    from ..build import cache_key

    return cache_key(plant.system, law.law, _bound_plan(law), None, RK4, "uk")


@refuses_text()
def compile_law(law: FastLaw, plant: ParametricPlant) -> LawKernel:
    """The compiled law of ``law`` on the plant model of ``plant`` (kept in the private kernel cache).

    Parameters
    ----------
    law : FastLaw
        A :class:`~ukdyn.TrackingLaw` bound to a :class:`~ukdyn.Plan` (its ``reference``).
    plant : ParametricPlant
        The model the law was derived for (its system is the compiled plant of the module).

    Returns
    -------
    LawKernel

    Raises
    ------
    ArgumentError
        For a law that is not bound to a Plan.
    """
    from .. import compile_system

    from ...integrators import RK4

    plan = _bound_plan(law)
    memo = _MEMO.get((id(law), id(plant)))
    if memo is not None and memo[0] is law:
        return memo[1]
    cs = compile_system(plant.system, law=law.law, reference=plan, method=RK4, solve="uk", backend="numba")  # law_cache_key
    nb = cs._numba_module()
    mod = nb or cs._m
    p = cs.default_parameters.copy()
    pp = np.empty(int(mod.NPP))
    code = mod.prepare(p, pp)
    if code:
        raise ArgumentError(f"the compiled law's parameters fail (code {int(code)})")
    entry = first_class(mod.rhs) if nb is not None else mod.rhs
    out = LawKernel(rhs=mod.rhs, p=p, pp=pp, s0=cs._angle0.copy(), key=cs.key, module=mod, entry=entry)
    _MEMO[(id(law), id(plant))] = (law, out)
    return out
