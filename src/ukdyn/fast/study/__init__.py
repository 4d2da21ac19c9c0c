"""Compiled rollouts of the robustness study (:mod:`ukdyn.robots.unicycle_robustness`).

:mod:`.plant_kernel` prints a :class:`~ukdyn.control.ParametricPlant` to numba kernels
(z' = N(z, u; p) of Eq. (92), M, Q, B_u, the constraint reaction of an extra force and ∂N/∂z);
:mod:`.engine` runs the closed loop of :func:`ukdyn.control.rollout` in one compiled loop.
"""
