"""EKF against a linear Kalman filter; observability; model Jacobians."""

import numpy as np
import pytest
import scipy.linalg as sla

from ukdyn.control import (EstimatorError, ExtendedKalmanFilter, ObservabilityError, ParametricPlant,
                           Disturbances, make_ekf, odometry_sensor, pose_sensor)
from ukdyn.robots.unicycle import TABLE1, unicycle


def _linear_kf(F, H, Qd, R, x0, P0, ys):
    x, P, out = x0.copy(), P0.copy(), []
    for y in ys:
        x, P = F @ x, F @ P @ F.T + Qd
        S = H @ P @ H.T + R
        K = P @ H.T @ np.linalg.inv(S)
        x = x + K @ (y - H @ x)
        P = (np.eye(len(x)) - K @ H) @ P
        out.append((x.copy(), P.copy()))
    return out


def test_ekf_equals_linear_kf_on_linear_system():
    """Constant-velocity model (2 states): estimates agree to 1e-12, P tends to the DARE solution (1e-8)."""
    dt = 0.1
    F = np.array([[1.0, dt], [0.0, 1.0]])
    Qd = 0.01 * np.array([[dt**3 / 3, dt**2 / 2], [dt**2 / 2, dt]])
    sensor = pose_sensor(1, sigma=[0.2])
    ekf = ExtendedKalmanFilter(step=lambda t, x, u: (F @ x, F), sensors=(sensor,), process_cov=Qd)
    rng = np.random.default_rng(3)
    ys = rng.standard_normal((200, 1))
    x, P = np.array([1.0, 0.0]), np.eye(2)
    ref = _linear_kf(F, np.array([[1.0, 0.0]]), Qd, sensor.R, x, P, ys)
    for k, y in enumerate(ys):
        x, P = ekf.predict(0.0, x, P, np.zeros(0))
        x, P = ekf.update(0.0, x, P, y, [0])
        np.testing.assert_allclose(x, ref[k][0], rtol=0, atol=1e-12)
        np.testing.assert_allclose(P, ref[k][1], rtol=0, atol=1e-12)
    Pinf = sla.solve_discrete_are(F.T, np.array([[1.0], [0.0]]), Qd, sensor.R)  # prior covariance
    Pprior = F @ P @ F.T + Qd
    np.testing.assert_allclose(Pprior, Pinf, rtol=1e-8)


@pytest.fixture(scope="module")
def plant():
    return ParametricPlant(unicycle().eliminate_constraints(on_manifold=True))


def test_odometry_alone_is_refused_pose_accepted(plant):
    dist = Disturbances(position_noise=1e-3, heading_noise=1e-3)
    z = np.array([0.3, 0.2, 0.4, np.cos(0.4), np.sin(0.4), 0.5])
    u = np.array([0.1, 0.05])
    odo = odometry_sensor(L=TABLE1["L"], R=TABLE1["R"], sigma=0.01)
    with pytest.raises(ObservabilityError, match="unobservable"):
        make_ekf(plant, 5e-3, dist, sensors=[odo]).check_observable(0.0, z, u)
    make_ekf(plant, 5e-3, dist).check_observable(0.0, z, u)
    make_ekf(plant, 5e-3, dist, sensors=[odo, pose_sensor(3, sigma=[1e-3] * 3, every=10)]).check_observable(0.0, z, u)


def test_bad_sensor_and_covariance_refused():
    with pytest.raises(EstimatorError, match="sigma"):
        pose_sensor(3, sigma=[1e-3, 0.0, 1e-3])
    with pytest.raises(EstimatorError, match="semi-definite"):
        ExtendedKalmanFilter(step=lambda t, x, u: (x, np.eye(2)), sensors=(pose_sensor(1, sigma=[1.0]),),
                             process_cov=np.diag([1.0, -1.0]))


def test_rk4_jacobian_matches_finite_differences(plant):
    """Exact RK4 Jacobian vs central differences (h = 1e-6): agreement 1e-7 relative."""
    z = np.array([0.3, 0.2, 0.4, 0.7, 0.2, 0.5])
    u = np.array([0.1, -0.05])
    p = plant.nominal
    _, Phi = plant.rk4_step(0.0, z, u, p, 5e-3, jacobian=True)
    fd = np.empty((6, 6))
    for j in range(6):
        e = np.zeros(6)
        e[j] = 1e-6
        fd[:, j] = (plant.rk4_step(0.0, z + e, u, p, 5e-3)[0] - plant.rk4_step(0.0, z - e, u, p, 5e-3)[0]) / 2e-6
    np.testing.assert_allclose(Phi, fd, rtol=1e-7, atol=1e-9)  # 10x the measured error
