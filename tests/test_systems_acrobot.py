"""Acrobot / pendubot: M and Q_b vs LagrangesMethod, UEP torque vs the
minimal-coordinate inverse, feasibility near M12 = 0."""

import numpy as np
import pytest
import sympy as sp
from sympy.physics import mechanics as me

import ukdyn
from ukdyn.systems import acrobot as ac
from ukdyn.feasibility import check_feasibility, simulate_tracking

RTOL = 1e-10
P = ac.DEFAULTS


def _lagrange():
    q1, q2 = me.dynamicsymbols("q1 q2")
    u1, u2 = me.dynamicsymbols("q1 q2", 1)
    N = me.ReferenceFrame("N")
    A = N.orientnew("A", "Axis", [q1, N.z])
    B = A.orientnew("B", "Axis", [q2, A.z])
    O = me.Point("O")
    O.set_vel(N, 0)
    G1 = O.locatenew("G1", -P["lc1"] * A.y)
    E = O.locatenew("E", -P["l1"] * A.y)
    G2 = E.locatenew("G2", -P["lc2"] * B.y)
    for pt in (G1, E, G2):
        pt.set_vel(N, pt.pos_from(O).dt(N))
    b1 = me.RigidBody("b1", G1, A, P["m1"], (me.inertia(A, 0, 0, P["I1"]), G1))
    b2 = me.RigidBody("b2", G2, B, P["m2"], (me.inertia(B, 0, 0, P["I2"]), G2))
    b1.potential_energy = P["m1"] * P["g"] * G1.pos_from(O).dot(N.y)
    b2.potential_energy = P["m2"] * P["g"] * G2.pos_from(O).dot(N.y)
    lm = me.LagrangesMethod(me.Lagrangian(N, b1, b2), [q1, q2], frame=N)
    lm.form_lagranges_equations()
    a, b, c, d = sp.symbols("a b c d")
    rep = {u1: c, u2: d, q1: a, q2: b}
    Mf = sp.lambdify((a, b), lm.mass_matrix.subs(rep))
    Ff = sp.lambdify((a, b, c, d), lm.forcing.subs(rep))
    return (lambda q: np.array(Mf(*q), float)), (lambda q, v: np.array(Ff(*q, *v), float).ravel())


@pytest.fixture(scope="module")
def lagrange():
    return _lagrange()


@pytest.mark.parametrize("actuated", ["elbow", "shoulder"])
def test_forward_dynamics_matches_lagranges_method(lagrange, actuated):
    Mf, Ff = lagrange
    s = ac.two_link(actuated)
    B = np.array([0.0, 1.0]) if actuated == "elbow" else np.array([1.0, 0.0])
    rng = np.random.default_rng(8)
    for _ in range(20):
        q, v, u = rng.uniform(-3, 3, 2), rng.uniform(-3, 3, 2), rng.uniform(-5, 5)
        ref = np.linalg.solve(Mf(q), Ff(q, v) + B * u)
        res = ukdyn.forward_dynamics(s, 0.0, q, v, u=[u])
        np.testing.assert_allclose(res.qdd, ref, rtol=0, atol=RTOL * np.linalg.norm(ref))


@pytest.mark.parametrize("actuated, joint", [("elbow", "theta2"), ("elbow", "theta1"),
                                             ("shoulder", "theta1"), ("shoulder", "theta2")])
def test_uep_torque_matches_minimal_inverse(lagrange, actuated, joint):
    Mf, Ff = lagrange
    s = ac.two_link(actuated)
    law = ac.joint_tracking(s, joint)
    j = 0 if joint == "theta1" else 1
    a = 1 if actuated == "elbow" else 0  # actuated row
    un = 1 - a  # unactuated row (the UEP constraint)
    rng = np.random.default_rng(9)
    for _ in range(15):
        q = np.array([rng.uniform(-3, 3), rng.uniform(-1.5, 1.5)])  # |θ2| < 1.5 keeps M12 > 0
        v = rng.uniform(-2, 2, 2)
        jdd = rng.uniform(-4, 4)
        _, u = law.control(0.0, q, v, lambda t: {"theta_d": [q[j], v[j], jdd]})
        M, F = Mf(q), Ff(q, v)
        k = 1 - j  # the free joint
        kdd = (F[un] - M[un, j] * jdd) / M[un, k]  # unactuated equation
        qdd = np.zeros(2)
        qdd[j], qdd[k] = jdd, kdd
        tau = M[a] @ qdd - F[a]
        assert abs(u[0] - tau) <= RTOL * max(1.0, abs(tau))


def test_collocated_tracking_runs_and_tracks():
    d = ac.demo()
    r = simulate_tracking(d.notes["law"], d.reference, d.q0, d.qd0, t_final=1.5, dt=0.01)
    th = np.array([d.reference(t)["theta_d"][0] for t in r.t])
    assert np.max(np.abs(r.q[:, 1] - th)) <= 1e-7


def test_noncollocated_singular_where_coupling_vanishes():
    # heavy second link far out: M12 = I2 + m2 (lc2² + l1 lc2 cos θ2) vanishes at cos θ2 = -0.5 here
    p = dict(ac.DEFAULTS, lc2=0.5, I2=0.0, l1=1.0)
    s = ac.two_link("elbow", p)
    law = ac.joint_tracking(s, "theta1")
    ref = lambda t: {"theta_d": [0.2, 0.0, 1.0]}
    q_sing = np.array([0.2, 2 * np.pi / 3])
    assert abs(ac.coupling(s, q_sing)) <= 1e-12
    rep = check_feasibility(law, ref, [0.0, 0.0], [[0.2, 0.5], q_sing], [[0.0, 0.0], [0.0, 0.0]])
    assert rep.relative_residual[0] <= 1e-12 and rep.relative_residual[1] > 1e-3
    assert not rep.feasible and rep.worst == 1
    with pytest.raises(ukdyn.SingularConfigurationError):
        law.control(0.0, q_sing, np.zeros(2), ref)
