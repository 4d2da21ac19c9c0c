"""Classic baselines (Kanayama 1990, DFL 2000), physical perturbations and honest metrics."""

import math

import numpy as np
import pytest

import ukdyn
from ukdyn.control import (DFL_GAINS, KANAYAMA_GAINS, DFLTracking, Disturbances, GainDesignError, KanayamaTracking,
                           Rollout, computed_torque, make_controller, perturbed_initial_state, robustness_study,
                           rollout, tracking_metrics)
from ukdyn.control.robustness import default_plant
from ukdyn.planning import GAMMA, T, Path, Plan, TimeLaw


@pytest.fixture(scope="module")
def plant():
    return default_plant()


def test_default_gains_are_critically_damped():
    assert KANAYAMA_GAINS["K_y"] == pytest.approx(KANAYAMA_GAINS["K_theta"] ** 2 / 4)
    assert DFL_GAINS["K_p"] == pytest.approx(DFL_GAINS["K_d"] ** 2 / 4)


def test_computed_torque_gives_the_asked_accelerations(plant):
    """Independent check through the plant's ODE: forward and yaw accelerations are a_v, a_w; no skid."""
    q, qd = np.array([0.3, -0.2, 0.7]), np.array([0.0, 0.0, 0.4])
    qd[:2] = 1.3 * np.array([math.cos(q[2]), math.sin(q[2])])
    u = computed_torque(plant, 0.0, q, qd, 2.5, -7.0)
    qdd = plant.rhs(0.0, np.concatenate([q, qd]), u, plant.nominal)[3:]
    c, s = math.cos(q[2]), math.sin(q[2])
    v, w = 1.3, qd[2]
    a_v = c * qdd[0] + s * qdd[1] + w * (-s * qd[0] + c * qd[1])  # d/dt (t_θ · q')
    assert a_v == pytest.approx(2.5, abs=1e-12)
    assert qdd[2] == pytest.approx(-7.0, abs=1e-12)
    # rolling kept: d/dt(−s ẋ + c ẏ) = 0
    assert -s * qdd[0] + c * qdd[1] - w * v == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize("cls", [KanayamaTracking, DFLTracking])
def test_baselines_are_exact_on_the_plan_and_converge(plant, cls):
    plan = ukdyn.paper_ellipse()
    law = cls(plant, plan)
    ff = make_controller("regular", plan, plant=plant)  # UK/UEP inverse dynamics of the plan (Eq. (81))
    for t in (0.0, 0.37, 1.2, 2.9):
        q, qd = plan.state(t)
        np.testing.assert_allclose(law(t, q, qd), ff.feedforward(t), rtol=1e-12, atol=1e-14)  # 10x the measured error
    q0, qd0 = plan.initial_state()
    ro = rollout(plant, law, q0, qd0, t_final=0.3, dt=5e-3)
    assert tracking_metrics(plan, ro).max_error < 1e-7  # RK4's error, amplified at the stages by the gains
    q0, qd0 = perturbed_initial_state(plan, Disturbances(lateral=0.1, heading=0.2))
    ro = rollout(plant, law, q0, qd0, t_final=1.0, dt=5e-3)
    m = tracking_metrics(plan, ro)
    assert not m.failed and m.final_error < 0.01 * m.max_error


@pytest.mark.parametrize("cls", [KanayamaTracking, DFLTracking])
@pytest.mark.parametrize("bad", [(2, math.inf), (0, math.nan), (5, -math.inf)])
def test_baselines_give_nan_on_a_non_finite_state(plant, cls, bad):
    """math.cos(inf) raises ValueError, which would have ended a whole study; the law returns NaN and the
    rollout stops that run with NON_FINITE (as the compiled port does)."""
    plan = ukdyn.paper_ellipse()
    q, qd = (np.array(x, float) for x in plan.state(0.5))
    z = np.concatenate([q, qd])
    z[bad[0]] = bad[1]
    u = cls(plant, plan)(0.5, z[:3], z[3:])
    assert u.shape == (2,) and np.all(np.isnan(u))


def test_baseline_gains_checked(plant):
    plan = ukdyn.paper_ellipse()
    with pytest.raises(GainDesignError, match="K_y"):
        KanayamaTracking(plant, plan, gains={"K_x": 1.0, "K_y": -1.0, "K_theta": 1.0})
    with pytest.raises(GainDesignError, match="unknown"):
        DFLTracking(plant, plan, gains={"K_p": 1.0, "K_d": 1.0, "Kp": 2.0})


def test_external_force_acts_through_the_rolling_constraint(plant):
    """Gauss/UK: the reaction F − F_eff is along Aᵀ and A M⁻¹ F_eff = 0 (no skid); a push across the wheels
    at the axle does nothing."""
    p = plant.nominal
    z = np.array([0.1, 0.2, 0.6, 0.0, 0.0, 0.0])
    F = np.array([3.0, -5.0, 0.4])
    Fe = plant.constrained_force(0.0, z, F, p)
    A = plant.constraint_matrix(0.0, z, p)
    M = plant.mass_matrix(0.0, z[:3], p)
    assert abs((A @ np.linalg.solve(M, Fe))[0]) < 1e-14
    reaction = F - Fe
    assert np.linalg.matrix_rank(np.vstack([A, reaction])) == 1
    dist = Disturbances(external_force=(-math.sin(0.6) * 4.0, math.cos(0.6) * 4.0))
    assert np.allclose(plant.constrained_force(0.0, z, dist.external_generalized_force(0.0, z), p), 0.0, atol=1e-14)
    # at an arm, the same push turns the robot: moment a·F_lateral survives
    dist = Disturbances(external_force=dist.external_force, force_arm=0.1)
    assert plant.constrained_force(0.0, z, dist.external_generalized_force(0.0, z), p)[2] == pytest.approx(0.4)


def test_delay_replays_the_command_of_the_previous_step(plant):
    """Open-loop u(t) = (t, −t): with d = 1 the applied input at t_k is the one issued at t_(k−1)."""
    law = lambda t, q, qd: np.array([t, -t])
    plan = ukdyn.paper_ellipse()
    q0, qd0 = plan.initial_state()
    ro = rollout(plant, law, q0, qd0, t_final=0.05, dt=5e-3, delay_steps=1)
    np.testing.assert_allclose(ro.u[1:], ro.u_demand[:-1], rtol=0, atol=1e-15)
    np.testing.assert_allclose(ro.u[0], ro.u_demand[0])
    ro0 = rollout(plant, law, q0, qd0, t_final=0.05, dt=5e-3)
    np.testing.assert_allclose(ro0.u, ro0.u_demand)
    with pytest.raises(ValueError, match="delay_steps"):
        rollout(plant, law, q0, qd0, t_final=0.05, dt=5e-3, delay_steps=-1)


def test_metrics_divergence_effort_settling():
    """A run 10.8 m off once reported failed = 0; now it is diverged.  Effort and settling are exact here."""
    plan = ukdyn.paper_ellipse()
    t = np.linspace(0.0, 1.0, 101)
    ev = plan.evaluate(t)
    z = np.zeros((t.size, 6))
    z[:, 0], z[:, 1], z[:, 2] = ev["xi"], ev["eta"], ev["phi"]
    err = np.where(t < 0.5, 0.05, 0.0)
    z[:, 0] += err
    u = np.tile([1.0, -2.0], (t.size, 1))
    ro = Rollout(t=t, z=z, zhat=z, u=u, u_demand=u, saturated=np.zeros(t.size, bool), status=0, message="")
    m = tracking_metrics(plan, ro, divergence_error=1.0)
    assert not m.failed and not m.diverged
    assert m.effort == pytest.approx(5.0 * 1.0, rel=1e-12)  # ‖u‖² T
    assert m.settling_time == pytest.approx(0.5, abs=1e-12)
    assert m.max_error == pytest.approx(0.05)
    z[:, 0] += 10.8
    m = tracking_metrics(plan, ro, divergence_error=1.0)
    assert m.failed and m.diverged and m.pos_rms == math.inf
    assert m.max_error == pytest.approx(10.85)


def test_disturbances_new_fields_checked():
    with pytest.raises(ValueError, match="bias needs the pose sensor"):
        Disturbances(heading_bias=0.01)
    with pytest.raises(ValueError, match="delay_steps"):
        Disturbances(delay_steps=1.5)
    with pytest.raises(ValueError, match="external_force"):
        Disturbances(external_force=(1.0,))
    with pytest.raises(ValueError, match="divergence_error"):
        Disturbances(divergence_error=0.0)
    d = Disturbances(position_noise=1e-3, heading_noise=1e-3, position_bias=(0.01, 0.0), heading_bias=0.02)
    np.testing.assert_array_equal(d.measurement_bias, [0.01, 0.0, 0.02])


def test_study_takes_plans_with_their_own_T_and_baselines():
    circle = Plan(Path(0.8 * ukdyn.planning.sp.cos(GAMMA), 0.8 * ukdyn.planning.sp.sin(GAMMA), name="circle"),
                  TimeLaw(1.5 * T, name="linear"), name="circle")
    res = robustness_study(trajectories=((circle, 0.2), ("ellipse", 0.3)), runs=1, seed=0,
                           disturbances=Disturbances(lateral=0.05, torque_limit=2.0, delay_steps=1),
                           controllers=("kanayama", "dfl"), workers=1)
    assert {r["trajectory"] for r in res.rows} == {"circle", "ellipse"}
    assert res.times["circle"][-1] == pytest.approx(0.2) and res.times["ellipse"][-1] == pytest.approx(0.3)
    assert res.errors[("circle", "dfl")].shape == (1, 41)
    assert all(r["failed"] == 0.0 and np.isfinite(r["effort"]) for r in res.rows)
    assert res.settings["per_trajectory"]["circle"]["t_final"] == 0.2
    with pytest.raises(ValueError, match="unique"):
        robustness_study(trajectories=(circle, circle), runs=1, controllers=("dfl",), workers=1)
    with pytest.raises(ValueError, match="unknown controller"):
        make_controller("pid", circle)
