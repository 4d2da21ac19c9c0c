"""Feasibility and constraint stabilization live in the core; the old gallery paths and the old
``baumgarte`` names still work (the names with a DeprecationWarning) and give the same objects."""

from __future__ import annotations

import importlib

import numpy as np
import pytest
import sympy as sp

import ukdyn
from ukdyn.systems import pendulum as pd


@pytest.mark.parametrize("old, new", [("ukdyn.systems.tracking", "ukdyn.feasibility"),
                                      ("ukdyn.systems.stabilization", "ukdyn.stabilization")])
def test_old_paths_reexport_the_core_modules(old, new):
    o, n = importlib.import_module(old), importlib.import_module(new)
    assert set(o.__all__) == set(n.__all__)
    for name in n.__all__:
        assert getattr(o, name) is getattr(n, name), name


def test_baumgarte_system_under_its_old_name_warns_and_is_the_same_system():
    from ukdyn.stabilization import baumgarte_system
    from ukdyn.systems.stabilization import baumgarte

    s = pd.double_pendulum()
    q, qd = pd.double_pendulum_state(s, np.array([0.3, 1.0]), np.array([1.0, -2.0]))
    q = q + 1e-3  # off the manifold, so the Baumgarte terms are nonzero
    with pytest.warns(DeprecationWarning, match="baumgarte_system"):
        old = baumgarte(s, alpha=2.0, beta=3.0)
    new = baumgarte_system(s, alpha=2.0, beta=3.0)
    (A0, b0), (A1, b1) = old.constraints(0.0, q, qd), new.constraints(0.0, q, qd)
    assert np.array_equal(A0, A1) and np.array_equal(b0, b1)
    assert not np.array_equal(b1, s.numeric.constraints(0.0, q, qd)[1])


def test_stabilized_constraint_under_its_old_name_warns_and_is_the_same_constraint():
    from ukdyn.control import baumgarte, stabilized_constraint

    c = ukdyn.coordinates("x y")
    f = ukdyn.HolonomicConstraint([c.q[0] - sp.sin(c.t)], name="f")
    with pytest.warns(DeprecationWarning, match="stabilized_constraint"):
        old = baumgarte(f, c, omega=2.0, zeta=0.7)
    assert old == stabilized_constraint(f, c, omega=2.0, zeta=0.7)
    assert "baumgarte" not in ukdyn.control.__all__
