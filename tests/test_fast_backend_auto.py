"""backend="auto": the C rollout when a C compiler is present (numba's SIMD kernel for batches,
loaded on first use), numba without one; the same numbers whichever backend it picks."""

import warnings

import numpy as np
import pytest
import sympy as sp

import ukdyn
from ukdyn import fast
from ukdyn.fast import cbackend
from ukdyn.fast import system as fsys
from ukdyn.systems.pendulum import simple_pendulum, simple_pendulum_state

needs_cc = pytest.mark.skipif(cbackend.c_compiler() is None, reason="no C compiler")


@pytest.fixture()
def cache(tmp_path, monkeypatch):
    d = tmp_path / "cache"
    monkeypatch.setenv("UKDYN_CACHE_DIR", str(d))
    return d


@pytest.fixture(scope="module")
def duffing():
    # x'' = -k x - c x^3 with k, c run-time parameters (an integer power and two parameters)
    co = ukdyn.coordinates("x")
    (x,) = co.q
    k, c = sp.symbols("k c", positive=True)
    return ukdyn.MechanicalSystem(coords=co, mass_matrix=sp.Matrix([[1]]), forces=sp.Matrix([-k * x - c * x**3]),
                                  parameters={"k": 1.0, "c": 0.3})


@pytest.fixture(scope="module")
def pend():
    s = simple_pendulum()
    q0, qd0 = simple_pendulum_state(s, 1.0, 0.0)
    return s, q0, qd0


def _same(a, b):
    # numba's integer powers (square-and-multiply, mirrored in C) may differ from Python's pow by 1 ulp
    if "numba" in fast.available_backends():
        np.testing.assert_array_equal(a, b)
    else:
        np.testing.assert_allclose(a, b, rtol=1e-14, atol=1e-15)


REF = "numba" if "numba" in fast.available_backends() else "python"


def _quiet(system, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # neither a BackendNotice nor a CacheWarning
        return fast.compile_system(system, **kw)


def test_auto_with_compiler_is_c_and_numbers_equal_numba(cache, pend, monkeypatch):
    s, q0, qd0 = pend
    auto = _quiet(s)
    if cbackend.c_compiler() is None:
        assert auto.backend in ("numba", "python")
        return
    assert auto.backend == "c" and auto.timings["cc"] > 0.0
    assert auto.source_path.endswith("_python.py")  # the module text is loaded without numba
    assert (cache / f"k_{auto.key}_c.so").exists()
    ref = _quiet(s, backend=REF)
    a = auto.rollout(q0, qd0, t_final=0.5, dt=1e-3)
    _same(a.z, ref.rollout(q0, qd0, t_final=0.5, dt=1e-3).z)
    # the numba flavour of the module is built only for a large batch (or rhs), not for the single rollout
    assert "load_numba" not in auto.timings
    Q0 = np.array([q0] * 3)
    Q0[:, 0] += np.linspace(0.0, 0.02, 3)
    small = auto.rollout_batch(Q0, qd0, t_final=0.3, dt=1e-3)  # 900 steps < C_BATCH_STEPS: the C threads
    assert "load_numba" not in auto.timings
    monkeypatch.setattr(fsys, "C_BATCH_STEPS", 900)
    b = auto.rollout_batch(Q0, qd0, t_final=0.3, dt=1e-3)  # numba's SIMD kernel (when numba is there)
    assert b.status.tolist() == [0] * 3
    if "numba" in fast.available_backends():
        assert "load_numba" in auto.timings and (cache / f"k_{auto.key}_numba.py").exists()
    np.testing.assert_array_equal(small.z_final, b.z_final)
    for i in range(3):
        np.testing.assert_array_equal(b.z_final[i], auto.rollout(Q0[i], qd0, t_final=0.3, dt=1e-3,
                                                                 check_initial=False).z[-1])
    zd, u = auto.rhs(0.0, np.concatenate([q0, qd0]))
    zr, ur = ref.rhs(0.0, np.concatenate([q0, qd0]))
    _same(zd, zr)
    # a second compile: the verified module and library from the cache, no compiler run
    again = _quiet(s)
    assert again.backend == "c" and again.from_cache and again.timings["cc"] == 0.0
    np.testing.assert_array_equal(again.rollout(q0, qd0, t_final=0.5, dt=1e-3).z, a.z)


def test_auto_without_compiler_is_numba_same_numbers(cache, duffing, monkeypatch):
    monkeypatch.setattr(cbackend, "c_compiler", lambda: None)  # as on a machine without cc/gcc
    monkeypatch.setattr(fsys, "_NOTICED", {"numba"})  # the no-numba notice is not under test here
    cs = _quiet(duffing)
    assert cs.backend == ("numba" if "numba" in fast.available_backends() else "python")
    assert "cc" not in cs.timings and not list(cache.glob("k_*_c.so"))
    ref = _quiet(duffing, backend=REF)
    p = {"k": 2.0, "c": 0.7}
    _same(cs.rollout([1.2], [0.0], t_final=2.0, dt=1e-2, params=p).z,
          ref.rollout([1.2], [0.0], t_final=2.0, dt=1e-2, params=p).z)


@needs_cc
def test_auto_same_numbers_with_and_without_compiler(cache, duffing, monkeypatch):
    p = {"k": 2.0, "c": 0.7}
    with_cc = _quiet(duffing)
    a = with_cc.rollout([1.2], [0.0], t_final=2.0, dt=1e-2, params=p)
    monkeypatch.setattr(fsys, "C_BATCH_STEPS", 1)  # the SIMD kernel, as for a large batch
    ab = with_cc.rollout_batch(np.array([[1.2], [0.4]]), [0.0], t_final=2.0, dt=1e-2, params=p)
    monkeypatch.setattr(fsys, "C_BATCH_STEPS", 10**9)
    np.testing.assert_array_equal(ab.z_final, with_cc.rollout_batch(np.array([[1.2], [0.4]]), [0.0], t_final=2.0,
                                                                    dt=1e-2, params=p).z_final)
    monkeypatch.setattr(cbackend, "c_compiler", lambda: None)
    without = _quiet(duffing)
    assert with_cc.backend == "c" and without.backend != "c"
    b = without.rollout([1.2], [0.0], t_final=2.0, dt=1e-2, params=p)
    bb = without.rollout_batch(np.array([[1.2], [0.4]]), [0.0], t_final=2.0, dt=1e-2, params=p)
    _same(a.z, b.z)
    _same(ab.z_final, bb.z_final)
    # against the analytic energy of x'' = -k x - c x^3: E = x'^2/2 + k x^2/2 + c x^4/4 (RK4, dt = 0.01)
    x, v = a.q[:, 0], a.qd[:, 0]
    energy = 0.5 * v**2 + 0.5 * 2.0 * x**2 + 0.25 * 0.7 * x**4
    assert np.max(np.abs(energy - energy[0])) < 1e-6 * energy[0]


@needs_cc
def test_auto_without_cache_is_numba_quietly(pend):
    cs = _quiet(pend[0], cache=False)
    assert cs.backend == ("numba" if "numba" in fast.available_backends() else "python")


@needs_cc
def test_auto_falls_back_quietly_when_the_printer_refuses(cache, pend, monkeypatch):
    s, q0, qd0 = pend

    def refuse(spec, src):
        raise ValueError("construct unknown to the C printer")

    monkeypatch.setattr(cbackend, "c_source", refuse)
    cs = _quiet(s)
    assert cs.backend == ("numba" if "numba" in fast.available_backends() else "python")
    ref = _quiet(s, backend=REF)
    np.testing.assert_array_equal(cs.rollout(q0, qd0, t_final=0.2, dt=1e-3).z,
                                  ref.rollout(q0, qd0, t_final=0.2, dt=1e-3).z)


@needs_cc
def test_explicit_c_keeps_the_c_batch(cache, pend):
    s, q0, qd0 = pend
    cs = _quiet(s, backend="c")
    cs.rollout_batch(np.array([q0] * 2), qd0, t_final=0.1, dt=1e-3)
    assert "load_numba" not in cs.timings  # the scalar C kernel on threads, no numba compile
