"""ukdyn.fast._emit.psd_solve: the certified LDLᵀ (no square roots) against the square-root Cholesky.

The emitted straight-line text is written to a module and run as plain Python: both
factorizations must accept the same matrices (the λ_min bound is the same quantity),
solve to 1e-12 and hand rank loss to the pseudoinverse.
"""

import importlib.util

import numpy as np
import pytest

from ukdyn.fast import _emit as E
from ukdyn.fast import codegen, jacobi
from ukdyn.fast.printers.closed_loop import pinv_helper


def _module(tmp_path, m, sqrt_free, rtol):
    em = E.Emitter(prefix="_w")
    K = [[f"k{i}_{j}" for j in range(m)] for i in range(m)]
    v = [f"v{i}" for i in range(m)]
    w, fb = E.psd_solve(em, K, v, rtol, sqrt_free=sqrt_free)
    head = [f"    k{i}_{j} = K[{i}, {j}]" for i in range(m) for j in range(m)] + [f"    v{i} = v[{i}]" for i in range(m)]
    src = ("import math\nimport numpy as np\n" + codegen.header("python") + jacobi.source() + "\n\n"
           + pinv_helper(m) + "\n\ndef solve(K, v):\n" + "\n".join(head + em.lines)
           + f"\n    return {fb}, np.array([{', '.join(w)}])\n")
    path = tmp_path / f"psd_{m}_{int(sqrt_free)}.py"
    path.write_text(src)
    spec = importlib.util.spec_from_file_location(path.stem, path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod.solve


@pytest.mark.parametrize("m", [2, 3, 4])
def test_ldl_certification_matches_cholesky(tmp_path, m):
    rtol = 1e-8
    ldl, chol = _module(tmp_path, m, True, rtol), _module(tmp_path, m, False, rtol)
    rng = np.random.default_rng(m)
    agree = 0
    for cond_exp in np.linspace(0.0, 12.0, 49):
        V, _ = np.linalg.qr(rng.normal(size=(m, m)))
        lam = np.logspace(0.0, -cond_exp, m)
        K = (V * lam) @ V.T
        K = 0.5 * (K + K.T)
        v = rng.normal(size=m)
        fb1, w1 = ldl(K, v)
        fb2, w2 = chol(K, v)
        # the same bound ||R⁻¹||_F² trace K rtol < 1 (R = L D^½); only a tie within rounding may differ
        bound = np.sum(np.linalg.inv(np.linalg.cholesky(K)) ** 2) * np.trace(K) * rtol
        if abs(bound - 1.0) > 1e-6:
            assert fb1 == fb2 == (not bound < 1.0)
            agree += 1
        if np.min(np.abs(np.log(lam / lam.max() / rtol))) > 1e-2:  # no eigenvalue at the pinv threshold
            ref = np.linalg.pinv(K, rcond=rtol, hermitian=True) @ v if fb1 else np.linalg.solve(K, v)
            scale = np.abs(ref).max()
            tol = 1e-12 * np.linalg.cond(K) if not fb1 else 1e-6
            np.testing.assert_allclose(w1, ref, rtol=0, atol=tol * scale)
        if not fb1 and not fb2:
            np.testing.assert_allclose(w1, w2, rtol=0, atol=1e-12 * np.linalg.cond(K) * scale)
    assert agree >= 45


@pytest.mark.parametrize("m", [2, 3])
def test_ldl_rank_loss_goes_to_the_pseudoinverse(tmp_path, m):
    ldl = _module(tmp_path, m, True, 1e-12)
    rng = np.random.default_rng(10 + m)
    G = rng.normal(size=(m, m - 1))
    K = G @ G.T  # rank m - 1 (PSD, a zero or slightly negative pivot)
    v = K @ rng.normal(size=m)  # consistent right-hand side
    fb, w = ldl(K, v)
    assert fb
    np.testing.assert_allclose(w, np.linalg.pinv(K, rcond=1e-12, hermitian=True) @ v, rtol=1e-8, atol=1e-10)
    fb, _ = ldl(np.zeros((m, m)), np.zeros(m))  # not positive at all
    assert fb


def _band_module(tmp_path, m, band, rtol):
    # K with structural zeros outside |i - j| <= band: the certificate takes Takahashi's recurrence
    em = E.Emitter(prefix="_w")
    K = [[f"k{i}_{j}" if abs(i - j) <= band else None for j in range(m)] for i in range(m)]
    v = [f"v{i}" for i in range(m)]
    w, fb = E.psd_solve(em, K, v, rtol, sqrt_free=True)
    L, r = E.ldl(em, K, "_unused")  # a second factorization, to read the certificate alone
    cert = E.selected_trace(em, L, r)
    head = [f"    k{i}_{j} = K[{i}, {j}]" for i in range(m) for j in range(m) if abs(i - j) <= band]
    head += [f"    v{i} = v[{i}]" for i in range(m)] + ["    _unused = True"]
    src = ("import math\nimport numpy as np\n" + codegen.header("python") + jacobi.source() + "\n\n"
           + pinv_helper(m) + "\n\ndef solve(K, v):\n" + "\n".join(head + em.lines)
           + f"\n    return {fb}, np.array([{', '.join(w)}]), {cert}\n")
    path = tmp_path / f"band_{m}_{band}.py"
    path.write_text(src)
    spec = importlib.util.spec_from_file_location(path.stem, path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod.solve, src


@pytest.mark.parametrize("m,band", [(12, 1), (12, 3), (9, 8)])
def test_selected_inverse_certificate_on_a_band(tmp_path, m, band):
    rtol = 1e-8
    solve, src = _band_module(tmp_path, m, band, rtol)
    if band == 1:  # O(m b^2): no entry of the dense inverse is emitted for a tridiagonal K
        assert src.count("\n") < 40 * m
    rng = np.random.default_rng(m + band)
    decided = 0
    paths = set()
    for cond_exp in np.linspace(0.0, 11.0, 23):
        lam = np.logspace(0.0, -cond_exp, m)
        inband = np.abs(np.subtract.outer(np.arange(m), np.arange(m))) <= band
        B = rng.normal(size=(m, m)) * inband
        # a banded SPD K with a chosen spread of scales: D^½ (B Bᵀ on the band + m I) D^½
        K = np.sqrt(lam)[:, None] * ((B @ B.T) * inband + m * np.eye(m)) * np.sqrt(lam)[None, :]
        if np.linalg.eigvalsh(K).min() <= 0:
            continue
        v = rng.normal(size=m)
        fb, w, cert = solve(K, v)
        paths.add(fb)
        exact = 2.0 * np.trace(np.linalg.inv(K))
        assert cert == pytest.approx(exact, rel=1e-9 * np.linalg.cond(K))
        bound = exact * np.trace(K) * rtol
        if abs(bound - 1.0) > 1e-6:
            assert fb == (not bound < 1.0)
            decided += 1
        if not fb:
            ref = np.linalg.solve(K, v)
            np.testing.assert_allclose(w, ref, rtol=0, atol=1e-12 * np.linalg.cond(K) * np.abs(ref).max())
    assert decided >= 15 and paths == {True, False}


def test_large_pseudoinverse_passes_rows(tmp_path):
    # m * m >= 1000 (numba's tuple limit): K goes to the fallback as a tuple of rows, same result
    m = 32
    assert m * m >= E.TUPLE_MAX
    solve = _module(tmp_path, m, True, 1e-12)
    rng = np.random.default_rng(3)
    G = rng.normal(size=(m, m - 2))
    K = G @ G.T  # rank m - 2: the pseudoinverse path
    v = K @ rng.normal(size=m)
    fb, w = solve(K, v)
    assert fb
    np.testing.assert_allclose(w, np.linalg.pinv(K, rcond=1e-12, hermitian=True) @ v, rtol=1e-8, atol=1e-9)
