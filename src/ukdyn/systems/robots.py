"""Gallery entries for robots loaded from URDF (the ``ukdyn.multibody`` backend, extra ``ukdyn[robots]``).

``run_robot_demo(name, out_dir)`` simulates one scenario with the Lie-group RK4 and the
Udwadia–Kalaba dynamics on Pinocchio's quantities, and writes into ``out_dir``:

* ``animation.gif``      links (joint to joint, joint to end frames), frame axes, contacts
* ``torques.png``        joint torques u(t) (UEP inverse dynamics for the quadrupeds)
* ``contact_forces.png`` contact / loop forces f(t) = -λ (world axes)
* ``drift.png``          max |position residual| and |A v - c| of every constraint
* ``tracking.png``       prescribed versus simulated base position (quadrupeds)
* ``summary.json``       drift, tracking, torque, force, energy and timing numbers
* ``report.html``        the figures and the summary in one self-contained page

Entries: ``four-bar`` (shipped parallelogram linkage, passive), ``quadruped`` (shipped box
quadruped on four point feet, base following a prescribed motion by UEP torques), and, with
``example-robot-data`` installed, ``solo12`` (the same on the real robot) and ``panda-chain``
(the 7-joint arm, fingers locked, its hand holding a fixed handle: a closed chain,
gravity-compensated, moving by inertia).
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Callable, Literal, Sequence

import numpy as np

from ..errors import ModelError
from ..io import atomic_output_dir, check_output_dir, write_json

if TYPE_CHECKING:  # the multibody backend needs the optional extra ukdyn[robots]
    from ..multibody import ConstraintSet, FrameConstraint, RobotModel

__all__ = ["ROBOT_DEMOS", "RobotScenario", "run_robot_demo", "simulate_robot_demo"]


@dataclass(frozen=True, eq=False)
class RobotScenario:
    """One robot gallery entry, ready to simulate."""

    name: str
    description: str
    robot: RobotModel
    constraints: ConstraintSet | Sequence[FrameConstraint]
    q0: np.ndarray
    v0: np.ndarray
    controller: Callable | None = None
    t_final: float = 10.0
    dt: float = 0.01
    view: tuple[float, float] = (20.0, -60.0)
    base_frame: str | None = None
    base_reference: Callable | None = None
    energy: Callable | None = None
    """Conserved energy ``(q, v) -> float`` (None when the inputs do work)."""
    notes: dict = field(default_factory=dict)


def _smooth(a: float, w: float, t: float) -> tuple[float, float, float]:
    """a (1 - cos w t) / 2 and its two derivatives (zero rate at t = 0)."""
    return a * (1 - np.cos(w * t)) / 2, a * w * np.sin(w * t) / 2, a * w * w * np.cos(w * t) / 2


def _quadruped_scenario(robot, q0, feet, base_frame, name, description) -> RobotScenario:
    from ..multibody import ConstraintSet, PointContact
    from ..multibody.tasks import FrameTask
    from ..multibody.uep import inverse_dynamics

    cs = ConstraintSet(robot, [PointContact(robot, f, q=q0) for f in feet])
    p0 = robot.kinematics(q0).placement(robot.frame_id(base_frame))[1]

    def position(t):
        y, z = _smooth(0.04, 2.0, t), _smooth(-0.05, 3.0, t)
        return p0 + np.array([0.0, y[0], z[0]]), np.array([0.0, y[1], z[1]]), np.array([0.0, y[2], z[2]])

    def orientation(t):
        th, dth, ddth = _smooth(0.12, 2.0, t)
        c, s = np.cos(th), np.sin(th)
        R = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])  # pitch about the world y axis
        return R, np.array([0.0, dth, 0.0]), np.array([0.0, ddth, 0.0])

    task = ConstraintSet(robot, [FrameTask(robot, base_frame, position=position, orientation=orientation, kp=100.0, kd=20.0)])
    B = robot.input_matrix()
    reports: list = []

    def controller(t, q, v):
        res = inverse_dynamics(robot, q, v, contacts=cs, tasks=task, t=t, check=False)
        reports.append(float(res.report.relative_residual[0]))
        res.report.raise_if_infeasible()
        return B @ res.u

    return RobotScenario(
        name=name,
        description=description,
        robot=robot,
        constraints=cs,
        q0=q0,
        v0=np.zeros(robot.nv),
        controller=controller,
        t_final=10.0,
        dt=0.01,
        base_frame=base_frame,
        base_reference=position,
        notes={"uep_residuals": reports},
    )


def _box_quadruped() -> RobotScenario:
    """Robot (URDF): box quadruped on four point feet, base follows a prescribed motion, UEP torques."""
    from ..multibody import box_quadruped

    r = box_quadruped()
    q = r.neutral()
    for leg in ("FL", "FR", "HL", "HR"):
        q[r.model.joints[r.joint_id(leg + "_HFE")].idx_q] = 0.6
        q[r.model.joints[r.joint_id(leg + "_KFE")].idx_q] = -1.2
    q[2] = 0.35
    return _quadruped_scenario(
        r,
        q,
        ("FL_foot", "FR_foot", "HL_foot", "HR_foot"),
        "trunk",
        "quadruped",
        "box-legged quadruped (shipped URDF) on four point feet; the trunk follows a "
        "prescribed sway, squat and pitch; joint torques by the UEP (B_u = [0; I])",
    )


def _solo12() -> RobotScenario:
    """Robot (example-robot-data): Solo-12 on four feet, base follows a prescribed motion, UEP torques."""
    from ..multibody import example_robot

    r = example_robot("solo12")
    q = r.neutral()
    for j in r.joint_names[1:]:
        idx = r.model.joints[r.joint_id(j)].idx_q
        front = j.startswith("F")
        if j.endswith("HFE"):
            q[idx] = 0.8 if front else -0.8
        elif j.endswith("KFE"):
            q[idx] = -1.6 if front else 1.6
    q[2] = 0.25
    return _quadruped_scenario(
        r,
        q,
        ("FL_FOOT", "FR_FOOT", "HL_FOOT", "HR_FOOT"),
        "base_link",
        "solo12",
        "Solo-12 (example-robot-data) standing on four feet; the base follows a "
        "prescribed sway, squat and pitch; joint torques by the UEP (B_u = [0; I])",
    )


def _four_bar() -> RobotScenario:
    """Robot (URDF): planar four-bar linkage closed by a loop constraint, swinging under gravity."""
    from ..multibody import LoopConstraint, four_bar

    r = four_bar()
    th = np.pi / 2 - 0.7
    loop = LoopConstraint(r, "coupler_tip", "rocker_tip", kind="hinge", axis=(0, 1, 0))
    return RobotScenario(
        name="four-bar",
        description="planar parallelogram four-bar (shipped URDF), loop "
        "closed by a 5-row hinge constraint of rank 2, swinging under gravity",
        robot=r,
        constraints=[loop],
        q0=np.array([th, -th, th]),
        v0=np.zeros(3),
        t_final=10.0,
        dt=0.01,
        view=(0.0, -90.0),
        energy=r.energy,
    )


def _panda_chain() -> RobotScenario:
    """Robot (example-robot-data): Panda arm whose hand holds a fixed handle (closed chain)."""
    from ..multibody import JointConstraint, PointContact, example_robot

    r = example_robot("panda")
    q0 = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785, 0.02, 0.02])
    hold = PointContact(r, "panda_hand_tcp", q=q0, name="handle")
    fingers = [JointConstraint(r, {f"panda_finger_joint{i}": 1.0}, value=0.02, name=f"finger {i} locked") for i in (1, 2)]
    v0 = np.zeros(r.nv)
    v0[0], v0[2] = 0.6, -0.6  # shoulder and upper-arm rotation: the elbow swings, the hand stays
    from ..multibody import ConstraintSet, project_state

    cs = ConstraintSet(r, [hold, *fingers])
    q0, v0 = project_state(r, cs, 0.0, q0, v0)

    def gravity_compensation(t, q, v):  # τ = g(q): the chain then moves by inertia only
        return r.bias_force(q, np.zeros(r.nv))

    def kinetic(q, v):  # with τ = g(q) the kinetic energy is conserved (constraint forces do no work)
        return 0.5 * float(v @ r.mass_matrix(q) @ v)

    return RobotScenario(
        name="panda-chain",
        description="Franka Panda (example-robot-data), fingers locked "
        "(joint constraints), hand holding a fixed handle (3-D loop to the world): a closed "
        "chain with 4 degrees of freedom, gravity-compensated (τ = g(q)), moving by inertia",
        robot=r,
        constraints=cs,
        q0=q0,
        v0=v0,
        controller=gravity_compensation,
        t_final=6.0,
        dt=0.01,
        view=(25.0, -50.0),
        energy=kinetic,
    )


ROBOT_DEMOS: dict[str, Callable[[], RobotScenario]] = {
    "four-bar": _four_bar,
    "quadruped": _box_quadruped,
    "solo12": _solo12,
    "panda-chain": _panda_chain,
}
"""Robot gallery entries by name (``solo12`` and ``panda-chain`` need example-robot-data)."""


def simulate_robot_demo(
    sc: RobotScenario, *, t_final: float | None = None, dt: float | None = None, stabilization: str = "projection"
):
    """Simulate one scenario; returns the SimulationResult and the summary dict."""
    from ..multibody import ConstraintSet, simulate

    if stabilization not in ("none", "projection"):
        raise ModelError(f"robot gallery entries support stabilization 'none' or 'projection', got {stabilization!r}")
    T = sc.t_final if t_final is None else float(t_final)
    h = sc.dt if dt is None else float(dt)
    r = sc.robot
    cs = sc.constraints if isinstance(sc.constraints, ConstraintSet) else ConstraintSet(r, sc.constraints)
    tic = time.perf_counter()
    mode: Literal["none", "projection"] = "none" if stabilization == "none" else "projection"
    res = simulate(r, sc.q0, sc.v0, constraints=cs, t_final=T, dt=h, controller=sc.controller, stabilization=mode)
    summary: dict = {
        "name": sc.name,
        "description": sc.description,
        "robot": r.name,
        "nq": r.nq,
        "nv": r.nv,
        "t_final": T,
        "dt": h,
        "steps": int(res.t.size - 1),
        "stabilization": stabilization,
        "simulation_seconds": time.perf_counter() - tic,
        "constraints": {k: int(v) for k, v in cs.groups.items()},
        "max_position_drift": float(np.abs(res.residual_f).max()) if res.residual_f is not None else 0.0,
        "max_velocity_drift": float(np.abs(res.residual_g).max()) if res.residual_g is not None else 0.0,
        "max_acceleration_residual": float(res.residual_acc.max()),
    }
    if sc.energy is not None:
        E = np.array([sc.energy(q, v) for q, v in zip(res.q, res.qd)])
        summary["energy_error"] = float(np.max(np.abs(E - E[0])))
        summary["energy_initial"] = float(E[0])
    if res.u is not None:
        u = res.u[:, r.actuated_velocity_indices]
        summary["max_abs_torque"] = float(np.abs(u).max())
    if sc.base_frame is not None and sc.base_reference is not None:
        fid = r.frame_id(sc.base_frame)
        p = np.array([r.kinematics(q).placement(fid)[1] for q in res.q])
        pd = np.array([sc.base_reference(t)[0] for t in res.t])
        summary["base_tracking_error"] = float(np.linalg.norm(p - pd, axis=1).max())
        forces = _forces(cs, res)
        summary["min_normal_force"] = float(min(f[:, 2].min() for f in forces.values()))
    if "uep_residuals" in sc.notes and sc.notes["uep_residuals"]:
        summary["max_uep_relative_residual"] = float(max(sc.notes["uep_residuals"]))
    return res, summary


def _forces(cs, res) -> dict[str, np.ndarray]:
    """Force of each frame constraint (contact, loop, weld) on the robot, f = -λ (world axes),
    time-major; joint constraints (generalized forces, not world vectors) are left out."""
    from ..multibody import JointConstraint, RollingWheel

    return {
        c.name: -res.lam[:, cs.slices[c.name]]
        for c in cs.constraints
        if not isinstance(c, (JointConstraint, RollingWheel)) and c.n_rows >= 3
    }


def _segments(robot, q) -> tuple[list[np.ndarray], list[np.ndarray], list[np.ndarray]]:
    """Drawing of the robot at q: link segments (joint to child joint, joint to its end frames),
    joint origins, and "ground/trunk" polylines (the fixed pivots of a fixed base, or the
    outline through the joints carried by a floating base)."""
    pin = __import__("ukdyn.multibody._pin", fromlist=["pinocchio"]).pinocchio()
    m, d = robot.model, robot.model.createData()
    pin.framesForwardKinematics(m, d, q)
    segs, pts = [], []
    for j in range(1, m.njoints):
        b = np.array(d.oMi[j].translation)
        pts.append(b)
        if m.parents[j] > 0 and not (robot.floating_base and m.parents[j] == 1):
            segs.append(np.vstack([np.array(d.oMi[m.parents[j]].translation), b]))
    for f in m.frames:
        if f.parentJoint == 0 or (robot.floating_base and f.parentJoint == 1):
            continue
        a = np.array(d.oMi[f.parentJoint].translation)
        b = np.array(d.oMf[m.getFrameId(f.name)].translation)
        if np.linalg.norm(b - a) > 1e-6:
            segs.append(np.vstack([a, b]))
    hub = 1 if robot.floating_base else 0
    ring = [np.array(d.oMi[j].translation) for j in range(1, m.njoints) if m.parents[j] == hub]
    if not robot.floating_base and len(ring) == 1:  # a single-rooted arm: draw its pedestal
        segs.append(np.vstack([np.array(d.oMi[0].translation), ring[0]]))
    outlines = []
    if len(ring) >= 2:
        P = np.array(ring)
        R = np.array(d.oMi[hub].rotation)
        loc = (P - np.array(d.oMi[hub].translation)) @ R  # order around the hub's z axis
        order = np.argsort(np.arctan2(loc[:, 1], loc[:, 0]))
        P = P[order]
        outlines.append(np.vstack([P, P[:1]]) if len(ring) > 2 else P)
    return segs, pts, outlines


def _plots(sc: RobotScenario, res, summary: dict, out, *, animation: bool, fps: int) -> list[str]:
    import matplotlib.pyplot as plt  # the backend is the caller's (the CLI picks Agg)
    from matplotlib.animation import FuncAnimation, PillowWriter

    from ..multibody import ConstraintSet

    r = sc.robot
    cs = sc.constraints if isinstance(sc.constraints, ConstraintSet) else ConstraintSet(r, sc.constraints)
    files: list[str] = []

    def save(fig, name, rect=None):
        fig.tight_layout(rect=rect)
        fig.savefig(out / name, dpi=100)
        plt.close(fig)
        files.append(name)

    if res.u is not None:
        idx = r.actuated_velocity_indices
        fig, ax = plt.subplots(figsize=(8, 4.5))
        for k, i in enumerate(idx):
            ax.plot(res.t, res.u[:, i], label=r.velocity_names[i], color=plt.cm.tab20(k % 20))
        how = "UEP inverse dynamics" if sc.base_frame is not None else "gravity compensation τ = g(q)"
        unit = _torque_unit(r, idx)
        what = "joint torque" if unit == "N m" else "joint force" if unit == "N" else "joint torque / force"
        ax.set(xlabel="t [s]", ylabel=f"{what} u [{unit}]", title=f"{sc.name}: joint torques ({how})")
        ax.legend(fontsize=7, ncol=4, loc="upper right")
        ax.grid(alpha=0.3)
        save(fig, "torques.png")

    forces = _forces(cs, res)
    if forces:
        fig, axes = plt.subplots(1, 3, figsize=(11, 3.8), sharex=True)
        for k, (nm, f) in enumerate(forces.items()):
            for c in range(min(3, f.shape[1])):
                axes[c].plot(res.t, f[:, c], label=nm, color=plt.cm.tab10(k % 10))
        scale = max(float(np.abs(f[:, :3]).max()) for f in forces.values()) or 1.0
        for c, lab in enumerate(("x", "y", "z")):
            axes[c].set(xlabel="t [s]", title=f"force along world {lab} [N]")
            axes[c].grid(alpha=0.3)
            if max(float(np.abs(f[:, c]).max()) for f in forces.values() if f.shape[1] > c) < 1e-9 * scale:
                axes[c].set_ylim(-0.05 * scale, 0.05 * scale)  # round-off only: do not zoom into noise
                axes[c].text(0.5, 0.6, "zero (round-off)", ha="center", transform=axes[c].transAxes)
        axes[0].legend(fontsize=7)
        fig.suptitle(f"{sc.name}: contact and loop forces on the robot, f = -λ (Eq. (21))")
        save(fig, "contact_forces.png")

    from ..plotting import LOG_FLOOR, _floor_footnote, _floor_note, _log_with_floor

    fig, ax = plt.subplots(figsize=(7, 4))
    clipped = False
    if res.residual_f is not None:
        clipped |= _log_with_floor(ax, res.t, np.abs(res.residual_f).max(axis=1), label="max |position residual| [m, rad]")
        clipped |= _log_with_floor(ax, res.t, np.abs(res.residual_g).max(axis=1), label="max |A v - c| [m/s, rad/s]")
    if sc.energy is not None:
        E = np.array([sc.energy(q, v) for q, v in zip(res.q, res.qd)])
        clipped |= _log_with_floor(ax, res.t, np.abs(E - E[0]), label="|E - E0| [J]")
    ax.set(xlabel="t [s]", ylabel="residual (log scale)", title=f"{sc.name}: constraint drift ({summary['stabilization']})")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, which="both")
    if clipped:  # exact zeros and round-off below the floor: say so instead of drawing an unexplained 1e-18
        _floor_note(ax)
        _floor_footnote(fig, LOG_FLOOR)
    save(fig, "drift.png", rect=(0, 0.04, 1, 1) if clipped else None)

    if sc.base_frame is not None and sc.base_reference is not None:
        fid = r.frame_id(sc.base_frame)
        p = np.array([r.kinematics(q).placement(fid)[1] for q in res.q])
        pd = np.array([sc.base_reference(t)[0] for t in res.t])
        p0 = pd[0].copy()
        fig, ax = plt.subplots(figsize=(7, 4))
        for c, lab in enumerate("xyz"):
            ax.plot(res.t, p[:, c] - p0[c], color=f"C{c}", alpha=0.5, lw=4, label=f"{lab} simulated")
            ax.plot(res.t, pd[:, c] - p0[c], "--", color="k" if c == 0 else f"C{c}", lw=1.2, label=f"{lab} prescribed")
        ax.set(
            xlabel="t [s]",
            ylabel="base displacement from the start [m]",
            title=f"{sc.name}: base motion (max error {summary['base_tracking_error']:.1e} m)",
        )
        ax.legend(fontsize=7, ncol=3)
        ax.grid(alpha=0.3)
        save(fig, "tracking.png")

    if animation:
        stride = max(1, int(round(1.0 / (fps * (res.t[1] - res.t[0])))))
        frames = list(range(0, res.t.size, stride))
        allp = np.vstack(
            [np.vstack(_segments(r, res.q[i])[0] + _segments(r, res.q[i])[1]) for i in frames[:: max(1, len(frames) // 10)]]
        )
        lo, hi = allp.min(axis=0), allp.max(axis=0)
        c, half = (lo + hi) / 2, max(float(np.max(hi - lo)) / 2, 0.05) * 1.15
        fig = plt.figure(figsize=(5.5, 5.5))
        ax = fig.add_subplot(111, projection="3d")
        ax.view_init(elev=sc.view[0], azim=sc.view[1])
        contact_frames = [getattr(k, "frame", None) for k in cs.constraints]
        contact_frames += [getattr(k, "frame_a", None) for k in cs.constraints]
        cids = [r.frame_id(f) for f in contact_frames if f]

        def draw(k):
            ax.cla()
            ax.set_xlim(c[0] - half, c[0] + half)
            ax.set_ylim(c[1] - half, c[1] + half)
            ax.set_zlim(c[2] - half, c[2] + half)
            ax.set(xlabel="x [m]", ylabel="y [m]", zlabel="z [m]")
            if abs(sc.view[0]) < 1e-9 and abs(abs(sc.view[1]) - 90.0) < 1e-9:  # side view along y
                ax.set_yticks([])
                ax.set_ylabel("")
                ax.zaxis.labelpad = 14  # clear of the z tick labels, which the view puts beside it
                ax.set_box_aspect(None, zoom=1.3)  # a planar view leaves the depth axis empty: use the room
            segs, pts, outlines = _segments(r, res.q[k])
            for s_ in segs:
                ax.plot(s_[:, 0], s_[:, 1], s_[:, 2], "-", color="0.25", lw=2.5)
            for s_ in outlines:  # trunk outline (floating base) or ground between fixed pivots
                ax.plot(s_[:, 0], s_[:, 1], s_[:, 2], "-" if r.floating_base else "--", color="C1", lw=2)
            P = np.array(pts)
            ax.scatter(P[:, 0], P[:, 1], P[:, 2], s=12, color="C0")
            kin = r.kinematics(res.q[k])
            for fid in cids:
                p = kin.placement(fid)[1]
                ax.scatter([p[0]], [p[1]], [p[2]], s=40, color="C3", marker="s")
            if sc.base_frame is not None:  # frame axes of the base (red x, green y, blue z)
                R, p = kin.placement(r.frame_id(sc.base_frame))
                for a in range(3):
                    e = p + 0.6 * half * 0.25 * R[:, a]
                    ax.plot([p[0], e[0]], [p[1], e[1]], [p[2], e[2]], color="rgb"[a], lw=2)
            ax.set_title(f"{sc.name}   t = {res.t[k]:.2f} s\n(red squares: contacts / loop closures)", fontsize=9)
            return []

        anim = FuncAnimation(fig, draw, frames=frames, blit=False)
        anim.save(str(out / "animation.gif"), writer=PillowWriter(fps=fps))
        draw(frames[len(frames) // 2])
        fig.savefig(out / "snapshot.png", dpi=100)
        plt.close(fig)
        files += ["animation.gif", "snapshot.png"]
    _report(sc, summary, out, files)
    return files


def _torque_unit(robot, velocity_indices) -> str:
    """ "N m" when every actuated velocity belongs to a revolute joint, "N" when all are prismatic."""
    m = robot.model
    kinds = set()
    for j in range(1, m.njoints):
        if any(m.idx_vs[j] <= i < m.idx_vs[j] + m.nvs[j] for i in velocity_indices):
            sn = m.joints[j].shortname()
            kinds.add(
                "P"
                if sn.startswith(("JointModelP", "JointModelPrismatic")) and "Planar" not in sn
                else "R"
                if sn.startswith(("JointModelR", "JointModelRevolute"))
                else "?"
            )
    return {frozenset("R"): "N m", frozenset("P"): "N"}.get(frozenset(kinds), "N m or N")


_SUMMARY_UNITS = {
    "t_final": "s",
    "dt": "s",
    "simulation_seconds": "s",
    "max_position_drift": "m, rad",
    "max_velocity_drift": "m/s, rad/s",
    "max_acceleration_residual": "m/s², rad/s²",
    "max_abs_torque": "N m or N",
    "base_tracking_error": "m",
    "min_normal_force": "N",
    "energy_error": "J",
    "energy_initial": "J",
}


def _report(sc: RobotScenario, summary: dict, out, files: list[str]) -> None:
    """``report.html``: the figures and the summary in one self-contained page (as the other gallery entries)."""
    from ..report import ReportFigure, ReportTable, write_html_report

    captions = {
        "snapshot.png": "the robot at mid-run (red squares: contacts and loop closures)",
        "torques.png": "joint torques u(t)",
        "contact_forces.png": "contact and loop forces f = -λ",
        "drift.png": "constraint drift",
        "tracking.png": "prescribed and simulated base position",
    }
    figs = [ReportFigure(out / f, captions[f]) for f in captions if f in files]
    rows = [
        [k, v, _SUMMARY_UNITS.get(k, "–")] for k, v in summary.items() if isinstance(v, (int, float)) and not isinstance(v, bool)
    ]
    rows += [[f"rows of {k}", v, "–"] for k, v in summary.get("constraints", {}).items()]
    if "max_abs_torque" in summary:
        rows = [
            [k, v, _torque_unit(sc.robot, sc.robot.actuated_velocity_indices) if k == "max_abs_torque" else u] for k, v, u in rows
        ]
    table = ReportTable("Summary", ["quantity", "value", "unit"], rows, float_format="{:.4g}")
    settings = {k: v for k, v in summary.items() if isinstance(v, str) and k != "description"}
    write_html_report(out, f"ukdyn gallery: {sc.name}", figs, [table], settings, intro=sc.description)
    files.append("report.html")


def run_robot_demo(
    name: str,
    out_dir: str | os.PathLike,
    *,
    t_final: float | None = None,
    dt: float | None = None,
    stabilization: str = "projection",
    animation: bool = True,
    fps: int = 15,
    overwrite: bool = False,
):
    """Simulate robot gallery entry ``name`` and write figures, animation and summary.

    Returns
    -------
    ukdyn.systems.gallery.GalleryOutput

    Raises
    ------
    ModelError
        Unknown name or stabilization.
    ImportError
        Pinocchio (extra ``ukdyn[robots]``) or example-robot-data missing.
    """
    from .gallery import GalleryOutput

    if name not in ROBOT_DEMOS:
        raise ModelError(f"unknown robot gallery entry {name!r}; choose one of {sorted(ROBOT_DEMOS)}")
    if not (isinstance(fps, int) and fps > 0):
        raise ModelError(f"fps must be a positive integer, got {fps!r}")
    out = check_output_dir(out_dir, overwrite=overwrite)
    sc = ROBOT_DEMOS[name]()
    res, summary = simulate_robot_demo(sc, t_final=t_final, dt=dt, stabilization=stabilization)
    with atomic_output_dir(out, overwrite=overwrite) as tmp:
        files = _plots(sc, res, summary, tmp, animation=animation, fps=fps)
        write_json(tmp / "summary.json", summary)
        files.append("summary.json")
    return GalleryOutput(out_dir=out, files=tuple(files), result=res, summary=summary)
