"""forward_dynamics and state_function on a numeric system, against a dense KKT solve."""

from __future__ import annotations

import numpy as np
import pytest

import ukdyn
from ukdyn import NonFiniteError, NumericSystem, ShapeError, forward_dynamics, state_function
from ukdyn.status import Status


def _system():
    """A 3-dof system with a configuration-dependent M, one constraint and two inputs."""

    def M(t, q):
        return np.array([[2.0 + np.cos(q[1]), 0.3, 0.0], [0.3, 1.5, 0.1 * q[0]], [0.0, 0.1 * q[0], 1.0]])

    def Q(t, q, qd):
        return np.array([-0.2 * qd[0], -np.sin(q[1]), np.cos(t) * qd[2]])

    def cons(t, q, qd):
        return np.array([[1.0, q[2], -1.0]]), np.array([qd[0] * qd[1]])

    def B(t, q):
        return np.array([[1.0, 0.0], [0.0, np.cos(q[0])], [1.0, 1.0]])

    return NumericSystem(n=3, mass_matrix=M, forces=Q, constraints=cons, groups=(("g", 1),),
                         input_matrix=B, input_names=("u1", "u2"))


def _kkt(M, Q, A, b):
    m = A.shape[0]
    z = np.linalg.solve(np.block([[M, A.T], [A, np.zeros((m, m))]]), np.concatenate([Q, b]))
    return z[: M.shape[0]], z[M.shape[0]:]


def test_forward_dynamics_with_inputs_and_extra_force_matches_kkt():
    s = _system()
    rng = np.random.default_rng(1)
    for _ in range(5):
        t, q, qd = rng.uniform(0, 3), rng.uniform(-1, 1, 3), rng.standard_normal(3)
        u, ef = rng.standard_normal(2), rng.standard_normal(3)
        r = forward_dynamics(s, t, q, qd, u=u, extra_force=ef)
        A, b = s.constraints(t, q, qd)
        qdd, lam = _kkt(s.mass_matrix(t, q), s.forces(t, q, qd) + s.input_matrix(t, q) @ u + ef, A, b)
        np.testing.assert_allclose(r.qdd, qdd, rtol=1e-12, atol=1e-13)
        np.testing.assert_allclose(r.lam, lam, rtol=1e-12, atol=1e-13)
        np.testing.assert_allclose(r.lam_group("g"), lam, rtol=1e-12, atol=1e-13)


def test_state_function_is_qd_then_qdd():
    """N(t, z) = (q', q'') with q'' from a dense KKT solve of M q'' + A^T λ = Q + B u, A q'' = b
    (the saddle-point form, not forward_dynamics' Udwadia–Kalaba path), u from the controller at
    the same state."""
    s = _system()

    def ctrl(t, q, qd):
        return np.array([q[0], -qd[1]])

    N = state_function(s, controller=ctrl)
    rng = np.random.default_rng(7)
    for _ in range(5):
        t, z = rng.uniform(0, 3), np.concatenate([rng.uniform(-1, 1, 3), rng.standard_normal(3)])
        q, qd = z[:3], z[3:]
        dz = N(t, z)
        A, b = s.constraints(t, q, qd)
        qdd, _ = _kkt(s.mass_matrix(t, q), s.forces(t, q, qd) + s.input_matrix(t, q) @ ctrl(t, q, qd), A, b)
        np.testing.assert_array_equal(dz[:3], qd)
        np.testing.assert_allclose(dz[3:], qdd, rtol=1e-12, atol=1e-13)


def test_bad_states_and_inputs_raise():
    s = _system()
    with pytest.raises(ShapeError):
        forward_dynamics(s, 0.0, np.zeros(2), np.zeros(3))
    with pytest.raises(NonFiniteError):
        forward_dynamics(s, 0.0, np.array([0.0, np.nan, 0.0]), np.zeros(3))
    with pytest.raises(NonFiniteError):
        forward_dynamics(s, 0.0, np.zeros(3), np.array([0.0, np.inf, 0.0]))
    with pytest.raises(ShapeError):
        forward_dynamics(s, 0.0, np.zeros(3), np.zeros(3), u=np.zeros(3))
    with pytest.raises(ShapeError):
        forward_dynamics(s, 0.0, np.zeros(3), np.zeros(3), extra_force=np.zeros(2))
    with pytest.raises(TypeError):
        forward_dynamics(object(), 0.0, np.zeros(3), np.zeros(3))  # type: ignore[arg-type]


def test_simulate_rejects_bad_grids_and_methods():
    s = _system()
    with pytest.raises(ValueError, match="multiple"):
        ukdyn.simulate(s, np.zeros(3), np.zeros(3), t_final=1.0, dt=0.3)
    with pytest.raises(ValueError, match="positive"):
        ukdyn.simulate(s, np.zeros(3), np.zeros(3), t_final=1.0, dt=0.0)
    with pytest.raises(ValueError, match="unknown method"):
        ukdyn.simulate(s, np.zeros(3), np.zeros(3), t_final=1.0, dt=0.5, method="euler")


def test_errors_during_simulation_name_the_time():
    def M(t, q):
        return np.eye(1) * (1.0 if t < 0.25 else -1.0)  # becomes indefinite

    s = NumericSystem(n=1, mass_matrix=M, forces=lambda t, q, qd: np.zeros(1))
    res = ukdyn.simulate(s, np.zeros(1), np.zeros(1), t_final=1.0, dt=0.25)
    # a failure during the run ends it with its status (ukdyn.status): the grid point t = 0.25,
    # where M is indefinite, cannot be evaluated, so the result ends at t = 0
    assert res.status is Status.MASS_MATRIX and res.t.tolist() == [0.0] and np.isfinite(res.qdd).all()
    assert "at t = 0.25" in res.message and res.message.startswith("the run failed (MassMatrixError)")
    with pytest.raises(ukdyn.MassMatrixError, match=r"^the run failed \(MassMatrixError\): at t = 0\.25"):
        res.raise_for_status()


def test_initial_state_off_the_constraints_is_refused():
    """README pendulum started at |q| = 2 with l = 1: f(q0) = 3 would stay violated forever."""
    import sympy as sp

    import ukdyn

    c = ukdyn.coordinates("x y")
    x, y = c.q
    s = ukdyn.MechanicalSystem(coords=c, mass_matrix=sp.eye(2), forces=sp.Matrix([0, -9.81]),
                               constraints=[ukdyn.HolonomicConstraint(x**2 + y**2 - 1)])
    with pytest.raises(ukdyn.ConstraintError, match=r"f\(q0\) = \[3\.0\]"):
        ukdyn.simulate(s, [2.0, 0.0], [0.0, 0.0], t_final=0.1, dt=0.01)
    with pytest.raises(ukdyn.ConstraintError, match="velocity-level"):
        ukdyn.simulate(s, [1.0, 0.0], [0.5, 0.0], t_final=0.1, dt=0.01)  # moving off the circle
    res = ukdyn.simulate(s, [2.0, 0.0], [0.0, 0.0], t_final=0.1, dt=0.01, check_initial=False)
    assert res.residual_f[-1, 0] == pytest.approx(3.0, abs=1e-9)
