"""compile_system(..., solve="closed"): the law's closed-form inputs (Eq. (87)) where their guard
holds, the UK solve elsewhere.

Checked against the default UK solve (same model, within rounding), against ``ukdyn.simulate``
(the generic path) and, for the batch, against its own single rollouts bit for bit.  The small
model: a cart x'' = (-k x + x u)/m (input matrix B = [x], singular at x = 0) tracking
x = ξ(t) = 0.5 sin t, which starts at the singular point and crosses it again at t = π.
"""

import numpy as np
import pytest
import sympy as sp

import ukdyn
from ukdyn import fast
from ukdyn.errors import ArgumentError
from ukdyn.fast.build import cache_key, singular_factors
from ukdyn.fast.closed_form import closed_inputs, reduce_trig_fraction
from ukdyn.fast.printers.closed_loop import CLOSED_GUARD


def _cart():
    c = ukdyn.coordinates("x")
    x, t = c.q[0], c.t
    m, k = sp.symbols("m k", positive=True)
    plant = ukdyn.MechanicalSystem(coords=c, mass_matrix=sp.Matrix([[m]]), forces=sp.Matrix([-k * x]),
                                   input_matrix=sp.Matrix([[x]]), parameters={"m": 2.0, "k": 3.0})
    law = ukdyn.TrackingLaw(system=plant, trajectory=(ukdyn.HolonomicConstraint([x - sp.Function("xi")(t)], name="x"),))
    ref = {"xi": sp.Rational(1, 2) * sp.sin(t)}
    return plant, law, ref


@pytest.fixture(scope="module")
def cart():
    # the pure path: the same generated text as numba's, no JIT for this short test
    plant, law, ref = _cart()
    uk = fast.compile_system(plant, law=law, reference=ref, backend="python", cache=False)
    closed = fast.compile_system(plant, law=law, reference=ref, backend="python", cache=False, solve="closed")
    return plant, law, ref, uk, closed


def test_singular_factors_are_the_state_factors_of_the_denominators():
    q, v, p = sp.symbols("_q0 _v0 _p0", real=True)
    u = sp.Matrix([(p * v + 1) / (4 * p * sp.cos(q) ** 2), v / (q * sp.cos(q)), p + v])
    assert singular_factors(list(u)) == [sp.cos(q), q]


def test_trig_reduction_is_the_pythagorean_identity_not_trigsimp():
    th, a = sp.symbols("theta a", real=True)
    s, c = sp.sin(th), sp.cos(th)
    # a (s² + c²) / (c (1 - s²)) = a / c³; tan 2θ cos 2θ - sin 2θ = 0 (multiples expanded first)
    assert reduce_trig_fraction(a * (s**2 + c**2) / (c * (1 - s**2))) == a / c**3
    assert reduce_trig_fraction(sp.tan(2 * th) * sp.cos(2 * th) - sp.sin(2 * th)) == 0
    # a numerator of degree one in sin θ, the denominator factored
    r = reduce_trig_fraction((s**3 + s * c**2 + a) / (a * c**2 + c**3))
    assert r == (s + a) / (c**2 * (a + c))
    # another argument (a sum of angles): not handled here, the caller simplifies
    assert reduce_trig_fraction(sp.sin(th + a)) is None


def _renamed(u, coords):
    ren = {s: sp.Symbol(f"_q{i}", real=True) for i, s in enumerate(coords.q)}
    ren.update({s: sp.Symbol(f"_v{i}", real=True) for i, s in enumerate(coords.qd)})
    return [e.xreplace(ren) for e in u]


def test_closed_inputs_equal_the_laws_inputs_with_the_same_guard():
    plant, law, _ = _cart()
    u, ref = closed_inputs(law), law.inputs
    assert sp.simplify(u - ref) == sp.zeros(1, 1)
    assert singular_factors(_renamed(u, plant.coords)) == singular_factors(_renamed(ref, plant.coords)) == [
        sp.Symbol("_q0", real=True)
    ]


def test_closed_inputs_of_a_shifted_angle_take_the_simplify_route():
    """A pendulum whose gravity acts at sin(θ - α) (α a parameter): the trigonometric argument is not a
    plain angle, so reduce_trig_fraction declines and closed_inputs simplifies; the result is still the
    law's u = m l² ξ'' + m g l sin(ξ - α) on the path θ = ξ(t) (the analytic inverse dynamics)."""
    c = ukdyn.coordinates("theta")
    th, t = c.q[0], c.t
    m, g, l, al = sp.symbols("m g l alpha", positive=True)
    plant = ukdyn.MechanicalSystem(coords=c, mass_matrix=sp.Matrix([[m * l**2]]),
                                   forces=sp.Matrix([-m * g * l * sp.sin(th - al)]), input_matrix=sp.Matrix([[1]]),
                                   parameters={"m": 1.5, "g": 9.81, "l": 0.7, "alpha": 0.3})
    xi = sp.Function("xi")(t)
    law = ukdyn.TrackingLaw(system=plant, trajectory=(ukdyn.HolonomicConstraint([th - xi], name="theta"),))
    u = closed_inputs(law)
    assert reduce_trig_fraction(sp.expand(u[0])) is None  # the fallback was needed
    on_path = u[0].subs({th: xi, c.qd[0]: xi.diff(t)}).doit()
    assert sp.simplify(on_path - (m * l**2 * xi.diff(t, 2) + m * g * l * sp.sin(xi - al))) == 0
    assert sp.simplify(u - law.inputs) == sp.zeros(1, 1)


@pytest.mark.slow
def test_paper_closed_inputs_equal_eq_87_with_the_guard_cos_theta():
    import ukdyn.robots

    law = ukdyn.robots.unicycle_tracking().law
    c = law.system.coords
    u, ref = closed_inputs(law), law.inputs  # ref: the simplify route the paper study prints
    assert [sp.simplify(sp.expand_trig(a - b)) for a, b in zip(u, ref)] == [0, 0]
    guard = singular_factors(_renamed(u, c))
    assert guard == singular_factors(_renamed(ref, c)) == [sp.cos(sp.Symbol("_q2", real=True))]


def test_solve_is_checked_and_only_the_closed_key_changes():
    plant, law, ref = _cart()
    with pytest.raises(ArgumentError, match="solve must be 'uk' or 'closed'"):
        fast.compile_system(plant, law=law, reference=ref, backend="python", cache=False, solve="lu")
    base = cache_key(plant, law, ref, None, ukdyn.RK4)
    assert cache_key(plant, law, ref, None, ukdyn.RK4, "uk") == base
    assert cache_key(plant, law, ref, None, ukdyn.RK4, "closed") != base
    # no law: nothing to put in closed form, the default module
    a = fast.compile_system(plant, backend="python", cache=False, solve="closed")
    assert a.key == fast.compile_system(plant, backend="python", cache=False).key


def test_closed_form_tracks_like_the_uk_solve_and_simulate(cart):
    plant, law, ref, uk, closed = cart
    xi = sp.lambdify(plant.coords.t, ref["xi"])
    q0, qd0 = [0.0], [0.5]
    a = uk.rollout(q0, qd0, t_final=2 * np.pi, dt=np.pi / 500)
    b = closed.rollout(q0, qd0, t_final=2 * np.pi, dt=np.pi / 500)
    assert a.success and b.success
    # the exact closed-loop motion is x = ξ(t) (the law imposes x'' = ξ''): RK4 at h = π/500
    np.testing.assert_allclose(b.q[:, 0], xi(b.t), atol=1e-9)
    np.testing.assert_allclose(b.q, a.q, rtol=0, atol=1e-12)
    np.testing.assert_allclose(b.qd, a.qd, rtol=0, atol=1e-12)
    # u = (k x + m ξ'')/x = k - m away from x = 0; at the grid points x ≈ 0 (t = π, 2π) a quotient of
    # two rounding-sized numbers, whose 1e-13 difference of state between the two runs moves it by ~5e-8
    far = np.abs(a.q[:, 0]) > 1e-2
    np.testing.assert_allclose(b.u[far], a.u[far], rtol=0, atol=1e-10)
    np.testing.assert_allclose(b.u, a.u, rtol=0, atol=1e-6)
    # t = 0 is the singular point x = 0: the guard sends that stage to the UK solve (pseudoinverse)
    assert abs(b.q[0, 0]) <= CLOSED_GUARD and b.u[0, 0] == a.u[0, 0]
    ctrl = law.controller(lambda t: {"xi": [xi(t), 0.5 * np.cos(t), -0.5 * np.sin(t)]})
    s = ukdyn.simulate(plant, np.array(q0), np.array(qd0), t_final=2 * np.pi, dt=np.pi / 500, controller=ctrl)
    np.testing.assert_allclose(b.q, s.q, rtol=0, atol=1e-9)


@pytest.mark.skipif("numba" not in fast.available_backends(), reason="the SIMD batch needs numba")
def test_closed_batch_is_its_single_rollouts_bit_for_bit():
    plant, law, ref = _cart()
    closed = fast.compile_system(plant, law=law, reference=ref, backend="numba", solve="closed")
    nb = 19  # not a multiple of the lane count
    rng = np.random.default_rng(3)
    P = np.tile(closed.default_parameters, (nb, 1))
    P[:, 0] = rng.uniform(1.0, 4.0, nb)  # k
    Q0 = rng.uniform(-1e-4, 1e-4, (nb, 1))  # some inside the guard at t = 0, some outside
    qd0 = [0.5]
    batch = closed.rollout_batch(Q0, qd0, t_final=4.0, dt=0.01, params=P)
    for b in range(nb):
        r = closed.rollout(Q0[b], qd0, t_final=4.0, dt=0.01, params=P[b], check_initial=False)
        assert batch.status[b] == r.status
        if r.success:
            np.testing.assert_array_equal(batch.z_final[b], r.z[-1])


@pytest.mark.slow
def test_paper_ellipse_closed_within_rounding_of_the_uk_solve():
    import ukdyn.robots

    tr = ukdyn.robots.unicycle_tracking()
    plant = tr.system.eliminate_constraints(on_manifold=True)
    plan = ukdyn.paper_ellipse()
    q0, qd0 = plan.initial_state()
    y, t = plant.coords.q[1], plant.coords.t
    outs = {"y": y - sp.Function("eta")(t)}
    be = "numba" if "numba" in fast.available_backends() else "python"
    uk = fast.compile_system(plant, law=tr.law, reference=plan, outputs=outs, backend=be)
    closed = fast.compile_system(plant, law=tr.law, reference=plan, outputs=outs, backend=be, solve="closed")
    a = uk.rollout(q0, qd0, t_final=5.0, dt=5e-3)
    b = closed.rollout(q0, qd0, t_final=5.0, dt=5e-3)
    assert b.success
    # the paper's y_RMS of Eq. (100) (3.44e-5 m) moves by ~2e-8 relative per ulp of u on this job
    assert abs(b.rms["y"] - a.rms["y"]) <= 1e-7 * a.rms["y"]
    np.testing.assert_allclose(b.z, a.z, rtol=0, atol=1e-10)
    np.testing.assert_allclose(b.u, a.u, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(b.u[0], a.u[0])  # t = 0: cos θ = 0, the UK solve's pseudoinverse
    if be == "numba":
        B = 2 * 8 + 3
        rb = closed.rollout_batch(np.tile(q0, (B, 1)), qd0, t_final=5.0, dt=5e-3)
        assert np.all(rb.rms["y"] == b.rms["y"]) and np.array_equal(rb.z_final[0], b.z[-1])


@pytest.mark.skipif(__import__("ukdyn.fast.cbackend", fromlist=["c_compiler"]).c_compiler() is None, reason="no C compiler")
def test_closed_c_rollout_is_the_generated_text(cart, tmp_path, monkeypatch):
    # the guard and the closed form printed as C (ahead of time) against the same text run as Python
    monkeypatch.setenv("UKDYN_CACHE_DIR", str(tmp_path / "cache"))
    plant, law, ref, uk, closed = cart
    c = fast.compile_system(plant, law=law, reference=ref, backend="c", solve="closed")
    assert c.backend == "c"
    a = c.rollout([0.0], [0.5], t_final=2 * np.pi, dt=np.pi / 500)
    b = closed.rollout([0.0], [0.5], t_final=2 * np.pi, dt=np.pi / 500)
    np.testing.assert_allclose(a.z, b.z, rtol=0, atol=1e-15)
    far = np.abs(b.q[:, 0]) > 1e-2
    np.testing.assert_allclose(a.u[far], b.u[far], rtol=1e-14, atol=0)
    assert a.u[0, 0] == b.u[0, 0] == uk.rollout([0.0], [0.5], t_final=0.01, dt=0.01).u[0, 0]
