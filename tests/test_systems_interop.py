"""Import of sympy.physics.mechanics models (LagrangesMethod, KanesMethod)."""

import numpy as np
import pytest
import sympy as sp
from sympy.physics import mechanics as me

import ukdyn
from ukdyn.systems import cartpole as cp
from ukdyn.systems import pendulum as pd
from ukdyn.systems.mechanics_interop import from_mechanics


def _particle_lm():
    x, y = me.dynamicsymbols("x y")
    m, g = sp.symbols("m g")
    N = me.ReferenceFrame("N")
    O = me.Point("O")
    P = O.locatenew("P", x * N.x + y * N.y)
    P.set_vel(N, P.pos_from(O).dt(N))
    lm = me.LagrangesMethod(me.Lagrangian(N, me.Particle("p", P, m)), [x, y],
                            forcelist=[(P, -m * g * N.y)], frame=N)
    lm.form_lagranges_equations()
    return lm, (x, y)


def test_lagrange_import_with_constraint_equals_native_pendulum():
    lm, (x, y) = _particle_lm()
    l = sp.Symbol("l")
    s = from_mechanics(lm, parameters={"m": 1.0, "g": 9.81, "l": 1.0},
                       constraints=[("holonomic", (x**2 + y**2 - l**2) / 2)])
    ref = pd.simple_pendulum()
    rng = np.random.default_rng(11)
    for _ in range(10):
        q, qd = pd.simple_pendulum_state(ref, rng.uniform(-3, 3), rng.uniform(-3, 3))
        a, b = ukdyn.forward_dynamics(s, 0.0, q, qd), ukdyn.forward_dynamics(ref, 0.0, q, qd)
        np.testing.assert_allclose(a.qdd, b.qdd, rtol=0, atol=1e-12 * np.linalg.norm(b.qdd))
        np.testing.assert_allclose(a.Qc, b.Qc, rtol=0, atol=1e-12 * np.linalg.norm(b.Qc))


def test_kane_import_with_input_gives_cartpole():
    x, th = me.dynamicsymbols("x theta")
    ux, uth = me.dynamicsymbols("u_x u_theta")
    F = me.dynamicsymbols("F")
    p = cp.DEFAULTS
    N = me.ReferenceFrame("N")
    O = me.Point("O")
    O.set_vel(N, 0)
    C = O.locatenew("C", x * N.x)
    C.set_vel(N, ux * N.x)
    B = N.orientnew("B", "Axis", [th, N.z])
    B.set_ang_vel(N, uth * N.z)
    P = C.locatenew("P", -p["l"] * B.y)
    P.v2pt_theory(C, N, B)
    km = me.KanesMethod(N, q_ind=[x, th], u_ind=[ux, uth], kd_eqs=[x.diff() - ux, th.diff() - uth])
    km.kanes_equations([me.Particle("c", C, p["m_c"]), me.Particle("b", P, p["m"])],
                       [(C, F * N.x), (P, -p["m"] * p["g"] * N.y)])
    s = from_mechanics(km, inputs=[F])
    assert s.coords.names == ("x", "theta") and s.input_names == ("F",)
    ref = cp.cartpole()
    rng = np.random.default_rng(12)
    for _ in range(10):
        q, v, u = rng.uniform(-3, 3, 2), rng.uniform(-3, 3, 2), rng.uniform(-5, 5, 1)
        a, b = ukdyn.forward_dynamics(s, 0.0, q, v, u=u), ukdyn.forward_dynamics(ref, 0.0, q, v, u=u)
        np.testing.assert_allclose(a.qdd, b.qdd, rtol=0, atol=1e-12 * np.linalg.norm(b.qdd))


def test_bad_inputs_are_rejected():
    with pytest.raises(ukdyn.ModelError, match="LagrangesMethod or KanesMethod"):
        from_mechanics(object())
    lm, (x, y) = _particle_lm()
    with pytest.raises(ukdyn.ModelError, match="unknown kind"):
        from_mechanics(lm, parameters={"m": 1.0, "g": 9.81}, constraints=[("rolling", x)])
    with pytest.raises(ukdyn.ParameterError, match="mass"):
        from_mechanics(lm, parameters={"mass": 1.0, "g": 9.81})
