"""Run a gallery system and write its figures and an animation.

``run_demo(name, out_dir)`` simulates the system (Udwadia–Kalaba forward
dynamics; the UEP tracking law for the underactuated ones), optionally with
constraint stabilization, and writes into ``out_dir``:

* ``motion.png``      q(t)
* ``forces.png``      constraint forces Q_c(t) (Eq. (26))
* ``inputs.png``      u(t) (actuated systems)
* ``drift.png``       ||f||, ||[f'; g]|| and the energy error, each on its own axis
* ``animation.gif``   the motion (matplotlib PillowWriter)
* ``summary.json``    drift, energy and timing numbers
* ``report.html``     the figures and the summary in one self-contained page

The directory is written atomically: everything goes to a temporary sibling
directory that is renamed at the end, so a failure leaves no partial output.
Matplotlib is imported lazily with the Agg backend.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Literal, cast

import numpy as np

from ..errors import ModelError
from ..io import atomic_output_dir, check_output_dir, write_json
from ..model import MechanicalSystem
from ..simulate import SimulationResult, simulate
from . import acrobot, cartpole, nlink, pendulum, rolling_disk, sleigh, trailer
from ._spec import DemoSpec
from .robots import ROBOT_DEMOS, run_robot_demo
from ..stabilization import baumgarte_system, drift, simulate_projected
from ..validation import refuses_text

__all__ = ["DEMOS", "ROBOT_DEMOS", "GalleryOutput", "run_demo", "simulate_demo"]

DEMOS: dict[str, Callable[[], DemoSpec]] = {
    "pendulum": pendulum.simple_demo,
    "double-pendulum": pendulum.double_demo,
    "nlink": nlink.demo,
    "sleigh": sleigh.demo,
    "rolling-disk": rolling_disk.demo,
    "cartpole": cartpole.demo,
    "acrobot": acrobot.demo,
    "trailer": trailer.demo,
}
"""Gallery entries by name."""

Stabilization = Literal["none", "baumgarte", "projection"]


@dataclass(frozen=True, eq=False)
class GalleryOutput:
    """What :func:`run_demo` wrote.

    Attributes
    ----------
    out_dir : Path
    files : tuple of str
        File names inside ``out_dir``.
    result : SimulationResult
    summary : dict
        The content of ``summary.json``.
    """

    out_dir: Path
    files: tuple[str, ...]
    result: SimulationResult
    summary: dict


def _spec(name: str) -> DemoSpec:
    try:
        return DEMOS[name]()
    except KeyError:
        raise ModelError(f"unknown gallery system {name!r}; choose one of {sorted(DEMOS)}") from None


def simulate_demo(
    spec: DemoSpec,
    *,
    t_final: float | None = None,
    dt: float | None = None,
    stabilization: Stabilization = "none",
    alpha: float = 1.0,
) -> tuple[SimulationResult, dict]:
    """Simulate one gallery entry; returns the result and its drift/energy summary."""
    if not isinstance(stabilization, str) or stabilization not in ("none", "baumgarte", "projection"):
        raise ModelError(f"stabilization must be 'none', 'baumgarte' or 'projection', got {stabilization!r}")
    T = spec.t_final if t_final is None else float(t_final)
    h = spec.dt if dt is None else float(dt)
    s = spec.system
    ms = s if isinstance(s, MechanicalSystem) and s.constraints else None  # the physically constrained case
    constrained = ms is not None
    t0 = time.perf_counter()
    if stabilization == "projection" and ms is not None:
        res = simulate_projected(ms, spec.q0, spec.qd0, t_final=T, dt=h, controller=spec.controller)
    elif stabilization == "baumgarte" and ms is not None:
        res = simulate(baumgarte_system(ms, alpha=alpha), spec.q0, spec.qd0, t_final=T, dt=h, controller=spec.controller)
    else:
        res = simulate(s, spec.q0, spec.qd0, t_final=T, dt=h, controller=spec.controller)
    elapsed = time.perf_counter() - t0
    summary: dict = {
        "name": spec.name,
        "description": spec.description,
        "t_final": T,
        "dt": h,
        "stabilization": stabilization if constrained else "none (no physical constraints)",
        "simulation_seconds": elapsed,
        "steps": int(res.t.size - 1),
    }
    if ms is not None:
        d = drift(ms, res)
        summary["max_f"] = float(d["f"].max())
        summary["max_g"] = float(d["g"].max())
    if spec.energy is not None:
        E = np.array([spec.energy(t, q, v) for t, q, v in zip(res.t, res.q, res.qd)])
        summary["energy_error"] = float(np.max(np.abs(E - E[0])))
    if spec.reference is not None and spec.notes.get("law") is not None:
        law = spec.notes["law"]
        used = set().union(*(c.exprs.free_symbols for c in law.trajectory))
        idx = [i for i, qi in enumerate(cast(MechanicalSystem, s).coords.q) if qi in used]  # a law's symbolic system
        ref = np.array([spec.reference(t)["theta_d"][0] for t in res.t])
        summary["tracking_error"] = float(max(np.max(np.abs(res.q[:, i] - ref)) for i in idx))
    return res, summary


def _plots(spec: DemoSpec, res: SimulationResult, summary: dict, out: Path, *, animation: bool, fps: int) -> list[str]:
    """The gallery's figures (drawn by :mod:`ukdyn.plotting`), animation and report.html."""
    from .. import plotting
    from ..report import ReportFigure, ReportTable, write_html_report

    files: list[str] = []

    def save(fig, name):
        plotting.save_png(fig, out / name, dpi=110)
        files.append(name)

    names = list(res.coordinate_names)
    units = [_coordinate_unit(nm) for nm in names]
    s = spec.system
    ms = s if isinstance(s, MechanicalSystem) and s.constraints else None  # the physically constrained case
    constrained = ms is not None
    save(plotting.gallery_motion_figure(res.t, res.q, names, units, title=spec.name), "motion.png")
    save(plotting.gallery_force_figure(res.t, res.Qc, names, units, title=spec.name, constrained=constrained), "forces.png")
    if res.u is not None:
        inames = list(res.input_names) or [f"u{i + 1}" for i in range(res.u.shape[1])]
        save(
            plotting.gallery_inputs_figure(res.t, res.u, inames, [_input_unit(spec, nm) for nm in inames], title=spec.name),
            "inputs.png",
        )
    d = drift(ms, res) if ms is not None else None
    E = None
    if spec.energy is not None:
        E = np.array([spec.energy(t, q, v) for t, q, v in zip(res.t, res.q, res.qd)])
    track = None
    if spec.reference is not None and spec.notes.get("law") is not None:  # as summary["tracking_error"]
        used = set().union(*(c.exprs.free_symbols for c in spec.notes["law"].trajectory))
        idx = [i for i, qi in enumerate(cast(MechanicalSystem, s).coords.q) if qi in used]  # a law's symbolic system
        ref = np.array([spec.reference(t)["theta_d"][0] for t in res.t])
        tu = {units[i] for i in idx}
        track = (np.max(np.abs(res.q[:, idx] - ref[:, None]), axis=1), tu.pop() if len(tu) == 1 else "m or rad")
    save(
        plotting.gallery_drift_figure(
            res.t,
            f=None if d is None else d["f"],
            g=None if d is None else d["g"],
            energy_error=None if E is None else np.abs(E - E[0]),
            title=spec.name,
            stabilization=summary["stabilization"],
            tracking_error=track,
        ),
        "drift.png",
    )
    if animation:
        plotting.gallery_animation(out / "animation.gif", res.t, res.q, spec.draw, title=spec.name, fps=fps, extent=spec.extent)
        files.append("animation.gif")
    rows = [(k, v) for k, v in summary.items() if isinstance(v, (int, float)) and not isinstance(v, bool)]
    units_of = {
        "t_final": "s",
        "dt": "s",
        "simulation_seconds": "s",
        "steps": "–",
        "max_f": "units of f",
        "max_g": "units of ḟ, g",
        "energy_error": "J",
        "tracking_error": "units of the prescribed coordinates",
    }
    table = ReportTable(
        "Summary", ["quantity", "value", "unit"], [[k, v, units_of.get(k, "–")] for k, v in rows], float_format="{:.4g}"
    )
    figs = [
        ReportFigure(out / f, cap)
        for f, cap in (
            ("motion.png", "generalized coordinates q(t)"),
            ("forces.png", "constraint force Q_c, Eq. (26)"),
            ("inputs.png", "inputs u(t)"),
            ("drift.png", "constraint drift, energy error, tracking error"),
        )
        if f in files
    ]
    write_html_report(
        out,
        f"ukdyn gallery: {spec.name}",
        figs,
        [table],
        {k: v for k, v in summary.items() if isinstance(v, str)},
        intro=spec.description,
    )
    files.append("report.html")
    return files


_INPUT_UNITS = {"F": "N", "tau": "N m", "u_r": "N m", "u_l": "N m"}


def _input_unit(spec: DemoSpec, name: str) -> str:
    """Unit of an input: ``spec.notes["input_units"][name]`` if given, else by its gallery name."""
    given = spec.notes.get("input_units", {})
    return given[name] if name in given else _INPUT_UNITS.get(name, "model units")


_ANGLES = ("theta", "phi", "psi", "alpha", "beta", "th")


def _coordinate_unit(name: str) -> str:
    """'rad' for angle-like coordinate names (theta1, phi, psi_2, ...), else 'm'."""
    base = name.rstrip("0123456789_").lower()
    return "rad" if base in _ANGLES or base.startswith(("theta", "phi", "psi")) else "m"


@refuses_text(text=("name", "out_dir", "stabilization"))
def run_demo(
    name: str,
    out_dir: str | os.PathLike,
    *,
    t_final: float | None = None,
    dt: float | None = None,
    stabilization: Stabilization = "projection",
    alpha: float = 1.0,
    animation: bool = True,
    fps: int = 15,
    overwrite: bool = False,
) -> GalleryOutput:
    """Simulate gallery system ``name`` and write figures, animation and summary.

    Parameters
    ----------
    name : str
        One of :data:`DEMOS` or :data:`ROBOT_DEMOS` (robots from URDF, see :mod:`ukdyn.systems.robots`).
    out_dir : path
        Created atomically; must not exist unless ``overwrite``.
    t_final, dt : float, optional
        Horizon and RK4 step (defaults from the entry).
    stabilization : {"none", "baumgarte", "projection"}
    alpha : float
        Baumgarte rate (1/s).
    animation : bool
        Write ``animation.gif``.
    fps : int
    overwrite : bool
        Replace an existing ``out_dir``.

    Returns
    -------
    GalleryOutput

    Raises
    ------
    ModelError
        Unknown name or stabilization.
    OutputExistsError
        If ``out_dir`` is a file, or a non-empty directory without ``overwrite``.
    """
    if name in ROBOT_DEMOS:  # robots from URDF (ukdyn.multibody, extra ukdyn[robots])
        return run_robot_demo(
            name, out_dir, t_final=t_final, dt=dt, stabilization=stabilization, animation=animation, fps=fps, overwrite=overwrite
        )
    spec = _spec(name)
    out = check_output_dir(out_dir, overwrite=overwrite)
    if not (isinstance(fps, int) and fps > 0):
        raise ModelError(f"fps must be a positive integer, got {fps!r}")
    res, summary = simulate_demo(spec, t_final=t_final, dt=dt, stabilization=stabilization, alpha=alpha)
    with atomic_output_dir(out, overwrite=overwrite) as tmp:
        files = _plots(spec, res, summary, tmp, animation=animation, fps=fps)
        write_json(tmp / "summary.json", summary)
        files.append("summary.json")
    return GalleryOutput(out_dir=out, files=tuple(files), result=res, summary=summary)
