"""Build and solve time of the N-link chain vs N, as ratios to a dense KKT solve.

For each N: time to build the symbolic model (MechanicalSystem + compiled
kernels) and the vectorized NumericSystem, and the time of one evaluation +
Udwadia–Kalaba solve (median of repeats), each divided by the time of a dense
KKT solve [[M, Aᵀ], [A, 0]] [q''; λ] = [Q; b] of the same (M, Q, A, b)
measured in the same run.  Also prints max |q''_UK - q''_KKT| / |q''|.

    python benchmarks/nlink_scaling.py [--sizes 1 2 5 10 20 50 100] [--max-symbolic 100]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import ukdyn
from ukdyn.systems.nlink import chain_state, nlink_chain, nlink_chain_numeric


def _median_time(fn, repeats: int) -> float:
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[1, 2, 5, 10, 20, 50, 100])
    ap.add_argument("--max-symbolic", type=int, default=100, help="largest N built symbolically")
    ap.add_argument("--repeats", type=int, default=20)
    a = ap.parse_args()
    print(f"{'N':>4} {'n':>4} {'KKT [ms]':>9} {'sym build [s]':>13} {'(xKKT)':>9} {'num build [ms]':>14} "
          f"{'UK solve sym (xKKT)':>19} {'UK solve num (xKKT)':>19} {'UK num [ms]':>11} {'rel err':>9}")
    rng = np.random.default_rng(0)
    for N in a.sizes:
        q, qd = chain_state(N, rng.uniform(-1, 1, N), rng.uniform(-1, 1, N))
        t0 = time.perf_counter()
        sn = nlink_chain_numeric(N)
        num_build = time.perf_counter() - t0
        terms = sn.evaluate(0.0, q, qd)
        M, Q, A, b = terms.M, terms.Q, terms.A, terms.b
        n, m = M.shape[0], A.shape[0]
        K = np.block([[M, A.T], [A, np.zeros((m, m))]])
        rhs = np.concatenate([Q, b])

        def kkt():
            return np.linalg.solve(K, rhs)

        t_kkt = _median_time(kkt, a.repeats)
        qdd_kkt = kkt()[:n]
        t_num = _median_time(lambda: ukdyn.forward_dynamics(sn, 0.0, q, qd), a.repeats)
        err = np.linalg.norm(ukdyn.forward_dynamics(sn, 0.0, q, qd).qdd - qdd_kkt) / np.linalg.norm(qdd_kkt)
        if N <= a.max_symbolic:
            t0 = time.perf_counter()
            ss = nlink_chain(N)
            _ = ss.numeric
            sym_build = time.perf_counter() - t0
            ukdyn.forward_dynamics(ss, 0.0, q, qd)  # first call
            t_sym = _median_time(lambda: ukdyn.forward_dynamics(ss, 0.0, q, qd), max(3, a.repeats // 4))
            sym = f"{sym_build:13.2f} {sym_build / t_kkt:9.2e}"
            sym_s = f"{t_sym / t_kkt:19.1f}"
        else:
            sym, sym_s = f"{'-':>13} {'-':>9}", f"{'-':>19}"
        print(f"{N:4d} {n:4d} {t_kkt * 1e3:9.3f} {sym} {num_build * 1e3:14.2f} {sym_s} "
              f"{t_num / t_kkt:19.1f} {t_num * 1e3:11.3f} {err:9.1e}", flush=True)


if __name__ == "__main__":
    main()
