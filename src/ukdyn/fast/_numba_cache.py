"""numba's on-disk cache for the generated kernels, kept inside the verified private directory.

numba's cache index (``*.nbi``) and data (``*.nbc``) files are pickles, so
loading one that someone else wrote runs their code.  numba's default locators
may put them in ``$NUMBA_CACHE_DIR``, next to the source or in a user-wide
folder; the generated modules use :func:`njit` instead of ``numba.njit(cache=True)``,
whose cache lives only in ``<cache dir>/__pycache__`` and only while that
folder and its parent pass :func:`ukdyn.fast.cache.check_private_dir`, checked
again before every load.  A function defined anywhere else (e.g. the uncached
in-memory module) is compiled without a disk cache.  A damaged index or data
file is dropped with a :class:`~ukdyn.fast.cache.CacheWarning` and the function
is recompiled.

This relies on numba's ``numba.core.caching`` classes (``InTreeCacheLocator``,
``CompileResultCacheImpl``, ``FunctionCache``) and on the dispatcher's
``_cache`` slot (the one ``enable_caching`` fills).
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path
from typing import Any, Callable

from numba import njit as _numba_njit
from numba.core import caching as _caching

from .cache import CacheWarning, check_private_dir

__all__ = ["njit"]


def _private_reason(py_file: str) -> str | None:
    parent = Path(py_file).parent
    return check_private_dir(parent) or check_private_dir(parent / "__pycache__")


class _PrivateLocator(_caching.InTreeCacheLocator):
    """``<dir of the generated module>/__pycache__``, only when both folders are private."""

    def ensure_cache_path(self) -> None:
        path = self.get_cache_path()
        os.makedirs(path, mode=0o700, exist_ok=True)
        why = _private_reason(self._py_file)
        if why is not None:
            raise PermissionError(why)

    @classmethod
    def from_function(cls, py_func: Callable, py_file: str) -> "_PrivateLocator | None":
        if not os.path.isfile(py_file) or _private_reason(py_file) is not None:
            return None
        return super().from_function(py_func, py_file)


class _PrivateImpl(_caching.CompileResultCacheImpl):
    _locator_classes = [_PrivateLocator]

    def __init__(self, py_func: Callable) -> None:
        super().__init__(py_func)
        # $NUMBA_CACHE_LOCATOR_CLASSES replaces numba's locator list: accept only the private one
        if not isinstance(self.locator, _PrivateLocator):
            raise RuntimeError("numba's cache locator is not ukdyn's private one")


class _PrivateFunctionCache(_caching.FunctionCache):
    _impl_class = _PrivateImpl

    def _drop_index(self) -> None:
        try:
            os.unlink(self._cache_file._index_path)
        except OSError:
            pass

    def load_overload(self, sig: Any, target_context: Any) -> Any:
        why = _private_reason(self._impl.locator._py_file)
        if why is not None:
            warnings.warn(
                f"ukdyn.fast cache: not loading numba's cache of {self._name}: {why}; compiling", CacheWarning, stacklevel=2
            )
            self.disable()
            return None
        try:
            return super().load_overload(sig, target_context)
        except Exception as exc:  # a damaged pickle, a truncated file, an unreadable index
            warnings.warn(
                f"ukdyn.fast cache: numba's cache of {self._name} is damaged ({type(exc).__name__}: {exc}); it is rebuilt",
                CacheWarning,
                stacklevel=2,
            )
            self._drop_index()
            return None

    def save_overload(self, sig: Any, data: Any) -> None:
        if _private_reason(self._impl.locator._py_file) is not None:
            return
        try:
            super().save_overload(sig, data)
        except OSError as exc:
            warnings.warn(f"ukdyn.fast cache: cannot save numba's cache of {self._name} ({exc})", CacheWarning, stacklevel=2)


def njit(**options: Any) -> Callable[[Callable], Any]:
    """``numba.njit(**options)`` with the private disk cache of this module (``cache`` is not accepted)."""
    if "cache" in options:
        raise TypeError("njit: the cache is chosen by the module's location; do not pass cache=")

    def deco(f: Callable) -> Any:
        disp = _numba_njit(**options)(f)
        try:
            cache = _PrivateFunctionCache(disp.py_func)
        except RuntimeError:  # no private location (in-memory module, refused directory): no disk cache
            return disp
        disp._cache = cache
        return disp

    return deco
