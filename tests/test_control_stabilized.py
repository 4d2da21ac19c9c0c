"""Stabilized virtual constraints and the regular unicycle formulation."""

import math

import numpy as np
import pytest
import sympy as sp

import ukdyn
from ukdyn.constraints import HolonomicConstraint
from ukdyn.control import (Disturbances, FastLaw, GainDesignError, ParametricPlant, paper_law,
                           perturbed_initial_state, regular_law, rollout, stabilized_constraint, tracking_metrics,
                           travel_direction)
from ukdyn.robots.unicycle import unicycle


@pytest.fixture(scope="module")
def plant():
    return ParametricPlant(unicycle().eliminate_constraints(on_manifold=True))


def test_stabilized_constraint_keeps_A_and_adds_feedback_to_b():
    s = unicycle()
    c = s.coords
    x, _, th = c.q
    xi = sp.Function("xi")(c.t)
    f = HolonomicConstraint([x - xi], name="f")
    plain = f.index_one(c)
    stab = stabilized_constraint(f, c, omega=3.0, zeta=0.5).index_one(c)
    assert sp.simplify(plain.A - stab.A) == sp.zeros(1, 3)
    xd = c.qd[0]
    expected = plain.b[0] - 2 * 0.5 * 3.0 * (xd - xi.diff(c.t)) - 9.0 * (x - xi)
    assert sp.simplify(stab.b[0] - expected) == 0


@pytest.mark.parametrize("omega,zeta", [(0.0, 1.0), (-2.0, 1.0), (5.0, -0.1), (float("nan"), 1.0)])
def test_stabilized_constraint_rejects_unstable_gains(omega, zeta):
    s = unicycle()
    f = HolonomicConstraint([s.coords.q[0]], name="f")
    with pytest.raises(GainDesignError, match="omega|zeta"):
        stabilized_constraint(f, s.coords, omega=omega, zeta=zeta)


def test_regular_At_is_well_conditioned_for_every_heading():
    """cond(A_t M^-1 A_t^T) stays bounded for θ in [0, 2π], cos θ = 0 included (tol: < 1e4)."""
    plan = ukdyn.paper_ellipse()
    law = regular_law(direction=travel_direction(plan))
    paper = paper_law()
    conds = []
    for th in np.linspace(0, 2 * np.pi, 73):
        q = np.array([1.5, 0.0, th])
        qd = np.array([0.0, 1.0, 6.0])
        A = law.constraint_terms(0.0, q, qd, plan.reference)[0]
        A = A / np.linalg.norm(A, axis=1)[:, None]
        conds.append(np.linalg.cond(A))
    assert max(conds) < 1e4
    q = np.array([1.5, 0.0, -math.pi / 2])
    Ap = paper.constraint_terms(0.0, q, np.array([0.0, 1.0, 6.0]), plan.reference)[0]
    assert np.abs(Ap).max() > 1e12  # the paper's -m tan θ entry of Eq. (79)


def test_regular_law_corrects_lateral_offset_paper_does_not(plant):
    """1 cm lateral offset, 1 s of the ellipse, RK4 dt = 5e-3: regular < 1 mm at T, paper > 5 mm."""
    plan = ukdyn.paper_ellipse()
    q0, qd0 = perturbed_initial_state(plan, Disturbances(lateral=0.01))
    reg = FastLaw(regular_law(direction=travel_direction(plan)), plan.reference)
    pap = FastLaw(paper_law(), plan.reference)
    m_reg = tracking_metrics(plan, rollout(plant, reg, q0, qd0, t_final=1.0, dt=5e-3))
    m_pap = tracking_metrics(plan, rollout(plant, pap, q0, qd0, t_final=1.0, dt=5e-3))
    assert m_reg.final_error < 1e-6  # 10x the measured error
    assert not m_pap.final_error < 5e-3


def test_ideal_case_regular_law_stays_on_reference(plant):
    """Exact model and ICs, 1 s of the eight: RMS position error <= 1e-6 m, torques finite."""
    plan = ukdyn.paper_eight()
    q0, qd0 = plan.initial_state()
    reg = FastLaw(regular_law(direction=travel_direction(plan)), plan.reference)
    m = tracking_metrics(plan, rollout(plant, reg, q0, qd0, t_final=1.0, dt=5e-3))
    assert m.x_rms < 1e-6 and m.y_rms < 1e-6
    assert math.isfinite(m.peak_torque)


def test_adaptive_integration_passes_cos_theta_zero():
    """RK45 rtol 1e-10 through t = π/2 (cos θ = 0 on the ellipse): regular law succeeds."""
    plan = ukdyn.paper_ellipse()
    model = unicycle().eliminate_constraints(on_manifold=True)
    q0, qd0 = plan.initial_state()
    reg = FastLaw(regular_law(direction=travel_direction(plan)), plan.reference)
    res = ukdyn.simulate(model, q0, qd0, t_final=1.7, dt=0.05, method="RK45", ode_rtol=1e-10,
                         ode_atol=1e-12, controller=reg)
    assert res.success, res.message
    ev = plan.evaluate(res.t)
    assert np.max(np.hypot(res.q[:, 0] - ev["xi"], res.q[:, 1] - ev["eta"])) < 1e-10  # 10x the measured error
