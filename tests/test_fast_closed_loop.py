"""ukdyn.fast: compiled (numba) and pure (Python) kernels of the same symbolic model.

Tolerances: compiled vs pure path 1e-12 relative (same generated source, same
operation order); fast paths vs ukdyn.simulate 1e-9 absolute on states (the
algorithms differ: Cholesky vs SVD, so rounding differs); the paper's y_RMS
to 5e-8 relative, the conditioning floor of that number (a 1-ulp change of θ0
alone moves it by up to 3.5e-8).
"""

import numpy as np
import pytest
import sympy as sp

import ukdyn
import ukdyn.robots
from ukdyn import fast
from ukdyn.robots.unicycle import TABLE1

numba = pytest.importorskip("numba")

from golden import ELLIPSE_Y_RMS_SIMULATE as YRMS


def test_paper_compiled_equals_pure(paper):
    _, _, plan, comp, pure = paper
    q0, qd0 = plan.initial_state()
    a = comp.rollout(q0, qd0, t_final=5.0, dt=5e-3)
    b = pure.rollout(q0, qd0, t_final=5.0, dt=5e-3)
    np.testing.assert_allclose(a.z, b.z, rtol=1e-12, atol=1e-12 * np.abs(b.z).max())
    np.testing.assert_allclose(a.u, b.u, rtol=1e-12, atol=1e-12 * np.abs(b.u).max())
    assert a.rms["y"] == pytest.approx(b.rms["y"], rel=1e-12)


def test_paper_matches_simulate(paper):
    tr, plant, plan, comp, _ = paper
    q0, qd0 = plan.initial_state()
    a = comp.rollout(q0, qd0, t_final=5.0, dt=5e-3)
    assert a.rms["y"] == pytest.approx(YRMS, rel=5e-8)
    ref = ukdyn.simulate(plant, q0, qd0, t_final=1.0, dt=5e-3, controller=tr.controller(plan))
    np.testing.assert_allclose(a.z[: ref.t.size], ref.z, rtol=0, atol=1e-9)
    np.testing.assert_allclose(a.u[: ref.t.size], ref.u, rtol=0, atol=1e-12 * np.abs(ref.u).max())  # 10x the measured error


def test_batch_equals_single(paper):
    _, _, plan, comp, pure = paper
    q0, qd0 = plan.initial_state()
    masses = np.array([3.0, 2.5, 3.5, 4.0])
    batch = comp.rollout_batch(q0, qd0, t_final=1.0, dt=5e-3, params={"m": masses})
    assert batch.success.all() and batch.z_final.shape == (4, 6)
    for i, mval in enumerate(masses):
        single = pure.rollout(q0, qd0, t_final=1.0, dt=5e-3, params={"m": mval})
        np.testing.assert_allclose(batch.z_final[i], single.z[-1], rtol=1e-12, atol=1e-14)
        assert batch.rms["y"][i] == pytest.approx(single.rms["y"], rel=1e-12)
    allz = comp.rollout_batch(np.tile(q0, (2, 1)), qd0, t_final=0.1, dt=5e-3, store="all")
    np.testing.assert_allclose(allz.z[0], pure.rollout(q0, qd0, t_final=0.1, dt=5e-3).z, rtol=1e-12, atol=1e-14)


def test_parameter_change_matches_model(paper):
    _, _, plan, comp, _ = paper
    q0, qd0 = plan.initial_state()
    tr2 = ukdyn.robots.unicycle_tracking({**TABLE1, "sigma": 0.4, "m": 2.0})
    plant2 = tr2.system.eliminate_constraints(on_manifold=True)
    ref = ukdyn.simulate(plant2, q0, qd0, t_final=0.5, dt=5e-3, controller=tr2.controller(plan))
    a = comp.rollout(q0, qd0, t_final=0.5, dt=5e-3, params={"sigma": 0.4, "m": 2.0})
    np.testing.assert_allclose(a.z, ref.z, rtol=0, atol=1e-9)
    with pytest.raises(ukdyn.ParameterError):
        comp.rollout(q0, qd0, t_final=0.5, dt=5e-3, params={"mass": 2.0})


def test_constrained_pendulum_compiled_pure_simulate(rod_pendulum):
    s = rod_pendulum
    comp = fast.compile_system(s, backend="numba")
    pure = fast.compile_system(s, backend="python")
    q0, qd0 = [0.7 * np.sin(0.4), -0.7 * np.cos(0.4)], [0.3 * np.cos(0.4), 0.3 * np.sin(0.4)]
    a = comp.rollout(q0, qd0, t_final=1.0, dt=1e-2)
    b = pure.rollout(q0, qd0, t_final=1.0, dt=1e-2)
    np.testing.assert_allclose(a.z, b.z, rtol=1e-12, atol=1e-14)
    ref = ukdyn.simulate(s, q0, qd0, t_final=1.0, dt=1e-2)
    np.testing.assert_allclose(a.z, ref.z, rtol=0, atol=1e-12)
    zd, _ = pure.rhs(0.0, np.r_[q0, qd0])
    np.testing.assert_allclose(zd[2:], ukdyn.forward_dynamics(s, 0.0, q0, qd0).qdd, rtol=1e-13, atol=1e-14)


def test_dense_mass_matrix_double_pendulum_pure_vs_simulate():
    c = ukdyn.coordinates("a b")
    a, b = c.q
    ad, bd = c.qd
    m1, m2, l1, l2, g = sp.symbols("m1 m2 l1 l2 g", positive=True)
    M = sp.Matrix([[(m1 + m2) * l1**2, m2 * l1 * l2 * sp.cos(a - b)], [m2 * l1 * l2 * sp.cos(a - b), m2 * l2**2]])
    Q = sp.Matrix([-m2 * l1 * l2 * sp.sin(a - b) * bd**2 - (m1 + m2) * g * l1 * sp.sin(a),
                   m2 * l1 * l2 * sp.sin(a - b) * ad**2 - m2 * g * l2 * sp.sin(b)])
    s = ukdyn.MechanicalSystem(coords=c, mass_matrix=M, forces=Q,
                               parameters={"m1": 1.0, "m2": 0.5, "l1": 1.0, "l2": 0.8, "g": 9.81})
    pure = fast.compile_system(s, backend="python")
    r = pure.rollout([1.0, -0.5], [0.0, 0.2], t_final=1.0, dt=1e-2)
    ref = ukdyn.simulate(s, [1.0, -0.5], [0.0, 0.2], t_final=1.0, dt=1e-2)
    np.testing.assert_allclose(r.z, ref.z, rtol=0, atol=1e-11)


def test_missing_backend_falls_back_with_notice(monkeypatch, rod_pendulum):
    from ukdyn.fast import system as fs

    from ukdyn.fast import cbackend

    monkeypatch.setattr(fs, "available_backends", lambda: ("python",))
    monkeypatch.setattr(cbackend, "c_compiler", lambda: None)  # with a C compiler "auto" is the C rollout
    monkeypatch.setattr(fs, "_NOTICED", set())
    s = rod_pendulum
    with pytest.warns(fast.BackendNotice) as rec:
        cs = fast.compile_system(s, backend="auto")
    assert len(rec) == 1 and "\n" not in str(rec[0].message)
    assert cs.backend == "python"
    assert cs.rollout([0.0, -0.7], [0.1, 0.0], t_final=0.1, dt=1e-2).success


def test_batch_chunk_failure_and_remainder(paper):
    """Rollouts run in SIMD chunks; a failing rollout is rerun alone and its failure reported
    for that rollout only, the others (and the partial last chunk) are unchanged."""
    _, _, plan, comp, pure = paper
    q0, qd0 = plan.initial_state()
    izz = np.array([0.0625, -1.0, 0.07, 0.0625, 0.05])  # I_zz < 0: mass matrix not positive definite
    batch = comp.rollout_batch(q0, qd0, t_final=0.2, dt=5e-3, params={"I_zz": izz})
    assert batch.status.tolist() == [0, 4, 0, 0, 0]
    assert np.isnan(batch.z_final[1]).all() and np.isnan(batch.rms["y"][1])
    for i in (0, 2, 3, 4):
        single = pure.rollout(q0, qd0, t_final=0.2, dt=5e-3, params={"I_zz": izz[i]})
        np.testing.assert_allclose(batch.z_final[i], single.z[-1], rtol=1e-12, atol=1e-14)
        assert batch.rms["y"][i] == pytest.approx(single.rms["y"], rel=1e-12)


def test_rollout_refuses_an_initial_state_off_the_constraints(rod_pendulum):
    """As ukdyn.simulate does: a rod of the wrong length is refused, not integrated silently."""
    s = rod_pendulum
    pure = fast.compile_system(s, backend="python")
    q_bad, qd0 = [0.5, -0.5], [0.0, 0.0]  # |q| = 0.71, the rod is 0.7 m long
    with pytest.raises(ukdyn.ConstraintError, match="violates the plant's position constraints"):
        pure.rollout(q_bad, qd0, t_final=0.1, dt=1e-2)
    with pytest.raises(ukdyn.ConstraintError):
        ukdyn.simulate(s, q_bad, qd0, t_final=0.1, dt=1e-2)
    assert pure.rollout(q_bad, qd0, t_final=0.1, dt=1e-2, check_initial=False).success
