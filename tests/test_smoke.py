"""Smoke test: the public API imports and a free particle falls."""

import numpy as np
import sympy as sp

import ukdyn


def test_free_fall_matches_analytic():
    c = ukdyn.coordinates("x y")
    g = sp.Symbol("g")
    sysm = ukdyn.MechanicalSystem(coords=c, mass_matrix=sp.eye(2), forces=sp.Matrix([0, -g]),
                                  parameters={"g": 9.81})
    res = ukdyn.simulate(sysm, [0.0, 0.0], [1.0, 0.0], t_final=1.0, dt=0.01)
    assert res.success
    np.testing.assert_allclose(res.q[-1], [1.0, -0.5 * 9.81], rtol=0, atol=1e-12)
