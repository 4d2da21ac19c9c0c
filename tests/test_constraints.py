"""Index-one form A q'' = b of holonomic, velocity and acceleration constraints, Eqs. (12)–(18).

The reference is a direct time differentiation along a generic trajectory:
q → q(t) (undefined SymPy functions), differentiate f twice / g once, then map
q(t), q'(t), q''(t) back to the symbols.  This does not use Eqs. (14), (16).
"""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp

import ukdyn
from ukdyn import (
    AccelerationConstraint,
    ConstraintError,
    HolonomicConstraint,
    NotLinearInAccelerationError,
    VelocityConstraint,
    index_one_form,
)


@pytest.fixture(scope="module")
def c():
    return ukdyn.coordinates("x y z")


def _along_trajectory(expr: sp.Expr, c: ukdyn.Coordinates, order: int) -> sp.Expr:
    """d^order/dt^order of expr(q(t), q'(t), t), written back in the symbols q, q', q''."""
    t = c.t
    funcs = [sp.Function(f"Q{i}")(t) for i in range(c.n)]
    on_traj = {**{q: f for q, f in zip(c.q, funcs)}, **{qd: f.diff(t) for qd, f in zip(c.qd, funcs)}}
    d = sp.diff(expr.xreplace(on_traj), t, order)
    back = {}
    for f, q, qd, qdd in zip(funcs, c.q, c.qd, c.qdd):
        back[f.diff(t, 3)] = sp.Symbol(q.name + "dddot")  # must not appear in the result
        back[f.diff(t, 2)] = qdd
        back[f.diff(t)] = qd
        back[f] = q
    for k in sorted(back, key=lambda e: -(e.derivative_count if isinstance(e, sp.Derivative) else 0)):
        d = d.subs(k, back[k])
    return d


def _assert_index_one_matches(con, c, order):
    form = con.index_one(c)
    for i in range(con.size):
        ref = _along_trajectory(con.exprs[i], c, order)
        assert not any(s.name.endswith("dddot") for s in ref.free_symbols)
        mine = (form.A[i, :] * c.qdd_vec)[0] - form.b[i]
        assert sp.simplify(sp.expand(mine - ref)) == 0, (i, mine, ref)
        # A is the coefficient of q'': b must not contain accelerations
        assert not (form.b[i].free_symbols & set(c.qdd))


def test_rheonomic_holonomic_constraint_matches_direct_differentiation(c):
    x, y, z = c.q
    t = c.t
    l, w = sp.symbols("l omega", positive=True)
    f = HolonomicConstraint([
        x**2 + y**2 - (l + sp.sin(w * t)) ** 2,       # rheonomic, nonlinear in q and t
        x * sp.cos(t) - z * sp.exp(y * t) + t**3,       # mixed f_qt terms
    ], name="f")
    _assert_index_one_matches(f, c, order=2)


def test_velocity_constraint_nonlinear_in_qdot_matches_direct_differentiation(c):
    x, y, z = c.q
    xd, yd, zd = c.qd
    t = c.t
    g = VelocityConstraint([
        xd**2 + sp.sin(x) * yd * zd - t * y,            # nonlinear in q'
        sp.exp(zd) - sp.cos(t) * x * xd,
    ], name="g")
    _assert_index_one_matches(g, c, order=1)
    form = g.index_one(c)
    assert form.A[0, 0] == 2 * xd  # A_g = g_q' depends on q' (Eq. 16)


def test_acceleration_constraint_gives_A_h_and_b_h(c):
    x, y, z = c.q
    xd, yd, zd = c.qd
    xdd, ydd, zdd = c.qdd
    h = AccelerationConstraint([xdd + x * ydd - xd**2, sp.cos(y) * zdd - 2 * ydd + z * yd], name="h")
    form = h.index_one(c)
    assert sp.simplify(form.A - sp.Matrix([[1, x, 0], [0, -2, sp.cos(y)]])) == sp.zeros(2, 3)
    assert sp.simplify(form.b - sp.Matrix([xd**2, -z * yd])) == sp.zeros(2, 1)


@pytest.mark.parametrize("bad", ["xddot**2", "xddot*yddot", "sin(zddot)", "x*xddot + exp(yddot)"])
def test_acceleration_constraint_not_linear_in_qdd_raises(c, bad):
    h = AccelerationConstraint([c.qdd[0] - 1, sp.sympify(bad, locals={s.name: s for s in c.all_symbols()})],
                               name="h")
    with pytest.raises(NotLinearInAccelerationError, match="not linear in q''"):
        h.index_one(c)


def test_constraints_at_the_wrong_level_are_rejected(c):
    x, y, z = c.q
    with pytest.raises(ConstraintError, match="VelocityConstraint"):
        HolonomicConstraint(x + c.qd[1]).index_one(c)
    with pytest.raises(ConstraintError, match="AccelerationConstraint"):
        VelocityConstraint(c.qd[0] + c.qdd[1]).index_one(c)


def test_stacking_order_and_groups(c):
    x, y, z = c.q
    h = AccelerationConstraint(c.qdd[2] - 1, name="h")
    g = VelocityConstraint(c.qd[1] - x, name="g")
    f = HolonomicConstraint([x - 1, y + z], name="f")
    form = index_one_form([h, g, f], c)  # given out of order: stacked f, g, h (Eq. 18)
    assert form.groups == (("f", 2), ("g", 1), ("h", 1))
    assert form.A == sp.Matrix([[1, 0, 0], [0, 1, 1], [0, 1, 0], [0, 0, 1]])
    assert form.b == sp.Matrix([0, 0, c.qd[0], 1])
    with pytest.raises(ConstraintError, match="unique"):
        index_one_form([f, HolonomicConstraint(y, name="f")], c)


def test_constraint_input_forms(c):
    x, y, _ = c.q
    assert HolonomicConstraint(sp.Matrix([[x, y]])).size == 2  # a row becomes a column
    with pytest.raises(ConstraintError):
        HolonomicConstraint(sp.Matrix([[x, y], [y, x]]))
    with pytest.raises(ConstraintError):
        HolonomicConstraint(3.0)  # type: ignore[arg-type]


# ------------------------------------------------------------------ redundancy across levels
def _particle(constraints):
    c = ukdyn.coordinates("x y")
    g, m = sp.symbols("g m", positive=True)
    return c, ukdyn.MechanicalSystem(coords=c, mass_matrix=m * sp.eye(2), forces=sp.Matrix([0, -m * g]),
                                     parameters={"g": 9.81, "m": 2.0}, constraints=constraints(c))


def test_holonomic_constraint_beside_its_own_derivative_gives_the_same_qdd():
    l = 1.3

    def f_only(c):
        x, y = c.q
        return (HolonomicConstraint(x**2 + y**2 - l**2, name="f"),)

    def f_and_fdot(c):
        x, y = c.q
        xd, yd = c.qd
        return (HolonomicConstraint(x**2 + y**2 - l**2, name="f"),
                VelocityConstraint(2 * x * xd + 2 * y * yd, name="fdot"))

    _, s1 = _particle(f_only)
    _, s2 = _particle(f_and_fdot)
    rng = np.random.default_rng(5)
    for _ in range(5):
        th, w = rng.uniform(-np.pi, np.pi), rng.uniform(-3, 3)
        q = l * np.array([np.sin(th), -np.cos(th)])
        qd = l * w * np.array([np.cos(th), np.sin(th)])
        r1 = ukdyn.forward_dynamics(s1, 0.0, q, qd)
        r2 = ukdyn.forward_dynamics(s2, 0.0, q, qd)
        assert r2.rank == 1 and r2.n_constraints == 2
        np.testing.assert_allclose(r2.qdd, r1.qdd, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(r2.Qc, r1.Qc, rtol=1e-12, atol=1e-12)
        # and both equal the pendulum: tangential g sin θ, centripetal l w²
        qdd_polar = np.array([-9.81 * np.sin(th) * np.cos(th) - l * w**2 * np.sin(th),
                              -9.81 * np.sin(th) ** 2 + l * w**2 * np.cos(th)])
        np.testing.assert_allclose(r1.qdd, qdd_polar, rtol=1e-12, atol=1e-12)
