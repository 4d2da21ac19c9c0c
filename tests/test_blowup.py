"""No silent wrong answer: a diverged run ends with a failure status, in simulate and compiled.

The 1 m pendulum with dt = 100 s used to report status 0 with its bob 10¹³ m away.  A blow-up is
Status.BLOWUP (7) and constraint drift Status.DRIFT (8) everywhere: simulate (which said -2 for
both before the one status enum), the compiled rollout (which raised) and the compiled batch.
"""

import numpy as np
import pytest
import sympy as sp

import ukdyn
from ukdyn import fast
from ukdyn.status import Status
from ukdyn.errors import DivergenceError, NonFiniteError
from ukdyn.systems.pendulum import simple_pendulum, simple_pendulum_state


@pytest.fixture(scope="module")
def pend():
    s = simple_pendulum()
    q0, qd0 = simple_pendulum_state(s, 1.0, 0.0)
    return s, q0, qd0


def test_large_step_blows_up_with_status(pend):
    s, q0, qd0 = pend
    r = ukdyn.simulate(s, q0, qd0, t_final=100, dt=100)
    assert r.status is Status.BLOWUP and r.status == 7 and not r.success
    assert "t = 100" in r.message and "||z||" in r.message and "smaller dt" in r.message
    d = r.info["divergence"]
    assert d["t"] == 100.0 and d["value"] > 1e13 and d["limit"] == pytest.approx(1e8)
    # the result ends at the diverged grid point, and it is the state that was computed
    assert r.t.tolist() == [0.0, 100.0]
    off = ukdyn.simulate(s, q0, qd0, t_final=100, dt=100, drift_tol=None, blowup=None)
    assert off.status == 0  # the old behaviour, only when asked for
    np.testing.assert_array_equal(r.z, off.z)
    assert np.linalg.norm(r.q[-1]) > 1e12


def test_drift_ends_run_with_time_and_quantity(pend):
    s, q0, qd0 = pend
    r = ukdyn.simulate(s, q0, qd0, t_final=20, dt=0.1)
    assert r.status is Status.DRIFT
    d = r.info["divergence"]
    assert d["quantity"].startswith(("|f|", "|g|")) and d["value"] > d["limit"] == pytest.approx(1e-2)
    assert r.t[-1] == pytest.approx(d["t"]) and r.t[-1] < 20
    assert "stabilization" in r.message and "smaller dt" in r.message
    # the monitored quantity is the recorded residual: just below the limit one row before
    res = r.residual_f if d["quantity"].startswith("|f|") else r.residual_g
    assert np.abs(res[-1]).max() == pytest.approx(d["value"], rel=1e-12)
    assert np.abs(res[:-1]).max() <= d["limit"]
    # a looser tolerance lets the same run go further
    r2 = ukdyn.simulate(s, q0, qd0, t_final=20, dt=0.1, drift_tol=0.1)
    assert r2.t[-1] > r.t[-1]


def test_normal_run_unaffected(pend):
    s, q0, qd0 = pend
    r = ukdyn.simulate(s, q0, qd0, t_final=0.4, dt=1e-3)
    off = ukdyn.simulate(s, q0, qd0, t_final=0.4, dt=1e-3, drift_tol=None, blowup=None)
    assert r.status == 0 and r.message == "integration finished" and r.info == {}
    for a in ("t", "q", "qd", "qdd", "lam", "Qc", "residual_f", "residual_g", "residual_acc"):
        np.testing.assert_array_equal(getattr(r, a), getattr(off, a))
    assert np.abs(r.residual_f).max() < 1e-9


def test_scipy_method_checked_too(pend):
    s, q0, qd0 = pend
    r = ukdyn.simulate(s, q0, qd0, t_final=4, dt=0.5, method="RK23", ode_rtol=0.5, ode_atol=0.5,
                       drift_tol=1e-4)
    assert r.status is Status.DRIFT and r.t[-1] <= 4


def test_violated_start_on_purpose_is_not_drift(pend):
    # check_initial=False keeps a constant violation (index-one form): the monitor measures the change
    s, q0, qd0 = pend
    r = ukdyn.simulate(s, 1.05 * q0, qd0, t_final=0.3, dt=1e-3, check_initial=False)
    assert r.status == 0 and np.abs(r.residual_f).min() > 0.04


def test_unconstrained_blowup():
    c = ukdyn.coordinates("x")
    (x,), _ = c.q, c.qd
    k = sp.Symbol("k", positive=True)
    s = ukdyn.MechanicalSystem(coords=c, mass_matrix=sp.Matrix([[1]]), forces=sp.Matrix([-k * x]),
                               parameters={"k": 100.0})
    r = ukdyn.simulate(s, [1.0], [0.0], t_final=50, dt=0.5)  # ω dt = 5: RK4 unstable
    assert r.status is Status.BLOWUP and "||z||" in r.info["divergence"]["quantity"]
    assert r.t[-1] < 50


@pytest.mark.parametrize("kw", [{"drift_tol": 0.0}, {"drift_tol": -1.0}, {"drift_tol": float("nan")},
                                {"drift_tol": "1e-2"}, {"blowup": 1.0}, {"blowup": float("inf")}])
def test_bad_tolerances_refused(pend, kw):
    s, q0, qd0 = pend
    with pytest.raises((ValueError, TypeError), match="drift_tol|blowup"):
        ukdyn.simulate(s, q0, qd0, t_final=1, dt=0.5, **kw)


# ------------------------------------------------------------------ compiled rollouts
@pytest.fixture(scope="module")
def compiled(pend, tmp_path_factory):
    s = pend[0]
    return fast.compile_system(s, backend="python", cache=False)


def test_compiled_rollout_blowup_fails(pend, compiled):
    _, q0, qd0 = pend
    r = compiled.rollout(q0, qd0, t_final=300, dt=100)
    assert r.status is Status.BLOWUP and not r.success
    assert r.message.startswith("at t = 100: the state blew up") and "smaller dt" in r.message
    # the result ends at the blown-up grid point, which simulate reports too (same state, same step)
    ref = ukdyn.simulate(pend[0], q0, qd0, t_final=300, dt=100)
    assert r.t.tolist() == ref.t.tolist() == [0.0, 100.0]
    np.testing.assert_allclose(r.z, ref.z, rtol=1e-12)
    with pytest.raises(DivergenceError, match=r"at t = 100: the state blew up") as ei:
        r.raise_for_status()
    assert isinstance(ei.value, NonFiniteError)
    b = compiled.rollout_batch(np.tile(q0, (3, 1)), qd0, t_final=300, dt=100)
    assert b.status.tolist() == [7, 7, 7] and b.fail_time.tolist() == [100.0] * 3
    assert "blew up" in b.messages[7] and np.isnan(b.z_final).all()


def test_compiled_drift_fails_like_simulate(pend, compiled):
    # dt = 0.1 on the 1 m pendulum: bounded but drifting; code 8 at the grid point where simulate stops
    s, q0, qd0 = pend
    ref = ukdyn.simulate(s, q0, qd0, t_final=20, dt=0.1)
    d = ref.info["divergence"]
    assert ref.status is Status.DRIFT and d["quantity"].startswith("|f|")
    r = compiled.rollout(q0, qd0, t_final=20, dt=0.1)
    assert r.status is Status.DRIFT and r.message.startswith(f"at t = {d['t']:.6g}: constraint drift")
    assert "smaller dt" in r.message and r.t[-1] == d["t"] and np.isnan(list(r.rms.values())).all()
    b = compiled.rollout_batch(np.tile(q0, (2, 1)), qd0, t_final=20, dt=0.1)
    assert b.status.tolist() == [8, 8] and b.fail_time.tolist() == [d["t"]] * 2


def test_compiled_normal_run_unaffected(pend, compiled):
    _, q0, qd0 = pend
    r = compiled.rollout(q0, qd0, t_final=0.4, dt=1e-3)
    ref = ukdyn.simulate(pend[0], q0, qd0, t_final=0.4, dt=1e-3)
    assert r.status == 0
    np.testing.assert_allclose(r.z, ref.z, rtol=0, atol=1e-13)


@pytest.mark.slow
def test_compiled_numba_blowup_fails(pend):
    pytest.importorskip("numba")
    s, q0, qd0 = pend
    cs = fast.compile_system(s, backend="numba", cache=False)
    r = cs.rollout(q0, qd0, t_final=100, dt=100)
    assert r.status is Status.BLOWUP and r.message.startswith("at t = 100")
    # the SIMD batch flags the lane and the scalar rerun names code 7; a good lane is unaffected
    Q0 = np.array([q0] * 9)
    QD0 = np.array([qd0] * 9)
    b = cs.rollout_batch(Q0, QD0, t_final=100, dt=100)
    assert b.status.tolist() == [7] * 9
    drift = cs.rollout_batch(Q0, QD0, t_final=20, dt=0.1)  # code 8 from the lanes' drift flag
    assert drift.status.tolist() == [8] * 9 and drift.fail_time.tolist() == [3.5] * 9
    ok = cs.rollout_batch(Q0, QD0, t_final=1, dt=1e-2)
    assert ok.status.tolist() == [0] * 9
    np.testing.assert_array_equal(ok.z_final[0], cs.rollout(q0, qd0, t_final=1, dt=1e-2).z[-1])


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
def test_compiled_non_finite_keeps_its_code():
    c = ukdyn.coordinates("x")
    (x,) = c.q
    k = sp.Symbol("k", positive=True)
    s = ukdyn.MechanicalSystem(coords=c, mass_matrix=sp.Matrix([[1]]), forces=sp.Matrix([-k * x]),
                               parameters={"k": 1.0})
    cs = fast.compile_system(s, backend="python", cache=False)
    r = cs.rollout([1.0], [0.0], t_final=1.0, dt=0.1, params={"k": float("inf")})
    assert r.status is Status.NON_FINITE and "NaN/inf" in r.message
    with pytest.raises(NonFiniteError, match="NaN/inf") as ei:
        r.raise_for_status()
    assert not isinstance(ei.value, DivergenceError)
    b = cs.rollout_batch([[1.0], [1.0]], [0.0], t_final=1.0, dt=0.1, params={"k": np.array([1.0, np.inf])})
    assert b.status.tolist() == [0, 6]
