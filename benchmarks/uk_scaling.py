"""Issue 4: Udwadia–Kalaba solve time vs size for an N-link planar chain in absolute
coordinates (n = 3N, M block diagonal, 2N joint constraints, A banded).

Prints the curve for N = 1 ... 100: N, n, n_c and the median solve time of ukdyn.udwadia_kalaba
(certified Cholesky, SVD where rank is in doubt), ukdyn.fast.uk_solve (Cholesky + solves, pinv only
where rank is in doubt) and ukdyn.fast.uk_solve_sparse (sparse LU), plus the max |q''| difference;
then, for each solver, the exponent k of time ∝ N^k fitted (least squares in log-log) over
N = 10 ... 100 and over N = 30 ... 100.  BLAS runs on one thread (set before NumPy is imported)
so that the curve measures the algorithms, not thread scheduling.
Run: python benchmarks/uk_scaling.py   (about 30 s)
"""

import os

for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import statistics  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402
import scipy.sparse as sps  # noqa: E402

import ukdyn  # noqa: E402
from ukdyn.fast import uk_solve, uk_solve_sparse  # noqa: E402

SIZES = (*range(1, 11), 12, 15, 20, 25, 30, 40, 50, 60, 70, 80, 90, 100)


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


def fit_exponent(N, t, lo):
    """k of t ∝ N^k, least squares in log-log over N >= lo."""
    N, t = np.asarray(N, float), np.asarray(t, float)
    keep = N >= lo
    return float(np.polyfit(np.log(N[keep]), np.log(t[keep]), 1)[0])


def main():
    rng = np.random.default_rng(0)
    print(f"{'N':>4s} {'n':>4s} {'n_c':>4s} {'udwadia_kalaba [ms]':>20s} {'fast dense [ms]':>16s} {'fast sparse [ms]':>17s} {'max|dqdd|':>10s}")
    rows = []
    for N in SIZES:
        M, Q, A, b = chain(N, rng)
        Ms, As = sps.csc_matrix(M), sps.csr_matrix(A)
        k = 21 if N <= 30 else 9
        t0, r0 = med(lambda: ukdyn.udwadia_kalaba(M, Q, A, b), k)
        t1, r1 = med(lambda: uk_solve(M, Q, A, b), k)
        t2, r2 = med(lambda: uk_solve_sparse(Ms, Q, As, b), k)
        d = max(np.abs(r1.qdd - r0.qdd).max(), np.abs(r2.qdd - r0.qdd).max())
        rows.append((N, t0, t1, t2))
        print(f"{N:4d} {3 * N:4d} {2 * N:4d} {t0 * 1e3:20.3f} {t1 * 1e3:16.3f} {t2 * 1e3:17.3f} {d:10.1e}", flush=True)
    Ns = [r[0] for r in rows]
    print("\nscaling, time ∝ N^k (least squares in log-log):")
    for j, name in enumerate(("ukdyn.udwadia_kalaba", "fast.uk_solve (dense)", "fast.uk_solve_sparse"), start=1):
        ts = [r[j] for r in rows]
        print(f"  {name:24s} k = {fit_exponent(Ns, ts, 10):.2f} (N = 10..100), {fit_exponent(Ns, ts, 30):.2f} "
              f"(N = 30..100); t(100)/t(10) = {ts[-1] / ts[Ns.index(10)]:.1f}")


if __name__ == "__main__":
    main()
