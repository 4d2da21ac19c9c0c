"""One status vocabulary: every code a kernel or an integrator can produce is a Status member with a
hint; the same failure gives the same member in simulate, control.rollout and the compiled rollouts;
the tracking metrics are a dataclass that round-trips through the dict of the study's files."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import sympy as sp

import ukdyn
from ukdyn import errors, fast
from ukdyn.control import ParametricPlant, Rollout, TrackingMetrics, rollout, tracking_metrics
from ukdyn.fast.codegen import ERRORS
from ukdyn.status import INPUT_ERRORS, Status, status_of_exception
from ukdyn.sweep.engines import STATUS as SWEEP_STATUS
from ukdyn.systems.pendulum import simple_pendulum, simple_pendulum_state


# ------------------------------------------------------------------ the vocabulary
def test_every_kernel_code_is_a_member_with_its_exception_and_a_hint():
    # the compiled kernels' table (codes 1-8) and its exception classes
    for code, (cls_name, text) in ERRORS.items():
        st = Status(code)
        assert st.exception is getattr(errors, cls_name), code
        assert st.message and st.hint, code
        # one source of texts: the kernel's text is the member's message and hint
        assert text.startswith(st.message) and text.endswith(f"; {st.hint}"), code
    assert sorted(ERRORS) == [int(st) for st in Status if st > 0]
    # the Python codes: simulate (0, -1 scipy stopped), rollout (-2 left the plan), the sweep's columns
    for code in (0, -1, -2, *SWEEP_STATUS):
        assert Status(code) == code
    for st in Status:
        assert st.message
        assert bool(st.hint) == (st is not Status.SUCCESS), st
        assert issubclass(st.exception, errors.UkdynError)
    assert [m.name for m in Status if m.diverged] == ["DIVERGED", "BLOWUP", "DRIFT"]


def test_an_unknown_code_is_refused_with_the_list():
    with pytest.raises(errors.ArgumentError, match=r"99 is not a ukdyn status code; the codes are \[-2, -1, 0, 1"):
        Status(99)


@pytest.mark.parametrize("exc, expected", [
    (errors.DivergenceError("x"), Status.BLOWUP),
    (errors.NonFiniteError("x"), Status.NON_FINITE),
    (errors.MassMatrixError("x"), Status.MASS_MATRIX),
    (errors.SingularConfigurationError("x"), Status.SINGULAR_CONFIGURATION),
    (errors.UnrealizableTrajectoryError("x"), Status.UNREALIZABLE),
    (errors.InconsistentConstraintsError("x"), Status.INCONSISTENT_CONSTRAINTS),
    (np.linalg.LinAlgError("x"), Status.FAILED),
    (OverflowError("x"), Status.FAILED),
    (errors.ShapeError("x"), None),  # bad input: raised, also during a run
    (errors.ArgumentError("x"), None),
    (errors.ParameterError("x"), None),
    (RuntimeError("a bug in a controller"), None),
    (ValueError("not from ukdyn"), None),
])
def test_exceptions_map_to_members_or_propagate(exc, expected):
    assert status_of_exception(exc) is expected
    if expected is not None and expected is not Status.FAILED:
        assert isinstance(exc, expected.exception)
    if isinstance(exc, INPUT_ERRORS):
        assert expected is None


# ------------------------------------------------------------------ same failure, same member
@pytest.fixture(scope="module")
def spring():
    """x'' = -k x + u with k = 100: RK4 with dt = 0.5 (ω dt = 5) is unstable, |x| grows ~ 8.5x per step."""
    c = ukdyn.coordinates("x")
    (x,) = c.q
    k = sp.Symbol("k", positive=True)
    return ukdyn.MechanicalSystem(coords=c, mass_matrix=sp.Matrix([[1]]), forces=sp.Matrix([-k * x]),
                                  parameters={"k": 100.0}, input_matrix=sp.Matrix([[1]]))


def test_blowup_is_the_same_member_everywhere(spring):
    kw = dict(t_final=50.0, dt=0.5)
    sim = ukdyn.simulate(spring, [1.0], [0.0], **kw)
    ro = rollout(ParametricPlant(spring), lambda t, q, qd: np.zeros(1), np.array([1.0]), np.array([0.0]), **kw)
    cs = fast.compile_system(spring, backend="python", cache=False)
    fr = cs.rollout([1.0], [0.0], **kw)
    batch = cs.rollout_batch([[1.0], [1.0]], [0.0], **kw)
    assert sim.status is ro.status is fr.status is Status.BLOWUP
    assert batch.statuses() == [Status.BLOWUP] * 2
    # detected at the same grid point, the first with ||z|| > 1e8 (the limit of each path)
    t_blow = sim.t[-1]
    assert fr.t[-1] == t_blow and batch.fail_time.tolist() == [t_blow] * 2
    assert np.isfinite(ro.z[ro.t == t_blow]).all() and np.isnan(ro.z[ro.t > t_blow]).all()
    assert np.linalg.norm(sim.z[-1]) > 1e8 >= np.linalg.norm(sim.z[-2])
    np.testing.assert_allclose(fr.z, sim.z, rtol=1e-12)
    np.testing.assert_allclose(ro.z[: sim.t.size], sim.z, rtol=1e-12)
    for r in (sim, ro, fr):
        assert not r.success and "smaller dt" in r.message
        with pytest.raises(errors.DivergenceError):
            r.raise_for_status()


def test_pendulum_blowup_same_member_in_simulate_and_compiled():
    s = simple_pendulum()
    q0, qd0 = simple_pendulum_state(s, 1.0, 0.0)
    sim = ukdyn.simulate(s, q0, qd0, t_final=100, dt=100)
    fr = fast.compile_system(s, backend="python", cache=False).rollout(q0, qd0, t_final=100, dt=100)
    assert sim.status is fr.status is Status.BLOWUP and sim.t.tolist() == fr.t.tolist() == [0.0, 100.0]


def test_a_failure_during_the_run_is_a_status_in_simulate_and_rollout(spring):
    """The controller's input turns NaN after t = 0.32 (inside the step from t = 0.3): simulate and
    rollout both end with NON_FINITE, the time in the message, the grid points before it kept."""
    def ctrl(t, q, qd):
        return np.array([np.nan if t > 0.32 else 0.0])

    kw = dict(t_final=1.0, dt=0.1)
    res = ukdyn.simulate(spring, [1.0], [0.0], controller=ctrl, **kw)
    ro = rollout(ParametricPlant(spring), ctrl, np.array([1.0]), np.array([0.0]), **kw)
    assert res.status is ro.status is Status.NON_FINITE
    assert res.t.size == 4 and res.t[-1] == pytest.approx(0.3) and "smaller dt" in res.message
    assert np.isfinite(res.q).all() and np.isfinite(res.qdd).all()
    np.testing.assert_allclose(ro.z[:4], res.z, rtol=1e-13)
    assert "NaN/inf" in ro.message and np.isnan(ro.z[5:]).all()
    for r in (res, ro):
        with pytest.raises(errors.NonFiniteError):
            r.raise_for_status()


def test_bad_input_still_raises_before_the_run(spring):
    with pytest.raises(errors.ShapeError):  # a controller of the wrong size: a programming error
        ukdyn.simulate(spring, [1.0], [0.0], t_final=0.1, dt=0.05, controller=lambda t, q, qd: np.zeros(2))
    with pytest.raises(errors.ArgumentError, match="blowup"):
        rollout(ParametricPlant(spring), lambda t, q, qd: np.zeros(1), np.array([1.0]), np.array([0.0]),
                t_final=0.1, dt=0.05, blowup=1.0)


def test_results_share_the_base_and_convert_ints():
    t = np.linspace(0.0, 1.0, 3)
    z = np.zeros((3, 2))
    ro = Rollout(t=t, z=z, zhat=z, u=np.zeros((3, 1)), u_demand=np.zeros((3, 1)), saturated=np.zeros(3, bool),
                 status=-2, message="diverged: test")
    assert ro.status is Status.DIVERGED and not ro.success and ro.hint == Status.DIVERGED.hint
    assert ro.q.shape == ro.qd.shape == (3, 1)
    d = ro.to_dict()
    assert d["status"] == -2 and d["status_name"] == "DIVERGED" and d["z"] is z
    with pytest.raises(errors.ArgumentError, match="status code"):
        Rollout(t=t, z=z, zhat=z, u=z, u_demand=z, saturated=np.zeros(3, bool), status=5.5, message="")


# ------------------------------------------------------------------ metrics
def _rollout_on_plan(plan, offset):
    t = np.linspace(0.0, 1.0, 11)
    ev = plan.evaluate(t)
    z = np.zeros((t.size, 6))
    z[:, 0], z[:, 1], z[:, 2] = ev["xi"] + offset, ev["eta"], ev["phi"]
    u = np.full((t.size, 2), 0.5)
    return Rollout(t=t, z=z, zhat=z, u=u, u_demand=u, saturated=np.zeros(t.size, bool), status=0, message="")


def test_metrics_round_trip_through_the_dict_and_json():
    plan = ukdyn.paper_ellipse()
    m = tracking_metrics(plan, _rollout_on_plan(plan, 0.02), divergence_error=1.0)
    assert isinstance(m, TrackingMetrics) and m.status is Status.SUCCESS and not m.failed and not m.diverged
    d = m.as_dict()
    assert list(d) == ["x_rms", "y_rms", "pos_rms", "final_error", "max_heading_error", "peak_torque",
                       "saturated_fraction", "failed", "max_error", "diverged", "effort", "peak_applied_torque",
                       "saturation_time", "settling_time"]
    assert all(type(v) is float for v in d.values()) and d["failed"] == 0.0 and d["diverged"] == 0.0
    assert TrackingMetrics.from_dict(json.loads(json.dumps(d)), status=m.status) == m
    # an analytic value: a constant 2 cm offset along x
    assert m.x_rms == pytest.approx(0.02, rel=1e-12) and m.max_error == pytest.approx(0.02, rel=1e-12)
    with pytest.raises(errors.ArgumentError, match="unknown keys \\['bogus'\\]"):
        TrackingMetrics.from_dict({**d, "bogus": 1.0})


def test_metrics_of_a_diverged_run():
    plan = ukdyn.paper_ellipse()
    m = tracking_metrics(plan, _rollout_on_plan(plan, 3.0), divergence_error=1.0)
    assert m.failed and m.diverged and m.status is Status.DIVERGED and m.pos_rms == math.inf
    d = m.as_dict()
    assert d["failed"] == 1.0 and d["diverged"] == 1.0
    assert TrackingMetrics.from_dict(d, status=m.status) == m
