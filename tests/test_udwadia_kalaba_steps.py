"""The steps of the Udwadia–Kalaba solve, each alone, against computations that do not use it.

References: a dense KKT saddle-point solve of Eq. (19) with ``numpy.linalg.lstsq``,
``numpy.linalg.pinv`` of an explicitly formed K = A M⁻¹ Aᵀ, ``numpy.linalg.solve`` /
``eigvalsh``, and hand-computed residuals.  Problems are small and well conditioned
(κ(M) <= 1e2, κ(A) <= 1e1), so the tolerances are a few hundred ε of the largest term.
"""

from __future__ import annotations

import sys
import warnings

import numpy as np
import pytest

import ukdyn
from ukdyn import InconsistentConstraintsError, MassMatrixError, ShapeError

uk = sys.modules["ukdyn.udwadia_kalaba"]  # the module (ukdyn.udwadia_kalaba is also the function's name)

RTOL = 5e-14  # relative to the largest entry; observed <= 5e-15 for these problems


def _problem(seed: int, n: int = 5, m: int = 3):
    rng = np.random.default_rng(seed)
    V = np.linalg.qr(rng.standard_normal((n, n)))[0]
    M = (V * np.linspace(1.0, 100.0, n)) @ V.T
    M = 0.5 * (M + M.T)
    U = np.linalg.qr(rng.standard_normal((n, m)))[0]
    A = (np.linalg.qr(rng.standard_normal((m, m)))[0] * np.linspace(1.0, 10.0, m)) @ U.T
    return M, rng.standard_normal(n), A, rng.standard_normal(m)


def _kkt(M, Q, A, b):
    """Minimum-norm least-squares solution of [[M, Aᵀ], [A, 0]] [q''; λ] = [Q; b], Eq. (19)."""
    n, m = M.shape[0], A.shape[0]
    S = np.block([[M, A.T], [A, np.zeros((m, m))]])
    z, *_ = np.linalg.lstsq(S, np.concatenate([Q, b]), rcond=None)
    return z[:n], z[n:]


def _close(x, y, rtol=RTOL):
    np.testing.assert_allclose(x, y, rtol=0, atol=rtol * max(1.0, float(np.max(np.abs(y)))))


# --------------------------------------------------------------------------- check_inputs
def test_check_inputs_names_the_quantity_that_is_wrong():
    M, A, b = np.eye(3), np.zeros((1, 3)), np.zeros(1)
    with pytest.raises(ShapeError, match=r"force vector Q must have shape \(3,\) to match M"):
        uk.check_inputs(M, np.ones(2), A, b)
    with pytest.raises(ShapeError, match=r"force vector Q must have shape \(3,\)"):
        ukdyn.udwadia_kalaba(M, np.ones(2), A, b)  # it used to blame M
    with pytest.raises(ShapeError, match=r"mass matrix M must have shape \(2, 2\) to match Q"):
        uk.check_inputs(M, np.ones(2), np.zeros((1, 2)), b)  # Q and A agree: M is the odd one
    with pytest.raises(ShapeError, match="mass matrix M must be square"):
        uk.check_inputs(np.ones((3, 2)), np.ones(3), A, b)
    with pytest.raises(ShapeError, match="constraint matrix A"):
        uk.check_inputs(M, np.ones(3), np.zeros((1, 2)), b)
    with pytest.raises(ShapeError, match="constraint vector b"):
        uk.check_inputs(M, np.ones(3), A, np.zeros(2))


def test_check_inputs_makes_an_empty_constraint_set_of_shape_0_by_n():
    M, Q, A, b = uk.check_inputs([[2, 0], [0, 3]], [1, 2], [], [])
    assert M.dtype == Q.dtype == A.dtype == b.dtype == np.float64
    assert A.shape == (0, 2) and b.shape == (0,)


# --------------------------------------------------------------------------- factor_mass
def test_factor_mass_reproduces_M_and_returns_none_when_singular():
    M, *_ = _problem(1)
    L = uk.factor_mass(M, 1e-10)
    assert L is not None and np.allclose(np.triu(L, 1), 0.0)
    _close(L @ L.T, M)
    v = np.array([1.0, -1.0, 0.0])
    assert uk.factor_mass(np.outer(v, v) + np.diag([0.0, 0.0, 1.0]), 1e-10) is None  # rank 2, PSD


@pytest.mark.parametrize("M, match", [
    (np.array([[2.0, 0.3], [0.0, 1.0]]), "not symmetric"),
    (np.diag([1.0, -1.0]), "indefinite"),
])
def test_factor_mass_refuses_what_no_kinetic_energy_gives(M, match):
    with pytest.raises(MassMatrixError, match=match):
        uk.factor_mass(M, 1e-10)


# --------------------------------------------------------------------------- augment_singular_mass
def test_augmented_mass_is_definite_and_keeps_the_kkt_solution():
    """M̃ = M + α AᵀA, Q̃ = Q + α Aᵀb: the saddle point of Eq. (19) is unchanged (Eq. (28))."""
    _, Q, A, b = _problem(2, n=4, m=2)
    M = np.diag([3.0, 2.0, 0.0, 0.0])  # massless directions fixed by A (rank C = 4)
    Mt, Qt = uk.augment_singular_mass(M, Q, A, b)
    assert np.linalg.eigvalsh(Mt)[0] > 1e-8 * np.linalg.eigvalsh(Mt)[-1]
    qdd, lam = _kkt(M, Q, A, b)
    qdd_t, lam_t = _kkt(Mt, Qt, A, b)
    _close(qdd_t, qdd, 1e-13)  # two lstsq solves; observed 2e-15
    _close(lam_t, lam, 1e-13)


def test_augmentation_refuses_a_rank_deficient_C():
    with pytest.raises(MassMatrixError, match=r"rank 2 < n = 3"):
        uk.augment_singular_mass(np.diag([1.0, 0.0, 0.0]), np.ones(3), np.array([[0.0, 1.0, 0.0]]), np.zeros(1))


# --------------------------------------------------------------------------- scaled_constraint_matrix
@pytest.mark.parametrize("equilibrate", [False, True])
def test_scaled_constraint_matrix_gives_K_without_inverting_M(equilibrate):
    M, _, A, _ = _problem(3)
    L = np.linalg.cholesky(M)
    G, d = uk.scaled_constraint_matrix(L, A, equilibrate=equilibrate)
    K = A @ np.linalg.solve(M, A.T)  # Eq. (25), formed directly
    if equilibrate:
        assert d is not None
        _close(np.linalg.norm(G, axis=1), np.ones(A.shape[0]))
        _close((G @ G.T) / np.outer(d, d), K)
    else:
        assert d is None
        _close(G @ G.T, K)


# --------------------------------------------------------------------------- kinetic_pseudoinverse
def test_pseudoinverse_of_full_rank_K_equals_numpy_pinv_and_skips_the_svd():
    M, _, A, _ = _problem(4)
    G, _ = uk.scaled_constraint_matrix(np.linalg.cholesky(M), A)
    K, F, rank, sv = uk.kinetic_pseudoinverse(G, 1e-14)
    assert rank == A.shape[0] and sv is None  # the certified Cholesky path
    _close(F, np.linalg.pinv(A @ np.linalg.solve(M, A.T)), 5e-12)  # κ(K) ~ 1e4; observed 3e-13


@pytest.mark.parametrize("n, rows", [(5, [0, 1, 2, 0]), (3, [0, 1, 2, 2, 1])])  # redundant; n_c > n
def test_pseudoinverse_of_rank_deficient_K_equals_numpy_pinv(n, rows):
    M, _, A0, _ = _problem(5, n=n, m=3)
    A = A0[rows] * np.arange(1.0, len(rows) + 1)[:, None]  # dependent, differently scaled rows
    G, _ = uk.scaled_constraint_matrix(np.linalg.cholesky(M), A)
    rtol = 1e-10
    K, F, rank, sv = uk.kinetic_pseudoinverse(G, rtol)
    Kd = A @ np.linalg.solve(M, A.T)
    assert rank == 3 == np.linalg.matrix_rank(Kd, tol=rtol * np.linalg.norm(Kd, 2)) and sv is not None
    _close(sv[:3], np.linalg.eigvalsh(Kd)[::-1][:3], 1e-13)  # observed 5e-15
    _close(F, np.linalg.pinv(Kd, rcond=rtol, hermitian=True), 1e-10)  # pinv of the rounded K; observed 7e-12


# --------------------------------------------------------------------------- constraint_forces
@pytest.mark.parametrize("equilibrate", [False, True])
def test_constraint_forces_equal_the_kkt_solution(equilibrate):
    M, Q, A, b = _problem(6)
    L = np.linalg.cholesky(M)
    a_b = np.linalg.solve(M, Q)  # Eq. (23)
    e = b - A @ a_b  # Eq. (24)
    G, d = uk.scaled_constraint_matrix(L, A, equilibrate=equilibrate)
    F = np.linalg.pinv(G @ G.T)
    lam, Qc, a_c, qdd = uk.constraint_forces(L, A, a_b, e, F, d)
    qdd_ref, lam_ref = _kkt(M, Q, A, b)
    _close(qdd, qdd_ref, 2e-12)  # the KKT lstsq is the less accurate side; observed 1.2e-13
    _close(lam, lam_ref, 2e-12)
    _close(Qc, -A.T @ lam_ref, 2e-12)  # Eq. (21)
    _close(a_c, np.linalg.solve(M, Qc))  # Eq. (27)


# --------------------------------------------------------------------------- check_consistency
def test_check_consistency_on_a_hand_computed_conflict():
    """q1'' = 0 and q1'' = 1: at q'' = (0.5, 0) the residual is ||(0.5, -0.5)|| = √0.5."""
    A, b = np.array([[1.0, 0.0], [1.0, 0.0]]), np.array([0.0, 1.0])
    qdd, a_b = np.array([0.5, 0.0]), np.zeros(2)
    with pytest.raises(InconsistentConstraintsError, match=r"7\.071e-01.*rank\(K\) = 1 of n_c = 2"):
        uk.check_consistency(A, qdd, b, a_b, 1)
    with pytest.warns(RuntimeWarning, match="inconsistent"):
        r = uk.check_consistency(A, qdd, b, a_b, 1, on_inconsistent="warn")
    assert r == np.sqrt(0.5)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert uk.check_consistency(A, qdd, b, a_b, 1, on_inconsistent="ignore") == np.sqrt(0.5)
        assert uk.check_consistency(A, qdd, b, a_b, 2) == np.sqrt(0.5)  # full rank: rounding, never a verdict


def test_the_solve_warns_at_its_caller():
    A, b = np.array([[1.0, 0.0], [1.0, 0.0]]), np.array([0.0, 1.0])
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        ukdyn.udwadia_kalaba(np.eye(2), np.zeros(2), A, b, on_inconsistent="warn")
    assert len(w) == 1 and w[0].filename == __file__
