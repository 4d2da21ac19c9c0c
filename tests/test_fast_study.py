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


# ----------------------------------------------------------------------------- rollouts

from dataclasses import replace  # noqa: E402

from ukdyn.control import closed_loop  # noqa: E402
from ukdyn.control.closed_loop import Disturbances  # noqa: E402
from ukdyn.errors import ArgumentError  # noqa: E402
from ukdyn.robots import unicycle_robustness as ur  # noqa: E402

CASES = {
    "ideal": None,
    "mismatch+ekf": ur.COMBINED,
    "limit+offset": Disturbances(lateral=0.2, heading=0.3, torque_limit=2.0),
    "delay": Disturbances(lateral=0.05, heading=0.05, delay_steps=1),
    "force": Disturbances(lateral=0.05, external_force=(1.0, 3.0), force_arm=0.1, process_noise=(0.5, 0.5, 0.05)),
    "bias": Disturbances(
        position_noise=1e-3, heading_noise=1e-3, position_bias=(0.01, -0.005), heading_bias=0.01, parameter_scale={"R": 1.05}
    ),
}
STATE_TOL = 1e-9  # m, rad (and their rates) over the whole run
METRIC_RTOL, METRIC_ATOL = 1e-9, 1e-11  # the error metrics are differences of O(1) positions


def _pairs(monkeypatch, controllers, dist, *, t_final, trajectory="ellipse"):
    """(python Rollout, fast Rollout, setup) of every controller on the case, with run_case's arguments."""
    from ukdyn.fast.study.engine import fast_rollout

    got = []

    def both(*a, **k):
        py = closed_loop.rollout(*a, **k)
        got.append((py, fast_rollout(*a, **k)))
        return py

    monkeypatch.setattr(ur, "rollout", both)
    ctx = ur.build_study_context(
        trajectories=(trajectory,), controllers=controllers, disturbances=dist or ur.COMBINED, t_final=t_final, engine="python"
    )
    ctx = replace(ctx, rollout_fn=both)
    ur.run_case(ctx, (0, -1 if dist is None else 0))
    return got, ctx


# The paper's law has no feedback and passes a near-singular configuration of the eight, where its
# least-squares torques reach 1e4-1e5 N m: the last bits of those (Python lstsq vs the compiled
# pseudoinverse) move the perturbed runs by up to ~1e-8 m (and a diverging run by ~1e-3 m before it
# stops; its stabilized form by up to 7e-9 m with the biased pose); there only the statuses, the
# stopping step and the metrics (to 1e-5) are compared.
ILL_CONDITIONED = {("eight", "paper"), ("eight", "paper-stabilized")}


def _check(pairs, ctx, dist, names=None):
    su = ctx.setups[0]
    worst = 0.0
    for c, (py, fa) in zip(names or [None] * len(pairs), pairs):
        loose = (su.name, c) in ILL_CONDITIONED
        assert fa.status == py.status, (c, py.message, fa.message)
        assert np.array_equal(np.isnan(py.z), np.isnan(fa.z)), f"{c}: the runs stop at different steps"
        for a, b in ((py.z, fa.z), (py.zhat, fa.zhat)):
            d = float(np.nanmax(np.abs(a - b))) if np.isfinite(a).any() else 0.0
            if not loose:
                worst = max(worst, d)
                assert d <= STATE_TOL, (c, d)
        if not loose:
            np.testing.assert_array_equal(py.saturated, fa.saturated)
        div = (dist or ur.COMBINED).divergence_error
        m1 = ur.tracking_metrics(su.plan, py, window=su.window, divergence_error=div).as_dict()
        m2 = ur.tracking_metrics(su.plan, fa, window=su.window, divergence_error=div).as_dict()
        for k, v in m1.items():
            if isinstance(v, float) and np.isfinite(v):
                rtol = 1e-5 if loose else METRIC_RTOL
                assert abs(m2[k] - v) <= rtol * abs(v) + METRIC_ATOL, (c, k, v, m2[k])
            elif isinstance(v, float):
                assert np.isnan(m2[k]) if np.isnan(v) else m2[k] == v, (k, v, m2[k])
            else:
                assert m2[k] == v, (k, v, m2[k])
    return worst


FAST_CONTROLLERS = ur.ALL_CONTROLLERS  # Kanayama, DFL and the bounds through the ports of fast.study.controllers


def test_engine_option_is_checked_and_recorded():
    """'python' is recorded; 'fast' refuses what it cannot run (a custom rollout_fn); an unknown engine is refused."""
    ctx = ur.build_study_context(trajectories=("ellipse",), controllers=("paper",), t_final=0.1, engine="python")
    assert ctx.engine == "python" and ur.study_settings(ctx, 1)["engine"] == "python"
    auto = ur.build_study_context(
        trajectories=("ellipse",), controllers=("paper",), t_final=0.1, engine="auto", rollout_fn=lambda *a, **k: None
    )
    assert auto.engine == "python" and "custom rollout_fn" in ur.study_settings(auto, 1)["engine_note"]
    with pytest.raises(ArgumentError, match="engine='fast' cannot run"):
        ur.build_study_context(
            trajectories=("ellipse",), controllers=("paper",), t_final=0.1, engine="fast", rollout_fn=lambda *a, **k: None
        )
    with pytest.raises(ArgumentError, match="engine must be one of"):
        ur.build_study_context(trajectories=("ellipse",), controllers=("paper",), engine="gpu")
    fast = ur.build_study_context(trajectories=("ellipse",), controllers=("paper",), t_final=0.1)
    assert fast.engine == "fast"


@pytest.mark.slow
@pytest.mark.parametrize("case", ["ideal", "mismatch+ekf", "delay"])
def test_fast_rollout_equals_python_short(monkeypatch, case):
    """0.15 s of the study's rollouts (the regular and lqr designs): the same statuses, states to 1e-9."""
    pairs, ctx = _pairs(monkeypatch, ("regular", "lqr"), CASES[case], t_final=0.15)
    assert _check(pairs, ctx, CASES[case], ("regular", "lqr")) <= STATE_TOL


@pytest.mark.slow
@pytest.mark.parametrize("case", sorted(CASES))
@pytest.mark.parametrize("trajectory", ["ellipse", "eight"])
def test_fast_rollout_equals_python(monkeypatch, case, trajectory):
    """1 s of every controller of the study on each perturbation: same status at the same step, the states
    within 1e-9 (measured: <= 2.1e-11 on these cases), the metrics within 1e-9 relative (+ 1e-11 absolute)."""
    pairs, ctx = _pairs(monkeypatch, FAST_CONTROLLERS, CASES[case], t_final=1.0, trajectory=trajectory)
    assert len(pairs) == len(FAST_CONTROLLERS)
    worst = _check(pairs, ctx, CASES[case], FAST_CONTROLLERS)
    print(f"{trajectory}/{case}: largest state difference {worst:.2e}")
    assert worst <= STATE_TOL
