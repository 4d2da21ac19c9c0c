"""Feedforward + sampled feedback + EKF on the paper's figure eight, against the paper's law.

The plant's mass and inertia are 10 % above the model's, the robot starts 5 cm off the path with
a 0.05 rad heading error, and the pose is measured every step with 1 mm / 1 mrad noise.

    python examples/closed_loop_eight.py [OUT_DIR]   (default: a temporary directory)
"""

import sys
import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import ukdyn  # noqa: E402
from ukdyn.control import (COMBINED, FastLaw, ParametricPlant, SampledFeedback, make_ekf, paper_law,  # noqa: E402
                           perturbed_initial_state, regular_law, rollout, tracking_metrics, travel_direction)
from ukdyn.robots.unicycle import unicycle  # noqa: E402

out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(tempfile.mkdtemp(prefix="ukdyn-closed-loop-"))
out.mkdir(parents=True, exist_ok=True)
plan = ukdyn.paper_eight()
plant = ParametricPlant(unicycle().eliminate_constraints(on_manifold=True))
dt, T = 5e-3, 5.0
controllers = {
    "paper's law (Eq. 88)": FastLaw(paper_law(), plan.reference),
    "feedforward + sampled feedback": SampledFeedback(
        FastLaw(regular_law(direction=travel_direction(plan)), plan.reference), plan.state),
}
q0, qd0 = perturbed_initial_state(plan, COMBINED)
qr0, qdr0 = plan.initial_state()
ekf = make_ekf(plant, dt, COMBINED)
noise = np.random.default_rng(1).standard_normal((round(T / dt) + 1, 3))
P0 = np.diag([0.05**2] * 3 + [0.1**2] * 3)
fig, ax = plt.subplots(figsize=(6, 4))
ev = plan.evaluate(np.linspace(0.0, T, 1001))
ax.plot(ev["xi"], ev["eta"], "k--", lw=1, label="planned path", zorder=3)
for name, ctl in controllers.items():
    ro = rollout(plant, ctl, q0, qd0, t_final=T, dt=dt, true_parameters=plant.parameters(scale={"m": 1.1, "I_zz": 1.1}),
                 estimator=ekf, zhat0=np.r_[qr0, qdr0], P0=P0, sensor_noise=noise)
    m = tracking_metrics(plan, ro, window=(2.0, 5.0))
    print(f"{name:32s} position RMS over [2, 5] s {m.pos_rms:.3e} m, final error {m.final_error:.3e} m, "
          f"peak torque {m.peak_torque:.3g} N m" + ("" if ro.status == 0 else f"  ({ro.message})"))
    ok = np.isfinite(ro.z[:, 0]) & (np.abs(ro.z[:, 0]) < 10) & (np.abs(ro.z[:, 1]) < 10)
    ax.plot(ro.z[ok, 0], ro.z[ok, 1], lw=1.2, label=name)
ax.set_xlabel("x (m)")
ax.set_ylabel("y (m)")
ax.set_aspect("equal")
ax.legend(fontsize=8)
fig.tight_layout()
fig.savefig(out / "closed_loop_eight.png", dpi=120)
print(f"figure: {out / 'closed_loop_eight.png'}")
