"""Cart-pole: forward dynamics vs LagrangesMethod, UEP inverse dynamics vs the
minimal-coordinate inverse, tracking, and detection of an unrealizable motion."""

import numpy as np
import pytest
import sympy as sp
from sympy.physics import mechanics as me

import ukdyn
from ukdyn.systems import cartpole as cp
from ukdyn.feasibility import check_feasibility, simulate_tracking

RTOL = 1e-10


def _lagrange(p):
    x, th = me.dynamicsymbols("x th")
    xd, thd = me.dynamicsymbols("x th", 1)
    F = sp.Symbol("F")
    N = me.ReferenceFrame("N")
    O = me.Point("O")
    O.set_vel(N, 0)
    C = O.locatenew("C", x * N.x)
    C.set_vel(N, xd * N.x)
    P = C.locatenew("P", p["l"] * (sp.sin(th) * N.x - sp.cos(th) * N.y))
    P.set_vel(N, P.pos_from(O).dt(N))
    cart = me.Particle("cart", C, p["m_c"])
    bob = me.Particle("bob", P, p["m"])
    L = me.Lagrangian(N, cart, bob)
    forces = [(C, F * N.x), (P, -p["m"] * p["g"] * N.y)]
    lm = me.LagrangesMethod(L, [x, th], forcelist=forces, frame=N)
    lm.form_lagranges_equations()
    a, b, c, d = sp.symbols("a b c d")
    rep = {xd: c, thd: d, x: a, th: b}
    Mm = sp.lambdify((a, b), lm.mass_matrix.subs(rep))
    Fm = sp.lambdify((a, b, c, d, F), lm.forcing.subs(rep))
    return (lambda q: np.array(Mm(*q), float)), (lambda q, v, u: np.array(Fm(*q, *v, u), float).ravel())


def test_forward_dynamics_matches_lagranges_method():
    s = cp.cartpole()
    Mf, Ff = _lagrange(cp.DEFAULTS)
    rng = np.random.default_rng(3)
    for _ in range(20):
        q, v, u = rng.uniform(-3, 3, 2), rng.uniform(-3, 3, 2), rng.uniform(-5, 5)
        ref = np.linalg.solve(Mf(q), Ff(q, v, u))
        res = ukdyn.forward_dynamics(s, 0.0, q, v, u=[u])
        np.testing.assert_allclose(res.qdd, ref, rtol=0, atol=RTOL * np.linalg.norm(ref))


def test_uep_cart_force_matches_minimal_inverse_dynamics():
    law = cp.pole_tracking()
    Mf, Ff = _lagrange(cp.DEFAULTS)
    rng = np.random.default_rng(4)
    for _ in range(20):
        q = np.array([rng.uniform(-1, 1), rng.uniform(-1.2, 1.2)])  # away from cos θ = 0
        v = rng.uniform(-2, 2, 2)
        thdd = rng.uniform(-5, 5)
        ref = lambda t: {"theta_d": [q[1], v[1], thdd]}
        Qt, u = law.control(0.0, q, v, ref)
        # independent: pole row (unactuated) gives x'', cart row gives F
        M, F0 = Mf(q), Ff(q, v, 0.0)
        xdd = (F0[1] - M[1, 1] * thdd) / M[1, 0]
        F = M[0] @ np.array([xdd, thdd]) - F0[0]
        assert abs(u[0] - F) <= RTOL * max(1.0, abs(F))
        res = ukdyn.forward_dynamics(law.system, 0.0, q, v, u=u)
        np.testing.assert_allclose(res.qdd, [xdd, thdd], rtol=0, atol=RTOL * np.hypot(xdd, thdd))


def test_tracking_follows_theta_d():
    d = cp.demo()
    r = simulate_tracking(d.notes["law"], d.reference, d.q0, d.qd0, t_final=2.0, dt=0.01)
    th_d = np.array([d.reference(t)["theta_d"][0] for t in r.t])
    assert np.max(np.abs(r.q[:, 1] - th_d)) <= 1e-8  # feedforward: RK4 error only (measured 2e-9)
    assert r.u.shape == (r.t.size, 1) and np.max(np.abs(r.u)) > 0.1


def test_overprescribed_motion_is_reported_not_simulated():
    with pytest.raises(ukdyn.UnrealizableTrajectoryError):
        cp.cart_and_pole_tracking()  # rejected before any force is computed
    ref = cp.swing_reference(x_amplitude=0.2)
    rep = cp.cart_and_pole_report(ref, np.linspace(0.0, 2.0, 21))
    assert not rep.feasible and rep.relative_residual.max() > 1e-2
    assert rep.rank[0] == 1 and rep.n_constraints == 2
    with pytest.raises(ukdyn.UnrealizableTrajectoryError, match="residual"):
        rep.raise_if_infeasible()


def test_motion_from_the_uep_law_is_realizable_when_fully_prescribed():
    d = cp.demo()
    r = ukdyn.simulate(d.system, d.q0, d.qd0, t_final=1.0, dt=0.01, controller=d.controller)
    from ukdyn.feasibility import prescribed_motion_report
    rep = prescribed_motion_report(d.system, r.t, r.q, r.qd, r.qdd)
    assert rep.feasible and rep.relative_residual.max() <= 1e-12


def test_pole_only_motion_is_feasible():
    d = cp.demo()
    rep = check_feasibility(d.notes["law"], d.reference, [0.0, 0.5], [d.q0, d.q0], [d.qd0, d.qd0])
    assert rep.feasible and np.all(rep.relative_residual <= 1e-12)
