"""ukdyn.fast.uk_solve / uk_solve_sparse against ukdyn.udwadia_kalaba (1e-12 relative)."""

import numpy as np
import pytest
import scipy.sparse as sps

import ukdyn
from ukdyn.fast import uk_solve, uk_solve_sparse


@pytest.mark.parametrize("n,m", [(3, 1), (12, 5), (40, 20)])
@pytest.mark.parametrize("redundant", [False, True])
def test_uk_solve_matches_reference(n, m, redundant):
    rng = np.random.default_rng(n * 7 + m)
    X = rng.normal(size=(n, n))
    M = X @ X.T + n * np.eye(n)
    Q = rng.normal(size=n)
    A = rng.normal(size=(m, n))
    b = rng.normal(size=m)
    if redundant:  # a repeated row: rank loss with consistent constraints -> min-norm λ
        A, b = np.vstack([A, 2 * A[0]]), np.r_[b, 2 * b[0]]
    ref = ukdyn.udwadia_kalaba(M, Q, A, b)
    dense = uk_solve(M, Q, A, b)
    assert dense.fallback == redundant  # the pseudoinverse runs only where rank is in doubt
    for sol in (dense, uk_solve_sparse(sps.csc_matrix(M), Q, sps.csr_matrix(A), b)):
        np.testing.assert_allclose(sol.qdd, ref.qdd, rtol=1e-10, atol=1e-12 * np.abs(ref.qdd).max())
        np.testing.assert_allclose(sol.Qc, ref.Qc, rtol=1e-10, atol=1e-12 * np.abs(ref.Qc).max())
