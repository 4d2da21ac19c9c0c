"""The compiled study path (ukdyn.fast.study) against the Python closed loop it replaces.

Plant kernels: against ParametricPlant's own methods (NumPy on the symbolic model) at random
states, inputs and parameters.
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("numba")

from ukdyn.fast.study.plant_kernel import compile_plant  # noqa: E402
from ukdyn.robots.unicycle_robustness import default_plant  # noqa: E402


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a - b)) / max(1.0, float(np.max(np.abs(b)))))


@pytest.fixture(scope="module")
def kernels():
    return compile_plant(default_plant())


@pytest.mark.parametrize("seed", range(5))
def test_plant_kernels_equal_parametric_plant(kernels, seed):
    pl = default_plant()
    rng = np.random.default_rng(seed)
    t = float(rng.uniform(0, 5))
    z = rng.standard_normal(6) * [2, 2, 3, 5, 5, 4]
    u = rng.standard_normal(2) * 3
    p = pl.nominal * rng.uniform(0.7, 1.3, pl.nominal.size)
    f = rng.standard_normal(3)
    out = np.empty(6)
    assert kernels.rhs(t, z, u, p, f, out)
    assert _rel(out, pl.rhs(t, z, u, p, f)) <= 1e-13
    assert kernels.rhs(t, z, u, p, np.zeros(3), out)
    assert _rel(out, pl.rhs(t, z, u, p)) <= 1e-13
    M = np.empty((3, 3))
    kernels.mass(t, z[:3], p, M)
    assert _rel(M, pl.mass_matrix(t, z[:3], p)) <= 1e-13
    Q = np.empty(3)
    kernels.forces(t, z, p, Q)
    assert _rel(Q, pl.forces(t, z, p)) <= 1e-13
    B = np.empty((3, 2))
    kernels.input_matrix(t, z[:3], p, B)
    assert _rel(B, pl.input_matrix(t, z[:3], p)) <= 1e-13
    A = np.empty((kernels.n_constraints, 3))
    kernels.constraint_matrix(t, z, p, A)
    assert _rel(A, pl.constraint_matrix(t, z, p)) <= 1e-13
    J = np.empty((6, 6))
    kernels.jacobian_z(t, z, u, p, J)
    assert _rel(J, pl.jacobians(t, z, u, p)[0]) <= 1e-13
    c = np.empty(3)
    assert kernels.constrained_force(t, z, f, p, c)
    assert _rel(c, pl.constrained_force(t, z, f, p)) <= 1e-13


def test_constrained_force_does_not_skid(kernels):
    """A q'' is unchanged by the constrained part of any force (the wheels carry the lateral part)."""
    pl = default_plant()
    rng = np.random.default_rng(7)
    z = rng.standard_normal(6)
    u = rng.standard_normal(2)
    f = rng.standard_normal(3) * 10
    c = np.empty(3)
    kernels.constrained_force(0.0, z, f, pl.nominal, c)
    a0, a1 = np.empty(6), np.empty(6)
    kernels.rhs(0.0, z, u, pl.nominal, np.zeros(3), a0)
    kernels.rhs(0.0, z, u, pl.nominal, c, a1)
    A = pl.constraint_matrix(0.0, z, pl.nominal)
    assert np.max(np.abs(A @ (a1[3:] - a0[3:]))) <= 1e-13 * np.max(np.abs(f))


def test_plant_kernels_python_flavour_same_text(kernels):
    """The same printed text run as plain Python gives the same numbers (no numba)."""
    py = compile_plant(default_plant(), backend="python")
    z = np.array([0.1, -0.2, 0.3, 1.0, 0.5, -0.4])
    u = np.array([0.7, -0.2])
    p = default_plant().nominal
    a, b = np.empty(6), np.empty(6)
    kernels.rhs(0.2, z, u, p, np.zeros(3), a)
    py.rhs(0.2, z, u, p, np.zeros(3), b)
    assert np.max(np.abs(a - b)) <= 1e-15 * max(1.0, np.max(np.abs(a)))
