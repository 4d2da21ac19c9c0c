"""Generalized coordinates q, velocities q' and accelerations q'' as SymPy symbols."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import sympy as sp

from .errors import ModelError
from .validation import refuses_text

__all__ = ["Coordinates", "coordinates"]


@refuses_text()
@dataclass(frozen=True)
class Coordinates:
    """The symbols of one model: q, q', q'' (each shape (n,)) and time t.

    Attributes
    ----------
    q, qd, qdd : tuple of sympy.Symbol
        Coordinates (Eq. (41) for the unicycle), velocities and accelerations.
    t : sympy.Symbol
        Time.
    """

    q: tuple[sp.Symbol, ...]
    qd: tuple[sp.Symbol, ...]
    qdd: tuple[sp.Symbol, ...]
    t: sp.Symbol

    def __post_init__(self) -> None:
        for nm in ("q", "qd", "qdd"):
            v = getattr(self, nm)
            if not isinstance(v, (tuple, list)) or not all(isinstance(s, sp.Symbol) for s in v):
                raise ModelError(f"Coordinates.{nm} must be a tuple of sympy.Symbol, got {v!r:.60}")
            object.__setattr__(self, nm, tuple(v))
        if not (len(self.q) == len(self.qd) == len(self.qdd)):
            raise ModelError(f"Coordinates: q, qd, qdd have lengths {len(self.q)}, {len(self.qd)}, {len(self.qdd)}")
        if not isinstance(self.t, sp.Symbol):
            raise ModelError(f"Coordinates.t must be a sympy.Symbol, got {type(self.t).__name__}")

    @property
    def n(self) -> int:
        """Number of generalized coordinates."""
        return len(self.q)

    @property
    def names(self) -> tuple[str, ...]:
        """Coordinate names, in order."""
        return tuple(s.name for s in self.q)

    @property
    def q_vec(self) -> sp.Matrix:
        return sp.Matrix(self.q)

    @property
    def qd_vec(self) -> sp.Matrix:
        return sp.Matrix(self.qd)

    @property
    def qdd_vec(self) -> sp.Matrix:
        return sp.Matrix(self.qdd)

    def all_symbols(self) -> set[sp.Symbol]:
        return set(self.q) | set(self.qd) | set(self.qdd) | {self.t}


@refuses_text(text=("names", "time"))
def coordinates(names: str | Sequence[str], *, time: str = "t") -> Coordinates:
    """Create the symbols of n generalized coordinates.

    Parameters
    ----------
    names : str or sequence of str
        Coordinate names, e.g. ``"x y theta"``.  Velocities are named
        ``<name>dot`` and accelerations ``<name>ddot`` (LaTeX: ẋ, ẍ).
    time : str
        Name of the time symbol.

    Returns
    -------
    Coordinates
    """
    if isinstance(names, str):
        names = names.replace(",", " ").split()
    if not isinstance(names, (list, tuple)) or not all(isinstance(n, str) for n in names):
        raise ModelError(f"coordinate names must be text or a sequence of text, got {names!r:.60}")
    names = list(names)
    if not isinstance(time, str) or not time.isidentifier():
        raise ModelError(f"invalid coordinates: time symbol name {time!r:.60} is not an identifier")
    problems = []
    if not names:
        problems.append("at least one coordinate name is needed")
    if len(set(names)) != len(names):
        problems.append(f"coordinate names repeat: {names}")
    for n in names:
        if not n.isidentifier():
            problems.append(f"coordinate name {n!r} is not an identifier")
    if time in names:
        problems.append(f"time symbol {time!r} is also a coordinate name")
    derived = {n + suffix for n in names for suffix in ("dot", "ddot")}
    clash = sorted(set(names) & derived)
    if clash:
        problems.append(
            f"coordinate names {clash} collide with the generated velocity/acceleration "
            "symbols (<name>dot, <name>ddot); rename them"
        )
    if problems:
        raise ModelError("invalid coordinates: " + "; ".join(problems))
    q = tuple(sp.Symbol(n, real=True) for n in names)
    qd = tuple(sp.Symbol(n + "dot", real=True) for n in names)
    qdd = tuple(sp.Symbol(n + "ddot", real=True) for n in names)
    return Coordinates(q=q, qd=qd, qdd=qdd, t=sp.Symbol(time, real=True))
