"""The two halves of inverse dynamics, each alone: the symbolic TrackingDerivation and the
NumericTrackingLaw (with its controller adapter), and the TrackingLaw facade over them."""

from dataclasses import FrozenInstanceError

import numpy as np
import pytest
import sympy as sp

import ukdyn
from ukdyn import NumericTrackingLaw, TrackingController, TrackingDerivation
from ukdyn.robots import unicycle, unicycle_tracking


def _unicycle_derivation(**kw):
    s = unicycle()
    x, _, th = s.coords.q
    t = s.coords.t
    traj = ukdyn.HolonomicConstraint([x - sp.Function("xi")(t), th - sp.Function("phi")(t)], name="trajectory")
    return TrackingDerivation(system=s, trajectory=(traj,), **kw)


@pytest.fixture(scope="module")
def uni():
    """The paper's derivation (Eq. (77)), shared with the other tests through unicycle_tracking's cache."""
    return unicycle_tracking().law.derivation


@pytest.fixture(scope="module")
def ring():
    """A particle on a circle pushed along x only: A_p M⁻¹ B_u ≠ 0, the augmented formulation."""
    c = ukdyn.coordinates("x y")
    x, y = c.q
    m, g, l = sp.symbols("m g l", positive=True)
    s = ukdyn.MechanicalSystem(coords=c, mass_matrix=sp.diag(m, m), forces=sp.Matrix([0, -m * g]),
                               constraints=[ukdyn.HolonomicConstraint(x**2 + y**2 - l**2, name="ring")],
                               input_matrix=sp.Matrix([1, 0]), input_names=("F",),
                               parameters={"m": 0.8, "g": 9.81, "l": 1.2})
    return TrackingDerivation(system=s, trajectory=(ukdyn.HolonomicConstraint(y - sp.Function("y_d")(c.t)),))


def is_zero(e) -> bool:
    return sp.simplify(sp.trigsimp(sp.expand(e))) == 0


# ------------------------------------------------------------------ the derivation alone (symbolic)


@pytest.mark.slow  # the unicycle's symbolic chain is about 40 s; test_paper_closed_forms checks it through TrackingLaw
def test_derivation_alone_gives_the_paper_closed_forms():
    """Eqs. (72), (81)/(83) and (87)/(88), typed in from the paper, from a TrackingDerivation built directly
    (no TrackingLaw, nothing compiled)."""
    uni = _unicycle_derivation()
    s = uni.system
    x, y, th = s.coords.q
    xd, yd, thd = s.coords.qd
    t = s.coords.t
    p = {k.name: k for k in s.parameters}
    m, sg, Izz, R, L = p["m"], p["sigma"], p["I_zz"], p["R"], p["L"]
    xi_dd = sp.Derivative(sp.Function("xi")(t), (t, 2))
    phi_dd = sp.Derivative(sp.Function("phi")(t), (t, 2))
    S, C = sp.sin(th), sp.cos(th)
    a1 = sg * xd + m * S * thd * (C * xd + S * yd) + m * xi_dd  # Eq. (83)
    a2 = Izz * phi_dd
    assert uni.formulation == "eliminate"
    assert all(is_zero(u - v) for u, v in zip(uni.kernel, [-sp.tan(th), 1, 0]))  # Eq. (72)
    assert all(is_zero(u - v) for u, v in zip(uni.control_force, [a1, sp.tan(th) * a1, a2]))  # Eq. (81)
    u87 = [R / (2 * C) * a1 + R / (2 * L) * a2, R / (2 * C) * a1 - R / (2 * L) * a2]  # Eqs. (87)-(88)
    assert all(is_zero(u - v) for u, v in zip(uni.inputs, u87))
    assert {("xi", 2), ("phi", 2)} <= set(uni.signals)
    assert set(uni.closed_forms()) == {"Q_r (51)", "Q_b (69)", "N_u (72)", "h_t (75)", "A_t (79)", "b_t (80)",
                                       "Q_t (81)", "u_t (87)"}
    assert not hasattr(uni, "kernels")  # symbolic only


def test_augmented_derivation_alone_matches_minimal_coordinates(ring):
    """The closed-form input of the augmented derivation, on the ring x = l cos a, y = l sin a, equals the
    angle model's m l² a'' = -m g l cos a - F l sin a solved for F (symbolically)."""
    c = ring.system.coords
    (x, y), (xd, yd), t = c.q, c.qd, c.t
    p = {k.name: k for k in ring.system.parameters}
    m, g, l = p["m"], p["g"], p["l"]
    a, ad, add = sp.symbols("a ad add", real=True)
    y_d = sp.Function("y_d")(t)
    on_ring = {sp.Derivative(y_d, (t, 2)): l * (sp.cos(a) * add - sp.sin(a) * ad**2), y_d: l * sp.sin(a),
               x: l * sp.cos(a), y: l * sp.sin(a), xd: -l * sp.sin(a) * ad, yd: l * sp.cos(a) * ad}
    F = -(m * l**2 * add + m * g * l * sp.cos(a)) / (l * sp.sin(a))
    assert ring.formulation == "augmented" and ring.kernel.shape[1] == 0
    assert ring.inputs.shape == (1, 1)
    assert sp.simplify(ring.inputs[0].xreplace(on_ring) - F) == 0
    assert sp.simplify(ring.control_force[1]) == 0  # B_u u: the force acts along x only


def test_derivation_is_frozen_and_checked_at_construction(uni, ring):
    with pytest.raises(FrozenInstanceError):
        uni.formulation = "augmented"  # type: ignore[misc]
    with pytest.raises(FrozenInstanceError):
        uni.system = None  # type: ignore[misc]
    assert ring.formulation == "augmented"
    with pytest.raises(ukdyn.ModelError, match="formulation='augmented'"):
        TrackingDerivation(system=ring.system, trajectory=ring.trajectory, formulation="eliminate")
    with pytest.raises(ukdyn.ModelError, match="formulation must be 'auto', 'eliminate' or 'augmented'"):
        TrackingDerivation(system=ring.system, trajectory=ring.trajectory, formulation="lagrange")
    with pytest.raises(ukdyn.ArgumentError, match="system must be a MechanicalSystem"):
        TrackingDerivation(system=None, trajectory=ring.trajectory)  # type: ignore[arg-type]


# ------------------------------------------------------------------ the numeric law alone


def _random_point(rng, d, signal_values):
    """A random state, parameters and reference, and the substitution that evaluates the derivation there."""
    s = d.system
    c = s.coords
    t0 = float(rng.uniform(0.0, 3.0))
    q = rng.uniform(-0.9, 0.9, c.n)  # |θ| < 0.9: away from the cos θ = 0 singularity of Eq. (72)
    qd = rng.uniform(-1.0, 1.0, c.n)
    vals = {name: signal_values(rng) for name in {nm for nm, _ in d.signals}}
    sub = {c.t: t0, **dict(zip(c.q, q)), **dict(zip(c.qd, qd)), **s.parameters}
    for name, k in d.signals:
        f = sp.Function(name)(c.t)
        sub[f if k == 0 else sp.Derivative(f, (c.t, k))] = vals[name][k]
    return t0, q, qd, (lambda tt: vals), sub


def _evaluate(expr, sub) -> np.ndarray:
    """The derivation's closed form at a point, in 30-digit arithmetic (then rounded once)."""
    return np.array([float(sp.N(e.xreplace({k: sp.Float(v, 30) for k, v in sub.items()}), 30))
                     for e in sp.Matrix(expr)], dtype=float)


def _paper_control(d, sub):
    """Q_t of Eqs. (81)/(83) and u of Eqs. (87)/(88), typed in from the paper, at a point of _random_point."""
    s = d.system
    (_, _, th), (xd, yd, thd), t = s.coords.q, s.coords.qd, s.coords.t
    p = {k.name: float(v) for k, v in s.parameters.items()}
    S, C = np.sin(sub[th]), np.cos(sub[th])
    xi_dd = sub[sp.Derivative(sp.Function("xi")(t), (t, 2))]
    phi_dd = sub[sp.Derivative(sp.Function("phi")(t), (t, 2))]
    a1 = p["sigma"] * sub[xd] + p["m"] * S * sub[thd] * (C * sub[xd] + S * sub[yd]) + p["m"] * xi_dd
    a2 = p["I_zz"] * phi_dd
    R, L = p["R"], p["L"]
    return np.array([a1, S / C * a1, a2]), np.array([R / (2 * C) * a1 + R / (2 * L) * a2,
                                                     R / (2 * C) * a1 - R / (2 * L) * a2])


@pytest.mark.parametrize("which", ["uni", "ring"])
def test_numeric_law_alone_matches_the_derivation_by_substitution(which, request):
    """A_t, b_t (Eq. (78)) and Q_b (Eq. (69)) of the compiled law at random states equal the derivation's
    closed forms evaluated by substitution in 30-digit arithmetic; so do Q_t and u (Eqs. (81), (84)) of the
    numeric pseudoinverse solve: against the derivation's closed forms for the ring, against the paper's
    Eqs. (83), (87) for the unicycle (its symbolic Q_t, u are checked in test_paper_closed_forms).
    Measured: at most 8e-16 relative to the largest entry; the bound 1e-13 leaves room for another
    LAPACK's rounding in the solve through K."""
    d = request.getfixturevalue(which)
    law = NumericTrackingLaw(d)
    rng = np.random.default_rng(12)
    for _ in range(4):
        t0, q, qd, ref, sub = _random_point(rng, d, lambda r: list(r.uniform(-2.0, 2.0, 3)))
        if which == "ring":  # put the particle on the ring: the law is derived there
            q = 1.2 * np.array([np.cos(q[0]), np.sin(q[0])])  # x > 0.7: the rows [A_p; A_y] stay independent
            qd = qd[1] * np.array([-q[1], q[0]])
            sub.update(dict(zip(d.system.coords.q, q)))
            sub.update(dict(zip(d.system.coords.qd, qd)))
        A, b = law.constraint_terms(t0, q, qd, ref)
        A_ref, b_ref = _evaluate(d.index_one.A, sub).reshape(A.shape), _evaluate(d.index_one.b, sub)
        np.testing.assert_allclose(A, A_ref, rtol=1e-13, atol=1e-13 * np.abs(A_ref).max())
        np.testing.assert_allclose(b, b_ref, rtol=1e-13, atol=1e-13 * np.abs(b_ref).max())
        Qb_ref = _evaluate(d.total_force, sub)
        np.testing.assert_allclose(law.applied_force(t0, q, qd), Qb_ref, rtol=1e-13,
                                   atol=1e-13 * np.abs(Qb_ref).max())
        Qt, u = law.control(t0, q, qd, ref)
        if which == "ring":
            Qt_ref, u_ref = _evaluate(d.control_force, sub), _evaluate(d.inputs, sub)
        else:
            Qt_ref, u_ref = _paper_control(d, sub)
        np.testing.assert_allclose(Qt, Qt_ref, rtol=0, atol=1e-13 * np.abs(Qt_ref).max())
        np.testing.assert_allclose(u, u_ref, rtol=0, atol=1e-13 * np.abs(u_ref).max())


def test_numeric_law_checks_its_arguments(uni):
    with pytest.raises(ukdyn.ArgumentError, match="derivation must be a TrackingDerivation"):
        NumericTrackingLaw(derivation=ukdyn.TrackingLaw(system=uni.system, trajectory=uni.trajectory))
    with pytest.raises(ukdyn.ArgumentError, match="singular_rtol"):
        NumericTrackingLaw(uni, singular_rtol=-1.0)
    law = NumericTrackingLaw(uni)
    with pytest.raises(FrozenInstanceError):
        law.singular_rtol = 1e-3  # type: ignore[misc]
    with pytest.raises(ukdyn.ConstraintError, match=r"no value for d\^0 xi"):
        law.reference_vector(lambda t: {"phi": [0.0, 0.0, 0.0]}, 0.0)


# ------------------------------------------------------------------ the controller adapter and the facade


def test_controller_adapter_is_the_numeric_control():
    law = unicycle_tracking().law
    plan = ukdyn.paper_eight()
    ctrl = law.controller(plan)  # a Plan is accepted through its reference method
    assert isinstance(ctrl, TrackingController) and ctrl.law is law.numeric
    q, qd = plan.state(1.3)
    np.testing.assert_array_equal(ctrl(1.3, q, qd), law.numeric.control(1.3, q, qd, plan.reference)[1])
    np.testing.assert_array_equal(ctrl(1.3, q, qd), law.control(1.3, q, qd, plan.reference)[1])
    with pytest.raises(TypeError, match="reference must be callable"):
        law.controller(3.0)
    with pytest.raises(FrozenInstanceError):
        ctrl.reference = None  # type: ignore[misc]


def test_fast_law_is_the_least_squares_controller():
    """FastLaw is TrackingController(on_singular="least_squares"): the same numbers as the law's own
    least-squares control, also at the paper law's singular configuration (cos θ = 0 at t = π/2 on
    the ellipse, with a lateral velocity error), where the raising controller refuses."""
    from ukdyn.control import FastLaw, paper_law

    law, plan = paper_law(), ukdyn.paper_ellipse()
    fl = FastLaw(law, plan.reference)
    assert isinstance(fl, TrackingController) and fl.on_singular == "least_squares" and fl.law is law
    q_s, qd_s = plan.state(np.pi / 2)
    qd_s = qd_s + np.array([0.0, 0.1, 0.0])
    for t, q, qd in ((0.4, *plan.state(0.4)), (np.pi / 2, q_s, qd_s)):
        Qt, u = law.control(t, q, qd, plan.reference, on_singular="least_squares")
        np.testing.assert_array_equal(fl(t, q, qd), u)
        np.testing.assert_array_equal(fl.force(t, q, qd), Qt)
    with pytest.raises(ukdyn.SingularConfigurationError, match="singular at t = 1.5708"):
        law.controller(plan)(np.pi / 2, q_s, qd_s)
    with pytest.raises(TypeError):
        FastLaw(law, plan.reference, on_singular="raise")  # fixed, not an option
    with pytest.raises(ukdyn.ArgumentError, match="on_singular must be one of"):
        TrackingController(law.numeric, plan.reference, on_singular="lstsq")


def test_an_unbound_law_of_any_kind_gets_the_binding_hint():
    from ukdyn.dynamics import uncallable_law_hint

    law = unicycle_tracking().law
    for obj in (law, law.numeric, law.derivation):
        hint = uncallable_law_hint(obj)
        assert f"a {type(obj).__name__} is not a controller" in hint and "FastLaw(law, plan.reference)" in hint
        with pytest.raises(ukdyn.ArgumentError, match="controller must be callable.*bind the law"):
            ukdyn.simulate(law.system, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], t_final=0.1, dt=0.05, controller=obj)
    assert uncallable_law_hint(3.0) == "" and uncallable_law_hint(law.controller(ukdyn.paper_ellipse())) == ""


def test_tracking_law_reads_through_to_its_parts(ring):
    law = unicycle_tracking().law
    d = law.derivation
    assert isinstance(d, TrackingDerivation) and d.formulation == law.formulation == "eliminate"
    for name in ("physical_constraint_force", "total_force", "extended_input_matrix", "kernel", "underactuation",
                 "index_one", "signals"):
        assert getattr(law, name) is getattr(d, name), name
    assert law.numeric is law.numeric  # built once
    law = ukdyn.TrackingLaw(system=ring.system, trajectory=ring.trajectory, singular_rtol=1e-11, input_rtol=1e-7)
    assert law.formulation == law.derivation.formulation == "augmented"
    assert (law.numeric.derivation, law.numeric.singular_rtol, law.numeric.input_rtol) == (law.derivation, 1e-11, 1e-7)
