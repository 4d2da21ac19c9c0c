"""The restricted expression parser never evaluates user text."""

import pytest
import sympy as sp

from ukdyn.errors import ExpressionError
from ukdyn.expressions import parse_expression

g = sp.Symbol("gamma")


@pytest.mark.parametrize("text, expected", [
    ("1.5*cos(gamma)", sp.Float(1.5) * sp.cos(g)),
    ("2^3 + gamma**2", 8 + g**2),
    ("-sin(4*pi*gamma)", -sp.sin(4 * sp.pi * g)),
    ("sqrt(gamma)/2", sp.sqrt(g) / 2),
    ("atan2(1, gamma) + E", sp.atan2(1, g) + sp.E),
])
def test_accepts_arithmetic(text, expected):
    assert sp.simplify(parse_expression(text, {"gamma": g}) - expected) == 0


@pytest.mark.parametrize("text", [
    "__import__('os').system('true')", "gamma.__class__", "[1][0]", "lambda: 1", "x", "open('f')",
    "gamma if 1 else 0", "1 < gamma", "cos(gamma, k=1)", "2**1000", "'text'", "True", "1/0", "", "1 +",
    "abs(gamma)",  # not smooth: its second derivative is a DiracDelta
    "a" * 3000,
])
def test_rejects(text):
    with pytest.raises(ExpressionError):
        parse_expression(text, {"gamma": g})


def test_library_never_sympifies_text():
    """Strings handed to the API are refused, not passed to sympify (which uses eval)."""
    import ukdyn

    with pytest.raises(ExpressionError, match="parse_expression"):
        ukdyn.HolonomicConstraint(["__import__('os').getcwd()"])
    from ukdyn.expressions import as_expr

    assert as_expr(2) == 2 and as_expr(0.5) == sp.Float(0.5)
    with pytest.raises(ExpressionError):
        as_expr(True)
