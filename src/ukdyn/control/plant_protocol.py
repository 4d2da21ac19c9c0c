"""What a closed-loop rollout needs from a plant: the :class:`Plant` protocol.

:func:`ukdyn.control.rollout`, :func:`ukdyn.control.make_ekf` and the Monte-Carlo
studies integrate z' = N(z, u; p) (Eqs. (91)–(92)) with a parameter vector p per
run and add disturbance forces through the constraints.  Both
:class:`~ukdyn.control.ParametricPlant` (an eliminated, explicit ODE, Sect. 3.3) and
:class:`~ukdyn.control.ConstrainedPlant` (the numeric Udwadia–Kalaba solve,
Eqs. (19)–(27), with the constraints kept) satisfy it.
"""

from __future__ import annotations

from typing import Mapping, Protocol, runtime_checkable

import numpy as np

__all__ = ["Plant"]


@runtime_checkable
class Plant(Protocol):
    """A numeric plant z' = N(z, u; p), z = (q, q'), with run-time parameters p.

    Attributes
    ----------
    n, n_inputs : int
        Number of coordinates and of inputs.
    parameter_names : tuple of str
        Order of the parameter vector p.
    nominal : ndarray, shape (n_p,)
        The model's own parameter values.
    """

    @property
    def parameter_names(self) -> tuple[str, ...]: ...

    @property
    def nominal(self) -> np.ndarray: ...

    @property
    def n(self) -> int: ...

    @property
    def n_inputs(self) -> int: ...

    def parameters(self, overrides: Mapping[str, float] | None = None, *, scale: Mapping[str, float] | None = None) -> np.ndarray:
        """Parameter vector p with some values replaced or scaled."""

    def rhs(self, t: float, z: np.ndarray, u: np.ndarray, p: np.ndarray, extra_force: np.ndarray | None = None) -> np.ndarray:
        """z' = N(z, u; p), shape (2n,), Eq. (92)."""

    def jacobians(self, t: float, z: np.ndarray, u: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """∂N/∂z, shape (2n, 2n), and ∂N/∂u, shape (2n, n_u)."""

    def rk4_step(
        self, t: float, z: np.ndarray, u: np.ndarray, p: np.ndarray, dt: float, *, jacobian: bool = False
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """One RK4 step with u held, and optionally ∂z_next/∂z."""

    def input_matrix(self, t: float, q: np.ndarray, p: np.ndarray) -> np.ndarray:
        """B_u(q; p), shape (n, n_u), Eq. (29)."""

    def mass_matrix(self, t: float, q: np.ndarray, p: np.ndarray) -> np.ndarray:
        """M(q; p), shape (n, n)."""

    def forces(self, t: float, z: np.ndarray, p: np.ndarray) -> np.ndarray:
        """Q(q, q', t; p), shape (n,)."""

    def constraint_matrix(self, t: float, z: np.ndarray, p: np.ndarray) -> np.ndarray:
        """A(q), shape (m, n), of A q'' = b (Eq. (3)); shape (0, n) without constraints."""

    def constrained_force(self, t: float, z: np.ndarray, force: np.ndarray, p: np.ndarray) -> np.ndarray:
        """The part of an extra generalized force, shape (n,), that the constraints let act."""
