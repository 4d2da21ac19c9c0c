"""Saturation- and delay-aware sampled feedback, the factory and the CLI on a custom plan."""

import json

import numpy as np
import pytest

import ukdyn
from ukdyn.cli import main
from ukdyn.control import (UNICYCLE_CORRECTION_CAPS, CorrectionBound, Disturbances, GainDesignError, SampledFeedback,
                           SamplingDesignError, make_controller, perturbed_initial_state, rollout, tracking_metrics,
                           unicycle_channels)
from ukdyn.control.robustness import default_plant
from ukdyn.control.saturation import authority_scale


@pytest.fixture(scope="module")
def plant():
    return default_plant()


def test_authority_scale_is_the_largest_feasible_fraction():
    u_ff, du = np.array([0.5, -1.0]), np.array([3.0, 0.5])
    a = authority_scale(u_ff, du, 2.0)
    assert a == pytest.approx(0.5)  # 0.5 + 0.5*3 = 2 binds
    assert np.all(np.abs(u_ff + a * du) <= 2.0 + 1e-15)
    assert authority_scale(np.array([2.5, 0.0]), du, 2.0) == 0.0  # infeasible feedforward: no correction
    assert authority_scale(u_ff, np.zeros(2), 2.0) == 1.0


def test_channel_caps_bound_force_and_moment_separately():
    R, L = 0.025, 0.15
    V = unicycle_channels(R, L)
    b = CorrectionBound(channels=V, caps=(60.0, 8.0))
    du = np.linalg.solve(V, [100.0, 1.0])  # 100 N forward, 1 N m moment
    np.testing.assert_allclose(V @ b.cap(du), [60.0, 1.0], rtol=1e-12)
    du = np.linalg.solve(V, [-10.0, -30.0])
    np.testing.assert_allclose(V @ b.cap(du), [-10.0, -8.0], rtol=1e-12)
    with pytest.raises(GainDesignError, match="caps"):
        CorrectionBound(channels=V, caps=(1.0,))
    with pytest.raises(GainDesignError, match="torque_limit"):
        CorrectionBound(torque_limit=-1.0)


def test_declared_delay_needs_a_predictor(plant):
    plan = ukdyn.paper_ellipse()
    with pytest.raises(SamplingDesignError, match="predictor"):
        SampledFeedback(lambda t, q, qd: np.zeros(2), plan.state, delay_steps=1)


def test_declared_delay_is_compensated_on_the_plan(plant):
    """Perfect model, one step of actuation delay: the delay-aware design leads the feedforward and tracks
    as without delay; the unaware one lags."""
    plan = ukdyn.paper_ellipse()
    q0, qd0 = plan.initial_state()
    aware = make_controller("regular-bounded", plan, plant=plant, delay_steps=1)
    unaware = make_controller("regular-bounded", plan, plant=plant)
    ea = tracking_metrics(plan, rollout(plant, aware, q0, qd0, t_final=0.15, dt=5e-3, delay_steps=1)).max_error
    eu = tracking_metrics(plan, rollout(plant, unaware, q0, qd0, t_final=0.15, dt=5e-3, delay_steps=1)).max_error
    assert ea < 1e-9
    assert eu > 100 * ea


def test_declared_torque_limit_no_demand_beyond_it(plant):
    """The discrete LQR from a 20 cm / 0.3 rad start under 2 N m: with the limit declared the demand stays
    within it (nothing is clipped); undeclared it asks for much more."""
    plan = ukdyn.paper_ellipse()
    q0, qd0 = perturbed_initial_state(plan, Disturbances(lateral=0.2, heading=0.3))
    kw = dict(t_final=0.1, dt=5e-3, torque_limit=2.0)
    aware = make_controller("lqr", plan, plant=plant, torque_limit=2.0, t_final=0.5)
    unaware = make_controller("lqr", plan, plant=plant, t_final=0.5)
    ma = tracking_metrics(plan, rollout(plant, aware, q0, qd0, **kw))
    mu = tracking_metrics(plan, rollout(plant, unaware, q0, qd0, **kw))
    assert ma.peak_torque <= 2.0 and ma.saturation_time == 0.0
    assert mu.peak_torque > 10.0 and mu.saturation_time > 0.0


def _study_plans():
    """The paper's two plans and four of benchmarks/closed_loop_generalization.py's (circle, rounded square,
    5-turn spiral, S; 1 rad/s or 1 turn/s)."""
    import sympy as sp

    from ukdyn.planning import GAMMA, T, Path, Plan, TimeLaw

    g, a = GAMMA, sp.Rational(1, 6)
    return [
        ukdyn.paper_ellipse(),
        ukdyn.paper_eight(),
        Plan(Path(sp.cos(g), sp.sin(g), name="circle"), TimeLaw(1.0 * T, name="1 rad/s"), name="circle"),
        Plan(Path(sp.cos(g) - a * sp.cos(3 * g), sp.sin(g) + a * sp.sin(3 * g), name="rounded square"),
             TimeLaw(1.0 * T, name="1 rad/s"), name="rounded-square"),
        Plan(Path((0.2 + 0.03 * g) * sp.cos(g), (0.2 + 0.03 * g) * sp.sin(g), name="spiral"),
             TimeLaw(2 * sp.pi * T, name="1 turn/s"), name="spiral"),
        Plan(Path(g, 0.5 * sp.sin(g), name="S"), TimeLaw(1.0 * T, name="1/s"), name="S"),
    ]


@pytest.mark.slow
def test_bounded_start_asks_less_torque_than_kanayama_and_settles_as_fast(plant):
    """The issue's 20 cm / 0.3 rad start: on six plans the default regular-bounded (caps
    UNICYCLE_CORRECTION_CAPS) asks no more peak torque than Kanayama and settles no later (1 cm band)."""
    for plan in _study_plans():
        q0, qd0 = perturbed_initial_state(plan, Disturbances(lateral=0.2, heading=0.3))
        m = {c: tracking_metrics(plan, rollout(plant, make_controller(c, plan, plant=plant, t_final=1.5), q0, qd0,
                                               t_final=1.5, dt=5e-3)) for c in ("regular-bounded", "kanayama")}
        assert m["regular-bounded"].peak_torque <= m["kanayama"].peak_torque, plan.name
        assert m["regular-bounded"].settling_time <= m["kanayama"].settling_time, plan.name
        assert m["regular-bounded"].final_error < 1e-4, plan.name


def test_slow_plan_yaw_cap():
    """On a slow plan regular-bounded caps the yaw moment at SLOW_PLAN_GAINS["yaw_cap"] (unless caps are given)."""
    from ukdyn.control.robustness import SLOW_PLAN_GAINS

    slow = _slow_circle()
    c = make_controller("regular-bounded", slow, t_final=0.3)
    assert tuple(c.bound.caps) == (UNICYCLE_CORRECTION_CAPS[0], SLOW_PLAN_GAINS["yaw_cap"])
    c = make_controller("regular-bounded", slow, t_final=0.3, correction_caps=(30.0, 9.0))
    assert tuple(c.bound.caps) == (30.0, 9.0)
    c = make_controller("regular-bounded", slow, t_final=0.3, slow_plan_gains=None)
    assert tuple(c.bound.caps) == UNICYCLE_CORRECTION_CAPS


def test_default_caps_are_public_and_used(plant):
    c = make_controller("regular-bounded", ukdyn.paper_eight(), plant=plant)
    assert tuple(c.bound.caps) == UNICYCLE_CORRECTION_CAPS


def test_cli_custom_plan_with_baselines(tmp_path, capsys):
    out = tmp_path / "custom"
    rc = main(["robustness", "--xi", "cos(gamma)", "--eta", "sin(gamma)", "--gamma-law", "t", "--runs", "1",
               "--t-final", "0.2", "--controllers", "kanayama,dfl", "--position-noise", "0", "--heading-noise", "0",
               "--delay-steps", "1", "--external-force", "0,2", "--force-arm", "0.1", "--no-figures",
               "--no-progress", "--out", str(out)])
    assert rc == 0
    lines = (out / "results.csv").read_text().splitlines()
    assert len(lines) == 5 and "effort" in lines[0] and "settling_time" in lines[0]
    settings = json.loads((out / "summary.json").read_text())["settings"]
    assert settings["disturbances"]["delay_steps"] == 1 and settings["trajectories"] == ["custom"]
    capsys.readouterr()
    rc = main(["robustness", "--xi", "__import__('os')", "--eta", "sin(gamma)", "--gamma-law", "t",
               "--out", str(tmp_path / "bad")])
    assert rc == 2 and "not allowed" in capsys.readouterr().err and not (tmp_path / "bad").exists()


def test_caps_grow_with_speed_and_feedforward():
    V = unicycle_channels(0.025, 0.15)
    b = CorrectionBound(channels=V, caps=(60.0, 8.0), relative=0.5, speed_scale=1.0)
    du = np.linalg.solve(V, [1000.0, 1000.0])
    np.testing.assert_allclose(V @ b.cap(du, speed=0.5), [60.0, 8.0], rtol=1e-12)  # below v_0: fixed caps
    np.testing.assert_allclose(V @ b.cap(du, speed=3.0), [540.0, 72.0], rtol=1e-12)  # (3 m/s / 1 m/s)^2 = 9
    u_ff = np.linalg.solve(V, [100.0, -10.0])
    np.testing.assert_allclose(V @ b.cap(du, u_ff, speed=0.5), [110.0, 13.0], rtol=1e-12)
    with pytest.raises(GainDesignError, match="speed_scale"):
        CorrectionBound(speed_scale=0.0)


@pytest.mark.slow
def test_bounded_keeps_the_ideal_accuracy_on_the_paper_plans(plant):
    """Ideal case, T = 5 s: ≤ 1e-8 m RMS on the ellipse, the documented floor (2.4e-8) on the eight."""
    for plan, tol in ((ukdyn.paper_ellipse(), 1e-8), (ukdyn.paper_eight(), 2.4e-8)):
        q0, qd0 = plan.initial_state()
        m = tracking_metrics(plan, rollout(plant, make_controller("regular-bounded", plan, plant=plant), q0, qd0,
                                           t_final=5.0, dt=5e-3))
        assert m.x_rms <= tol and m.y_rms <= tol


def test_lateral_error_bound_clips_only_beyond_the_implied_heading(plant):
    """Within c k_θ / k_n the wrapped law is the LQR bit for bit; beyond, it sees the clipped offset (the
    moment it asks equals the LQR's at the bound) and the implied heading k_n e_n / k_θ is c."""
    from ukdyn.control import LQR_HEADING_CORRECTION, LateralErrorBound

    plan = ukdyn.paper_ellipse()
    lqr = make_controller("lqr", plan, plant=plant, t_final=0.5).law
    w = LateralErrorBound(lqr)
    t = 0.2
    q_r, qd_r = plan.state(t)
    phi = lqr.reference_state(t)[2]
    n = np.array([-np.sin(phi), np.cos(phi)])
    K = lqr.gain(t)
    b = w.bound(t)
    assert b == pytest.approx(LQR_HEADING_CORRECTION * np.linalg.norm(K[:, 2]) / np.linalg.norm(K[:, :2] @ n),
                              rel=1e-12)
    assert 0.01 < b < 0.2  # the 20 cm start is outside: the clip is active there
    np.testing.assert_array_equal(w(t, q_r, qd_r), lqr(t, q_r, qd_r))  # on the plan: the feedforward
    inside = q_r + np.r_[0.9 * b * n, 0.0]
    np.testing.assert_array_equal(w(t, inside, qd_r), lqr(t, inside, qd_r))
    far, at = q_r + np.r_[0.2 * n, 0.0], q_r + np.r_[b * n, 0.0]
    np.testing.assert_allclose(w(t, far, qd_r), lqr(t, at, qd_r), rtol=1e-12, atol=1e-9)
    with pytest.raises(GainDesignError, match="max_heading_correction"):
        LateralErrorBound(lqr, max_heading_correction=2.0)
    with pytest.raises(GainDesignError, match="gain-scheduled"):
        LateralErrorBound(lambda t, q, qd: np.zeros(2))


def test_bounded_lqr_holds_a_large_start_where_the_lqr_diverges(plant):
    """20 cm / 0.3 rad start under a declared 2 N m limit: the LQR diverges (> 1 m off), lqr-bounded
    settles below 1 mm within 1 s and never asks more than the limit."""
    limit = 2.0
    plan = ukdyn.paper_ellipse()
    q0, qd0 = perturbed_initial_state(plan, Disturbances(lateral=0.2, heading=0.3))
    kw = dict(t_final=1.5, dt=5e-3, torque_limit=limit)
    m = {}
    for c in ("lqr", "lqr-bounded"):
        ctrl = make_controller(c, plan, plant=plant, torque_limit=limit, t_final=1.5)
        m[c] = tracking_metrics(plan, rollout(plant, ctrl, q0, qd0, **kw))
    assert m["lqr"].max_error > 1.0
    assert m["lqr-bounded"].max_error < 0.25 and m["lqr-bounded"].final_error < 1e-3
    assert m["lqr-bounded"].settling_time < 1.0
    assert m["lqr-bounded"].peak_torque <= limit and m["lqr-bounded"].saturation_time == 0.0


def test_declared_noise_lowers_the_bandwidth(plant):
    """Under declared 5 mm / 5 mrad pose noise (EKF in the loop, the same sensor noise for both),
    regular-bounded with the lower-bandwidth gains tracks closer and asks less torque than with the
    noise-free gains; an invalid declaration is refused."""
    from ukdyn.control import robustness_study

    dist = Disturbances(position_noise=5e-3, heading_noise=5e-3)
    m = {}
    for declare in (True, False):
        res = robustness_study(trajectories=[(ukdyn.paper_ellipse(), 1.5)], runs=1, seed=0, disturbances=dist,
                               controllers=("regular-bounded",), include_ideal=False, workers=1,
                               declare_noise=declare)
        m[declare] = res.rows[0]
        assert res.settings["declared"]["position_noise"] == (5e-3 if declare else 0.0)
    assert m[True]["pos_rms"] < 0.9 * m[False]["pos_rms"]
    assert m[True]["peak_torque"] < m[False]["peak_torque"]
    with pytest.raises(ukdyn.UkdynError, match="position_noise"):
        make_controller("regular-bounded", ukdyn.paper_ellipse(), plant=plant, position_noise=-1.0)


def _slow_circle():
    import sympy as sp

    from ukdyn.planning import GAMMA, T, Path, Plan, TimeLaw

    return Plan(Path(0.5 * sp.cos(GAMMA), 0.5 * sp.sin(GAMMA), name="circle"), TimeLaw(0.2 * T, name="0.2 rad/s"),
                name="slow")


def test_tangent_blend_is_checked():
    from ukdyn.control import regular_law

    for bad in (-0.1, 1.5, True, float("nan")):
        with pytest.raises(GainDesignError, match="tangent_blend"):
            regular_law(tangent_blend=bad)
    with pytest.raises(ukdyn.UkdynError, match="tangent_blend"):
        regular_law(tangent_blend="0")
    with pytest.raises(ukdyn.UkdynError, match="slow_plan_gains"):
        make_controller("regular-bounded", _slow_circle(), slow_plan_gains={"max_speed": 1.0})


@pytest.mark.slow
def test_slow_plan_start_corrects_along_the_reference_tangent(plant):
    """0.1 m/s circle, 20 cm / 0.3 rad start, declared 2 N m limit.  With the robot's tangent (λ = 1) the
    robot must run ahead of r by e_n tan γ (f_1 = e_s cos γ − e_n sin γ = 0) and is still > 1 mm off at
    1.5 s; with SLOW_PLAN_GAINS (λ = 0) it stays abreast (e_s = 0) while it closes the offset, settles
    below 1e-6 m within 1.5 s with at most 2 N m, and beats the DFL baseline's position RMS (same run)."""
    from ukdyn.control.robustness import SLOW_PLAN_GAINS

    plan, limit = _slow_circle(), 2.0
    q0, qd0 = perturbed_initial_state(plan, Disturbances(lateral=0.2, heading=0.3, torque_limit=limit))
    kw = dict(t_final=2.0, dt=5e-3, torque_limit=limit)
    ro, m = {}, {}
    for key, opts in (("slow", {}), ("robot", {"slow_plan_gains": None}), ("dfl", None)):
        c = make_controller("dfl" if opts is None else "regular-bounded", plan, plant=plant, torque_limit=limit,
                            t_final=2.0, **(opts or {}))
        ro[key] = rollout(plant, c, q0, qd0, **kw)
        m[key] = tracking_metrics(plan, ro[key], window=(1.0, 2.0))
    ev = plan.evaluate(ro["slow"].t)
    for key, lam, t_on in (("slow", SLOW_PLAN_GAINS["tangent_blend"], 0.6), ("robot", 1.0, 1.0)):
        z = ro[key].z
        dx, dy = z[:, 0] - ev["xi"], z[:, 1] - ev["eta"]
        e_s = np.cos(ev["phi"]) * dx + np.sin(ev["phi"]) * dy
        e_n = -np.sin(ev["phi"]) * dx + np.cos(ev["phi"]) * dy
        on = (ro[key].t >= t_on) & (np.abs(e_n) > 0.01)  # after the transient onto f = 0, while still off
        assert on.sum() > 20
        gamma = ev["phi"][on] - z[on, 2]
        np.testing.assert_allclose(e_s[on], e_n[on] * np.tan(lam * gamma), atol=2e-4 * 0.2)
    i15 = int(round(1.5 / 5e-3))
    assert np.hypot(*(ro["robot"].z[i15, :2] - [ev["xi"][i15], ev["eta"][i15]])) > 1e-3  # t = 1.5 s
    assert m["slow"].final_error < 1e-6 and m["slow"].peak_torque <= limit
    assert np.all(np.hypot(*(ro["slow"].z[300:, :2] - np.c_[ev["xi"], ev["eta"]][300:]).T) < 1e-6)
    assert m["slow"].pos_rms < m["dfl"].pos_rms


@pytest.mark.slow
def test_declared_noise_lqr_weights_by_speed(plant):
    """Under declared pose noise lqr-bounded uses NOISY_LQR_Q for the plan's speed: Q / 3e5 on slow plans,
    the same gain as R · 3e5 (checked where both designs succeed) and designable at 0.1 m/s."""
    from ukdyn.control.robustness import LQR_Q, LQR_R, NOISY_LQR_Q

    slow = make_controller("lqr-bounded", _slow_circle(), plant=plant, position_noise=5e-3, t_final=0.3)
    np.testing.assert_array_equal(slow.law.law.Q, NOISY_LQR_Q[0][1])
    fast = make_controller("lqr-bounded", ukdyn.paper_eight(), plant=plant, t_final=0.3)
    np.testing.assert_array_equal(fast.law.law.Q, LQR_Q)  # no noise declared: the defaults
    plan = ukdyn.paper_ellipse()
    a = make_controller("lqr-bounded", plan, plant=plant, position_noise=1e-3, t_final=0.3).law.law
    b = make_controller("lqr-bounded", plan, plant=plant, Q=LQR_Q, R=3e5 * LQR_R, t_final=0.3).law.law
    np.testing.assert_allclose(a.gain(0.1), b.gain(0.1), rtol=1e-6, atol=1e-9 * np.abs(b.gain(0.1)).max())


def _fast_eight():
    from ukdyn.planning import T, Plan, TimeLaw, eight_path

    return Plan(eight_path(), TimeLaw(1.5 * T, name="1.5 rad/s"), name="fast-eight")  # ~18 m/s


def test_declared_noise_lqr_input_weight_by_speed(plant):
    """Under declared pose noise lqr-bounded on a fast plan (> 5 m/s) uses NOISY_LQR_Q's and NOISY_LQR_R's
    fast band (forward force weighed 39x the yaw moment); slow plans keep LQR_R; a given R is used."""
    from ukdyn.robots import unicycle_robustness as ur

    fast = _lqr_of(ur.make_controller("lqr-bounded", _fast_eight(), plant=plant, position_noise=5e-3, t_final=0.2))
    np.testing.assert_array_equal(fast.Q, ur.NOISY_LQR_Q[1][1])
    np.testing.assert_array_equal(fast.R, ur.NOISY_LQR_R[1][1])
    w = np.linalg.eigvalsh(fast.R)  # common (forward) and differential (yaw) modes of the wheel torques
    assert w.max() / w.min() == pytest.approx(39.0)
    slow = _lqr_of(ur.make_controller("lqr-bounded", ukdyn.paper_ellipse(), plant=plant, position_noise=5e-3, t_final=0.2))
    np.testing.assert_array_equal(slow.R, ur.LQR_R)
    given = _lqr_of(ur.make_controller("lqr-bounded", _fast_eight(), plant=plant, position_noise=5e-3, t_final=0.2,
                                       R=2.0 * ur.LQR_R))
    np.testing.assert_array_equal(given.R, 2.0 * ur.LQR_R)
    exact = _lqr_of(ur.make_controller("lqr-bounded", _fast_eight(), plant=plant, t_final=0.2))
    np.testing.assert_array_equal(exact.R, ur.LQR_R)  # no noise declared


@pytest.mark.slow
def test_fast_eight_under_pose_noise_ours_no_worse_than_kanayama():
    """The ~18 m/s eight under 5 mm / 5 mrad pose noise (EKF), 8 runs (seed 21, not used for the tuning):
    lqr-bounded's mean position RMS is below Kanayama's (measured 2.64 vs 2.70 mm; with the earlier fast-band
    weights 2.97 mm)."""
    from ukdyn.robots import unicycle_robustness as ur

    res = ur.robustness_study(trajectories=[(_fast_eight(), 2.5)], runs=8, seed=21, t_final=2.5, include_ideal=False,
                              disturbances=Disturbances(position_noise=5e-3, heading_noise=5e-3),
                              controllers=("lqr-bounded", "kanayama"), engine="auto")
    m = {c: np.mean([r["pos_rms"] for r in res.rows if r["controller"] == c]) for c in ("lqr-bounded", "kanayama")}
    assert m["lqr-bounded"] < m["kanayama"]
    assert m["lqr-bounded"] < 2.8e-3


def _lqr_of(controller):
    law = controller.law
    return getattr(law, "law", law)  # SampledFeedback(LateralErrorBound(LQRTracking)) or of LQRTracking


def test_noisy_gains_only_without_a_declared_model_error(plant):
    """Declared noise lowers the bounded designs' bandwidth only while the declared model error is at most
    NOISY_MAX_UNCERTAINTY: their Q (lqr-bounded) and their ω, κ (regular-bounded) are the defaults above it."""
    from ukdyn.robots import unicycle_robustness as ur

    plan = ukdyn.planning.paper_ellipse()
    noisy = ur.make_controller("lqr-bounded", plan, plant=plant, position_noise=5e-3, t_final=0.2)
    exact = ur.make_controller("lqr-bounded", plan, plant=plant, position_noise=5e-3, t_final=0.2,
                               model_uncertainty=ur.NOISY_MAX_UNCERTAINTY)
    off = ur.make_controller("lqr-bounded", plan, plant=plant, position_noise=5e-3, t_final=0.2, model_uncertainty=0.1)
    np.testing.assert_array_equal(_lqr_of(noisy).Q, ur.NOISY_LQR_Q[0][1])
    np.testing.assert_array_equal(_lqr_of(exact).Q, ur.NOISY_LQR_Q[0][1])
    edge = ur.make_controller("lqr-bounded", plan, plant=plant, position_noise=5e-3, t_final=0.2,
                              model_uncertainty=1.02 - 1.0)  # 0.020000000000000018: a declared m + 2 % is "at most 2 %"
    np.testing.assert_array_equal(_lqr_of(edge).Q, ur.NOISY_LQR_Q[0][1])
    np.testing.assert_array_equal(_lqr_of(off).Q, ur.LQR_Q)
    with pytest.raises(ukdyn.errors.ArgumentError, match="model_uncertainty must be a relative error >= 0"):
        ur.make_controller("lqr-bounded", plan, plant=plant, model_uncertainty=-0.1)
    ctx = ur.build_study_context(trajectories=("ellipse",), controllers=("kanayama",), engine="python")
    assert ctx.options["declared"]["model_uncertainty"] == pytest.approx(0.1)  # COMBINED: m, I_zz +10 %
    blind = ur.build_study_context(trajectories=("ellipse",), controllers=("kanayama",), engine="python",
                                   declare_mismatch=False)
    assert blind.options["declared"]["model_uncertainty"] == 0.0
