"""RK4 as a checked Butcher tableau, Eqs. (93)–(95), and its measured order."""

from __future__ import annotations

import numpy as np
import pytest

from ukdyn import RK4, ButcherTableau, integrate_fixed_step, rk_step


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
