"""Multibody backend: loading URDFs, names, configurations and the dynamics terms."""

import numpy as np
import pytest

pin = pytest.importorskip("pinocchio")

from ukdyn.errors import ModelError, ShapeError  # noqa: E402
from ukdyn.multibody import (  # noqa: E402
    ConfigurationError,
    RobotDescriptionError,
    UnknownNameError,
    box_quadruped,
    chain_urdf,
    data_path,
    four_bar,
    load_urdf,
    load_urdf_string,
    nlink_chain,
)


def test_shipped_models_load():
    fb = four_bar()
    assert (fb.nq, fb.nv, fb.floating_base) == (3, 3, False)
    qd = box_quadruped()
    assert (qd.nq, qd.nv, qd.floating_base) == (19, 18, True)
    assert qd.input_matrix().shape == (18, 12)
    assert nlink_chain(7).nv == 7


def test_mass_matrix_and_bias_match_pinocchio_and_rnea():
    r = box_quadruped()
    rng = np.random.default_rng(3)
    q = r.integrate(r.neutral(), rng.uniform(-0.5, 0.5, r.nv))
    v = rng.standard_normal(r.nv)
    M = r.mass_matrix(q)
    assert np.allclose(M, M.T, atol=0) and np.all(np.linalg.eigvalsh(M) > 0)
    a = rng.standard_normal(r.nv)
    # RNEA(q, v, a) = M a + h is an independent algorithm from CRBA
    assert np.allclose(r.inverse_dynamics(q, v, a), M @ a + r.bias_force(q, v), rtol=0, atol=1e-11)
    assert np.allclose(r.minv_times(q, np.eye(r.nv)), np.linalg.inv(M), rtol=0, atol=1e-10)
    assert np.allclose(r.aba(q, v, np.zeros(r.nv)), -np.linalg.solve(M, r.bias_force(q, v)), atol=1e-10)


def test_frame_jacobian_and_classical_acceleration_by_finite_differences():
    r = box_quadruped()
    rng = np.random.default_rng(4)
    q = r.integrate(r.neutral(), rng.uniform(-0.5, 0.5, r.nv))
    v = rng.standard_normal(r.nv)
    fid = r.frame_id("FL_foot")
    h = 1e-6
    kin = r.kinematics(q, v)
    J, drift = kin.jacobian(fid), kin.drift(fid)
    p = lambda qq: r.kinematics(qq).placement(fid)[1]  # noqa: E731
    dp = (p(r.integrate(q, v, h)) - p(r.integrate(q, v, -h))) / (2 * h)
    assert np.allclose(dp, J[:3] @ v, atol=1e-12)  # 10x the measured error
    # d/dt (J v) along the motion with v̇ = 0 gives the classical drift
    Jv = lambda qq: r.kinematics(qq).jacobian(fid)[:3] @ v  # noqa: E731
    d2 = (Jv(r.integrate(q, v, h)) - Jv(r.integrate(q, v, -h))) / (2 * h)
    assert np.allclose(d2, drift[:3], atol=1e-11)  # 10x the measured error


def test_stale_kinematics_snapshot_is_refused():
    r = four_bar()
    k1 = r.kinematics(np.zeros(3))
    r.kinematics(np.ones(3))
    with pytest.raises(RuntimeError, match="stale"):
        k1.jacobian(r.frame_id("rocker_tip"))


def test_missing_and_malformed_urdf(tmp_path):
    with pytest.raises(RobotDescriptionError, match="not found"):
        load_urdf(tmp_path / "nope.urdf")
    bad = tmp_path / "bad.urdf"
    bad.write_text('<?xml version="1.0"?>\n<robot name="x">\n  <link name="a">\n</robot>\n')
    with pytest.raises(RobotDescriptionError, match=r"bad\.urdf, line 4, column \d+: malformed XML"):
        load_urdf(bad)
    text = chain_urdf(2).replace('<parent link="link_1"/>', '<parent link="link_one"/>')
    with pytest.raises(RobotDescriptionError, match=r"line \d+: joint 'joint_2' names parent link 'link_one'"):
        load_urdf_string(text)
    with pytest.raises(RobotDescriptionError, match="root element is <robt>"):
        load_urdf_string("<robt/>")
    assert issubclass(RobotDescriptionError, ModelError)


def test_unknown_names_suggest_close_matches():
    r = box_quadruped()
    with pytest.raises(UnknownNameError, match="did you mean 'FL_foot'"):
        r.frame_id("FL_fot")
    with pytest.raises(UnknownNameError, match="'FL_KFE'"):
        r.joint_id("FL_KNEE")
    with pytest.raises(KeyError):  # also a KeyError
        r.frame_id("nothing-like-it")


def test_quaternion_must_be_unit():
    r = box_quadruped()
    q = r.neutral()
    q[3:7] = [0.1, 0.0, 0.0, 1.0]
    with pytest.raises(ConfigurationError, match=r"quaternion of joint 'root_joint' .* has norm 1\.00498"):
        r.check_configuration(q)
    with pytest.raises(ShapeError, match=r"shape \(19,\)"):
        r.check_configuration(np.zeros(18))


def test_integrate_difference_roundtrip_on_the_group():
    r = box_quadruped()
    rng = np.random.default_rng(5)
    q0 = r.integrate(r.neutral(), rng.standard_normal(r.nv))
    dv = rng.standard_normal(r.nv)
    q1 = r.integrate(q0, dv)
    assert np.linalg.norm(q1[3:7]) == pytest.approx(1.0, abs=1e-14)
    assert np.allclose(r.difference(q0, q1), dv, atol=1e-12)


def test_data_path_lists_shipped_models():
    assert data_path("four_bar.urdf").exists()
    with pytest.raises(RobotDescriptionError, match="box_quadruped.urdf"):
        data_path("nothing.urdf")


def test_missing_pinocchio_names_the_extra(monkeypatch):
    import sys

    from ukdyn.multibody import _pin

    monkeypatch.setattr(_pin, "_PIN", None)
    monkeypatch.setitem(sys.modules, "pinocchio", None)  # makes `import pinocchio` fail
    with pytest.raises(ImportError, match=r"ukdyn\[robots\]"):
        four_bar()


def test_forward_dynamics_refuses_unknown_method_and_bad_tau():
    from ukdyn.multibody import forward_dynamics

    r = four_bar()
    with pytest.raises(ValueError, match="'dense' or 'aba'"):
        forward_dynamics(r, np.zeros(3), np.zeros(3), method="magic")
    with pytest.raises(ShapeError, match="generalized force tau"):
        forward_dynamics(r, np.zeros(3), np.zeros(3), np.zeros(2))


_LIMIT = '<limit lower="-1" upper="1" effort="1" velocity="1"/>'


def _one_joint(mass="1", inertia='ixx="1" iyy="1" izz="1"', axis="0 0 1", extra=""):
    return (f'<robot name="x"><link name="a"/><link name="b"><inertial><mass value="{mass}"/>'
            f'<inertia {inertia} ixy="0" ixz="0" iyz="0"/></inertial></link>'
            f'<joint name="j" type="revolute"><parent link="a"/><child link="b"/><axis xyz="{axis}"/>{_LIMIT}'
            f'</joint>{extra}</robot>')


def test_nonphysical_urdf_numbers_are_refused_not_loaded():
    """Each of these once loaded silently (a zero axis gave a singular-M error naming no joint, an
    unparsable mass became 0 with only urdfdom's stderr note, a negative mass was accepted)."""
    load_urdf_string(_one_joint())
    with pytest.raises(RobotDescriptionError, match="link 'b': negative mass -2"):
        load_urdf_string(_one_joint(mass="-2"))
    with pytest.raises(RobotDescriptionError, match=r"link 'b': <mass value=\.\.\.> must be a finite number, got 'abc'"):
        load_urdf_string(_one_joint(mass="abc"))
    with pytest.raises(RobotDescriptionError, match="joint 'j' has the zero axis '0 0 0'"):
        load_urdf_string(_one_joint(axis="0 0 0"))
    with pytest.raises(RobotDescriptionError, match=r"<axis xyz='0 1'> must be three finite numbers"):
        load_urdf_string(_one_joint(axis="0 1"))
    with pytest.raises(RobotDescriptionError, match=r"inertia entries \['ixx'\] must be finite numbers"):
        load_urdf_string(_one_joint(inertia='ixx="nan" iyy="1" izz="1"'))
    with pytest.warns(UserWarning, match=r"link 'b' .*not positive semidefinite \(eigenvalues \[-1\.0"):
        load_urdf_string(_one_joint(inertia='ixx="1" iyy="-1" izz="1"'))


def test_a_cycle_of_joints_beside_a_lone_root_is_refused():
    cyc = ('<link name="c"/><joint name="k" type="continuous"><parent link="b"/><child link="a"/>'
           '<axis xyz="0 0 1"/></joint>')
    text = _one_joint().replace("</robot>", cyc + "</robot>")
    with pytest.raises(RobotDescriptionError, match=r"from root link 'c'; not reachable from it .*\['a', 'b'\]"):
        load_urdf_string(text)
