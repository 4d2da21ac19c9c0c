"""A robot loaded from a URDF: M(q), bias forces, frame kinematics, Lie-group configurations.

The quantities of the Udwadia–Kalaba equations come from Pinocchio's rigid-body
algorithms: the mass matrix M(q) from the composite-rigid-body algorithm (CRBA),
the bias force h(q, v) = C(q, v) v + g(q) from the recursive Newton–Euler
algorithm (``nonLinearEffects``), so that the applied force of Eq. (1) is
Q_b = B τ - h; frame placements, frame Jacobians and the classical frame
accelerations J̇ v that enter the right-hand side b of A v̇ = b (Eq. (17)).

Configurations live on a Lie group: a free-flyer base carries a unit quaternion,
so q has nq = nv + 1 entries while velocities v and accelerations v̇ have nv.
:meth:`RobotModel.integrate` and :meth:`RobotModel.difference` are the group's
q ⊕ v and q₁ ⊖ q₀ (Pinocchio's ``integrate`` / ``difference``).

A :class:`RobotModel` is a frozen description; it owns one Pinocchio ``Data``
workspace (like a solver's scratch memory).  A :class:`Kinematics` snapshot reads
that workspace and refuses to be read after the next evaluation on the same model,
so a stale value is never returned silently.  Use one model per thread.
"""

from __future__ import annotations

import os
import warnings
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from ._pin import pinocchio
from .errors import ConfigurationError, RobotDescriptionError, ShapeError, unknown_name

__all__ = ["RobotModel", "Kinematics", "load_urdf", "load_urdf_string", "from_pinocchio", "data_path"]

_JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed", "floating", "planar")


def data_path(name: str) -> Path:
    """Path of a URDF shipped with ukdyn (``src/ukdyn/multibody/data``), e.g. ``"four_bar.urdf"``.

    Parameters
    ----------
    name : str
        File name of the shipped description, with its ``.urdf`` suffix.
    """
    p = Path(__file__).with_name("data") / name
    if not p.exists():
        shipped = sorted(f.name for f in p.parent.glob("*.urdf"))
        raise RobotDescriptionError(f"no shipped robot description {name!r}; shipped: {shipped}")
    return p


def _parse_urdf(text: str, where: str) -> ET.Element:
    """Parse URDF text into an ElementTree, recording each element's line as attribute ``__line__``."""
    import xml.parsers.expat as expat

    p = expat.ParserCreate()
    stack: list[ET.Element] = []
    roots: list[ET.Element] = []

    def start(tag, attrs):
        el = ET.Element(tag, {**attrs, "__line__": str(p.CurrentLineNumber)})
        (stack[-1].append(el) if stack else roots.append(el))
        stack.append(el)

    def end(tag):
        stack.pop()

    p.StartElementHandler, p.EndElementHandler = start, end
    try:
        p.Parse(text, True)
    except expat.ExpatError as exc:
        raise RobotDescriptionError(
            f"{where}, line {exc.lineno}, column {exc.offset + 1}: malformed XML in the "
            f"robot description: {expat.ErrorString(exc.code)}"
        ) from None
    _check_urdf_tree(roots[0], where)
    return roots[0]


def _check_urdf_tree(root: ET.Element, where: str) -> None:
    """Collect every structural problem of a URDF (with line numbers) and raise one error."""
    problems: list[str] = []

    def at(el: ET.Element) -> str:
        return f"line {el.get('__line__', '?')}"

    if root.tag != "robot":
        raise RobotDescriptionError(f"{where}, {at(root)}: the root element is <{root.tag}>, a URDF needs <robot>")
    links: dict[str, ET.Element] = {}
    for el in root.findall("link"):
        nm = el.get("name")
        if not nm:
            problems.append(f"{at(el)}: <link> without a name")
        elif nm in links:
            problems.append(f"{at(el)}: link {nm!r} defined twice (first at {at(links[nm])})")
        else:
            links[nm] = el
    children: dict[str, str] = {}
    for el in root.findall("joint"):
        nm = el.get("name") or "?"
        jt = el.get("type")
        if not el.get("name"):
            problems.append(f"{at(el)}: <joint> without a name")
        if jt not in _JOINT_TYPES:
            problems.append(f"{at(el)}: joint {nm!r} has type {jt!r}; URDF types are {list(_JOINT_TYPES)}")
        for tag in ("parent", "child"):
            sub = el.find(tag)
            link = sub.get("link") if sub is not None else None
            if sub is None or not link:
                problems.append(f"{at(el)}: joint {nm!r} has no <{tag} link=...>")
            elif link not in links:
                problems.append(f"{at(sub)}: joint {nm!r} names {tag} link {link!r}, which is not defined")
            elif tag == "child":
                if link in children:
                    problems.append(
                        f"{at(sub)}: link {link!r} is the child of two joints "
                        f"({children[link]!r} and {nm!r}); close loops with ukdyn loop constraints"
                    )
                children[link] = nm
        if jt in ("revolute", "prismatic"):
            lim = el.find("limit")
            if lim is None:
                problems.append(
                    f"{at(el)}: {jt} joint {nm!r} needs a <limit> element (use 'continuous' for an unlimited revolute joint)"
                )
        for tag in ("origin", "axis"):
            sub = el.find(tag)
            if sub is not None:
                for attr in ("xyz", "rpy") if tag == "origin" else ("xyz",):
                    if sub.get(attr) is not None and _numbers(sub.get(attr), 3) is None:
                        problems.append(f"{at(sub)}: joint {nm!r}: <{tag} {attr}={sub.get(attr)!r}> must be three finite numbers")
        axis = el.find("axis")
        if jt in ("revolute", "continuous", "prismatic") and axis is not None:
            xyz = _numbers(axis.get("xyz", "1 0 0"), 3)
            if xyz is not None and not np.linalg.norm(xyz) > 0.0:
                problems.append(f"{at(axis)}: {jt} joint {nm!r} has the zero axis {axis.get('xyz')!r}; give a nonzero direction")
    for nm, el in links.items():
        problems.extend(f"{at(el)}: link {nm!r}: {p}" for p in _inertial_problems(el))
    roots = [n for n in links if n not in children]
    if links and len(roots) != 1:
        problems.append(f"the links must form one tree, found {len(roots)} root links {roots}")
    elif links:
        kids: dict[str, list[str]] = {}
        for el in root.findall("joint"):
            par, ch = el.find("parent"), el.find("child")
            plink = par.get("link") if par is not None else None
            clink = ch.get("link") if ch is not None else None
            if plink and clink:
                kids.setdefault(plink, []).append(clink)
        seen, todo = set(), [roots[0]]
        while todo:
            n = todo.pop()
            if n not in seen:
                seen.add(n)
                todo.extend(kids.get(n, ()))
        cut = [n for n in links if n not in seen]
        if cut:
            problems.append(
                f"the links must form one tree from root link {roots[0]!r}; not reachable from it (a cycle of joints): {cut}"
            )
    if problems:
        raise RobotDescriptionError(f"{where}: invalid robot description:\n  " + "\n  ".join(problems))


def _numbers(text: str | None, n: int) -> np.ndarray | None:
    """``n`` finite numbers from a whitespace-separated URDF attribute, or None."""
    try:
        x = np.array([float(w) for w in (text or "").split()])
    except ValueError:
        return None
    return x if x.shape == (n,) and np.all(np.isfinite(x)) else None


def _inertial_problems(link: ET.Element) -> list[str]:
    """Problems of a link's <inertial>: mass a finite number >= 0, inertia finite (warns if not semidefinite)."""
    inertial = link.find("inertial")
    if inertial is None:
        return []
    out: list[str] = []
    mass = inertial.find("mass")
    mass_value = _numbers(mass.get("value"), 1) if mass is not None else None
    if mass is None or mass_value is None:
        out.append(f"<mass value=...> must be a finite number, got {None if mass is None else mass.get('value')!r}")
    elif float(mass_value[0]) < 0.0:
        out.append(f"negative mass {mass.get('value')}")
    inertia = inertial.find("inertia")
    if inertia is None:
        out.append("<inertial> without <inertia>")
        return out
    names = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
    vals = [_numbers(inertia.get(k, "0"), 1) for k in names]
    bad = [k for k, v in zip(names, vals) if v is None]
    if bad:
        out.append(f"inertia entries {bad} must be finite numbers")
        return out
    xx, xy, xz, yy, yz, zz = (float(v[0]) for v in vals if v is not None)
    eig = np.linalg.eigvalsh(np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]]))
    if eig[0] < -1e-12 * max(1.0, abs(eig[-1])):
        # real descriptions ship such links (example-robot-data's tiago, romeo); the robot's M may still be
        # positive definite, and ukdyn's solve refuses it where it is not: warn, do not refuse
        warnings.warn(
            f"link {link.get('name')!r} (line {link.get('__line__', '?')}): inertia matrix is not "
            f"positive semidefinite (eigenvalues {np.round(eig, 12).tolist()}); the description is not "
            "physical",
            UserWarning,
            stacklevel=5,
        )
    return out


def load_urdf(path: str | os.PathLike, *, floating_base: bool = False, name: str | None = None) -> RobotModel:
    """Load a URDF file into a :class:`RobotModel`.

    Parameters
    ----------
    path : path
        The ``.urdf`` file.
    floating_base : bool
        Attach the root link to the world by a free-flyer joint (6 unactuated
        coordinates, configuration [x, y, z, qx, qy, qz, qw], nq = nv + 1).
    name : str, optional
        Model name (default: the URDF's robot name).

    Raises
    ------
    RobotDescriptionError
        Missing file, malformed XML (with line and column), or a structural
        problem (every one listed, with its line).
    """
    p = Path(path)
    if not p.is_file():
        raise RobotDescriptionError(
            f"robot description {str(p)!r} not found (no such file); "
            "check the path, or use ukdyn.multibody.data_path(...) for a shipped model"
        )
    return load_urdf_string(p.read_text(encoding="utf-8"), floating_base=floating_base, name=name, source=str(p))


def load_urdf_string(text: str, *, floating_base: bool = False, name: str | None = None, source: str | None = None) -> RobotModel:
    """Load a URDF given as text (see :func:`load_urdf`).

    Parameters
    ----------
    text : str
        The URDF document.
    floating_base : bool
        Attach the root link to the world by a free-flyer joint.
    name : str, optional
        Model name (default: the URDF's robot name).
    source : str, optional
        Where the text came from, for error messages and :attr:`RobotModel.source`.
    """
    if not isinstance(text, str):
        raise TypeError(f"URDF text must be a str, got {type(text).__name__}")
    where = source or "<URDF string>"
    root = _parse_urdf(text, where)
    pin = pinocchio()
    try:
        if floating_base:
            model = pin.buildModelFromXML(text, pin.JointModelFreeFlyer())
        else:
            model = pin.buildModelFromXML(text)
    except (RuntimeError, ValueError) as exc:
        raise RobotDescriptionError(f"{where}: Pinocchio could not build the model: {exc}") from None
    return from_pinocchio(model, name=name or root.get("name") or model.name, floating_base=floating_base, source=source)


def from_pinocchio(model, *, name: str | None = None, floating_base: bool | None = None, source: str | None = None) -> RobotModel:
    """Wrap an existing ``pinocchio.Model`` (it is copied, so later edits do not leak in).

    Parameters
    ----------
    model : pinocchio.Model
        The model to wrap.
    name : str, optional
        Model name (default: the Pinocchio model's).
    floating_base : bool, optional
        Whether joint 1 is a free flyer (default: detected from joint 1).
    source : str, optional
        Where the model came from.
    """
    pin = pinocchio()
    if not isinstance(model, pin.Model):
        raise TypeError(f"expected a pinocchio.Model, got {type(model).__name__}")
    m = pin.Model(model)
    fb = (m.njoints > 1 and m.joints[1].shortname() == "JointModelFreeFlyer") if floating_base is None else bool(floating_base)
    if fb and not (m.njoints > 1 and m.joints[1].shortname() == "JointModelFreeFlyer"):
        raise RobotDescriptionError(f"model {name or m.name!r}: floating_base=True but joint 1 is not a free flyer")
    return RobotModel(model=m, name=name or m.name or "robot", floating_base=fb, source=source)


@dataclass
class _Workspace:
    data: object
    stamp: int = 0


@dataclass(frozen=True, eq=False)
class RobotModel:
    """A rigid multibody system described by a kinematic tree (Pinocchio model).

    Attributes
    ----------
    model : pinocchio.Model
    name : str
    floating_base : bool
        True when joint 1 is a free flyer (the first 6 velocity coordinates are
        the base twist in the base frame, the first 7 configuration entries its
        position and unit quaternion).
    source : str or None
        The file it was loaded from.
    """

    model: Any  # a pinocchio.Model; pinocchio ships no type information
    name: str
    floating_base: bool = False
    source: str | None = None
    _ws: _Workspace = field(default=None, init=False, repr=False)  # type: ignore[assignment]

    def __post_init__(self) -> None:
        object.__setattr__(self, "_ws", _Workspace(self.model.createData()))

    # ---------------------------------------------------------------- sizes and names
    @property
    def nq(self) -> int:
        """Size of a configuration q (nq = nv + 1 per quaternion)."""
        return int(self.model.nq)

    @property
    def nv(self) -> int:
        """Number of velocity coordinates (degrees of freedom)."""
        return int(self.model.nv)

    @cached_property
    def joint_names(self) -> tuple[str, ...]:
        """Names of the joints (without Pinocchio's 'universe')."""
        return tuple(self.model.names)[1:]

    @cached_property
    def frame_names(self) -> tuple[str, ...]:
        return tuple(f.name for f in self.model.frames)

    @cached_property
    def velocity_names(self) -> tuple[str, ...]:
        """One name per velocity coordinate (joint name, or base_vx ... base_wz for a free flyer)."""
        out: list[str] = []
        for j in range(1, self.model.njoints):
            nm, nvj = self.model.names[j], self.model.joints[j].nv
            if self.model.joints[j].shortname() == "JointModelFreeFlyer":
                out += [f"{nm}_{c}" for c in ("vx", "vy", "vz", "wx", "wy", "wz")]
            else:
                out += [nm] if nvj == 1 else [f"{nm}_{k}" for k in range(nvj)]
        return tuple(out)

    @cached_property
    def configuration_names(self) -> tuple[str, ...]:
        """One name per configuration entry (nq of them): the joint name for a 1-DOF joint,
        base_x ... base_qw for a free flyer, j_cos, j_sin for a continuous (unit-circle) joint."""
        out: list[str] = []
        for j in range(1, self.model.njoints):
            nm, jm = self.model.names[j], self.model.joints[j]
            if jm.shortname() == "JointModelFreeFlyer":
                out += [f"{nm}_{c}" for c in ("x", "y", "z", "qx", "qy", "qz", "qw")]
            elif jm.nq == 2 and jm.nv == 1:
                out += [f"{nm}_cos", f"{nm}_sin"]
            else:
                out += [nm] if jm.nq == 1 else [f"{nm}_{k}" for k in range(jm.nq)]
        return tuple(out)

    @cached_property
    def is_euclidean(self) -> bool:
        """True when q ⊕ v is plain addition (every joint 1-D revolute or prismatic)."""
        return all(
            self.model.joints[j].nq == self.model.joints[j].nv == 1
            and not self.model.joints[j].shortname().startswith("JointModelRUB")
            for j in range(1, self.model.njoints)
        )

    def frame_id(self, name: str) -> int:
        """Index of frame ``name``.

        Raises
        ------
        UnknownNameError
            With the closest frame names.
        """
        if not isinstance(name, str) or not self.model.existFrame(name):
            raise unknown_name("frame", name, self.frame_names, self.name)
        return int(self.model.getFrameId(name))

    def joint_id(self, name: str) -> int:
        """Index of joint ``name`` (1 ... njoints - 1)."""
        if not isinstance(name, str) or not self.model.existJointName(name) or name == "universe":
            raise unknown_name("joint", name, self.joint_names, self.name)
        return int(self.model.getJointId(name))

    def joint_velocity_index(self, name: str) -> int:
        """Index into v of a one-degree-of-freedom joint."""
        j = self.joint_id(name)
        if self.model.joints[j].nv != 1:
            raise ShapeError(
                f"joint {name!r} has {self.model.joints[j].nv} degrees of freedom; "
                "a joint-coordinate constraint needs a 1-DOF (revolute or prismatic) joint"
            )
        return int(self.model.joints[j].idx_v)

    @cached_property
    def actuated_velocity_indices(self) -> np.ndarray:
        """Indices of v driven by joint motors (everything but a free-flyer base)."""
        return np.arange(6 if self.floating_base else 0, self.nv)

    @cached_property
    def unactuated_velocity_indices(self) -> np.ndarray:
        """Indices of v of the free-flyer base (empty for a fixed base)."""
        return np.arange(6 if self.floating_base else 0)

    def input_matrix(self) -> np.ndarray:
        """B_u = [0; I], shape (nv, nv - 6), for a floating base; I for a fixed base (Eq. (29))."""
        idx = self.actuated_velocity_indices
        B = np.zeros((self.nv, idx.size))
        B[idx, np.arange(idx.size)] = 1.0
        return B

    # ---------------------------------------------------------------- configurations
    def neutral(self) -> np.ndarray:
        """The neutral configuration (identity quaternion, zero joint angles)."""
        return np.array(pinocchio().neutral(self.model), dtype=float)

    @cached_property
    def _unit_blocks(self) -> tuple[tuple[str, slice], ...]:
        blocks = []
        for j in range(1, self.model.njoints):
            jm = self.model.joints[j]
            sn, iq = jm.shortname(), jm.idx_q
            if sn == "JointModelFreeFlyer":
                blocks.append((self.model.names[j], slice(iq + 3, iq + 7)))
            elif sn == "JointModelSpherical":
                blocks.append((self.model.names[j], slice(iq, iq + 4)))
            elif sn.startswith("JointModelRUB") or sn == "JointModelPlanar":
                s = iq + (2 if sn == "JointModelPlanar" else 0)
                blocks.append((self.model.names[j], slice(s, s + 2)))
        return tuple(blocks)

    def check_configuration(self, q: object, *, atol: float = 1e-9) -> np.ndarray:
        """q as a float array after checking its size and its unit quaternions / (cos, sin) pairs.

        Raises
        ------
        ShapeError
            q has not nq entries.
        ConfigurationError
            A quaternion (or a (cos θ, sin θ) pair) is not of unit norm within ``atol``,
            or q has NaN/inf.
        """
        qa = np.asarray(q, dtype=float)
        if qa.shape != (self.nq,):
            raise ShapeError(f"{self.name}: configuration q must have shape ({self.nq},) (nq; nv = {self.nv}), got {qa.shape}")
        if not np.all(np.isfinite(qa)):
            raise ConfigurationError(f"{self.name}: configuration q has NaN/inf at {np.flatnonzero(~np.isfinite(qa)).tolist()}")
        for nm, sl in self._unit_blocks:
            nrm = float(np.linalg.norm(qa[sl]))
            if abs(nrm - 1.0) > atol:
                raise ConfigurationError(
                    f"{self.name}: the {'quaternion' if sl.stop - sl.start == 4 else '(cos, sin) pair'} of joint "
                    f"{nm!r} (q[{sl.start}:{sl.stop}] = {qa[sl].tolist()}) has norm {nrm:.12g}, not 1 "
                    f"(tolerance {atol:.0e}); normalize it, or build q with RobotModel.integrate / neutral"
                )
        return qa

    def check_velocity(self, v: object, what: str = "velocity v") -> np.ndarray:
        va = np.asarray(v, dtype=float)
        if va.shape != (self.nv,):
            raise ShapeError(f"{self.name}: {what} must have shape ({self.nv},) (nv), got {va.shape}")
        if not np.all(np.isfinite(va)):
            raise ConfigurationError(f"{self.name}: {what} has NaN/inf at {np.flatnonzero(~np.isfinite(va)).tolist()}")
        return va

    def integrate(self, q: np.ndarray, v: np.ndarray, dt: float = 1.0) -> np.ndarray:
        """q ⊕ (v dt) on the configuration manifold (Pinocchio ``integrate``)."""
        if self.is_euclidean:
            return np.asarray(q, float) + dt * np.asarray(v, float)
        return np.array(pinocchio().integrate(self.model, np.asarray(q, float), dt * np.asarray(v, float)))

    def difference(self, q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
        """q₁ ⊖ q₀, the tangent vector (size nv) with q₀ ⊕ (q₁ ⊖ q₀) = q₁."""
        if self.is_euclidean:
            return np.asarray(q1, float) - np.asarray(q0, float)
        return np.array(pinocchio().difference(self.model, np.asarray(q0, float), np.asarray(q1, float)))

    def integrate_jacobian(self, q: np.ndarray, dv: np.ndarray) -> np.ndarray:
        """∂(q ⊕ dv)/∂dv, shape (nv, nv): maps d(dv)/dt to the velocity at q ⊕ dv (used by RKMK)."""
        if self.is_euclidean:
            return np.eye(self.nv)
        pin = pinocchio()
        return np.array(pin.dIntegrate(self.model, np.asarray(q, float), np.asarray(dv, float), pin.ARG1))

    # ---------------------------------------------------------------- dynamics terms
    @property
    def _data(self):
        return self._ws.data

    def _bump(self) -> int:
        self._ws.stamp += 1
        return self._ws.stamp

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """M(q), shape (nv, nv), by CRBA (both triangles filled)."""
        pin = pinocchio()
        self._bump()
        M = np.array(pin.crba(self.model, self._data, np.asarray(q, float))).reshape(self.nv, self.nv)
        il = self._tril
        M[il] = M.T[il]  # CRBA fills the upper triangle
        return M

    @cached_property
    def _zero_v(self) -> np.ndarray:
        return np.zeros(self.nv)

    @cached_property
    def _tril(self) -> tuple[np.ndarray, np.ndarray]:
        return np.tril_indices(self.nv, -1)

    def bias_force(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """h(q, v) = C(q, v) v + g(q) by RNEA, shape (nv,); Q_b = B τ - h (Eq. (1))."""
        self._bump()
        return np.array(pinocchio().nonLinearEffects(self.model, self._data, np.asarray(q, float), np.asarray(v, float)))

    def inverse_dynamics(self, q: np.ndarray, v: np.ndarray, vdot: np.ndarray) -> np.ndarray:
        """τ = M(q) v̇ + h(q, v) by RNEA (no constraint forces), shape (nv,)."""
        self._bump()
        return np.array(
            pinocchio().rnea(self.model, self._data, np.asarray(q, float), np.asarray(v, float), np.asarray(vdot, float))
        )

    @cached_property
    def _free_model(self):
        """Copy of the model without gravity: ABA at v = 0 then gives M⁻¹ x in O(N)."""
        pin = pinocchio()
        m = pin.Model(self.model)
        m.gravity = pin.Motion.Zero()
        return m, m.createData()

    def aba(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """Unconstrained acceleration M⁻¹ (τ - h) by the articulated-body algorithm, O(N)."""
        self._bump()
        return np.array(
            pinocchio().aba(self.model, self._data, np.asarray(q, float), np.asarray(v, float), np.asarray(tau, float))
        )

    def minv_times(self, q: np.ndarray, X: np.ndarray) -> np.ndarray:
        """M(q)⁻¹ X for X of shape (nv,) or (nv, k), by k articulated-body passes (O(N) each)."""
        pin = pinocchio()
        m, d = self._free_model
        q = np.asarray(q, float)
        X = np.asarray(X, float)
        z = np.zeros(self.nv)
        if X.ndim == 1:
            return np.array(pin.aba(m, d, q, z, X))
        out = np.empty_like(X)
        for k in range(X.shape[1]):
            out[:, k] = pin.aba(m, d, q, z, np.ascontiguousarray(X[:, k]))
        return out

    def kinematics(self, q: np.ndarray, v: np.ndarray | None = None) -> "Kinematics":
        """Frame placements, Jacobians and classical accelerations at (q, v) with v̇ = 0."""
        pin = pinocchio()
        q = np.asarray(q, float)
        vv = np.zeros(self.nv) if v is None else np.asarray(v, float)
        d = self._data
        stamp = self._bump()
        pin.forwardKinematics(self.model, d, q, vv, self._zero_v)
        pin.computeJointJacobians(self.model, d)  # from the joint placements just computed
        return Kinematics(robot=self, stamp=stamp, q=q.copy())

    def energy(self, q: np.ndarray, v: np.ndarray) -> float:
        """Kinetic + gravitational potential energy (Pinocchio's conventions: V = -m gᵀ c)."""
        pin = pinocchio()
        self._bump()
        T = pin.computeKineticEnergy(self.model, self._data, np.asarray(q, float), np.asarray(v, float))
        V = pin.computePotentialEnergy(self.model, self._data, np.asarray(q, float))
        return float(T + V)

    def __repr__(self) -> str:
        base = "floating" if self.floating_base else "fixed"
        return f"RobotModel({self.name!r}, {base} base, nq={self.nq}, nv={self.nv}, joints={len(self.joint_names)})"


@dataclass(frozen=True, eq=False)
class Kinematics:
    """Frame quantities at one (q, v), read from the model's workspace.

    All vectors are in the world frame at the frame's origin (Pinocchio's
    LOCAL_WORLD_ALIGNED): a Jacobian is [linear; angular], shape (6, nv), and
    :meth:`drift` is the classical acceleration at v̇ = 0, i.e. J̇ v for the
    linear part (ω × v terms included) and the angular part.

    Parameters
    ----------
    robot : RobotModel
        The model whose workspace holds the quantities.
    stamp : int
        The workspace's evaluation counter when they were computed; reading after a
        newer evaluation raises (the workspace is shared).
    q : ndarray, shape (nq,)
        The configuration they belong to.
    """

    robot: RobotModel
    stamp: int
    q: np.ndarray = field(repr=False, default=None)  # type: ignore[arg-type]

    def _check(self) -> None:
        if self.robot._ws.stamp != self.stamp:
            raise RuntimeError(
                "this Kinematics snapshot is stale: the model was evaluated again since; call robot.kinematics(q, v) again"
            )

    def placement(self, frame: int) -> tuple[np.ndarray, np.ndarray]:
        """(R, p): rotation (3, 3) and position (3,) of the frame in the world."""
        self._check()
        M = pinocchio().updateFramePlacement(self.robot.model, self.robot._data, frame)
        return np.array(M.rotation), np.array(M.translation)

    def jacobian(self, frame: int) -> np.ndarray:
        """Frame Jacobian, shape (6, nv): [ṗ; ω] = J v, world axes."""
        self._check()
        pin = pinocchio()
        # (eigenpy returns a 6 x 1 Jacobian as a vector: keep the matrix shape)
        return np.array(
            pin.getFrameJacobian(self.robot.model, self.robot._data, frame, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        ).reshape(6, self.robot.nv)

    def drift(self, frame: int) -> np.ndarray:
        """Classical acceleration [p̈; ω̇] at v̇ = 0, shape (6,), world axes (J̇ v)."""
        self._check()
        pin = pinocchio()
        a = pin.getFrameClassicalAcceleration(self.robot.model, self.robot._data, frame, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        return np.concatenate([a.linear, a.angular])

    def velocity(self, frame: int) -> np.ndarray:
        """[ṗ; ω] of the frame, shape (6,), world axes."""
        self._check()
        pin = pinocchio()
        w = pin.getFrameVelocity(self.robot.model, self.robot._data, frame, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        return np.concatenate([w.linear, w.angular])
