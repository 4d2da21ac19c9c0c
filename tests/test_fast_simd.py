"""ukdyn.fast: the SIMD batch kernel (chunks of VW rollouts on the lanes of ``_runv``).

The batch must give, rollout by rollout, the bits of the single compiled rollout:
the lanes evaluate the same operations in the same order, a lane whose scalar
code takes the pseudoinverse fallback is redone by the scalar ``_rhs`` at that
stage, and a failing lane is rerun alone (same error code and time).  Batch
sizes are chosen not divisible by the lane count.
"""

from pathlib import Path

import numpy as np
import pytest
import sympy as sp

import ukdyn
from ukdyn import fast
from ukdyn.fast.layout import VW

numba = pytest.importorskip("numba")



def _assert_batch_is_singles(cs, batch, q0, qd0, P, **grid):
    """Every rollout of ``batch`` has the bits (or the status code and time) of ``cs.rollout``."""
    for b in range(P.shape[0]):
        q = q0[b] if np.ndim(q0) == 2 else q0
        single = cs.rollout(q, qd0, params=P[b], **grid)
        if not single.success:
            assert batch.status[b] == single.status != 0, (b, single.message)
            assert single.message.startswith(f"at t = {batch.fail_time[b]:.6g}:")
            assert single.t[-1] == batch.fail_time[b]
            assert np.isnan(batch.z_final[b]).all()
            continue
        assert batch.status[b] == 0, b
        np.testing.assert_array_equal(batch.z_final[b], single.z[-1])
        for nm in cs.output_names:
            assert batch.rms[nm][b] == single.rms[nm]


def _lane_status(cs, z0, P, t_final, dt):
    """Status of the SIMD chunks alone (0: the lanes computed the rollout, 1: it would be rerun)."""
    nb = P.shape[0]
    Z0 = np.ascontiguousarray(np.broadcast_to(z0, (nb, 2 * cs.n)), dtype=float)
    st = np.full(nb, -1, dtype=np.int64)
    nsteps = round(t_final / dt)
    for b0 in range(0, nb, VW):
        cs._m._runv(Z0, P, cs._angle0.copy(), 0.0, dt, nsteps, np.zeros((nb, 2 * cs.n)),
                    np.zeros((nb, max(len(cs.output_names), 1))), st, b0, min(VW, nb - b0))
    return st


def test_paper_batch_bitwise_with_failures_and_remainder(paper):
    _, _, plan, comp, _ = paper
    q0, qd0 = plan.initial_state()
    nb = 3 * VW + 5
    rng = np.random.default_rng(4)
    P = np.tile(comp.default_parameters, (nb, 1))
    names = list(comp.parameter_names)
    P[:, names.index("m")] = rng.uniform(2.5, 3.5, nb)
    P[:, names.index("sigma")] = rng.uniform(0.05, 0.2, nb)
    P[1, names.index("I_zz")] = -1.0  # mass matrix not positive definite (prepare fails)
    P[VW + 2, names.index("sigma")] = -500.0  # diverges: ||z|| > 1e8 ||z0|| (code 7) before it is non-finite
    P[2 * VW + 1, names.index("L")] = 1e-9  # unrealizable trajectory at t = 0
    P[nb - 1, names.index("m")] = 1e-6  # blow-up (code 7) in the last, partial chunk
    batch = comp.rollout_batch(q0, qd0, t_final=0.5, dt=5e-3, params=P)
    assert (batch.status != 0).sum() == 4
    assert batch.status[1] == 4 and batch.status[VW + 2] == 7 and batch.status[2 * VW + 1] == 3
    assert batch.status[nb - 1] == 7
    _assert_batch_is_singles(comp, batch, q0, qd0, P, t_final=0.5, dt=5e-3)
    # the valid rollouts come from the lanes (the pseudoinverse fallback at t = 0 is redone in place)
    lanes = _lane_status(comp, np.r_[q0, qd0], P, 0.5, 5e-3)
    assert lanes.tolist() == (batch.status != 0).astype(int).tolist()


def test_paper_batch_every_size_below_two_chunks(paper):
    """Partial chunks (the unused lanes repeat the first rollout and are not written back)."""
    _, _, plan, comp, _ = paper
    q0, qd0 = plan.initial_state()
    ref = comp.rollout(q0, qd0, t_final=0.1, dt=5e-3)
    for nb in (1, VW - 1, VW, VW + 1, 2 * VW - 3):
        Q0 = np.tile(q0, (nb, 1))
        batch = comp.rollout_batch(Q0, qd0, t_final=0.1, dt=5e-3)
        assert batch.success.all()
        np.testing.assert_array_equal(batch.z_final, np.tile(ref.z[-1], (nb, 1)))
        assert (batch.rms["y"] == ref.rms["y"]).all()


def test_pure_python_runs_the_simd_kernel(paper):
    """The same generated source without numba: the lane loops give the same numbers."""
    _, _, plan, comp, pure = paper
    q0, qd0 = plan.initial_state()
    nb = VW + 3
    P = np.tile(comp.default_parameters, (nb, 1))
    P[:, list(comp.parameter_names).index("m")] = np.linspace(2.5, 3.5, nb)
    P[2, list(comp.parameter_names).index("I_zz")] = -1.0
    Z0 = np.tile(np.r_[q0, qd0], (nb, 1))
    out = []
    for m in (comp._m, pure._m):
        Zf, acc = np.zeros((nb, 6)), np.zeros((nb, 1))
        status, step = np.zeros(nb, dtype=np.int64), np.zeros(nb, dtype=np.int64)
        m.rollout_batch(Z0, P, comp._angle0.copy(), 0.0, 5e-3, 20, Zf, acc, status, step)
        out.append((Zf, acc, status, step))
    assert out[0][2].tolist() == out[1][2].tolist() == [0, 0, 4] + [0] * (nb - 3)
    ok = out[0][2] == 0
    np.testing.assert_allclose(out[1][0][ok], out[0][0][ok], rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(out[1][1][ok], out[0][1][ok], rtol=1e-12, atol=0)


def test_constrained_pendulum_batch_bitwise(rod_pendulum):
    """Plant constraint solve in the lanes, no tracking law, no outputs; one lane diverges."""
    s = rod_pendulum
    comp = fast.compile_system(s, backend="numba")
    nb = VW + 3
    th = np.linspace(0.1, 1.2, nb)
    q0 = np.c_[0.7 * np.sin(th), -0.7 * np.cos(th)]
    qd0 = np.zeros(2)
    P = np.tile(comp.default_parameters, (nb, 1))
    P[:, list(comp.parameter_names).index("g")] = np.linspace(5.0, 15.0, nb)
    P[4, list(comp.parameter_names).index("m")] = -1.0  # mass matrix not positive definite
    batch = comp.rollout_batch(q0, qd0, t_final=1.0, dt=1e-2, params=P)
    assert batch.status[4] == 4 and (batch.status != 0).sum() == 1
    _assert_batch_is_singles(comp, batch, q0, qd0, P, t_final=1.0, dt=1e-2)
    lanes = _lane_status(comp, np.c_[q0, np.zeros((nb, 2))], P, 1.0, 1e-2)
    assert lanes.tolist() == [1 if b == 4 else 0 for b in range(nb)]


def test_time_values_with_parameters_per_lane():
    """A forcing A sin(ω t) with parameters A, ω: the time-only values differ between lanes
    (evaluated per lane), and an output of t and the state."""
    c = ukdyn.coordinates("x")
    (x,), (xd,) = c.q, c.qd
    k, d, A, om = sp.symbols("k d A omega", positive=True)
    s = ukdyn.MechanicalSystem(coords=c, mass_matrix=sp.Matrix([[1]]),
                               forces=sp.Matrix([-k * x - d * xd + A * sp.sin(om * c.t)]),
                               parameters={"k": 4.0, "d": 0.3, "A": 1.0, "omega": 1.5})
    comp = fast.compile_system(s, backend="numba", outputs={"e": x - sp.sin(c.t)})
    nb = 2 * VW + 1
    P = np.tile(comp.default_parameters, (nb, 1))
    P[:, list(comp.parameter_names).index("A")] = np.linspace(0.5, 2.0, nb)
    P[:, list(comp.parameter_names).index("omega")] = np.linspace(1.0, 3.0, nb)
    assert "_tb = timeblock(" in Path(comp.source_path).read_text()  # the per-lane variant
    batch = comp.rollout_batch([0.2], [0.0], t_final=2.0, dt=1e-2, params=P)
    assert batch.success.all()
    _assert_batch_is_singles(comp, batch, [0.2], [0.0], P, t_final=2.0, dt=1e-2)
    assert (_lane_status(comp, np.array([0.2, 0.0]), P, 2.0, 1e-2) == 0).all()
