"""Simple and double pendulum in Cartesian coordinates vs a minimal-coordinate
model from sympy.physics.mechanics.LagrangesMethod; energy, work of the rod
forces, drift with and without stabilization."""

import numpy as np
import pytest
import sympy as sp
from sympy.physics import mechanics as me

import ukdyn
from ukdyn.systems import pendulum as pd
from ukdyn.stabilization import baumgarte_system, drift, project, simulate_projected

RTOL = 1e-10  # relative agreement of q'' and Q_c with the independent derivation


def _double_minimal(p):
    """θ'' of the double pendulum in absolute rod angles, by LagrangesMethod."""
    th1, th2 = me.dynamicsymbols("th1 th2")
    w1, w2 = me.dynamicsymbols("th1 th2", 1)
    m1, m2, l1, l2, g = sp.symbols("m1 m2 l1 l2 g")
    x1, y1 = l1 * sp.sin(th1), -l1 * sp.cos(th1)
    x2, y2 = x1 + l2 * sp.sin(th2), y1 - l2 * sp.cos(th2)
    t = me.dynamicsymbols._t
    T = (m1 * (x1.diff(t) ** 2 + y1.diff(t) ** 2) + m2 * (x2.diff(t) ** 2 + y2.diff(t) ** 2)) / 2
    V = g * (m1 * y1 + m2 * y2)
    lm = me.LagrangesMethod(T - V, [th1, th2])
    lm.form_lagranges_equations()
    subs = {m1: p["m1"], m2: p["m2"], l1: p["l1"], l2: p["l2"], g: p["g"]}
    a, b, c, d = sp.symbols("a b c d")
    rep = {w1: c, w2: d, th1: a, th2: b}
    Mm = sp.lambdify((a, b, c, d), lm.mass_matrix.subs(subs).subs(rep))
    Fm = sp.lambdify((a, b, c, d), lm.forcing.subs(subs).subs(rep))
    return lambda th, om: np.linalg.solve(np.array(Mm(*th, *om), float), np.array(Fm(*th, *om), float).ravel())


def test_simple_pendulum_matches_analytic_tension():
    s = pd.simple_pendulum()
    m, l, g = 1.0, 1.0, 9.81
    rng = np.random.default_rng(1)
    for _ in range(20):
        th, om = rng.uniform(-np.pi, np.pi), rng.uniform(-3, 3)
        q, qd = pd.simple_pendulum_state(s, th, om)
        res = ukdyn.forward_dynamics(s, 0.0, q, qd)
        thdd = -g / l * np.sin(th)  # minimal model
        qdd = l * thdd * np.array([np.cos(th), np.sin(th)]) + l * om**2 * np.array([-np.sin(th), np.cos(th)])
        T = m * (l * om**2 + g * np.cos(th))  # rod tension
        Qc = -T * q / l
        np.testing.assert_allclose(res.qdd, qdd, rtol=RTOL, atol=RTOL * np.linalg.norm(qdd))
        np.testing.assert_allclose(res.Qc, Qc, rtol=RTOL, atol=RTOL * np.linalg.norm(Qc))
        assert abs(res.Qc @ qd) <= 1e-12 * np.linalg.norm(res.Qc) * np.linalg.norm(qd) + 1e-14  # no work


def test_double_pendulum_matches_lagranges_method():
    s = pd.double_pendulum()
    p = pd.DOUBLE_DEFAULTS
    thdd_of = _double_minimal(p)
    rng = np.random.default_rng(2)
    M = np.diag([p["m1"], p["m1"], p["m2"], p["m2"]])
    Qb = np.array([0, -p["m1"] * p["g"], 0, -p["m2"] * p["g"]])
    for _ in range(20):
        th, om = rng.uniform(-np.pi, np.pi, 2), rng.uniform(-3, 3, 2)
        q, qd = pd.double_pendulum_state(s, th, om)
        a = thdd_of(th, om)
        l1, l2 = p["l1"], p["l2"]
        e = lambda k: np.array([np.cos(th[k]), np.sin(th[k])])
        nrm = lambda k: np.array([-np.sin(th[k]), np.cos(th[k])])
        a1 = l1 * (a[0] * e(0) + om[0] ** 2 * nrm(0))
        a2 = a1 + l2 * (a[1] * e(1) + om[1] ** 2 * nrm(1))
        qdd = np.concatenate([a1, a2])
        res = ukdyn.forward_dynamics(s, 0.0, q, qd)
        np.testing.assert_allclose(res.qdd, qdd, rtol=0, atol=RTOL * np.linalg.norm(qdd))
        Qc = M @ qdd - Qb
        np.testing.assert_allclose(res.Qc, Qc, rtol=0, atol=RTOL * np.linalg.norm(Qc))
        assert abs(res.Qc @ qd) <= 1e-12 * np.linalg.norm(res.Qc) * np.linalg.norm(qd)


@pytest.mark.parametrize("make", [pd.simple_demo, pd.double_demo])
def test_energy_conserved_and_drift_removed_by_projection(make):
    d = make()
    r = ukdyn.simulate(d.system, d.q0, d.qd0, t_final=1.0, dt=0.005)
    E = np.array([d.energy(t, q, v) for t, q, v in zip(r.t, r.q, r.qd)])
    # RK4 at dt = 5 ms: energy error ~ dt⁴; measured 1e-7 (simple), 1e-5 (double)
    assert np.ptp(E) <= 1e-4 * max(1.0, abs(E[0]))
    dr = drift(d.system, r)
    assert dr["f"].max() > 1e-12  # plain index-one integration drifts
    rp = simulate_projected(d.system, d.q0, d.qd0, t_final=1.0, dt=0.005)
    dp = drift(d.system, rp)
    assert dp["f"].max() <= 1e-8 and dp["g"].max() <= 1e-8
    assert dp["f"].max() < dr["f"].max()
    Ep = np.array([d.energy(t, q, v) for t, q, v in zip(rp.t, rp.q, rp.qd)])
    assert np.ptp(Ep) <= 1e-4 * max(1.0, abs(Ep[0]))


def test_baumgarte_reduces_drift():
    d = pd.simple_demo()
    r0 = ukdyn.simulate(d.system, d.q0, d.qd0, t_final=4.0, dt=0.01)
    rb = ukdyn.simulate(baumgarte_system(d.system, alpha=1.0), d.q0, d.qd0, t_final=4.0, dt=0.01)
    f0, fb = drift(d.system, r0)["f"][-1], drift(d.system, rb)["f"][-1]
    assert fb < 0.25 * f0  # measured ratio 0.105 (1.8e-7 vs 1.7e-6)


def test_project_lands_on_manifold_and_rejects_bad_alpha():
    s = pd.double_pendulum()
    q, qd = pd.double_pendulum_state(s, np.array([0.3, 1.0]), np.array([1.0, -2.0]))
    qp, vp = project(s, 0.0, q + 1e-3, qd + 1e-2)
    dr = drift(s, type("R", (), {"t": [0.0], "q": [qp], "qd": [vp]})())
    assert dr["f"][0] <= 1e-13 and dr["g"][0] <= 1e-13
    with pytest.raises(ukdyn.ConstraintError, match="alpha"):
        baumgarte_system(s, alpha=-1.0)


def test_bad_parameter_is_rejected():
    with pytest.raises(ukdyn.ParameterError, match="lenght"):
        pd.simple_pendulum({"m": 1.0, "lenght": 1.0, "g": 9.81})
