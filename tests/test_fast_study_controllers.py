"""numba ports of the study's controllers (ukdyn.fast.study.controllers) against the Python objects.

Every port is compared with the object it ports on random states and times, bit for bit
(``np.array_equal``: the ports replicate the operation order, numpy's BLAS products and LAPACK's
2 × 2 solve); the saturation cases (limits active and not, caps binding, the lateral clip of
LateralErrorBound active) are counted so that each branch is known to be exercised.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

pytest.importorskip("numba")

from ukdyn.control import SampledFeedback  # noqa: E402
from ukdyn.control.baselines import DFLTracking, KanayamaTracking, computed_torque, reference_velocities  # noqa: E402
from ukdyn.control.linear import LQRTracking  # noqa: E402
from ukdyn.control import saturation as sat  # noqa: E402
from ukdyn.fast.study import controllers as C  # noqa: E402
from ukdyn.planning import paper_eight, paper_ellipse  # noqa: E402
from ukdyn.robots.unicycle_robustness import LQR_Q, LQR_R, default_plant  # noqa: E402

H = 5e-3
N = 40  # 0.2 s of the plans: the tables' rows j = 0..80
FLOATS = st.floats(-1e3, 1e3, allow_nan=False, allow_infinity=False)


@pytest.fixture(scope="module")
def plant():
    return default_plant()


@pytest.fixture(scope="module", params=["ellipse", "eight"])
def plan(request):
    return paper_ellipse() if request.param == "ellipse" else paper_eight()


def _matrices(plant, t, q, qd):
    p = plant.nominal
    z = np.concatenate([q, qd])
    return (
        np.ascontiguousarray(plant.mass_matrix(t, q, p), float),
        np.ascontiguousarray(plant.forces(t, z, p), float),
        np.ascontiguousarray(plant.input_matrix(t, q, p), float),
    )


def _state(plan, t, rng, pos=0.2, head=0.3, vel=0.3):
    q0, qd0 = plan.state(t)
    return q0 + rng.standard_normal(3) * [pos, pos, head], qd0 + rng.standard_normal(3) * vel


def _study_bound(plant, torque_limit):
    """The bound of make_controller's ``-bounded`` designs."""
    p = dict(zip(plant.parameter_names, plant.nominal))
    return sat.CorrectionBound(
        channels=sat.unicycle_channels(p["R"], p["L"]),
        caps=sat.UNICYCLE_CORRECTION_CAPS,
        torque_limit=torque_limit,
        relative=sat.RELATIVE_CAP,
        speed_scale=sat.CAP_SPEED,
    )


# --- grid ---------------------------------------------------------------------------------------


def test_grid_times_are_the_rollouts_step_and_mid_stage_times():
    t0 = 0.3
    ts = C.grid_times(t0, H, 500)
    tk = t0 + H * np.arange(501)  # control.closed_loop.rollout
    assert ts.shape == (1001,)
    assert np.array_equal(ts[0::2], tk)
    assert all(ts[2 * k + 1] == tk[k] + 0.5 * H for k in range(500))  # integrators.rk4_step
    with pytest.raises(ValueError, match="number of steps N"):
        C.grid_times(0.0, H, -1)
    with pytest.raises(ValueError, match="step h"):
        C.grid_times(0.0, 0.0, 3)


# --- CorrectionBound ----------------------------------------------------------------------------


@given(a0=FLOATS, a1=FLOATS, b0=FLOATS, b1=FLOATS, limit=st.floats(0.1, 500.0), margin=st.floats(0.05, 1.0))
def test_authority_scale_equals_python(a0, a1, b0, b1, limit, margin):
    uf, du = np.array([a0, a1]), np.array([b0, b1])
    assert C.authority_scale(uf, du, limit, margin) == sat.authority_scale(uf, du, limit, margin=margin)


def test_authority_scale_cases():
    uf = np.array([1.0, -0.5])
    assert C.authority_scale(uf, np.array([0.1, 0.1]), 2.0, 0.98) == 1.0  # inactive
    a = C.authority_scale(uf, np.array([3.0, 0.0]), 2.0, 0.98)
    assert a == (1.96 - 1.0) / 3.0 == sat.authority_scale(uf, np.array([3.0, 0.0]), 2.0, margin=0.98)  # binding
    assert C.authority_scale(np.array([2.5, 0.0]), np.array([1.0, 1.0]), 2.0, 0.98) == 0.0  # u_ff alone too large


BOUNDS = {
    "study, limit 2": lambda pl: _study_bound(pl, 2.0),
    "study, no limit": lambda pl: _study_bound(pl, None),
    "caps only": lambda pl: sat.CorrectionBound(caps=(0.5, 0.2), relative=0.3),
    "limit only": lambda pl: sat.CorrectionBound(torque_limit=1.5),
    "none": lambda pl: None,
}


@pytest.mark.parametrize("which", sorted(BOUNDS))
def test_bound_cap_and_scale_equal_python(plant, which):
    bound = BOUNDS[which](plant)
    par = C.bound_params(bound)
    rng = np.random.default_rng(14)
    work, out = np.zeros(C.WORK_SIZE), np.empty(2)
    capped = scaled = zeroed = 0
    for _ in range(120):
        du = rng.standard_normal(2) * 10.0 ** rng.uniform(-2, 2)
        uf = rng.standard_normal(2) * 10.0 ** rng.uniform(-1, 0.5)
        speed = abs(rng.standard_normal()) * 3.0
        assert C.bound_cap(du, uf, speed, par, out, work) == C.OK
        ref = du if bound is None else bound.cap(du, uf, speed)
        assert np.array_equal(out, ref)
        capped += not np.array_equal(ref, du)
        assert C.bound_scale(uf, du, par, out) == C.OK
        ref = du if bound is None else bound.scale(uf, du)
        assert np.array_equal(out, ref)
        scaled += not np.array_equal(ref, du)
        zeroed += not np.any(ref)
    if bound is not None and bound.caps is not None:
        assert 15 < capped < 120  # caps binding and not
    if bound is not None and bound.torque_limit is not None:
        assert 5 < scaled < 120 and zeroed > 0  # α < 1, α = 0 and α = 1 all occur
    else:
        assert scaled == 0


def test_bound_cap_defaults_are_zero_feedforward_and_speed(plant):
    bound = _study_bound(plant, None)
    par = C.bound_params(bound)
    out, du = np.empty(2), np.array([30.0, -4.0])
    C.bound_cap(du, np.zeros(2), 0.0, par, out)  # work omitted: allocated
    assert np.array_equal(out, bound.cap(du))


def test_bound_params_refuses_other_objects():
    with pytest.raises(TypeError, match="CorrectionBound"):
        C.bound_params("caps")


# --- LQRTracking, LateralErrorBound, SampledFeedback's correction -------------------------------


@pytest.fixture(scope="module")
def lqr(plant, plan):
    """A sampled-design LQRTracking on 0.2 s of the plan, with the exact inverse dynamics of the
    plan as feedforward (computed torque with the planned accelerations)."""

    def ff(t, q, qd):
        r = reference_velocities(plan, t)
        return computed_torque(plant, t, q, qd, r["v_d"], r["w_d"])

    law = LQRTracking(plant=plant, feedforward=ff, plan=plan, Q=LQR_Q, R=LQR_R, t_final=plan.t0 + N * H, sample_time=H)
    law.gains  # noqa: B018
    return law


@pytest.mark.parametrize("bounded", [False, True])
def test_lqr_law_equals_python(lqr, plan, bounded):
    law = sat.LateralErrorBound(lqr) if bounded else lqr
    tab, par = C.lqr_data(law, plan.t0, H, N)
    ts = C.grid_times(plan.t0, H, N)
    rng = np.random.default_rng(3)
    work, out = np.zeros(C.WORK_SIZE), np.empty(2)
    clipped = 0
    for _ in range(80):
        j = int(rng.integers(0, 2 * N + 1))
        t = float(ts[j])
        q, qd = _state(plan, t, rng)
        assert C.lqr_law(j, q, qd, tab, par, work, out) == C.OK
        assert np.array_equal(out, law(t, q, qd))
        if bounded:
            z = lqr.reference_state(t)
            clipped += abs(-math.sin(z[2]) * (q[0] - z[0]) + math.cos(z[2]) * (q[1] - z[1])) > law.bound(t)
    if bounded:
        assert 8 < clipped < 72  # the clip active and not


@pytest.mark.parametrize("variant", ["lqr", "lqr-bounded, limit 2", "lqr, limit 2", "lqr-bounded, delay 1"])
def test_lqr_sample_equals_sampled_feedback(lqr, plant, plan, variant):
    bounded = variant.startswith("lqr-bounded")
    limit = 2.0 if "limit" in variant else None
    delay = 1 if "delay" in variant else 0
    bound = _study_bound(plant, limit) if bounded else (sat.CorrectionBound(torque_limit=limit) if limit else None)
    law = sat.LateralErrorBound(lqr) if bounded else lqr
    sf = SampledFeedback(
        law, plan.state, bound=bound, delay_steps=delay, predictor=plant if delay else None, sample_time=H if delay else None
    )
    tab, par = C.lqr_data(sf, plan.t0, H, N - delay)  # a delayed design samples at t_k + dΔt
    bpar = C.bound_params(bound)
    ts = C.grid_times(plan.t0, H, N)
    rng = np.random.default_rng(5)
    work, out, kept = np.zeros(C.WORK_SIZE), np.empty(2), np.empty(2)
    capped = 0
    for _ in range(40):
        k = int(rng.integers(0, N - delay + 1))
        t = float(ts[2 * k])
        q, qd = _state(plan, t, rng)
        if delay:
            pending = [rng.standard_normal(2)]
            ref = sf.sample(t, q, qd, pending=pending)
            z = sf.predict(t, q, qd, pending)
            q, qd = z[:3], z[3:]
        else:
            ref = sf.sample(t, q, qd)
        assert C.lqr_sample(2 * k, q, qd, tab, par, bpar, work, out) == C.OK
        assert np.array_equal(out, ref)
        C.lqr_correction(2 * k, q, qd, tab, par, work, kept)
        capped += not np.array_equal(kept, out)
        if bound is None:
            assert np.array_equal(kept, ref)
    if bounded:
        assert capped > 2  # the caps bind on some samples


def test_lqr_data_rows_equal_the_python_objects(lqr, plan):
    leb = sat.LateralErrorBound(lqr)
    sf = SampledFeedback(leb, plan.state, delay_steps=2, predictor=lqr.plant, sample_time=H)
    tab, par = C.lqr_data(sf, plan.t0, H, N)
    assert par.tolist() == [3, 2, 1]
    for j, tj in enumerate(C.grid_times(plan.t0, H, N)):
        t = float(tj) + 2 * H  # SampledFeedback's lead d Δt
        z = lqr.reference_state(t)
        assert np.array_equal(tab[j, 0:2], sf.feedforward(t))
        assert tab[j, 2] == float(np.linalg.norm(plan.state(t)[1][:2]))
        assert np.array_equal(tab[j, 3:9], z)
        assert np.array_equal(tab[j, 9:21], lqr.gain(t).ravel())
        assert tab[j, 21:23].tolist() == [-math.sin(z[2]), math.cos(z[2])]
        assert tab[j, 23] == leb.bound(t)
    plain, par = C.lqr_data(lqr, plan.t0, H, N, feedforward=tab[:, :2] + 1.0)
    assert par[2] == 0.0 and np.all(plain[:, 23] == math.inf)
    assert np.array_equal(plain[:, :2], tab[:, :2] + 1.0)
    with pytest.raises(ValueError, match="feedforward must have shape"):
        C.lqr_data(lqr, plan.t0, H, N, feedforward=np.zeros((N, 2)))
    with pytest.raises(TypeError, match="LQRTracking"):
        C.lqr_data(object(), plan.t0, H, N)


# --- computed torque, Kanayama, DFL -------------------------------------------------------------


@pytest.fixture(scope="module")
def baselines(plant, plan):
    kan, dfl = KanayamaTracking(plant, plan), DFLTracking(plant, plan)
    return kan, C.kanayama_data(kan, plan.t0, H, N), dfl, C.dfl_data(dfl, plan.t0, H, N)


@given(
    j=st.integers(0, 2 * N),
    seed=st.integers(0, 2**32 - 1),
    scale=st.sampled_from([1e-3, 0.05, 0.3, 1.0]),
    slow=st.booleans(),
)
def test_kanayama_and_dfl_equal_python(plant, plan, baselines, j, seed, scale, slow):
    kan, (ktab, kpar), dfl, (dtab, dpar) = baselines
    t = float(C.grid_times(plan.t0, H, N)[j])
    rng = np.random.default_rng(seed)
    q, qd = _state(plan, t, rng, pos=scale, head=scale, vel=scale)
    if slow:  # near standstill: DFL's speed floor
        qd = rng.standard_normal(3) * 0.01
    M, Qf, B = _matrices(plant, t, q, qd)
    work, out = np.zeros(C.WORK_SIZE), np.empty(2)
    assert C.kanayama_law(j, q, qd, ktab, kpar, M, Qf, B, work, out) == C.OK
    assert np.array_equal(out, kan(t, q, qd))
    assert C.dfl_law(j, q, qd, dtab, dpar, M, Qf, B, work, out) == C.OK
    assert np.array_equal(out, dfl(t, q, qd))


def test_dfl_at_zero_speed_takes_the_plans_sign(plant, plan, baselines):
    _, _, dfl, (dtab, dpar) = baselines
    t = float(C.grid_times(plan.t0, H, N)[6])
    q, _ = plan.state(t)
    qd = np.zeros(3)
    M, Qf, B = _matrices(plant, t, q, qd)
    out = np.empty(2)
    assert C.dfl_law(6, q, qd, dtab, dpar, M, Qf, B, np.zeros(C.WORK_SIZE), out) == C.OK
    assert np.array_equal(out, dfl(t, q, qd))


def test_kanayama_infinite_heading_is_reported(plant, plan, baselines):
    kan, (ktab, kpar), _, _ = baselines
    q, qd = np.array([0.0, 0.0, math.inf]), np.zeros(3)
    with pytest.raises(ValueError):
        math.remainder(ktab[0, 2] - q[2], 2 * math.pi)  # what the Python law meets
    M, Qf, B = np.eye(3), np.zeros(3), np.ones((3, 2))
    assert C.kanayama_law(0, q, qd, ktab, kpar, M, Qf, B, np.zeros(C.WORK_SIZE), np.empty(2)) == C.NON_FINITE_HEADING


@given(x=st.floats(-1e6, 1e6), k=st.integers(-3, 3))
def test_remainder_is_cpythons(x, k):
    assert C._remainder(x, 2 * math.pi) == math.remainder(x, 2 * math.pi)
    y = k * math.pi  # halfway cases: round half to even
    assert C._remainder(y, 2 * math.pi) == math.remainder(y, 2 * math.pi)


def test_solve2_is_lapacks_including_singular():
    rng = np.random.default_rng(11)
    out = np.empty(2)
    for _ in range(300):
        A = rng.standard_normal((2, 2)) * np.exp(rng.standard_normal((2, 2)) * 2)
        b = rng.standard_normal(2)
        assert C._solve2(A[0, 0], A[0, 1], A[1, 0], A[1, 1], b[0], b[1], out) == C.OK
        assert np.array_equal(out, np.linalg.solve(A, b))
    for A in (np.zeros((2, 2)), np.array([[1.0, 2.0], [2.0, 4.0]]), np.array([[0.0, 1.0], [0.0, 3.0]])):
        with pytest.raises(np.linalg.LinAlgError):
            np.linalg.solve(A, np.ones(2))
        assert C._solve2(A[0, 0], A[0, 1], A[1, 0], A[1, 1], 1.0, 1.0, out) == C.SINGULAR


def test_builders_refuse_other_laws(plant, plan, baselines):
    kan, _, dfl, _ = baselines
    with pytest.raises(TypeError, match="KanayamaTracking"):
        C.kanayama_data(dfl, plan.t0, H, N)
    with pytest.raises(TypeError, match="DFLTracking"):
        C.dfl_data(kan, plan.t0, H, N)


# --- SampledFeedback around any law -------------------------------------------------------------


@pytest.mark.parametrize("variant", ["kanayama, limit 2", "lqr-bounded, limit 2", "lqr-bounded, delay 1", "lqr"])
def test_sampled_correction_and_apply_equal_sampled_feedback(lqr, plant, plan, variant):
    delay = 1 if "delay" in variant else 0
    limit = 2.0 if "limit" in variant else None
    if variant.startswith("kanayama"):
        law, bound = KanayamaTracking(plant, plan), sat.CorrectionBound(torque_limit=limit)
    else:
        bounded = variant.startswith("lqr-bounded")
        law = sat.LateralErrorBound(lqr) if bounded else lqr
        bound = _study_bound(plant, limit) if bounded else None
    sf = SampledFeedback(
        law, plan.state, bound=bound, delay_steps=delay, predictor=plant if delay else None, sample_time=H if delay else None
    )
    tab, bpar = C.sampled_data(sf, plan.t0, H, N - delay)
    ts = C.grid_times(plan.t0, H, N)
    lead = delay * H
    rng = np.random.default_rng(8)
    work, out = np.zeros(C.WORK_SIZE), np.empty(2)
    worst = 0.0
    for _ in range(30):
        k = int(rng.integers(0, N - delay))
        t = float(ts[2 * k])
        q, qd = _state(plan, t, rng)
        if delay:
            pending = [rng.standard_normal(2)]
            held = sf.sample(t, q, qd, pending=pending)
            z = sf.predict(t, q, qd, pending)
            u = np.asarray(law(t + lead, z[:3], z[3:]), float)
        else:
            held = sf.sample(t, q, qd)
            u = np.asarray(law(t, q, qd), float)
        assert C.sampled_correction(2 * k, u, tab, bpar, work, out) == C.OK
        assert np.array_equal(out, held)
        for s, (dj, tt) in enumerate(((0, t), (1, t + 0.5 * H), (1, t + 0.5 * H), (2, t + H))):
            assert C.sampled_apply(2 * k + dj, held, tab, bpar, out) == C.OK
            ref = sf.apply(tt, held)
            if s < 3:
                assert np.array_equal(out, ref)
            else:  # row 2k + 2 is at t_{k+1}, the rollout's stage 3 at t_k + h: equal or one ulp of t apart
                worst = max(worst, float(np.max(np.abs(out - ref) / np.maximum(np.abs(ref), 1e-300))))
    assert worst <= 1e-12


def test_sampled_data_refuses_a_plain_law_and_takes_a_feedforward(plant, plan):
    with pytest.raises(TypeError, match="SampledFeedback"):
        C.sampled_data(KanayamaTracking(plant, plan), plan.t0, H, N)
    sf = SampledFeedback(KanayamaTracking(plant, plan), plan.state)
    tab, _ = C.sampled_data(sf, plan.t0, H, N)
    given, _ = C.sampled_data(sf, plan.t0, H, N, feedforward=tab[:, :2])
    assert np.array_equal(given, tab)
    with pytest.raises(ValueError, match="feedforward must have shape"):
        C.sampled_data(sf, plan.t0, H, N, feedforward=tab[1:, :2])


# --- the engine's entry point, with the compiled plant -------------------------------------------


def test_port_law_with_the_compiled_plant_equals_python(lqr, plant, plan):
    from ukdyn.fast.study.plant_kernel import compile_plant

    pk = compile_plant(plant, backend="numba")
    law = C.port_law(pk)
    assert C.port_law(pk) is law  # one per plant
    laws = [KanayamaTracking(plant, plan), DFLTracking(plant, plan), sat.LateralErrorBound(lqr)]
    data = [C.port_data(obj, plan.t0, H, N) for obj in laws]
    ts = C.grid_times(plan.t0, H, N)
    rng = np.random.default_rng(21)
    out = np.empty(2)
    worst = 0.0
    for _ in range(40):
        j = int(rng.integers(0, 2 * N + 1))
        t = float(ts[j])
        q, qd = _state(plan, t, rng)
        zz = np.concatenate([q, qd])
        for obj, (tab, prm) in zip(laws, data):
            assert law(t, j, zz, tab, prm, out) == C.OK
            ref = obj(t, q, qd)
            worst = max(worst, float(np.max(np.abs(out - ref)) / np.max(np.abs(ref))))
    assert worst <= 1e-13  # the compiled plant's M, Q, B_u are within 1e-13 of ParametricPlant's
    with pytest.raises(ValueError, match="numba plant kernels"):
        C.port_law(compile_plant(plant, backend="python"))
