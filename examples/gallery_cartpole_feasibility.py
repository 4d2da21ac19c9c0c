"""Cart-pole: a realizable prescribed pole motion (UEP) and an unrealizable one.

    python examples/gallery_cartpole_feasibility.py
"""

import numpy as np

import ukdyn
from ukdyn.systems import cartpole as cp
from ukdyn.feasibility import simulate_tracking

law = cp.pole_tracking()
ref = cp.swing_reference(0.6, 2.0)
q0, qd0 = np.array([0.0, 0.0]), np.array([0.0, 0.6 * np.pi])
res = simulate_tracking(law, ref, q0, qd0, t_final=2.0, dt=0.01)
err = np.max(np.abs(res.q[:, 1] - [ref(t)["theta_d"][0] for t in res.t]))
print(f"pole tracking: max |θ - θ_d| = {err:.2e}, max |F| = {np.max(np.abs(res.u)):.3f} N")

ref2 = cp.swing_reference(0.6, 2.0, x_amplitude=0.2)
try:
    cp.cart_and_pole_tracking()
except ukdyn.UnrealizableTrajectoryError as exc:
    print("TrackingLaw refused x_d and θ_d together:", str(exc)[:120], "...")
rep = cp.cart_and_pole_report(ref2, np.linspace(0.0, 2.0, 41))
print(rep.message)
