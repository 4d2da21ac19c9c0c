"""Issue 4 benchmark: the paper's ellipse job (RK4, dt = 5e-3, T = 5, 1000 steps).

Prints, measured in this run: time per rollout (median) of a plain NumPy loop
(the paper's MATLAB style), SymPy-lambdify + Python RK4, ukdyn.fast pure path,
ukdyn.fast compiled single rollout, batch of 10,000 (per rollout, total), and
compile time cold / cached (fresh subprocesses); ratios to the NumPy baseline;
and the y_RMS of Eq. (100) of every variant.  Run: python benchmarks/paper_rollout.py
"""

import os
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np
import sympy as sp

import ukdyn
import ukdyn.robots
from ukdyn import fast

T, DT, N = 5.0, 5e-3, 1000
P = dict(L=0.15, R=0.025, m=3.0, Izz=0.0625, sigma=0.1)


def med(fn, k):
    ts = []
    for _ in range(k):
        w = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - w)
    return statistics.median(ts), out


def uk_pinv(M, Q, A, b):
    Mi = np.linalg.inv(M)
    K = A @ Mi @ A.T
    return A.T @ np.linalg.pinv(K, rcond=1e-12) @ (b - A @ Mi @ Q)


def numpy_loop(plan):
    """Hand-written NumPy loop: Eqs. (79)-(81), (84), (92), RK4; reference by formulas."""
    L, R, m, Izz, sg = P["L"], P["R"], P["m"], P["Izz"], P["sigma"]
    M = np.diag([m, m, Izz])

    def f(t, z):
        x, y, th, xd, yd, thd = z
        g = 2.0 * t
        xi_dd = -1.5 * 4.0 * np.cos(g)
        c, s = np.cos(2 * g), np.sin(2 * g)
        phi_dd = -8.0 * np.cos(g) * np.sin(g) * 1.5 * 4 / (0.25 * np.cos(g) ** 2 + 2.25 * np.sin(g) ** 2) ** 2 * 0.25 * 0 + \
            float(phidd(t))
        Qb = np.array([m * thd * (-xd * np.sin(2 * th) + yd * np.cos(2 * th) - yd) / 2 - sg * xd,
                       m * thd * (xd * np.cos(2 * th) + xd + yd * np.sin(2 * th)) / 2 - sg * yd, 0.0])
        A = np.array([[-m * np.tan(th), m, 0.0], [1.0, 0, 0], [0, 0, 1.0]])
        b = np.array([np.tan(th) * (Qb[0]) * -1 + Qb[1] + 0.0, xi_dd, phi_dd])
        b[0] = -np.tan(th) * Qb[0] + Qb[1]  # N_u^T Q_b row of the UEP constraint
        A[0] /= np.linalg.norm(A[0]); b[0] /= np.linalg.norm([-m * np.tan(th), m, 0.0])
        Qt = uk_pinv(M, Qb, A, b)
        B = np.array([[np.cos(th) / R] * 2, [np.sin(th) / R] * 2, [L / R, -L / R]])
        u = np.linalg.lstsq(B, Qt, rcond=None)[0]
        Qp = Qb + B @ u
        return np.r_[xd, yd, thd, np.linalg.solve(M, Qp)]

    phidd = sp.lambdify(plan.law.t, plan.phiddot, "numpy")
    q0, qd0 = plan.initial_state()
    z = np.r_[q0, qd0]
    err = 0.0
    for i in range(N):
        t = i * DT
        k1 = f(t, z); k2 = f(t + DT / 2, z + DT / 2 * k1); k3 = f(t + DT / 2, z + DT / 2 * k2); k4 = f(t + DT, z + DT * k3)
        z = z + DT / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        err += (z[1] - 0.5 * np.sin(2.0 * (i + 1) * DT)) ** 2
    return np.sqrt(err / N)


def lambdify_loop(tr, plant, plan):
    """What a SymPy user writes: lambdify the closed forms, numeric UK with pinv, Python RK4."""
    law, c = tr.law, plant.coords
    sub = {k: v for k, v in law.system.parameters.items()}
    t = c.t
    xdd, pdd = sp.symbols("xdd pdd")
    rep = {sp.Function("xi")(t).diff(t, 2): xdd, sp.Function("phi")(t).diff(t, 2): pdd}
    args = [*c.q, *c.qd, xdd, pdd]
    fA = sp.lambdify(args, law.index_one.A.subs(sub), "numpy", cse=True)
    fb = sp.lambdify(args, law.index_one.b.xreplace(rep).subs(sub), "numpy", cse=True)
    fQ = sp.lambdify(args, law.total_force.subs(sub), "numpy", cse=True)
    fB = sp.lambdify(args, law.system.input_matrix.subs(sub), "numpy", cse=True)
    fP = sp.lambdify(args, plant.forces.subs(sub), "numpy", cse=True)
    M = np.array(law.system.mass_matrix.subs(sub), dtype=float)
    fr = sp.lambdify(plan.law.t, [sp.diff(plan.path.xi.subs(plan.path.gamma, plan.law.gamma), plan.law.t, 2),
                                  plan.phiddot], "numpy")
    L = np.linalg.cholesky(M)

    def f(tt, z):
        r = fr(tt)
        a = (*z, r[0], r[1])
        A = np.array(fA(*a), float); b = np.array(fb(*a), float).ravel(); Q = np.array(fQ(*a), float).ravel()
        G = np.linalg.solve(L, A.T).T
        d = 1 / np.linalg.norm(G, axis=1)
        lam = -d * (np.linalg.pinv((G * d[:, None]) @ (G * d[:, None]).T, rcond=1e-12, hermitian=True)
                    @ (d * (b - A @ np.linalg.solve(M, Q))))
        u = np.linalg.lstsq(np.array(fB(*a), float), -A.T @ lam, rcond=None)[0]
        Qp = np.array(fP(*a), float).ravel() + np.array(fB(*a), float) @ u
        return np.r_[z[3:], np.linalg.solve(M, Qp)]

    q0, qd0 = plan.initial_state()
    z = np.r_[q0, qd0]
    err = 0.0
    for i in range(N):
        tt = i * DT
        k1 = f(tt, z); k2 = f(tt + DT / 2, z + DT / 2 * k1); k3 = f(tt + DT / 2, z + DT / 2 * k2); k4 = f(tt + DT, z + DT * k3)
        z = z + DT / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        err += (z[1] - 0.5 * np.sin(2.0 * (i + 1) * DT)) ** 2
    return np.sqrt(err / N)


CHILD = r"""
import time, sympy as sp
w0 = time.perf_counter()
import ukdyn, ukdyn.robots
from ukdyn import fast
tr = ukdyn.robots.unicycle_tracking(); plant = tr.system.eliminate_constraints(on_manifold=True)
plan = ukdyn.paper_ellipse(); q0, qd0 = plan.initial_state()
y, t = plant.coords.q[1], plant.coords.t
w1 = time.perf_counter()
cs = fast.compile_system(plant, law=tr.law, reference=plan, outputs={"y": y - sp.Function("eta")(t)})
cs.rollout(q0, qd0, t_final=5.0, dt=5e-3)
cs.rollout_batch(q0, qd0, t_final=0.01, dt=5e-3)
w2 = time.perf_counter()
print(w1 - w0, w2 - w1, cs.from_cache)
"""


def compile_times():
    with tempfile.TemporaryDirectory() as d:
        env = {**os.environ, "UKDYN_CACHE_DIR": d}
        out = []
        for _ in range(2):
            r = subprocess.run([sys.executable, "-c", CHILD], env=env, capture_output=True, text=True, check=True)
            out.append([float(x) if x not in ("True", "False") else x for x in r.stdout.split()])
    return out


def main():
    tr = ukdyn.robots.unicycle_tracking()
    plant = tr.system.eliminate_constraints(on_manifold=True)
    plan = ukdyn.paper_ellipse()
    q0, qd0 = plan.initial_state()
    y, t = plant.coords.q[1], plant.coords.t
    outs = {"y": y - sp.Function("eta")(t)}
    ref = ukdyn.simulate(plant, q0, qd0, t_final=T, dt=DT, controller=tr.controller(plan))
    y_ref = float(np.sqrt(np.mean((ref.q[1:, 1] - plan.evaluate(ref.t)["eta"][1:]) ** 2)))
    comp = fast.compile_system(plant, law=tr.law, reference=plan, outputs=outs, backend="numba")
    pure = fast.compile_system(plant, law=tr.law, reference=plan, outputs=outs, backend="python")
    comp.rollout(q0, qd0, t_final=T, dt=DT)
    comp.rollout_batch(q0, qd0, t_final=0.01, dt=DT)
    rows = []
    tn, yn = med(lambda: numpy_loop(plan), 5)
    rows.append(("plain NumPy loop (baseline)", tn, yn))
    tl, yl = med(lambda: lambdify_loop(tr, plant, plan), 3)
    rows.append(("SymPy lambdify + Python RK4", tl, yl))
    tp, rp = med(lambda: pure.rollout(q0, qd0, t_final=T, dt=DT), 5)
    rows.append(("ukdyn.fast pure path (python)", tp, rp.rms["y"]))
    tc, rc = med(lambda: comp.rollout(q0, qd0, t_final=T, dt=DT), 51)
    rows.append(("ukdyn.fast compiled single", tc, rc.rms["y"]))
    B = 10_000
    tb, rb = med(lambda: comp.rollout_batch(np.tile(q0, (B, 1)), qd0, t_final=T, dt=DT), 3)
    rows.append((f"ukdyn.fast batch {B} (per rollout)", tb / B, float(rb.rms["y"][0])))
    print(f"ukdyn.simulate reference y_RMS = {y_ref:.10e}   (numba threads: {__import__('numba').config.NUMBA_NUM_THREADS})")
    print(f"{'variant':40s} {'median/rollout':>14s} {'ratio to NumPy':>15s} {'y_RMS':>18s} {'rel. to simulate':>17s}")
    for name, tt, yr in rows:
        print(f"{name:40s} {tt * 1e3:11.4f} ms {tn / tt:14.1f}x {yr:18.10e} {abs(yr - y_ref) / y_ref:17.2e}")
    print(f"{'batch of 10,000 total wall':40s} {tb:12.3f} s   (all batch y_RMS equal: {bool(np.all(rb.rms['y'] == rb.rms['y'][0]))})")
    ct = compile_times()
    print(f"symbolic model build (ukdyn core, not cached): {ct[0][0]:.2f} s")
    print(f"compile cold  (codegen + numba JIT, rollout + batch): {ct[0][1]:.2f} s  from_cache={ct[0][2]}")
    print(f"compile cached (second process):                      {ct[1][1]:.2f} s  from_cache={ct[1][2]}")


if __name__ == "__main__":
    main()
