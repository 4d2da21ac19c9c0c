"""Issue 4: Udwadia–Kalaba solve time vs size for an N-link planar chain in absolute
coordinates (n = 3N, M block diagonal, 2N joint constraints, A banded).

Prints N, n, n_c and the median solve time of ukdyn.udwadia_kalaba (certified Cholesky, SVD where rank is in doubt),
ukdyn.fast.uk_solve (Cholesky + solves, pinv only where rank is in doubt) and
ukdyn.fast.uk_solve_sparse (sparse LU), plus the max |q''| difference.
Run: python benchmarks/uk_scaling.py
"""

import statistics
import time

import numpy as np
import scipy.sparse as sps

import ukdyn
from ukdyn.fast import uk_solve, uk_solve_sparse


def chain(N, rng):
    n = 3 * N
    m, ell = 1.0, 0.5
    M = np.diag(np.tile([m, m, m * ell**2 / 12], N))
    th = rng.uniform(-1, 1, N)
    A = np.zeros((2 * N, n))
    for i in range(N):
        # joint i: tip of link i-1 (or the ground) = base of link i
        A[2 * i, 3 * i], A[2 * i + 1, 3 * i + 1] = 1.0, 1.0
        A[2 * i, 3 * i + 2] = 0.5 * ell * np.sin(th[i])
        A[2 * i + 1, 3 * i + 2] = -0.5 * ell * np.cos(th[i])
        if i:
            A[2 * i, 3 * i - 3], A[2 * i + 1, 3 * i - 2] = -1.0, -1.0
            A[2 * i, 3 * i - 1] = 0.5 * ell * np.sin(th[i - 1])
            A[2 * i + 1, 3 * i - 1] = -0.5 * ell * np.cos(th[i - 1])
    Q = np.tile([0.0, -9.81 * m, 0.0], N)
    b = rng.normal(size=2 * N)
    return M, Q, A, b


def med(fn, k=7):
    ts = []
    for _ in range(k):
        w = time.perf_counter()
        r = fn()
        ts.append(time.perf_counter() - w)
    return statistics.median(ts), r


def main():
    rng = np.random.default_rng(0)
    print(f"{'N':>4s} {'n':>4s} {'n_c':>4s} {'udwadia_kalaba [ms]':>20s} {'fast dense [ms]':>16s} {'fast sparse [ms]':>17s} {'max|dqdd|':>10s}")
    for N in (1, 2, 3, 5, 10, 20, 30, 50, 70, 100):
        M, Q, A, b = chain(N, rng)
        Ms, As = sps.csc_matrix(M), sps.csr_matrix(A)
        t0, r0 = med(lambda: ukdyn.udwadia_kalaba(M, Q, A, b))
        t1, r1 = med(lambda: uk_solve(M, Q, A, b))
        t2, r2 = med(lambda: uk_solve_sparse(Ms, Q, As, b))
        d = max(np.abs(r1.qdd - r0.qdd).max(), np.abs(r2.qdd - r0.qdd).max())
        print(f"{N:4d} {3 * N:4d} {2 * N:4d} {t0 * 1e3:20.3f} {t1 * 1e3:16.3f} {t2 * 1e3:17.3f} {d:10.1e}")


if __name__ == "__main__":
    main()
