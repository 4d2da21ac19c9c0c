"""Constraints on frames and joints of a :class:`~ukdyn.multibody.RobotModel`, as A v̇ = b.

Every constraint is written at acceleration level in the index-one form of
Eq. (17), A(q, v, t) v̇ = b(q, v, t), with v̇ the derivative of the velocity
coordinates (nv of them, also when q carries quaternions):

* :class:`PointContact`   a frame origin fixed at a world point (3 rows):
  J_p v̇ = -J̇_p v;
* :class:`FrameWeld`      a frame fixed in the world, position and orientation (6 rows);
* :class:`LoopConstraint` two frames of the tree that coincide (closed kinematic
  loop): ``kind="point"`` (3 rows: a spherical joint closes the loop),
  ``"hinge"`` (5 rows: a revolute joint about ``axis``), ``"weld"`` (6 rows);
  rows of a planar loop that vanish identically are redundant, which the
  Udwadia–Kalaba pseudoinverse handles (rank and residual are reported);
* :class:`RollingWheel`   a wheel rolling without slipping on a plane: the
  velocity of the contact point is zero (2 nonholonomic rows along the plane,
  1 holonomic row along the normal);
* :class:`JointConstraint` a linear relation Σ cᵢ qᵢ = s(t) between 1-DOF joint
  coordinates (a lock, a gear coupling, a prescribed joint).

Each constraint also gives its position residual (the holonomic part, for
drift reports and projection) and its velocity residual A v - c(t).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Callable, Mapping, Sequence, cast

import numpy as np

from ._pin import pinocchio
from .errors import ConstraintError, ShapeError
from .model import Kinematics, RobotModel

__all__ = [
    "FrameConstraint",
    "PointContact",
    "FrameWeld",
    "LoopConstraint",
    "RollingWheel",
    "JointConstraint",
    "ConstraintSet",
    "ConstraintTerms",
]

Signal = Callable[[float], tuple[float, float, float]]


def _log3(R: np.ndarray) -> np.ndarray:
    return np.array(pinocchio().log3(np.asarray(R, float)))


def _skew(r: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]])


def _unit(x: object, what: str) -> np.ndarray:
    a = np.asarray(x, dtype=float).reshape(-1)
    if a.shape != (3,) or not np.all(np.isfinite(a)) or np.linalg.norm(a) == 0:
        raise ConstraintError(f"{what} must be a finite nonzero 3-vector, got {x!r}")
    return a / np.linalg.norm(a)


def _perp_basis(a: np.ndarray) -> np.ndarray:
    """Two unit vectors (rows) orthogonal to unit a and to each other."""
    t = np.array([1.0, 0.0, 0.0]) if abs(a[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u1 = np.cross(a, t)
    u1 /= np.linalg.norm(u1)
    return np.vstack([u1, np.cross(a, u1)])


class FrameConstraint(ABC):
    """One constraint of a robot, turned into A v̇ = b (Eq. (17)).

    Subclasses define :attr:`n_rows`, :meth:`terms`, :meth:`position_residual`
    (with :attr:`position_rows`, the rows of A that are its derivative) and
    :meth:`velocity_target` c(t) of the velocity-level form A v = c.
    """

    robot: RobotModel
    name: str

    @property
    @abstractmethod
    def n_rows(self) -> int: ...

    @abstractmethod
    def terms(self, kin: Kinematics, v: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(A, b) of this constraint, shapes (n_rows, nv) and (n_rows,)."""

    @abstractmethod
    def position_residual(self, kin: Kinematics, t: float) -> np.ndarray:
        """Holonomic residual (zero on the constraint manifold), one entry per :attr:`position_rows`."""

    @property
    def position_rows(self) -> tuple[int, ...]:
        """Rows of A whose velocity form is the time derivative of :meth:`position_residual`."""
        return tuple(range(self.n_rows))

    def velocity_target(self, t: float) -> np.ndarray:
        """c(t) of A v = c (zero unless the constraint moves in time)."""
        return np.zeros(self.n_rows)

    def _check_not_empty(self) -> None:
        """Refuse a constraint whose Jacobian vanishes at generic configurations (rigid subtree)."""
        r = self.robot
        rng = np.random.default_rng(12345)
        worst = 0.0
        for _ in range(2):
            q = r.integrate(r.neutral(), rng.uniform(-0.7, 0.7, r.nv))
            kin = r.kinematics(q, np.zeros(r.nv))
            A, _ = self.terms(kin, np.zeros(r.nv), 0.0)
            worst = max(worst, float(np.max(np.abs(A))) if A.size else 0.0)
        if worst <= 1e-12:
            raise ConstraintError(
                f"{self.name}: the constraint Jacobian is identically zero (max |A| = {worst:.1e} at generic "
                "configurations): the frames are rigidly connected to each other (or to the world), so no "
                "joint moves them relative to each other. Constrain frames on different moving bodies"
            )


def _frame_and_joint(robot: RobotModel, frame: str) -> tuple[int, int]:
    fid = robot.frame_id(frame)
    return fid, int(robot.model.frames[fid].parentJoint)


def _target_point(robot: RobotModel, fid: int, target: object, q: object, who: str) -> np.ndarray:
    if (target is None) == (q is None):
        raise ConstraintError(
            f"{who}: give exactly one of target= (a world point) or q= (take the frame's position at that configuration)"
        )
    if q is not None:
        kin = robot.kinematics(robot.check_configuration(q))
        return kin.placement(fid)[1]
    p = np.asarray(target, dtype=float).reshape(-1)
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        raise ShapeError(f"{who}: target must be a finite 3-vector, got {target!r}")
    return p


@dataclass(frozen=True, eq=False)
class PointContact(FrameConstraint):
    """A frame origin held at a world point: p(q) = p₀ (3 rows), J_p v̇ = -J̇_p v.

    Parameters
    ----------
    robot : RobotModel
    frame : str
    target : array_like, shape (3,), optional
        The world point p₀.
    q : array_like, shape (nq,), optional
        Take p₀ as the frame's position at this configuration (give one of target, q).
    name : str, optional
    """

    robot: RobotModel
    frame: str
    target: np.ndarray | None = None
    q: np.ndarray | None = field(default=None, repr=False)
    name: str = ""

    def __post_init__(self) -> None:
        fid, _ = _frame_and_joint(self.robot, self.frame)
        object.__setattr__(self, "_fid", fid)
        object.__setattr__(self, "target", _target_point(self.robot, fid, self.target, self.q, f"contact {self.frame!r}"))
        object.__setattr__(self, "q", None)
        if not self.name:
            object.__setattr__(self, "name", f"contact:{self.frame}")
        self._check_not_empty()

    @property
    def n_rows(self) -> int:
        return 3

    def terms(self, kin, v, t):
        return kin.jacobian(self._fid)[:3], -kin.drift(self._fid)[:3]

    def position_residual(self, kin, t):
        return kin.placement(self._fid)[1] - self.target


@dataclass(frozen=True, eq=False)
class FrameWeld(FrameConstraint):
    """A frame fixed in the world (position and orientation, 6 rows): J v̇ = -J̇ v.

    The position residual is [p - p₀; R₀ log₃(R₀ᵀ R)] (world axes).

    Parameters
    ----------
    robot : RobotModel
    frame : str
    q : array_like, shape (nq,)
        Weld the frame where it is at this configuration.
    name : str, optional
    """

    robot: RobotModel
    frame: str
    q: np.ndarray = field(repr=False, default=None)  # type: ignore[arg-type]
    name: str = ""

    def __post_init__(self) -> None:
        fid, _ = _frame_and_joint(self.robot, self.frame)
        if self.q is None:
            raise ConstraintError(f"weld {self.frame!r}: give q= (the configuration at which the frame is welded)")
        kin = self.robot.kinematics(self.robot.check_configuration(self.q))
        R0, p0 = kin.placement(fid)
        object.__setattr__(self, "_fid", fid)
        object.__setattr__(self, "_R0", R0)
        object.__setattr__(self, "_p0", p0)
        object.__setattr__(self, "q", None)
        if not self.name:
            object.__setattr__(self, "name", f"weld:{self.frame}")
        self._check_not_empty()

    @property
    def n_rows(self) -> int:
        return 6

    def terms(self, kin, v, t):
        return kin.jacobian(self._fid), -kin.drift(self._fid)

    def position_residual(self, kin, t):
        R, p = kin.placement(self._fid)
        return np.concatenate([p - self._p0, self._R0 @ _log3(self._R0.T @ R)])


@dataclass(frozen=True, eq=False)
class LoopConstraint(FrameConstraint):
    """Two frames of the tree that coincide: a closed kinematic loop.

    ``kind="point"``: p_a = p_b (3 rows, a ball joint closes the loop);
    ``kind="hinge"``: p_a = p_b and the relative rotation is about ``axis``
    (given in frame b; 3 + 2 rows, a revolute joint closes the loop);
    ``kind="weld"``: p_a = p_b and R_a = R_b (6 rows).

    Rows are [Δp (world x, y, z); rotation rows].  ``rows`` keeps a subset
    (e.g. ``(0, 1)``: the two independent rows of a loop in the x-y plane).
    A planar loop written with all rows is redundant; the Udwadia–Kalaba
    pseudoinverse gives the same v̇ as the minimal set (rank(K) reports it).

    Parameters
    ----------
    robot : RobotModel
    frame_a, frame_b : str
        Frames on different moving bodies.
    kind : {"point", "hinge", "weld"}
    axis : array_like, shape (3,)
        Hinge axis in frame b (``kind="hinge"``); default (0, 0, 1), the z axis of frame b.
    rows : sequence of int, optional
    name : str, optional
    """

    robot: RobotModel
    frame_a: str
    frame_b: str
    kind: str = "point"
    axis: Sequence[float] = (0.0, 0.0, 1.0)
    rows: Sequence[int] | None = None
    name: str = ""

    def __post_init__(self) -> None:
        if self.kind not in ("point", "hinge", "weld"):
            raise ConstraintError(f"loop kind must be 'point', 'hinge' or 'weld', got {self.kind!r}")
        fa, ja = _frame_and_joint(self.robot, self.frame_a)
        fb, jb = _frame_and_joint(self.robot, self.frame_b)
        if not self.name:
            object.__setattr__(self, "name", f"loop:{self.frame_a}-{self.frame_b}")
        if ja == jb:
            jn = self.robot.model.names[ja]
            raise ConstraintError(
                f"{self.name}: frames {self.frame_a!r} and {self.frame_b!r} are on the same rigid body (both move "
                f"with joint {jn!r}): the loop constraint has an empty Jacobian. Close the loop between frames "
                "on different bodies"
            )
        full = {"point": 3, "hinge": 5, "weld": 6}[self.kind]
        rows = tuple(range(full)) if self.rows is None else tuple(int(r) for r in self.rows)
        if not rows or len(set(rows)) != len(rows) or not all(0 <= r < full for r in rows):
            raise ConstraintError(f"{self.name}: rows must be distinct indices in 0..{full - 1}, got {self.rows!r}")
        object.__setattr__(self, "rows", rows)
        object.__setattr__(self, "_fa", fa)
        object.__setattr__(self, "_fb", fb)
        object.__setattr__(self, "_U", _perp_basis(_unit(self.axis, f"{self.name}: axis")))
        self._check_not_empty()

    @property
    def n_rows(self) -> int:
        return len(cast(tuple, self.rows))  # a tuple of ints after __post_init__

    def _full(self, kin, v):
        Ja, Jb = kin.jacobian(self._fa), kin.jacobian(self._fb)
        da, db = kin.drift(self._fa), kin.drift(self._fb)
        A = [Ja[:3] - Jb[:3]]
        b = [-(da[:3] - db[:3])]
        if self.kind == "weld":
            A.append(Ja[3:] - Jb[3:])
            b.append(-(da[3:] - db[3:]))
        elif self.kind == "hinge":
            Rb, _ = kin.placement(self._fb)
            E = self._U @ Rb.T  # rows e_i = R_b u_i (world)
            wa, wb = Ja[3:] @ v, Jb[3:] @ v
            A.append(E @ (Ja[3:] - Jb[3:]))
            # d/dt [e_i · (ω_a - ω_b)] with ė_i = ω_b × e_i
            b.append(-(E @ (da[3:] - db[3:]) + np.cross(wb, E) @ (wa - wb)))
        return np.vstack(A), np.concatenate(b)

    def terms(self, kin, v, t):
        A, b = self._full(kin, v)
        r = list(self.rows)
        return A[r], b[r]

    def position_residual(self, kin, t):
        Ra, pa = kin.placement(self._fa)
        Rb, pb = kin.placement(self._fb)
        parts = [pa - pb]
        if self.kind != "point":
            rel = _log3(Rb.T @ Ra)  # relative rotation in frame b
            parts.append(Rb @ rel if self.kind == "weld" else self._U @ rel)
        return np.concatenate(parts)[list(self.rows)]


@dataclass(frozen=True, eq=False)
class RollingWheel(FrameConstraint):
    """A rigid wheel (disk) rolling without slipping on the plane n·x = height.

    The wheel frame's origin is the wheel centre and ``axle`` (in that frame) its
    spin axis.  The contact point is c = o - ρ d with d the unit vector in the
    wheel plane closest to the normal n.  The constraint is v_c = v_o + ω × (c - o)
    = 0, expressed along (t₁, t₂, n): two nonholonomic rows (no slip) and one
    row along n, the derivative of the holonomic contact n·c = height.

    Parameters
    ----------
    robot : RobotModel
    frame : str
    radius : float
    axle : array_like, shape (3,)
        Spin axis in the wheel frame.
    normal : array_like, shape (3,)
        Ground normal (world).
    height : float
        Plane offset n·x = height.
    name : str, optional
    """

    robot: RobotModel
    frame: str
    radius: float
    axle: Sequence[float] = (0.0, 1.0, 0.0)
    normal: Sequence[float] = (0.0, 0.0, 1.0)
    height: float = 0.0
    name: str = ""

    def __post_init__(self) -> None:
        if not (np.isfinite(self.radius) and self.radius > 0):
            raise ConstraintError(f"wheel radius must be positive and finite, got {self.radius!r}")
        fid, _ = _frame_and_joint(self.robot, self.frame)
        n = _unit(self.normal, "ground normal")
        object.__setattr__(self, "_fid", fid)
        object.__setattr__(self, "_a", _unit(self.axle, "wheel axle"))
        object.__setattr__(self, "_n", n)
        object.__setattr__(self, "_T", np.vstack([_perp_basis(n), n]))
        if not self.name:
            object.__setattr__(self, "name", f"wheel:{self.frame}")
        self._check_not_empty()

    @property
    def n_rows(self) -> int:
        return 3

    @property
    def position_rows(self) -> tuple[int, ...]:
        return (2,)

    def _geometry(self, kin):
        R, p = kin.placement(self._fid)
        a = R @ self._a
        w = self._n - (self._n @ a) * a
        nw = float(np.linalg.norm(w))
        if nw < 1e-9:
            raise ConstraintError(
                f"{self.name}: the wheel lies flat (axle parallel to the ground normal); its contact point is undefined"
            )
        return R, p, a, w, nw

    def terms(self, kin, v, t):
        R, p, a, w, nw = self._geometry(kin)
        d = w / nw
        r = -self.radius * d  # contact point relative to the centre
        J = kin.jacobian(self._fid)
        acc = kin.drift(self._fid)
        om = J[3:] @ v
        A = J[:3] - _skew(r) @ J[3:]
        adot = np.cross(om, a)
        wdot = -(self._n @ adot) * a - (self._n @ a) * adot
        ddot = (wdot - d * (d @ wdot)) / nw
        rdot = -self.radius * ddot
        b = -(acc[:3] + np.cross(acc[3:], r) + np.cross(om, rdot))
        return self._T @ A, self._T @ b

    def position_residual(self, kin, t):
        R, p, a, w, nw = self._geometry(kin)
        c = p - self.radius * w / nw
        return np.array([self._n @ c - self.height])


@dataclass(frozen=True, eq=False)
class JointConstraint(FrameConstraint):
    """A linear relation between 1-DOF joint coordinates, Σ cᵢ qᵢ = s(t) (one row).

    Parameters
    ----------
    robot : RobotModel
    coefficients : mapping of joint name to float
        e.g. ``{"knee": 1.0}`` (lock or prescribe), ``{"a": 1.0, "b": -2.0}`` (gear).
    value : float or callable ``t -> (s, s', s'')``
    name : str, optional
    """

    robot: RobotModel
    coefficients: Mapping[str, float]
    value: float | Signal = 0.0
    name: str = ""

    def __post_init__(self) -> None:
        if not isinstance(self.coefficients, Mapping) or not self.coefficients:
            raise ConstraintError(f"coefficients must be a non-empty mapping joint name -> float, got {self.coefficients!r}")
        iv, iq, c = [], [], []
        for jn, cj in self.coefficients.items():
            iv.append(self.robot.joint_velocity_index(jn))
            iq.append(int(self.robot.model.joints[self.robot.joint_id(jn)].idx_q))
            if isinstance(cj, (str, bytes)) or not np.isfinite(float(cj)):
                raise ConstraintError(f"coefficient of joint {jn!r} must be a finite number, got {cj!r}")
            c.append(float(cj))
        if not callable(self.value) and (isinstance(self.value, (str, bytes)) or not np.isfinite(float(self.value))):
            raise ConstraintError(f"value must be a finite number or a callable t -> (s, s', s''), got {self.value!r}")
        row = np.zeros(self.robot.nv)
        row[iv] = c
        object.__setattr__(self, "_row", row[None, :])
        object.__setattr__(self, "_iq", np.array(iq))
        object.__setattr__(self, "_c", np.array(c))
        if not self.name:
            object.__setattr__(self, "name", "joints:" + ",".join(self.coefficients))

    @property
    def n_rows(self) -> int:
        return 1

    def _signal(self, t: float) -> tuple[float, float, float]:
        if callable(self.value):
            s = tuple(float(x) for x in self.value(t))
            if len(s) != 3:
                raise ShapeError(f"{self.name}: value(t) must return (s, s', s''), got {len(s)} numbers")
            return s  # type: ignore[return-value]
        return float(self.value), 0.0, 0.0

    def terms(self, kin, v, t):
        return self._row, np.array([self._signal(t)[2]])

    def position_residual(self, kin, t):
        return np.array([self._c @ kin.q[self._iq] - self._signal(t)[0]])

    def velocity_target(self, t: float) -> np.ndarray:
        return np.array([self._signal(t)[1]])


@dataclass(frozen=True, eq=False)
class ConstraintTerms:
    """Stacked A v̇ = b of a constraint set at one state (rows in the order of the set).

    Parameters
    ----------
    A : ndarray, shape (n_c, nv)
        Stacked constraint matrix, Eq. (18).
    b : ndarray, shape (n_c,)
        Stacked right-hand side.
    groups : dict of str to int
        Number of rows of each constraint, by name, in row order.
    """

    A: np.ndarray
    b: np.ndarray
    groups: dict[str, int]


class ConstraintSet:
    """The constraints of one robot, stacked into A v̇ = b (Eq. (18)).

    Parameters
    ----------
    robot : RobotModel
    constraints : sequence of FrameConstraint
    """

    def __init__(self, robot: RobotModel, constraints: Sequence[FrameConstraint] = ()) -> None:
        cons = tuple(constraints)
        problems = []
        names = [c.name for c in cons]
        for c in cons:
            if not isinstance(c, FrameConstraint):
                problems.append(f"{c!r} is not a FrameConstraint")
            elif c.robot is not robot:
                problems.append(f"{c.name} was built for another model ({c.robot.name!r})")
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            problems.append(f"duplicate constraint names {dup}; pass name=... to tell them apart")
        if problems:
            raise ConstraintError("invalid constraint set: " + "; ".join(problems))
        self.robot = robot
        self.constraints = cons
        self.n_rows = int(sum(c.n_rows for c in cons))
        self.groups = {c.name: c.n_rows for c in cons}
        starts = np.cumsum([0] + [c.n_rows for c in cons])
        self.slices = {c.name: slice(int(a), int(b)) for c, a, b in zip(cons, starts[:-1], starts[1:])}

    def __len__(self) -> int:
        return len(self.constraints)

    def terms(self, kin: Kinematics, v: np.ndarray, t: float = 0.0) -> ConstraintTerms:
        """A, b at the state of ``kin`` (built with the same v)."""
        nv = self.robot.nv
        if not self.constraints:
            return ConstraintTerms(np.zeros((0, nv)), np.zeros(0), {})
        if len(self.constraints) == 1:
            A, b = self.constraints[0].terms(kin, v, t)
            return ConstraintTerms(A, b, self.groups)
        As, bs = zip(*(c.terms(kin, v, t) for c in self.constraints))
        return ConstraintTerms(np.vstack(As), np.concatenate(bs), self.groups)

    def position_residual(self, q: np.ndarray, t: float = 0.0, kin: Kinematics | None = None) -> np.ndarray:
        """Stacked holonomic residuals (drift of positions)."""
        if not self.constraints:
            return np.zeros(0)
        kin = kin or self.robot.kinematics(q)
        return np.concatenate([c.position_residual(kin, t) for c in self.constraints])

    def position_rows(self) -> np.ndarray:
        """Row indices of A that are derivatives of :meth:`position_residual`, in its order."""
        rows, start = [], 0
        for c in self.constraints:
            rows += [start + r for r in c.position_rows]
            start += c.n_rows
        return np.array(rows, dtype=int)

    def velocity_target(self, t: float) -> np.ndarray:
        if not self.constraints:
            return np.zeros(0)
        return np.concatenate([c.velocity_target(t) for c in self.constraints])

    def velocity_residual(self, q: np.ndarray, v: np.ndarray, t: float = 0.0) -> np.ndarray:
        """A v - c(t): the velocity-level residual of every row."""
        kin = self.robot.kinematics(q, v)
        return self.terms(kin, v, t).A @ v - self.velocity_target(t)
