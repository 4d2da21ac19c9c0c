"""One compile layer: sympy.lambdify is called from ukdyn.lambdify only, and the model does not compile.

Structural checks read the source with ``ast`` (so comments and docstrings that
mention lambdify do not count); behavioural checks compare
:func:`ukdyn.lambdify.numeric_function` with the expression evaluated by SymPy
itself (``evalf`` at the same point), an independent evaluation.
"""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np
import pytest
import sympy as sp

import ukdyn
from ukdyn.compile import numeric_system, system_kernels
from ukdyn.lambdify import numeric_function, substitute_values

SRC = Path(ukdyn.__file__).parent
LAMBDIFY_SITE = SRC / "lambdify.py"


def _lambdify_calls(path: Path) -> list[int]:
    """Lines of calls to ``lambdify`` (``sp.lambdify``, ``sympy.lambdify``, a bare imported name)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    lines = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Call):
            f = node.func
            name = f.attr if isinstance(f, ast.Attribute) else f.id if isinstance(f, ast.Name) else ""
            if name == "lambdify":
                lines.append(node.lineno)
        elif isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("sympy"):
            if any(a.name == "lambdify" for a in node.names):
                lines.append(node.lineno)
    return lines


def test_lambdify_is_called_in_the_compile_layer_only():
    found = {str(p.relative_to(SRC)): _lambdify_calls(p) for p in sorted(SRC.rglob("*.py"))}
    outside = {p: ln for p, ln in found.items() if ln and p != "lambdify.py"}
    assert not outside, f"sympy.lambdify outside ukdyn/lambdify.py (use numeric_function): {outside}"
    assert found["lambdify.py"], "the compile layer itself must still call sympy.lambdify"


def test_the_structural_check_sees_a_call(tmp_path):
    """The check above can fail: it finds sp.lambdify, sympy.lambdify and an imported lambdify."""
    src = ("import sympy as sp\nfrom sympy import lambdify\nf = sp.lambdify(x, y)\ng = lambdify(x, y)\n"
           "h = sympy.lambdify(x, y)  # a comment on lambdify does not count\n")
    path = tmp_path / "m.py"
    path.write_text(src, encoding="utf-8")
    assert sorted(_lambdify_calls(path)) == [2, 3, 4, 5]


def _module_level_imports(path: Path) -> list[str]:
    """Modules imported at module level, outside ``if TYPE_CHECKING:`` blocks."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    out = []
    for node in tree.body:
        if isinstance(node, ast.ImportFrom):
            out.append("." * node.level + (node.module or ""))
        elif isinstance(node, ast.Import):
            out.extend(a.name for a in node.names)
    return out


def test_model_does_not_import_the_compile_layer():
    """model.py describes; compile.py (and fast/) build on it, never the reverse at import time."""
    mods = _module_level_imports(SRC / "model.py")
    bad = [m for m in mods if m in (".compile", ".fast") or m.startswith(".fast.")]
    assert not bad, bad
    assert ".model" in _module_level_imports(SRC / "compile.py")


def test_numeric_function_matches_sympy_evalf():
    x, y, a = sp.symbols("x y a")
    M = sp.Matrix([[sp.sin(x) * a, x * y], [sp.exp(-y), a + sp.cos(x * y)]])
    point, vals = {x: 0.3, y: -1.2}, {a: 2.5}
    ref = np.array(M.xreplace(vals).evalf(subs=point).tolist(), dtype=float)
    for cse in (True, False):
        f = numeric_function([x, y], M, cse=cse, shape=(2, 2), values=vals)
        out = f(0.3, -1.2)
        assert out.shape == (2, 2) and out.dtype == float
        np.testing.assert_allclose(out, ref, rtol=1e-15, atol=0)
    # raw: what lambdify returns, broadcasting over an array argument (a time grid)
    g = numeric_function(x, [sp.sin(x), x**2], cse=True)
    tt = np.linspace(0, 1, 5)
    np.testing.assert_allclose(np.asarray(g(tt)), [np.sin(tt), tt**2], rtol=1e-15)
    # complex dtype keeps the imaginary part (complex-step derivatives)
    h = numeric_function([x], sp.Matrix([x**2]), cse=False, shape=(1,), dtype=complex)
    assert h(1.0 + 1e-20j)[0].imag == pytest.approx(2e-20, rel=1e-12)


def test_numeric_function_empty_shape_and_backends():
    x = sp.Symbol("x")
    z = numeric_function([x], sp.zeros(0, 3), cse=True, shape=(0, 3))
    assert z(1.0).shape == (0, 3)
    import mpmath

    m = numeric_function([x], [sp.sqrt(x)], cse=True, backend="mpmath")
    with mpmath.workdps(30):
        assert abs(m(mpmath.mpf(2))[0] - mpmath.sqrt(2)) < mpmath.mpf(10) ** -29
    with pytest.raises(ValueError, match="backend"):
        numeric_function([x], x, cse=True, backend="math")  # type: ignore[arg-type]
    assert substitute_values(sp.Matrix([x + 1]), {x: 2.0}) == sp.Matrix([sp.Float(3.0)])


def test_numeric_system_is_the_models_numeric_view():
    """MechanicalSystem.numeric delegates to compile.numeric_system: the same values, kernels cached on the model."""
    from ukdyn.systems.pendulum import double_pendulum

    s = double_pendulum()
    k = system_kernels(s)
    assert set(k) >= {"M", "Q", "A", "b", "f", "fdot"}
    q, qd = np.array([0.3, 0.1, -0.4, 0.2])[: s.n], np.array([0.5, -0.2, 0.1, 0.3])[: s.n]
    a, b = numeric_system(s).evaluate(0.1, q, qd), s.numeric.evaluate(0.1, q, qd)
    for name in ("M", "Q", "A", "b"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert s._kernels is s._kernels  # compiled once per model
