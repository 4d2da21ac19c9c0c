"""ukdyn.fast disk cache: reuse, invalidation on model change, parameters as runtime values."""

import numpy as np
import pytest
import sympy as sp

import ukdyn
from ukdyn import fast


def _spring(k_expr=None):
    c = ukdyn.coordinates("x")
    (x,), (xd,) = c.q, c.qd
    k, d = sp.symbols("k d", positive=True)
    f = -k * x - d * xd if k_expr is None else k_expr(x, xd, k, d)
    return ukdyn.MechanicalSystem(coords=c, mass_matrix=sp.Matrix([[1]]), forces=sp.Matrix([f]),
                                  parameters={"k": 4.0, "d": 0.1})


@pytest.fixture()
def tmp_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("UKDYN_CACHE_DIR", str(tmp_path))
    return tmp_path


def test_cache_dir_env(tmp_cache):
    assert fast.cache_dir() == tmp_cache


def test_second_compile_hits_cache(tmp_cache):
    a = fast.compile_system(_spring(), backend="python")
    b = fast.compile_system(_spring(), backend="python")
    assert not a.from_cache and b.from_cache and a.key == b.key
    assert len(list(tmp_cache.glob("k_*_python.py"))) == 1


def test_model_change_invalidates(tmp_cache):
    a = fast.compile_system(_spring(), backend="python")
    b = fast.compile_system(_spring(lambda x, xd, k, d: -k * x**3 - d * xd), backend="python")
    assert a.key != b.key and not b.from_cache
    ra = a.rollout([1.0], [0.0], t_final=1.0, dt=0.01)
    rb = b.rollout([1.0], [0.0], t_final=1.0, dt=0.01)
    ref = ukdyn.simulate(_spring(lambda x, xd, k, d: -k * x**3 - d * xd), [1.0], [0.0], t_final=1.0, dt=0.01)
    np.testing.assert_allclose(rb.z, ref.z, rtol=0, atol=1e-13)
    assert np.abs(ra.z - rb.z).max() > 1e-3


def test_parameter_values_are_runtime(tmp_cache):
    s1 = _spring()
    s2 = s1.with_(parameters={"k": 9.0})
    a = fast.compile_system(s1, backend="python")
    b = fast.compile_system(s2, backend="python")
    # values are not baked into the kernel: same key, but the new defaults are used
    assert a.key == b.key and b.from_cache
    np.testing.assert_allclose(b.default_parameters, [0.1, 9.0])
    rb = b.rollout([1.0], [0.0], t_final=1.0, dt=0.01)
    ref = ukdyn.simulate(s2, [1.0], [0.0], t_final=1.0, dt=0.01)
    np.testing.assert_allclose(rb.z, ref.z, rtol=0, atol=1e-13)


def test_clear_cache(tmp_cache):
    fast.compile_system(_spring(), backend="python")
    assert fast.clear_cache() >= 1
    assert not list(tmp_cache.glob("k_*.py"))
