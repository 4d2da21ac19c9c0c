"""Inverse dynamics by virtual constraints (Sect. 2.3) in the two formulations of TrackingLaw."""

import numpy as np
import pytest
import sympy as sp

import ukdyn
from ukdyn.inverse import TrackingLaw


def _reference(funcs):
    """reference(t) from a dict name -> sympy expression of t."""
    t = sp.Symbol("t", real=True)
    lam = {n: [sp.lambdify(t, sp.diff(e, t, k)) for k in range(3)] for n, e in funcs.items()}
    return lambda tt: {n: [float(f(tt)) for f in fs] for n, fs in lam.items()}


def test_fully_actuated_inverse_dynamics_is_M_qdd_minus_Q():
    """Two coupled masses with B_u = I: the control force must be M q̈_d - Q_b exactly."""
    c = ukdyn.coordinates("a b")
    a, b = c.q
    ad, bd = c.qd
    k, m1, m2 = sp.symbols("k m1 m2", positive=True)
    M = sp.Matrix([[m1, 0], [0, m2]])
    Q = sp.Matrix([-k * (a - b) - 0.3 * ad * bd, k * (a - b)])
    s = ukdyn.MechanicalSystem(coords=c, mass_matrix=M, forces=Q, input_matrix=sp.eye(2),
                               parameters={"k": 2.0, "m1": 1.5, "m2": 0.7})
    t = c.t
    ad_f, bd_f = sp.Function("a_d")(t), sp.Function("b_d")(t)
    law = TrackingLaw(system=s, trajectory=(ukdyn.HolonomicConstraint([a - ad_f, b - bd_f]),))
    assert law.kernel.shape[1] == 0 and law.underactuation is None
    tt = sp.Symbol("t", real=True)
    ref = _reference({"a_d": sp.sin(tt), "b_d": tt**2 / 3})
    rng = np.random.default_rng(1)
    for _ in range(5):
        t0 = float(rng.uniform(0, 3))
        r = ref(t0)
        q = np.array([r["a_d"][0], r["b_d"][0]])
        qd = np.array([r["a_d"][1], r["b_d"][1]])
        qdd = np.array([r["a_d"][2], r["b_d"][2]])
        Qt, u = law.control(t0, q, qd, ref)
        Qb = np.array([-2.0 * (q[0] - q[1]) - 0.3 * qd[0] * qd[1], 2.0 * (q[0] - q[1])])
        np.testing.assert_allclose(u, np.diag([1.5, 0.7]) @ qdd - Qb, rtol=1e-12, atol=1e-12)


@pytest.fixture(scope="module")
def ring():
    """A particle on a circle x²+y² = l² in Cartesian coordinates, pushed along x only:
    the actuator works against the constraint (A_p M⁻¹ B_u ≠ 0)."""
    c = ukdyn.coordinates("x y")
    x, y = c.q
    m, g, l = sp.symbols("m g l", positive=True)
    s = ukdyn.MechanicalSystem(coords=c, mass_matrix=sp.diag(m, m), forces=sp.Matrix([0, -m * g]),
                               constraints=[ukdyn.HolonomicConstraint(x**2 + y**2 - l**2, name="ring")],
                               input_matrix=sp.Matrix([1, 0]), input_names=("F",),
                               parameters={"m": 0.8, "g": 9.81, "l": 1.2})
    t = c.t
    law = TrackingLaw(system=s, trajectory=(ukdyn.HolonomicConstraint(y - sp.Function("y_d")(t)),))
    return s, law


def test_auto_picks_augmented_and_eliminate_is_refused(ring):
    s, law = ring
    assert law.formulation == "augmented"
    with pytest.raises(ukdyn.ModelError, match="augmented"):
        TrackingLaw(system=s, trajectory=law.trajectory, formulation="eliminate")


def test_augmented_force_matches_minimal_coordinates(ring):
    """Against the angle form: m l² θ̈ = -m g l cos θ - F l sin θ for x = l cos θ, y = l sin θ."""
    s, law = ring
    m, g, l = 0.8, 9.81, 1.2
    tt = sp.Symbol("t", real=True)
    th_d = -0.6 + 0.4 * sp.sin(1.3 * tt)
    ref = _reference({"y_d": 1.2 * sp.sin(th_d)})
    th = sp.lambdify(tt, [th_d, sp.diff(th_d, tt), sp.diff(th_d, tt, 2)])
    for t0 in (0.2, 0.9, 1.7, 2.4):
        a, ad, add = th(t0)
        q = l * np.array([np.cos(a), np.sin(a)])
        qd = l * ad * np.array([-np.sin(a), np.cos(a)])
        _, u = law.control(t0, q, qd, ref)
        F = -(m * l**2 * add + m * g * l * np.cos(a)) / (l * np.sin(a))
        np.testing.assert_allclose(u, [F], rtol=1e-10)


def test_augmented_closed_loop_tracks(ring):
    s, law = ring
    tt = sp.Symbol("t", real=True)
    th_d = -0.6 + 0.4 * sp.sin(1.3 * tt)
    y_d = 1.2 * sp.sin(th_d)
    ref = _reference({"y_d": y_d})
    a0 = -0.6
    ad0 = 0.4 * 1.3
    q0 = 1.2 * np.array([np.cos(a0), np.sin(a0)])
    qd0 = 1.2 * ad0 * np.array([-np.sin(a0), np.cos(a0)])
    res = ukdyn.simulate(s, q0, qd0, t_final=2.0, dt=2e-3, controller=law.controller(ref))
    yd = np.array([ref(t)["y_d"][0] for t in res.t])
    assert np.max(np.abs(res.q[:, 1] - yd)) < 1e-8
    assert np.max(np.abs(res.residual_f)) < 1e-8


def test_overdetermined_prescription_is_unrealizable(ring):
    s, _ = ring
    x, y = s.coords.q
    t = s.coords.t
    with pytest.raises(ukdyn.UnrealizableTrajectoryError, match="over-determines"):
        TrackingLaw(system=s, trajectory=(ukdyn.HolonomicConstraint([x - sp.Function("x_d")(t),
                                                                     y - sp.Function("y_d")(t)]),))


def test_formulations_agree_on_the_unicycle_reference():
    from ukdyn.robots import unicycle

    s = unicycle()
    x, _, th = s.coords.q
    t = s.coords.t
    traj = (ukdyn.HolonomicConstraint([x - sp.Function("xi")(t), th - sp.Function("phi")(t)]),)
    le = TrackingLaw(system=s, trajectory=traj, formulation="eliminate")
    la = TrackingLaw(system=s, trajectory=traj, formulation="augmented")
    plan = ukdyn.paper_eight()
    for t0 in (0.4, 1.9, 3.3):
        v = plan.evaluate(t0)
        q = np.array([v["xi"], v["eta"], v["phi"]])
        qd = np.array([v["xi_d"], v["eta_d"], v["phi_d"]])
        np.testing.assert_allclose(le.control(t0, q, qd, plan.reference)[1],
                                   la.control(t0, q, qd, plan.reference)[1], rtol=1e-10, atol=1e-13)


def test_missing_actuators_and_bad_trajectory_items():
    c = ukdyn.coordinates("z")
    s = ukdyn.MechanicalSystem(coords=c, mass_matrix=sp.Matrix([[1]]), forces=sp.Matrix([0]))
    with pytest.raises(ukdyn.ModelError, match="input_matrix"):
        TrackingLaw(system=s, trajectory=(ukdyn.HolonomicConstraint(c.q[0]),))
