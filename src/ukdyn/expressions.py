"""A restricted parser for mathematical expressions given as text.

User text (command-line options, files) is never passed to ``eval``,
``sympify`` or ``parse_expr``.  It is parsed by Python's ``ast`` module and
walked node by node; only numbers, the allowed variable names, the constants
``pi`` and ``E``, the arithmetic operators and a fixed set of functions are
accepted, and SymPy objects are built directly from them.
"""

from __future__ import annotations

import ast
from typing import Mapping

import sympy as sp

from .errors import ExpressionError

__all__ = ["parse_expression", "as_expr", "FUNCTIONS"]


def as_expr(value: object, what: str = "expression") -> sp.Basic:
    """A SymPy object from a SymPy object or a plain number; text is refused.

    ``sympy.sympify`` evaluates strings with ``eval``; the library never passes
    text to it.  Parse text with :func:`parse_expression` instead.
    """
    if isinstance(value, sp.Basic):
        return value
    if isinstance(value, bool) or isinstance(value, str) or not isinstance(value, (int, float)):
        hint = " (parse text with ukdyn.expressions.parse_expression)" if isinstance(value, str) else ""
        raise ExpressionError(f"{what} must be a SymPy expression or a number, got {type(value).__name__} "
                              f"{value!r}{hint}")
    return sp.Integer(value) if isinstance(value, int) else sp.Float(value)

FUNCTIONS: dict[str, object] = {
    "sin": sp.sin, "cos": sp.cos, "tan": sp.tan, "asin": sp.asin, "acos": sp.acos, "atan": sp.atan,
    "atan2": sp.atan2, "sinh": sp.sinh, "cosh": sp.cosh, "tanh": sp.tanh, "exp": sp.exp, "log": sp.log,
    "sqrt": sp.sqrt, "sec": sp.sec, "csc": sp.csc, "cot": sp.cot,
}
"""Smooth functions only: paths and time laws are differentiated three times, so
non-smooth ones (abs, sign, floor, ...) are not offered."""
_CONSTANTS = {"pi": sp.pi, "E": sp.E}
_MAX_LEN = 2000
_MAX_EXPONENT = 64


def parse_expression(text: str, variables: Mapping[str, sp.Symbol]) -> sp.Expr:
    """Parse ``text`` into a SymPy expression of the given variables.

    Parameters
    ----------
    text : str
        E.g. ``"1.5*cos(gamma) + 0.1*sin(3*gamma)**2"``.  ``^`` is accepted
        for powers.
    variables : mapping of str to sympy.Symbol
        The only names the expression may use (besides ``pi``, ``E`` and the
        functions in :data:`FUNCTIONS`).

    Returns
    -------
    sympy.Expr

    Raises
    ------
    ExpressionError
        Syntax errors, unknown names, forbidden constructs (attributes,
        subscripts, keywords, comparisons, lambdas, ...), numeric powers with
        exponents above 64, or text longer than 2000 characters.
    """
    if not isinstance(text, str):
        raise ExpressionError(f"expression must be text, got {type(text).__name__}")
    if len(text) > _MAX_LEN:
        raise ExpressionError(f"expression is longer than {_MAX_LEN} characters")
    src = text.replace("^", "**").strip()
    if not src:
        raise ExpressionError("expression is empty")
    try:
        tree = ast.parse(src, mode="eval")
    except SyntaxError as exc:
        raise ExpressionError(f"cannot parse {text!r}: {exc.msg} at column {exc.offset}") from None
    return _Builder(dict(variables), text).visit(tree.body)


class _Builder:
    def __init__(self, variables: dict[str, sp.Symbol], text: str) -> None:
        self.vars = variables
        self.text = text

    def fail(self, what: str) -> ExpressionError:
        allowed = sorted(self.vars) + sorted(_CONSTANTS)
        return ExpressionError(f"in {self.text!r}: {what}; allowed names are {allowed} and functions {sorted(FUNCTIONS)}")

    def visit(self, node: ast.AST) -> sp.Expr:
        if isinstance(node, ast.Constant):
            if isinstance(node.value, bool) or not isinstance(node.value, (int, float)):
                raise self.fail(f"constant {node.value!r} is not a number")
            return sp.Integer(node.value) if isinstance(node.value, int) else sp.Float(node.value)
        if isinstance(node, ast.Name):
            if node.id in self.vars:
                return self.vars[node.id]
            if node.id in _CONSTANTS:
                return _CONSTANTS[node.id]
            raise self.fail(f"unknown name {node.id!r}")
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.UAdd, ast.USub)):
            v = self.visit(node.operand)
            return -v if isinstance(node.op, ast.USub) else v
        if isinstance(node, ast.BinOp):
            a, b = self.visit(node.left), self.visit(node.right)
            op = node.op
            if isinstance(op, ast.Add):
                return a + b
            if isinstance(op, ast.Sub):
                return a - b
            if isinstance(op, ast.Mult):
                return a * b
            if isinstance(op, ast.Div):
                if b == 0:
                    raise self.fail("division by zero")
                return a / b
            if isinstance(op, ast.Pow):
                if b.is_number and abs(complex(b)) > _MAX_EXPONENT:
                    raise self.fail(f"exponent {b} is larger than {_MAX_EXPONENT}")
                return a**b
            raise self.fail(f"operator {type(op).__name__} is not allowed")
        if isinstance(node, ast.Call):
            if not isinstance(node.func, ast.Name) or node.func.id not in FUNCTIONS:
                name = node.func.id if isinstance(node.func, ast.Name) else ast.unparse(node.func)[:40]
                raise self.fail(f"function {name!r} is not allowed")
            if node.keywords:
                raise self.fail("keyword arguments are not allowed")
            args = [self.visit(a) for a in node.args]
            try:
                return FUNCTIONS[node.func.id](*args)  # type: ignore[operator]
            except TypeError as exc:
                raise self.fail(f"bad call of {node.func.id}: {exc}") from None
        raise self.fail(f"construct {type(node).__name__} is not allowed")
