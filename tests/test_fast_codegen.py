"""ukdyn.fast's generator: its output pinned, and its parts checked alone.

The generated text of two small models is pinned by SHA-256 (Python and numba flavours and the
C source).  The text is the same under every ``PYTHONHASHSEED`` (checked with seeds 1, 5, 7), but
SymPy's printing and CSE may change between SymPy releases, so the pins hold for the SymPy
version they were taken with and the test skips on another.  Origin: the generator before its
split into layout and printers (main at 6e05de3), reproduced unchanged after it.
"""

import hashlib

import numpy as np
import pytest
import sympy as sp

import ukdyn
from ukdyn.fast import cbackend, drivers, jacobi
from ukdyn.fast.build import build_spec
from ukdyn.fast.codegen import generate_source
from ukdyn.fast.layout import VW, Layout, chunk_layout
from ukdyn.integrators import RK4, ButcherTableau
from ukdyn.signals import replace_signals
from ukdyn.systems.pendulum import simple_pendulum

PINNED_SYMPY = "1.14.0"
PINNED = {  # (model, flavour) -> SHA-256 of the generated text, key "pinned"
    ("pendulum", "python"): "ca04005ce2f076eae512733b008a7c7a76b201d25914fc9fe349568dbab52c1b",
    ("pendulum", "numba"): "0e95887a50aa828b99d2db6bc7a5e36db0df510754d1a6db19c1eb3ebaca6a74",
    ("pendulum", "c"): "1429629e6fe2b39ec624bd77838263e59c7dee7ecc179edf9b9344f29a47f03b",
    ("forced", "python"): "aa1bd4965bbf5734b9bf1ac35773a379cb6a0d3a41d39c220d3a8312e4680135",
    ("forced", "numba"): "cfefe865ac80607352f24793b7918eafc3ddfa00933b66723abdb3c8d0248329",
    ("forced", "c"): "f601f8cda3bdc3e3f815a4474c885a930daae1d8ea1d18d63572eff4b7253246",
}


def _forced():
    """A forced Duffing oscillator with a mapping reference r(t) = sin 2t in its outputs, on the
    explicit midpoint rule (a tableau without c = 1, time values that use parameters)."""
    c = ukdyn.coordinates("x")
    (x,), (xd,) = c.q, c.qd
    k, d, A, om = sp.symbols("k d A omega", positive=True)
    s = ukdyn.MechanicalSystem(coords=c, mass_matrix=sp.Matrix([[1]]),
                               forces=sp.Matrix([-k * x - d * xd + A * sp.sin(om * c.t) - 0.3 * x**3]),
                               parameters={"k": 4.0, "d": 0.3, "A": 1.0, "omega": 1.5})
    r = sp.Function("r")(c.t)
    mid = ButcherTableau(c=np.array([0.0, 0.5]), a=np.array([[0, 0], [0.5, 0]], dtype=float),
                         b=np.array([0.0, 1.0]), order=2, name="midpoint")
    return s, {"r": sp.sin(2 * c.t)}, {"e": x - r, "v": xd - r.diff(c.t)}, mid


@pytest.mark.skipif(sp.__version__ != PINNED_SYMPY, reason=f"pins taken with SymPy {PINNED_SYMPY}")
@pytest.mark.parametrize("model", ["pendulum", "forced"])
def test_generated_text_is_pinned(model):
    s, ref, outs, tab = (simple_pendulum(), None, None, RK4) if model == "pendulum" else _forced()
    spec = build_spec(s, None, ref, outs, tab, key="pinned")
    texts = {be: generate_source(spec, be) for be in ("python", "numba")}
    texts["c"] = cbackend.c_source(spec, texts["numba"])
    for flavour, text in texts.items():
        assert hashlib.sha256(text.encode()).hexdigest() == PINNED[(model, flavour)], flavour


def test_jacobi_pseudoinverse_against_numpy():
    """The fallback of the generated UK solves, run as plain Python: K⁺ v of a rank-deficient PSD K
    against NumPy's SVD pseudoinverse with the same relative cut-off."""
    rng = np.random.default_rng(3)
    G = rng.standard_normal((5, 3))
    K = G @ G.T  # 5 x 5, rank 3
    v = rng.standard_normal(5)
    x = jacobi._sym_pinv_apply(K.copy(), v.copy(), 1e-10)
    np.testing.assert_allclose(x, np.linalg.pinv(K, rcond=1e-10, hermitian=True) @ v, rtol=0, atol=1e-12)
    assert (jacobi._sym_pinv_apply(np.zeros((2, 2)), np.ones(2), 1e-10) == 0.0).all()


def test_drivers_text_has_the_lane_count_written_in():
    text = drivers.source(VW)
    compile(text, "<drivers>", "exec")
    assert f"b0 = {VW} * g" in text and "VW" not in text


def test_replace_signals_highest_order_first():
    """xi(t) inside Derivative(xi(t), t) is not replaced before the derivative itself."""
    t = sp.Symbol("t")
    xi = sp.Function("xi")(t)
    e = xi.diff(t, 2) + xi * xi.diff(t)
    got = replace_signals(e, t, {("xi", 0): sp.sin(t), ("xi", 1): sp.cos(t), ("xi", 2): -sp.sin(t)})
    assert sp.simplify(got - (-sp.sin(t) + sp.sin(t) * sp.cos(t))) == 0
    assert not got.atoms(sp.Derivative) and not got.atoms(sp.core.function.AppliedUndef)


def test_chunk_layout_rows_are_disjoint_and_consecutive():
    lay = Layout(n=3, n_inputs=1, param_names=("a", "b"), angle_names=(), output_names=("y",), n_residuals=2)
    ch = chunk_layout(lay, stages=4, n_hoisted=5, cross=["_w1", "_w2"], n_time=3, shared_time=False,
                      time_keys=["A", 1, 3])
    groups = [ch.X, ch.Y, *ch.K, ch.QD, ch.PR, ch.PPR, ch.ACC, (ch.BAD, ch.FL, ch.LIM), ch.F0,
              tuple(ch.CR.values()), ch.TR, *ch.TB.values()]
    rows = [r for g in groups for r in g]
    assert rows == list(range(ch.rows))  # every row once, in allocation order
    assert all(list(g) == list(range(g[0], g[0] + len(g))) for g in groups if g)
    assert len(ch.F0) == lay.n_residuals + 1 and ch.rows == 6 * 6 + 3 + 2 + 5 + 1 + 3 + 3 + 2 + 3 + 9
