"""Linearization and gain design."""

import numpy as np
import pytest
import scipy.linalg as sla

import ukdyn
from ukdyn.control import (FastLaw, GainDesignError, LQRTracking, ParametricPlant, Disturbances, linearize,
                           lqr_gain, manifold_basis, perturbed_initial_state, place_gain, regular_law, rollout,
                           tracking_metrics, travel_direction)
from ukdyn.robots.unicycle import unicycle

A2 = np.array([[0.0, 1.0], [0.0, 0.0]])
B2 = np.array([[0.0], [1.0]])


def test_lqr_matches_scipy_care():
    Q, R = np.diag([4.0, 1.0]), np.array([[0.5]])
    K = lqr_gain(A2, B2, Q, R)
    P = sla.solve_continuous_are(A2, B2, Q, R)
    np.testing.assert_allclose(K, np.linalg.solve(R, B2.T @ P), rtol=1e-9)


def test_place_assigns_poles():
    K = place_gain(A2, B2, [-2.0, -3.0])
    np.testing.assert_allclose(np.sort(np.linalg.eigvals(A2 - B2 @ K).real), [-3.0, -2.0], rtol=1e-9)


@pytest.mark.parametrize("poles,match", [([1.0, -2.0], "left half-plane"), ([0.0, -1.0], "left half-plane"),
                                         ([-1 + 1j, -1 + 2j], "conjugation"), ([-1.0], "need 2 poles")])
def test_place_refuses(poles, match):
    with pytest.raises(GainDesignError, match=match):
        place_gain(A2, B2, poles)


@pytest.mark.parametrize("Q,R,match", [(np.diag([1.0, -1.0]), np.eye(1), "Q must be positive semi"),
                                       (np.eye(2), np.zeros((1, 1)), "R must be positive definite"),
                                       (np.array([[1.0, 2.0], [0.0, 1.0]]), np.eye(1), "symmetric")])
def test_lqr_refuses_bad_weights(Q, R, match):
    with pytest.raises(GainDesignError, match=match):
        lqr_gain(A2, B2, Q, R)


def test_lqr_refuses_unstabilizable():
    with pytest.raises(GainDesignError):
        lqr_gain(np.diag([1.0, -1.0]), np.array([[0.0], [1.0]]), np.eye(2), np.eye(1))


@pytest.fixture(scope="module")
def plant():
    return ParametricPlant(unicycle().eliminate_constraints(on_manifold=True))


def test_linearization_matches_finite_differences(plant):
    z = np.array([0.3, 0.2, 0.4, 0.7, 0.2, 0.5])
    u = np.array([0.1, -0.05])
    A, B = linearize(plant, 0.0, z, u)
    p = plant.nominal
    for j in range(6):
        e = np.zeros(6)
        e[j] = 1e-6
        fd = (plant.rhs(0.0, z + e, u, p) - plant.rhs(0.0, z - e, u, p)) / 2e-6
        np.testing.assert_allclose(A[:, j], fd, rtol=1e-9, atol=1e-10)  # 10x the measured error
    for j in range(2):
        e = np.zeros(2)
        e[j] = 1e-6
        fd = (plant.rhs(0.0, z, u + e, p) - plant.rhs(0.0, z, u - e, p)) / 2e-6
        np.testing.assert_allclose(B[:, j], fd, rtol=1e-9, atol=1e-10)  # 10x the measured error


def test_manifold_basis_spans_rolling_tangent_space(plant):
    z = np.array([0.3, 0.2, 0.4, np.cos(0.4), np.sin(0.4), 0.5])
    T = manifold_basis(plant, 0.0, z)
    assert T.shape == (6, 5)
    G = np.array([[0, 0, -np.cos(0.4) * z[3] - np.sin(0.4) * z[4], -np.sin(0.4), np.cos(0.4), 0]])
    np.testing.assert_allclose(G @ T, 0.0, atol=1e-12)


@pytest.mark.slow
def test_lqr_tracking_corrects_offset(plant):
    """Frozen-time LQR schedule on the manifold, ellipse, 2 cm lateral: error at 1 s < 2 mm."""
    plan = ukdyn.paper_ellipse()
    ff = FastLaw(regular_law(direction=travel_direction(plan)), plan.reference)
    ctl = LQRTracking(plant=plant, feedforward=ff, plan=plan, Q=np.diag([1e4, 1e4, 1e3, 10, 10, 10]),
                      R=np.eye(2), t_final=1.0)
    q0, qd0 = perturbed_initial_state(plan, Disturbances(lateral=0.02))
    m = tracking_metrics(plan, rollout(plant, ctl, q0, qd0, t_final=1.0, dt=5e-3))
    assert m.final_error < 2e-3


def test_zoh_discretize_double_integrator_and_dlqr():
    """ZOH of x'' = u: A_d = [[1, h], [0, 1]], B_d = [h²/2, h] (exact, 1e-15); the discrete LQR
    closed loop has |eig| < 1; bad weights and periods are refused."""
    from ukdyn.control import dlqr_gain, zoh_discretize

    h = 0.01
    A = np.array([[0.0, 1.0], [0.0, 0.0]])
    B = np.array([[0.0], [1.0]])
    Ad, Bd = zoh_discretize(A, B, h)
    np.testing.assert_allclose(Ad, [[1.0, h], [0.0, 1.0]], rtol=0, atol=1e-15)
    np.testing.assert_allclose(Bd, [[h * h / 2], [h]], rtol=1e-14, atol=1e-18)
    K = dlqr_gain(Ad, Bd, np.diag([100.0, 1.0]), np.eye(1))
    assert np.max(np.abs(np.linalg.eigvals(Ad - Bd @ K))) < 1.0
    with pytest.raises(GainDesignError, match="semi-definite"):
        dlqr_gain(Ad, Bd, np.diag([-1.0, 1.0]), np.eye(1))
    with pytest.raises(GainDesignError, match="period"):
        zoh_discretize(A, B, 0.0)


@pytest.mark.slow
def test_sampled_discrete_lqr_ideal_case_eight(plant):
    """Feedforward + discrete LQR (ZOH, period = step) held by SampledFeedback, eight, exact model
    and ICs, RK4 dt = 5e-3, T = 5 s: x_RMS and y_RMS below 1e-8 (measured 6.9e-9 / 9.2e-9). With
    Q = diag(1e4, 1e4, 1e3, 10, 10, 10) the continuous-time design held over the step diverges,
    the discrete design of the same weights does not (measured 2.1e-8 / 1.8e-8)."""
    from ukdyn.control import SampledFeedback
    from ukdyn.control.robustness import LQR_Q

    plan = ukdyn.paper_eight()
    q0, qd0 = plan.initial_state()
    ff = FastLaw(regular_law(direction=travel_direction(plan)), plan.reference)
    design = dict(plant=plant, feedforward=ff, plan=plan, Q=LQR_Q, R=np.eye(2), t_final=5.0)
    sampled = SampledFeedback(LQRTracking(**design, sample_time=5e-3), plan.state)
    m = tracking_metrics(plan, rollout(plant, sampled, q0, qd0, t_final=5.0, dt=5e-3))
    assert m.x_rms < 1e-8 and m.y_rms < 1e-8, m
    design["Q"] = np.diag([1e4, 1e4, 1e3, 10.0, 10.0, 10.0])
    held_continuous = SampledFeedback(LQRTracking(**design), plan.state)
    m_c = tracking_metrics(plan, rollout(plant, held_continuous, q0, qd0, t_final=5.0, dt=5e-3))
    assert m_c.failed or m_c.y_rms > 1e-3
    held_discrete = SampledFeedback(LQRTracking(**design, sample_time=5e-3), plan.state)
    m_d = tracking_metrics(plan, rollout(plant, held_discrete, q0, qd0, t_final=5.0, dt=5e-3))
    assert not m_d.failed and m_d.y_rms < 1e-7
