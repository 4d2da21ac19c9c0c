"""Model validation (one error listing every problem), parameters, compiled kernels."""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp

import ukdyn
from ukdyn import (
    HolonomicConstraint,
    MechanicalSystem,
    ModelError,
    NumericSystem,
    ParameterError,
    ShapeError,
    VelocityConstraint,
)


def _pendulum_parts():
    c = ukdyn.coordinates("x y")
    x, y = c.q
    m, g, l = sp.symbols("m g l", positive=True)
    return c, m * sp.eye(2), sp.Matrix([0, -m * g]), HolonomicConstraint(x**2 + y**2 - l**2, name="rod")


def test_unknown_and_misspelled_parameters_are_listed():
    c, M, Q, rod = _pendulum_parts()
    with pytest.raises(ParameterError) as info:
        MechanicalSystem(coords=c, mass_matrix=M, forces=Q, constraints=(rod,),
                         parameters={"m": 1.0, "gg": 9.81, "l": 1.0, "mass": 2.0})
    msg = str(info.value)
    assert "'gg'" in msg and "did you mean 'g'" in msg
    assert "'mass'" in msg
    assert "symbols without a value: ['g']" in msg
    assert isinstance(info.value, KeyError) and isinstance(info.value, ModelError)
    assert not msg.startswith('"')  # KeyError's quoting is undone


def test_symbols_without_values_are_listed():
    c, M, Q, rod = _pendulum_parts()
    with pytest.raises(ParameterError, match=r"symbols without a value: \['g', 'l', 'm'\]"):
        MechanicalSystem(coords=c, mass_matrix=M, forces=Q, constraints=(rod,))


@pytest.mark.parametrize("value", ["heavy", float("nan"), float("inf")])
def test_bad_parameter_values(value):
    c, M, Q, rod = _pendulum_parts()
    with pytest.raises(ParameterError, match="'m'"):
        MechanicalSystem(coords=c, mass_matrix=M, forces=Q, constraints=(rod,),
                         parameters={"m": value, "g": 9.81, "l": 1.0})


def test_parameters_by_symbol_or_name_and_with_():
    c, M, Q, rod = _pendulum_parts()
    g = sp.Symbol("g", positive=True)
    s = MechanicalSystem(coords=c, mass_matrix=M, forces=Q, constraints=(rod,),
                         parameters={g: 9.81, "m": 2.0, "l": 1.0})
    assert s.parameters[s.symbol("g")] == 9.81
    s2 = s.with_(parameters={"m": 4.0})
    terms = s2.evaluate(0.0, np.array([0.6, -0.8]), np.zeros(2))
    np.testing.assert_allclose(terms.M, 4.0 * np.eye(2))
    np.testing.assert_allclose(terms.Q, [0.0, -4.0 * 9.81])
    with pytest.raises(KeyError):
        s.symbol("mass")


def test_model_validation_collects_every_problem():
    c = ukdyn.coordinates("x y")
    x, y = c.q
    xd, _ = c.qd
    M = sp.Matrix([[1, x], [0, xd]])  # not symmetric and depends on q'
    Q = sp.Matrix([0, 0, 1])  # wrong shape
    with pytest.raises(ModelError) as info:
        MechanicalSystem(coords=c, mass_matrix=M, forces=Q,
                         constraints=(HolonomicConstraint(x + xd, name="bad"),),
                         input_matrix=sp.Matrix([[1], [0]]), input_names=("a", "b"))
    msg = str(info.value)
    for piece in ("not symmetric", "depend on q and t only", "forces has shape", "VelocityConstraint",
                  "2 input names for 1 input columns"):
        assert piece in msg, piece


def test_coordinates_validation():
    with pytest.raises(ModelError, match="repeat"):
        ukdyn.coordinates("x x")
    with pytest.raises(ModelError, match="identifier"):
        ukdyn.coordinates(["x", "1y"])
    with pytest.raises(ModelError, match="time symbol"):
        ukdyn.coordinates("t x")
    c = ukdyn.coordinates("x, theta")
    assert c.names == ("x", "theta") and c.qd[1].name == "thetadot" and c.qdd[0].name == "xddot"


def test_compiled_terms_equal_direct_substitution():
    """Compiled kernels vs sympy evalf substitution at random states."""
    c = ukdyn.coordinates("x y th")
    x, y, th = c.q
    xd, yd, thd = c.qd
    t = c.t
    k, a = sp.symbols("k a")
    M = sp.Matrix([[2 + sp.cos(th), 0, a * sp.sin(th)], [0, 3, 0], [a * sp.sin(th), 0, 1 + a**2]])
    Q = sp.Matrix([-k * xd * sp.cos(t), -k * y, thd**2 * x])
    cons = (HolonomicConstraint(x * sp.sin(t) + y**2, name="f"), VelocityConstraint(xd * sp.cos(th) - yd * thd, name="g"))
    s = MechanicalSystem(coords=c, mass_matrix=M, forces=Q, constraints=cons, parameters={"k": 0.7, "a": 0.3})
    form = s.index_one
    rng = np.random.default_rng(2)
    for _ in range(3):
        tt, q, qd = rng.uniform(0, 2), rng.standard_normal(3), rng.standard_normal(3)
        sub = {t: tt, **dict(zip(c.q, q)), **dict(zip(c.qd, qd)), k: 0.7, a: 0.3}
        terms = s.evaluate(tt, q, qd)
        np.testing.assert_allclose(terms.M, np.array(M.evalf(subs=sub), dtype=float), rtol=1e-14)
        np.testing.assert_allclose(terms.Q, np.array(Q.evalf(subs=sub), dtype=float).ravel(), rtol=1e-14)
        np.testing.assert_allclose(terms.A, np.array(form.A.evalf(subs=sub), dtype=float), rtol=1e-13)
        np.testing.assert_allclose(terms.b, np.array(form.b.evalf(subs=sub), dtype=float).ravel(), rtol=1e-13)
        assert terms.groups == (("f", 1), ("g", 1))
        np.testing.assert_allclose(s.numeric.position_residual(tt, q), [q[0] * np.sin(tt) + q[1] ** 2])
        fdot = qd[0] * np.sin(tt) + q[0] * np.cos(tt) + 2 * q[1] * qd[1]
        np.testing.assert_allclose(s.numeric.velocity_residual(tt, q, qd),
                                   [fdot, qd[0] * np.cos(q[2]) - qd[1] * qd[2]], rtol=1e-14)


def test_eliminated_constraints_give_the_same_acceleration():
    c, M, Q, rod = _pendulum_parts()
    s = MechanicalSystem(coords=c, mass_matrix=M, forces=Q, constraints=(rod,),
                         parameters={"m": 2.0, "g": 9.81, "l": 1.0})
    e = s.eliminate_constraints()
    assert e.constraints == () and e.monitored == (rod,)
    q, qd = np.array([0.6, -0.8]), np.array([0.8, 0.6]) * 1.7
    np.testing.assert_allclose(ukdyn.forward_dynamics(e, 0.0, q, qd).qdd,
                               ukdyn.forward_dynamics(s, 0.0, q, qd).qdd, rtol=1e-12)
    assert e.numeric.position_residual is not None


def test_numeric_system_validation_and_shapes():
    with pytest.raises(ModelError) as info:
        NumericSystem(n=0, mass_matrix=None, forces=lambda t, q, qd: q, groups=(("f", 1),))  # type: ignore[arg-type]
    msg = str(info.value)
    assert "positive integer" in msg and "mass_matrix must be callable" in msg and "groups given" in msg
    bad = NumericSystem(n=2, mass_matrix=lambda t, q: np.eye(3), forces=lambda t, q, qd: np.zeros(2))
    with pytest.raises(ShapeError, match="mass_matrix returned shape"):
        bad.evaluate(0.0, np.zeros(2), np.zeros(2))
    bad = NumericSystem(n=2, mass_matrix=lambda t, q: np.eye(2), forces=lambda t, q, qd: np.zeros(2),
                        constraints=lambda t, q, qd: (np.ones((1, 3)), np.ones(1)))
    with pytest.raises(ShapeError, match="constraints returned"):
        bad.evaluate(0.0, np.zeros(2), np.zeros(2))
    with pytest.raises(ModelError, match="no input_matrix"):
        bad.input_influence(0.0, np.zeros(2))


def test_prescribed_signals_rejected_in_physical_model():
    c = ukdyn.coordinates("x")
    xi = sp.Function("xi")(c.t)
    s = MechanicalSystem(coords=c, mass_matrix=sp.eye(1), forces=sp.Matrix([0]),
                         constraints=(HolonomicConstraint(c.q[0] - xi, name="track"),))
    with pytest.raises(ModelError, match="prescribed functions of time"):
        s.numeric


def test_api_edges_from_the_new_user_review():
    """n_inputs from B_u without names; unknown parameter symbol -> ParameterError (a KeyError);
    a user controller's exception keeps its type and gains a note with t and the state."""
    import ukdyn
    from ukdyn.errors import ParameterError

    sysn = ukdyn.NumericSystem(n=2, mass_matrix=lambda t, q: np.eye(2), forces=lambda t, q, qd: np.zeros(2),
                               input_matrix=lambda t, q: np.array([[1.0], [0.0]]))
    assert sysn.n_inputs == 1
    bad = ukdyn.NumericSystem(n=2, mass_matrix=lambda t, q: np.eye(2), forces=lambda t, q, qd: np.zeros(2),
                              input_matrix=lambda t, q: np.ones(3))
    with pytest.raises(ukdyn.errors.ShapeError, match="input_matrix"):
        bad.n_inputs
    from ukdyn.robots.unicycle import unicycle

    with pytest.raises(ParameterError, match="no parameter named 'mass'"):
        unicycle().symbol("mass")

    def ctrl(t, q, qd):
        if t > 0.01:
            raise RuntimeError("user bug")
        return np.zeros(1)

    with pytest.raises(RuntimeError, match="user bug") as info:
        ukdyn.simulate(sysn, [0.0, 0.0], [0.0, 0.0], t_final=0.05, dt=0.01, controller=ctrl)
    assert any("raised by the controller at t = " in n for n in info.value.__notes__)


def test_symmetry_is_decided_numerically_without_simplify(monkeypatch):
    """Symmetric only up to a trigonometric identity: decided by numbers, sympy.simplify never runs;
    an asymmetry of one part in 1e4 is found."""
    from ukdyn import model as model_mod

    c = ukdyn.coordinates("x th")
    x, th = c.q
    a = sp.Symbol("a")
    M = sp.Matrix([[2, a * (sp.sin(th) ** 2 + sp.cos(th) ** 2)], [a, 3 + sp.cos(th)]])

    def no_simplify(*args, **kw):
        raise AssertionError("simplify called")

    monkeypatch.setattr(model_mod.sp, "simplify", no_simplify)
    assert model_mod.asymmetric_entries(M) == []
    bad = sp.Matrix([[2, a * x], [a * x * (1 + sp.Rational(1, 10**4)), 3]])
    assert model_mod.asymmetric_entries(bad) == [(0, 1)]
    s = MechanicalSystem(coords=c, mass_matrix=M, forces=sp.zeros(2, 1), parameters={"a": 0.1})
    assert s.n == 2


def test_symmetry_in_doubt_falls_back_to_simplify():
    """A difference of 1e-7 relative at random points is in doubt: simplify decides (nonzero here)."""
    from ukdyn.model import asymmetric_entries

    c = ukdyn.coordinates("x y")
    x, _ = c.q
    M = sp.Matrix([[1, x], [x + sp.Float(1e-7) * x, 1]])
    assert asymmetric_entries(M) == [(0, 1)]


def test_with_does_not_repeat_unchanged_checks(monkeypatch):
    from ukdyn import model as model_mod

    c, M, Q, rod = _pendulum_parts()
    s = MechanicalSystem(coords=c, mass_matrix=M + sp.Matrix([[0, M[0, 0] / 10], [M[1, 1] / 10, 0]]),
                         forces=Q, constraints=(rod,), parameters={"m": 1.0, "g": 9.81, "l": 1.0})
    form = s.index_one

    def boom(*a, **k):
        raise AssertionError("symmetry checked again")

    monkeypatch.setattr(model_mod, "asymmetric_entries", boom)
    s2 = s.with_(parameters={"m": 2.0})
    assert s2.index_one is form and s2.parameters[s2.symbol("m")] == 2.0
    s3 = s.with_(constraints=(HolonomicConstraint(2 * rod.exprs[0], name="rod2"),))
    assert s3.index_one is not form and s3.index_one.groups == (("rod2", 1),)
    with pytest.raises(AssertionError, match="checked again"):
        s.with_(mass_matrix=2 * s.mass_matrix)
    with pytest.raises(ParameterError, match="mass"):
        s.with_(parameters={"mass": 1.0})
    with pytest.raises(ModelError, match="unknown field"):
        s.with_(mass=1.0)


def test_eliminate_constraints_forms_no_symbolic_inverse(monkeypatch):
    c = ukdyn.coordinates("x y th")
    x, y, th = c.q
    xd, yd, thd = c.qd
    m, J, k = sp.symbols("m J k", positive=True)
    M = sp.Matrix([[m, 0, 0], [0, m, 0], [0, 0, J]])
    Q = sp.Matrix([-k * xd, -k * yd, 0])
    roll = VelocityConstraint(-sp.sin(th) * xd + sp.cos(th) * yd, name="roll")
    s = MechanicalSystem(coords=c, mass_matrix=M, forces=Q, constraints=(roll,),
                         parameters={"m": 2.0, "J": 0.3, "k": 0.5})

    def no_inverse(self, *a, **kw):
        raise AssertionError("symbolic inverse")

    monkeypatch.setattr(sp.MatrixBase, "inv", no_inverse)
    e = s.eliminate_constraints(on_manifold=False, simplify=False)
    q, qd = np.array([0.1, 0.2, 0.7]), np.array([np.cos(0.7), np.sin(0.7), 0.4]) * 1.3
    np.testing.assert_allclose(ukdyn.forward_dynamics(e, 0.0, q, qd).qdd,
                               ukdyn.forward_dynamics(s, 0.0, q, qd).qdd, rtol=1e-12, atol=1e-14)


def test_closed_forms_too_large_for_symbolic_use_are_refused_at_once():
    from ukdyn.symbolic import expression_tree_size, symbolic_udwadia_kalaba

    x = sp.Symbol("x")
    e = sp.sin(x) + sp.sin(x) ** 2
    assert expression_tree_size([e]) == sum(1 for _ in sp.preorder_traversal(e))
    c, M, Q, rod = _pendulum_parts()
    form = rod.index_one(c)
    assert symbolic_udwadia_kalaba(M, Q, form.A, form.b, simplify=False).Qc.shape == (2, 1)
    with pytest.raises(ModelError, match="too large for any symbolic step"):
        symbolic_udwadia_kalaba(M, Q, form.A, form.b, simplify=False, max_tree_size=10)


def test_validate_system_lists_every_problem_of_a_broken_model_at_once():
    """Text, shapes, symmetry, a constraint not linear in q'' and duplicate names: one list, one error."""
    from ukdyn import AccelerationConstraint, InvalidSystemError, ModelProblem, NotLinearInAccelerationError
    from ukdyn import TextNotAllowedError, validate_system

    c = ukdyn.coordinates("x y")
    x, y = c.q
    xdd, ydd = c.qdd
    M = sp.Matrix([[1, x], [0, 1]])  # not symmetric
    Q = sp.Matrix([0, 0, 1])  # shape (3, 1)
    h = AccelerationConstraint(xdd**2 - y, name="h")  # quadratic in q''
    rod = HolonomicConstraint(x**2 + y**2 - 1, name="h")  # the name again
    fields = dict(coords=c, mass_matrix=M, forces=Q, constraints=(rod, h))
    problems = validate_system(**fields)
    assert all(isinstance(p, ModelProblem) for p in problems)
    assert [p.quantity for p in problems] == ["forces", "mass_matrix", "constraints", "constraints"]
    assert [p.error for p in problems][2:] == [NotLinearInAccelerationError, ukdyn.ConstraintError]
    with pytest.raises(InvalidSystemError) as info:
        MechanicalSystem(**fields, input_matrix=[["u"], [0]])  # and text where B_u belongs
    err = info.value
    assert len(err.problems) == 5 and err.problems[0].quantity == "input_matrix"
    assert isinstance(err, TextNotAllowedError) and isinstance(err, NotLinearInAccelerationError)
    assert isinstance(err, ModelError) and not isinstance(err, ParameterError)
    msg = str(err)
    for piece in ("is text", "forces has shape (3, 1)", "not symmetric at entries [(0, 1)]", "not linear in q''",
                  "repeated: ['h']"):
        assert piece in msg, piece
    assert msg.count("\n  - ") == 5


def test_parameter_problems_are_listed_with_the_structural_ones():
    c, M, Q, rod = _pendulum_parts()
    with pytest.raises(ParameterError) as info:  # also a KeyError, as a ParameterError alone
        MechanicalSystem(coords=c, mass_matrix=M, forces=Q.col_join(sp.Matrix([1])), constraints=(rod,),
                         parameters={"m": 1.0, "gg": 9.81, "l": 1.0})
    assert [p.quantity for p in info.value.problems] == ["forces", "parameters"]
    assert isinstance(info.value, KeyError) and "did you mean 'g'" in str(info.value)
    assert ukdyn.validate_system(c, M, Q, constraints=(rod,), parameters={"m": 1.0, "g": 9.81, "l": 1.0}) == []


def test_validate_system_refuses_text_and_a_valid_model_has_no_problem():
    c, M, Q, rod = _pendulum_parts()
    with pytest.raises(ukdyn.TextNotAllowedError, match="mass_matrix"):
        ukdyn.validate_system(c, [["m", 0], [0, 1]], Q)
    s = MechanicalSystem(coords=c, mass_matrix=M, forces=Q, constraints=(rod,),
                         parameters={"m": 1.0, "g": 9.81, "l": 1.0}, input_matrix=sp.Matrix([[1], [0]]))
    assert ukdyn.validate_system(s.coords, s.mass_matrix, s.forces, parameters=s.parameters,
                                 constraints=s.constraints, input_matrix=s.input_matrix,
                                 input_names=s.input_names) == []


def test_invalid_system_error_pickles_with_its_types():
    import pickle

    c, M, Q, rod = _pendulum_parts()
    with pytest.raises(ukdyn.InvalidSystemError) as info:
        MechanicalSystem(coords=c, mass_matrix=M, forces=Q, constraints=(rod,), parameters={"mass": 1.0})
    back = pickle.loads(pickle.dumps(info.value))
    assert type(back) is type(info.value) and isinstance(back, ParameterError)
    assert str(back) == str(info.value) and back.problems == info.value.problems
