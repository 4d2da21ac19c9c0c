"""Safe conversion of user data to SymPy objects, and a restricted parser for text.

User text (command-line options, files, strings inside lists or arrays) is
never passed to ``eval``, ``sympify``, ``parse_expr`` or ``sympy.Matrix``
(which sympifies every entry, and ``sympify`` evaluates strings with ``eval``).

* :func:`as_expr` and :func:`as_matrix` accept SymPy objects and real numbers
  only; they refuse ``str`` and ``bytes`` anywhere inside the value (nested
  lists, tuples, dicts, NumPy arrays of any dtype, matrices), naming the
  argument and the path of the bad element.  Every public entry point that
  takes symbolic data converts it with them.
* :func:`parse_expression` parses text with Python's ``ast`` module and walks
  the tree without recursion; only numbers, the allowed variable names, the
  constants ``pi`` and ``E``, the arithmetic operators and the smooth
  functions of :data:`FUNCTIONS` are accepted, and SymPy objects are built
  directly from them.  Its work is bounded: text length, bracket and operator
  nesting, AST node count, the size of every intermediate number and of the
  resulting SymPy tree are all limited, and constants must fold to finite
  real numbers.
"""

from __future__ import annotations

import ast
import math
from typing import Mapping, TypeGuard, cast

import numpy as np
import sympy as sp

from .errors import ExpressionError, ShapeError, TextNotAllowedError

__all__ = ["parse_expression", "as_expr", "as_matrix", "refuse_text", "FUNCTIONS", "LIMITS"]

_TEXT_HINT = (
    "pass SymPy objects (sympy.Symbol, sympy.Matrix, ...) or numbers, or parse text with ukdyn.expressions.parse_expression"
)


def _path(base: str, key: object) -> str:
    return f"{base}[{key!r}]" if isinstance(key, str) else f"{base}[{key}]"


def refuse_text(value: object, what: str, *, keys: bool = True, max_items: int = 1_000_000) -> None:
    """Raise :class:`ExpressionError` if text is found anywhere inside ``value``.

    Looks through lists, tuples, sets, dicts (keys and values), NumPy arrays
    (text dtypes and object arrays) and SymPy matrices with an explicit stack,
    so arbitrarily deep nesting cannot exhaust the recursion limit.

    Parameters
    ----------
    value : object
    what : str
        Name of the argument, used in the message.
    keys : bool
        Also refuse text keys of dicts (False for mappings keyed by names, such
        as ``parameters={"m": 1.0}``: their values are still checked).
    max_items : int
        More elements than this are refused (the walk itself is bounded).

    Raises
    ------
    ExpressionError
        Naming ``what`` and the path of the first ``str``/``bytes`` element.
    """
    # paths are built only for the message: each entry keeps (parent entry, step), O(size) work
    steps: list[tuple[int, str]] = [(-1, what)]
    stack: list[tuple[object, int]] = [(value, 0)]

    def path(node: int) -> str:
        parts = []
        while node >= 0:
            node, step = steps[node]
            parts.append(step)
        if len(parts) > 24:
            parts = parts[:12] + ["..."] + parts[-12:]
        return "".join(reversed(parts))

    def push(x: object, parent: int, step: str) -> None:
        steps.append((parent, step))
        stack.append((x, len(steps) - 1))

    while stack:
        v, node = stack.pop()
        if len(steps) > max_items:
            raise ExpressionError(f"{what} has more than {max_items} elements")
        if isinstance(v, (str, bytes, bytearray)):
            raise TextNotAllowedError(
                f"{path(node)} is text ({type(v).__name__} {str(v)[:60]!r}); text is never evaluated: {_TEXT_HINT}"
            )
        if isinstance(v, np.ndarray):
            if v.dtype.kind in "USa":
                idx = next(iter(np.ndindex(v.shape)), ())
                raise TextNotAllowedError(
                    f"{path(node)} is a NumPy array of text (dtype {v.dtype}, e.g. element "
                    f"{idx}); text is never evaluated: {_TEXT_HINT}"
                )
            if v.dtype.kind == "O":
                if v.size > max_items:
                    raise ExpressionError(f"{what} has more than {max_items} elements")
                for ix in np.ndindex(v.shape):
                    push(v[ix], node, f"[{', '.join(map(str, ix))}]")
        elif isinstance(v, sp.MatrixBase):
            continue  # entries of a SymPy matrix are already SymPy objects
        elif isinstance(v, Mapping):
            for k, x in v.items():
                if keys or node != 0:
                    push(k, node, f" key {str(k)[:40]!r}")
                push(x, node, _path("", k))
        elif isinstance(v, (list, tuple)):
            for i, x in enumerate(v):
                push(x, node, f"[{i}]")
        elif isinstance(v, (set, frozenset)):
            for x in v:
                push(x, node, " element")


def _is_real_number(v: object) -> TypeGuard[int | float | np.integer | np.floating]:
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, (bool, np.bool_))


def as_expr(value: object, what: str = "expression") -> sp.Basic:
    """A SymPy object from a SymPy object or a finite real number; text is refused.

    ``sympy.sympify`` evaluates strings with ``eval``; the library never passes
    text to it.  Parse text with :func:`parse_expression` instead.

    Raises
    ------
    ExpressionError
        For text, booleans, complex or non-finite numbers and any other type.
    """
    if isinstance(value, sp.Basic):
        return value
    if not _is_real_number(value):
        text = isinstance(value, (str, bytes))
        hint = f"; text is never evaluated: {_TEXT_HINT}" if text else ""
        cls = TextNotAllowedError if text else ExpressionError
        raise cls(f"{what} must be a SymPy expression or a real number, got {type(value).__name__} {str(value)[:60]!r}{hint}")
    if isinstance(value, (int, np.integer)):
        return sp.Integer(int(value))
    if not math.isfinite(float(value)):
        raise ExpressionError(f"{what} must be finite, got {float(value)}")
    return sp.Float(float(value))


_MATRIX_DEPTH = 3  # list of rows of entries, or a list of row matrices inside a list


def as_matrix(
    value: object, what: str, shape: tuple[int | None, int | None] | None = None, *, immutable: bool = False
) -> sp.MatrixBase:
    """A SymPy matrix from SymPy objects and real numbers, never from text.

    This is the one conversion every public entry point uses for symbolic
    vectors and matrices (instead of ``sympy.Matrix(value)``, which sympifies
    strings with ``eval``).

    Parameters
    ----------
    value : sympy matrix, list or tuple (of rows), or NumPy array
        Entries must be SymPy expressions or finite real numbers.
    what : str
        Name of the argument, used in messages.
    shape : (rows, cols), optional
        Required shape; ``None`` in either place accepts any size.
    immutable : bool
        Return a ``sympy.ImmutableMatrix`` instead of a mutable ``sympy.Matrix``.

    Returns
    -------
    sympy.Matrix or sympy.ImmutableMatrix
        A list of scalars becomes a column.

    Raises
    ------
    ExpressionError
        For text anywhere inside ``value`` (the message names ``what`` and the
        element's path) and for entries that are neither SymPy objects nor real
        numbers.
    ShapeError
        For ragged rows, nesting deeper than a matrix, or a shape other than ``shape``.
    """
    refuse_text(value, what)
    if isinstance(value, sp.MatrixBase):
        mat = value
    else:
        if not isinstance(value, (list, tuple, np.ndarray)):
            raise ExpressionError(
                f"{what} must be a SymPy matrix or a list of rows of SymPy expressions and numbers, got {type(value).__name__}"
            )
        stack: list[tuple[object, str, int]] = [(value, what, 0)]
        while stack:
            v, path, depth = stack.pop()
            if isinstance(v, (list, tuple)) or (isinstance(v, np.ndarray) and v.dtype.kind == "O"):
                if depth >= _MATRIX_DEPTH:
                    raise ShapeError(f"{what} is nested deeper than a matrix at {path}")
                items = v if not isinstance(v, np.ndarray) else [v[i] for i in range(v.shape[0])] if v.ndim else [v.item()]
                stack.extend((x, f"{path}[{i}]", depth + 1) for i, x in enumerate(items))
            elif isinstance(v, np.ndarray):
                if v.dtype.kind not in "biuf" or v.dtype.kind == "b":
                    raise ExpressionError(f"{path} has dtype {v.dtype}; entries must be SymPy expressions or real numbers")
                if v.ndim + depth > _MATRIX_DEPTH:
                    raise ShapeError(f"{what} is nested deeper than a matrix at {path}")
                if v.dtype.kind == "f" and not np.all(np.isfinite(v)):
                    raise ExpressionError(f"{path} contains NaN or inf")
            elif isinstance(v, sp.MatrixBase):
                if depth >= _MATRIX_DEPTH:
                    raise ShapeError(f"{what} is nested deeper than a matrix at {path}")
            elif isinstance(v, sp.Basic):
                continue
            else:
                as_expr(v, path)  # raises for complex, bool, non-finite and other types
        mat = value
    try:
        out = sp.ImmutableMatrix(mat) if immutable else sp.Matrix(mat)
    except (ValueError, TypeError, IndexError, sp.SympifyError) as exc:
        raise ShapeError(f"{what} is not a rectangular matrix of expressions: {exc}") from None
    if shape is not None:
        r, c = shape
        if (r is not None and out.shape[0] != r) or (c is not None and out.shape[1] != c):
            want = f"({'n' if r is None else r}, {'m' if c is None else c})"
            raise ShapeError(f"{what} must have shape {want}, got {out.shape}")
    return out


# ---------------------------------------------------------------------------- restricted parser

FUNCTIONS: dict[str, object] = {
    "sin": sp.sin,
    "cos": sp.cos,
    "tan": sp.tan,
    "asin": sp.asin,
    "acos": sp.acos,
    "atan": sp.atan,
    "atan2": sp.atan2,
    "sinh": sp.sinh,
    "cosh": sp.cosh,
    "tanh": sp.tanh,
    "exp": sp.exp,
    "log": sp.log,
    "sqrt": sp.sqrt,
    "sec": sp.sec,
    "csc": sp.csc,
    "cot": sp.cot,
}
"""Smooth functions only: paths and time laws are differentiated three times, so
non-smooth ones (abs, sign, floor, ...) are not offered."""

# float versions of FUNCTIONS, to fold constant arguments (domain errors -> ValueError)
_FLOAT_FUNCTIONS: dict[str, object] = {
    "sin": math.sin,
    "cos": math.cos,
    "tan": math.tan,
    "asin": math.asin,
    "acos": math.acos,
    "atan": math.atan,
    "atan2": math.atan2,
    "sinh": math.sinh,
    "cosh": math.cosh,
    "tanh": math.tanh,
    "exp": math.exp,
    "log": math.log,
    "sqrt": math.sqrt,
    "sec": lambda x: 1.0 / math.cos(x),
    "csc": lambda x: 1.0 / math.sin(x),
    "cot": lambda x: 1.0 / math.tan(x),
}
_ARITY = {name: (2, 2) if name == "atan2" else (1, 2) if name == "log" else (1, 1) for name in FUNCTIONS}
_CONSTANTS = {"pi": (sp.pi, math.pi), "E": (sp.E, math.e)}
_NOT_FINITE_NAMES = {"oo", "zoo", "nan", "NaN", "inf", "Infinity", "infinity", "I", "j", "ComplexInfinity"}
_BAD_ATOMS = (sp.S.ComplexInfinity, sp.S.NaN, sp.S.Infinity, sp.S.NegativeInfinity, sp.S.ImaginaryUnit)

LIMITS: dict[str, float] = {
    "length": 2000,  # characters of text
    "depth": 40,  # bracket nesting, and nesting of operators and calls in the tree
    "unary_run": 3,  # consecutive + - ~ signs
    "nodes": 1000,  # nodes of the Python syntax tree
    "result_nodes": 20000,  # nodes of the resulting SymPy tree
    "exponent": 64,  # |exponent| of a power
    "magnitude": 1e300,  # |constant| (and numerator/denominator of a rational)
    "function_argument": 1e8,  # |number| inside the argument of a function
    "derivative_nodes": 50000,  # predicted SymPy nodes of the third derivative (paths are differentiated 3x)
}
"""Bounds of :func:`parse_expression` (each refusal names the bound it hit)."""

_MAX_BITS = int(math.log2(LIMITS["magnitude"])) + 1  # 10^300 < 2^997


def _prescan(text: str) -> None:
    """Bracket depth and runs of unary signs, checked before ``ast.parse`` (which recurses)."""
    depth = max_depth = 0
    run = 0
    for ch in text:
        if ch in "([{":
            depth += 1
            max_depth = max(max_depth, depth)
            if max_depth > LIMITS["depth"]:
                raise ExpressionError(f"expression is nested more than {LIMITS['depth']:.0f} brackets deep")
        elif ch in ")]}":
            depth -= 1
        if ch in "+-~":
            run += 1
            if run > LIMITS["unary_run"]:
                raise ExpressionError(
                    f"expression has more than {LIMITS['unary_run']:.0f} consecutive signs (+, -); simplify them"
                )
        elif not ch.isspace():
            run = 0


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
        subscripts, keywords, comparisons, lambdas, ...), and anything beyond
        the bounds of :data:`LIMITS`: text longer than 2000 characters,
        nesting deeper than 40, more than 1000 syntax nodes, exponents above
        64, constants (and every intermediate number) above 10^300 in
        magnitude, numbers above 10^8 inside function arguments, and
        constants that are not finite real numbers (``1/0``, ``log(0)``,
        ``sqrt(-1)``, ``tan(pi/2)``; the names ``oo``, ``nan``, ``zoo``, ``I``).
        The parser never recurses on the input's depth.
    """
    if not isinstance(text, str):
        raise ExpressionError(f"expression must be text, got {type(text).__name__}")
    if len(text) > LIMITS["length"]:
        raise ExpressionError(f"expression is longer than {LIMITS['length']:.0f} characters ({len(text)})")
    if not isinstance(variables, Mapping) or not all(
        isinstance(k, str) and isinstance(v, sp.Symbol) for k, v in variables.items()
    ):
        raise ExpressionError("variables must map names (str) to sympy.Symbol objects")
    src = text.replace("^", "**").strip()
    if not src:
        raise ExpressionError("expression is empty")
    _prescan(src)
    try:
        tree = ast.parse(src, mode="eval")
    except SyntaxError as exc:
        raise ExpressionError(f"cannot parse {text!r}: {exc.msg} at column {exc.offset}") from None
    except (ValueError, RecursionError, MemoryError) as exc:  # null bytes; deep input (prescan should stop it)
        raise ExpressionError(f"cannot parse {text[:80]!r}: {type(exc).__name__}: {exc}") from None
    return _Builder(dict(variables), text, src).build(tree.body)


def _check_number(e: sp.Basic, where: str, fail) -> None:
    """|p|, |q| of a rational and |x| of a float within LIMITS['magnitude']."""
    if e.is_Rational:
        if int(e.p).bit_length() > _MAX_BITS or int(e.q).bit_length() > _MAX_BITS:
            raise fail(
                f"{where}: intermediate number with {len(str(abs(int(e.p))))} digits is beyond "
                f"10^300; the parser bounds every number"
            )
    elif e.is_Float:
        if not math.isfinite(float(e)) or abs(float(e)) > LIMITS["magnitude"]:
            raise fail(f"{where}: number {e} is not finite or beyond 1e300")


def _same_family(parent: ast.AST, child: ast.AST) -> bool:
    """A left operand continuing a chain a + b - c + ... (or a*b/c*...) adds no nesting."""
    add, mul = (ast.Add, ast.Sub), (ast.Mult, ast.Div)
    if not (isinstance(parent, ast.BinOp) and isinstance(child, ast.BinOp)) or parent.left is not child:
        return False
    return (isinstance(parent.op, add) and isinstance(child.op, add)) or (
        isinstance(parent.op, mul) and isinstance(child.op, mul)
    )


class _Builder:
    """Iterative (post-order) construction of a SymPy expression from a checked AST.

    Each node yields ``(expr, value)`` where ``value`` is the float value of a
    constant subexpression (None when it depends on a variable); constants are
    checked to fold to finite reals before SymPy builds anything large.
    """

    def __init__(self, variables: dict[str, sp.Symbol], text: str, src: str) -> None:
        self.vars = variables
        self.text = text
        self.src = src

    def fail(self, what: str) -> ExpressionError:
        allowed = sorted(self.vars) + sorted(_CONSTANTS)
        shown = self.text if len(self.text) <= 120 else self.text[:117] + "..."
        return ExpressionError(f"in {shown!r}: {what}; allowed names are {allowed} and functions {sorted(FUNCTIONS)}")

    # -- structure checks on the way down ---------------------------------------------------
    def _children(self, node: ast.AST) -> list[ast.AST]:
        if isinstance(node, ast.Constant):
            v = node.value
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                kind = "complex" if isinstance(v, complex) else type(v).__name__
                raise self.fail(f"constant {str(v)[:40]!r} is not a real number ({kind})")
            return []
        if isinstance(node, ast.Name):
            if node.id in self.vars or node.id in _CONSTANTS:
                return []
            if node.id in _NOT_FINITE_NAMES:
                raise self.fail(f"{node.id!r}: non-finite and complex constants are not allowed")
            raise self.fail(f"unknown name {node.id!r}")
        if isinstance(node, ast.UnaryOp):
            if not isinstance(node.op, (ast.UAdd, ast.USub)):
                raise self.fail(f"operator {type(node.op).__name__} is not allowed")
            return [node.operand]
        if isinstance(node, ast.BinOp):
            if not isinstance(node.op, (ast.Add, ast.Sub, ast.Mult, ast.Div, ast.Pow)):
                raise self.fail(f"operator {type(node.op).__name__} is not allowed")
            return [node.left, node.right]
        if isinstance(node, ast.Call):
            if not isinstance(node.func, ast.Name) or node.func.id not in FUNCTIONS:
                name = node.func.id if isinstance(node.func, ast.Name) else type(node.func).__name__
                raise self.fail(f"function {name!r} is not allowed")
            if node.keywords:
                raise self.fail("keyword arguments are not allowed")
            lo, hi = _ARITY[node.func.id]
            if not lo <= len(node.args) <= hi or any(isinstance(a, ast.Starred) for a in node.args):
                raise self.fail(f"{node.func.id} takes {lo if lo == hi else f'{lo} or {hi}'} argument(s), got {len(node.args)}")
            return list(node.args)
        raise self.fail(f"construct {type(node).__name__} is not allowed")

    def build(self, root: ast.AST) -> sp.Expr:
        # pass 1 (down): node types, node count and nesting depth, without recursion
        order: list[ast.AST] = []
        stack: list[tuple[ast.AST, int]] = [(root, 1)]
        while stack:
            node, depth = stack.pop()
            if depth > LIMITS["depth"]:
                raise self.fail(f"operators and calls are nested more than {LIMITS['depth']:.0f} deep")
            order.append(node)
            if len(order) > LIMITS["nodes"]:
                raise self.fail(f"more than {LIMITS['nodes']:.0f} syntax nodes")
            for ch in self._children(node):
                stack.append((ch, depth if _same_family(node, ch) else depth + 1))
        # pass 2 (up): children before parents
        done: dict[int, tuple[sp.Basic, float | None]] = {}
        for node in reversed(order):
            done[id(node)] = self._combine(node, [done[id(c)] for c in self._children(node)])
        expr, _ = done[id(root)]
        self._check_result(expr)
        return expr

    # -- construction on the way up ---------------------------------------------------------
    def _combine(self, node: ast.AST, kids: list[tuple[sp.Basic, float | None]]) -> tuple[sp.Basic, float | None]:
        where = ast.get_source_segment(self.src, node) or type(node).__name__
        where = where if len(where) <= 60 else where[:57] + "..."
        if isinstance(node, ast.Constant):
            v = node.value
            if isinstance(v, int):
                if v.bit_length() > _MAX_BITS:
                    raise self.fail(f"integer {where} has more than 300 digits")
                return sp.Integer(v), float(v)
            v = cast(float, v)  # _children admitted only int and float constants
            if not math.isfinite(v):
                raise self.fail(f"constant {where} is not finite")
            return sp.Float(v), v
        if isinstance(node, ast.Name):
            if node.id in self.vars:
                return self.vars[node.id], None
            return _CONSTANTS[node.id]
        if isinstance(node, ast.UnaryOp):
            ((e, v),) = kids
            return (-e, None if v is None else -v) if isinstance(node.op, ast.USub) else (e, v)
        if isinstance(node, ast.BinOp):
            return self._binop(node.op, kids, where)
        return self._call(node.func.id, kids, where)  # type: ignore[attr-defined]

    def _folded(self, value: float | complex | None, where: str) -> float | None:
        if value is None:
            return None
        if isinstance(value, complex):
            raise self.fail(f"{where} is not a real number ({value}); complex constants are not allowed")
        if not math.isfinite(value):
            raise self.fail(f"{where} is not finite (or overflows beyond 1e300)")
        if abs(value) > LIMITS["magnitude"]:
            raise self.fail(f"{where} = {value:.3g} is beyond 1e300 in magnitude")
        return value

    def _binop(self, op: ast.operator, kids: list, where: str) -> tuple[sp.Basic, float | None]:
        (a, va), (b, vb) = kids
        const = va is not None and vb is not None
        try:
            if isinstance(op, ast.Add):
                e, v = a + b, (va + vb if const else None)
            elif isinstance(op, ast.Sub):
                e, v = a - b, (va - vb if const else None)
            elif isinstance(op, ast.Mult):
                e, v = a * b, (va * vb if const else None)
            elif isinstance(op, ast.Div):
                if b == 0 or (vb is not None and vb == 0.0):
                    raise self.fail(f"division by zero in {where}")
                e, v = a / b, (va / vb if const else None)
            else:
                e, v = self._pow(a, va, b, vb, where)
        except (OverflowError, ZeroDivisionError) as exc:
            raise self.fail(f"{where}: {exc}") from None
        v = self._folded(v, where)
        _check_number(e, where, self.fail)
        self._check_atoms(e, where)
        return e, v

    def _pow(self, a: sp.Basic, va: float | None, b: sp.Basic, vb: float | None, where: str) -> tuple[sp.Basic, float | None]:
        if vb is not None and abs(vb) > LIMITS["exponent"]:
            raise self.fail(f"exponent {b} in {where} is larger than {LIMITS['exponent']:.0f}")
        if va is not None and vb is not None:
            if va == 0.0 and vb < 0:
                raise self.fail(f"division by zero in {where}")
            if va < 0 and vb != int(vb):
                raise self.fail(f"{where} is not a real number (negative base, fractional exponent)")
            # estimate the size before SymPy computes it exactly (a tower (2**64)**64 ... stops here)
            if va != 0.0 and abs(vb * math.log10(abs(va))) > math.log10(LIMITS["magnitude"]):
                raise self.fail(f"{where} is about 10^{vb * math.log10(abs(va)):.0f}, beyond 1e300 in magnitude")
            return a**b, math.pow(va, vb)
        if va is not None and vb is None and va < 0:
            raise self.fail(f"{where} is complex for non-integer exponents (negative base {a})")
        return a**b, None

    def _call(self, name: str, kids: list, where: str) -> tuple[sp.Basic, float | None]:
        args = [e for e, _ in kids]
        vals = [v for _, v in kids]
        for e in args:
            nums = [abs(float(x)) for x in e.atoms(sp.Number)]
            if nums and max(nums) > LIMITS["function_argument"]:
                raise self.fail(
                    f"number {max(nums):.3g} inside {name}() in {where} is beyond "
                    f"{LIMITS['function_argument']:.0e}; functions of huge arguments are refused"
                )
        v = None
        if all(x is not None for x in vals):
            try:
                v = _FLOAT_FUNCTIONS[name](*vals)  # type: ignore[operator]
            except ZeroDivisionError:
                raise self.fail(f"{where} is not finite (division by zero)") from None
            except (ValueError, OverflowError) as exc:
                raise self.fail(f"{where} is not a finite real number ({exc})") from None
        v = self._folded(v, where)
        try:
            e = FUNCTIONS[name](*args)  # type: ignore[operator]
        except (TypeError, ValueError) as exc:
            raise self.fail(f"bad call of {name}: {exc}") from None
        self._check_atoms(e, where)
        return e, v

    def _check_atoms(self, e: sp.Basic, where: str) -> None:
        if e in _BAD_ATOMS or (e.is_number and e.has(*_BAD_ATOMS)):
            raise self.fail(f"{where} gives {e}: non-finite and complex constants are not allowed")

    def _check_result(self, expr: sp.Basic) -> None:
        size = _count_nodes(expr, LIMITS["result_nodes"], self.fail, "the expression")
        if expr.has(*_BAD_ATOMS):
            raise self.fail("the expression contains a non-finite or complex constant (oo, zoo, nan, I)")
        # paths and time laws are differentiated three times (Eqs. (54)-(57)): a product of many
        # distinct factors grows by about the same factor with every derivative, so the size of the
        # third derivative is predicted from the first one and refused before anyone computes it
        for v in expr.free_symbols & set(self.vars.values()):
            d1 = _derivative_size(expr, v)
            growth = max(1.0, d1 / size)
            predicted = d1 * growth**2
            if predicted > LIMITS["derivative_nodes"]:
                raise self.fail(
                    f"its derivatives grow too fast (d/d{v} has {d1} nodes, {growth:.1f}x the "
                    f"expression; the third derivative would have about {predicted:.2g} nodes, "
                    f"limit {LIMITS['derivative_nodes']:.0f}): simplify the expression"
                )


def _derivative_size(expr: sp.Basic, v: sp.Symbol) -> int:
    """Estimated node count of d expr / dv by the sum, product and chain rules, without SymPy.

    Post-order over the tree (no recursion); O(size) integer arithmetic, so the
    estimate is cheap even where computing the derivative is not.
    """
    size: dict[int, int] = {}
    dsize: dict[int, int] = {}
    order: list[sp.Basic] = []
    stack = [expr]
    while stack:
        e = stack.pop()
        order.append(e)
        stack.extend(e.args)
    for e in reversed(order):
        k = id(e)
        if k in size:
            continue
        s_args = [size[id(a)] for a in e.args]
        d_args = [dsize[id(a)] for a in e.args]
        size[k] = 1 + sum(s_args)
        if not e.args:
            dsize[k] = 1 if e == v else 0
        elif not any(d_args):
            dsize[k] = 0
        elif isinstance(e, sp.Add):
            dsize[k] = 1 + sum(d_args)
        elif isinstance(e, sp.Mul):
            total = sum(s_args)
            dsize[k] = 1 + sum(d + total - s + 1 for d, s in zip(d_args, s_args) if d)
        else:  # Pow and functions: f'(args) times d(args), f' about as large as f
            dsize[k] = 2 + size[k] + sum(d_args)
    return dsize[id(expr)]


def _count_nodes(expr: sp.Basic, limit: float, fail, what: str) -> int:
    """Nodes of a SymPy tree (iterative), refusing more than ``limit``."""
    count = 0
    stack = [expr]
    while stack:
        e = stack.pop()
        count += 1
        if count > limit:
            raise fail(f"{what} has more than {limit:.0f} SymPy nodes")
        stack.extend(e.args)
    return count
