"""Cost of the ConstrainedPlant closed loop on the 8-coordinate Whipple bicycle.

    python benchmarks/constrained_plant.py [RUNS]   (default 20)

Measures, with the rider's mass and inertia as run-time parameters (bicycle(symbolic=...)):
derivation and compilation; one rhs (numeric UK solve) and one Jacobian (ukdyn.linearize) at the
nominal and at perturbed parameters; the per-step cost of a rollout without and with the EKF; and the
time of a RUNS-run Monte-Carlo study as in examples/bicycle_lqr_robustness.py (3 s at dt = 0.02 s).
Wall-clock and process CPU time are both printed: on a shared machine the CPU time is the
comparable number.
"""

import sys
import time

import numpy as np

import ukdyn
from ukdyn.control import (ConstrainedPlant, Disturbances, consistent_state, constraint_sensor, make_ekf,
                           manifold_lqr, pose_sensor, rollout)
from ukdyn.systems import bicycle as bk

RUNS = int(sys.argv[1]) if len(sys.argv) > 1 else 20
INERTIA = ("I_Bxx", "I_Byy", "I_Bzz", "I_Bxz")


def clock():
    return time.perf_counter(), time.process_time()


def since(c0, per=1):
    w, c = clock()
    return (w - c0[0]) / per, (c - c0[1]) / per


def best(fn, repeats=30):
    fn()
    out = []
    for _ in range(repeats):
        c0 = clock()
        fn()
        out.append(since(c0))
    return min(o[0] for o in out), min(o[1] for o in out)


c0 = clock()
bike = bk.bicycle(symbolic=("m_B", *INERTIA))
plant = ConstrainedPlant(bike)
plant.model(plant.nominal)  # compiles the parametric kernels
print("derive + compile the plant: %.2f s wall, %.2f s CPU" % since(c0))
c0 = clock()
q0, qd0 = bk.upright_state(bike, 3.0)
lin = ukdyn.linearize(bike, q0, qd0, independent_coordinates=("phi", "delta"), independent_speeds=("phi", "delta"))
print("compile the model's own kernels + first linearization: %.2f s wall, %.2f s CPU" % since(c0))
K, ctrl = manifold_lqr(lin, np.diag([10.0, 10.0, 1.0, 1.0]), np.eye(2), minimal=True)
z0 = np.concatenate([q0, qd0])
u = np.array([0.1, -0.2])
p_pert = plant.parameters(scale={"m_B": 1.1, **dict.fromkeys(INERTIA, 0.9)})
plant.model(p_pert)
print(f"{'one evaluation':52s} {'wall ms':>8s} {'CPU ms':>8s}")
for label, fn in [("forward_dynamics (reference)", lambda: ukdyn.forward_dynamics(bike, 0.0, q0, qd0, u=u)),
                  ("ConstrainedPlant.rhs", lambda: plant.rhs(0.0, z0, u, p_pert)),
                  ("ConstrainedPlant.jacobians, nominal (model's kernels)", lambda: plant.jacobians(0.0, z0, u, plant.nominal)),
                  ("ConstrainedPlant.jacobians, perturbed (parametric)", lambda: plant.jacobians(0.0, z0, u, p_pert))]:
    w, c = best(fn, 10 if "jacobians" in label else 50)
    print(f"{label:52s} {1e3 * w:8.2f} {1e3 * c:8.2f}")

dt, T = 0.02, 3.0
steps = int(round(T / dt))
q = q0.copy()
q[3] = 0.05
qt, qdt = consistent_state(plant.model(p_pert), q, qd0, independent_coordinates=("x", "y", "psi", "phi", "theta_R",
                                                                                  "delta", "theta_F"),
                           independent_speeds=("x", "phi", "delta"))
c0 = clock()
ro = rollout(plant, ctrl, qt, qdt, t_final=T, dt=dt, true_parameters=p_pert)
w, c = since(c0, steps)
print(f"rollout without estimator: {1e3 * w:.2f} ms wall, {1e3 * c:.2f} ms CPU per step (status {ro.status})")
sensors = [pose_sensor(8, sigma=[0.005, 0.002, 0.01, 0.01], indices=[3, 6, 11, 14]), constraint_sensor(bike, sigma=1e-6)]
ekf = make_ekf(plant, dt, Disturbances(), sensors=sensors, accel_std=1.0)
rng = np.random.default_rng(0)
P0 = 1e-6 * np.eye(16)
P0[3, 3] += 0.05**2
c0 = clock()
for run in range(RUNS):
    s_m, s_i = rng.uniform(0.85, 1.15, 2)
    p = plant.parameters(scale={"m_B": s_m, **dict.fromkeys(INERTIA, s_i)})
    q[3] = rng.uniform(-0.05, 0.05)
    qt, qdt = consistent_state(plant.model(p), q, qd0, independent_coordinates=("x", "y", "psi", "phi", "theta_R",
                                                                                "delta", "theta_F"),
                               independent_speeds=("x", "phi", "delta"))
    ro = rollout(plant, ctrl, qt, qdt, t_final=T, dt=dt, true_parameters=p, estimator=ekf, zhat0=z0, P0=P0,
                 sensor_noise=rng.standard_normal((steps + 1, 10)))
    assert ro.status == 0, ro.message
w, c = since(c0)
print(f"{RUNS}-run study with the EKF ({steps} steps each): {w:.1f} s wall, {c:.1f} s CPU "
      f"({1e3 * c / (RUNS * steps):.1f} ms CPU per step)")
