"""Underactuation Equivalence Principle, Eqs. (29)–(39), and input recovery, Eq. (84)."""

from __future__ import annotations

import re

import numpy as np
import pytest
import sympy as sp
from hypothesis import given
from hypothesis import strategies as st

import ukdyn
from ukdyn import (
    ModelError,
    UnrealizableTrajectoryError,
    input_null_space,
    input_null_space_numeric,
    recover_inputs,
    udwadia_kalaba,
    underactuation_constraint,
    underactuation_terms,
)
from ukdyn.robots import unicycle


def test_unicycle_null_space_is_eq_72_up_to_scaling():
    s = unicycle()
    th = s.coords.q[2]
    N = input_null_space(s.input_matrix)
    assert N.shape == (3, 1)
    n72 = sp.Matrix([-sp.tan(th), 1, 0])  # Eq. (72)
    # parallel: every 2x2 minor of [N, n72] vanishes, and N is not zero
    pair = sp.Matrix.hstack(N, n72)
    minors = [sp.simplify(pair[i, 0] * pair[j, 1] - pair[j, 0] * pair[i, 1]) for i in range(3) for j in range(i + 1, 3)]
    assert minors == [0, 0, 0]
    assert any(sp.simplify(e) != 0 for e in N)
    assert (N.T * s.input_matrix).applyfunc(sp.simplify) == sp.zeros(1, 2)  # Eq. (73)


@given(st.integers(2, 7), st.integers(0, 2**32 - 1), st.booleans())
def test_numeric_null_space_annihilates_B_u(n, seed, deficient):
    rng = np.random.default_rng(seed)
    n_u = int(rng.integers(1, n))
    B = rng.standard_normal((n, n_u))
    if deficient and n_u > 1:
        B[:, -1] = B[:, 0] * 2.0  # rank n_u - 1
    r = np.linalg.matrix_rank(B)
    N = input_null_space_numeric(B)
    assert N.shape == (n, n - r)  # m_u = n - rank(B_u)
    np.testing.assert_allclose(N.T @ B, 0.0, atol=1e-12 * np.linalg.norm(B))  # Eq. (31)
    np.testing.assert_allclose(N.T @ N, np.eye(n - r), atol=1e-12)


@given(st.integers(2, 7), st.integers(0, 2**32 - 1))
def test_uep_constraints_alone_give_zero_constraint_force(n, seed):
    """Eqs. (36)-(37): e = 0, λ = 0, Q_c = 0 and q'' = M⁻¹ Q_b."""
    rng = np.random.default_rng(seed)
    X = rng.standard_normal((n, n))
    M = X @ X.T + n * np.eye(n)
    Q = rng.standard_normal(n)
    B = rng.standard_normal((n, int(rng.integers(1, n))))
    A_h, b_h = underactuation_terms(M, Q, B)
    N = input_null_space_numeric(B)
    np.testing.assert_allclose(A_h, N.T @ M, rtol=1e-14)  # Eq. (35)
    r = udwadia_kalaba(M, Q, A_h, b_h)
    scale = np.linalg.norm(Q)
    assert np.linalg.norm(r.e) <= 1e-12 * np.linalg.norm(A_h) * np.linalg.norm(np.linalg.solve(M, Q))
    assert np.linalg.norm(r.Qc) <= 1e-12 * scale
    np.testing.assert_allclose(r.qdd, np.linalg.solve(M, Q), rtol=1e-11, atol=1e-14)
    # K = N_uᵀ M N_u, Eq. (38)
    np.testing.assert_allclose(r.K, N.T @ M @ N, rtol=1e-11, atol=1e-12)


def test_symbolic_uep_constraint_with_two_rows():
    """m_u = 2: N_uᵀ (M q'' - Q_b) as a 2-row acceleration constraint (Eqs. 33-35)."""
    c = ukdyn.coordinates("a b d e")
    a, b, d, e = c.q
    M = sp.Matrix([[2, 0, sp.cos(b), 0], [0, 1, 0, 0], [sp.cos(b), 0, 3, 0], [0, 0, 0, 1 + a**2]])
    Q = sp.Matrix([-c.qd[0], sp.sin(a), 0, -e])
    B = sp.Matrix([[1, 0], [0, 0], [0, 1], [0, 0]])  # coordinates b and e are unactuated
    h = underactuation_constraint(M, Q, B, c)
    form = h.index_one(c)
    N = input_null_space(B)
    assert N.shape == (4, 2)
    assert (form.A - N.T * M).applyfunc(sp.simplify) == sp.zeros(2, 4)
    assert (form.b - N.T * Q).applyfunc(sp.simplify) == sp.zeros(2, 1)
    # the UEP constraint's own force is zero (Eq. 37), numerically at a state
    vals = {a: 0.3, b: -0.7, d: 0.1, e: 1.2, **dict(zip(c.qd, [0.5, -0.2, 0.3, 0.9]))}
    Mn = np.array(M.evalf(subs=vals), float)
    Qn = np.array(Q.evalf(subs=vals), float).ravel()
    r = udwadia_kalaba(Mn, Qn, np.array(form.A.evalf(subs=vals), float), np.array(form.b.evalf(subs=vals), float).ravel())
    np.testing.assert_allclose(r.Qc, 0.0, atol=1e-14)


def test_given_null_space_is_checked():
    s = unicycle()
    th = s.coords.q[2]
    good = sp.Matrix([-sp.sin(th), sp.cos(th), 0])  # cos θ · Eq. (72): regular at θ = π/2
    h = underactuation_constraint(s.mass_matrix, s.forces, s.input_matrix, s.coords, null_space=good)
    assert h.size == 1
    with pytest.raises(ModelError, match="Eq. 31"):
        underactuation_constraint(s.mass_matrix, s.forces, s.input_matrix, s.coords,
                                  null_space=sp.Matrix([1, 0, 0]))


def test_recover_inputs_realizable():
    rng = np.random.default_rng(0)
    B = rng.standard_normal((4, 2))
    u = np.array([0.7, -1.3])
    rec = recover_inputs(B, B @ u)
    np.testing.assert_allclose(rec.u, u, rtol=1e-12)
    assert rec.residual < 1e-13 and rec.relative_residual < 1e-13
    assert recover_inputs(B, np.zeros(4)).relative_residual == 0.0


def test_recover_inputs_unrealizable_reports_residual():
    rng = np.random.default_rng(1)
    B = rng.standard_normal((4, 2))
    N = input_null_space_numeric(B)
    Q_t = B @ np.array([1.0, 2.0]) + 0.5 * N[:, 0]  # a component the actuators cannot produce
    with pytest.raises(UnrealizableTrajectoryError) as info:
        recover_inputs(B, Q_t)
    reported = float(re.search(r"\|\|B_u u - Q_t\|\| = ([0-9.e+-]+)", str(info.value)).group(1))
    assert reported == pytest.approx(0.5, rel=1e-3)  # distance of Q_t from range(B_u)
    assert isinstance(info.value, ValueError)
    with pytest.raises(ukdyn.ShapeError):
        recover_inputs(B, np.ones(3))
