"""CompiledSystem.rollout's cheap input path (float64 arrays of the right shape, float grid) checks
exactly what the general path checks, and its results are the general path's, bit for bit."""

import numpy as np
import pytest
import sympy as sp

import ukdyn
from ukdyn.errors import ArgumentError, NonFiniteError, ShapeError


@pytest.fixture(scope="module")
def osc():
    from ukdyn.fast import compile_system

    c = ukdyn.coordinates("x y")
    (x, y), k = c.q, sp.Symbol("k")
    sys_ = ukdyn.MechanicalSystem(coords=c, mass_matrix=sp.eye(2), forces=sp.Matrix([-k * x, -y]), parameters={"k": 4.0})
    return compile_system(sys_, backend="python", cache=False)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
@pytest.mark.parametrize("which", ["q0", "qd0"])
def test_non_finite_array_refused_with_its_name(osc, bad, which):
    z = {"q0": np.array([1.0, 0.5]), "qd0": np.array([0.0, 0.0])}
    z[which][1] = bad
    with pytest.raises(NonFiniteError, match=rf"^{which} contains NaN or inf"):
        osc.rollout(z["q0"], z["qd0"], t_final=0.1, dt=0.01)


@pytest.mark.filterwarnings("ignore::RuntimeWarning")  # the run's own arithmetic (it blows up)
def test_huge_finite_state_is_accepted(osc):
    # the sum overflows (the cheap test is inconclusive); the full check accepts the finite state
    r = osc.rollout(np.array([1e308, 0.0]), np.array([0.0, 1e308]), t_final=0.02, dt=0.01)
    assert r.q[0, 0] == 1e308 and r.qd[0, 1] == 1e308


@pytest.mark.parametrize("q0", [np.ones(3), np.ones((1, 3)), np.ones(1)])
def test_wrong_shape_refused(osc, q0):
    with pytest.raises(ShapeError, match=r"q0 and qd0 must have shape \(2,\)"):
        osc.rollout(q0, np.zeros(2), t_final=0.1, dt=0.01)


def test_text_grid_still_refused(osc):
    with pytest.raises(ArgumentError, match="dt"):
        osc.rollout(np.ones(2), np.zeros(2), t_final=0.1, dt="0.01")
    with pytest.raises(ArgumentError, match="integer multiple"):
        osc.rollout(np.ones(2), np.zeros(2), t_final=0.105, dt=0.01)


def test_same_numbers_as_the_general_path_and_a_fresh_grid_each_time(osc):
    a = osc.rollout(np.array([1.0, 0.5]), np.array([0.0, -0.25]), t_final=1.0, dt=0.01)
    b = osc.rollout([1.0, 0.5], [0, -0.25], t_final=1, dt=0.01, t0=0)  # lists and ints: the general path
    for f in ("t", "q", "qd"):
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f))
    np.testing.assert_array_equal(a.t, 0.0 + 0.01 * np.arange(101))
    # analytic: x = cos(2t), y = 0.5 cos t - 0.25 sin t (RK4, h = 0.01: error ~ h^4)
    np.testing.assert_allclose(a.q[-1], [np.cos(2.0), 0.5 * np.cos(1.0) - 0.25 * np.sin(1.0)], atol=1e-8)
    assert a.success and a.message == "integration finished" and a.status == 0
    a.t[:] = -1.0  # the remembered grid is not shared with the results
    c = osc.rollout(np.array([1.0, 0.5]), np.array([0.0, -0.25]), t_final=1.0, dt=0.01)
    np.testing.assert_array_equal(c.t, b.t)
    assert c.to_dict()["status_name"] == "SUCCESS" and "FastResult(" in repr(c)
