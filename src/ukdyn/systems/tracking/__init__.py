"""Old location of :mod:`ukdyn.feasibility` (feasibility of a prescribed motion); a re-export.

A package rather than a module so that git follows the move of the old
``systems/tracking.py`` to ``ukdyn/feasibility.py``.
"""

from ...feasibility import (
    FeasibilityReport,
    check_feasibility,
    prescribed_motion_report,
    simulate_tracking,
    tracking_residual,
)

__all__ = ["FeasibilityReport", "tracking_residual", "check_feasibility", "prescribed_motion_report", "simulate_tracking"]
