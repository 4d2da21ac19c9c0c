"""Robots from URDF descriptions: Udwadia–Kalaba forward dynamics and the UEP on a
rigid-body-algorithms backend (Pinocchio, the optional extra ``ukdyn[robots]``).

Importing this package does not import Pinocchio; the first model load does, and
raises an ImportError naming the extra when it is missing.

Example
-------
>>> import numpy as np
>>> from ukdyn.multibody import LoopConstraint, forward_dynamics, four_bar, simulate
>>> robot = four_bar()                                  # shipped URDF (data/four_bar.urdf)
>>> loop = LoopConstraint(robot, "coupler_tip", "rocker_tip", kind="hinge", axis=(0, 1, 0))
>>> q0, v0 = np.array([0.9, -0.9, 0.9]), np.zeros(3)
>>> res = forward_dynamics(robot, q0, v0, None, [loop])  # UKResult: v̇, λ, rank 2 of 5 rows
>>> run = simulate(robot, q0, v0, constraints=[loop], t_final=1.0, dt=0.01, stabilization="projection")

Floating bases: :func:`ukdyn.multibody.uep.inverse_dynamics` gives joint torques and
contact forces of a prescribed motion (:mod:`ukdyn.multibody.tasks`) by the UEP.
"""

from .constraints import (
    ConstraintSet,
    ConstraintTerms,
    FrameConstraint,
    FrameWeld,
    JointConstraint,
    LoopConstraint,
    PointContact,
    RollingWheel,
)
from .dynamics import forward_dynamics, uk_from_inverse_products
from .errors import ConfigurationError, RobotDescriptionError, UnknownNameError
from .integration import lie_rk_step, project_state, simulate
from .library import (
    EXAMPLE_ROBOTS,
    box_quadruped,
    chain_urdf,
    disk,
    example_robot,
    example_robot_dir,
    four_bar,
    nlink_chain,
)
from .model import Kinematics, RobotModel, data_path, from_pinocchio, load_urdf, load_urdf_string

__all__ = [
    "ConfigurationError",
    "ConstraintSet",
    "ConstraintTerms",
    "EXAMPLE_ROBOTS",
    "FrameConstraint",
    "FrameWeld",
    "JointConstraint",
    "Kinematics",
    "LoopConstraint",
    "PointContact",
    "RobotDescriptionError",
    "RobotModel",
    "RollingWheel",
    "UnknownNameError",
    "box_quadruped",
    "chain_urdf",
    "data_path",
    "disk",
    "example_robot",
    "example_robot_dir",
    "forward_dynamics",
    "four_bar",
    "from_pinocchio",
    "lie_rk_step",
    "load_urdf",
    "load_urdf_string",
    "nlink_chain",
    "project_state",
    "simulate",
    "uk_from_inverse_products",
]
