"""Files a person looks at for tracking runs: time-history CSV, figures, tables."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .io import write_csv
from .robots.paper_study import TrackingRun

__all__ = ["history_columns", "write_history", "write_run_figures", "run_summary"]

_UNITS = {
    "t": "s", "x": "m", "y": "m", "theta": "rad", "xdot": "m/s", "ydot": "m/s", "thetadot": "rad/s",
    "xi": "m", "eta": "m", "phi": "rad", "gamma": "-", "v1": "N m", "v2": "N m", "u1": "N m",
    "u2": "N m", "x_minus_xi": "m", "y_minus_eta": "m", "rolling_residual_g_r": "m/s",
}


def history_columns(run: TrackingRun) -> dict[str, np.ndarray]:
    """Every time history of a run as named columns (units in :data:`_UNITS`)."""
    r, ref = run.result, run.reference
    u = r.u if r.u is not None else np.zeros((r.t.size, 2))
    cols = {"t": r.t, "x": r.q[:, 0], "y": r.q[:, 1], "theta": r.q[:, 2],
            "xdot": r.qd[:, 0], "ydot": r.qd[:, 1], "thetadot": r.qd[:, 2],
            "xi": ref["xi"], "eta": ref["eta"], "phi": ref["phi"], "gamma": ref["gamma"],
            "v1": run.v[:, 0], "v2": run.v[:, 1], "u1": u[:, 0], "u2": u[:, 1],
            "x_minus_xi": r.q[:, 0] - ref["xi"], "y_minus_eta": r.q[:, 1] - ref["eta"]}
    if r.residual_g is not None:
        cols["rolling_residual_g_r"] = r.residual_g[:, 0]
    return cols


def write_history(run: TrackingRun, path: Path) -> Path:
    """CSV of :func:`history_columns` with a ``name [unit]`` header."""
    return write_csv(path, history_columns(run), units=_UNITS)


def write_run_figures(run: TrackingRun, out: Path, *, label: int, figure_numbers: tuple[int, int, int] | None = None,
                      stem: str | None = None) -> list[Path]:
    """Time law, controls, configuration (Figs. 2–4 or 5–7) and deviations, as PNG and SVG."""
    from . import plotting

    stem = stem or run.name
    f1, f2, f3 = figure_numbers or (None, None, None)

    def name(n: int | None, what: str) -> Path:
        return out / (f"fig{n}_{what}_{stem}" if n else f"{what}_{stem}")

    paths: list[Path] = []
    paths += plotting.save_figure(plotting.time_law_figure(run, label=label), name(f1, "time_law"))
    paths += plotting.save_figure(plotting.controls_figure(run, label=label), name(f2, "controls"))
    paths += plotting.save_figure(plotting.configuration_figure(run, label=label), name(f3, "configuration"))
    paths += plotting.save_figure(plotting.tracking_error_figure(run), name(None, "deviations"))
    return paths


def run_summary(run: TrackingRun) -> dict[str, float]:
    """RMS deviations (Eq. (100)), final position error, peak torques and drift of a run."""
    r, ref = run.result, run.reference
    u = r.u if r.u is not None else np.zeros((r.t.size, 2))
    out = {
        "x_rms": run.x_rms, "y_rms": run.y_rms,
        "final_position_error": float(np.hypot(r.q[-1, 0] - ref["xi"][-1], r.q[-1, 1] - ref["eta"][-1])),
        "max_heading_error": float(np.max(np.abs(np.remainder(r.q[:, 2] - ref["phi"] + np.pi, 2 * np.pi) - np.pi))),
        "peak_u1": float(np.max(np.abs(u[:, 0]))), "peak_u2": float(np.max(np.abs(u[:, 1]))),
    }
    if r.residual_g is not None:
        out["max_rolling_residual"] = float(np.max(np.abs(r.residual_g)))
    return out
