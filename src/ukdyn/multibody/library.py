"""Robots to work with: the URDFs shipped with ukdyn, a generated N-link chain, and the
real robots of the ``example-robot-data`` package when it is installed."""

from __future__ import annotations

import importlib.metadata
from pathlib import Path

from .errors import RobotDescriptionError
from .model import RobotModel, data_path, load_urdf, load_urdf_string

__all__ = [
    "chain_urdf",
    "nlink_chain",
    "four_bar",
    "box_quadruped",
    "disk",
    "example_robot_dir",
    "example_robot",
    "EXAMPLE_ROBOTS",
]

EXAMPLE_ROBOTS: dict[str, tuple[str, bool]] = {
    "solo12": ("solo_description/robots/solo12.urdf", True),
    "a1": ("a1_description/urdf/a1.urdf", True),
    "go1": ("go1_description/urdf/go1.urdf", True),
    "anymal_c": ("anymal_c_simple_description/urdf/anymal.urdf", True),
    "panda": ("panda_description/urdf/panda.urdf", False),
    "ur5": ("ur_description/urdf/ur5_robot.urdf", False),
}
"""example-robot-data models by name: (URDF path under its robots/ folder, floating base)."""


def chain_urdf(n: int, *, length: float = 1.0, mass: float = 1.0, name: str = "chain", axes: str = "y") -> str:
    """URDF text of an N-link pendulum chain (uniform rods hanging along -z), with a frame
    ``tip`` at the end of the last link.

    Joint i is ``joint_i`` (i = 1 ... n), link i ``link_i``; joint i turns about the axis
    ``axes[(i - 1) % len(axes)]`` ("y": a planar chain; "yx": a spatial chain).

    Parameters
    ----------
    n : int
        Number of links (≥ 1).
    length : float
        Length of every link (m).
    mass : float
        Mass of every link (kg).
    name : str
        The URDF's robot name.
    axes : str
        Joint axes cycled along the chain, each of "x", "y", "z".
    """
    if not axes or any(a not in "xyz" for a in axes):
        raise RobotDescriptionError(f"axes must be a non-empty string of 'x', 'y', 'z', got {axes!r}")
    unit = {"x": "1 0 0", "y": "0 1 0", "z": "0 0 1"}
    if not (isinstance(n, int) and n >= 1):
        raise RobotDescriptionError(f"a chain needs an integer number of links n >= 1, got {n!r}")
    if not (length > 0 and mass > 0):
        raise RobotDescriptionError(f"length and mass must be positive, got length={length}, mass={mass}")
    L, m = float(length), float(mass)
    Ic = m * L * L / 12.0
    parts = [f'<?xml version="1.0"?>\n<robot name="{name}">\n  <link name="base"/>\n']
    parent = "base"
    for i in range(1, n + 1):
        parts.append(
            f'  <link name="link_{i}">\n    <inertial>\n      <origin xyz="0 0 {-L / 2}" rpy="0 0 0"/>\n'
            f'      <mass value="{m}"/>\n      <inertia ixx="{Ic}" iyy="{Ic}" izz="{m * 1e-4}" ixy="0" ixz="0" '
            f'iyz="0"/>\n    </inertial>\n  </link>\n'
            f'  <joint name="joint_{i}" type="revolute">\n    <parent link="{parent}"/>\n    <child link="link_{i}"/>\n'
            f'    <origin xyz="0 0 {0.0 if i == 1 else -L}" rpy="0 0 0"/>\n    <axis xyz="{unit[axes[(i - 1) % len(axes)]]}"/>\n'
            f'    <limit lower="-100" upper="100" effort="100" velocity="100"/>\n  </joint>\n'
        )
        parent = f"link_{i}"
    parts.append(
        f'  <link name="tip"/>\n  <joint name="tip_joint" type="fixed">\n    <parent link="{parent}"/>\n'
        f'    <child link="tip"/>\n    <origin xyz="0 0 {-L}" rpy="0 0 0"/>\n  </joint>\n</robot>\n'
    )
    return "".join(parts)


def nlink_chain(n: int, *, length: float = 1.0, mass: float = 1.0, axes: str = "y") -> RobotModel:
    """The N-link chain of :func:`chain_urdf` as a fixed-base model.

    Parameters
    ----------
    n : int
        Number of links (≥ 1).
    length : float
        Length of every link (m).
    mass : float
        Mass of every link (kg).
    axes : str
        Joint axes cycled along the chain, each of "x", "y", "z".
    """
    return load_urdf_string(chain_urdf(n, length=length, mass=mass, axes=axes), name=f"chain{n}")


def four_bar() -> RobotModel:
    """The shipped planar parallelogram four-bar (``four_bar.urdf``); close it with
    ``LoopConstraint(robot, "coupler_tip", "rocker_tip", ...)``."""
    return load_urdf(data_path("four_bar.urdf"))


def box_quadruped() -> RobotModel:
    """The shipped box-legged quadruped with point feet, on a free-flyer base."""
    return load_urdf(data_path("box_quadruped.urdf"), floating_base=True)


def disk() -> RobotModel:
    """A thin disk (radius 0.3 m) on a free-flyer base, for :class:`RollingWheel`."""
    return load_urdf(data_path("disk.urdf"), floating_base=True)


def example_robot_dir() -> Path:
    """The ``robots`` folder of the installed ``example-robot-data`` (a cmeel package).

    Raises
    ------
    ImportError
        When example-robot-data is not installed.
    """
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError:
        raise ImportError("the real-robot models need the package example-robot-data: pip install example-robot-data") from None
    p = Path(str(dist.locate_file("cmeel.prefix/share/example-robot-data/robots")))
    if not p.is_dir():
        raise ImportError(f"example-robot-data is installed but its robots folder {p} is missing")
    return p


def example_robot(name: str) -> RobotModel:
    """A robot of example-robot-data by name (see :data:`EXAMPLE_ROBOTS`), kinematics and inertia only.

    Parameters
    ----------
    name : str
        One of :data:`EXAMPLE_ROBOTS` (needs the ``example-robot-data`` package).
    """
    if name not in EXAMPLE_ROBOTS:
        from .errors import unknown_name

        raise unknown_name("example robot", name, sorted(EXAMPLE_ROBOTS), "example-robot-data")
    rel, floating = EXAMPLE_ROBOTS[name]
    return load_urdf(example_robot_dir() / rel, floating_base=floating, name=name)
