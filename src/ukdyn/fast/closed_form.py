"""The tracking law's closed-form inputs u_t for ``solve="closed"``, derived without ``simplify``.

The same closed form as :attr:`ukdyn.TrackingLaw.inputs` (B_u u_t = Q_t, Eqs. (84)–(88)), reached
at a fraction of the SymPy time: Q_c of the law's UK solve (Eq. (26)) unsimplified, the least-squares
solve for u_t on it, then per entry one rational normal form in which every angle θ of the state is
written through s = sin θ, c = cos θ and reduced modulo s² + c² = 1 (a polynomial remainder in s,
not ``trigsimp``), common factors cancelled and the denominator factored.  Entries with other
trigonometric arguments (sums of angles, functions of time) take the general ``simplify`` route.
``TrackingLaw.inputs`` itself (the form the paper prints) is unchanged.
"""

from __future__ import annotations

import sympy as sp
from sympy.core.function import AppliedUndef
from sympy.matrices.exceptions import NonInvertibleMatrixError

from ..expressions import as_expr
from ..inverse import TrackingLaw
from ..symbolic import simplify_matrix, symbolic_udwadia_kalaba
from ..tracking_derivation import TrackingDerivation

__all__ = ["closed_inputs", "reduce_trig_fraction"]


def _expand_angles(e: sp.Basic) -> sp.Basic:
    """tan θ → sin θ / cos θ and sin, cos of integer multiples k θ (|k| ≤ 4) expanded in sin θ, cos θ."""
    rep: dict[sp.Basic, sp.Basic] = {}
    for x in e.atoms(sp.sin, sp.cos, sp.tan):
        a = x.args[0]
        k, s = a.as_coeff_Mul()
        if not (s.is_Symbol and k.is_Integer and 1 <= abs(k) <= 4):
            continue
        if isinstance(x, sp.tan):
            x_new = sp.expand_trig(sp.sin(a)) / sp.expand_trig(sp.cos(a))
        else:
            x_new = sp.expand_trig(x)
        rep[x] = x_new
    return e.xreplace(rep) if rep else e


def reduce_trig_fraction(e: sp.Basic) -> sp.Basic | None:
    """``e`` as num/den with sin θ, cos θ of each angle θ reduced modulo sin² θ + cos² θ = 1.

    Parameters
    ----------
    e : sympy.Expr
        A rational function of symbols, of sin θ, cos θ, tan θ (θ a symbol, also its integer
        multiples up to 4) and of other non-trigonometric atoms.

    Returns
    -------
    sympy.Expr or None
        The numerator (of degree ≤ 1 in each sin θ) over the factored denominator, common factors
        cancelled; None when ``e`` has a trigonometric argument of another kind.
    """
    e = _expand_angles(as_expr(e, "e"))  # never sympify: text is refused, not evaluated
    subs: dict[sp.Basic, sp.Symbol] = {}
    relations: list[tuple[sp.Symbol, sp.Symbol]] = []
    if any(isinstance(x, sp.tan) or not x.args[0].is_Symbol for x in e.atoms(sp.sin, sp.cos, sp.tan)):
        return None
    angles = sorted({x.args[0] for x in e.atoms(sp.sin, sp.cos)}, key=sp.default_sort_key)
    for th in angles:
        s, c = sp.Dummy(f"s_{th}"), sp.Dummy(f"c_{th}")
        subs[sp.sin(th)], subs[sp.cos(th)] = s, c
        relations.append((s, c))
    # functions of time (the reference's signals) as plain generators: polynomial arithmetic stays in ZZ[...]
    for a in (*e.atoms(sp.Derivative), *e.atoms(AppliedUndef)):
        subs[a] = sp.Dummy()
    num, den = (sp.expand(x) for x in sp.fraction(sp.together(e.xreplace(subs))))
    for s, c in relations:
        rel = s**2 + c**2 - 1
        num, den = sp.rem(num, rel, s), sp.rem(den, rel, s)
    num, den = sp.fraction(sp.cancel(num / den))
    back = {v: k for k, v in subs.items()}
    return sp.expand(num).xreplace(back) / sp.factor(den).xreplace(back)


def _solved_inputs(d: TrackingDerivation) -> sp.Matrix:
    """u_t from B u = Q_c (least squares, the first n_inputs entries) on the unsimplified Q_c."""
    form = d.index_one
    Qc = symbolic_udwadia_kalaba(d.system.mass_matrix, d.total_force, form.A, form.b, simplify=False).Qc
    B = d.extended_input_matrix
    try:
        BtB_inv = (B.T * B).inv()
    except NonInvertibleMatrixError:
        return d.inputs  # raises the ModelError naming the dependent columns
    w = BtB_inv * B.T * Qc
    return w[: d.system.n_inputs, :]


def closed_inputs(law: TrackingLaw) -> sp.Matrix:
    """The closed-form inputs u_t of the tracking law (Eq. (87) for the unicycle), for code generation.

    Parameters
    ----------
    law : TrackingLaw
        The tracking law (UEP + Udwadia–Kalaba, Eqs. (67)–(88)).

    Returns
    -------
    sympy.Matrix (n_inputs, 1)
        Equal to :attr:`ukdyn.TrackingLaw.inputs` as a function (B_u u_t = Q_t), written as one
        fraction per entry with its denominator factored.
    """
    u = _solved_inputs(law.derivation)
    out = []
    for e in u:
        r = reduce_trig_fraction(e)
        out.append(r if r is not None else simplify_matrix(sp.Matrix([e]))[0])
    return sp.Matrix(out)
