"""Robot towing a trailer (absolute coordinates, 2 holonomic + 2 nonholonomic
constraints) vs Maggi's (Kane's) equations in the independent speeds (v, ω)."""

import numpy as np
import sympy as sp

import ukdyn
from ukdyn.systems import trailer as tr
from ukdyn.stabilization import drift, simulate_projected

P = tr.DEFAULTS


def _maggi():
    """q' = S(q) ν, ν = [v, ω];  Sᵀ M S ν' = Sᵀ (Q + B u - M S' ν)."""
    x1, y1, t1, x2, y2, t2 = qs = sp.symbols("x1 y1 t1 x2 y2 t2")
    v, w = sp.symbols("v w")
    c, d = P["c"], P["d"]
    w2 = v * sp.sin(t1 - t2) / d
    qd = sp.Matrix([v * sp.cos(t1), v * sp.sin(t1), w,
                    v * sp.cos(t1) + c * w2 * sp.sin(t2), v * sp.sin(t1) - c * w2 * sp.cos(t2), w2])
    S = qd.jacobian([v, w])
    Sdot = sp.Matrix(6, 2, lambda i, j: sum(sp.diff(S[i, j], qs[k]) * qd[k] for k in range(6)))
    Sdot_nu = Sdot * sp.Matrix([v, w])
    f_S = sp.lambdify((qs, v, w), S)
    f_Sd = sp.lambdify((qs, v, w), Sdot_nu)
    f_qd = sp.lambdify((qs, v, w), qd)
    return f_S, f_Sd, f_qd


def test_matches_maggi_equations():
    s = tr.robot_with_trailer()
    f_S, f_Sd, f_qd = _maggi()
    M = np.diag([P["m1"], P["m1"], P["I1"], P["m2"], P["m2"], P["I2"]])
    rng = np.random.default_rng(10)
    for _ in range(15):
        x, y, a, b = rng.uniform(-2, 2, 4)
        v, w = rng.uniform(-1, 1, 2)
        u = rng.uniform(-0.05, 0.05, 2)
        q, qd = tr.trailer_state(s, x, y, a, b, v, w)
        np.testing.assert_allclose(qd, np.array(f_qd(q, v, w), float).ravel(), atol=1e-15)
        S = np.array(f_S(q, v, w), float)
        Sd = np.array(f_Sd(q, v, w), float).ravel()
        B = s.input_influence(0.0, q)
        Q = -P["sigma"] * qd * np.array([1, 1, 0, 1, 1, 0]) + B @ u
        nud = np.linalg.solve(S.T @ M @ S, S.T @ (Q - M @ Sd))
        qdd = S @ nud + Sd
        res = ukdyn.forward_dynamics(s, 0.0, q, qd, u=u)
        np.testing.assert_allclose(res.qdd, qdd, rtol=0, atol=1e-10 * np.linalg.norm(qdd))
        Qc = M @ qdd - Q
        np.testing.assert_allclose(res.Qc, Qc, rtol=0, atol=1e-10 * np.linalg.norm(Qc))
        assert abs(res.Qc @ qd) <= 1e-12 * np.linalg.norm(res.Qc) * np.linalg.norm(qd)
        for k in ("hitch", "no_slip"):  # each group does no work on its own
            assert abs(res.Qc_groups[k] @ qd) <= 1e-12 * np.linalg.norm(res.Qc) * np.linalg.norm(qd)


def test_drift_and_projection():
    d = tr.demo()
    r = ukdyn.simulate(d.system, d.q0, d.qd0, t_final=1.0, dt=0.01, controller=d.controller)
    rp = simulate_projected(d.system, d.q0, d.qd0, t_final=1.0, dt=0.01, controller=d.controller)
    dp = drift(d.system, rp)
    assert dp["f"].max() <= 1e-12 and dp["g"].max() <= 1e-12
    np.testing.assert_allclose(rp.q[-1], r.q[-1], atol=1e-8)  # projection changes only the drift
