"""Figures: the paper's numerical section (Figs. 2–7), the gallery and the robustness study.

Most of the library's figures are drawn here (the multibody robots and the sweep report draw their
own).  Library code never selects a Matplotlib backend: the command line selects Agg.  Every figure
function returns its Figure and draws into the caller's ``ax=`` (one-axis figures) or empty ``fig=``
(several axes) when given one.  Every axis has a label with its unit; quantities of different units
get separate axes; log axes state the floor below which values are drawn.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, cast

import numpy as np

from .errors import ArgumentError

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.artist import Artist
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from .tracking_run import TrackingRun

__all__ = [
    "time_law_figure",
    "controls_figure",
    "configuration_figure",
    "tracking_error_figure",
    "save_figure",
    "save_png",
    "LOG_FLOOR",
    "gallery_motion_figure",
    "gallery_force_figure",
    "gallery_inputs_figure",
    "gallery_drift_figure",
    "gallery_animation",
    "robustness_figures",
    "robustness_error_figure",
    "robustness_paths_figure",
    "robustness_distribution_figure",
    "DIVERGED",
]


def _plt():
    # lazy: importing ukdyn never imports matplotlib; without a display
    # matplotlib selects the Agg backend itself
    import matplotlib.pyplot as plt

    return plt


def _figure(fig: "Figure | None", figsize: tuple[float, float]) -> "Figure":
    """``fig`` to draw into (it must be empty), or a new figure of ``figsize`` inches."""
    if fig is None:
        return _plt().figure(figsize=figsize)
    from matplotlib.figure import Figure

    if not isinstance(fig, Figure):
        raise ArgumentError(f"fig must be a matplotlib Figure, got {type(fig).__name__}; pass ax= for one axis")
    if fig.axes or fig.texts:
        raise ArgumentError(
            f"fig already holds {len(fig.axes)} axes and {len(fig.texts)} texts; pass an empty "
            "figure (matplotlib.pyplot.figure()) or none"
        )
    return fig


def save_figure(fig: "Figure", stem: Path) -> list[Path]:
    """Write ``stem.png`` and ``stem.svg``; return the paths."""
    stem = Path(stem)
    out = []
    for ext in ("png", "svg"):
        p = stem.with_suffix(f".{ext}")
        fig.savefig(p, dpi=150 if ext == "png" else None, bbox_inches="tight")
        out.append(p)
    _plt().close(fig)
    return out


def time_law_figure(run: "TrackingRun", *, label: int, ax: "Axes | None" = None) -> "Figure":
    """Fig. 2 / Fig. 5: the time law γ(t).

    Parameters
    ----------
    run : TrackingRun
    label : int
        Trajectory number of the paper (1 ellipse, 2 eight), in the labels.
    ax : matplotlib Axes, optional
        Draw into it (default: a new figure).

    Returns
    -------
    Figure
        The figure of ``ax``.
    """
    if ax is None:
        ax = _figure(None, (6, 4)).subplots()
    fig = cast("Figure", ax.figure)
    ax.plot(run.result.t, run.reference["gamma"], color="C0")
    ax.set_xlabel("time t (s)")
    ax.set_ylabel(f"curve parameter γ{label} (–)")
    ax.set_title(f"Time law of trajectory {label} ({run.name})")
    ax.grid(True, alpha=0.3)
    return fig


def controls_figure(run: "TrackingRun", *, label: int, fig: "Figure | None" = None) -> "Figure":
    """Fig. 3 / Fig. 6: v1, v2 (Eq. (85)) and u1, u2 (Eq. (87)).

    Parameters
    ----------
    run : TrackingRun
    label : int
        Trajectory number of the paper (1 ellipse, 2 eight).
    fig : matplotlib Figure, optional
        An empty figure to draw the 2 × 2 panels into (default: a new one).

    Returns
    -------
    Figure
    """
    t = run.result.t
    u = run.result.u if run.result.u is not None else np.zeros((t.size, 2))
    fig = _figure(fig, (10, 7))
    axs = fig.subplots(2, 2, sharex=True)
    panels = [
        (axs[0, 0], run.v[:, 0], "v₁ longitudinal control (N·m)", "a"),
        (axs[0, 1], run.v[:, 1], "v₂ angular control (N·m)", "b"),
        (axs[1, 0], u[:, 0], "u₁ right wheel torque (N·m)", "c"),
        (axs[1, 1], u[:, 1], "u₂ left wheel torque (N·m)", "d"),
    ]
    for ax, y, lab, tag in panels:
        ax.plot(t, y, color="C0")
        ax.set_ylabel(lab)
        ax.set_title(f"({tag})", loc="left")
        ax.grid(True, alpha=0.3)
    for ax in axs[1]:
        ax.set_xlabel("time t (s)")
    fig.suptitle(f"Control actions, trajectory {label} ({run.name})")
    fig.tight_layout()
    return fig


def configuration_figure(run: "TrackingRun", *, label: int, fig: "Figure | None" = None) -> "Figure":
    """Fig. 4 / Fig. 7: x, y, θ and the planar path, desired drawn over actual.

    Parameters
    ----------
    run : TrackingRun
    label : int
        Trajectory number of the paper (1 ellipse, 2 eight).
    fig : matplotlib Figure, optional
        An empty figure to draw the 2 × 2 panels into (default: a new one).

    Returns
    -------
    Figure
    """
    t, q = run.result.t, run.result.q
    ref = run.reference
    fig = _figure(fig, (10, 8))
    axs = fig.subplots(2, 2)
    specs = [
        (axs[0, 0], q[:, 0], ref["xi"], "x (m)", "ξ (desired)", "a"),
        (axs[0, 1], q[:, 1], ref["eta"], "y (m)", "η (desired)", "b"),
        (axs[1, 0], q[:, 2], ref["phi"], "θ (rad)", "φ (desired)", "c"),
    ]
    for ax, y, yd, lab, dlab, tag in specs:
        ax.plot(t, y, color="C0", lw=2.0, label="simulated")
        ax.plot(t, yd, color="C3", lw=1.0, ls="--", label=dlab)
        ax.set_xlabel("time t (s)")
        ax.set_ylabel(lab)
        ax.set_title(f"({tag})", loc="left")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    ax = axs[1, 1]
    ax.plot(q[:, 0], q[:, 1], color="C0", lw=2.0, label="simulated path")
    ax.plot(ref["xi"], ref["eta"], color="C3", lw=1.0, ls="--", label="desired path r(γ)")
    ax.plot(q[0, 0], q[0, 1], "ko", ms=4, label="start")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_title("(d) planar path", loc="left")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    fig.suptitle(f"Configuration, trajectory {label} ({run.name})")
    fig.tight_layout()
    return fig


def tracking_error_figure(run: "TrackingRun", *, fig: "Figure | None" = None) -> "Figure":
    """Deviations x - ξ and y - η whose RMS is Eq. (100).

    Parameters
    ----------
    run : TrackingRun
    fig : matplotlib Figure, optional
        An empty figure to draw the two panels into (default: a new one).

    Returns
    -------
    Figure
    """
    t, q, ref = run.result.t, run.result.q, run.reference
    fig = _figure(fig, (7, 6))
    axs = fig.subplots(2, 1, sharex=True)
    axs[0].plot(t, q[:, 0] - ref["xi"], color="C0")
    axs[0].set_ylabel("x − ξ (m)")
    axs[0].set_title(f"x_RMS = {run.x_rms:.4g} m", loc="right", fontsize=9)
    axs[1].plot(t, q[:, 1] - ref["eta"], color="C1")
    axs[1].set_ylabel("y − η (m)")
    axs[1].set_title(f"y_RMS = {run.y_rms:.4g} m", loc="right", fontsize=9)
    axs[1].set_xlabel("time t (s)")
    for ax in axs:
        ax.grid(True, alpha=0.3)
        ax.ticklabel_format(axis="y", style="sci", scilimits=(-3, 3))
    fig.suptitle(f"Tracking deviations ({run.name})")
    fig.tight_layout()
    return fig


# --------------------------------------------------------------------------- shared helpers

LOG_FLOOR = 1e-16
"""Values below this are drawn at it on log axes (round-off of O(1) quantities), with a note."""

_UNIT_GROUPS = {"m": "lengths", "rad": "angles"}
_FORCE_OF = {"m": ("N", "forces"), "rad": ("N m", "moments")}


def _log_with_floor(ax, t: np.ndarray, y: np.ndarray, *, floor: float = LOG_FLOOR, **kw) -> bool:
    """semilogy of max(y, floor); True if any finite value was raised to the floor."""
    y = np.asarray(y, dtype=float)
    clipped = bool(np.any(np.isfinite(y) & (y < floor)))
    ax.semilogy(t, np.where(np.isfinite(y), np.maximum(y, floor), np.nan), **kw)
    return clipped


def _floor_note(ax, floor: float = LOG_FLOOR) -> None:
    """The floor as a dotted line (the figure's footnote, :func:`_floor_footnote`, says what it is)."""
    ax.axhline(floor, color="0.5", lw=0.8, ls=":")


def _floor_footnote(fig, floor: float) -> None:
    fig.text(
        0.99,
        0.005,
        f"dotted line: log-axis floor {floor:.0e}; smaller values (round-off, exact zeros) are drawn on it",
        ha="right",
        va="bottom",
        fontsize=7,
        color="0.3",
    )


def _legend_right(ax, n: int) -> None:
    ax.legend(
        loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, ncol=1 if n <= 10 else 2, frameon=False, borderaxespad=0.0
    )


def _note_figure(title: str, text: str, fig: "Figure | None" = None) -> "Figure":
    fig = _figure(fig, (7, 1.8))
    fig.text(0.5, 0.62, title, ha="center", va="center", fontsize=12)
    fig.text(0.5, 0.32, text, ha="center", va="center", fontsize=9, color="0.25", wrap=True)
    return fig


def _grouped(units: list[str]) -> list[tuple[str, list[int]]]:
    """Coordinate indices grouped by unit, in order of first appearance."""
    groups: dict[str, list[int]] = {}
    for i, u in enumerate(units):
        groups.setdefault(u, []).append(i)
    return list(groups.items())


# --------------------------------------------------------------------------- gallery figures


def gallery_motion_figure(
    t: np.ndarray, q: np.ndarray, names: list[str], units: list[str], *, title: str, fig: "Figure | None" = None
) -> "Figure":
    """q(t), one axis per unit (lengths in m, angles in rad), legends beside the axes.

    Parameters
    ----------
    t : ndarray, shape (N+1,)
    q : ndarray, shape (N+1, n)
    names, units : list of str
        Per coordinate, its name and unit.
    title : str
    fig : matplotlib Figure, optional
        An empty figure to draw into (default: a new one).

    Returns
    -------
    Figure
    """
    groups = _grouped(units)
    fig = _figure(fig, (8, 2.4 + 2.0 * len(groups)))
    axs = fig.subplots(len(groups), 1, sharex=True, squeeze=False)
    for ax, (u, idx) in zip(axs[:, 0], groups):
        for i in idx:
            ax.plot(t, q[:, i], label=names[i])
        ax.set_ylabel(f"{_UNIT_GROUPS.get(u, 'coordinates')} ({u})")
        ax.grid(True, alpha=0.3)
        _legend_right(ax, len(idx))
    axs[-1, 0].set_xlabel("time t (s)")
    axs[0, 0].set_title(f"{title}: generalized coordinates q(t)")
    fig.tight_layout()
    return fig


def gallery_force_figure(
    t: np.ndarray,
    Qc: np.ndarray,
    names: list[str],
    units: list[str],
    *,
    title: str,
    constrained: bool,
    fig: "Figure | None" = None,
) -> "Figure":
    """Q_c(t) of Eq. (26): forces (N) along lengths and moments (N m) along angles on separate axes.

    Parameters
    ----------
    t : ndarray, shape (N+1,)
    Qc : ndarray, shape (N+1, n)
    names, units : list of str
        Per coordinate, its name and unit.
    title : str
    constrained : bool
        False draws a note (Q_c ≡ 0) instead of axes.
    fig : matplotlib Figure, optional
        An empty figure to draw into (default: a new one).

    Returns
    -------
    Figure
    """
    if not constrained:
        return _note_figure(
            f"{title}: constraint force Q_c, Eq. (26)",
            "No physical constraints: Q_c ≡ 0 (the inputs and the applied forces act alone).",
            fig,
        )
    groups = _grouped(units)
    fig = _figure(fig, (8, 2.4 + 2.0 * len(groups)))
    axs = fig.subplots(len(groups), 1, sharex=True, squeeze=False)
    for ax, (u, idx) in zip(axs[:, 0], groups):
        unit, kind = _FORCE_OF.get(u, (f"J/{u}", "generalized forces"))
        for i in idx:
            ax.plot(t, Qc[:, i], label=f"along {names[i]}")
        ax.set_ylabel(f"constraint {kind} ({unit})")
        ax.grid(True, alpha=0.3)
        _legend_right(ax, len(idx))
    axs[-1, 0].set_xlabel("time t (s)")
    axs[0, 0].set_title(f"{title}: constraint force Q_c, Eq. (26)")
    fig.tight_layout()
    return fig


def gallery_inputs_figure(
    t: np.ndarray, u: np.ndarray, names: list[str], units: list[str], *, title: str, fig: "Figure | None" = None
) -> "Figure":
    """u(t), one axis per input unit (N for forces, N m for torques).

    Parameters
    ----------
    t : ndarray, shape (N+1,)
    u : ndarray, shape (N+1, m)
    names, units : list of str
        Per input, its name and unit.
    title : str
    fig : matplotlib Figure, optional
        An empty figure to draw into (default: a new one).

    Returns
    -------
    Figure
    """
    groups = _grouped(units)
    fig = _figure(fig, (8, 2.4 + 2.0 * len(groups)))
    axs = fig.subplots(len(groups), 1, sharex=True, squeeze=False)
    for ax, (unit, idx) in zip(axs[:, 0], groups):
        for i in idx:
            ax.plot(t, u[:, i], label=names[i])
        kind = {"N": "forces", "N m": "torques"}.get(unit, "inputs")
        ax.set_ylabel(f"input {kind} ({unit})")
        ax.grid(True, alpha=0.3)
        ax.ticklabel_format(axis="y", useOffset=False)
        _legend_right(ax, len(idx))
    axs[-1, 0].set_xlabel("time t (s)")
    axs[0, 0].set_title(f"{title}: inputs u(t)")
    fig.tight_layout()
    return fig


def gallery_drift_figure(
    t: np.ndarray,
    *,
    f: np.ndarray | None,
    g: np.ndarray | None,
    energy_error: np.ndarray | None,
    title: str,
    stabilization: str,
    tracking_error: tuple[np.ndarray, str] | None = None,
    floor: float = LOG_FLOOR,
    fig: "Figure | None" = None,
) -> "Figure":
    """Constraint drift, energy error and tracking error, each on its own log axis with a stated floor.

    Parameters
    ----------
    t : ndarray, shape (N+1,)
    f : ndarray, shape (N+1,), optional
        ‖f(q, t)‖ (position level, units of f).
    g : ndarray, shape (N+1,), optional
        ‖[ḟ; g]‖ (velocity level, units of f per second / of g).
    energy_error : ndarray, shape (N+1,), optional
        |E(t) − E(0)| (J).
    title : str
    stabilization : str
        Named in the title.
    tracking_error : (ndarray, str), optional
        Max over the prescribed coordinates of |q − q_d|, and its unit.
    floor : float
        Log-axis floor; smaller values are drawn at it.
    fig : matplotlib Figure, optional
        An empty figure to draw into (default: a new one).

    Returns
    -------
    Figure
    """
    track = None
    if tracking_error is not None:
        track = (tracking_error[0], f"tracking error\nmax |q − q_d| ({tracking_error[1]})")
    panels = [
        (y, lab)
        for y, lab in (
            (f, "position level ‖f(q, t)‖\n(units of f)"),
            (g, "velocity level ‖[ḟ; g]‖\n(units of f/s, of g)"),
            (energy_error, "energy error\n|E(t) − E(0)| (J)"),
            (None if track is None else track[0], "" if track is None else track[1]),
        )
        if y is not None
    ]
    if not panels:
        return _note_figure(
            f"{title}: drift", "No physical constraints and no conserved energy to monitor (the inputs do work).", fig
        )
    fig = _figure(fig, (8, 1.4 + 2.1 * len(panels)))
    axs = fig.subplots(len(panels), 1, sharex=True, squeeze=False)
    clipped = False
    for ax, (y, lab) in zip(axs[:, 0], panels):
        if _log_with_floor(ax, t, y, floor=floor, color="C0", lw=1.0):
            _floor_note(ax, floor)
            clipped = True
        ax.set_ylabel(lab, fontsize=9)
        ax.grid(True, which="major", alpha=0.3)
    axs[-1, 0].set_xlabel("time t (s)")
    if f is None and g is None:
        axs[0, 0].set_title(f"{title}: errors (no physical constraints)")
    else:
        axs[0, 0].set_title(f"{title}: drift and errors (stabilization: {stabilization})")
    fig.tight_layout(rect=(0, 0.03 if clipped else 0, 1, 1))
    if clipped:
        _floor_footnote(fig, floor)
    return fig


def gallery_animation(
    path: Path,
    t: np.ndarray,
    q: np.ndarray,
    draw,
    *,
    title: str,
    fps: int,
    extent: tuple[float, float, float, float] | None = None,
) -> Path:
    """Animated GIF of ``draw(q)`` polylines, the axes framed to the motion and sized to its aspect.

    The time stamp is in the title, outside the axes.  ``extent`` (xmin, xmax, ymin, ymax)
    overrides the frame computed from the motion (its bounding box plus 8 %).
    """
    plt = _plt()
    from matplotlib.animation import FuncAnimation, PillowWriter

    stride = max(1, int(round(1.0 / (fps * (t[1] - t[0]))))) if t.size > 1 else 1
    frames = list(range(0, t.size, stride))
    if extent is None:
        pts = np.vstack([p for i in frames for p in draw(q[i])])
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        pad = 0.08 * max(float(np.max(hi - lo)), 1e-3)
        extent = (lo[0] - pad, hi[0] + pad, lo[1] - pad, hi[1] + pad)
    w, h = extent[1] - extent[0], extent[3] - extent[2]
    aspect = float(np.clip(w / h, 0.4, 3.0))
    size = 5.0
    fw, fh = (size, size / aspect) if aspect >= 1 else (size * aspect, size)
    fig, ax = plt.subplots(figsize=(max(fw, 2.6) + 0.9, max(fh, 2.0) + 0.9))
    ax.set_xlim(extent[0], extent[1])
    ax.set_ylim(extent[2], extent[3])
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.grid(True, alpha=0.25)
    # a faint trace of the last point of the first body (a pendulum bob, a chain's tip, a cart corner)
    tip = np.array([draw(q[i])[0][-1] for i in frames])
    trace = ax.plot(tip[:1, 0], tip[:1, 1], "-", color="0.7", lw=1, zorder=1)[0]
    lines = [ax.plot(p[:, 0], p[:, 1], "o-", lw=2, ms=3, zorder=2)[0] for p in draw(q[0])]
    head = ax.set_title(f"{title}   t = {t[0]:5.2f} s", fontsize=10, family="monospace")
    fig.tight_layout()

    def update(j):
        k = frames[j]
        for ln, p in zip(lines, draw(q[k])):
            ln.set_data(p[:, 0], p[:, 1])
        trace.set_data(tip[: j + 1, 0], tip[: j + 1, 1])
        head.set_text(f"{title}   t = {t[k]:5.2f} s")
        return [*lines, trace, head]

    anim = FuncAnimation(fig, update, frames=range(len(frames)), blit=False)
    anim.save(str(path), writer=PillowWriter(fps=fps))
    plt.close(fig)
    return Path(path)


def save_png(fig: "Figure", path: Path, *, dpi: int = 110) -> Path:
    """Write one PNG (tight bounding box, legends outside the axes included) and close the figure."""
    fig.savefig(path, dpi=dpi, bbox_inches="tight")
    _plt().close(fig)
    return Path(path)


# --------------------------------------------------------------------------- robustness study figures

DIVERGED = 1e6
"""A Monte-Carlo run whose position error is non-finite or above this (m) counts as diverged."""


def _runs_ok(E: np.ndarray, limit: float = DIVERGED) -> np.ndarray:
    """Per run: True when its error history stays finite and below ``limit`` (m)."""
    E = np.asarray(E, dtype=float)
    return np.all(np.isfinite(E) & (E <= limit), axis=1)


def _divergence_limit(res) -> float:
    """The study's divergence threshold (``Disturbances.divergence_error``, m), else :data:`DIVERGED`."""
    d = (getattr(res, "settings", None) or {}).get("disturbances") or {}
    v = d.get("divergence_error") if isinstance(d, dict) else None
    return float(v) if isinstance(v, (int, float)) and v > 0 else DIVERGED


def robustness_figures(res, out: Path, *, floor: float = 1e-12) -> list[str]:
    """``error_vs_time``, ``paths`` and ``error_distribution`` of a robustness study, each as PNG and SVG.

    Runs that diverged (non-finite, or position error above :data:`DIVERGED` m) are left
    out of the bands and boxes and counted in the legends; a controller whose every run
    diverged is named on the axes instead of leaving an empty box.

    Parameters
    ----------
    res : ukdyn.control.StudyResult
    out : Path
        Existing directory.
    floor : float
        Log-axis floor of the error plot (m); smaller values are drawn at it.

    Returns
    -------
    list of str
        The file names written (each PNG followed by its SVG).
    """
    names = []
    for fig, name in (
        (robustness_error_figure(res, floor=floor), "error_vs_time.png"),
        (robustness_paths_figure(res), "paths.png"),
        (robustness_distribution_figure(res), "error_distribution.png"),
    ):
        svg = Path(name).with_suffix(".svg").name
        fig.savefig(out / svg, bbox_inches="tight", metadata={"Date": None})  # no time stamp: same bytes per run
        save_png(fig, out / name, dpi=110)
        names += [name, svg]
    return names


def robustness_error_figure(res, *, floor: float = 1e-12, fig: "Figure | None" = None) -> "Figure":
    """Position error vs time: median and min–max band of the bounded runs.

    Parameters
    ----------
    res : ukdyn.control.StudyResult
    floor : float
        Log-axis floor (m); smaller values are drawn at it.
    fig : matplotlib Figure, optional
        An empty figure to draw into (default: a new one).

    Returns
    -------
    Figure
    """
    limit = _divergence_limit(res)
    trajs = list(res.references)
    ctrls = list(res.settings["controllers"])
    colours = {c: f"C{i}" for i, c in enumerate(ctrls)}
    # error vs time: median and min-max band of the runs that stayed bounded
    fig = _figure(fig, (6.2 * len(trajs), 4.2))
    axes = fig.subplots(1, len(trajs), squeeze=False, sharey=True)
    handles: dict[str, Artist] = {}
    counts: dict[str, list[str]] = {c: [] for c in ctrls}
    any_clipped = False
    for ax, tr in zip(axes[0], trajs):
        notes = []
        clipped = False
        for c in ctrls:
            E = np.asarray(res.errors[(tr, c)], dtype=float)
            ok = _runs_ok(E, limit)
            counts[c].append(f"{tr} {int(ok.sum())}/{E.shape[0]}")
            if not ok.any():
                notes.append(f"{c}: all {E.shape[0]} runs diverged")
                continue
            good = E[ok]
            tt = getattr(res, "times", {}).get(tr, res.t)  # each trajectory has its own T and grid
            clipped |= _log_with_floor(ax, tt, np.median(good, axis=0), floor=floor, color=colours[c], lw=1.5)
            ax.fill_between(
                tt, np.maximum(good.min(axis=0), floor), np.maximum(good.max(axis=0), floor), color=colours[c], alpha=0.2, lw=0
            )
            handles.setdefault(c, ax.lines[-1])
        if clipped:
            _floor_note(ax, floor)
            any_clipped = True
        if notes:
            ax.text(
                0.02,
                0.97,
                "\n".join(notes),
                transform=ax.transAxes,
                va="top",
                fontsize=8,
                color="C3",
                bbox={"boxstyle": "round,pad=0.3", "fc": "white", "ec": "C3"},
            )
        ax.set(title=tr, xlabel="time t (s)")
        ax.grid(True, which="major", alpha=0.3)
    axes[0, 0].set_ylabel("position error ‖p − r‖ (m)")
    labels = [
        f"{c}: median (line) and min–max (band) of the bounded runs — {', '.join(counts[c])}" for c in ctrls if c in handles
    ]
    fig.legend(
        [handles[c] for c in ctrls if c in handles],
        labels,
        loc="upper center",
        bbox_to_anchor=(0.5, 0.0),
        ncol=1,
        fontsize=8,
        frameon=False,
    )
    fig.text(
        0.5,
        -0.02 - 0.04 * (len(labels) + 1),
        f"a run counts as diverged when its error is non-finite or "
        f"exceeds {limit:g} m; diverged runs are left out of the lines and bands"
        + (f"; dotted line: log-axis floor {floor:.0e}, smaller values are drawn on it" if any_clipped else ""),
        ha="center",
        va="top",
        fontsize=7.5,
        color="0.3",
    )
    fig.tight_layout()
    return fig


def robustness_paths_figure(res, *, fig: "Figure | None" = None) -> "Figure":
    """Paths of run 0 against the reference, framed to the reference.

    Parameters
    ----------
    res : ukdyn.control.StudyResult
    fig : matplotlib Figure, optional
        An empty figure to draw into (default: a new one).

    Returns
    -------
    Figure
    """
    trajs = list(res.references)
    ctrls = list(res.settings["controllers"])
    colours = {c: f"C{i}" for i, c in enumerate(ctrls)}
    # paths of run 0, framed to the reference
    fig = _figure(fig, (6.2 * len(trajs), 4.8))
    axes = fig.subplots(1, len(trajs), squeeze=False)
    for ax, tr in zip(axes[0], trajs):
        r = res.references[tr]
        ax.plot(r[:, 0], r[:, 1], "k--", lw=1.3, label="reference r(t)", zorder=5)
        lo, hi = r.min(axis=0), r.max(axis=0)
        pad = 0.25 * float(np.max(hi - lo))
        for c in ctrls:
            p = np.asarray(res.paths[(tr, c)], dtype=float)
            inside = np.all(np.isfinite(p), axis=1) & np.all((p >= lo - pad) & (p <= hi + pad), axis=1)
            lab = f"{c} (run 0)" + ("" if inside.all() else " — leaves the frame")
            pp = np.where(inside[:, None], p, np.nan)
            ax.plot(pp[:, 0], pp[:, 1], lw=1.2, color=colours[c], label=lab)
        ax.set_xlim(lo[0] - pad, hi[0] + pad)
        ax.set_ylim(lo[1] - pad, hi[1] + pad)
        ax.set_aspect("equal", adjustable="box")
        ax.set(title=tr, xlabel="x (m)", ylabel="y (m)")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=2, fontsize=8, frameon=False)
    fig.tight_layout()
    return fig


def robustness_distribution_figure(res, *, fig: "Figure | None" = None) -> "Figure":
    """Box plots of the windowed position RMS of the bounded runs.

    Parameters
    ----------
    res : ukdyn.control.StudyResult
    fig : matplotlib Figure, optional
        An empty figure to draw into (default: a new one).

    Returns
    -------
    Figure
    """
    trajs = list(res.references)
    ctrls = list(res.settings["controllers"])
    window = res.settings["window"]
    # distribution of the windowed position RMS
    many = len(ctrls) > 4  # labels turned and the panels widened, so that nine controllers stay legible
    fig = _figure(fig, (max(6.2, 0.85 * len(ctrls) + 1.5) * len(trajs), 5.0 if many else 4.4))
    axes = fig.subplots(1, len(trajs), squeeze=False)
    for ax, tr in zip(axes[0], trajs):
        data, labels, empty = [], [], []
        for k, c in enumerate(ctrls):
            mc = [r for r in res.rows if r["trajectory"] == tr and r["controller"] == c and r["case"] != "ideal"]
            v = np.array([r["pos_rms"] for r in mc], float)
            failed = np.array([bool(r.get("failed", 0.0)) for r in mc], bool)
            n = v.size
            v = v[np.isfinite(v) & (v <= DIVERGED) & ~failed]
            labels.append(f"{c}\n{v.size}/{n} bounded")
            data.append(v if v.size else np.array([np.nan]))
            if not v.size:
                empty.append((k + 1, n))
        ax.boxplot(data, tick_labels=labels)
        ax.set_yscale("log")
        if many:
            ax.tick_params(axis="x", labelrotation=35, labelsize=8)
            for lab in ax.get_xticklabels():
                lab.set_horizontalalignment("right")
                lab.set_rotation_mode("anchor")
        for pos, n in empty:
            ax.text(
                pos,
                0.5,
                f"all {n}\ndiverged" if many else f"all {n} runs\ndiverged",
                transform=ax.get_xaxis_transform(),
                ha="center",
                va="center",
                fontsize=7 if many else 9,
                color="C3",
                bbox={"boxstyle": "round,pad=0.3", "fc": "white", "ec": "C3"},
            )
        ax.set(title=f"{tr}: position RMS over t ∈ [{window[0]:g}, {window[1]:g}] s", ylabel="position RMS (m)")
        ax.grid(True, axis="y", which="major", alpha=0.3)
    fig.tight_layout()
    return fig
