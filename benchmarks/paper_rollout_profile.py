"""Issue 16 profile: where the time of the paper's ellipse job (RK4, dt = 5e-3, 1000 steps) goes.

Measured in this run, against the hand-written numba kernel of benchmarks/paper_rollout.py:
one call of the generated closed loop ``_rhs`` (UEP + UK solves, Eqs. (67)-(88)) and of the
time-only block ``timeblock`` (reference, Eqs. (54), (57)) against one call of the hand kernel's
closed forms; the generated RK loop ``_run`` alone; ``CompiledSystem.rollout`` (input checks,
arrays, result) with and without the initial-constraint check; and the SIMD batch kernel on one
thread (per rollout) against the hand kernel's single rollout; the same with ``solve="closed"``.
Medians; ratios in one run.
Run: python benchmarks/paper_rollout_profile.py
"""

import statistics
import sys
import time
from pathlib import Path

import numba as nb
import numpy as np
import sympy as sp

sys.path.insert(0, str(Path(__file__).resolve().parent))
import paper_rollout as PR  # noqa: E402  (the hand kernel of the same job)

import ukdyn  # noqa: E402
import ukdyn.robots  # noqa: E402
from ukdyn import fast  # noqa: E402

CALLS = 4000  # stage evaluations of one rollout (4 stages x 1000 steps)


def med(fn, k):
    ts = []
    for _ in range(k):
        w = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - w)
    return statistics.median(ts)


def main():
    tr = ukdyn.robots.unicycle_tracking()
    plant = tr.system.eliminate_constraints(on_manifold=True)
    plan = ukdyn.paper_ellipse()
    q0, qd0 = plan.initial_state()
    y, t = plant.coords.q[1], plant.coords.t
    cs = fast.compile_system(plant, law=tr.law, reference=plan, outputs={"y": y - sp.Function("eta")(t)},
                             backend="numba")
    cs.rollout(q0, qd0, t_final=PR.T, dt=PR.DT)
    # solve="closed": the law's closed-form inputs (Eq. (87)), guarded
    ck = fast.compile_system(plant, law=tr.law, reference=plan, outputs={"y": y - sp.Function("eta")(t)},
                             backend="numba", solve="closed")
    ck.rollout(q0, qd0, t_final=PR.T, dt=PR.DT)
    mk = ck._m
    m = cs._m
    p, s0, z0 = cs.parameters(None), cs._angle0.copy(), np.r_[q0, qd0]
    hp = np.array([PR.P[k] for k in ("L", "R", "m", "Izz", "sigma")])
    pp = np.empty(m.NPP)
    m.prepare(p, pp)
    rhs_, tb_, hand_f = m._rhs, m.timeblock, PR._hand_f

    @nb.njit
    def loop_tb(n, p, pp, s):
        a = 0.0
        for i in range(n):
            T = tb_(i * 1e-3, p, pp, s)
            a += T[0]
        return a

    @nb.njit
    def loop_rhs(n, T, p, pp):
        a = 0.0
        for i in range(n):
            r = rhs_(i * 1e-3, T, (0.1, 0.2, 0.3 + i * 1e-6, 0.4, 0.5, 0.6), p, pp)
            a += r[1]
        return a

    @nb.njit
    def loop_hand(n, L, R, mm, Izz, sg):
        a = 0.0
        for i in range(n):
            r = hand_f(i * 1e-3, 0.3 + i * 1e-6, 0.4, 0.5, 0.6, L, R, mm, Izz, sg)
            a += r[0]
        return a

    T = tb_(0.1, p, pp, s0.copy())
    loop_tb(2, p, pp, s0.copy()), loop_rhs(2, T, p, pp), loop_hand(2, *hp)
    PR.hand_kernel(z0, hp, PR.DT, PR.N)
    Z, U, acc = np.empty((PR.N + 1, 6)), np.empty((PR.N + 1, 2)), np.zeros(1)
    B = 512
    ZB, PB = np.tile(z0, (B, 1)), np.ascontiguousarray(np.tile(p, (B, 1)))
    Zf, accb, st, fs = np.zeros((B, 6)), np.zeros((B, 1)), np.zeros(B, dtype=np.int64), np.zeros(B, dtype=np.int64)
    m._batch(ZB, PB, s0.copy(), 0.0, PR.DT, 2, Zf, accb, st, fs, 0, 1)
    mk._batch(ZB, PB, s0.copy(), 0.0, PR.DT, 2, Zf, accb, st, fs, 0, 1)
    fns = {
        "hand kernel, one rollout": lambda: PR.hand_kernel(z0, hp, PR.DT, PR.N),
        f"{CALLS} x hand closed forms (ref. inside)": lambda: loop_hand(CALLS, *hp),
        f"{CALLS} x generated _rhs": lambda: loop_rhs(CALLS, T, p, pp),
        f"{CALLS // 2} x generated timeblock": lambda: loop_tb(CALLS // 2, p, pp, s0.copy()),
        "generated _run (kernel only)": lambda: m._run(z0, p, s0.copy(), 0.0, PR.DT, PR.N, Z, U, acc, True, Z[-1]),
        "CompiledSystem.rollout": lambda: cs.rollout(q0, qd0, t_final=PR.T, dt=PR.DT),
        "CompiledSystem.rollout, no initial check": lambda: cs.rollout(q0, qd0, t_final=PR.T, dt=PR.DT,
                                                                       check_initial=False),
        "solve='closed': generated _run": lambda: mk._run(z0, p, s0.copy(), 0.0, PR.DT, PR.N, Z, U, acc, True, Z[-1]),
        "solve='closed': CompiledSystem.rollout": lambda: ck.rollout(q0, qd0, t_final=PR.T, dt=PR.DT),
    }
    res = {k: [] for k in fns}
    for _ in range(101):  # interleaved, so that the load of the machine hits all alike
        for k, f in fns.items():
            w = time.perf_counter()
            f()
            res[k].append(time.perf_counter() - w)
    th = statistics.median(res["hand kernel, one rollout"])
    print(f"{'part':44s} {'median':>11s} {'/ hand rollout':>15s}")
    for k, v in res.items():
        tt = statistics.median(v)
        print(f"{k:44s} {tt * 1e6:8.1f} us {tt / th:14.2f}")
    tv = med(lambda: m._batch(ZB, PB, s0.copy(), 0.0, PR.DT, PR.N, Zf, accb, st, fs, 0, B // 8), 5) / B
    tw = med(lambda: [PR.hand_kernel(z0, hp, PR.DT, PR.N) for _ in range(64)], 5) / 64
    print(f"{'SIMD batch kernel, one thread, per rollout':44s} {tv * 1e6:8.1f} us {tv / tw:14.2f}")
    tk = med(lambda: mk._batch(ZB, PB, s0.copy(), 0.0, PR.DT, PR.N, Zf, accb, st, fs, 0, B // 8), 5) / B
    print(f"{'  the same, solve=closed':44s} {tk * 1e6:8.1f} us {tk / tw:14.2f}")


if __name__ == "__main__":
    main()
