"""The Whipple bicycle held upright by an LQR through an EKF, under rider mass/inertia mismatch.

    python examples/bicycle_lqr_robustness.py [OUT_DIR] [RUNS]   (default: a temporary directory, 20 runs)

The nonlinear 8-coordinate bicycle (ukdyn.systems.bicycle: one holonomic contact constraint and four
rolling constraints, enforced by the Udwadia–Kalaba solve) rides at 3 m/s, inside its weave-unstable
speed range (below the weave speed 4.29 m/s).  Nothing is eliminated symbolically:

1. ``ukdyn.linearize`` gives the lean/steer model (φ, δ, φ', δ') at upright straight-ahead motion and
   ``manifold_lqr`` an LQR on it (lean and steer torques);
2. ``ConstrainedPlant`` is the closed-loop plant: the numeric UK solve with the rider's mass and inertia
   (m_B, I_B) as run-time parameters, Jacobians by ``ukdyn.linearize``;
3. every run draws a plant whose rider mass and inertia differ from the model's by up to ±15 % and an
   initial lean of up to ±0.05 rad; the controller sees an EKF estimate (``make_ekf`` with a lean/steer
   sensor — lean, steer and their rates, with noise — and ``constraint_sensor``, which keeps the
   estimate on the contact constraints).

Writes ``results.csv`` (one row per run: mismatch, initial lean, max lean and its mean over the last 0.5 s, peak torque,
estimation error, and ``tracking_metrics`` against the straight-ahead plan), ``lean.png`` and prints a
summary.
"""

import sys
import tempfile
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np

import ukdyn
from ukdyn.control import (ConstrainedPlant, Disturbances, consistent_state, constraint_sensor, make_ekf,
                           manifold_lqr, pose_sensor, rollout, tracking_metrics)
from ukdyn.io import write_rows_csv
from ukdyn.systems import bicycle as bk

out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(tempfile.mkdtemp(prefix="ukdyn-bicycle-lqr-"))
out.mkdir(parents=True, exist_ok=True)
RUNS = int(sys.argv[2]) if len(sys.argv) > 2 else 20
V, DT, T_FINAL = 3.0, 0.02, 3.0
RIDER_INERTIA = ("I_Bxx", "I_Byy", "I_Bzz", "I_Bxz")
INDEPENDENT_Q = ("x", "y", "psi", "phi", "theta_R", "delta", "theta_F")  # pitch follows from the contact
INDEPENDENT_QD = ("x", "phi", "delta")  # the other speeds follow from rolling
PHI, DELTA = 3, 6  # indices of lean and steer in q

t0 = time.perf_counter()
bike = bk.bicycle(symbolic=("m_B", *RIDER_INERTIA))
plant = ConstrainedPlant(bike)
q0, qd0 = bk.upright_state(bike, V)
z0 = np.concatenate([q0, qd0])
lin = ukdyn.linearize(bike, q0, qd0, independent_coordinates=("phi", "delta"), independent_speeds=("phi", "delta"))
K, controller = manifold_lqr(lin, np.diag([10.0, 10.0, 1.0, 1.0]), np.eye(2), minimal=True)
closed = np.linalg.eigvals(lin.A_min - lin.B_min @ K)
sensors = [pose_sensor(8, sigma=[0.005, 0.002, 0.01, 0.01], indices=[PHI, DELTA, 8 + PHI, 8 + DELTA],
                       name="lean/steer"),
           constraint_sensor(bike, sigma=1e-6)]
ekf = make_ekf(plant, DT, Disturbances(), sensors=sensors, accel_std=1.0)
n_meas = sum(s.sigma.size for s in sensors)
plan = ukdyn.Plan(ukdyn.Path(xi=ukdyn.planning.GAMMA, eta=0 * ukdyn.planning.GAMMA, name="straight"),
                  ukdyn.linear_time_law(beta=V))
setup = time.perf_counter() - t0

rng = np.random.default_rng(2018)
steps = int(round(T_FINAL / DT))
rows, leans = [], []
t1 = time.perf_counter()
for run in range(RUNS):
    s_m, s_i = rng.uniform(0.85, 1.15, size=2)
    lean0 = rng.uniform(-0.05, 0.05)
    p_true = plant.parameters(scale={"m_B": s_m, **dict.fromkeys(RIDER_INERTIA, s_i)})
    q = q0.copy()
    q[PHI] = lean0
    qt, qdt = consistent_state(plant.model(p_true), q, qd0, independent_coordinates=INDEPENDENT_Q,
                               independent_speeds=INDEPENDENT_QD)
    P0 = 1e-6 * np.eye(16)
    P0[PHI, PHI] += 0.05**2  # the filter starts at the upright state, unsure of the lean
    ro = rollout(plant, controller, qt, qdt, t_final=T_FINAL, dt=DT, true_parameters=p_true, estimator=ekf,
                 zhat0=z0, P0=P0, sensor_noise=rng.standard_normal((steps + 1, n_meas)))
    met = tracking_metrics(plan, ro)
    lean = ro.z[:, PHI]
    settled = ro.t >= 1.0
    rows.append([run, s_m, s_i, lean0, float(np.max(np.abs(lean))), float(np.mean(np.abs(lean[ro.t >= 2.5]))),
                 float(np.max(np.abs(ro.z[:, DELTA]))), float(np.max(np.abs(ro.u))),
                 float(np.max(np.abs(ro.zhat[settled, PHI] - lean[settled]))), met.effort,
                 met.max_heading_error, met.final_error, ro.status])
    leans.append(lean)
study = time.perf_counter() - t1

header = ["run", "m_B_scale", "I_B_scale", "lean0 [rad]", "max_lean [rad]", "mean_lean_last_0.5s [rad]",
          "max_steer [rad]", "peak_torque [N m]", "lean_estimate_error_after_1s [rad]", "effort [N2 m2 s]",
          "max_heading_error [rad]", "final_position_error [m]", "status"]
write_rows_csv(out / "results.csv", header, rows)
fig, ax = plt.subplots(figsize=(6, 3.5))
for lean in leans:
    ax.plot(ro.t, np.degrees(lean), lw=0.8)
ax.set_xlabel("t [s]")
ax.set_ylabel("lean φ [deg]")
ax.set_title(f"Whipple bicycle at {V} m/s, LQR + EKF, {RUNS} mismatched plants")
fig.tight_layout()
fig.savefig(out / "lean.png", dpi=120)
plt.close(fig)

res = np.array([r[4:9] for r in rows], dtype=float)
ok = all(r[-1] == 0 for r in rows) and bool(np.all(res[:, 0] < 0.1)) and bool(np.all(res[:, 1] < 0.02))
print(f"open-loop eigenvalues at {V} m/s: {np.round(lin.eigenvalues, 4)} (weave unstable)")
print(f"LQR closed loop: {np.round(closed, 4)}")
print(f"{RUNS} runs of {T_FINAL} s (dt = {DT} s): every run upright: {ok}; max |lean| {res[:, 0].max():.4f} rad, "
      f"mean |lean| over the last 0.5 s <= {res[:, 1].max():.2e} rad, peak torque {res[:, 3].max():.2f} N m, "
      f"lean estimate error after 1 s <= {res[:, 4].max():.2e} rad")
print(f"setup {setup:.1f} s (derivation + compilation), study {study:.1f} s "
      f"({1e3 * study / (RUNS * steps):.1f} ms per closed-loop step with the EKF)")
print(f"wrote {out / 'results.csv'} and {out / 'lean.png'}")
if not ok:
    sys.exit("a run did not stay upright")
