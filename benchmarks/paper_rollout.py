"""Issues 4 and 16 benchmark: the paper's ellipse job (RK4, dt = 5e-3, T = 5, 1000 steps).

Prints, measured in this run: time per rollout (median) of a plain NumPy loop
(the paper's MATLAB style), SymPy-lambdify + Python RK4, ukdyn.fast pure path,
a hand-written numba kernel of the same closed forms (scalars only, the reference
typed in; single and threaded batch), ukdyn.fast compiled single rollout, batch of
10,000 (per rollout, total), and compile time cold / cached (fresh subprocesses)
per phase (``CompiledSystem.timings``); ratios to the NumPy baseline and to the
hand kernel; and the y_RMS of Eq. (100) of every variant.
Run: python benchmarks/paper_rollout.py
"""

import os
import statistics
import subprocess
import sys
import tempfile
import time

import math

import numba as nb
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


def rk4_ellipse_y_rms(f, plan):
    """Hand-written RK4 loop (Eqs. 93-95) and the ellipse's y_RMS of Eq. (100), η = 0.5 sin(2t)."""
    q0, qd0 = plan.initial_state()
    z = np.r_[q0, qd0]
    err = 0.0
    for i in range(N):
        t = i * DT
        k1 = f(t, z); k2 = f(t + DT / 2, z + DT / 2 * k1); k3 = f(t + DT / 2, z + DT / 2 * k2); k4 = f(t + DT, z + DT * k3)
        z = z + DT / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        err += (z[1] - 0.5 * np.sin(2.0 * (i + 1) * DT)) ** 2
    return np.sqrt(err / N)


def numpy_loop(plan):
    """Hand-written loop like the paper's MATLAB code: closed forms typed in by hand.

    Plant M q'' = Q_σ + Q_r + Q_u with Q_r of Eq. (51); inputs of Eq. (87);
    reference ξ̈ of Eq. (54) and φ̈ of Eq. (57) for the ellipse (96)-(97); RK4.
    """
    L, R, m, Izz, sg = P["L"], P["R"], P["m"], P["Izz"], P["sigma"]
    a, b, beta = 1.5, 0.5, 2.0

    def f(t, z):
        x, y, th, xd, yd, thd = z
        g = beta * t
        x1, y1 = -a * np.sin(g), b * np.cos(g)
        x2, y2 = -a * np.cos(g), -b * np.sin(g)
        x3, y3 = a * np.sin(g), -b * np.cos(g)
        xi_dd = x2 * beta**2
        s2 = x1 * x1 + y1 * y1
        phi_dd = s2**-2 * (-(y1**2) * (beta**2 * (-2 * x2 * y2 + y1 * x3)) - x1**2 * (beta**2 * (2 * x2 * y2 + y1 * x3))
                           + x1**3 * (beta**2 * y3) + x1 * y1 * (beta**2 * (2 * x2**2 - 2 * y2**2 + y1 * y3)))
        c, s = np.cos(th), np.sin(th)
        w = c * xd + s * yd
        a1 = sg * xd + m * s * thd * w + m * xi_dd  # Eq. (83)
        a2 = Izz * phi_dd
        u1 = R / (2 * c) * a1 + R / (2 * L) * a2  # Eq. (87)
        u2 = R / (2 * c) * a1 - R / (2 * L) * a2
        v1, v2 = u1 + u2, u1 - u2
        xdd = (-sg * xd - m * s * thd * w + v1 * c / R) / m  # Eqs. (51), (58), (59)
        ydd = (-sg * yd + m * c * thd * w + v1 * s / R) / m
        thdd = (v2 * L / R) / Izz
        return np.array([xd, yd, thd, xdd, ydd, thdd])

    return rk4_ellipse_y_rms(f, plan)


def lambdify_loop(tr, plant, plan):
    """What a SymPy user writes: lambdify the closed-form closed loop
    M⁻¹ (Q_σ + Q_r + B_u u_t) with u_t of Eq. (87), and a Python RK4 loop."""
    law, c = tr.law, plant.coords
    sub = dict(law.system.parameters)
    t = c.t
    xdd, pdd = sp.symbols("xdd pdd")
    rep = {sp.Function("xi")(t).diff(t, 2): xdd, sp.Function("phi")(t).diff(t, 2): pdd}
    args = [*c.q, *c.qd, xdd, pdd]
    M, B = law.system.mass_matrix, law.system.input_matrix
    acc = sp.lambdify(args, (M.inv() * (plant.forces + B * law.inputs)).xreplace(rep).subs(sub), "numpy", cse=True)
    fr = sp.lambdify(plan.law.t, [sp.diff(plan.path.xi.subs(plan.path.gamma, plan.law.gamma), plan.law.t, 2),
                                  plan.phiddot], "numpy")

    def f(tt, z):
        r = fr(tt)
        return np.r_[z[3:], np.asarray(acc(*z, r[0], r[1]), dtype=float).ravel()]

    return rk4_ellipse_y_rms(f, plan)


# ------------------------------------------------------------------ the expert's hand kernel
A_ELL, B_ELL, BETA = 1.5, 0.5, 2.0  # ellipse (96)-(97), γ = β t


@nb.njit(inline="always")
def _hand_f(t, th, xd, yd, thd, L, R, m, Izz, sg):
    """q'' of the closed loop (Eqs. (51), (54), (57), (83), (87)) in scalars, the reference typed in."""
    g = BETA * t
    sgm, cgm = math.sin(g), math.cos(g)
    x1, y1 = -A_ELL * sgm, B_ELL * cgm
    x2, y2 = -A_ELL * cgm, -B_ELL * sgm
    x3, y3 = A_ELL * sgm, -B_ELL * cgm
    b2 = BETA * BETA
    xi_dd = x2 * b2
    s2 = x1 * x1 + y1 * y1
    phi_dd = (-(y1 * y1) * (b2 * (-2 * x2 * y2 + y1 * x3)) - x1 * x1 * (b2 * (2 * x2 * y2 + y1 * x3))
              + x1 * x1 * x1 * (b2 * y3) + x1 * y1 * (b2 * (2 * x2 * x2 - 2 * y2 * y2 + y1 * y3))) / (s2 * s2)
    c, s = math.cos(th), math.sin(th)
    w = c * xd + s * yd
    a1 = sg * xd + m * s * thd * w + m * xi_dd
    a2 = Izz * phi_dd
    u1 = R / (2 * c) * a1 + R / (2 * L) * a2
    u2 = R / (2 * c) * a1 - R / (2 * L) * a2
    v1, v2 = u1 + u2, u1 - u2
    return ((-sg * xd - m * s * thd * w + v1 * c / R) / m, (-sg * yd + m * c * thd * w + v1 * s / R) / m,
            (v2 * L / R) / Izz)


@nb.njit(nogil=True)
def hand_kernel(z0, p, dt, nsteps):
    """RK4 (Eqs. (93)-(95)) of the closed loop in scalar tuples, no arrays; y_RMS of Eq. (100)."""
    L, R, m, Izz, sg = p[0], p[1], p[2], p[3], p[4]
    x, y, th, xd, yd, thd = z0[0], z0[1], z0[2], z0[3], z0[4], z0[5]
    err = 0.0
    h2, h6 = dt / 2, dt / 6
    for i in range(nsteps):
        t = i * dt
        a1, b1, c1 = _hand_f(t, th, xd, yd, thd, L, R, m, Izz, sg)
        xd2, yd2, thd2 = xd + h2 * a1, yd + h2 * b1, thd + h2 * c1
        a2, b2, c2 = _hand_f(t + h2, th + h2 * thd, xd2, yd2, thd2, L, R, m, Izz, sg)
        xd3, yd3, thd3 = xd + h2 * a2, yd + h2 * b2, thd + h2 * c2
        a3, b3, c3 = _hand_f(t + h2, th + h2 * thd2, xd3, yd3, thd3, L, R, m, Izz, sg)
        xd4, yd4, thd4 = xd + dt * a3, yd + dt * b3, thd + dt * c3
        a4, b4, c4 = _hand_f(t + dt, th + dt * thd3, xd4, yd4, thd4, L, R, m, Izz, sg)
        x = x + h6 * (xd + 2 * xd2 + 2 * xd3 + xd4)
        y = y + h6 * (yd + 2 * yd2 + 2 * yd3 + yd4)
        th = th + h6 * (thd + 2 * thd2 + 2 * thd3 + thd4)
        xd = xd + h6 * (a1 + 2 * a2 + 2 * a3 + a4)
        yd = yd + h6 * (b1 + 2 * b2 + 2 * b3 + b4)
        thd = thd + h6 * (c1 + 2 * c2 + 2 * c3 + c4)
        e = y - 0.5 * math.sin(2.0 * (i + 1) * dt)
        err += e * e
    return math.sqrt(err / nsteps)


@nb.njit(parallel=True)
def hand_batch(Z0, P, dt, nsteps, out):
    """The hand kernel over a batch on numba's threads (prange)."""
    for b in nb.prange(Z0.shape[0]):
        out[b] = hand_kernel(Z0[b], P[b], dt, nsteps)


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
print(" ".join(f"{k}={v:.2f}" for k, v in cs.timings.items()))
"""


def compile_times():
    with tempfile.TemporaryDirectory() as d:
        env = {**os.environ, "UKDYN_CACHE_DIR": d}
        out = []
        for _ in range(2):
            r = subprocess.run([sys.executable, "-c", CHILD], env=env, capture_output=True, text=True, check=True)
            first, phases = r.stdout.strip().splitlines()
            out.append([float(x) if x not in ("True", "False") else x for x in first.split()] + [phases])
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
    comp_c = fast.compile_system(plant, law=tr.law, reference=plan, outputs=outs, backend="c")
    comp_c.rollout(q0, qd0, t_final=T, dt=DT)
    # solve="closed": the law's inputs from their closed form (Eq. (87)), guarded (opt-in)
    closed = fast.compile_system(plant, law=tr.law, reference=plan, outputs=outs, backend="numba", solve="closed")
    closed.rollout(q0, qd0, t_final=T, dt=DT)
    closed.rollout_batch(q0, qd0, t_final=0.01, dt=DT)
    closed_c = fast.compile_system(plant, law=tr.law, reference=plan, outputs=outs, backend="c", solve="closed")
    closed_c.rollout(q0, qd0, t_final=T, dt=DT)
    z0 = np.r_[q0, qd0]
    hp = np.array([P["L"], P["R"], P["m"], P["Izz"], P["sigma"]])
    hand_kernel(z0, hp, DT, N)
    hand_batch(np.tile(z0, (2, 1)), np.tile(hp, (2, 1)), DT, 2, np.empty(2))
    rows = []
    tn, yn = med(lambda: numpy_loop(plan), 5)
    rows.append(("plain NumPy loop (baseline)", tn, yn))
    tl, yl = med(lambda: lambdify_loop(tr, plant, plan), 3)
    rows.append(("SymPy lambdify + Python RK4", tl, yl))
    tp, rp = med(lambda: pure.rollout(q0, qd0, t_final=T, dt=DT), 5)
    rows.append(("ukdyn.fast pure path (python)", tp, rp.rms["y"]))
    # hand kernel and compiled single interleaved, so that the load of the machine hits both alike
    th_, tc_, tcc_, tk_, tkc_ = [], [], [], [], []
    for _ in range(101):
        w = time.perf_counter()
        yh = hand_kernel(z0, hp, DT, N)
        th_.append(time.perf_counter() - w)
        w = time.perf_counter()
        rc = comp.rollout(q0, qd0, t_final=T, dt=DT)
        tc_.append(time.perf_counter() - w)
        w = time.perf_counter()
        rcc = comp_c.rollout(q0, qd0, t_final=T, dt=DT)
        tcc_.append(time.perf_counter() - w)
        w = time.perf_counter()
        rk = closed.rollout(q0, qd0, t_final=T, dt=DT)
        tk_.append(time.perf_counter() - w)
        w = time.perf_counter()
        rkc = closed_c.rollout(q0, qd0, t_final=T, dt=DT)
        tkc_.append(time.perf_counter() - w)
    th, tc, tcc = statistics.median(th_), statistics.median(tc_), statistics.median(tcc_)
    tk, tkc = statistics.median(tk_), statistics.median(tkc_)
    rows.append(("hand-written numba kernel (scalars)", th, yh))
    rows.append(("ukdyn.fast compiled single", tc, rc.rms["y"]))
    rows.append((f"ukdyn.fast single, backend={comp_c.backend!r}", tcc, rcc.rms["y"]))
    rows.append(("ukdyn.fast single, solve='closed'", tk, rk.rms["y"]))
    rows.append((f"  solve='closed', backend={closed_c.backend!r}", tkc, rkc.rms["y"]))
    B = 10_000
    ZB, PB, yb = np.tile(z0, (B, 1)), np.tile(hp, (B, 1)), np.empty(B)
    thb, _ = med(lambda: hand_batch(ZB, PB, DT, N, yb), 3)
    rows.append((f"hand kernel batch {B} (prange, per rollout)", thb / B, float(yb[0])))
    tb, rb = med(lambda: comp.rollout_batch(np.tile(q0, (B, 1)), qd0, t_final=T, dt=DT), 3)
    rows.append((f"ukdyn.fast batch {B} (per rollout)", tb / B, float(rb.rms["y"][0])))
    tbc, rbc = med(lambda: comp_c.rollout_batch(np.tile(q0, (B, 1)), qd0, t_final=T, dt=DT), 3)
    rows.append((f"ukdyn.fast batch {B}, backend={comp_c.backend!r}", tbc / B, float(rbc.rms["y"][0])))
    tkb, rkb = med(lambda: closed.rollout_batch(np.tile(q0, (B, 1)), qd0, t_final=T, dt=DT), 3)
    rows.append((f"ukdyn.fast batch {B}, solve='closed'", tkb / B, float(rkb.rms["y"][0])))
    print(f"ukdyn.simulate reference y_RMS = {y_ref:.10e}   (numba threads: {__import__('numba').config.NUMBA_NUM_THREADS})")
    print(f"{'variant':40s} {'median/rollout':>14s} {'ratio to NumPy':>15s} {'y_RMS':>18s} {'rel. to NumPy':>14s} {'rel. to simulate':>17s}")
    for name, tt, yr in rows:
        print(f"{name:40s} {tt * 1e3:11.4f} ms {tn / tt:14.1f}x {yr:18.10e} {abs(yr - yn) / yn:14.2e} {abs(yr - y_ref) / y_ref:17.2e}")
    print(f"{'batch of 10,000 total wall':40s} {tb:12.3f} s   (all batch y_RMS equal: {bool(np.all(rb.rms['y'] == rb.rms['y'][0]))})")
    print(f"ratio compiled single / hand kernel single: {tc / th:.2f}  (issue 16 target <= 1.0); "
          f"backend={comp_c.backend!r}: {tcc / th:.2f}; C rollout == numba rollout bit for bit: "
          f"{bool(np.array_equal(rcc.z, rc.z) and np.array_equal(rcc.u, rc.u))}")
    print(f"ratio compiled batch / hand kernel batch:   {tb / thb:.2f}  (issue 16 target <= 0.5); "
          f"backend={comp_c.backend!r}: {tbc / thb:.2f} (scalar C kernel on threads, no numba compile)")
    print(f"solve='closed': single / hand kernel single: {tk / th:.2f}, backend={closed_c.backend!r}: {tkc / th:.2f}; "
          f"batch / hand kernel batch: {tkb / thb:.2f}; batch == single bit for bit: "
          f"{bool(np.all(rkb.rms['y'] == rk.rms['y']) and np.array_equal(rkb.z_final[0], rk.z[-1]))}; "
          f"C == numba: {bool(np.array_equal(rkc.z, rk.z))}")
    print(f"solve='closed' vs 'uk': max |dq| {np.abs(rk.q - rc.q).max():.2e}, max |dqd| {np.abs(rk.qd - rc.qd).max():.2e}, "
          f"max |du| {np.abs(rk.u - rc.u).max():.2e}, y_RMS {abs(rk.rms['y'] - rc.rms['y']) / rc.rms['y']:.2e} relative")
    ct = compile_times()
    print(f"symbolic model build (ukdyn core, not cached): {ct[0][0]:.2f} s")
    print(f"compile cold  (spec + codegen + numba JIT, rollout + batch): {ct[0][1]:.2f} s  from_cache={ct[0][2]}")
    print(f"    phases (s): {ct[0][3]}")
    print(f"compile cached (second process):                             {ct[1][1]:.2f} s  from_cache={ct[1][2]}")
    print(f"    phases (s): {ct[1][3]}")


if __name__ == "__main__":
    main()
