"""Old location of :mod:`ukdyn.stabilization` (Baumgarte, projection, drift); a re-export.

A package rather than a module so that git follows the move of the old
``systems/stabilization.py`` to ``ukdyn/stabilization.py``.  ``baumgarte`` is
the deprecated name of :func:`ukdyn.stabilization.baumgarte_system`.
"""

from __future__ import annotations

import warnings

from ...model import MechanicalSystem, NumericSystem
from ...stabilization import (
    ConstraintFunctions,
    baumgarte_system,
    constraint_functions,
    drift,
    project,
    simulate_projected,
)

__all__ = ["ConstraintFunctions", "constraint_functions", "baumgarte_system", "project", "simulate_projected", "drift"]


def baumgarte(system: MechanicalSystem, *, alpha: float, beta: float | None = None) -> NumericSystem:
    """Deprecated name of :func:`ukdyn.stabilization.baumgarte_system` (the same call).

    Parameters
    ----------
    system : MechanicalSystem
    alpha : float
    beta : float, optional
    """
    warnings.warn(
        "ukdyn.systems.stabilization.baumgarte is deprecated: use ukdyn.stabilization.baumgarte_system (the same function)",
        DeprecationWarning,
        stacklevel=2,
    )
    return baumgarte_system(system, alpha=alpha, beta=beta)
