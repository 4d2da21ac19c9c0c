"""The files of the unicycle's tracking runs and of the numerical study of Section 3.6.

Per run (``ukdyn simulate`` and ``ukdyn paper``): the time-history CSV with the
unicycle's columns (:func:`history_columns`, :func:`write_history`), the figures
(:func:`write_run_figures`), the summary (:func:`run_summary`, :func:`run_record`)
and a run's directory (:func:`write_run_outputs`).  For the study: Tables 4–5 next to
the paper's (:func:`paper_tables`), the HTML report on :func:`ukdyn.report.write_html_report`
(:func:`write_paper_report`), the ``.mat``/HDF5 exports (:func:`write_paper_exports`), and
:func:`write_paper_outputs`, which writes what ``ukdyn paper`` leaves in its output directory
for a :class:`ukdyn.robots.paper_study.PaperStudy`.
"""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import Mapping

import numpy as np

from ..io import atomic_output_dir, write_csv, write_json, write_rows_csv
from ..report import ReportFigure, ReportTable, write_html_report
from ..tracking_run import TrackingRun, rms_all_samples
from ..validation import refuses_text
from .paper_study import PAPER_RMS, PaperStudy

__all__ = [
    "FIGURES",
    "write_paper_outputs",
    "history_columns",
    "write_history",
    "write_run_figures",
    "run_summary",
    "run_record",
    "write_run_outputs",
    "paper_tables",
    "write_paper_report",
    "write_paper_exports",
]

FIGURES: dict[str, tuple[int, tuple[int, int, int]]] = {"ellipse": (1, (2, 3, 4)), "eight": (2, (5, 6, 7))}
"""Per trajectory: its number in the paper and the numbers of its figures (time law, controls, configuration)."""


# --------------------------------------------------------------------------- one run

_UNITS = {
    "t": "s",
    "x": "m",
    "y": "m",
    "theta": "rad",
    "xdot": "m/s",
    "ydot": "m/s",
    "thetadot": "rad/s",
    "xi": "m",
    "eta": "m",
    "phi": "rad",
    "gamma": "-",
    "v1": "N m",
    "v2": "N m",
    "u1": "N m",
    "u2": "N m",
    "x_minus_xi": "m",
    "y_minus_eta": "m",
    "rolling_residual_g_r": "m/s",
}


def history_columns(run: TrackingRun) -> dict[str, np.ndarray]:
    """Every time history of a unicycle tracking run as named columns (units in :data:`_UNITS`).

    Parameters
    ----------
    run : TrackingRun
        A run of the unicycle (q = [x, y, θ], u = [u1, u2], v = [v1, v2] of Eqs. (61), (85), (87)).

    Returns
    -------
    dict of str to ndarray
        ``t``, the state, the planned ξ, η, φ, γ, v, u, the deviations x − ξ, y − η and (when
        monitored) the rolling residual.
    """
    r, ref = run.result, run.reference
    u = r.u if r.u is not None else np.zeros((r.t.size, 2))
    cols = {
        "t": r.t,
        "x": r.q[:, 0],
        "y": r.q[:, 1],
        "theta": r.q[:, 2],
        "xdot": r.qd[:, 0],
        "ydot": r.qd[:, 1],
        "thetadot": r.qd[:, 2],
        "xi": ref["xi"],
        "eta": ref["eta"],
        "phi": ref["phi"],
        "gamma": ref["gamma"],
        "v1": run.v[:, 0],
        "v2": run.v[:, 1],
        "u1": u[:, 0],
        "u2": u[:, 1],
        "x_minus_xi": r.q[:, 0] - ref["xi"],
        "y_minus_eta": r.q[:, 1] - ref["eta"],
    }
    if r.residual_g is not None:
        cols["rolling_residual_g_r"] = r.residual_g[:, 0]
    return cols


def write_history(run: TrackingRun, path: Path) -> Path:
    """CSV of :func:`history_columns` with a ``name [unit]`` header.

    Parameters
    ----------
    run : TrackingRun
        A run of the unicycle.
    path : Path
        The CSV file to write.
    """
    return write_csv(path, history_columns(run), units=_UNITS)


def write_run_figures(
    run: TrackingRun, out: Path, *, label: int, figure_numbers: tuple[int, int, int] | None = None, stem: str | None = None
) -> list[Path]:
    """Time law, controls, configuration (Figs. 2–4 or 5–7) and deviations, as PNG and SVG.

    Parameters
    ----------
    run : TrackingRun
        A run of the unicycle.
    out : Path
        Existing directory for the figures.
    label : int
        Trajectory number in the figure titles.
    figure_numbers : (int, int, int), optional
        The paper's numbers of the time-law, controls and configuration figures (file names
        ``figN_...``); without them the names carry no number.
    stem : str, optional
        Suffix of the file names (default: the run's name).
    """
    from .. import plotting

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
    """RMS deviations (Eq. (100)), final position error, peak torques and drift of a run.

    Parameters
    ----------
    run : TrackingRun
        A run of the unicycle.
    """
    r, ref = run.result, run.reference
    u = r.u if r.u is not None else np.zeros((r.t.size, 2))
    out = {
        "x_rms": run.x_rms,
        "y_rms": run.y_rms,
        "final_position_error": float(np.hypot(r.q[-1, 0] - ref["xi"][-1], r.q[-1, 1] - ref["eta"][-1])),
        "max_heading_error": float(np.max(np.abs(np.remainder(r.q[:, 2] - ref["phi"] + np.pi, 2 * np.pi) - np.pi))),
        "peak_u1": float(np.max(np.abs(u[:, 0]))),
        "peak_u2": float(np.max(np.abs(u[:, 1]))),
    }
    if r.residual_g is not None:
        out["max_rolling_residual"] = float(np.max(np.abs(r.residual_g)))
    return out


def run_record(run: TrackingRun, *, settings: Mapping[str, object]) -> dict[str, object]:
    """Everything about one run in one JSON-ready mapping (``summary.json`` of ``ukdyn simulate``).

    Parameters
    ----------
    run : TrackingRun
    settings : mapping
        The run's settings (Δt, T, method, parameters, ...), stored after the trajectory's name.

    Returns
    -------
    dict
        ``trajectory``, the settings, the path and time law as text, the initial state, the
        simulation's status and message, and :func:`run_summary`.
    """
    plan, res = run.plan, run.result
    q0, qd0 = res.q[0], res.qd[0]
    return {
        "trajectory": plan.name,
        **settings,
        "path": {"xi": str(plan.path.xi), "eta": str(plan.path.eta), "gamma(t)": str(plan.law.gamma)},
        "heading0": float(q0[2]),
        "q0": q0.tolist(),
        "qd0": qd0.tolist(),
        "status": res.status,
        "message": res.message,
        **run_summary(run),
    }


def write_run_outputs(
    run: TrackingRun, out_dir: str | os.PathLike, *, record: Mapping[str, object], label: int = 1, overwrite: bool = False
) -> Path:
    """``history.csv``, ``summary.json`` and the figures of one run, in a directory created whole or not at all.

    Parameters
    ----------
    run : TrackingRun
    out_dir : path
        The output directory (:func:`ukdyn.io.atomic_output_dir`).
    record : mapping
        Written as ``summary.json`` (:func:`run_record`).
    label : int
        Trajectory number in the figure titles.
    overwrite : bool
        Replace ``out_dir`` if an earlier ukdyn run wrote it.

    Returns
    -------
    Path
        ``out_dir``.
    """
    out = Path(out_dir)
    with atomic_output_dir(out, overwrite=overwrite) as tmp:
        write_history(run, tmp / "history.csv")
        write_json(tmp / "summary.json", dict(record))
        write_run_figures(run, tmp, label=label, stem=run.plan.name)
    return out


# --------------------------------------------------------------------------- the study


def paper_tables(
    runs: Mapping[str, TrackingRun], rounded: Mapping[str, TrackingRun], paper: Mapping[str, Mapping[str, float]]
) -> list[ReportTable]:
    """Tables 4–5 of the paper next to ukdyn's Eq. (100), the all-samples variant and the rounded ICs.

    Parameters
    ----------
    runs : mapping of str to TrackingRun
        ``ellipse`` and/or ``eight`` from the exact initial states.
    rounded : mapping of str to TrackingRun
        The same from the rounded initial conditions of Tables 2–3 (may be empty).
    paper : mapping
        The printed values, ``paper[name]["x_rms" | "y_rms"]`` (m).
    """
    out = []
    for tab, name in (("Table 4", "ellipse"), ("Table 5", "eight")):
        if name not in runs:
            continue
        r = runs[name]
        rows = []
        for k, i, refk in (("x_RMS", 0, "xi"), ("y_RMS", 1, "eta")):
            ours = getattr(r, k.lower())
            ref = paper[name][k.lower()]
            alls = rms_all_samples(r.result.q[:, i], r.reference[refk])
            rr = getattr(rounded[name], k.lower()) if name in rounded else "not run"
            rr = f"{rr:.4e}" if isinstance(rr, float) else rr
            # the paper prints four significant digits; ukdyn's values get five, relative differences two
            rows.append(
                [
                    k,
                    f"{ref:.3e}",
                    f"{ours:.4e}",
                    f"{abs(ours - ref) / ref:.1e}",
                    f"{alls:.4e}",
                    f"{abs(alls - ref) / ref:.1e}",
                    rr,
                ]
            )
        out.append(
            ReportTable(
                title=f"{tab} — RMS deviations, {name}",
                columns=[
                    "quantity",
                    "paper [m]",
                    "ukdyn, Eq. (100) [m]",
                    "rel. diff. [–]",
                    "ukdyn, all N+1 samples [m]",
                    "rel. diff. [–]",
                    "ukdyn, rounded ICs of Tables 2–3 [m]",
                ],
                rows=rows,
                note="Eq. (100) averages over t^1..t^N; averaging over all N+1 samples (t^0 included) reproduces "
                "the printed digits of Tables 4–5. The rounded initial conditions violate pure rolling and, "
                "with no feedback in the law of Eq. (88), their error is never corrected.",
            )
        )
    return out


def write_paper_report(
    directory: str | os.PathLike,
    runs: Mapping[str, TrackingRun],
    rounded: Mapping[str, TrackingRun],
    *,
    paper: Mapping[str, Mapping[str, float]],
    settings: Mapping[str, object],
) -> Path:
    """``report.html`` for ``ukdyn paper``: Tables 4–5 next to the paper's, Figs. 2–7, settings, versions.

    The figures are the ``fig*.svg`` and ``deviations_*.svg`` files that
    :func:`write_run_figures` wrote into ``directory``.

    Parameters
    ----------
    directory : path
        Existing directory holding the figures; the report is ``directory / "report.html"``.
    runs : mapping of str to TrackingRun
        ``ellipse`` and/or ``eight`` from the exact initial states.
    rounded : mapping of str to TrackingRun
        The same from the rounded initial conditions of Tables 2–3 (may be empty).
    paper : mapping
        The printed reference values, ``paper[name]["x_rms" | "y_rms"]`` (m), e.g.
        :data:`ukdyn.robots.paper_study.PAPER_RMS`.
    settings : mapping
        The run's settings, listed at the end of the page.

    Returns
    -------
    Path
    """
    d = Path(directory)
    captions = {
        "time_law": "time law γ(t)",
        "controls": "control actions v₁, v₂ (Eq. (85)) and wheel torques u₁, u₂ (Eq. (87))",
        "configuration": "x, y, θ and the planar path, desired drawn over simulated",
        "deviations": "deviations x − ξ and y − η whose RMS is Eq. (100)",
    }
    figs = []
    for name in runs:
        for p in sorted(d.glob(f"*_{name}.svg"), key=lambda q: (not q.name.startswith("fig"), q.name)):
            m = re.match(r"(?:fig(\d)_)?(time_law|controls|configuration|deviations)_", p.name)
            if not m:
                continue
            num = f"Fig. {m.group(1)} of the paper: " if m.group(1) else ""
            figs.append(ReportFigure(p, f"{num}{name}, {captions[m.group(2)]}."))
    intro = (
        "Reproduction of the numerical study of Section 3.6: RK4 on the unicycle of Table 1 under the "
        "UK + UEP tracking law of Eq. (88), for the ellipse (Table 2) and the eight (Table 3)."
    )
    t = next(iter(runs.values())).result.t
    dt, T = float(t[1] - t[0]), float(t[-1] - t[0])
    if not (abs(dt - 5e-3) < 1e-12 and abs(T - 5.0) < 1e-9):
        intro += (
            f" This run used Δt = {dt:g} s and T = {T:g} s; the paper's Tables 4–5 are for Δt = 5·10⁻³ s and "
            "T = 5 s, so the comparison below is not like for like."
        )
    first = next(iter(runs.values())).result
    full = {"integrator": first.method, "steps N": int(first.t.size - 1), "trajectories": ", ".join(runs), **settings}
    return write_html_report(
        d, "ukdyn paper: Figs. 2–7 and Tables 4–5", figs, paper_tables(runs, rounded, paper), full, intro=intro
    )


def write_paper_exports(
    directory: str | os.PathLike,
    runs: Mapping[str, TrackingRun],
    rounded: Mapping[str, TrackingRun],
    *,
    settings: Mapping[str, object],
) -> list[Path]:
    """``paper_results.mat`` and (with h5py) ``paper_results.h5``: every run with units and metadata.

    Runs from the rounded initial conditions are stored as ``NAME_rounded_ics``.

    Parameters
    ----------
    directory : path
        Existing directory for the files.
    runs, rounded : mapping of str to TrackingRun
        As for :func:`write_paper_report`.
    settings : mapping
        The run's settings; those with a str, int, float or bool value are stored as metadata.
    """
    from ..export import export_hdf5, export_mat

    d = Path(directory)
    allruns = {**runs, **{f"{n}_rounded_ics": r for n, r in rounded.items()}}
    meta = {k: v for k, v in settings.items() if isinstance(v, (str, int, float, bool))}
    out = [export_mat(allruns, d / "paper_results.mat", metadata=meta)]
    try:
        import h5py  # noqa: F401
    except ImportError:
        return out
    out.append(export_hdf5(allruns, d / "paper_results.h5", metadata=meta))
    return out


@refuses_text(text=("out_dir",))
def write_paper_outputs(study: PaperStudy, out_dir: str | os.PathLike, *, overwrite: bool = False) -> Path:
    """Write the figures, tables, time histories, HTML report and exports of a paper study.

    The directory is created whole or not at all (:func:`ukdyn.io.atomic_output_dir`).
    It holds Figs. 2–7 and the deviation figures (PNG and SVG), ``history_NAME.csv``
    (and ``history_NAME_rounded_ics.csv``), ``rms.json``, ``rms.csv`` (Tables 4–5:
    ukdyn's Eq. (100), the all-samples average, the paper's value, the rounded-IC
    run), ``summary.json``, ``report.html`` and ``paper_results.mat`` / ``.h5``.

    Parameters
    ----------
    study : PaperStudy
        From :func:`ukdyn.robots.paper_study.run_paper_study`.
    out_dir : path
        The output directory.
    overwrite : bool
        Replace ``out_dir`` if an earlier ukdyn run wrote it.

    Returns
    -------
    Path
        ``out_dir``.

    Raises
    ------
    OutputExistsError, OutputPathError
        As :func:`ukdyn.io.check_output_dir`.
    """
    if not isinstance(study, PaperStudy):
        raise TypeError(f"study must be a PaperStudy (from run_paper_study), got {type(study).__name__}")
    out = Path(out_dir)
    runs, rounded = study.runs, study.rounded
    with atomic_output_dir(out, overwrite=overwrite) as tmp:
        for name, r in runs.items():
            label, figs = FIGURES[name]
            write_run_figures(r, tmp, label=label, figure_numbers=figs, stem=name)
            write_history(r, tmp / f"history_{name}.csv")
        for name, r in rounded.items():
            write_history(r, tmp / f"history_{name}_rounded_ics.csv")
        write_json(tmp / "rms.json", {n: {"x_rms": r.x_rms, "y_rms": r.y_rms} for n, r in runs.items()})
        rows = [
            [
                c.trajectory,
                c.quantity,
                repr(c.ukdyn),
                repr(c.all_samples),
                c.paper,
                "not run" if c.rounded is None else repr(c.rounded),
            ]
            for c in study.comparison()
        ]
        write_rows_csv(
            tmp / "rms.csv",
            [
                "trajectory",
                "quantity",
                "ukdyn Eq. (100) [m]",
                "ukdyn over all N+1 samples [m]",
                "paper [m]",
                "ukdyn from the rounded ICs [m]",
            ],
            rows,
        )
        write_json(
            tmp / "summary.json",
            {
                "dt": study.dt,
                "T": study.t_final,
                "runs": {n: run_summary(r) for n, r in runs.items()},
                "rounded_ics_runs": {n: run_summary(r) for n, r in rounded.items()},
                "paper_tables_4_5": PAPER_RMS,
            },
        )
        report_settings = {"dt [s]": study.dt, "T [s]": study.t_final, "rounded-IC runs": bool(rounded)}
        write_paper_report(tmp, runs, rounded, paper=PAPER_RMS, settings=report_settings)
        write_paper_exports(tmp, runs, rounded, settings={"dt": study.dt, "T": study.t_final})
    return out
