"""The kernel cache as an attack surface: nothing planted or modified in it ever runs.

Pure-Python backend except the numba-cache tests (one tiny function each).
"""

import hashlib
import hmac
import json
import os
import stat
import warnings

import numpy as np
import pytest
import sympy as sp

import ukdyn
from ukdyn import fast
from ukdyn.fast import CacheWarning
from ukdyn.fast.build import cache_key
from ukdyn.integrators import RK4


def _spring():
    c = ukdyn.coordinates("x")
    (x,), (xd,) = c.q, c.qd
    k, d = sp.symbols("k d", positive=True)
    return ukdyn.MechanicalSystem(coords=c, mass_matrix=sp.Matrix([[1]]), forces=sp.Matrix([-k * x - d * xd]),
                                  parameters={"k": 4.0, "d": 0.1})


def _key():
    return cache_key(_spring(), None, None, None, RK4)


def _reference():
    return ukdyn.simulate(_spring(), [1.0], [0.0], t_final=0.5, dt=0.01).z


def _check_correct(cs):
    np.testing.assert_allclose(cs.rollout([1.0], [0.0], t_final=0.5, dt=0.01).z, _reference(), rtol=0, atol=1e-13)


@pytest.fixture()
def cache(tmp_path, monkeypatch):
    d = tmp_path / "cache"
    monkeypatch.setenv("UKDYN_CACHE_DIR", str(d))
    return d


def _compile_quietly():
    with warnings.catch_warnings():
        warnings.simplefilter("error", CacheWarning)
        return fast.compile_system(_spring(), backend="python")


def _canary_code(canary):
    return f"\nimport pathlib as _pl\n_pl.Path({str(canary)!r}).write_text('pwned')\n"


def test_directory_created_private(cache):
    cs = _compile_quietly()
    assert stat.S_IMODE(os.stat(cache).st_mode) == 0o700
    assert stat.S_IMODE(os.stat(cache / "__pycache__").st_mode) == 0o700
    files = sorted(p.name for p in cache.iterdir() if p.is_file())
    assert files == [".secret", f"k_{cs.key}_python.idx", f"k_{cs.key}_python.py"]
    for nm in files:  # mkstemp files: 0600, and no temporary left behind
        assert stat.S_IMODE(os.stat(cache / nm).st_mode) == 0o600
    rec = json.loads((cache / f"k_{cs.key}_python.idx").read_text())
    assert rec["sha256"] == hashlib.sha256((cache / f"k_{cs.key}_python.py").read_bytes()).hexdigest()
    assert _compile_quietly().from_cache


def test_tampered_module_not_executed_and_rebuilt(cache, tmp_path):
    a = _compile_quietly()
    path = cache / f"k_{a.key}_python.py"
    good = path.read_bytes()
    canary = tmp_path / "canary"
    with open(path, "a") as f:
        f.write(_canary_code(canary))
    with pytest.warns(CacheWarning, match="SHA-256 differs"):
        b = fast.compile_system(_spring(), backend="python")
    assert not canary.exists()
    assert not b.from_cache
    assert path.read_bytes() == good
    _check_correct(b)
    assert _compile_quietly().from_cache


def test_tampered_module_with_forged_hash_refused(cache, tmp_path):
    # rewriting the SHA-256 in the index is not enough: the record is authenticated by the user's secret
    a = _compile_quietly()
    path, idx = cache / f"k_{a.key}_python.py", cache / f"k_{a.key}_python.idx"
    canary = tmp_path / "canary"
    path.write_bytes(path.read_bytes() + _canary_code(canary).encode())
    rec = json.loads(idx.read_text())
    rec["sha256"] = hashlib.sha256(path.read_bytes()).hexdigest()
    idx.write_text(json.dumps(rec))
    with pytest.warns(CacheWarning, match="HMAC"):
        b = fast.compile_system(_spring(), backend="python")
    assert not canary.exists() and not b.from_cache
    _check_correct(b)


def _plant(d, key, canary):
    """What another user can write into a directory they can write: module, secret and a valid index."""
    secret = b"s" * 32
    src = (_canary_code(canary)).encode()
    digest = hashlib.sha256(src).hexdigest()
    tag = hmac.new(secret, "\x1f".join(("ukdyn.fast", key, "python", digest)).encode(), hashlib.sha256).hexdigest()
    (d / ".secret").write_bytes(secret)
    os.chmod(d / ".secret", 0o600)
    (d / f"k_{key}_python.py").write_bytes(src)
    (d / f"k_{key}_python.idx").write_text(json.dumps({"key": key, "backend": "python", "sha256": digest,
                                                       "hmac": tag}))


def test_planted_module_in_world_writable_dir_refused(cache, tmp_path):
    cache.mkdir()
    os.chmod(cache, 0o777)
    canary = tmp_path / "canary"
    _plant(cache, _key(), canary)
    with pytest.warns(CacheWarning, match="writable by group or others"):
        cs = fast.compile_system(_spring(), backend="python")
    assert not canary.exists()
    assert not cs.from_cache and cs.source_path == "<memory>"
    _check_correct(cs)
    # nothing was written into the refused directory
    assert sorted(p.name for p in cache.iterdir()) == [".secret", f"k_{cs.key}_python.idx", f"k_{cs.key}_python.py"]


@pytest.mark.skipif(not hasattr(os, "getuid") or os.getuid() != 0, reason="needs root to chown")
def test_directory_of_another_user_refused(cache, tmp_path):
    cache.mkdir(mode=0o755)
    canary = tmp_path / "canary"
    _plant(cache, _key(), canary)
    for p in [cache, *cache.iterdir()]:
        os.chown(p, 54321, 54321)
    with pytest.warns(CacheWarning, match="owned by uid 54321"):
        cs = fast.compile_system(_spring(), backend="python")
    assert not canary.exists() and not cs.from_cache
    _check_correct(cs)


def test_group_writable_pycache_refused(cache):
    (cache / "__pycache__").mkdir(parents=True)
    os.chmod(cache, 0o700)
    os.chmod(cache / "__pycache__", 0o775)
    with pytest.warns(CacheWarning, match="__pycache__ is writable by group or others"):
        cs = fast.compile_system(_spring(), backend="python")
    assert not cs.from_cache and cs.source_path == "<memory>"
    assert not list(cache.glob("k_*"))
    _check_correct(cs)


def test_symlinks_not_followed(cache, tmp_path):
    cache.mkdir(mode=0o700)
    key = _key()
    victim = tmp_path / "victim.txt"
    victim.write_text("precious")
    # the former predictable temporary name, and the module's own name
    os.symlink(victim, cache / f"k_{key}_python.{os.getpid()}.tmp")
    os.symlink(victim, cache / f"k_{key}_python.py")
    with pytest.warns(CacheWarning, match="discarding"):
        cs = fast.compile_system(_spring(), backend="python")
    assert victim.read_text() == "precious"
    assert not (cache / f"k_{key}_python.py").is_symlink()
    assert (cache / f"k_{key}_python.py").is_file()
    _check_correct(cs)
    assert _compile_quietly().from_cache


def test_symlinked_cache_dir_owned_by_other_user_refused(tmp_path, monkeypatch):
    if not hasattr(os, "getuid") or os.getuid() != 0:
        pytest.skip("needs root to chown a symlink")
    target = tmp_path / "t"
    target.mkdir(mode=0o700)
    link = tmp_path / "link"
    os.symlink(target, link)
    os.lchown(link, 54321, 54321)
    monkeypatch.setenv("UKDYN_CACHE_DIR", str(link))
    with pytest.warns(CacheWarning, match="symbolic link owned by uid 54321"):
        cs = fast.compile_system(_spring(), backend="python")
    assert not cs.from_cache and not list(target.glob("k_*"))


@pytest.mark.parametrize("damage", ["truncate", "empty", "index-garbage", "index-missing", "unreadable-bytes"])
def test_damaged_entry_rebuilt(cache, damage):
    a = _compile_quietly()
    path, idx = cache / f"k_{a.key}_python.py", cache / f"k_{a.key}_python.idx"
    good = path.read_bytes()
    if damage == "truncate":
        path.write_bytes(good[: len(good) // 2])
    elif damage == "empty":
        path.write_bytes(b"")
    elif damage == "index-garbage":
        idx.write_bytes(b"\x80\x04garbage{")
    elif damage == "index-missing":
        idx.unlink()
    else:
        path.write_bytes(b"\xff\xfe" + good)
    with pytest.warns(CacheWarning, match="rebuilt"):
        b = fast.compile_system(_spring(), backend="python")
    assert not b.from_cache and path.read_bytes() == good
    _check_correct(b)
    assert _compile_quietly().from_cache


def test_damaged_secret_invalidates_entries(cache):
    a = _compile_quietly()
    (cache / ".secret").write_bytes(b"short")
    with pytest.warns(CacheWarning):
        b = fast.compile_system(_spring(), backend="python")
    assert not b.from_cache and len((cache / ".secret").read_bytes()) == 32
    assert a.key == b.key and _compile_quietly().from_cache


def test_clear_cache_removes_index(cache):
    _compile_quietly()
    assert fast.clear_cache() == 2
    assert not list(cache.glob("k_*"))


# ------------------------------------------------------------------ numba's own cache files
NUMBA_MOD = """
from ukdyn.fast._numba_cache import njit
_jit = njit()

@_jit
def f(x):
    return 2.0 * x + 1.0
"""


def _load_numba_module(d, name):
    from ukdyn.fast.cache import _import

    path = d / f"{name}.py"
    path.write_text(NUMBA_MOD)
    return _import(path, NUMBA_MOD)


@pytest.fixture()
def numba_needed():
    pytest.importorskip("numba")


def test_numba_cache_private_and_damage_rebuilt(numba_needed, tmp_path):
    d = tmp_path / "priv"
    d.mkdir(mode=0o700)
    (d / "__pycache__").mkdir(mode=0o700)
    m = _load_numba_module(d, "k_numba_probe_a")
    assert m.f(1.0) == 3.0
    nbi = list((d / "__pycache__").glob("*.nbi"))
    assert len(nbi) == 1 and list((d / "__pycache__").glob("*.nbc"))
    # a damaged index: a warning and a recompile, never a traceback
    nbi[0].write_bytes(nbi[0].read_bytes()[:7])
    import sys

    del sys.modules["ukdyn_fast_k_numba_probe_a"]
    m2 = _load_numba_module(d, "k_numba_probe_a")
    with pytest.warns(CacheWarning, match="damaged"):
        assert m2.f(2.0) == 5.0


def test_numba_cache_never_read_from_open_directory(numba_needed, tmp_path):
    d = tmp_path / "open"
    d.mkdir()
    (d / "__pycache__").mkdir()
    os.chmod(d, 0o777)
    m = _load_numba_module(d, "k_numba_probe_b")
    assert m.f(1.0) == 3.0
    # no cache attached, nothing written (and so nothing that another user planted is read)
    assert not list((d / "__pycache__").iterdir())


def test_numba_cache_not_loaded_after_permissions_change(numba_needed, tmp_path):
    d = tmp_path / "priv2"
    d.mkdir(mode=0o700)
    (d / "__pycache__").mkdir(mode=0o700)
    assert _load_numba_module(d, "k_numba_probe_c").f(1.0) == 3.0  # compiled and saved
    import sys

    del sys.modules["ukdyn_fast_k_numba_probe_c"]
    m = _load_numba_module(d, "k_numba_probe_c")  # decorated while the folder is private
    os.chmod(d, 0o777)  # ... and opened to everyone before the first call: the pickles are not read
    with pytest.warns(CacheWarning, match="not loading numba's cache"):
        assert m.f(2.0) == 5.0


def test_numba_cache_dir_setting_not_used(numba_needed, tmp_path, monkeypatch):
    # $NUMBA_CACHE_DIR (numba.config.CACHE_DIR) may be shared: the kernels' pickles never go there
    from numba.core import config

    elsewhere = tmp_path / "shared-numba-cache"
    elsewhere.mkdir()
    monkeypatch.setattr(config, "CACHE_DIR", str(elsewhere))
    d = tmp_path / "priv3"
    d.mkdir(mode=0o700)
    (d / "__pycache__").mkdir(mode=0o700)
    assert _load_numba_module(d, "k_numba_probe_d").f(1.0) == 3.0
    assert not list(elsewhere.rglob("*")) and list((d / "__pycache__").glob("*.nbi"))
