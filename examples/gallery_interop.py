"""Import a sympy.physics.mechanics model (KanesMethod) and simulate it with ukdyn.

A particle on a rod of length l (the pendulum) written in Cartesian coordinates
with Kane's method; the rod is added on the ukdyn side as a holonomic constraint.

    python examples/gallery_interop.py
"""

import numpy as np
import sympy as sp
from sympy.physics import mechanics as me

import ukdyn
from ukdyn.systems.mechanics_interop import from_mechanics

x, y = me.dynamicsymbols("x y")
ux, uy = me.dynamicsymbols("u_x u_y")
m, g, l = sp.symbols("m g l")
N = me.ReferenceFrame("N")
O = me.Point("O")
P = O.locatenew("P", x * N.x + y * N.y)
P.set_vel(N, ux * N.x + uy * N.y)
km = me.KanesMethod(N, q_ind=[x, y], u_ind=[ux, uy], kd_eqs=[x.diff() - ux, y.diff() - uy])
km.kanes_equations([me.Particle("p", P, m)], [(P, -m * g * N.y)])

sysm = from_mechanics(km, parameters={"m": 1.0, "g": 9.81, "l": 1.0},
                      constraints=[("holonomic", (x**2 + y**2 - l**2) / 2)], name="Kane pendulum")
res = ukdyn.simulate(sysm, [np.sin(1.0), -np.cos(1.0)], [0.0, 0.0], t_final=2.0, dt=0.01)
E = 0.5 * np.sum(res.qd**2, axis=1) + 9.81 * res.q[:, 1]
print(f"{sysm.name}: coordinates {sysm.coords.names}, energy drift {np.ptp(E):.2e}, "
      f"max |f| {np.max(np.abs(res.residual_f)):.2e}")
