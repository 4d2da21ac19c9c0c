"""RK4 as a checked Butcher tableau, Eqs. (93)–(95), and its measured order."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.linalg import expm

from ukdyn import RK4, ButcherTableau, integrate_fixed_step, rk_step
from ukdyn.integrators import rk4_step


def test_rk4_tableau_invariants_and_order_conditions():
    c, a, b = RK4.c, RK4.a, RK4.b
    assert RK4.stages == 4 and RK4.order == 4
    assert b.sum() == pytest.approx(1.0, abs=1e-15)
    np.testing.assert_allclose(a.sum(axis=1), c, atol=1e-15)
    assert np.all(np.triu(a) == 0)
    # the eight order conditions up to order 4 (Butcher trees)
    conds = [
        (b @ np.ones(4), 1.0),
        (b @ c, 1 / 2),
        (b @ c**2, 1 / 3), (b @ a @ c, 1 / 6),
        (b @ c**3, 1 / 4), (b @ (c * (a @ c)), 1 / 8), (b @ a @ c**2, 1 / 12), (b @ a @ a @ c, 1 / 24),
    ]
    for value, expected in conds:
        assert value == pytest.approx(expected, abs=1e-15)
    with pytest.raises(ValueError):
        RK4.b[0] = 0.5  # coefficients are read-only data


@pytest.mark.parametrize("kw, match", [
    (dict(c=[0.0, 0.5], a=[[0, 0], [0.5, 0]], b=[0.5, 0.6]), "sum of b"),
    (dict(c=[0.0, 0.4], a=[[0, 0], [0.5, 0]], b=[0.5, 0.5]), "row sums"),
    (dict(c=[0.5, 0.5], a=[[0.5, 0], [0.5, 0]], b=[0.5, 0.5]), "strictly lower"),
    (dict(c=[0.0], a=[[0, 0], [0.5, 0]], b=[0.5, 0.5]), "shapes"),
])
def test_bad_tableau_is_rejected(kw, match):
    with pytest.raises(ValueError, match=match):
        ButcherTableau(order=2, **kw)


def _problem():
    """A smooth non-autonomous test problem with a known solution.

    y1' = y2, y2' = -y1 (harmonic) and y3' = -2 t y3 (Gaussian): y = [sin t, cos t, exp(-t²)].
    """
    def f(t, y):
        return np.array([y[1], -y[0], -2.0 * t * y[2]])

    def exact(t):
        return np.array([np.sin(t), np.cos(t), np.exp(-t * t)])

    return f, exact


def test_rk4_converges_with_order_four():
    f, exact = _problem()
    T = 2.0
    dts = T / np.array([20, 40, 80, 160, 320])  # asymptotic range, errors 7e-6 .. 8e-11
    errs = []
    for dt in dts:
        n = int(round(T / dt))
        t, Y = integrate_fixed_step(f, exact(0.0), t0=0.0, dt=dt, n_steps=n)
        assert t.shape == (n + 1,) and Y.shape == (n + 1, 3)
        assert t[-1] == pytest.approx(T)
        errs.append(np.max(np.abs(Y[-1] - exact(T))))
    slope = np.polyfit(np.log(dts), np.log(errs), 1)[0]
    assert abs(slope - 4.0) <= 0.15, (slope, errs)


def test_a_first_order_tableau_measures_order_one():
    """The same measurement distinguishes methods: forward Euler gives slope 1."""
    euler = ButcherTableau(c=[0.0], a=[[0.0]], b=[1.0], order=1, name="euler")
    f, exact = _problem()
    errs, dts = [], 1.0 / np.array([50, 100, 200])
    for dt in dts:
        _, Y = integrate_fixed_step(f, exact(0.0), t0=0.0, dt=dt, n_steps=int(round(1 / dt)), tableau=euler)
        errs.append(np.max(np.abs(Y[-1] - exact(1.0))))
    slope = np.polyfit(np.log(dts), np.log(errs), 1)[0]
    assert abs(slope - 1.0) <= 0.1


def test_rk_step_equals_hand_written_rk4():
    f, exact = _problem()
    t, z, h = 0.3, np.array([0.2, -0.7, 1.1]), 0.05
    k1 = f(t, z)
    k2 = f(t + h / 2, z + h / 2 * k1)
    k3 = f(t + h / 2, z + h / 2 * k2)
    k4 = f(t + h, z + h * k3)
    np.testing.assert_allclose(rk_step(f, t, z, h), z + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4), rtol=1e-15)


def test_progress_is_reported():
    calls = []
    integrate_fixed_step(lambda t, y: -y, np.ones(1), t0=0.0, dt=0.01, n_steps=250,
                         progress=lambda i, n: calls.append((i, n)))
    assert calls[-1] == (250, 250) and len(calls) == 125


# ---------------------------------------------------------------- rk4_step (the closed loops' RK4)
A_LIN = np.array([[0.0, 1.0], [-4.0, -0.4]])  # damped oscillator z' = A z, z(t) = e^{A t} z0


def test_rk4_step_on_a_linear_ode_is_the_quartic_taylor_polynomial():
    """For z' = A z one RK4 step is exactly z + hA z + (hA)²z/2 + (hA)³z/6 + (hA)⁴z/24 (Eq. (94))."""
    z0, h = np.array([1.0, -0.3]), 0.02
    hA = h * A_LIN
    taylor = sum(np.linalg.matrix_power(hA, k) / math.factorial(k) for k in range(5)) @ z0
    z1, stages = rk4_step(lambda s, t, z: A_LIN @ z, 0.0, z0, h)
    np.testing.assert_allclose(z1, taylor, rtol=1e-15, atol=1e-15)  # measured 6e-17: rounding
    # and it differs from the exact flow by the first omitted term, (hA)⁵ z0 / 120 ~ 1e-9, up to the
    # O(h⁶) term (measured 1.0e-2 relative at h = 0.02)
    lead = np.linalg.matrix_power(hA, 5) @ z0 / 120
    np.testing.assert_allclose(expm(hA) @ z0 - z1, lead, rtol=0.02)
    assert len(stages) == 4 and stages[0] is z0


def test_rk4_step_global_error_has_order_four():
    """Against e^{A T} z0 (scipy expm): the error falls as Δt⁴ (errors 3.4e-5 .. 8.6e-9, slope 3.99)."""
    z0, T = np.array([1.0, -0.3]), 2.0
    exact = expm(A_LIN * T) @ z0
    ns = np.array([20, 40, 80, 160])
    errs = []
    for n in ns:
        h, z = T / n, z0
        for i in range(n):
            z = rk4_step(lambda s, t, y: A_LIN @ y, i * h, z, h)[0]
        errs.append(np.max(np.abs(z - exact)))
    slope = -np.polyfit(np.log(ns), np.log(errs), 1)[0]
    assert abs(slope - 4.0) <= 0.05, (slope, errs)


def test_rk4_step_is_the_textbook_arithmetic_with_stage_indices():
    """Bit for bit the hand-written z + h/6 (k1 + 2k2 + 2k3 + k4); f sees stages 0..3 at t, t+h/2, t+h/2, t+h."""
    f, _ = _problem()
    t, z, h = 0.3, np.array([0.2, -0.7, 1.1]), 0.05
    seen = []

    def g(s, tt, zz):
        seen.append((s, tt))
        return f(tt, zz) + s  # a per-stage input, as a sampled controller holds one

    k1 = f(t, z)
    k2 = f(t + 0.5 * h, z + 0.5 * h * k1) + 1
    k3 = f(t + 0.5 * h, z + 0.5 * h * k2) + 2
    k4 = f(t + h, z + h * k3) + 3
    z1, (s1, s2, s3, s4) = rk4_step(g, t, z, h)
    np.testing.assert_array_equal(z1, z + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4))
    np.testing.assert_array_equal(s4, z + h * k3)
    assert seen == [(0, t), (1, t + 0.5 * h), (2, t + 0.5 * h), (3, t + h)]
    # the tableau step is the same method: equal to rounding, not bit for bit
    np.testing.assert_allclose(rk_step(f, t, z, h), rk4_step(lambda s, tt, zz: f(tt, zz), t, z, h)[0], rtol=1e-15)
