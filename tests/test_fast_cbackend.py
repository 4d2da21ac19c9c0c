"""The optional ahead-of-time C rollout: same numbers as the generated Python text,
same error codes, an authenticated library in the private cache, a fallback without a compiler."""

import os
import warnings

import numpy as np
import pytest
import sympy as sp

import ukdyn
from ukdyn import fast
from ukdyn.errors import DivergenceError
from ukdyn.fast import cbackend
from ukdyn.fast.printers import c as cprint
from ukdyn.fast.cache import CacheWarning
from ukdyn.status import Status
from ukdyn.systems.pendulum import simple_pendulum, simple_pendulum_state

needs_cc = pytest.mark.skipif(cbackend.c_compiler() is None, reason="no C compiler")


@pytest.fixture()
def cache(tmp_path, monkeypatch):
    d = tmp_path / "cache"
    monkeypatch.setenv("UKDYN_CACHE_DIR", str(d))
    return d


@pytest.fixture(scope="module")
def pend():
    s = simple_pendulum()
    q0, qd0 = simple_pendulum_state(s, 1.0, 0.0)
    return s, q0, qd0


def _duffing():
    # x'' = -k x - c x^3 (an integer power: numba's square-and-multiply, mirrored in C)
    co = ukdyn.coordinates("x")
    (x,) = co.q
    k, c = sp.symbols("k c", positive=True)
    return ukdyn.MechanicalSystem(coords=co, mass_matrix=sp.Matrix([[1]]), forces=sp.Matrix([-k * x - c * x**3]),
                                  parameters={"k": 1.0, "c": 0.3})


@needs_cc
def test_c_rollout_matches_generated_text(cache, pend):
    # the pendulum in Cartesian coordinates (one holonomic constraint: a UK solve and the drift monitor)
    s, q0, qd0 = pend
    c = fast.compile_system(s, backend="c")
    py = fast.compile_system(s, backend="python")
    assert c.backend == "c" and py.backend == "python"
    a = c.rollout(q0, qd0, t_final=0.5, dt=1e-3)
    b = py.rollout(q0, qd0, t_final=0.5, dt=1e-3)
    np.testing.assert_allclose(a.z, b.z, rtol=0, atol=1e-15)
    ref = ukdyn.simulate(s, q0, qd0, t_final=0.5, dt=1e-3)
    np.testing.assert_allclose(a.z, ref.z, rtol=0, atol=1e-13)
    assert {"key", "spec", "codegen", "load", "cc", "jit_rollout"} <= set(c.timings)
    assert (cache / f"k_{c.key}_c.so").exists()
    # a second compile loads the verified library (no compiler run)
    again = fast.compile_system(s, backend="c")
    assert again.backend == "c" and again.timings["cc"] == 0.0
    np.testing.assert_array_equal(again.rollout(q0, qd0, t_final=0.5, dt=1e-3).z, a.z)


@needs_cc
def test_c_integer_powers_and_parameters(cache):
    s = _duffing()
    c = fast.compile_system(s, backend="c")
    py = fast.compile_system(s, backend="python")
    for params in (None, {"c": 2.0}):
        a = c.rollout([1.2], [0.0], t_final=2.0, dt=1e-2, params=params)
        b = py.rollout([1.2], [0.0], t_final=2.0, dt=1e-2, params=params)
        np.testing.assert_allclose(a.z, b.z, rtol=1e-15, atol=1e-15)
    # energy of the undamped oscillator is kept to RK4 accuracy (an independent check of the C kernel)
    z = c.rollout([1.2], [0.0], t_final=2.0, dt=1e-3).z
    e = 0.5 * z[:, 1] ** 2 + 0.5 * z[:, 0] ** 2 + 0.3 * z[:, 0] ** 4 / 4
    assert np.ptp(e) < 1e-10


@needs_cc
def test_c_error_codes(cache, pend):
    s, q0, qd0 = pend
    c = fast.compile_system(s, backend="c")
    r = c.rollout(q0, qd0, t_final=100, dt=100)
    assert r.status == Status.BLOWUP and r.message.startswith("at t = 100: the state blew up")
    with pytest.raises(DivergenceError, match=r"at t = 100: the state blew up"):
        r.raise_for_status()
    ref = ukdyn.simulate(s, q0, qd0, t_final=20, dt=0.1)
    r = c.rollout(q0, qd0, t_final=20, dt=0.1)
    assert r.status == ref.status == Status.DRIFT
    assert r.message.startswith(f"at t = {ref.info['divergence']['t']:.6g}: constraint drift")


@needs_cc
def test_tampered_library_not_loaded(cache, pend):
    s = pend[0]
    c = fast.compile_system(s, backend="c")
    so = cache / f"k_{c.key}_c.so"
    data = bytearray(so.read_bytes())
    data[len(data) // 2] ^= 0xFF
    # a new file in its place (the loaded library of this process is mapped from the old one)
    fake = cache / "fake.so"
    fake.write_bytes(bytes(data))
    os.replace(fake, so)
    with pytest.warns(CacheWarning, match="C kernel"):
        again = fast.compile_system(s, backend="c")
    assert again.backend == "c" and again.timings["cc"] > 0.0  # rebuilt, not loaded
    q0, qd0 = pend[1], pend[2]
    np.testing.assert_array_equal(again.rollout(q0, qd0, t_final=0.1, dt=1e-3).z,
                                  fast.compile_system(s, backend="python").rollout(q0, qd0, t_final=0.1, dt=1e-3).z)


def test_no_compiler_falls_back_with_notice(cache, pend, monkeypatch):
    from ukdyn.fast import system as fsys

    monkeypatch.setattr(cbackend, "c_compiler", lambda: None)
    monkeypatch.setattr(fsys, "_NOTICED", set())
    with pytest.warns(fast.BackendNotice, match="no C compiler"):
        cs = fast.compile_system(pend[0], backend="c")
    assert cs.backend in ("numba", "python")


def test_c_without_cache_says_so(pend):
    with pytest.warns(fast.BackendNotice, match="cache=False"):
        cs = fast.compile_system(pend[0], backend="c", cache=False)
    assert cs.backend in ("numba", "python")


def test_backend_name_checked(pend):
    with pytest.raises(ValueError, match="'c'"):
        fast.compile_system(pend[0], backend="gcc")


def test_printer_refuses_unknown_constructs():
    import ast

    with pytest.raises(ValueError):
        cprint._expr(ast.parse("x @ y", mode="eval").body)
    assert cprint._expr(ast.parse("x ** 3", mode="eval").body) == "_ukd_ipow(x, 3)"
    assert cprint._expr(ast.parse("x ** 1.5", mode="eval").body) == "pow(x, 1.5)"
    assert cprint._expr(ast.parse("math.pi * x", mode="eval").body) == "(3.141592653589793 * x)"
    with pytest.raises(ValueError):
        cprint._expr(ast.parse("math.gamma(x)", mode="eval").body)
    assert cprint._expr(ast.parse("(1/2) * a if not b > 0.0 else abs(c)", mode="eval").body) == \
        "((!(b > 0.0)) ? ((1.0 / 2.0) * a) : fabs(c))"


@pytest.mark.slow
@needs_cc
def test_paper_model_c_equals_numba_bit_for_bit(cache):
    pytest.importorskip("numba")
    import ukdyn.robots

    tr = ukdyn.robots.unicycle_tracking()
    plant = tr.system.eliminate_constraints(on_manifold=True)
    plan = ukdyn.paper_ellipse()
    q0, qd0 = plan.initial_state()
    y, t = plant.coords.q[1], plant.coords.t
    outs = {"y": y - sp.Function("eta")(t)}
    with warnings.catch_warnings():
        warnings.simplefilter("error", CacheWarning)
        c = fast.compile_system(plant, law=tr.law, reference=plan, outputs=outs, backend="c")
        nb = fast.compile_system(plant, law=tr.law, reference=plan, outputs=outs, backend="numba")
    a = c.rollout(q0, qd0, t_final=5.0, dt=5e-3)
    b = nb.rollout(q0, qd0, t_final=5.0, dt=5e-3)
    np.testing.assert_array_equal(a.z, b.z)
    np.testing.assert_array_equal(a.u, b.u)
    assert a.rms["y"] == b.rms["y"] == pytest.approx(3.441735231883636e-05, rel=5e-8)
    bc = c.rollout_batch(np.tile(q0, (3, 1)), qd0, t_final=5.0, dt=5e-3)
    bn = nb.rollout_batch(np.tile(q0, (3, 1)), qd0, t_final=5.0, dt=5e-3)
    np.testing.assert_array_equal(bc.z_final, bn.z_final)
    np.testing.assert_array_equal(bc.rms["y"], bn.rms["y"])


@needs_cc
def test_c_batch_equals_single_rollouts(cache, pend):
    s, q0, qd0 = pend
    c = fast.compile_system(s, backend="c")
    Q0 = np.array([q0] * 5)
    Q0[:, 0] += np.linspace(0.0, 0.02, 5)  # off the circle: the UK solve pulls them back, all still finish
    b = c.rollout_batch(Q0, qd0, t_final=0.3, dt=1e-3)
    assert b.status.tolist() == [0] * 5
    allz = c.rollout_batch(Q0, qd0, t_final=0.3, dt=1e-3, store="all")
    for i in range(5):
        one = c.rollout(Q0[i], qd0, t_final=0.3, dt=1e-3, check_initial=False)  # the batch does not check
        np.testing.assert_array_equal(b.z_final[i], one.z[-1])
        np.testing.assert_array_equal(allz.z[i], one.z)
    # failures keep their code and time per rollout, as in the numba batch
    bad = c.rollout_batch(np.array([q0] * 3), qd0, t_final=300, dt=100)
    assert bad.status.tolist() == [7, 7, 7] and bad.fail_time.tolist() == [100.0] * 3
    assert np.isnan(bad.z_final).all()
    drift = c.rollout_batch(np.array([q0] * 2), qd0, t_final=20, dt=0.1)
    ref = ukdyn.simulate(s, q0, qd0, t_final=20, dt=0.1)
    assert drift.status.tolist() == [8, 8] and drift.fail_time.tolist() == [ref.info["divergence"]["t"]] * 2


def test_printer_flattens_row_tuples_of_a_large_fallback():
    import ast

    f = ast.parse("def f(t):\n    _w1, _w2, = _pinv2(((a, b,), (c, d,),), (e, g,), 1e-12)\n    return 0, _w1, _w2\n").body[0]
    body = "\n".join(cprint._Func(f, "code_tuple", 2).body)
    assert "double K1[4] = {a, b, c, d};" in body and "_ukd_pinv(2, K1, v1, 1e-12, x1);" in body
