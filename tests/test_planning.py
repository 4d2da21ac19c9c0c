"""Motion planning, Section 3.4: derivatives, continuous heading, Eq. (57), ICs of Tables 2-3."""

import dataclasses
import math

import numpy as np
import pytest
import sympy as sp
from scipy.special import ellipe

import ukdyn
from ukdyn.planning import GAMMA, T, Path, Plan, PlanSignals, TimeLaw


def eq57(x1, y1, x2, y2, x3, y3, gd, gdd):
    """The paper's printed Eq. (57), typed in independently."""
    s = x1**2 + y1**2
    return s**-2 * (-(y1**2) * (y1 * x2 * gdd + gd**2 * (-2 * x2 * y2 + y1 * x3))
                    - x1**2 * (y1 * x2 * gdd + gd**2 * (2 * x2 * y2 + y1 * x3))
                    + x1**3 * (y2 * gdd + gd**2 * y3)
                    + x1 * y1 * (y1 * y2 * gdd + gd**2 * (2 * x2**2 - 2 * y2**2 + y1 * y3)))


@pytest.mark.parametrize("path,law", [
    (Path(sp.Rational(3, 2) * sp.cos(GAMMA), sp.Rational(1, 2) * sp.sin(GAMMA)), TimeLaw(2 * T)),
    (Path(2 * sp.cos(2 * sp.pi * GAMMA), sp.sin(4 * sp.pi * GAMMA)),
     TimeLaw(-sp.Rational(3, 40) * T**2 - sp.Rational(1, 100) * T)),
], ids=["ellipse", "eight"])
def test_symbolic_phiddot_equals_eq57(path, law):
    plan = Plan(path, law, heading="forward")
    g = law.gamma
    d = [sp.diff(e, GAMMA, k).subs(GAMMA, g) for k in (1, 2, 3) for e in (path.xi, path.eta)]
    x1, y1, x2, y2, x3, y3 = d
    target = eq57(x1, y1, x2, y2, x3, y3, sp.diff(g, T), sp.diff(g, T, 2))
    assert sp.simplify(plan.phiddot - target) == 0


@pytest.mark.parametrize("plan", [ukdyn.paper_ellipse(), ukdyn.paper_eight(),
                                  Plan(Path(0.3 * sp.cos(GAMMA) + sp.sin(2 * GAMMA), 0.7 * sp.sin(GAMMA)),
                                       TimeLaw(0.5 * T + 0.2 * sp.sin(T)))], ids=["ellipse", "eight", "other"])
def test_plan_phiddot_matches_eq57_numerically(plan):
    t = np.linspace(0.0, 5.0, 101)[1:]
    v = plan.evaluate(t)
    d = {}
    for k in (1, 2, 3):
        fx = sp.lambdify(GAMMA, sp.diff(plan.path.xi, GAMMA, k), "numpy")
        fy = sp.lambdify(GAMMA, sp.diff(plan.path.eta, GAMMA, k), "numpy")
        d[k] = (np.broadcast_to(fx(v["gamma"]), t.shape), np.broadcast_to(fy(v["gamma"]), t.shape))
    ref = eq57(d[1][0], d[1][1], d[2][0], d[2][1], d[3][0], d[3][1], v["gamma_d"], v["gamma_dd"])
    np.testing.assert_allclose(v["phi_dd"], ref, rtol=1e-10, atol=1e-10 * np.max(np.abs(ref)))


@pytest.mark.parametrize("plan", [ukdyn.paper_ellipse(), ukdyn.paper_eight()], ids=["ellipse", "eight"])
def test_heading_is_continuous_and_its_derivative_is_eq56(plan):
    t = np.linspace(0.0, 5.0, 5001)
    phi = plan.heading(t)
    assert np.max(np.abs(np.diff(phi))) < 0.05  # no jumps of pi anywhere
    h = 1e-5
    tc = t[1:-1]
    fd = (plan.heading(tc + h) - plan.heading(tc - h)) / (2 * h)
    np.testing.assert_allclose(fd, plan.evaluate(tc)["phi_d"], rtol=0, atol=1e-6)
    # tangent condition of pure rolling: (cos φ, sin φ) parallel to r' (Eq. 55)
    v = plan.evaluate(t)
    cross = np.cos(phi) * v["eta_d"] - np.sin(phi) * v["xi_d"]
    np.testing.assert_allclose(cross, 0.0, atol=1e-12)


def test_initial_conditions_reproduce_tables_2_and_3():
    from ukdyn.robots.paper_study import TABLE2, TABLE3

    for plan, tab in ((ukdyn.paper_ellipse(), TABLE2), (ukdyn.paper_eight(), TABLE3)):
        q0, qd0 = plan.initial_state()
        printed = [tab[k] for k in ("x0", "y0", "theta0")] + [tab[k] for k in ("xdot0", "ydot0", "thetadot0")]
        np.testing.assert_allclose(np.r_[q0, qd0], printed, rtol=0, atol=5e-5)  # tables print 4 decimals
    q0, qd0 = ukdyn.paper_eight().initial_state()
    np.testing.assert_allclose(qd0, [0.0, -0.04 * math.pi, -0.02 * math.pi], atol=1e-15)
    assert q0[2] == -math.pi / 2


def test_heading_branches():
    path, law = ukdyn.ellipse_path(), ukdyn.linear_time_law()
    fwd = Plan(path, law, heading="forward").initial_state()[0][2]
    bwd = Plan(path, law, heading="backward").initial_state()[0][2]
    assert fwd == pytest.approx(math.pi / 2) and bwd == pytest.approx(-math.pi / 2)
    # the eight's one-sided arctan limit at 0+ is +pi/2 (gamma < 0 for t > 0)
    assert Plan(ukdyn.eight_path(), ukdyn.quadratic_time_law(), heading="arctan").initial_state()[0][2] == pytest.approx(math.pi / 2)
    # an explicit angle picks the nearest branch psi0 + k pi
    assert Plan(path, law, heading=2 * math.pi + 1.5).initial_state()[0][2] == pytest.approx(2 * math.pi + math.pi / 2)


def test_arc_length_of_the_ellipse_is_its_perimeter():
    plan = ukdyn.paper_ellipse()  # gamma = 2 t: one lap at t = pi
    a, b = 1.5, 0.5
    perimeter = 4 * a * ellipe(1 - b**2 / a**2)
    assert plan.arc_length(math.pi) == pytest.approx(perimeter, rel=1e-10)
    assert plan.arc_length(0.0) == 0.0


def test_cusp_is_reported_with_time_and_gamma():
    # r'(gamma) = (3 gamma^2, 2 gamma) vanishes at gamma = 0, reached at t = 1
    plan_path = Path(GAMMA**3, GAMMA**2, name="cusp")
    with pytest.raises(ukdyn.PlanningError, match=r"t = 1\b.*γ = 0"):
        p = Plan(plan_path, TimeLaw(T - 1), heading="forward")
        p.heading(np.linspace(0, 2, 7))
    with pytest.raises(ukdyn.PlanningError, match="cusp"):
        Plan(plan_path, TimeLaw(T), heading="forward")  # cusp at t0 itself


def test_cusp_between_grid_points_is_found():
    # astroid: r' = 0 at gamma = pi/2, reached at t = pi/2 - 0.3 = 1.2708 (not a grid point)
    p = Plan(Path(sp.cos(GAMMA) ** 3, sp.sin(GAMMA) ** 3), TimeLaw(T + 0.3), heading="forward")
    with pytest.raises(ukdyn.PlanningError, match=r"cusp.*t = 1\.2708, γ = 1\.5708"):
        p.heading(np.linspace(0, 2, 201))


def test_undefined_path_is_not_called_a_cusp():
    with pytest.raises(ukdyn.PlanningError, match="not finite"):
        Plan(Path(sp.log(GAMMA), GAMMA), TimeLaw(T), heading="forward")


def test_plan_rejects_free_symbols():
    with pytest.raises(ukdyn.PlanningError, match=r"xi may depend on gamma only, found \['a'\]"):
        Path(sp.Symbol("a") * sp.cos(GAMMA), sp.sin(GAMMA))


def test_plan_is_frozen():
    plan = ukdyn.paper_ellipse()
    for name, value in (("t0", 1.0), ("name", "other"), ("phidot", sp.Integer(0)), ("new_attribute", 1)):
        with pytest.raises(dataclasses.FrozenInstanceError, match="immutable"):
            setattr(plan, name, value)
    with pytest.raises(dataclasses.FrozenInstanceError, match="immutable"):
        del plan.name
    assert plan.t0 == 0.0 and plan.name == "ellipse" and not hasattr(plan, "new_attribute")
    plan.heading(np.linspace(0.0, 9.0, 5))  # the heading memo still grows past the first horizon
    assert plan.heading(9.0) == pytest.approx(plan.evaluate(9.0)["phi"], abs=0)


def test_plan_quantities_are_named_and_match_the_closed_forms():
    """evaluate's named quantities (from PlanSignals) against the paper's formulas evaluated independently:
    Eqs. (53)-(55) on the ellipse ξ = 1.5 cos γ, η = 0.5 sin γ with γ = 2t (Eqs. (96)-(97))."""
    plan = ukdyn.paper_ellipse()
    assert PlanSignals._fields == ("xi", "xi_d", "xi_dd", "eta", "eta_d", "eta_dd", "phi_d", "phi_dd", "psi",
                                   "speed_gamma", "gamma", "gamma_d", "gamma_dd")
    t = np.array([0.3, 1.1, 2.9])
    g = 2 * t
    expected = dict(xi=1.5 * np.cos(g), xi_d=-3.0 * np.sin(g), xi_dd=-6.0 * np.cos(g), eta=0.5 * np.sin(g),
                    eta_d=np.cos(g), eta_dd=-2.0 * np.sin(g),
                    phi_d=2.0 * 0.75 / (2.25 * np.sin(g) ** 2 + 0.25 * np.cos(g) ** 2),  # Eq. (56)
                    speed_gamma=np.hypot(1.5 * np.sin(g), 0.5 * np.cos(g)), gamma=g, gamma_d=2.0 + 0 * t,
                    gamma_dd=0 * t)
    v = plan.evaluate(t)
    assert set(v) == set(PlanSignals._fields) - {"psi"} | {"phi"}
    for name, ref in expected.items():
        np.testing.assert_allclose(v[name], ref, rtol=1e-14, atol=1e-14, err_msg=name)
    # the heading is the tangent angle on the branch of Table 2 (theta0 = -pi/2), Eq. (55)
    np.testing.assert_allclose(np.cos(v["phi"]) * v["eta_d"] - np.sin(v["phi"]) * v["xi_d"], 0.0, atol=1e-14)
    assert isinstance(plan.evaluate(0.3)["xi"], float)
