"""Feedforward on the plan plus feedback sampled once per step (SampledFeedback)."""

import math

import numpy as np
import pytest

import ukdyn
from ukdyn.control import (Disturbances, FastLaw, ParametricPlant, SampledFeedback, SamplingError,
                           is_sampled, perturbed_initial_state, regular_law, rollout, tracking_metrics,
                           travel_direction)
from ukdyn.robots.unicycle import unicycle, unicycle_tracking


@pytest.fixture(scope="module")
def plant():
    return ParametricPlant(unicycle().eliminate_constraints(on_manifold=True))


def _sampled(plan, **gains):
    law = FastLaw(regular_law(direction=travel_direction(plan), **gains), plan.reference)
    return SampledFeedback(law, plan.state), law


def test_feedforward_is_the_papers_inverse_dynamics_on_the_plan():
    """u_ff(t) of the regular law on the planned state = the paper's Eq. (87) law there (tol 1e-10 rel).

    Two different constraint sets (tangential/heading with Baumgarte terms vs x, θ of
    Eq. (77)) must give the same torques on a feasible planned motion, away from cos θ = 0
    where the paper's law is singular.
    """
    plan = ukdyn.paper_ellipse()
    sf, _ = _sampled(plan)
    paper = unicycle_tracking().controller(plan)
    for t in np.linspace(0.1, 4.9, 13):
        q, qd = plan.state(t)
        if abs(math.cos(q[2])) < 0.2:
            continue
        u_p = np.asarray(paper(t, q, qd), float)
        np.testing.assert_allclose(sf.feedforward(t), u_p, rtol=1e-10, atol=1e-12 * np.abs(u_p).max())


def test_correction_vanishes_on_the_plan_and_is_held_between_samples():
    plan = ukdyn.paper_eight()
    sf, law = _sampled(plan)
    q, qd = plan.state(1.0)
    assert np.abs(sf.sample(1.0, q, qd)).max() <= 1e-12 * max(1.0, np.abs(sf.feedforward(1.0)).max())
    q2 = q + np.array([0.01, -0.02, 0.05])
    held = sf.sample(1.0, q2, qd)
    np.testing.assert_allclose(held, law(1.0, q2, qd) - law(1.0, q, qd), rtol=1e-13, atol=1e-14)
    for t in (1.0, 1.0025, 1.005):  # u(t) = u_ff(t) + Δu_k
        np.testing.assert_array_equal(sf.apply(t, held), sf.feedforward(t) + held)
    np.testing.assert_array_equal(sf.apply(1.0, held), law(1.0, q, qd) + held)


def test_misuse_is_refused():
    """No run state in the object: used as a plain controller or applied without a sample, it raises."""
    plan = ukdyn.paper_ellipse()
    sf, _ = _sampled(plan)
    q, qd = plan.state(0.0)
    assert is_sampled(sf) and not is_sampled(lambda t, q, qd: q)
    with pytest.raises(SamplingError, match="sampled controller"):
        sf(0.0, q, qd)
    with pytest.raises(SamplingError, match="correction returned by sample"):
        sf.apply(0.0, None)
    with pytest.raises(TypeError):
        SampledFeedback(None, plan.state)


@pytest.mark.parametrize("name", ["ellipse", "eight"])
def test_ideal_case_full_run(plant, name):
    """Exact model and ICs, T = 5 s, RK4 dt = 5e-3: x_RMS, y_RMS (Eq. (100)) below 1e-8 (ellipse)
    and 3e-8 (eight), and at least 4x below the continuously evaluated law (measured:
    2.3e-9/2.4e-9 vs 5.7e-8/8.6e-8 on the ellipse, 1.8e-8/2.4e-8 vs 2.3e-7/1.4e-7 on the eight)."""
    plan = getattr(ukdyn, f"paper_{name}")()
    q0, qd0 = plan.initial_state()
    sf, law = _sampled(plan)
    m_s = tracking_metrics(plan, rollout(plant, sf, q0, qd0, t_final=5.0, dt=5e-3))
    m_c = tracking_metrics(plan, rollout(plant, law, q0, qd0, t_final=5.0, dt=5e-3))
    bound = 1e-8 if name == "ellipse" else 3e-8
    assert m_s.x_rms < bound and m_s.y_rms < bound, m_s
    assert 4 * max(m_s.x_rms, m_s.y_rms) < max(m_c.x_rms, m_c.y_rms)
    assert math.isfinite(m_s.peak_torque) and m_s.peak_torque < 10.0


def test_sampled_law_converges_to_the_continuous_law_as_the_period_shrinks(plant):
    """1 cm lateral + 0.02 rad offset, 0.3 s of the ellipse: the largest gap between the sampled
    and continuous positions is O(Δt) (zero-order hold): halving Δt halves it (ratio in [1.8, 2.2];
    measured 2.05, 2.03 for Δt = 5e-3, 2.5e-3, 1.25e-3)."""
    plan = ukdyn.paper_ellipse()
    q0, qd0 = perturbed_initial_state(plan, Disturbances(lateral=0.01, heading=0.02))
    gaps = []
    for dt in (5e-3, 2.5e-3, 1.25e-3):
        sf, law = _sampled(plan)
        zs = rollout(plant, sf, q0, qd0, t_final=0.3, dt=dt).z
        zc = rollout(plant, law, q0, qd0, t_final=0.3, dt=dt).z
        gaps.append(np.max(np.linalg.norm(zs[:, :2] - zc[:, :2], axis=1)))
    ratios = [gaps[0] / gaps[1], gaps[1] / gaps[2]]
    assert gaps[2] > 0 and all(1.8 < r < 2.2 for r in ratios), (gaps, ratios)


def test_sampled_law_corrects_offsets(plant):
    """5 cm lateral and 0.05 rad heading offset on the eight: final error below 2 mm after 5 s."""
    plan = ukdyn.paper_eight()
    q0, qd0 = perturbed_initial_state(plan, Disturbances(lateral=0.05, heading=0.05))
    sf, _ = _sampled(plan)
    m = tracking_metrics(plan, rollout(plant, sf, q0, qd0, t_final=5.0, dt=5e-3))
    assert m.final_error < 2e-3 and not m.failed


def test_core_simulate_samples_the_controller_like_rollout(plant):
    """ukdyn.simulate (generic UK path, RK4) with a SampledFeedback: same trajectory as
    control.rollout to 1e-9 m over 1 s with a 1 cm offset; adaptive methods are refused."""
    plan = ukdyn.paper_ellipse()
    q0, qd0 = perturbed_initial_state(plan, Disturbances(lateral=0.01))
    sf, _ = _sampled(plan)
    model = unicycle().eliminate_constraints(on_manifold=True)
    res = ukdyn.simulate(model, q0, qd0, t_final=1.0, dt=5e-3, controller=sf)
    ro = rollout(plant, sf, q0, qd0, t_final=1.0, dt=5e-3)
    np.testing.assert_allclose(res.q, ro.z[:, :3], rtol=0, atol=1e-9)
    np.testing.assert_allclose(res.u, ro.u, rtol=1e-11, atol=1e-13)  # 10x the measured error
    with pytest.raises(ValueError, match="fixed-step"):
        ukdyn.simulate(model, q0, qd0, t_final=1.0, dt=5e-3, controller=sf, method="RK45")


def test_bounded_heading_correction():
    """max_heading_correction c: slope κ at e_n = 0, |correction| ≤ c; refused outside (0, π/2)."""
    import sympy as sp

    from ukdyn.control import GainDesignError

    for c in (0.15, 1.0):
        law = regular_law(kappa=24.0, max_heading_correction=c)
        f2 = law.trajectory[0].exprs[1]  # f̈ + 2ζω ḟ + ω² f of f2: its ω² f part carries the correction
        s = law.system.coords
        x, y, th = s.q
        # evaluate f2 with all derivatives and reference values zero except the lateral offset y
        subs = {d: 0 for d in f2.atoms(sp.Derivative)}
        base = f2.xreplace(subs).subs({sp.Function("xi")(s.t): 0, sp.Function("eta")(s.t): 0,
                                       sp.Function("phi")(s.t): 0, x: 0, th: 0, **{v: 0 for v in s.qd},
                                       **{v: 0 for v in s.qdd}})
        w2 = 40.0**2
        slope = float(sp.diff(base, y).subs(y, 0)) / w2
        big = float(base.subs(y, 10.0)) / w2
        assert abs(slope - 24.0) < 1e-9 and abs(big) <= c + 1e-12
    for bad in (0.0, -0.1, 2.0, float("nan")):
        with pytest.raises(GainDesignError, match="max_heading_correction"):
            regular_law(max_heading_correction=bad)


def test_review_edges(plant):
    """From the session-2 review: programming errors in a controller are raised by rollout (not
    reported as a failed run); a bare TrackingLaw is refused with the FastLaw hint; tracking_metrics
    takes a SimulationResult; gains given as text are refused."""
    from ukdyn.control import GainDesignError

    plan = ukdyn.paper_ellipse()
    q0, qd0 = plan.initial_state()

    def buggy(t, q, qd):
        raise ValueError("shapes (3,) and (2,) not aligned")

    with pytest.raises(ValueError, match="not aligned"):
        rollout(plant, buggy, q0, qd0, t_final=0.02, dt=5e-3)
    law = regular_law(direction=travel_direction(plan))
    for call in (lambda: rollout(plant, law, q0, qd0, t_final=0.02, dt=5e-3),
                 lambda: SampledFeedback(law, plan.state),
                 lambda: ukdyn.simulate(unicycle(), q0, qd0, t_final=0.02, dt=5e-3, controller=law)):
        with pytest.raises(TypeError, match=r"FastLaw\(law, plan\.reference\)"):
            call()
    sf, _ = _sampled(plan)
    model = unicycle().eliminate_constraints(on_manifold=True)
    res = ukdyn.simulate(model, q0, qd0, t_final=0.5, dt=5e-3, controller=sf)
    m_sim = tracking_metrics(plan, res)
    m_ro = tracking_metrics(plan, rollout(plant, sf, q0, qd0, t_final=0.5, dt=5e-3))
    assert not m_sim.failed and abs(m_sim.y_rms - m_ro.y_rms) <= 1e-12
    assert m_sim.peak_torque == pytest.approx(m_ro.peak_torque, rel=1e-9)
    with pytest.raises(GainDesignError, match="number"):
        regular_law(omega="40")
    with pytest.raises(GainDesignError, match="finite"):
        regular_law(kappa=float("inf"))
