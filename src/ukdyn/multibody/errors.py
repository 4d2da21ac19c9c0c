"""Errors of the multibody backend (subclasses of ukdyn's domain errors)."""

from __future__ import annotations

import difflib
from typing import Iterable

from ..errors import ConstraintError, ModelError, ShapeError

__all__ = ["RobotDescriptionError", "UnknownNameError", "ConfigurationError", "ConstraintError", "ShapeError", "unknown_name"]


class RobotDescriptionError(ModelError):
    """A robot description (URDF) is missing or malformed; the message names the file and line."""


class UnknownNameError(ModelError, KeyError):
    """A frame or joint name is not in the model; the message lists the close matches."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0]) if self.args else ""


class ConfigurationError(ModelError):
    """A configuration q is not on the model's configuration manifold (e.g. a quaternion that
    is not of unit norm, or a vector of the wrong size)."""


def unknown_name(kind: str, name: str, known: Iterable[str], model_name: str) -> UnknownNameError:
    """An :class:`UnknownNameError` for ``name`` with the closest of ``known`` (difflib)."""
    known = list(known)
    close = difflib.get_close_matches(str(name), known, n=5, cutoff=0.5)
    hint = f"; did you mean {', '.join(repr(c) for c in close)}?" if close else ""
    some = ", ".join(repr(k) for k in known[:12]) + (", ..." if len(known) > 12 else "")
    return UnknownNameError(f"model {model_name!r} has no {kind} named {name!r}{hint} ({len(known)} {kind}s: {some})")
