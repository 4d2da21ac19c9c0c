"""Validation of numeric arguments: one place that turns user values into floats.

Every numeric entry point (``udwadia_kalaba``, ``forward_dynamics``,
``simulate``, the rollouts) converts its arguments here, so that bad input
gets a domain error naming the quantity (:class:`~ukdyn.errors.ArgumentError`,
:class:`~ukdyn.errors.ShapeError`, :class:`~ukdyn.errors.NonFiniteError`)
instead of a NumPy or Python builtin error, and text is never read as a
number (``float("1e3")`` parses text; ``dt="0.01"`` is refused).
"""

from __future__ import annotations

import functools
import inspect
import math
from typing import Callable, Mapping, Sequence, SupportsFloat, TypeVar, cast, overload

import numpy as np

from .errors import ArgumentError, NonFiniteError, ShapeError

__all__ = [
    "as_float_array",
    "as_float",
    "as_positive_float",
    "as_tolerance",
    "as_int",
    "time_steps",
    "MAX_STEPS",
    "refuses_text",
    "check_instance",
    "check_callable",
    "as_bool",
    "as_choice",
    "as_groups",
]

T = TypeVar("T")

MAX_STEPS = 10**8
"""Largest number of time steps of one run (a (10^8, 2n) float trajectory is 16n bytes × 10^8)."""


def _kind(value: object) -> str:
    return type(value).__name__


def as_float_array(value: object, what: str, shape: tuple[int | None, ...] | None = None, *, finite: bool = True) -> np.ndarray:
    """A float ndarray from real numbers; text, complex, booleans-as-arrays of objects refused.

    Parameters
    ----------
    value : array_like
    what : str
        Name of the quantity, used in messages (e.g. ``"mass matrix M"``).
    shape : tuple of int or None, optional
        Required shape; ``None`` entries accept any size, ``-1`` is not used.
    finite : bool
        Refuse NaN and inf.

    Raises
    ------
    ArgumentError
        Text, complex numbers or other non-real entries.
    ShapeError
        Ragged nesting or a shape other than ``shape``.
    NonFiniteError
        NaN or inf when ``finite``.
    """
    if type(value) is np.ndarray and value.dtype == np.float64:  # the common case, checked cheaply
        return _checked(value, what, shape, finite)
    if isinstance(value, (str, bytes, bytearray)):
        raise ArgumentError(f"{what} must be numbers, got text {str(value)[:60]!r}")
    try:
        a = np.asarray(value)
    except ValueError as exc:  # ragged nesting
        raise ShapeError(f"{what} is not a rectangular array of numbers: {exc}") from None
    kind = a.dtype.kind
    if kind in "USa":
        raise ArgumentError(f"{what} must be numbers, got text (dtype {a.dtype}): {str(a.tolist())[:80]}")
    if kind == "c":
        raise ArgumentError(f"{what} must be real, got complex numbers (dtype {a.dtype})")
    if kind == "O":
        for idx in np.ndindex(a.shape):
            x = a[idx]
            if isinstance(x, (str, bytes, bytearray)):
                raise ArgumentError(f"{what}[{', '.join(map(str, idx))}] is text {str(x)[:60]!r}; numbers expected")
            if isinstance(x, (complex, np.complexfloating)):
                raise ArgumentError(f"{what}[{', '.join(map(str, idx))}] is complex ({x}); real numbers expected")
            if not isinstance(x, (int, float, np.integer, np.floating, np.bool_, bool)):
                raise ArgumentError(f"{what}[{', '.join(map(str, idx))}] is a {_kind(x)}, not a real number")
        try:
            a = a.astype(float)
        except (TypeError, ValueError) as exc:
            raise ArgumentError(f"{what} must be real numbers: {exc}") from None
    elif kind not in "biuf":
        raise ArgumentError(f"{what} must be real numbers, got dtype {a.dtype}")
    return _checked(a.astype(float, copy=False), what, shape, finite)


def _checked(a: np.ndarray, what: str, shape: tuple[int | None, ...] | None, finite: bool) -> np.ndarray:
    if shape is not None:
        if a.ndim != len(shape) or any(s is not None and s != d for s, d in zip(shape, a.shape)):
            want = "(" + ", ".join("any" if s is None else str(s) for s in shape) + ("," if len(shape) == 1 else "") + ")"
            raise ShapeError(f"{what} must have shape {want}, got {a.shape}")
    if finite and not np.all(np.isfinite(a)):
        bad = np.argwhere(~np.isfinite(a))[:5].tolist()
        raise NonFiniteError(f"{what} contains NaN or inf at index/indices {bad}")
    return a


def as_float(
    value: object,
    what: str,
    *,
    low: float | None = None,
    high: float | None = None,
    low_open: bool = False,
    high_open: bool = False,
    finite: bool = True,
) -> float:
    """A real scalar (int, float or NumPy real; not bool, not text) within optional bounds.

    Raises
    ------
    ArgumentError
        Wrong type, non-finite (when ``finite``) or outside [low, high] (open ends as asked).
    """
    if type(value) is float:
        v = value
    elif isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        if isinstance(value, np.ndarray) and value.ndim == 0 and value.dtype.kind in "iuf":
            value = value.item()
        else:
            shown = f"text {str(value)[:60]!r}" if isinstance(value, (str, bytes)) else f"{_kind(value)} {value!r:.60}"
            raise ArgumentError(f"{what} must be a real number, got {shown}")
    v = float(cast(SupportsFloat, value))  # a real number or a 0-d real array's item, checked above
    if math.isnan(v) or (finite and not math.isfinite(v)):
        raise ArgumentError(f"{what} must be finite, got {v}")
    if low is not None and (v < low or (low_open and v == low)):
        bound = "positive (> 0)" if (low == 0 and low_open) else f"{'>' if low_open else '>='} {low:g}"
        raise ArgumentError(f"{what} must be {bound}, got {v:g}")
    if high is not None and (v > high or (high_open and v == high)):
        raise ArgumentError(f"{what} must be {'<' if high_open else '<='} {high:g}, got {v:g}")
    return v


def as_positive_float(value: object, what: str) -> float:
    """A finite real number > 0."""
    return as_float(value, what, low=0.0, low_open=True)


@overload
def as_tolerance(value: object, what: str, *, default: float) -> float: ...
@overload
def as_tolerance(value: object, what: str, *, default: None = None) -> float | None: ...
def as_tolerance(value: object, what: str, *, default: float | None = None) -> float | None:
    """A relative tolerance in [0, 1) (``None`` gives ``default``)."""
    if value is None:
        return default
    return as_float(value, what, low=0.0, high=1.0, high_open=True)


def as_int(value: object, what: str, *, low: int | None = None) -> int:
    """An integer (Python or NumPy; not bool, not a float) >= ``low``."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise ArgumentError(f"{what} must be an integer, got {_kind(value)} {value!r:.60}")
    v = int(value)
    if low is not None and v < low:
        raise ArgumentError(f"{what} must be >= {low}, got {v}")
    return v


def time_steps(t_final: object, dt: object, *, t0: object = 0.0, max_steps: int = MAX_STEPS) -> int:
    """Number of steps N = (T - t0)/Δt of a fixed grid (Eq. (93)), checked before anything is allocated.

    Raises
    ------
    ArgumentError
        Text or non-real values, Δt <= 0, NaN or inf, T <= t0, T - t0 not an
        integer multiple of Δt, or more than ``max_steps`` steps.
    """
    dt = as_float(dt, "time step dt", low=0.0, low_open=True)
    t0 = as_float(t0, "initial time t0")
    t_final = as_float(t_final, "final time T (t_final)")
    span = t_final - t0
    if not (math.isfinite(span) and span > 0):
        raise ArgumentError(f"final time T must be finite and greater than t0 = {t0}, got {t_final}")
    ratio = span / dt
    if not math.isfinite(ratio) or ratio > max_steps + 0.5:
        raise ArgumentError(
            f"(T - t0)/dt = {ratio:.3g} steps is more than the limit of {max_steps:.0e}; "
            "use a larger dt or a shorter T (the trajectory is stored at every step)"
        )
    n = round(ratio)
    if n < 1 or abs(n * dt - span) > 1e-9 * max(1.0, span):
        raise ArgumentError(f"T - t0 = {span} is not an integer multiple of dt = {dt}; choose dt = T/N")
    return int(n)


# ---------------------------------------------------------------------------- arguments of entry points


def refuses_text(*, text: tuple[str, ...] = (), keyed: tuple[str, ...] = ()) -> Callable[[T], T]:
    """Decorator for public entry points: no argument may contain text, except the named ones.

    Every argument is checked with :func:`ukdyn.expressions.refuse_text`
    (text anywhere inside lists, tuples, dicts, arrays) before the function
    runs, so a string can never travel from a public call to SymPy's
    ``sympify`` (which evaluates it with ``eval``) or be read as a number.
    Applied to a class, it wraps ``__init__``.

    Parameters
    ----------
    text : tuple of str
        Parameters that legitimately take text (names, labels, paths, choices
        such as ``method="rk4"``); the function validates them itself.
    keyed : tuple of str
        Mapping parameters keyed by names (``parameters={"m": 1.0}``): keys may
        be text, values may not.
    """
    from .expressions import refuse_text

    def wrap(fn: Callable) -> Callable:
        sig = inspect.signature(fn)
        owner = fn.__qualname__.removesuffix(".__init__").removesuffix(".__post_init__")

        @functools.wraps(fn)
        def checked(*args: object, **kwargs: object) -> object:
            try:
                bound = sig.bind(*args, **kwargs)
            except TypeError:
                return fn(*args, **kwargs)  # the function's own message for a wrong call
            for name, value in bound.arguments.items():
                if name != "self" and name not in text:
                    refuse_text(value, f"{owner}: argument {name}", keys=name not in keyed)
            return fn(*args, **kwargs)

        return checked

    def deco(obj: T) -> T:
        if isinstance(obj, type):
            obj.__init__ = wrap(obj.__init__)  # type: ignore[misc]
            return obj
        return cast(T, wrap(cast(Callable, obj)))

    return deco


def check_instance(value: object, cls: type | tuple[type, ...], what: str) -> None:
    """Raise :class:`ArgumentError` unless ``isinstance(value, cls)``."""
    if not isinstance(value, cls):
        names = " or ".join(c.__name__ for c in (cls if isinstance(cls, tuple) else (cls,)))
        raise ArgumentError(f"{what} must be a {names}, got {_kind(value)}")


def check_callable(value: object, what: str, *, optional: bool = False) -> None:
    """Raise :class:`ArgumentError` unless ``value`` is callable (or None when optional)."""
    if value is None and optional:
        return
    if not callable(value):
        raise ArgumentError(f"{what} must be callable, got {_kind(value)}")


def as_bool(value: object, what: str) -> bool:
    """A real ``bool`` (or NumPy bool); text such as ``"False"`` is refused, not read as True."""
    if not isinstance(value, (bool, np.bool_)):
        raise ArgumentError(f"{what} must be True or False, got {_kind(value)} {value!r:.60}")
    return bool(value)


def as_choice(value: object, what: str, choices: Sequence[str]) -> str:
    """One of ``choices`` (exact text)."""
    if not isinstance(value, str) or value not in choices:
        raise ArgumentError(f"{what} must be one of {list(choices)}, got {value!r:.60}")
    return value


def as_groups(value: object, what: str) -> tuple[tuple[str, int], ...]:
    """Constraint row groups: a mapping or sequence of (name, number of rows >= 0)."""
    if isinstance(value, Mapping):
        items = list(value.items())
    elif isinstance(value, (list, tuple)):
        items = list(value)
    else:
        raise ArgumentError(f"{what} must be a mapping or a sequence of (name, rows) pairs, got {_kind(value)}")
    out = []
    for i, item in enumerate(items):
        if not (isinstance(item, (list, tuple)) and len(item) == 2 and isinstance(item[0], str)):
            raise ArgumentError(f"{what}[{i}] must be a (name, rows) pair, got {item!r:.60}")
        rows = item[1] if type(item[1]) is int and item[1] >= 0 else as_int(item[1], f"{what}[{i}] rows", low=0)
        out.append((item[0], rows))
    return tuple(out)
