"""On-disk cache of generated kernels.

Generated modules live in :func:`cache_dir` (``$UKDYN_CACHE_DIR``, else
``$XDG_CACHE_HOME/ukdyn``, else ``~/.cache/ukdyn``) as ``k_<key>_<backend>.py``;
numba keeps its compiled machine code next to them (``cache=True``), so a
second process pays neither the code generation nor the LLVM compile.

The key is a SHA-256 of everything the generated text depends on: the srepr of
the model's *input* expressions (M, Q_b, constraints, B_u, the virtual
constraints and the reference), the parameter names, tolerances, the Butcher
tableau, the source of the ukdyn modules that derive the closed forms, and the
numba / Python versions.  Parameter *values* are runtime arguments of the
generated code, so changing them never needs (and never reuses a stale)
compile.
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import sys
from pathlib import Path
from types import ModuleType

__all__ = ["cache_dir", "clear_cache", "source_fingerprint", "load_module", "write_module"]

_CORE = ("compile.py", "constraints.py", "inverse.py", "model.py", "symbolic.py", "underactuation.py",
         "planning.py", "integrators.py", "fast/codegen.py", "fast/_emit.py", "fast/build.py")


def cache_dir() -> Path:
    """The kernel cache directory (created on demand)."""
    env = os.environ.get("UKDYN_CACHE_DIR")
    if env:
        d = Path(env)
    else:
        xdg = os.environ.get("XDG_CACHE_HOME")
        d = (Path(xdg) if xdg else Path.home() / ".cache") / "ukdyn"
    d.mkdir(parents=True, exist_ok=True)
    return d


def clear_cache() -> int:
    """Delete every cached kernel (and numba's compiled objects); returns the number of files removed."""
    d = cache_dir()
    count = 0
    for p in list(d.glob("k_*.py")) + list((d / "__pycache__").glob("k_*")):
        try:
            p.unlink()
            count += 1
        except OSError:
            pass
    return count


_FINGERPRINT: str | None = None


def source_fingerprint() -> str:
    """Hash of the ukdyn sources whose change changes the derived closed forms."""
    global _FINGERPRINT
    if _FINGERPRINT is None:
        root = Path(__file__).resolve().parent.parent
        h = hashlib.sha256()
        for rel in _CORE:
            p = root / rel
            h.update(rel.encode())
            h.update(p.read_bytes() if p.exists() else b"-")
        h.update(sys.version.encode())
        _FINGERPRINT = h.hexdigest()
    return _FINGERPRINT


def _path(key: str, backend: str) -> Path:
    return cache_dir() / f"k_{key}_{backend}.py"


def load_module(key: str, backend: str) -> ModuleType | None:
    """Import a cached generated module, or None when it is not cached."""
    path = _path(key, backend)
    if not path.exists():
        return None
    return _import(path)


def write_module(key: str, backend: str, source: str) -> ModuleType:
    """Write generated source atomically and import it."""
    path = _path(key, backend)
    tmp = path.with_suffix(f".{os.getpid()}.tmp")
    tmp.write_text(source, encoding="utf-8")
    os.replace(tmp, path)
    return _import(path)


def _import(path: Path) -> ModuleType:
    name = f"ukdyn_fast_{path.stem}"
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, path)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    try:
        spec.loader.exec_module(mod)
    except BaseException:
        del sys.modules[name]
        raise
    return mod
