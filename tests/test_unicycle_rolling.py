"""The unicycle's pure rolling (Sect. 3.3): Q_r of Eq. (51), and q'' against an independent
derivation with sympy.physics.mechanics.KanesMethod (nonholonomic speed constraint)."""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp
import sympy.physics.mechanics as me

import ukdyn
from ukdyn.robots import TABLE1, unicycle


@pytest.fixture(scope="module")
def system():
    return unicycle()


@pytest.fixture(scope="module")
def symbols(system):
    c = system.coords
    return c, {s.name: s for s in system.parameters}


def _eq51(c, p):
    x, y, th = c.q
    xd, yd, thd = c.qd
    m = p["m"]
    w = sp.cos(th) * xd + sp.sin(th) * yd
    return sp.Matrix([-m * sp.sin(th) * thd * w, m * sp.cos(th) * thd * w, 0])  # Eq. (51)


def test_on_manifold_constraint_force_is_eq_51(system, symbols):
    c, p = symbols
    Qr = system.constraint_force(on_manifold=True)
    diff = (Qr - _eq51(c, p)).applyfunc(lambda e: sp.simplify(sp.expand_trig(e)))
    assert diff == sp.zeros(3, 1)


def test_raw_constraint_force_differs_by_a_multiple_of_g_r(system, symbols):
    c, p = symbols
    x, y, th = c.q
    xd, yd, thd = c.qd
    v = sp.Symbol("v", real=True)
    raw = system.constraint_force(on_manifold=False)
    d = (raw - _eq51(c, p)).applyfunc(sp.simplify)
    assert d != sp.zeros(3, 1)  # the damping part of e does not vanish off the manifold
    on = {xd: v * sp.cos(th), yd: v * sp.sin(th)}  # g_r = 0
    assert d.xreplace(on).applyfunc(sp.simplify) == sp.zeros(3, 1)
    # the difference is c(q) · g_r with c free of velocities: here σ [sin θ, -cos θ, 0]ᵀ g_r
    g_r = -sp.sin(th) * xd + sp.cos(th) * yd
    coeff = sp.Matrix([-p["sigma"] * sp.sin(th), p["sigma"] * sp.cos(th), 0])
    assert (d - coeff * g_r).applyfunc(lambda e: sp.simplify(sp.expand_trig(e))) == sp.zeros(3, 1)


def test_index_one_rolling_is_eq_50(system, symbols):
    c, _ = symbols
    x, y, th = c.q
    xd, yd, thd = c.qd
    form = system.index_one
    assert form.A == sp.Matrix([[-sp.sin(th), sp.cos(th), 0]])
    assert sp.simplify(form.b[0] - (sp.cos(th) * thd * xd + sp.sin(th) * thd * yd)) == 0


@pytest.fixture(scope="module")
def kane_qdd():
    """q'' of the rolling unicycle with wheel torques, by Kane's method (independent of ukdyn)."""
    x, y, th = me.dynamicsymbols("x y th")
    u1, u2, u3 = me.dynamicsymbols("u1 u2 u3")
    m, Izz, sig, L, R, T1, T2 = sp.symbols("m I_zz sigma L R T1 T2", real=True)
    N = me.ReferenceFrame("N")
    B = N.orientnew("B", "Axis", [th, N.z])
    B.set_ang_vel(N, u3 * N.z)
    O = me.Point("O")
    O.set_vel(N, 0)
    G = O.locatenew("G", x * N.x + y * N.y)
    G.set_vel(N, u1 * N.x + u2 * N.y)
    body = me.RigidBody("chassis", G, B, m, (me.inertia(B, 0, 0, Izz), G))
    kane = me.KanesMethod(N, q_ind=[x, y, th], u_ind=[u1, u3], u_dependent=[u2],
                          kd_eqs=[x.diff() - u1, y.diff() - u2, th.diff() - u3],
                          velocity_constraints=[-sp.sin(th) * u1 + sp.cos(th) * u2])  # Eq. (47)
    loads = [(G, -sig * u1 * N.x - sig * u2 * N.y + (T1 + T2) / R * B.x),  # wheel traction
             (B, L * (T1 - T2) / R * N.z)]                                    # wheel moment
    kane.kanes_equations([body], loads)
    f = sp.lambdify([x, y, th, u1, u2, u3, T1, T2, m, Izz, sig, L, R],
                    [kane.mass_matrix_full, kane.forcing_full], modules="numpy")
    order = [list(kane.u).index(s) for s in (u1, u2, u3)]

    def qdd(q, qd, torques):
        MM, FF = f(*q, *qd, *torques, *(TABLE1[k] for k in ("m", "I_zz", "sigma", "L", "R")))
        z = np.linalg.solve(np.asarray(MM, float), np.asarray(FF, float).ravel())
        return z[3:][order]

    return qdd


def test_qdd_matches_kanes_method_on_the_manifold(system, kane_qdd):
    rng = np.random.default_rng(42)
    for _ in range(10):
        th = rng.uniform(-1.3, 1.3) + rng.choice([0.0, np.pi])  # cos θ ≠ 0: y' is the dependent speed
        v, w = rng.normal(0, 2), rng.normal(0, 3)
        q = np.array([rng.normal(), rng.normal(), th])
        qd = np.array([v * np.cos(th), v * np.sin(th), w])
        u = rng.normal(0, 0.5, 2)
        r = ukdyn.forward_dynamics(system, 0.0, q, qd, u=u)
        ref = kane_qdd(q, qd, u)
        assert np.linalg.norm(r.qdd - ref) <= 1e-10 * np.linalg.norm(ref)
        assert abs(ref[2]) > 1e-3  # the torques turn the robot: the θ'' check is not trivial
        # the closed form of Eq. (51) gives the same acceleration on the manifold
        m = TABLE1["m"]
        Q51 = m * w * v * np.array([-np.sin(th), np.cos(th), 0.0])
        np.testing.assert_allclose(r.Qc, Q51, rtol=1e-10, atol=1e-12)


def test_eliminated_rolling_simulation_keeps_the_constraint(system):
    """The ODE form M q'' = Q_σ + Q_r of Sect. 3.3 drifts only at the RK4 error level."""
    ode = system.eliminate_constraints(on_manifold=True)
    th0, v0 = 0.3, 0.5
    res = ukdyn.simulate(ode, [0.0, 0.0, th0], [v0 * np.cos(th0), v0 * np.sin(th0), 0.8], t_final=1.0, dt=0.01)
    assert res.residual_g.shape == (101, 1)
    assert np.max(np.abs(res.residual_g)) < 1e-8
    np.testing.assert_allclose(res.qdd, [ukdyn.forward_dynamics(system, 0.0, q, qd).qdd
                                         for q, qd in zip(res.q, res.qd)], atol=1e-8)
