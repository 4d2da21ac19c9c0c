"""Lie-group RK4 (Munthe-Kaas form) and multibody simulate: order, reference motions, drift."""

import numpy as np
import pytest

pytest.importorskip("pinocchio")

from scipy.integrate import solve_ivp  # noqa: E402

from ukdyn.errors import ConstraintError  # noqa: E402
from ukdyn.multibody import (  # noqa: E402
    LoopConstraint,
    RollingWheel,
    box_quadruped,
    disk,
    four_bar,
    lie_rk_step,
    project_state,
    simulate,
)
from ukdyn.multibody.dynamics import forward_dynamics  # noqa: E402
from ukdyn.simulate import SimulationResult  # noqa: E402

L, M1, M2, M3, G = 0.5, 1.0, 2.0, 1.5, 9.81


def _analytic_rhs(t, y):
    return [y[1], G * L * (M1 / 2 + M2 + M3 / 2) * np.cos(y[0]) / (M1 * L**2 / 3 + M3 * L**2 / 3 + M2 * L**2)]


def test_rk4_keeps_order_four_on_the_free_flyer_group(standing_quadruped):
    r = box_quadruped()
    rng = np.random.default_rng(7)
    q0 = r.integrate(standing_quadruped(r), 0.3 * rng.standard_normal(r.nv))
    v0 = rng.standard_normal(r.nv)
    v0[3:6] *= 4.0  # tumbling base: rotation matters
    accel = lambda t, q, v: forward_dynamics(r, q, v, check=False).qdd  # noqa: E731

    def run(dt, T=0.4):
        q, v = q0, v0
        for i in range(int(round(T / dt))):
            q, v = lie_rk_step(r, accel, i * dt, q, v, dt)
        return q, v

    qr, vr = run(0.4 / 320)
    errs = []
    for n in (20, 40, 80):
        q, v = run(0.4 / n)
        errs.append(np.linalg.norm(np.concatenate([r.difference(qr, q), v - vr])))
    slopes = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all(slopes > 3.7), slopes
    assert np.linalg.norm(run(0.01)[0][3:7]) == pytest.approx(1.0, abs=1e-13)


def test_four_bar_simulation_matches_the_minimal_coordinate_model(four_bar_state):
    r = four_bar()
    loop = LoopConstraint(r, "coupler_tip", "rocker_tip", kind="hinge", axis=(0, 1, 0))
    q0, v0 = four_bar_state(np.pi / 2 - 0.6, 0.0)
    res = simulate(r, q0, v0, constraints=[loop], t_final=1.5, dt=0.005)
    assert isinstance(res, SimulationResult) and res.success
    ref = solve_ivp(_analytic_rhs, (0, 1.5), [q0[0], 0.0], t_eval=res.t, rtol=1e-12, atol=1e-12)
    assert np.abs(res.q[:, 0] - ref.y[0]).max() <= 1e-8
    assert np.abs(res.qd[:, 0] - ref.y[1]).max() <= 1e-7
    assert res.residual_f.shape == (res.t.size, 5) and res.lam.shape == (res.t.size, 5)


def test_four_bar_drift_over_10s_with_projection(four_bar_state):
    r = four_bar()
    loop = LoopConstraint(r, "coupler_tip", "rocker_tip", kind="point", rows=(0, 2))
    q0, v0 = four_bar_state(np.pi / 2 - 0.8, 0.0)
    proj = simulate(r, q0, v0, constraints=[loop], t_final=10.0, dt=0.02, stabilization="projection")
    assert np.abs(proj.residual_f).max() <= 1e-12 and np.abs(proj.residual_g).max() <= 1e-12
    E = [r.energy(q, v) for q, v in zip(proj.q, proj.qd)]
    assert np.ptp(E) <= 1e-5 * abs(E[0])


def test_rolling_disk_keeps_rolling_without_slip():
    r = disk()
    import pinocchio as pin

    R, lean = 0.3, 0.15
    Rm = pin.utils.rpyToMatrix(lean, 0, 0)
    q0 = r.neutral()
    q0[3:7] = pin.Quaternion(Rm).coeffs()
    q0[2] = R * np.cos(lean)
    a = Rm[:, 1]
    d = np.array([0, 0, 1.0]) - a[2] * a
    c = -R * d / np.linalg.norm(d)
    om = Rm @ np.array([0, 8.0, 0]) + np.array([0, 0, 0.3])
    v0 = np.concatenate([Rm.T @ -np.cross(om, c), Rm.T @ om])
    wheel = RollingWheel(r, "disk", radius=R)
    coarse = simulate(r, q0, v0, constraints=[wheel], t_final=1.0, dt=0.01)
    res = simulate(r, q0, v0, constraints=[wheel], t_final=1.0, dt=0.005)
    # without stabilization the slip is integration error only: small and O(dt^4) (a wrong b in
    # A v̇ = b would make it grow like t, independently of dt)
    g_c, g_f = np.abs(coarse.residual_g).max(), np.abs(res.residual_g).max()
    assert g_f <= 1e-6 and g_c / g_f > 10
    E = [r.energy(q, v) for q, v in zip(res.q, res.qd)]
    Ec = [r.energy(q, v) for q, v in zip(coarse.q, coarse.qd)]
    assert np.ptp(E) <= 1e-6 * abs(E[0]) and np.ptp(Ec) / np.ptp(E) > 10  # rolling does no work
    assert np.abs(res.q[:, 2]).min() > 0.1  # still up


def test_initial_state_off_the_manifold_is_refused(four_bar_state):
    r = four_bar()
    loop = LoopConstraint(r, "coupler_tip", "rocker_tip")
    q0, v0 = four_bar_state(1.0, 0.0)
    with pytest.raises(ConstraintError, match="initial state violates"):
        simulate(r, q0 + 0.01, v0, constraints=[loop], t_final=0.1, dt=0.01)


def test_project_state_takes_a_list_of_constraints_and_the_result_simulates(four_bar_state):
    """The refusal above points to project_state; it once needed a ConstraintSet (a list gave AttributeError)."""
    r = four_bar()
    loop = LoopConstraint(r, "coupler_tip", "rocker_tip")
    q0, v0 = four_bar_state(1.0, 0.3)
    q, v = project_state(r, [loop], 0.0, q0 + 0.01, v0 + 0.1)
    kin = r.kinematics(q, v)
    assert np.abs(loop.position_residual(kin, 0.0)).max() < 1e-12
    terms = loop.terms(kin, v, 0.0)
    assert np.abs(terms[0] @ v).max() < 1e-12
    assert simulate(r, q, v, constraints=[loop], t_final=0.05, dt=0.01).status == 0
    with pytest.raises(ValueError, match="shape"):
        project_state(r, [loop], 0.0, q[:2], v)


def test_controller_of_the_wrong_size_and_a_misspelt_policy_are_named(four_bar_state):
    """A controller returning 2 torques for nv = 3 gave numpy's broadcast error; on_inconsistent='ignor' warned."""
    r = four_bar()
    loop = LoopConstraint(r, "coupler_tip", "rocker_tip", kind="hinge", axis=(0, 1, 0))
    q0, v0 = four_bar_state(1.0, 0.0)
    with pytest.raises(ValueError, match=r"at t = 0: four_bar: the controller returned .*shape \(2,\).*shape \(3,\)"):
        simulate(r, q0, v0, constraints=[loop], t_final=0.02, dt=0.01, controller=lambda t, q, v: np.zeros(2))
    with pytest.raises(ValueError, match="on_inconsistent must be 'raise', 'warn' or 'ignore', got 'ignor'"):
        forward_dynamics(r, q0, v0, None, [loop], on_inconsistent="ignor")


@pytest.mark.slow
def test_quadruped_contacts_drift_over_10s_with_projection_under_uep_torques(standing_quadruped):
    from ukdyn.multibody import ConstraintSet, PointContact
    from ukdyn.multibody.tasks import FrameTask
    from ukdyn.multibody.uep import inverse_dynamics

    r = box_quadruped()
    q0 = standing_quadruped(r)
    feet = ConstraintSet(r, [PointContact(r, f"{leg}_foot", q=q0) for leg in ("FL", "FR", "HL", "HR")])
    p0 = q0[:3].copy()
    w = 2.0
    task = ConstraintSet(r, [FrameTask(
        r, "trunk", kp=100.0, kd=20.0,
        position=lambda t: (p0 + [0, 0, 0.02 * (1 - np.cos(w * t))], [0, 0, 0.02 * w * np.sin(w * t)],
                            [0, 0, 0.02 * w * w * np.cos(w * t)]),
        orientation=lambda t: (np.eye(3), np.zeros(3), np.zeros(3)))])
    B = r.input_matrix()

    def torques(t, q, v):
        return B @ inverse_dynamics(r, q, v, contacts=feet, tasks=task, t=t, check=False).u

    res = simulate(r, q0, np.zeros(r.nv), constraints=feet, controller=torques, t_final=10.0, dt=0.02,
                   stabilization="projection")
    assert np.abs(res.residual_f).max() <= 1e-10 and np.abs(res.residual_g).max() <= 1e-12
    z_ref = p0[2] + 0.02 * (1 - np.cos(w * res.t))
    assert np.abs(res.q[:, 2] - z_ref).max() <= 1e-6
