"""On-disk cache of generated kernels, private to the user and verified before it runs.

Generated modules live in :func:`cache_dir` (``$UKDYN_CACHE_DIR``, else
``$XDG_CACHE_HOME/ukdyn``, else ``~/.cache/ukdyn``) as ``k_<key>_<backend>.py``;
numba keeps its compiled machine code in the ``__pycache__`` folder next to them
(see :mod:`ukdyn.fast._numba_cache`), so a second process pays neither the code
generation nor the LLVM compile.

The key is a SHA-256 of everything the generated text depends on: the srepr of
the model's *input* expressions (M, Q_b, constraints, B_u, the virtual
constraints and the reference), the parameter names, tolerances, the Butcher
tableau, the source of the ukdyn modules that derive the closed forms, and the
numba / Python versions.  Parameter *values* are runtime arguments of the
generated code, so changing them never needs (and never reuses a stale)
compile.

Security
--------
A cached module is code that runs in the user's process, so the cache is
treated as an attack surface:

* The directory is created with mode 0700.  An existing directory (or its
  ``__pycache__``) that is group/world-writable, owned by another user, or a
  symbolic link owned by another user is refused with a :class:`CacheWarning`
  and :func:`~ukdyn.fast.compile_system` takes the uncached path.
* Every file is written to a fresh ``tempfile.mkstemp`` name (``O_EXCL``,
  mode 0600, never a predictable name, never through a symlink) in the private
  directory, then renamed into place with ``os.replace``.  Files are read with
  ``O_NOFOLLOW`` and must be regular files owned by the user.
* Each entry has an index record ``k_<key>_<backend>.idx`` holding the SHA-256
  of the generated source and an HMAC-SHA-256 of (key, backend, SHA-256) keyed
  by a per-user 32-byte secret (``.secret``, mode 0600).  The module text is
  read once, hashed, checked against the authenticated record, and the *same
  bytes* are compiled and run (no second read of the file, no ``.pyc``).
  Regenerating the source instead of trusting the index would cost the
  whole symbolic derivation, several times a verified cached start, which is
  why the index is authenticated rather than recomputed.
* A tampered, truncated, unreadable or unauthenticated entry is removed and
  rebuilt with a :class:`CacheWarning`, never a traceback.
"""

from __future__ import annotations

import hashlib
import hmac
import importlib.util
import json
import os
import secrets
import stat
import sys
import tempfile
import warnings
from pathlib import Path
from types import ModuleType

__all__ = [
    "CacheWarning",
    "cache_dir",
    "clear_cache",
    "private_cache_dir",
    "check_private_dir",
    "source_fingerprint",
    "load_module",
    "write_module",
]

_CORE = (
    "compile.py",
    "constraints.py",
    "inverse.py",
    "model.py",
    "symbolic.py",
    "underactuation.py",
    "planning.py",
    "integrators.py",
    "signals.py",
)
"""Core modules whose change changes the derived closed forms; with every module of ``fast/`` (the
generator, its printers and the backends, ``*.py`` and the C prelude), see :func:`source_fingerprint`."""

_SECRET = ".secret"
_SECRET_BYTES = 32
_NOFOLLOW = getattr(os, "O_NOFOLLOW", 0)


class CacheWarning(UserWarning):
    """The kernel cache was refused or one of its entries was rebuilt (the computation goes on)."""


def _configured_dir() -> Path:
    env = os.environ.get("UKDYN_CACHE_DIR")
    if env:
        return Path(env)
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg) if xdg else Path.home() / ".cache") / "ukdyn"


def _warn(text: str) -> None:
    warnings.warn(f"ukdyn.fast cache: {text}", CacheWarning, stacklevel=4)


def check_private_dir(d: Path) -> str | None:
    """Why ``d`` is not a safe private directory, or None when it is.

    Safe means: a directory owned by the current user and not writable by group
    or others; a symbolic link at ``d`` itself must also belong to the user.
    """
    uid = os.getuid() if hasattr(os, "getuid") else None
    try:
        lst = os.lstat(d)
        st = os.stat(d)
    except OSError as exc:
        return f"cannot inspect {d}: {exc.strerror or exc}"
    if uid is not None and stat.S_ISLNK(lst.st_mode) and lst.st_uid != uid:
        return f"{d} is a symbolic link owned by uid {lst.st_uid}, not by you (uid {uid})"
    if not stat.S_ISDIR(st.st_mode):
        return f"{d} is not a directory"
    if uid is not None and st.st_uid != uid:
        return f"{d} is owned by uid {st.st_uid}, not by you (uid {uid})"
    if st.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
        return f"{d} is writable by group or others (mode {stat.S_IMODE(st.st_mode):o})"
    return None


def _ensure_private(d: Path) -> str | None:
    """Create ``d`` with mode 0700 when missing, then :func:`check_private_dir`."""
    try:
        d.mkdir(mode=0o700, parents=True, exist_ok=True)
    except OSError as exc:
        return f"cannot create {d}: {exc.strerror or exc}"
    return check_private_dir(d)


def cache_dir() -> Path:
    """The kernel cache directory (created on demand with mode 0700).

    It is only used when :func:`check_private_dir` accepts it; see
    :func:`private_cache_dir`.
    """
    d = _configured_dir()
    _ensure_private(d)
    return d


def private_cache_dir(*, warn: bool = True) -> Path | None:
    """The verified private cache directory, or None (with a :class:`CacheWarning`) when it is unsafe."""
    d = _configured_dir()
    why = _ensure_private(d)
    if why is None:
        why = _ensure_private(d / "__pycache__")
    if why is not None:
        if warn:
            _warn(
                f"refusing the kernel cache: {why}. Another user could plant code there; kernels are "
                "compiled without the cache (slower). Use a private directory: "
                "chmod 700 it, or set UKDYN_CACHE_DIR to a directory only you can write"
            )
        return None
    return d


def clear_cache() -> int:
    """Delete every cached kernel, its index record and numba's compiled objects; returns the number of files removed."""
    d = _configured_dir()
    if check_private_dir(d) is not None:
        return 0
    count = 0
    for p in [*d.glob("k_*.py"), *d.glob("k_*.idx"), *d.glob("k_*.so"), *(d / "__pycache__").glob("k_*"), *d.glob(".tmp-*")]:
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
        fast = sorted(p.relative_to(root).as_posix() for p in (root / "fast").rglob("*") if p.suffix in (".py", ".c"))
        h = hashlib.sha256()
        for rel in (*_CORE, *fast):
            p = root / rel
            h.update(rel.encode())
            h.update(p.read_bytes() if p.exists() else b"-")
        h.update(sys.version.encode())
        _FINGERPRINT = h.hexdigest()
    return _FINGERPRINT


# ------------------------------------------------------------------ private files
def _read_private(path: Path, *, max_bytes: int = 64 << 20) -> bytes:
    """Bytes of a regular file owned by the user, opened without following a symlink."""
    fd = os.open(path, os.O_RDONLY | _NOFOLLOW)
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise OSError(f"{path.name} is not a regular file")
        if hasattr(os, "getuid") and st.st_uid != os.getuid():
            raise OSError(f"{path.name} is owned by uid {st.st_uid}")
        if st.st_size > max_bytes:
            raise OSError(f"{path.name} is larger than {max_bytes} bytes")
        chunks = []
        while True:
            b = os.read(fd, 1 << 20)
            if not b:
                break
            chunks.append(b)
        return b"".join(chunks)
    finally:
        os.close(fd)


def _write_private(d: Path, name: str, data: bytes) -> Path:
    """Write ``data`` to a fresh exclusive temporary file in ``d`` and rename it to ``d / name``."""
    fd, tmp = tempfile.mkstemp(dir=d, prefix=".tmp-", suffix=".part")  # O_CREAT | O_EXCL, mode 0600
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, d / name)  # rename(2) replaces a symlink at the name, never follows it
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    return d / name


def _secret(d: Path) -> bytes:
    """The per-user HMAC key in ``d`` (created once, mode 0600)."""
    path = d / _SECRET
    try:
        key = _read_private(path)
        st = os.lstat(path)
        if len(key) == _SECRET_BYTES and not st.st_mode & 0o077:
            return key
        _warn(f"the cache secret {path} is damaged or not private; replacing it (every entry is rebuilt)")
    except FileNotFoundError:
        pass
    except OSError as exc:
        _warn(f"the cache secret {path} is unreadable ({exc}); replacing it (every entry is rebuilt)")
    fd, tmp = tempfile.mkstemp(dir=d, prefix=".tmp-", suffix=".part")
    key = secrets.token_bytes(_SECRET_BYTES)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(key)
            f.flush()
            os.fsync(f.fileno())
        try:
            os.link(tmp, path)  # atomic and exclusive: two processes agree on one secret
        except FileExistsError:
            try:
                other = _read_private(path)
            except OSError:
                other = b""
            if len(other) == _SECRET_BYTES:
                return other
            os.replace(tmp, path)
            tmp = ""
    finally:
        if tmp:
            try:
                os.unlink(tmp)
            except OSError:
                pass
    return key


def _names(key: str, backend: str) -> tuple[str, str]:
    return f"k_{key}_{backend}.py", f"k_{key}_{backend}.idx"


def _tag(secret: bytes, key: str, backend: str, digest: str) -> str:
    return hmac.new(secret, "\x1f".join(("ukdyn.fast", key, backend, digest)).encode(), hashlib.sha256).hexdigest()


def _remove(d: Path, *names: str) -> None:
    for nm in names:
        try:
            os.unlink(d / nm)
        except OSError:
            pass


def load_module(key: str, backend: str) -> ModuleType | None:
    """Import a cached generated module after verifying it, or None when there is no valid entry.

    None also when the cache directory is refused (with a :class:`CacheWarning`), and
    when an entry fails the check (it is removed, with a :class:`CacheWarning`).
    """
    d = private_cache_dir()
    if d is None:
        return None
    mod_name, idx_name = _names(key, backend)
    if not os.path.lexists(d / mod_name) and not os.path.lexists(d / idx_name):
        return None
    try:
        data = _read_private(d / mod_name)
        record = json.loads(_read_private(d / idx_name).decode("utf-8"))
        if not isinstance(record, dict):
            raise ValueError("the index record is not a mapping")
        digest = hashlib.sha256(data).hexdigest()
        if record.get("key") != key or record.get("backend") != backend:
            raise ValueError("the index record names another entry")
        if not hmac.compare_digest(str(record.get("hmac", "")), _tag(_secret(d), key, backend, str(record.get("sha256", "")))):
            raise ValueError("the index record fails its HMAC (not written by this user's ukdyn)")
        if not hmac.compare_digest(digest, str(record.get("sha256", ""))):
            raise ValueError("the module's SHA-256 differs from the index (modified or truncated)")
        source = data.decode("utf-8")
    except (OSError, ValueError, UnicodeDecodeError) as exc:
        _warn(f"discarding the cached kernel {mod_name}: {exc}; it is rebuilt")
        _remove(d, mod_name, idx_name)
        return None
    try:
        return _import(d / mod_name, source)
    except Exception as exc:  # a verified entry that still fails to load (e.g. numba changed): rebuild it
        _warn(f"the cached kernel {mod_name} failed to load ({type(exc).__name__}: {exc}); it is rebuilt")
        _remove(d, mod_name, idx_name)
        return None


def write_module(key: str, backend: str, source: str) -> ModuleType | None:
    """Write generated source and its authenticated index record atomically, then import it.

    Returns None when the cache directory is refused (the caller runs the source uncached).
    """
    d = private_cache_dir(warn=False)  # load_module has already said why
    if d is None:
        return None
    data = source.encode("utf-8")
    mod_name, idx_name = _names(key, backend)
    digest = hashlib.sha256(data).hexdigest()
    try:
        record = {"key": key, "backend": backend, "sha256": digest, "hmac": _tag(_secret(d), key, backend, digest)}
        _write_private(d, mod_name, data)
        _write_private(d, idx_name, json.dumps(record).encode("utf-8"))
    except OSError as exc:
        _warn(f"cannot write the kernel {mod_name} ({exc}); compiling it without the cache")
        _remove(d, idx_name)
        return None
    return _import(d / mod_name, source)


def _import(path: Path, source: str) -> ModuleType:
    """Run the verified ``source`` as the module of file ``path`` (the file is not read again)."""
    name = f"ukdyn_fast_{path.stem}"
    digest = hashlib.sha256(source.encode("utf-8")).hexdigest()
    old = sys.modules.get(name)
    if old is not None and getattr(old, "_UKDYN_SHA256", None) == digest:
        return old
    spec = importlib.util.spec_from_loader(name, loader=None, origin=str(path))
    assert spec is not None
    mod = importlib.util.module_from_spec(spec)
    mod.__file__ = str(path)
    mod._UKDYN_SHA256 = digest  # type: ignore[attr-defined]
    mod._UKDYN_SOURCE = source  # type: ignore[attr-defined]  # the verified text (another flavour is derived from it)
    sys.modules[name] = mod
    try:
        # ukdyn's own generated code (from SymPy objects, never user text), checked against its index
        exec(compile(source, str(path), "exec"), mod.__dict__)
    except BaseException:
        del sys.modules[name]
        raise
    return mod


def memory_module(key: str, backend: str, src: str) -> ModuleType:
    """The generated module ``src`` run in memory, for when the cache directory is refused.

    Parameters
    ----------
    key, backend : str
        Its cache key and flavour (they name the module).
    src : str
        ukdyn's own code generation from SymPy objects (never user text), the same text that
        the cached path verifies and runs; an in-memory module gets no numba disk cache.

    Returns
    -------
    module
    """
    mod = ModuleType(f"ukdyn_fast_k_{key}_{backend}_nocache")
    exec(compile(src, f"<ukdyn.fast {key}>", "exec"), mod.__dict__)
    mod._UKDYN_SOURCE = src  # type: ignore[attr-defined]
    return mod
