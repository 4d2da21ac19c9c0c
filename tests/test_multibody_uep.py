"""UEP inverse dynamics on a floating base: torques and contact forces for a prescribed motion."""

import numpy as np
import pytest

pytest.importorskip("pinocchio")

from ukdyn.errors import ShapeError, UnrealizableTrajectoryError  # noqa: E402
from ukdyn.multibody import ConstraintSet, PointContact, box_quadruped, forward_dynamics  # noqa: E402
from ukdyn.multibody.tasks import FrameTask, JointTask  # noqa: E402
from ukdyn.multibody.uep import inverse_dynamics  # noqa: E402

FEET = ("FL_foot", "FR_foot", "HL_foot", "HR_foot")


@pytest.fixture(scope="module")
def quad(standing_quadruped):
    r = box_quadruped()
    q = standing_quadruped(r)
    feet = [PointContact(r, f, q=q) for f in FEET]
    p0 = q[:3].copy()
    base = FrameTask(r, "trunk",
                     position=lambda t: (p0 + [0.01 * np.sin(2 * t), 0, 0.02 * np.sin(3 * t)],
                                         [0.02 * np.cos(2 * t), 0, 0.06 * np.cos(3 * t)],
                                         [-0.04 * np.sin(2 * t), 0, -0.18 * np.sin(3 * t)]),
                     orientation=lambda t: (np.eye(3), np.zeros(3), np.zeros(3)))
    return r, q, feet, base


def test_base_motion_on_four_feet_gives_torques_that_rnea_and_forward_dynamics_confirm(quad):
    r, q, feet, base = quad
    rng = np.random.default_rng(2)
    v = np.zeros(r.nv)
    v[6:] = 0.1 * rng.standard_normal(12)
    # make v consistent with the feet (project onto A_c v = 0 in the M metric)
    A = ConstraintSet(r, feet).terms(r.kinematics(q, v), v).A
    Minv = np.linalg.inv(r.mass_matrix(q))
    v = v - Minv @ A.T @ np.linalg.solve(A @ Minv @ A.T, A @ v)
    res = inverse_dynamics(r, q, v, contacts=feet, tasks=[base], t=0.4)
    assert res.feasible, res.report.message
    assert res.u.shape == (12,) and set(res.contact_forces) == {f"contact:{f}" for f in FEET}
    # RNEA with the computed contact forces: M v̇ + h = B_u u + A_cᵀ f, base rows balanced
    full = r.input_matrix() @ res.u + A.T @ res.f
    assert np.abs(r.inverse_dynamics(q, v, res.vdot) - full).max() <= 1e-10 * np.abs(full).max()
    # forward dynamics under those torques reproduces the motion and the contact forces
    fd = forward_dynamics(r, q, v, r.input_matrix() @ res.u, feet)
    assert np.abs(fd.qdd - res.vdot).max() <= 1e-9
    assert np.abs(-fd.lam - res.f).max() <= 1e-8
    # the prescribed base acceleration is produced (classical acceleration of the trunk)
    kin = r.kinematics(q, v)
    fid = r.frame_id("trunk")
    acc = kin.jacobian(fid) @ res.vdot + kin.drift(fid)
    assert np.allclose(acc[:3], [-0.04 * np.sin(0.8), 0, -0.18 * np.sin(1.2)], atol=1e-10)
    assert np.allclose(acc[3:], 0, atol=1e-10)
    # the contacts carry the weight (and the vertical acceleration)
    m = sum(I.mass for I in r.model.inertias)
    assert sum(f[2] for f in res.contact_forces.values()) > 0.9 * m * 9.81


def test_unbalanced_base_wrench_is_reported_with_residual(quad):
    r, q, feet, base = quad
    hold = JointTask(r, {j: float(q[r.model.joints[r.joint_id(j)].idx_q]) for j in r.joint_names[1:]})
    # two diagonal feet cannot produce a moment about the line through them: the gravity moment of
    # the off-line mass and a frozen posture cannot be balanced
    res = inverse_dynamics(r, q, np.zeros(r.nv), contacts=[feet[0], feet[3]], tasks=[base, hold])
    assert not res.feasible
    assert res.report.residual[0] > 1e-3 and "NOT realizable" in res.report.message
    with pytest.raises(UnrealizableTrajectoryError, match="residual"):
        res.report.raise_if_infeasible()
    # on four feet the same frozen posture and base motion is realizable
    ok = inverse_dynamics(r, q, np.zeros(r.nv), contacts=feet, tasks=[base, hold])
    assert ok.feasible, ok.report.message
    # the repr is a one-line summary, not the whole UK solve (K, F, A) it once printed
    text = repr(res)
    assert text.startswith("FloatingBaseInverseDynamics(feasible=False") and "\n" not in text and len(text) < 400


def test_uep_rows_appear_when_contacts_leave_base_directions_free(quad):
    r, q, feet, _ = quad
    res = inverse_dynamics(r, q, np.zeros(r.nv), contacts=[feet[0]], tasks=[])
    # one point foot: 3 base directions are neither actuated nor reached by the contact force
    assert res.n_uep == 3
    # the UEP makes the base obey its own (unforced) dynamics in those directions
    Nt_res = res.Q_t - r.input_matrix() @ res.u - ConstraintSet(r, [feet[0]]).terms(
        r.kinematics(q, np.zeros(r.nv)), np.zeros(r.nv)).A.T @ res.f
    assert np.abs(Nt_res).max() <= 1e-10 and res.feasible


def test_wrong_input_matrix_is_refused(quad):
    r, q, feet, base = quad
    with pytest.raises(ShapeError, match=r"nv = 18 rows .* \(18, 12\)"):
        inverse_dynamics(r, q, np.zeros(r.nv), contacts=feet, tasks=[base], B_u=np.eye(12))
