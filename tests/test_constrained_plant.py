"""ConstrainedPlant: the closed-loop machinery on the numeric UK solve, without elimination.

Checked against independent references: the paper's unicycle eliminated in closed form
(ParametricPlant of ``eliminate_constraints``, Sect. 3.3) to 1e-12, and the bicycle's own
linearization (first-order Taylor model) at a 1e-6 perturbation; the Whipple bicycle
stays upright under LQR + EKF with a mismatched rider (slow).
"""

import numpy as np
import pytest

import ukdyn
from ukdyn.control import (ConstrainedPlant, Disturbances, ParametricPlant, Plant, consistent_state,
                           constraint_sensor, make_ekf, manifold_lqr, pose_sensor, rollout, tracking_metrics)
from ukdyn.errors import ArgumentError, ConstraintError, ModelError, ParameterError, ShapeError
from ukdyn.robots import unicycle
from ukdyn.systems import bicycle as bk
from ukdyn.systems.rolling_disk import rolling_disk

RIDER_INERTIA = ("I_Bxx", "I_Byy", "I_Bzz", "I_Bxz")
INDEPENDENT_Q = ("x", "y", "psi", "phi", "theta_R", "delta", "theta_F")
INDEPENDENT_QD = ("x", "phi", "delta")


@pytest.fixture(scope="module")
def uni():
    s = unicycle()
    return (ConstrainedPlant(s), ParametricPlant(s.eliminate_constraints(on_manifold=True)),
            ParametricPlant(s.eliminate_constraints()))


def _rolling_state(rng):
    q = rng.uniform(-1, 1, 3)
    v, w = rng.uniform(-1, 1, 2)
    return np.concatenate([q, [v * np.cos(q[2]), v * np.sin(q[2]), w]])


def test_both_plants_satisfy_the_protocol(uni):
    assert isinstance(uni[0], Plant) and isinstance(uni[1], Plant)
    assert uni[0].parameter_names == uni[1].parameter_names
    np.testing.assert_array_equal(uni[0].nominal, uni[1].nominal)


def test_rhs_equals_the_eliminated_model_on_the_unicycle(uni):
    cp, pp, _ = uni
    rng = np.random.default_rng(11)
    for _ in range(5):
        z = _rolling_state(rng)
        u = rng.uniform(-2, 2, 2)
        p = cp.parameters(scale=dict(zip(cp.parameter_names, rng.uniform(0.8, 1.2, len(cp.nominal)))))
        F = rng.standard_normal(3)
        a, b = cp.rhs(0.3, z, u, p), pp.rhs(0.3, z, u, p)
        assert np.max(np.abs(a - b)) <= 1e-12 * max(1.0, np.max(np.abs(b)))
        Fa, Fb = cp.constrained_force(0.3, z, F, p), pp.constrained_force(0.3, z, F, p)
        assert np.max(np.abs(Fa - Fb)) <= 1e-12 * np.max(np.abs(F))
        # the pushed plant: the UK solve with F equals the eliminated ODE with the projected force
        assert np.max(np.abs(cp.rhs(0.3, z, u, p, F) - pp.rhs(0.3, z, u, p, Fb))) <= 1e-12 * max(1.0, np.max(np.abs(b)))
        # Jacobians agree on the tangent space of the rolling manifold (the eliminated ODE's
        # on-manifold form differs off it)
        T = ukdyn.linearize(cp.model(p), z[:3], z[3:], u=u).T
        (Ja, Ba), (Jb, Bb) = cp.jacobians(0.3, z, u, p), pp.jacobians(0.3, z, u, p)
        assert np.max(np.abs((Ja - Jb) @ T)) <= 1e-10 * max(1.0, np.max(np.abs(Jb)))
        assert np.max(np.abs(Ba - Bb)) <= 1e-12 * max(1.0, np.max(np.abs(Bb)))


def test_rollout_equals_the_eliminated_model_with_mismatch_and_pushes(uni):
    cp, _, pp = uni  # the full Q_c (not only on the manifold): the RK4 steps leave it by O(dt^5)
    p_true = cp.parameters(scale={"m": 1.2, "I_zz": 0.85})
    q0, qd0 = np.zeros(3), np.array([0.3, 0.0, 0.1])
    N = 40
    push = np.random.default_rng(3).standard_normal((N, 3))
    ctrl = lambda t, q, qd: np.array([0.2 - qd[2], 0.1 + qd[2]])  # noqa: E731
    kw = dict(t_final=N * 0.01, dt=0.01, true_parameters=p_true, process_force=push)
    ra, rb = rollout(cp, ctrl, q0, qd0, **kw), rollout(pp, ctrl, q0, qd0, **kw)
    assert ra.status == rb.status == 0
    assert np.max(np.abs(ra.z - rb.z)) <= 1e-12


def test_ekf_on_the_constrained_plant_runs_with_the_pose_sensor(uni):
    cp = uni[0]
    dist = Disturbances(position_noise=1e-3, heading_noise=1e-3)
    ekf = make_ekf(cp, 0.01, dist)
    noise = np.random.default_rng(5).standard_normal((21, 3))
    ro = rollout(cp, lambda t, q, qd: np.array([0.2, 0.1]), np.zeros(3), np.array([0.3, 0.0, 0.0]),
                 t_final=0.2, dt=0.01, estimator=ekf, sensor_noise=noise)
    assert ro.status == 0
    assert np.max(np.abs(ro.zhat[:, :2] - ro.z[:, :2])) < 5e-3  # a few noise sigmas


@pytest.fixture(scope="module")
def bike():
    s = bk.bicycle()  # g as the run-time parameter: the default suite compiles the bicycle once
    plant = ConstrainedPlant(s)
    q, qd = consistent_state(plant.model(plant.nominal), np.zeros(8), np.array([3.0, 0, 0, 0, 0, 0, 0, 0]),
                             independent_coordinates=range(8), independent_speeds=("x", "phi", "delta"))
    return plant, q, qd


def test_consistent_state_solves_the_rolling_speeds(bike):
    _, q, qd = bike
    np.testing.assert_allclose(qd[[4, 7]], [-3.0 / bk.BENCHMARK["r_R"], -3.0 / bk.BENCHMARK["r_F"]], rtol=1e-13)
    np.testing.assert_allclose(qd[[1, 2, 5]], 0.0, atol=1e-13)


def test_bicycle_rhs_matches_its_linearization_to_first_order(bike):
    plant, q, qd = bike
    z0 = np.concatenate([q, qd])
    rng = np.random.default_rng(7)
    for p in (plant.parameters(scale={"g": 1.05}), plant.parameters(scale={"g": 0.95})):
        u0 = np.zeros(2)
        A, B = plant.jacobians(0.0, z0, u0, p)
        lin = ukdyn.linearize(plant.model(p), q, qd)
        for _ in range(3):
            xi = rng.standard_normal(lin.T.shape[1] + 2)
            xi *= 1e-6 / np.linalg.norm(xi)  # a perturbation of size 1e-6 along the constraint manifold
            dz, du = lin.T @ xi[:-2], xi[-2:]
            N0 = plant.rhs(0.0, z0, u0, p)
            first = A @ dz + B @ du
            one_sided = plant.rhs(0.0, z0 + dz, u0 + du, p) - N0
            assert np.linalg.norm(one_sided - first) <= 1e-6 * np.linalg.norm(first)
            # the symmetric difference cancels the second-order term: agreement to rounding
            central = 0.5 * (plant.rhs(0.0, z0 + dz, u0 + du, p) - plant.rhs(0.0, z0 - dz, u0 - du, p))
            assert np.linalg.norm(central - first) <= 1e-8 * np.linalg.norm(first)


def test_bicycle_upright_under_lqr_with_gravity_mismatch(bike):
    plant, q0, qd0 = bike
    lin = ukdyn.linearize(plant.model(plant.nominal), q0, qd0, independent_coordinates=("phi", "delta"),
                          independent_speeds=("phi", "delta"), method="complex-step")
    assert np.max(lin.eigenvalues.real) > 1.0  # 3 m/s: weave unstable (Meijaard et al. 2007)
    _, ctrl = manifold_lqr(lin, np.diag([10.0, 10.0, 1.0, 1.0]), np.eye(2), minimal=True)
    p_true = plant.parameters(scale={"g": 1.05})
    qd = qd0.copy()
    qd[3] = 0.2  # a push: lean rate 0.2 rad/s, the other speeds follow from rolling
    qt, qdt = consistent_state(plant.model(p_true), q0, qd, independent_coordinates=INDEPENDENT_Q,
                               independent_speeds=INDEPENDENT_QD)
    ro = rollout(plant, ctrl, qt, qdt, t_final=1.6, dt=0.04, true_parameters=p_true)
    assert ro.status == 0, ro.message
    lean = np.abs(ro.z[:, 3])
    assert lean.max() < 0.05 and lean[-1] < 0.2 * lean.max()
    r, _ = ukdyn.linearization.constraint_jacobian(plant.model(p_true), ro.z[-1, :8], ro.z[-1, 8:])
    assert np.max(np.abs(r)) < 1e-5  # contact and rolling kept up to the RK4 drift (A q'' = b is enforced)


def test_bad_input_is_refused(uni):
    cp = uni[0]
    with pytest.raises(ModelError, match="no input matrix"):
        ConstrainedPlant(rolling_disk())
    with pytest.raises(ArgumentError, match="MechanicalSystem or NumericSystem"):
        ConstrainedPlant(object())
    with pytest.raises(ParameterError, match="unknown parameter 'mass'"):
        cp.parameters(scale={"mass": 1.1})
    with pytest.raises(ShapeError, match="parameter vector"):
        cp.model(np.ones(2))
    with pytest.raises(ArgumentError, match="family and values are for a NumericSystem"):
        ConstrainedPlant(unicycle(), values={"m": 1.0})
    with pytest.raises(ArgumentError, match="ParametricPlant or ConstrainedPlant"):
        rollout(object(), lambda t, q, qd: np.zeros(2), np.zeros(3), np.zeros(3), t_final=0.02, dt=0.01)
    with pytest.raises(ConstraintError, match="no consistent state"):
        # heading and both speeds fixed with a lateral velocity: rolling cannot hold
        consistent_state(unicycle(), np.zeros(3), np.array([0.0, 1.0, 0.0]), independent_speeds=(0, 1, 2))


def test_numeric_system_with_a_family_of_parameters():
    s = unicycle()
    fam = lambda v: unicycle({**dict(zip(("L", "R", "m", "I_zz", "sigma"), s_nom)), **v}).numeric  # noqa: E731
    s_nom = [s.parameters[s.symbol(k)] for k in ("L", "R", "m", "I_zz", "sigma")]
    cp = ConstrainedPlant(s.numeric, family=fam, values={"m": s_nom[2]})
    ref = ConstrainedPlant(s)
    z = np.array([0.1, 0.2, 0.3, 0.4 * np.cos(0.3), 0.4 * np.sin(0.3), 0.5])
    u = np.array([0.3, -0.1])
    for scale in (1.0, 1.3):
        a = cp.rhs(0.0, z, u, cp.parameters(scale={"m": scale}))
        b = ref.rhs(0.0, z, u, ref.parameters(scale={"m": scale}))
        assert np.max(np.abs(a - b)) <= 1e-12 * np.max(np.abs(b))
    assert cp.jacobian_method == "central"


@pytest.mark.slow
def test_bicycle_monte_carlo_with_rider_mismatch_and_ekf():
    """Rider mass and inertia ±15 %, initial lean, noisy lean/steer sensor through the EKF: upright."""
    s = bk.bicycle(symbolic=("m_B", *RIDER_INERTIA))
    plant = ConstrainedPlant(s)
    assert plant.parameter_names == ("I_Bxx", "I_Bxz", "I_Byy", "I_Bzz", "g", "m_B")
    q0, qd0 = bk.upright_state(s, 3.0)
    lin = ukdyn.linearize(s, q0, qd0, independent_coordinates=("phi", "delta"), independent_speeds=("phi", "delta"))
    _, ctrl = manifold_lqr(lin, np.diag([10.0, 10.0, 1.0, 1.0]), np.eye(2), minimal=True)
    dt, T = 0.02, 2.0
    sensors = [pose_sensor(8, sigma=[0.005, 0.002, 0.01, 0.01], indices=[3, 6, 11, 14]),
               constraint_sensor(s, sigma=1e-6)]
    ekf = make_ekf(plant, dt, Disturbances(), sensors=sensors, accel_std=1.0)
    plan = ukdyn.Plan(ukdyn.Path(xi=ukdyn.planning.GAMMA, eta=0 * ukdyn.planning.GAMMA), ukdyn.linear_time_law(beta=3.0))
    z0 = np.concatenate([q0, qd0])
    # at the nominal parameters the Jacobians use the model's own kernels (sparse complex step)
    Ja, Ba = plant.jacobians(0.0, z0, np.ones(2), plant.nominal)
    lb = ukdyn.linearize(plant.model(plant.nominal), q0, qd0, u=np.ones(2), method="complex-step")
    assert np.max(np.abs(Ja - lb.A)) <= 1e-12 * np.max(np.abs(lb.A)) and np.max(np.abs(Ba - lb.B)) <= 1e-12
    rng = np.random.default_rng(0)
    for s_m, s_i, lean0 in ((1.15, 0.85, 0.05), (0.85, 1.15, -0.05)):
        p_true = plant.parameters(scale={"m_B": s_m, **dict.fromkeys(RIDER_INERTIA, s_i)})
        q = q0.copy()
        q[3] = lean0
        qt, qdt = consistent_state(plant.model(p_true), q, qd0, independent_coordinates=INDEPENDENT_Q,
                                   independent_speeds=INDEPENDENT_QD)
        P0 = 1e-6 * np.eye(16)
        P0[3, 3] += 0.05**2
        ro = rollout(plant, ctrl, qt, qdt, t_final=T, dt=dt, true_parameters=p_true, estimator=ekf,
                     zhat0=np.concatenate([q0, qd0]), P0=P0, sensor_noise=rng.standard_normal((101, 10)))
        assert ro.status == 0, ro.message
        lean = ro.z[:, 3]
        assert np.max(np.abs(lean)) < 1.2 * abs(lean0)  # bounded: no overshoot beyond the initial lean
        assert np.max(np.abs(lean[ro.t >= 1.5])) < 0.4 * abs(lean0)  # decaying (slowest closed-loop pole -2.1)
        assert np.max(np.abs(ro.zhat[ro.t >= 1.0, 3] - lean[ro.t >= 1.0])) < 0.01  # the EKF tracks the lean
        met = tracking_metrics(plan, ro)
        assert not met.failed and np.isfinite(met.effort)


def test_bicycle_symbolic_parameters_are_checked():
    with pytest.raises(ParameterError, match="symbolic must be a sequence of parameter names"):
        bk.bicycle(symbolic="m_B")
    with pytest.raises(ParameterError, match="symbolic must be a sequence of parameter names"):
        bk.bicycle(symbolic=("rider_mass",))
