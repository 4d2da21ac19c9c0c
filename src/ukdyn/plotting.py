"""Figures of the paper's numerical section (Figs. 2–7). The only module that imports matplotlib."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.figure import Figure

    from .robots.paper_study import TrackingRun

__all__ = ["time_law_figure", "controls_figure", "configuration_figure", "tracking_error_figure", "save_figure"]


def _plt():
    # lazy: importing ukdyn never imports matplotlib; without a display
    # matplotlib selects the Agg backend itself
    import matplotlib.pyplot as plt

    return plt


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


def time_law_figure(run: "TrackingRun", *, label: int) -> "Figure":
    """Fig. 2 / Fig. 5: the time law γ(t)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot(run.result.t, run.reference["gamma"], color="C0")
    ax.set_xlabel("time t (s)")
    ax.set_ylabel(f"curve parameter γ{label} (–)")
    ax.set_title(f"Time law of trajectory {label} ({run.name})")
    ax.grid(True, alpha=0.3)
    return fig


def controls_figure(run: "TrackingRun", *, label: int) -> "Figure":
    """Fig. 3 / Fig. 6: v1, v2 (Eq. (85)) and u1, u2 (Eq. (87))."""
    plt = _plt()
    t = run.result.t
    u = run.result.u if run.result.u is not None else np.zeros((t.size, 2))
    fig, axs = plt.subplots(2, 2, figsize=(10, 7), sharex=True)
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


def configuration_figure(run: "TrackingRun", *, label: int) -> "Figure":
    """Fig. 4 / Fig. 7: x, y, θ and the planar path, desired drawn over actual."""
    plt = _plt()
    t, q = run.result.t, run.result.q
    ref = run.reference
    fig, axs = plt.subplots(2, 2, figsize=(10, 8))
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


def tracking_error_figure(run: "TrackingRun") -> "Figure":
    """Deviations x - ξ and y - η whose RMS is Eq. (100)."""
    plt = _plt()
    t, q, ref = run.result.t, run.result.q, run.reference
    fig, axs = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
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
