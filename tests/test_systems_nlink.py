"""N-link chain in absolute coordinates vs a minimal-coordinate model (absolute
joint angles), symbolic vs vectorized builder, energy and projection."""

import numpy as np
import pytest

import ukdyn
from ukdyn.systems import nlink as nl
from ukdyn.stabilization import drift, simulate_projected

P = nl.DEFAULTS


def _minimal_qdd(N, phi, om):
    """Cartesian q'' of the chain from M(φ) φ'' = -Σ m J_iᵀ J̇_i φ' + Q_φ."""
    m, L, g = P["m"], P["L"], P["g"]
    C = np.tril(np.full((N, N), L), -1) + np.diag(np.full(N, L / 2))  # r_i = Σ_j C_ij e(φ_j)
    de = np.stack([np.cos(phi), np.sin(phi)])  # de/dφ, (2, N)
    dde = np.stack([-np.sin(phi), np.cos(phi)])
    Jx, Jy = C * de[0], C * de[1]  # (N, N)
    Mm = m * (Jx.T @ Jx + Jy.T @ Jy) + np.eye(N) * m * L**2 / 12
    cx, cy = C @ (dde[0] * om**2), C @ (dde[1] * om**2)
    rhs = -m * (Jx.T @ cx + Jy.T @ cy) - m * g * Jy.sum(axis=0)
    a = np.linalg.solve(Mm, rhs)
    ax, ay = Jx @ a + cx, Jy @ a + cy
    return np.column_stack([ax, ay, a]).reshape(-1)


@pytest.mark.parametrize("N", [1, 2, 5, 12])
def test_chain_matches_minimal_model(N):
    s = nl.nlink_chain(N) if N <= 5 else nl.nlink_chain_numeric(N)
    rng = np.random.default_rng(N)
    for _ in range(10):
        phi, om = rng.uniform(-np.pi, np.pi, N), rng.uniform(-2, 2, N)
        q, qd = nl.chain_state(N, phi, om)
        ref = _minimal_qdd(N, phi, om)
        res = ukdyn.forward_dynamics(s, 0.0, q, qd)
        np.testing.assert_allclose(res.qdd, ref, rtol=0, atol=1e-10 * np.linalg.norm(ref))
        assert abs(res.Qc @ qd) <= 1e-10 * np.linalg.norm(res.Qc) * np.linalg.norm(qd)


def test_numeric_builder_equals_symbolic():
    N = 4
    s, sn = nl.nlink_chain(N), nl.nlink_chain_numeric(N)
    rng = np.random.default_rng(7)
    q, qd = rng.standard_normal(3 * N), rng.standard_normal(3 * N)  # off-manifold too
    a, b = s.evaluate(0.0, q, qd), sn.evaluate(0.0, q, qd)
    for x, y in ((a.M, b.M), (a.Q, b.Q), (a.A, b.A), (a.b, b.b)):
        np.testing.assert_allclose(x, y, rtol=0, atol=1e-14)
    np.testing.assert_allclose(s.numeric.position_residual(0.0, q), sn.position_residual(0.0, q), atol=1e-14)


def test_chain_energy_and_projection():
    d = nl.demo(3)
    r = ukdyn.simulate(d.system, d.q0, d.qd0, t_final=0.5, dt=0.005)
    E = np.array([d.energy(t, q, v) for t, q, v in zip(r.t, r.q, r.qd)])
    assert np.ptp(E) <= 1e-5 * max(1.0, abs(E[0]))
    rp = simulate_projected(d.system, d.q0, d.qd0, t_final=0.5, dt=0.005)
    dp = drift(d.system, rp)
    assert dp["f"].max() <= 1e-8 and dp["g"].max() <= 1e-8


def test_bad_N_and_parameters():
    with pytest.raises(ukdyn.ModelError, match="N"):
        nl.nlink_chain_numeric(0)
    with pytest.raises(ukdyn.ParameterError, match="unknown"):
        nl.nlink_chain_numeric(3, {"m": 1.0, "L": 1.0, "g": 9.81, "mass": 2.0})
