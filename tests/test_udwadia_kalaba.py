"""Property and reference tests of the numeric Udwadia–Kalaba solve, Eqs. (19)–(28).

Every check compares against a computation that does not use
``ukdyn.udwadia_kalaba``'s code path: a dense KKT saddle-point solve of Eq. (19)
with ``numpy.linalg.lstsq``, a null-space parametrisation of Gauss's principle,
``scipy.optimize``, or plain linear algebra on the inputs.

Random problems are built from a seed drawn by hypothesis, with prescribed
condition numbers: M = V diag(λ) Vᵀ with λ in [1, κ_M] (times 10**s), and
A = U diag(σ) Wᵀ with σ in [1, κ_A].  Tolerances are ``TOL0 · κ_M · κ_A²``,
which is the conditioning of K = A M⁻¹ Aᵀ.
"""

from __future__ import annotations

import re
import warnings

import numpy as np
import pytest
import scipy.linalg as sla
import scipy.optimize as so
from hypothesis import assume, given
from hypothesis import strategies as st

from ukdyn import (
    InconsistentConstraintsError,
    MassMatrixError,
    NonFiniteError,
    ShapeError,
    udwadia_kalaba,
)

TOL0 = 1e-13  # relative tolerance per unit of κ_M κ_A² (observed errors are ~1e-15 per unit)


# --------------------------------------------------------------------------- generators
def _orth(rng: np.random.Generator, n: int, k: int) -> np.ndarray:
    q, r = np.linalg.qr(rng.standard_normal((n, k)))
    return q * np.sign(np.diag(r))


def _spd(rng: np.random.Generator, n: int, cond: float, scale: float = 1.0) -> np.ndarray:
    lam = np.exp(rng.uniform(0.0, np.log(cond), n))
    lam[0], lam[-1] = 1.0, cond  # pin the condition number
    V = _orth(rng, n, n)
    M = scale * (V * lam) @ V.T
    return 0.5 * (M + M.T)


def _full_row_rank(rng: np.random.Generator, m: int, n: int, cond: float) -> np.ndarray:
    s = np.exp(rng.uniform(0.0, np.log(cond), m))
    s[0], s[-1] = 1.0, cond
    return (_orth(rng, m, m) * s) @ _orth(rng, n, m).T


@st.composite
def problems(draw, *, square_ok: bool = True):
    """(M, Q, A, b, κ) with M SPD and A of full row rank."""
    n = draw(st.integers(1 if square_ok else 2, 7))
    m = draw(st.integers(1, n if square_ok else n - 1))
    seed = draw(st.integers(0, 2**32 - 1))
    cond_m = draw(st.sampled_from([1.0, 10.0, 1e3]))
    cond_a = draw(st.sampled_from([1.0, 10.0, 1e2]))
    log_scale = draw(st.integers(-3, 3))
    rng = np.random.default_rng(seed)
    M = _spd(rng, n, cond_m, 10.0**log_scale)
    A = _full_row_rank(rng, m, n, cond_a)
    Q = 10.0**log_scale * rng.standard_normal(n)
    b = rng.standard_normal(m)
    return M, Q, A, b, cond_m * cond_a**2


def _kkt(M: np.ndarray, Q: np.ndarray, A: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares (minimum-norm) solution of [[M, Aᵀ], [A, 0]] [q''; λ] = [Q; b], Eq. (19)."""
    n, m = M.shape[0], A.shape[0]
    s = np.linalg.norm(M, 2) or 1.0  # balance the blocks: unknowns (q'', λ/s)
    S = np.block([[M / s, A.T], [A, np.zeros((m, m))]])
    z, *_ = np.linalg.lstsq(S, np.concatenate([Q / s, b]), rcond=None)
    return z[:n], s * z[n:]


def _rel(x: np.ndarray, y: np.ndarray) -> float:
    return float(np.linalg.norm(x - y) / max(np.linalg.norm(y), np.finfo(float).tiny))


# --------------------------------------------------------------------------- properties
@given(problems())
def test_qdd_and_lambda_equal_kkt_solution(p):
    M, Q, A, b, kappa = p
    r = udwadia_kalaba(M, Q, A, b)
    qdd, lam = _kkt(M, Q, A, b)
    # compare q'' on the scale of the accelerations involved (q'' may be ~0)
    acc_scale = np.linalg.norm(qdd) + np.linalg.norm(np.linalg.solve(M, Q))
    assert np.linalg.norm(r.qdd - qdd) <= TOL0 * kappa * acc_scale
    lam_scale = np.linalg.norm(lam) + np.linalg.norm(Q) / np.linalg.norm(A, 2)
    assert np.linalg.norm(r.lam - lam) <= TOL0 * kappa * lam_scale * 10
    # Eq. (21) and the definitions of Eqs. (23)-(27)
    np.testing.assert_allclose(r.Qc, -A.T @ r.lam, rtol=0, atol=1e-14 * np.linalg.norm(A) * np.linalg.norm(r.lam) + 1e-300)
    np.testing.assert_allclose(M @ r.qdd, Q + r.Qc, rtol=0,
                               atol=TOL0 * kappa * (np.linalg.norm(Q) + np.linalg.norm(r.Qc)))
    assert r.rank == A.shape[0]


@given(problems())
def test_constraints_hold(p):
    M, Q, A, b, kappa = p
    r = udwadia_kalaba(M, Q, A, b)
    scale = np.linalg.norm(A, 2) * np.linalg.norm(r.qdd) + np.linalg.norm(b)
    assert np.linalg.norm(A @ r.qdd - b) <= TOL0 * kappa * scale
    assert r.residual == pytest.approx(np.linalg.norm(A @ r.qdd - b), abs=1e-14 * scale)


@given(problems())
def test_qdd_minimizes_gauss_function(p):
    """Gauss's principle: q'' = argmin (x - a_b)ᵀ M (x - a_b) subject to A x = b."""
    M, Q, A, b, kappa = p
    r = udwadia_kalaba(M, Q, A, b)
    a_b = np.linalg.solve(M, Q)
    x_p, *_ = np.linalg.lstsq(A, b, rcond=None)
    Z = sla.null_space(A)  # admissible directions
    if Z.shape[1]:
        w = np.linalg.solve(Z.T @ M @ Z, Z.T @ M @ (a_b - x_p))
        x_star = x_p + Z @ w
    else:
        x_star = x_p
    assert np.linalg.norm(r.qdd - x_star) <= TOL0 * kappa * (np.linalg.norm(x_star) + np.linalg.norm(a_b))

    def gauss(x):
        d = x - a_b
        return d @ M @ d

    # every admissible perturbation increases the Gauss function
    rng = np.random.default_rng(0)
    g0 = gauss(r.qdd)
    for _ in range(5):
        if not Z.shape[1]:
            break
        delta = Z @ rng.standard_normal(Z.shape[1]) * 1e-3 * (1 + np.linalg.norm(r.qdd))
        assert gauss(r.qdd + delta) >= g0 - 1e-9 * abs(g0)


@given(problems(square_ok=False))
def test_ideal_constraint_forces_do_no_work(p):
    """v with A v = 0 (virtual displacements) gives v · Q_c = 0."""
    M, Q, A, b, kappa = p
    r = udwadia_kalaba(M, Q, A, b)
    Z = sla.null_space(A)
    assert Z.shape[1] >= 1
    work = Z.T @ r.Qc
    assert np.linalg.norm(work) <= TOL0 * kappa * (np.linalg.norm(r.Qc) + np.linalg.norm(Q))


def test_gauss_minimum_against_scipy_optimize():
    rng = np.random.default_rng(7)
    n, m = 5, 2
    M = _spd(rng, n, 20.0)
    A = _full_row_rank(rng, m, n, 5.0)
    Q, b = rng.standard_normal(n), rng.standard_normal(m)
    a_b = np.linalg.solve(M, Q)
    res = so.minimize(lambda x: (x - a_b) @ M @ (x - a_b), np.zeros(n),
                      jac=lambda x: 2 * M @ (x - a_b), method="SLSQP",
                      constraints=[{"type": "eq", "fun": lambda x: A @ x - b, "jac": lambda x: A}],
                      options={"ftol": 1e-15, "maxiter": 500})
    assert res.success
    np.testing.assert_allclose(udwadia_kalaba(M, Q, A, b).qdd, res.x, rtol=1e-8, atol=1e-10)  # 10x the measured error


def test_closed_form_quantities_match_definitions():
    """a_b, e, K, F and Q_c as written in Eqs. (23)-(27), evaluated with dense inverses."""
    rng = np.random.default_rng(3)
    n, m = 4, 2
    M, A = _spd(rng, n, 10.0), _full_row_rank(rng, m, n, 3.0)
    Q, b = rng.standard_normal(n), rng.standard_normal(m)
    r = udwadia_kalaba(M, Q, A, b, groups={"f": 1, "g": 1})
    Minv = np.linalg.inv(M)
    K = A @ Minv @ A.T
    np.testing.assert_allclose(r.a_b, Minv @ Q, rtol=1e-12)
    np.testing.assert_allclose(r.e, b - A @ Minv @ Q, rtol=1e-12)
    np.testing.assert_allclose(r.K, K, rtol=1e-12)
    np.testing.assert_allclose(r.F, np.linalg.pinv(K), rtol=1e-11)
    np.testing.assert_allclose(r.Qc, A.T @ np.linalg.pinv(K) @ (b - A @ Minv @ Q), rtol=1e-11)
    np.testing.assert_allclose(r.a_c, Minv @ r.Qc, rtol=1e-11)
    assert r.cond == pytest.approx(np.linalg.cond(K), rel=1e-10)
    assert r.rank_C == n
    np.testing.assert_allclose(r.lam_group("f"), r.lam[:1])
    np.testing.assert_allclose(sum(r.Qc_groups.values()), r.Qc, rtol=1e-13)


def test_no_constraints_gives_unconstrained_acceleration():
    M = np.array([[2.0, 0.5], [0.5, 1.0]])
    Q = np.array([1.0, -1.0])
    r = udwadia_kalaba(M, Q, np.zeros((0, 2)), np.zeros(0))
    np.testing.assert_allclose(r.qdd, np.linalg.solve(M, Q), rtol=1e-14)
    assert r.Qc.tolist() == [0.0, 0.0] and r.rank == 0 and r.n_constraints == 0


@pytest.mark.parametrize("seed", range(3))
def test_equilibrated_solve_is_invariant_under_row_scaling(seed):
    rng = np.random.default_rng(seed)
    n, m = 5, 3
    M, A = _spd(rng, n, 10.0), _full_row_rank(rng, m, n, 3.0)
    Q, b = rng.standard_normal(n), rng.standard_normal(m)
    D = np.array([1e-4, 1.0, 1e5])
    ref = _kkt(M, Q, A, b)
    r = udwadia_kalaba(M, Q, D[:, None] * A, D * b, equilibrate=True)
    np.testing.assert_allclose(r.qdd, ref[0], rtol=1e-11, atol=1e-12)
    np.testing.assert_allclose(D * r.lam, ref[1], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(M @ r.qdd, Q - (D[:, None] * A).T @ r.lam, atol=1e-11)


# --------------------------------------------------------------------------- redundancy
@given(problems(), st.integers(1, 3), st.integers(0, 2**32 - 1))
def test_redundant_rows_give_the_same_acceleration(p, n_extra, seed):
    """Repeated rows and linear combinations of rows (consistent b) do not change q'' or Q_c."""
    M, Q, A, b, kappa = p
    rng = np.random.default_rng(seed)
    C = rng.uniform(-2.0, 2.0, (n_extra, A.shape[0]))
    C[0] = 0.0
    C[0, rng.integers(A.shape[0])] = 1.0  # one exact repeat
    A2, b2 = np.vstack([A, C @ A]), np.concatenate([b, C @ b])
    perm = rng.permutation(A2.shape[0])
    r1 = udwadia_kalaba(M, Q, A, b)
    r2 = udwadia_kalaba(M, Q, A2[perm], b2[perm])
    assert r2.rank == A.shape[0]
    tol = 10 * TOL0 * kappa * (np.linalg.norm(r1.qdd) + np.linalg.norm(np.linalg.solve(M, Q)))
    assert np.linalg.norm(r2.qdd - r1.qdd) <= tol
    assert np.linalg.norm(r2.Qc - r1.Qc) <= 10 * TOL0 * kappa * (np.linalg.norm(r1.Qc) + np.linalg.norm(Q))
    assert r2.cond == np.inf
    # λ is the minimum-norm multiplier (orthogonal to the null space of A2ᵀ)
    Nt = sla.null_space(A2[perm].T)
    assert np.linalg.norm(Nt.T @ r2.lam) <= 1e-8 * np.linalg.norm(r2.lam) + 1e-300


def test_rank_deficient_more_rows_than_coordinates():
    rng = np.random.default_rng(11)
    n = 3
    M = _spd(rng, n, 5.0)
    A = rng.standard_normal((5, n))  # rank 3 = n: q'' fixed by the constraints alone
    x = rng.standard_normal(n)
    r = udwadia_kalaba(M, rng.standard_normal(n), A, A @ x)
    np.testing.assert_allclose(r.qdd, x, rtol=1e-12)
    assert r.rank == 3 and r.singular_values.shape == (3,)


# --------------------------------------------------------------------------- inconsistency
def _inconsistent():
    M = np.diag([1.0, 2.0, 3.0])
    Q = np.array([1.0, 0.0, -1.0])
    A = np.array([[1.0, 1.0, 0.0], [2.0, 2.0, 0.0], [0.0, 0.0, 1.0]])
    b = np.array([1.0, 3.0, 0.5])  # row 2 = 2 × row 1 but 3 ≠ 2 × 1
    return M, Q, A, b


def test_inconsistent_constraints_raise_with_residual():
    M, Q, A, b = _inconsistent()
    x, res, *_ = np.linalg.lstsq(A, b, rcond=None)
    ls_residual = float(np.sqrt(res[0])) if res.size else float(np.linalg.norm(A @ x - b))
    assert ls_residual == pytest.approx(1 / np.sqrt(5))  # independent of ukdyn
    with pytest.raises(InconsistentConstraintsError) as info:
        udwadia_kalaba(M, Q, A, b)
    msg = str(info.value)
    reported = float(re.search(r"\|\|A q'' - b\|\| = ([0-9.e+-]+)", msg).group(1))
    assert reported == pytest.approx(ls_residual, rel=1e-3)
    assert isinstance(info.value, ValueError)


def test_inconsistent_policy_warn_and_ignore():
    M, Q, A, b = _inconsistent()
    with pytest.warns(RuntimeWarning, match="inconsistent"):
        r = udwadia_kalaba(M, Q, A, b, on_inconsistent="warn")
    # the least-squares acceleration: residual is the least-squares residual of A x = b
    assert r.residual == pytest.approx(1 / np.sqrt(5), rel=1e-12)
    np.testing.assert_allclose(A @ r.qdd - b, A @ np.linalg.lstsq(A, b, rcond=None)[0] - b, atol=1e-13)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        r2 = udwadia_kalaba(M, Q, A, b, on_inconsistent="ignore")
    np.testing.assert_allclose(r2.qdd, r.qdd)


def test_consistent_redundant_rows_do_not_warn():
    M, Q, A, b = _inconsistent()
    b = np.array([1.0, 2.0, 0.5])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        r = udwadia_kalaba(M, Q, A, b)
    assert r.residual < 1e-14 and r.rank == 2


# --------------------------------------------------------------------------- singular M
@given(st.integers(2, 6), st.integers(0, 2**32 - 1), st.integers(0, 2))
def test_singular_mass_with_full_rank_C_matches_kkt(n, seed, extra_rows):
    rng = np.random.default_rng(seed)
    r_m = int(rng.integers(0, n))  # rank of M, < n
    X = rng.standard_normal((n, r_m))
    M = X @ X.T
    m = min(n, n - r_m + extra_rows)
    A = _full_row_rank(rng, m, n, 3.0)
    Q, b = rng.standard_normal(n), rng.standard_normal(m)
    C = np.vstack([M, A])
    # C nearly rank-deficient for this draw is not the case under test: hypothesis draws another
    assume(np.linalg.svd(C, compute_uv=False)[-1] >= 1e-3 * np.linalg.norm(C, 2))
    r = udwadia_kalaba(M, Q, A, b)
    assert r.mass_singular == (r_m < n)
    qdd, lam = _kkt(M, Q, A, b)
    sm = np.linalg.norm(M, 2) or 1.0
    S = np.block([[M / sm, A.T], [A, np.zeros((m, m))]])
    tol = 1e-12 * np.linalg.cond(S)
    np.testing.assert_allclose(r.qdd, qdd, rtol=0, atol=tol * (1 + np.linalg.norm(qdd)))
    np.testing.assert_allclose(r.lam, lam, rtol=0, atol=tol * (1 + np.linalg.norm(lam)))
    np.testing.assert_allclose(M @ r.qdd, Q + r.Qc, atol=tol * (1 + np.linalg.norm(Q)))


def test_zero_mass_matrix_with_square_constraints():
    """M = 0 and A = I: C = [0; I] has full rank and q'' = b, Q_c = -Q."""
    Q = np.array([1.0, -2.0, 0.5])
    b = np.array([1.0, 2.0, 3.0])
    r = udwadia_kalaba(np.zeros((3, 3)), Q, np.eye(3), b)
    np.testing.assert_allclose(r.qdd, b, rtol=1e-14)
    np.testing.assert_allclose(r.Qc, -Q, rtol=1e-14)


def test_singular_mass_with_rank_deficient_C_raises():
    M = np.diag([1.0, 2.0, 0.0, 0.0])
    A = np.array([[0.0, 0.0, 1.0, 0.0], [1.0, 0.0, 0.0, 0.0]])  # the 4th coordinate stays free
    with pytest.raises(MassMatrixError, match=r"rank 3 < n = 4"):
        udwadia_kalaba(M, np.ones(4), A, np.zeros(2))
    with pytest.raises(MassMatrixError):
        udwadia_kalaba(M, np.ones(4), np.zeros((0, 4)), np.zeros(0))


def test_non_symmetric_mass_matrix_raises():
    M = np.array([[2.0, 0.3], [0.0, 1.0]])
    with pytest.raises(MassMatrixError, match="not symmetric"):
        udwadia_kalaba(M, np.ones(2), np.array([[1.0, 0.0]]), np.zeros(1))


@pytest.mark.parametrize("M", [np.diag([1.0, -1.0, 2.0]), np.array([[1.0, 2.0, 0.0], [2.0, 1.0, 0.0], [0.0, 0.0, 1.0]])])
def test_indefinite_mass_matrix_raises(M):
    with pytest.raises(MassMatrixError, match="indefinite"):
        udwadia_kalaba(M, np.ones(3), np.eye(3), np.zeros(3))  # even with C of full rank


@pytest.mark.parametrize("args", [
    (np.eye(3), np.ones(2), np.zeros((1, 3)), np.zeros(1)),
    (np.eye(3), np.ones((3, 1)), np.zeros((1, 3)), np.zeros(1)),
    (np.ones(3), np.ones(3), np.zeros((1, 3)), np.zeros(1)),
    (np.eye(3), np.ones(3), np.zeros((1, 2)), np.zeros(1)),
    (np.eye(3), np.ones(3), np.zeros(3), np.zeros(1)),
    (np.eye(3), np.ones(3), np.zeros((2, 3)), np.zeros(1)),
    (np.eye(3), np.ones(3), np.zeros((1, 3)), np.zeros((1, 1))),
])
def test_wrong_shapes_raise(args):
    with pytest.raises(ShapeError):
        udwadia_kalaba(*args)


@pytest.mark.parametrize("which", range(4))
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_inputs_raise(which, bad):
    args = [np.eye(2), np.ones(2), np.array([[1.0, 1.0]]), np.ones(1)]
    a = args[which].copy()
    a.flat[-1] = bad
    args[which] = a
    with pytest.raises(NonFiniteError):
        udwadia_kalaba(*args)


def test_bad_options_raise():
    with pytest.raises(ValueError):
        udwadia_kalaba(np.eye(2), np.ones(2), np.eye(2), np.ones(2), rtol=1.5)
    with pytest.raises(ShapeError):
        udwadia_kalaba(np.eye(2), np.ones(2), np.eye(2), np.ones(2), groups={"f": 1})
