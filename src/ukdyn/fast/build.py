"""From ukdyn's symbolic objects to a :class:`~ukdyn.fast.spec.ClosedLoopSpec` and its cache key.

Hooks used (public attributes only): ``MechanicalSystem.{coords, mass_matrix,
forces, constraints, input_matrix, parameters, index_one}``,
``TrackingLaw.{system, trajectory, null_space, singular_rtol, input_rtol,
on_manifold, index_one, total_force}``, ``Plan.{path, law, t0, phidot,
heading}``.
"""

from __future__ import annotations

import hashlib
import math
from typing import Mapping, cast

import numpy as np
import sympy as sp

from ..errors import ModelError, ParameterError
from ..expressions import as_expr
from ..integrators import RK4, ButcherTableau
from ..inverse import TrackingLaw
from ..model import MechanicalSystem
from ..planning import Plan
from ..signals import replace_signals
from .cache import source_fingerprint
from .closed_form import closed_inputs
from .codegen import CODEGEN_VERSION
from .reference import signal_expressions, used_signals
from .spec import ClosedLoopSpec

__all__ = ["cache_key", "build_spec", "parameter_table", "angle_state", "singular_factors"]


def _sr(e: object) -> str:
    """Fingerprint of a SymPy object (expression, matrix, or a list/tuple of them).

    SHA-256 of a post-order listing of the *distinct* nodes (each node: its class and the
    numbers of its arguments; atoms by ``srepr``, so names, assumptions and exact numbers
    count), linear in the size of the expression DAG.  ``srepr`` of the whole tree (the
    previous fingerprint) grows with the tree, not the DAG: slow for models as large as the bicycle.
    """
    memo: dict[sp.Basic, int] = {}
    out: list[str] = []

    def node(x: sp.Basic) -> int:
        k = memo.get(x)
        if k is not None:
            return k
        if not x.args:
            text = sp.srepr(x)
        else:
            text = type(x).__name__ + "(" + ",".join(str(node(a)) for a in x.args) + ")"
        memo[x] = len(out)
        out.append(text)
        return memo[x]

    def top(x: object) -> str:
        if isinstance(x, sp.MatrixBase):
            return f"M{x.shape}[" + ",".join(str(node(v)) for v in x) + "]"
        if isinstance(x, (list, tuple)):
            return "[" + ",".join(top(v) for v in x) + "]"
        if isinstance(x, sp.Basic):
            return str(node(x))
        return repr(x)

    root = top(e)
    return hashlib.sha256(("\x1e".join(out) + "\x1f" + root).encode()).hexdigest()


def _system_fingerprint(s: MechanicalSystem) -> list[str]:
    # MechanicalSystem.__post_init__ replaces ``parameters`` by resolve_parameters' result, keyed by Symbols
    # (``with_`` skips that only when it copies the parameters of an instance already resolved)
    params = cast("Mapping[sp.Symbol, float]", s.parameters)
    return [
        s.coords.names.__repr__(),
        _sr(s.mass_matrix),
        _sr(s.forces),
        *(f"{c.kind}:{c.name}:{_sr(c.exprs)}" for c in s.constraints),
        _sr(s.input_matrix),
        repr(sorted(k.name for k in params)),
    ]


def _reference_fingerprint(reference: object) -> list[str]:
    if reference is None:
        return ["none"]
    if isinstance(reference, Plan):
        return [
            "plan",
            _sr(reference.path.xi),
            _sr(reference.path.eta),
            _sr(reference.path.gamma),
            _sr(reference.law.gamma),
            _sr(reference.law.t),
            repr(reference.t0),
        ]
    if not isinstance(reference, Mapping):
        # documented: a Plan or a mapping (the message of reference.signal_expressions, which refuses it too)
        raise TypeError(f"reference must be a Plan or a mapping of name to SymPy expression of t, got {type(reference).__name__}")
    return ["map", *(f"{k}:{_sr(as_expr(v, 'reference'))}" for k, v in sorted(dict(reference).items()))]


def cache_key(
    system: MechanicalSystem,
    law: TrackingLaw | None,
    reference: object,
    outputs: Mapping[str, sp.Basic] | None,
    tableau: ButcherTableau,
    solve: str = "uk",
) -> str:
    """SHA-256 (first 24 hex digits) of every input of the generated code (see :mod:`ukdyn.fast.cache`)."""
    parts = ["ukdyn.fast", CODEGEN_VERSION, source_fingerprint(), *_system_fingerprint(system)]
    if solve != "uk":  # the default's key is the one of every earlier version
        parts.append(f"solve:{solve}")
    if law is not None:
        parts += [
            "law",
            *_system_fingerprint(law.system),
            *(f"{c.kind}:{c.name}:{_sr(c.exprs)}" for c in law.trajectory),
            _sr(law.null_space),
            repr(law.singular_rtol),
            repr(law.input_rtol),
            repr(law.on_manifold),
            repr(law.formulation),
        ]
    parts += _reference_fingerprint(reference)
    parts += [f"{k}:{_sr(as_expr(v, 'output'))}" for k, v in (outputs or {}).items()]
    parts += [repr(tableau.c.tolist()), repr(tableau.a.tolist()), repr(tableau.b.tolist())]
    return hashlib.sha256("\x1f".join(parts).encode()).hexdigest()[:24]


def parameter_table(system: MechanicalSystem, law: TrackingLaw | None) -> dict[str, float]:
    """Parameter values by name from the plant and the law's system (they must agree)."""
    out: dict[str, float] = {}
    problems = []
    for src in [system] + ([law.system] if law is not None else []):
        for k, v in src.parameters.items():
            name = k.name if isinstance(k, sp.Symbol) else str(k)
            if name in out and out[name] != float(v):
                problems.append(f"{name!r}: plant {out[name]!r} vs tracking law {float(v)!r}")
            out.setdefault(name, float(v))
    if problems:
        raise ParameterError("the plant and the tracking law use different parameter values: " + "; ".join(problems))
    return out


def angle_state(reference: object, t0: float) -> np.ndarray:
    """Initial angle-unwrapping scratch [φ(t0), branch offset] for a Plan (zeros otherwise)."""
    s = np.zeros(2)
    if isinstance(reference, Plan):
        g = reference.path.gamma
        xi_p, eta_p = sp.diff(reference.path.xi, g), sp.diff(reference.path.eta, g)
        gam = float(reference.law.gamma.subs(reference.law.t, t0))
        raw0 = math.atan2(float(eta_p.subs(g, gam)), float(xi_p.subs(g, gam)))
        phi0 = float(reference.heading(t0))
        s[0] = phi0
        s[1] = math.pi * round((phi0 - raw0) / math.pi)
        # the branch offset is a multiple of π; the remaining multiple of 2π is unwrapped in the loop
        s[1] = s[1] - 2.0 * math.pi * round(s[1] / (2.0 * math.pi))
    return s


def _fewer_trig(e: sp.Basic) -> sp.Basic:
    """sin(kx), cos(kx) (integer |k| <= 4) and tan x in terms of sin x and cos x, so that the
    CSE shares two transcendental calls per angle (rounding changes at the 1-ulp level only)."""

    def small_multiple(x: sp.Basic) -> bool:
        a = x.args[0]
        return a.is_Mul and len(a.args) == 2 and a.args[0].is_Integer and 2 <= abs(int(a.args[0])) <= 4 and a.args[1].is_Symbol

    # the matched calls have a bare symbol inside (none contains another), so one xreplace of the
    # found calls gives what two bottom-up ``replace`` passes gave, at a fraction of the time
    rep: dict[sp.Basic, sp.Basic] = {}
    for x in e.atoms(sp.sin, sp.cos, sp.tan):
        if isinstance(x, sp.tan):
            if x.args[0].is_Symbol:
                rep[x] = sp.sin(x.args[0]) / sp.cos(x.args[0])
        elif small_multiple(x):
            rep[x] = sp.expand_trig(x)
    return e.xreplace(rep) if rep else e


def singular_factors(exprs: list[sp.Basic]) -> list[sp.Basic]:
    """The factors of the denominators of ``exprs`` (in the renamed symbols) that depend on the
    state ``_q{i}``, ``_v{i}``: where one of them vanishes the closed form is singular (for the
    paper's law, Eq. (87), cos θ).  Each factor once, powers by their base, in order of appearance."""
    out: list[sp.Basic] = []
    for e in exprs:
        _, den = sp.fraction(sp.together(e))
        for f in sp.Mul.make_args(den):
            if f.is_Pow and f.exp.is_positive:
                f = f.base
            if any(s.name.startswith(("_q", "_v")) for s in f.free_symbols) and f not in out:
                out.append(f)
    return out


def build_spec(
    system: MechanicalSystem,
    law: TrackingLaw | None,
    reference: object,
    outputs: Mapping[str, sp.Basic] | None,
    tableau: ButcherTableau = RK4,
    key: str = "",
    solve: str = "uk",
) -> ClosedLoopSpec:
    """Derive (through ukdyn's symbolic layer) and rename every expression of the closed loop.

    With ``solve="closed"`` (and a law) the spec also holds the law's closed-form inputs u_t
    (Eq. (87): :attr:`ukdyn.TrackingLaw.inputs` as a function, derived by
    :func:`ukdyn.fast.closed_form.closed_inputs`) and the factors of their denominators that
    depend on the state (:func:`singular_factors`), the guard of that closed form.
    """
    c = system.coords
    n = c.n
    t = c.t
    if law is not None:
        lc = law.system.coords
        if lc.names != c.names:
            raise ModelError(f"the plant coordinates {c.names} differ from the tracking law's {lc.names}")
        if system.input_matrix is None:
            raise ModelError(f"plant {system.name!r} has no input_matrix B_u; the tracking law needs actuators")
    form = system.index_one
    mats: dict[str, sp.Matrix] = {"M": system.mass_matrix, "Q": system.forces, "A": form.A, "b": form.b}
    if system.input_matrix is not None:
        mats["B"] = system.input_matrix
    if law is not None:
        f = law.index_one
        lmats = {"M": law.system.mass_matrix, "Q": law.total_force, "A": f.A, "b": f.b, "B": law.system.input_matrix}
    else:
        lmats = {}
    outs = {k: as_expr(v, f"output {k!r}") for k, v in (outputs or {}).items()}
    # reference signals actually used, and their expressions
    exprs_with_signals = [*(e for m in lmats.values() for e in m), *outs.values()]
    sig = used_signals(exprs_with_signals, t) if exprs_with_signals else ()
    # outputs may use the coordinate functions of t? No: q, q' symbols and reference functions only
    values, angle_raw = signal_expressions(reference, sig, t) if sig else ({}, {})
    # symbol renaming
    ren: dict[sp.Basic, sp.Basic] = {t: sp.Symbol("_t", real=True)}
    for i, s in enumerate(c.q):
        ren[s] = sp.Symbol(f"_q{i}", real=True)
    for i, s in enumerate(c.qd):
        ren[s] = sp.Symbol(f"_v{i}", real=True)
    ptab = parameter_table(system, law)
    pnames = sorted(ptab)
    by_name = {nm: sp.Symbol(f"_p{j}", real=True) for j, nm in enumerate(pnames)}

    def prep(e: sp.Basic) -> sp.Basic:
        e = as_expr(e, "model expression")
        e = replace_signals(e, t, values) if values else e
        reps = dict(ren)
        for s in e.free_symbols:
            if s not in reps and isinstance(s, sp.Symbol):
                if s.name in by_name:
                    reps[s] = by_name[s.name]
                elif not s.name.startswith("_ang_"):
                    raise ParameterError(f"symbol {s} has no value; pass it in the model's parameters")
        e = _fewer_trig(e.xreplace(reps))
        left = e.atoms(sp.core.function.AppliedUndef) | e.atoms(sp.Derivative)
        if left:
            raise ModelError(f"unresolved functions of time {sorted(map(str, left))}; give them in the reference")
        return e

    def pm(m: sp.Matrix) -> sp.Matrix:
        return m.applyfunc(prep)

    law_d = None
    if law is not None:
        law_d = {k: pm(v) for k, v in lmats.items()}
        law_d["singular_rtol"] = law.singular_rtol
        law_d["input_rtol"] = law.input_rtol
        if solve == "closed":
            u = pm(closed_inputs(law))
            law_d["inputs"] = u
            law_d["guard"] = sp.Matrix(singular_factors(list(u)))
    angles = [(nm, raw.xreplace(ren)) for nm, raw in angle_raw.items()]
    return ClosedLoopSpec(
        n=n,
        param_names=pnames,
        plant_M=pm(mats["M"]),
        plant_Q=pm(mats["Q"]),
        plant_A=pm(mats["A"]),
        plant_b=pm(mats["b"]),
        plant_B=pm(mats["B"]) if "B" in mats else None,
        law=law_d,
        angles=angles,
        outputs=[(k, prep(v)) for k, v in outs.items()],
        tableau=tableau,
        key=key,
        position_residuals=[
            prep(e) for con in (*system.constraints, *system.monitored) if con.kind == "holonomic" for e in con.exprs
        ],
    )
