"""Old location of :mod:`ukdyn.stabilization` (Baumgarte, projection, drift); a re-export.

A package rather than a module so that git follows the move of the old
``systems/stabilization.py`` to ``ukdyn/stabilization.py``.
"""

from ...stabilization import (
    ConstraintFunctions,
    baumgarte,
    constraint_functions,
    drift,
    project,
    simulate_projected,
)

__all__ = ["ConstraintFunctions", "constraint_functions", "baumgarte", "project", "simulate_projected", "drift"]
