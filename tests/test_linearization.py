"""ukdyn.linearize: Jacobians of the UK ODE, tangent space, minimal model, errors, LQR."""

import numpy as np
import pytest
import sympy as sp

import ukdyn
from ukdyn import (
    ConstraintError,
    HolonomicConstraint,
    LinearizationError,
    MechanicalSystem,
    ModelError,
    NumericSystem,
    SingularConfigurationError,
    VelocityConstraint,
    coordinates,
    linearize,
)

G, L, MASS = 9.81, 0.7, 1.3


def pendulum(constraint_power=1, length=L):
    """Point mass in Cartesian (x, y) on a rod of length l: f = x² + y² − l²."""
    c = coordinates("x y")
    x, y = c.q
    m, g, l = sp.symbols("m g l", positive=True)
    f = (x**2 + y**2 - l**2) ** constraint_power
    return MechanicalSystem(coords=c, mass_matrix=sp.eye(2) * m, forces=sp.Matrix([0, -m * g]),
                            parameters={"m": MASS, "g": G, "l": length},
                            constraints=(HolonomicConstraint(f, "rod"),),
                            input_matrix=sp.Matrix([-y, x]), input_names=("torque",), name="pendulum")


def pendulum_reference_jacobian():
    """∂N/∂z and ∂N/∂τ of the closed-form pendulum q'' = a − r (r·a + |v|²)/|r|², a = g + τ r⊥/(m|r|²)."""
    x, y, xd, yd, tau = sp.symbols("x y xd yd tau")
    r, v = sp.Matrix([x, y]), sp.Matrix([xd, yd])
    a = sp.Matrix([0, -G]) + tau * sp.Matrix([-y, x]) / MASS
    qdd = a - r * ((r.dot(a) + v.dot(v)) / r.dot(r))
    N = sp.Matrix([xd, yd, *qdd])
    JA = sp.lambdify([x, y, xd, yd, tau], N.jacobian([x, y, xd, yd]))
    JB = sp.lambdify([x, y, xd, yd, tau], N.jacobian([tau]))
    return (lambda s: np.array(JA(*s, 0.0), float)), (lambda s: np.array(JB(*s, 0.0), float))


MOVING = [L * np.sin(0.4), -L * np.cos(0.4), 1.1 * np.cos(0.4), 1.1 * np.sin(0.4)]


@pytest.mark.parametrize("numeric", [False, True], ids=["symbolic/complex-step", "numeric/central"])
def test_pendulum_eigenvalues_downward(numeric):
    s = pendulum()
    lin = linearize(s.numeric if numeric else s, [0.0, -L], [0.0, 0.0],
                    independent_coordinates=["x"], independent_speeds=["x"])
    assert lin.method == ("central" if numeric else "complex-step")
    w = np.sqrt(G / L)
    np.testing.assert_allclose(lin.eigenvalues, [-1j * w, 1j * w], rtol=1e-10, atol=1e-10 * w)
    np.testing.assert_allclose(lin.A_min, [[0.0, 1.0], [-G / L, 0.0]], rtol=1e-10, atol=1e-10)
    # tangent space: 4 states − (f, ḟ) = 2; B_u τ = τ (l, 0) at the bottom: x'' = l τ / m
    assert lin.T.shape == (4, 2) and lin.tangent_defect < 1e-14
    np.testing.assert_allclose(lin.B_min, [[0.0], [L / MASS]], rtol=1e-10, atol=1e-14)
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(lin.A_r)), [-1j * w, 1j * w], atol=1e-9)


@pytest.mark.parametrize("state", [[0.0, -L, 0.0, 0.0], MOVING], ids=["rest", "moving"])
@pytest.mark.parametrize("numeric", [False, True], ids=["complex-step", "central"])
def test_pendulum_full_jacobian_matches_closed_form(state, numeric):
    s = pendulum()
    JA, JB = pendulum_reference_jacobian()
    lin = linearize(s.numeric if numeric else s, state[:2], state[2:])
    Aref, Bref = JA(state), JB(state)
    # measured: 3e-14 (central + Richardson), 5e-16 (complex step); 30x and 200x margins
    tol = 1e-12 if numeric else 1e-13
    assert np.abs(lin.A - Aref).max() <= tol * np.abs(Aref).max()
    assert np.abs(lin.B - Bref).max() <= tol * np.abs(Bref).max()


def test_minimal_model_is_chart_independent_at_an_equilibrium():
    """Held at θ by the torque τ = m g sin θ / l: ω² = g cos θ / l in the chart x and in the chart y."""
    s = pendulum()
    th = 1.1
    q, tau = [L * np.sin(th), -L * np.cos(th)], [MASS * G * np.sin(th) / L]
    w = np.sqrt(G * np.cos(th) / L)
    for name in ("x", "y"):
        lin = linearize(s, q, [0.0, 0.0], u=tau, independent_coordinates=[name], independent_speeds=[name])
        np.testing.assert_allclose(lin.eigenvalues, [-1j * w, 1j * w], atol=1e-10 * w)
        assert lin.tangent_defect < 1e-13
    # without the torque the point is no equilibrium: the tangent space is not invariant (reported)
    assert linearize(s, q, [0.0, 0.0]).tangent_defect > 1e-3


def test_off_manifold_point_is_refused_with_the_distance():
    s = pendulum()
    with pytest.raises(ConstraintError, match=r"off the constraint manifold: max \|f\| = 1\.00[0-9]e-02"):
        linearize(s, [0.0, -np.sqrt(L**2 + 0.01)], [0.0, 0.0])
    with pytest.raises(ConstraintError, match=r"max \|ḟ, g\| = 1\.400e\+00"):
        linearize(s, [0.0, -L], [0.0, 1.0])


def test_bad_options_are_named_not_misread():
    """t = nan gave NaN Jacobians; manifold_atol = -1 reported an on-manifold point as off it."""
    s = pendulum()
    with pytest.raises(ValueError, match=r"t = nan \(must be finite\); manifold_atol = -1\.0 .*; rank_rtol = 2"):
        linearize(s, [0.0, -L], [0.0, 0.0], t=float("nan"), manifold_atol=-1.0, rank_rtol=2)


def test_singular_tangent_space_is_refused():
    s = pendulum(constraint_power=2)  # (x² + y² − l²)² = 0: the same circle, a vanishing gradient
    with pytest.raises(SingularConfigurationError, match="singular tangent space.*rank 0 of 2 rows"):
        linearize(s, [0.0, -L], [0.0, 0.0])


def test_dependent_independent_variables_are_refused_with_the_rank():
    s = pendulum()
    with pytest.raises(LinearizationError, match=r"do not parametrize.*rank 1 < 2"):
        linearize(s, [0.0, -L], [0.0, 0.0], independent_coordinates=["x", "y"])
    with pytest.raises(LinearizationError, match=r"do not parametrize.*rank 0 < 1"):
        linearize(s, [0.0, -L], [0.0, 0.0], independent_coordinates=["y"])  # y is stationary at the bottom
    with pytest.raises(LinearizationError, match="not closed"):
        linearize(s, [0.0, -L], [0.0, 0.0], independent_coordinates=["x"])  # x' is missing
    with pytest.raises(LinearizationError, match="unknown coordinate 'z'"):
        linearize(s, [0.0, -L], [0.0, 0.0], independent_coordinates=["z"])


@pytest.mark.filterwarnings("ignore::numpy.exceptions.ComplexWarning")  # the casting callables of .numeric
def test_numeric_system_needs_residuals_and_unknown_method_refused():
    s = pendulum().numeric
    bare = NumericSystem(n=2, mass_matrix=s.mass_matrix, forces=s.forces, constraints=s.constraints)
    with pytest.raises(ModelError, match="position_residual"):
        linearize(bare, [0.0, -L], [0.0, 0.0])
    no_fdot = NumericSystem(n=2, mass_matrix=s.mass_matrix, forces=s.forces, constraints=s.constraints,
                            position_residual=s.position_residual, velocity_residual=lambda t, q, qd: np.zeros(0))
    with pytest.raises(ModelError, match="must include the holonomic constraints"):
        linearize(no_fdot, [0.0, -L], [0.0, 0.0])
    with pytest.raises(ValueError, match="method"):
        linearize(pendulum(), [0.0, -L], [0.0, 0.0], method="forward")
    # the compiled callables of .numeric cast to float: complex step would give zero derivatives
    with pytest.raises(LinearizationError, match="complex-step derivatives disagree"):
        linearize(s, MOVING[:2], MOVING[2:], method="complex-step")
    # callables that keep complex numbers: complex step accepted and exact
    ok = NumericSystem(n=2, mass_matrix=lambda t, q: MASS * np.eye(2),
                       forces=lambda t, q, qd: np.array([0.0, -MASS * G]),
                       constraints=lambda t, q, qd: (2 * q[None, :], np.array([-2 * qd @ qd])),
                       position_residual=lambda t, q: np.array([q @ q - L**2]),
                       velocity_residual=lambda t, q, qd: np.array([2 * q @ qd]))
    JA, _ = pendulum_reference_jacobian()
    lin = linearize(ok, MOVING[:2], MOVING[2:], method="complex-step")
    np.testing.assert_allclose(lin.A, JA(MOVING), rtol=0, atol=1e-13 * np.abs(JA(MOVING)).max())


def test_singular_mass_matrix_with_constraints():
    """A massless coordinate s tied to x by s − x = 0: M singular, C = [M; A] of full rank (Eq. 28)."""
    c = coordinates("x y s")
    x, y, s_ = c.q
    m, g, l = sp.symbols("m g l", positive=True)
    sysm = MechanicalSystem(coords=c, mass_matrix=sp.diag(m, m, 0), forces=sp.Matrix([0, -m * g, 0]),
                            parameters={"m": MASS, "g": G, "l": L},
                            constraints=(HolonomicConstraint([x**2 + y**2 - l**2, s_ - x], "rod"),))
    lin = linearize(sysm, [0.0, -L, 0.0], [0.0, 0.0, 0.0], independent_coordinates=["x"], independent_speeds=["x"])
    w = np.sqrt(G / L)
    np.testing.assert_allclose(lin.eigenvalues, [-1j * w, 1j * w], atol=1e-10 * w)


def test_velocity_constraint_and_redundant_rows():
    """A knife edge (Chaplygin-like: ẏ cos ψ − ẋ sin ψ = 0) with a repeated row: same tangent space."""
    c = coordinates("x y psi")
    psi = c.q[2]
    xd, yd, psid = c.qd
    g = yd * sp.cos(psi) - xd * sp.sin(psi)
    kw = {"coords": c, "mass_matrix": sp.diag(2.0, 2.0, 0.3), "forces": sp.Matrix([0, 0, -0.1 * psid])}
    one = MechanicalSystem(**kw, constraints=(VelocityConstraint(g, "edge"),))
    two = MechanicalSystem(**kw, constraints=(VelocityConstraint([g, 2 * g], "edge"),))
    q, qd = [0.3, -0.2, 0.5], [np.cos(0.5), np.sin(0.5), 0.7]
    l1, l2 = linearize(one, q, qd), linearize(two, q, qd)
    assert l1.T.shape == (6, 5) and l2.T.shape == (6, 5)
    np.testing.assert_allclose(l1.A, l2.A, atol=1e-12)
    np.testing.assert_allclose(np.sort(np.linalg.eigvals(l1.A_r).real), np.sort(np.linalg.eigvals(l2.A_r).real),
                               atol=1e-12)


def cartpole_cartesian():
    """Cart-pole in redundant coordinates (x_c, x_p, y_p): point mass on a rod pinned to the cart."""
    c = coordinates("xc xp yp")
    xc, xp, yp = c.q
    mc, m, g, l = sp.symbols("m_c m g l", positive=True)
    return MechanicalSystem(coords=c, mass_matrix=sp.diag(mc, m, m), forces=sp.Matrix([0, 0, -m * g]),
                            parameters={"m_c": 1.0, "m": 0.3, "g": G, "l": 0.6},
                            constraints=(HolonomicConstraint((xp - xc) ** 2 + yp**2 - l**2, "rod"),),
                            input_matrix=sp.Matrix([1, 0, 0]), input_names=("F",), name="cart-pole (Cartesian)")


@pytest.mark.slow  # three nonlinear simulations, 8 s of simulated time: ~2 s on an idle core
def test_lqr_on_constrained_linearization_stabilizes_the_nonlinear_cartpole():
    from ukdyn.control import lqr_gain, manifold_lqr

    s = cartpole_cartesian()
    lin = linearize(s, [0.0, 0.0, 0.6], [0.0, 0.0, 0.0])  # upright, unstable
    assert lin.T.shape == (6, 4) and np.max(lin.eigenvalues.real) > 1.0
    K = lqr_gain(lin.A_r, lin.B_r, 10.0 * np.eye(4), 0.1 * np.eye(1))
    th0 = 0.25
    q0 = np.array([0.1, 0.1 + 0.6 * np.sin(th0), 0.6 * np.cos(th0)])
    free = ukdyn.simulate(s, q0, np.zeros(3), t_final=1.0, dt=0.01)
    assert free.q[-1, 2] < 0.0  # without feedback the pole falls below the pivot
    res = ukdyn.simulate(s, q0, np.zeros(3), t_final=8.0, dt=0.01, controller=lin.tangent_feedback(K))
    assert res.status == 0
    assert np.abs(res.q[-1] - [0.0, 0.0, 0.6]).max() < 1e-3 and np.abs(res.qd[-1]).max() < 1e-3
    # the same design in the minimal chart (x_c, x_p; their speeds)
    lm = linearize(s, [0.0, 0.0, 0.6], [0.0, 0.0, 0.0], independent_coordinates=["xc", "xp"],
                   independent_speeds=["xc", "xp"])
    np.testing.assert_allclose(np.poly(lm.A_min), np.poly(lin.A_r), atol=1e-9)  # double 0: compare polynomials
    _, ctrl = manifold_lqr(lm, 10.0 * np.eye(4), 0.1 * np.eye(1), minimal=True)
    res2 = ukdyn.simulate(s, q0, np.zeros(3), t_final=8.0, dt=0.01, controller=ctrl)
    assert np.abs(res2.q[-1] - [0.0, 0.0, 0.6]).max() < 1e-3
    # full-state weight projected on the tangent space: the same gain as the design on ξ with Tᵀ I T = I
    K2, _ = manifold_lqr(lin, 10.0 * np.eye(6), 0.1 * np.eye(1))
    np.testing.assert_allclose(K2, K, rtol=1e-8)


def test_chaplygin_sleigh_steady_motion_matches_the_analytic_eigenvalue():
    """Straight motion at speed v: ω' = −m a v ω / (I_G + m a²) (Chaplygin), x, y, θ ignorable."""
    from ukdyn.systems.sleigh import DEFAULTS, chaplygin_sleigh, sleigh_state

    s = chaplygin_sleigh()
    m, I, a = DEFAULTS["m"], DEFAULTS["I_G"], DEFAULTS["a"]
    for v in (0.5, -0.8):
        q, qd = sleigh_state(s, 0.2, -0.1, 0.3, v, 0.0)
        lam = -m * a * v / (I + m * a**2)
        lin = linearize(s, q, qd, independent_coordinates=["theta"], independent_speeds=["theta"])
        np.testing.assert_allclose(lin.A_min, [[0.0, 1.0], [0.0, lam]], rtol=1e-12, atol=1e-12 * abs(lam))
        assert lin.T.shape == (6, 5) and lin.tangent_defect < 1e-12
        # on the 5-dimensional tangent space: λ and a defective 0 (x, y, θ, and the speed v), so
        # compare the characteristic polynomial s⁴ (s − λ)
        np.testing.assert_allclose(np.poly(lin.A_r), [1.0, -lam, 0, 0, 0, 0], atol=1e-12)


def test_acceleration_constraint_enters_the_dynamics_not_the_tangent_space():
    """A free particle with h = x'' + ω² x = 0 (Eq. 12): the x-block oscillates at ω, y falls freely."""
    from ukdyn import AccelerationConstraint

    c = coordinates("x y")
    x, _ = c.q
    w2 = 4.0
    s = MechanicalSystem(coords=c, mass_matrix=sp.eye(2), forces=sp.Matrix([0, -G]),
                         constraints=(AccelerationConstraint(c.qdd[0] + w2 * x, "spring"),))
    lin = linearize(s, [0.3, 1.0], [0.1, -0.5])
    assert lin.T.shape == (4, 4)
    np.testing.assert_allclose(lin.A, [[0, 0, 1, 0], [0, 0, 0, 1], [-w2, 0, 0, 0], [0, 0, 0, 0]], atol=1e-14)


def test_non_analytic_model_falls_back_to_central_differences():
    """Q = −k x |x| is not complex-analytic: "auto" takes central differences; ∂Q/∂x = −2 k |x|."""
    c = coordinates("x")
    x = c.q[0]
    s = MechanicalSystem(coords=c, mass_matrix=sp.eye(1), forces=sp.Matrix([-3.0 * x * sp.Abs(x)]))
    lin = linearize(s, [0.5], [0.0])
    assert lin.method == "central"
    np.testing.assert_allclose(lin.A, [[0.0, 1.0], [-3.0, 0.0]], atol=1e-10)


def test_ekf_on_the_constrained_model_tracks_the_pendulum():
    """EKF with the UK model step (no elimination of the rod): measuring x alone recovers (x, y, x', y')."""
    from ukdyn.control import (
        ExtendedKalmanFilter,
        constraint_sensor,
        pose_sensor,
        uk_ekf_step,
    )

    s = pendulum()
    dt, steps = 0.02, 60
    th0 = 0.5
    truth = ukdyn.simulate(s, [L * np.sin(th0), -L * np.cos(th0)], [0.0, 0.0], t_final=steps * dt, dt=dt)
    sensor = pose_sensor(2, sigma=[0.005], indices=[0])
    rod = constraint_sensor(s, sigma=1e-4)  # f = 0, ḟ = 0 as pseudo-measurements
    ekf = ExtendedKalmanFilter(step=uk_ekf_step(s, dt), sensors=(sensor, rod), process_cov=1e-6 * np.eye(4))
    rng = np.random.default_rng(3)
    th = 0.2  # wrong initial guess, on the rod
    z = np.array([L * np.sin(th), -L * np.cos(th), 0.0, 0.0])
    P = np.diag([0.05, 0.05, 0.5, 0.5])
    u = np.array([0.0])
    for k in range(1, steps + 1):
        z, P = ekf.predict((k - 1) * dt, z, P, u)
        y = truth.q[k, :1] + 0.005 * rng.standard_normal(1)
        z, P = ekf.update(k * dt, z, P, np.concatenate([y, np.zeros(2)]), [0, 1])
    err = np.abs(z - np.concatenate([truth.q[-1], truth.qd[-1]]))
    assert err[:2].max() < 0.005 and err[2:].max() < 0.02  # measured 9e-4 and 3.9e-3 (started 0.2 m off)
    # the open-loop prediction from the wrong guess stays wrong
    z_ol = np.array([L * np.sin(th), -L * np.cos(th), 0.0, 0.0])
    step = uk_ekf_step(s, dt)
    for k in range(steps):
        z_ol, _ = step(k * dt, z_ol, u)
    assert np.abs(z_ol[:2] - truth.q[-1]).max() > 10 * err[:2].max()  # measured 0.068
