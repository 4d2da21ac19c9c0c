"""What the gallery needs to know about one system: model, initial state, drawing.

Pure data (no plotting): the gallery reads a :class:`DemoSpec` and does the rest.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np

from ..dynamics import Controller
from ..model import MechanicalSystem, NumericSystem

__all__ = ["DemoSpec", "kinetic_energy"]

Drawing = Callable[[np.ndarray], Sequence[np.ndarray]]
"""``draw(q) -> [polyline (k, 2), ...]``: planar (top or side) view of the bodies."""


@dataclass(frozen=True, eq=False)
class DemoSpec:
    """One gallery entry.

    Attributes
    ----------
    name : str
    description : str
    system : MechanicalSystem or NumericSystem
        The plant simulated forward by Udwadia–Kalaba.
    q0, qd0 : ndarray, shape (n,)
        A consistent initial state (f = 0, g = 0).
    draw : callable ``q -> list of ndarray (k, 2)``
        Polylines of the bodies at configuration q.
    controller : callable ``(t, q, qd) -> u``, optional
        Inputs (e.g. a UEP tracking law); None for an unforced system.
    energy : callable ``(t, q, qd) -> float``, optional
        Total mechanical energy, conserved when the system is undamped and unforced.
    reference : callable ``t -> dict``, optional
        The reference signals fed to the tracking law (for plots).
    t_final, dt : float
        Default horizon and step.
    extent : (xmin, xmax, ymin, ymax), optional
        Fixed axes of the animation (None: from the motion).
    """

    name: str
    description: str
    system: MechanicalSystem | NumericSystem
    q0: np.ndarray
    qd0: np.ndarray
    draw: Drawing
    controller: Controller | None = None
    energy: Callable[[float, np.ndarray, np.ndarray], float] | None = None
    reference: Callable[[float], dict] | None = None
    t_final: float = 10.0
    dt: float = 0.01
    extent: tuple[float, float, float, float] | None = None
    notes: dict = field(default_factory=dict)


def kinetic_energy(system: MechanicalSystem | NumericSystem, t: float, q: np.ndarray, qd: np.ndarray) -> float:
    """T = ½ q'ᵀ M(q, t) q' (the kinetic energy behind Eq. (1))."""
    from ..model import as_numeric

    M = as_numeric(system).mass_matrix(t, np.asarray(q, float))
    qd = np.asarray(qd, float)
    return 0.5 * float(qd @ np.asarray(M, float) @ qd)
