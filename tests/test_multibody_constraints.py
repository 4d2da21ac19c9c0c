"""Frame constraints as A v̇ = b, cross-checked against Pinocchio's constraintDynamics, a KKT
solve, RNEA and the minimal-coordinate model of a four-bar."""

import numpy as np
import pytest

pin = pytest.importorskip("pinocchio")

from ukdyn.errors import ConstraintError  # noqa: E402
from ukdyn.multibody import (  # noqa: E402
    ConstraintSet,
    FrameWeld,
    JointConstraint,
    LoopConstraint,
    PointContact,
    RollingWheel,
    box_quadruped,
    disk,
    forward_dynamics,
    four_bar,
    nlink_chain,
)

FEET = ("FL_foot", "FR_foot", "HL_foot", "HR_foot")


def _kkt(robot, q, v, tau, cons):
    kin = robot.kinematics(q, v)
    T = ConstraintSet(robot, cons).terms(kin, v)
    M, h = robot.mass_matrix(q), robot.bias_force(q, v)
    m = T.A.shape[0]
    K = np.block([[M, T.A.T], [T.A, np.zeros((m, m))]])
    sol = np.linalg.solve(K, np.concatenate([tau - h, T.b]))
    return sol[:robot.nv], sol[robot.nv:]


def _pin_constraint_dynamics(robot, q, v, tau, frames, kind):
    m, d = robot.model, robot.model.createData()
    pin.framesForwardKinematics(m, d, q)
    cms = pin.StdVec_RigidConstraintModel()
    ct = pin.ContactType.CONTACT_3D if kind == 3 else pin.ContactType.CONTACT_6D
    for fname in frames:
        fid = m.getFrameId(fname)
        f = m.frames[fid]
        cms.append(pin.RigidConstraintModel(ct, m, f.parentJoint, f.placement, 0, d.oMf[fid],
                                            pin.ReferenceFrame.LOCAL_WORLD_ALIGNED))
    cds = pin.StdVec_RigidConstraintData()
    for cm in cms:
        cds.append(cm.createData())
    pin.initConstraintDynamics(m, d, cms, cds)
    a = pin.constraintDynamics(m, d, q, v, tau, cms, cds, pin.ProximalSettings(1e-14, 1e-12, 1))
    return np.array(a), np.array(d.lambda_c)


@pytest.fixture(scope="module")
def quad_state(standing_quadruped):
    r = box_quadruped()
    rng = np.random.default_rng(0)
    q = r.integrate(standing_quadruped(r), 0.05 * rng.standard_normal(r.nv))
    v = 0.3 * rng.standard_normal(r.nv)
    tau = np.concatenate([np.zeros(6), rng.standard_normal(12)])
    return r, q, v, tau


@pytest.mark.parametrize("method", ["dense", "aba"])
def test_quadruped_contacts_match_pinocchio_and_kkt(quad_state, method):
    r, q, v, tau = quad_state
    feet = [PointContact(r, f, q=q) for f in FEET]
    res = forward_dynamics(r, q, v, tau, feet, method=method)
    a_pin, f_pin = _pin_constraint_dynamics(r, q, v, tau, FEET, 3)
    a_kkt, lam_kkt = _kkt(r, q, v, tau, feet)
    scale = np.abs(a_kkt).max()
    assert np.abs(res.qdd - a_kkt).max() <= 1e-11 * scale
    assert np.abs(res.lam - lam_kkt).max() <= 1e-10 * np.abs(lam_kkt).max()
    # Pinocchio's proximal solver converges to ~1e-10 with these settings
    assert np.abs(res.qdd - a_pin).max() <= 1e-8 * scale
    assert np.allclose(-res.lam, f_pin, rtol=0, atol=1e-11 * np.abs(f_pin).max())  # 10x the measured error
    assert res.rank == 12 and res.residual <= 1e-10


def test_inverse_dynamics_with_contact_forces_matches_rnea(quad_state):
    r, q, v, tau = quad_state
    feet = [PointContact(r, f, q=q) for f in FEET]
    res = forward_dynamics(r, q, v, tau, feet)
    # RNEA(q, v, v̇) = τ + Q_c with Q_c = Aᵀ f, f = -λ the contact forces
    assert np.allclose(r.inverse_dynamics(q, v, res.qdd), tau + res.Qc, rtol=0, atol=1e-10)


def test_weld_matches_pinocchio_6d():
    r = nlink_chain(6)
    rng = np.random.default_rng(1)
    q = rng.uniform(-1, 1, r.nv)
    v = np.zeros(r.nv)
    w = FrameWeld(r, "tip", q=q)
    res = forward_dynamics(r, q, v, None, [w])
    a_pin, _ = _pin_constraint_dynamics(r, q, v, np.zeros(r.nv), ["tip"], 6)
    a_kkt = np.linalg.lstsq(  # planar chain: the 6D weld has 3 redundant rows -> least squares KKT
        np.block([[r.mass_matrix(q), w.terms(r.kinematics(q, v), v, 0)[0].T],
                  [w.terms(r.kinematics(q, v), v, 0)[0], np.zeros((6, 6))]]),
        np.concatenate([-r.bias_force(q, v), np.zeros(6)]), rcond=None)[0][:r.nv]
    assert res.rank == 3  # x, z and rotation about y
    assert np.allclose(res.qdd, a_kkt, atol=1e-9)
    assert np.allclose(res.qdd, a_pin, atol=1e-11)  # 10x the measured error


def _four_bar_analytic(theta):
    """Parallelogram four-bar in minimal coordinates: (I1 + I3 + m2 L²) θ'' = g L (m1/2 + m2 + m3/2) cos θ."""
    L, m1, m2, m3, g = 0.5, 1.0, 2.0, 1.5, 9.81
    return g * L * (m1 / 2 + m2 + m3 / 2) * np.cos(theta) / (m1 * L**2 / 3 + m3 * L**2 / 3 + m2 * L**2)


@pytest.mark.parametrize("kind,rows", [("point", (0, 2)), ("point", None), ("hinge", None)])
def test_four_bar_minimal_and_redundant_loops_agree_with_analytic(kind, rows, four_bar_state):
    r = four_bar()
    loop = LoopConstraint(r, "coupler_tip", "rocker_tip", kind=kind, axis=(0, 1, 0), rows=rows)
    for theta, omega in ((1.07, 0.0), (1.3, 0.8), (2.0, -1.1)):
        q, v = four_bar_state(theta, omega)
        res = forward_dynamics(r, q, v, None, [loop])
        assert res.rank == 2  # 2, 3 or 5 rows: always the same 2 independent ones
        assert res.qdd[0] == pytest.approx(_four_bar_analytic(theta), rel=1e-12, abs=1e-12)
        assert np.allclose(res.qdd, res.qdd[0] * np.array([1, -1, 1]), atol=1e-11)


def test_four_bar_weld_loop_locks_the_linkage(four_bar_state):
    r = four_bar()
    q, v = four_bar_state(1.2, 0.0)
    # make the tip frames coincide in orientation at this q: weld coupler tip to rocker tip is
    # not what the linkage has (a hinge) -> 3 independent rows = 3 DOF: no motion left
    loop = LoopConstraint(r, "coupler_tip", "rocker_tip", kind="weld")
    res = forward_dynamics(r, q, v, None, [loop], on_inconsistent="ignore")
    assert res.rank == 3 and np.allclose(res.qdd, 0, atol=1e-12)


def test_joint_constraint_gear_and_prescribed():
    r = nlink_chain(3)
    gear = JointConstraint(r, {"joint_1": 1.0, "joint_2": -2.0}, value=0.0)
    pres = JointConstraint(r, {"joint_3": 1.0}, value=lambda t: (np.sin(t), np.cos(t), -np.sin(t)), name="p3")
    q = np.array([0.2, 0.1, np.sin(0.4)])
    v = np.array([0.2, 0.1, np.cos(0.4)])
    res = forward_dynamics(r, q, v, None, [gear, pres], t=0.4)
    assert res.qdd[0] - 2 * res.qdd[1] == pytest.approx(0.0, abs=1e-12)
    assert res.qdd[2] == pytest.approx(-np.sin(0.4), abs=1e-12)
    cs = ConstraintSet(r, [gear, pres])
    assert np.allclose(cs.position_residual(q, 0.4), 0, atol=1e-15)
    assert np.allclose(cs.velocity_residual(q, v, 0.4), 0, atol=1e-15)


def test_rolling_wheel_keeps_contact_point_at_rest_and_conserves_energy():
    r = disk()
    R = 0.3
    # upright disk (axle along y) rolling along x at 1 m/s and slightly leaning, spinning about y
    q = r.neutral()
    lean = 0.2
    q[3:7] = pin.Quaternion(pin.utils.rpyToMatrix(lean, 0, 0)).coeffs()
    q[2] = R * np.cos(lean)
    wheel = RollingWheel(r, "disk", radius=R, axle=(0, 1, 0))
    cs = ConstraintSet(r, [wheel])
    assert abs(cs.position_residual(q)[0]) <= 1e-15
    # body-frame twist: rolling about the body y axis with speed w R, plus a turning rate
    w_spin, w_turn = 1.0 / R, 0.5
    Rm = pin.utils.rpyToMatrix(lean, 0, 0)
    omega_world = Rm @ np.array([0, w_spin, 0]) + np.array([0, 0, w_turn])
    a = Rm[:, 1]  # axle in the world
    d = np.array([0, 0, 1.0]) - a[2] * a
    c = -R * d / np.linalg.norm(d)  # contact point relative to the centre (world)
    vel_world = -np.cross(omega_world, c)  # v_o = -ω × c so that v_c = 0
    v = np.concatenate([Rm.T @ vel_world, Rm.T @ omega_world])
    assert np.abs(cs.velocity_residual(q, v)).max() <= 1e-12
    res = forward_dynamics(r, q, v, None, [wheel])
    A, b = wheel.terms(r.kinematics(q, v), v, 0)
    assert np.allclose(A @ res.qdd, b, atol=1e-12)
    # Gauss: no-slip forces do no work; dE/dt = v·M v̇ + v·h ... = v·Q_c = 0
    assert abs(v @ res.Qc) <= 1e-10


def test_constraint_errors(standing_quadruped):
    r = box_quadruped()
    with pytest.raises(ConstraintError, match="same rigid body"):
        LoopConstraint(r, "FL_shank", "FL_foot")
    with pytest.raises(ConstraintError, match="Jacobian is identically zero"):
        PointContact(r, "universe", target=[0, 0, 0])
    with pytest.raises(ConstraintError, match="exactly one of target"):
        PointContact(r, "FL_foot")
    with pytest.raises(ConstraintError, match="duplicate constraint names"):
        q = standing_quadruped(r)
        ConstraintSet(r, [PointContact(r, "FL_foot", q=q), PointContact(r, "FL_foot", q=q)])
    with pytest.raises(ConstraintError, match="rows must be distinct"):
        LoopConstraint(r, "FL_foot", "FR_foot", rows=(0, 7))


def _b_by_finite_differences(robot, con, q, v, a, h=1e-6):
    """d/dt [A(q) v] along q' = v, v' = a, by central differences: equals A a - b (Eq. (17))."""
    def Av(eps):
        qq, vv = robot.integrate(q, v, eps), v + eps * a
        return con.terms(robot.kinematics(qq, vv), vv, 0.0)[0] @ vv
    return (Av(h) - Av(-h)) / (2 * h)


@pytest.mark.parametrize("make", [
    lambda r, q: PointContact(r, "FL_foot", q=q),
    lambda r, q: FrameWeld(r, "HR_shank", q=q),
    lambda r, q: LoopConstraint(r, "FL_foot", "FR_foot", kind="point"),
    lambda r, q: LoopConstraint(r, "FL_shank", "HR_thigh", kind="hinge", axis=(1.0, 0.5, 0.2)),
    lambda r, q: LoopConstraint(r, "FL_shank", "HR_thigh", kind="weld"),
    lambda r, q: RollingWheel(r, "FL_shank", radius=0.05, axle=(0.3, 1.0, 0.0)),
], ids=["contact", "weld", "loop-point", "loop-hinge", "loop-weld", "wheel"])
def test_b_is_the_time_derivative_of_the_velocity_constraint(make, standing_quadruped):
    """A v̇ = b is the derivative of A v = 0 at any state: checks every drift term of b."""
    r = box_quadruped()
    rng = np.random.default_rng(11)
    q = r.integrate(standing_quadruped(r), 0.4 * rng.standard_normal(r.nv))
    v, a = rng.standard_normal(r.nv), rng.standard_normal(r.nv)
    con = make(r, q)
    A, b = con.terms(r.kinematics(q, v), v, 0.0)
    assert np.allclose(_b_by_finite_differences(r, con, q, v, a), A @ a - b, rtol=0, atol=2e-6)


@pytest.mark.parametrize("equilibrate", [False, True])
def test_structured_uk_matches_the_dense_solve_with_redundant_rows(equilibrate):
    from ukdyn import udwadia_kalaba
    from ukdyn.multibody import uk_from_inverse_products

    rng = np.random.default_rng(8)
    n, m = 7, 5
    X = rng.standard_normal((n, n))
    M = X @ X.T + n * np.eye(n)
    A = rng.standard_normal((m, n))
    A[3] = 2.0 * A[0] - A[1]  # a redundant row
    A[4] = 1e3 * A[2]  # a badly scaled duplicate
    qdd0 = rng.standard_normal(n)
    b = A @ qdd0  # consistent
    Q = rng.standard_normal(n)
    ref = udwadia_kalaba(M, Q, A, b, equilibrate=equilibrate)
    fast = uk_from_inverse_products(np.linalg.solve(M, Q), np.linalg.solve(M, A.T), A, b, equilibrate=equilibrate)
    assert fast.rank == ref.rank == 3
    assert np.allclose(fast.qdd, ref.qdd, rtol=0, atol=1e-10)
    assert np.allclose(fast.Qc, ref.Qc, rtol=0, atol=1e-9)
    assert fast.residual <= 1e-9


def test_four_bar_cut_at_a_body_as_a_6d_weld_loop_gives_the_minimal_motion():
    """The loop cut through a (massless) pin link instead of at the joint: a 6-row weld of which
    3 rows are independent in the plane; M is singular (massless pin) and C = [M; A] has full
    rank (Eq. (28)). Same crank acceleration as the minimal-coordinate model."""
    from ukdyn.multibody import data_path, load_urdf_string

    text = data_path("four_bar.urdf").read_text()
    text = text.replace('<joint name="rocker_tip_joint" type="fixed">',
                        '<joint name="rocker_pin" type="revolute">')
    text = text.replace('<origin xyz="0.5 0 0" rpy="0 0 0"/>\n  </joint>\n</robot>',
                        '<origin xyz="0.5 0 0" rpy="0 0 0"/>\n    <axis xyz="0 1 0"/>\n'
                        '    <limit lower="-7" upper="7" effort="1" velocity="1"/>\n  </joint>\n</robot>')
    r = load_urdf_string(text)
    assert r.nv == 4
    weld = LoopConstraint(r, "coupler_tip", "rocker_tip", kind="weld")
    for theta, omega in ((1.07, 0.0), (1.3, 0.8), (2.0, -1.1)):
        q = np.array([theta, -theta, theta, -theta])  # pin angle makes the two frames coincide
        v = np.array([omega, -omega, omega, -omega])
        cs = ConstraintSet(r, [weld])
        assert np.abs(cs.position_residual(q)).max() <= 1e-14
        res = forward_dynamics(r, q, v, None, [weld])
        assert res.mass_singular and res.rank == 3
        assert res.qdd[0] == pytest.approx(_four_bar_analytic(theta), rel=1e-10, abs=1e-10)
