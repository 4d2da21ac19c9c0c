"""Reference test: the pendulum in Cartesian coordinates (x, y; x² + y² - l² = 0) simulated by
ukdyn.simulate (Udwadia–Kalaba + RK4) against θ'' = -(g/l) sin θ integrated by scipy's
solve_ivp at tight tolerance."""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp
from scipy.integrate import solve_ivp

import ukdyn

G, L, MASS = 9.81, 0.8, 1.7
TH0, W0 = 1.1, -0.4
T, DT = 2.0, 2e-3


@pytest.fixture(scope="module")
def pendulum():
    c = ukdyn.coordinates("x y")
    x, y = c.q
    m, g, l = sp.symbols("m g l", positive=True)
    return ukdyn.MechanicalSystem(
        coords=c, mass_matrix=m * sp.eye(2), forces=sp.Matrix([0, -m * g]),
        parameters={"m": MASS, "g": G, "l": L},
        constraints=(ukdyn.HolonomicConstraint(x**2 + y**2 - l**2, name="rod"),), name="pendulum")


def _cartesian(th, w):
    q = L * np.stack([np.sin(th), -np.cos(th)], axis=-1)
    qd = L * w[..., None] * np.stack([np.cos(th), np.sin(th)], axis=-1)
    return q, qd


@pytest.fixture(scope="module")
def runs(pendulum):
    q0, qd0 = _cartesian(np.array(TH0), np.array(W0))
    res = ukdyn.simulate(pendulum, q0, qd0, t_final=T, dt=DT)
    ref = solve_ivp(lambda t, z: [z[1], -(G / L) * np.sin(z[0])], (0.0, T), [TH0, W0],
                    method="DOP853", t_eval=res.t, rtol=1e-13, atol=1e-13)
    assert ref.success
    return res, ref


def test_trajectory_matches_angle_form(runs):
    res, ref = runs
    assert res.success and res.q.shape == (res.t.size, 2)
    q_ref, qd_ref = _cartesian(ref.y[0], ref.y[1])
    # RK4 with dt = 2e-3 on this problem has a global error ~1e-10; the drift of f is of the same order
    np.testing.assert_allclose(res.q, q_ref, rtol=0, atol=1e-8)
    np.testing.assert_allclose(res.qd, qd_ref, rtol=0, atol=1e-7)
    th = np.arctan2(res.q[:, 0], -res.q[:, 1])
    np.testing.assert_allclose(th, ref.y[0], rtol=0, atol=1e-8)


def test_rod_tension_matches_angle_form(runs):
    """Q_c is the rod force: along -q, magnitude m (g cos θ + l θ'²)."""
    res, ref = runs
    th, w = ref.y
    tension = MASS * (G * np.cos(th) + L * w**2)
    radial = -res.q / np.linalg.norm(res.q, axis=1)[:, None]
    np.testing.assert_allclose(res.Qc, tension[:, None] * radial, rtol=0, atol=1e-7)
    # and q'' is consistent: m q'' = Q + Q_c
    np.testing.assert_allclose(MASS * res.qdd, np.array([0.0, -MASS * G]) + res.Qc, atol=1e-12)


def test_energy_is_conserved_within_rk4_error(runs, pendulum):
    res, _ = runs
    E = 0.5 * MASS * np.sum(res.qd**2, axis=1) + MASS * G * res.q[:, 1]
    scale = MASS * G * L
    drift = np.max(np.abs(E - E[0])) / scale
    assert drift < 1e-8  # observed 2.0e-9: local error ~dt⁵ per step, 1000 steps
    # halving dt divides the energy error by ~2⁴ (so it is truncation error, not a bias)
    q0, qd0 = _cartesian(np.array(TH0), np.array(W0))
    coarse = ukdyn.simulate(pendulum, q0, qd0, t_final=0.4, dt=4 * DT)
    fine = ukdyn.simulate(pendulum, q0, qd0, t_final=0.4, dt=2 * DT)

    def e_err(r):
        e = 0.5 * MASS * np.sum(r.qd**2, axis=1) + MASS * G * r.q[:, 1]
        return np.max(np.abs(e - e[0]))

    ratio = e_err(coarse) / e_err(fine)
    assert 8.0 < ratio < 40.0, ratio


def test_constraint_drift_is_reported(runs):
    res, _ = runs
    f = np.sum(res.q**2, axis=1) - L**2
    fdot = 2 * np.sum(res.q * res.qd, axis=1)
    assert res.residual_f.shape == (res.t.size, 1)
    np.testing.assert_allclose(res.residual_f[:, 0], f, rtol=0, atol=1e-15)
    np.testing.assert_allclose(res.residual_g[:, 0], fdot, rtol=0, atol=1e-14)
    assert res.residual_f[0, 0] == pytest.approx(0.0, abs=1e-15)
    # RK4 does not preserve the quadratic invariant exactly: a small drift is visible and bounded
    assert 0.0 < np.max(np.abs(res.residual_f)) < 1e-8  # observed 2.2e-9
    assert np.max(res.residual_acc) < 1e-12
