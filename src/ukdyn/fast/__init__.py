"""Fast numeric kernels generated from ukdyn's symbolic models.

The closed loop plant + tracking law + reference of a symbolic model is
printed to Python source (one CSE over every expression, unrolled linear
algebra with structural zeros skipped) and compiled with numba; the same
source runs as plain Python when numba is missing.  Kernels are cached on
disk (:func:`cache_dir`), in a private directory whose entries are
authenticated before they run (:mod:`ukdyn.fast.cache`); a directory others can
write is refused with a :class:`CacheWarning`.  A rollout that blows up or whose
holonomic constraints drift ends with error code 7 or 8
(:class:`~ukdyn.errors.DivergenceError`, see :data:`ukdyn.fast.codegen.ERRORS`).

When a C compiler is on the machine, ``compile_system`` (``backend="auto"``, the default)
compiles the single rollout ahead of time with it instead of numba's JIT
(:mod:`ukdyn.fast.cbackend`; the same numbers bit for bit, a cold start in about a second for
the paper's model) and compiles numba's SIMD batch kernel on the first large batch only;
``backend="c"`` runs batches on the scalar C kernel too (no numba at all), ``backend="numba"``
keeps numba for everything.  ``CompiledSystem.timings`` reports the seconds of every phase
(cache key, symbolic spec, code generation, load, C compiler, first-call JIT).

Install the compiled backend with ``pip install 'ukdyn[fast]'``.
"""

from .cache import CacheWarning, cache_dir, clear_cache
from .linalg import UKSolution, uk_solve, uk_solve_sparse
from .system import (
    BackendNotice,
    BatchResult,
    CompiledSystem,
    FastResult,
    available_backends,
    compile_system,
)

__all__ = [
    "BackendNotice",
    "BatchResult",
    "CacheWarning",
    "CompiledSystem",
    "FastResult",
    "UKSolution",
    "available_backends",
    "cache_dir",
    "clear_cache",
    "compile_system",
    "uk_solve",
    "uk_solve_sparse",
]
