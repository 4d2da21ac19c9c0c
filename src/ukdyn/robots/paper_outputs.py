"""The files of the numerical study of Section 3.6: Figs. 2–7, Tables 4–5, histories, report, exports.

:func:`write_paper_outputs` writes what ``ukdyn paper`` leaves in its output
directory for a :class:`ukdyn.robots.paper_study.PaperStudy`.
"""

from __future__ import annotations

import os
from pathlib import Path

from ..io import atomic_output_dir, write_json, write_rows_csv
from ..validation import refuses_text
from .paper_study import PAPER_RMS, PaperStudy

__all__ = ["FIGURES", "write_paper_outputs"]

FIGURES: dict[str, tuple[int, tuple[int, int, int]]] = {"ellipse": (1, (2, 3, 4)), "eight": (2, (5, 6, 7))}
"""Per trajectory: its number in the paper and the numbers of its figures (time law, controls, configuration)."""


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
    from .. import report

    if not isinstance(study, PaperStudy):
        raise TypeError(f"study must be a PaperStudy (from run_paper_study), got {type(study).__name__}")
    out = Path(out_dir)
    runs, rounded = study.runs, study.rounded
    with atomic_output_dir(out, overwrite=overwrite) as tmp:
        for name, r in runs.items():
            label, figs = FIGURES[name]
            report.write_run_figures(r, tmp, label=label, figure_numbers=figs, stem=name)
            report.write_history(r, tmp / f"history_{name}.csv")
        for name, r in rounded.items():
            report.write_history(r, tmp / f"history_{name}_rounded_ics.csv")
        write_json(tmp / "rms.json", {n: {"x_rms": r.x_rms, "y_rms": r.y_rms} for n, r in runs.items()})
        rows = [[c.trajectory, c.quantity, repr(c.ukdyn), repr(c.all_samples), c.paper,
                 "not run" if c.rounded is None else repr(c.rounded)] for c in study.comparison()]
        write_rows_csv(tmp / "rms.csv", ["trajectory", "quantity", "ukdyn Eq. (100) [m]",
                                         "ukdyn over all N+1 samples [m]", "paper [m]",
                                         "ukdyn from the rounded ICs [m]"], rows)
        write_json(tmp / "summary.json", {
            "dt": study.dt, "T": study.t_final,
            "runs": {n: report.run_summary(r) for n, r in runs.items()},
            "rounded_ics_runs": {n: report.run_summary(r) for n, r in rounded.items()},
            "paper_tables_4_5": PAPER_RMS,
        })
        report_settings = {"dt [s]": study.dt, "T [s]": study.t_final, "rounded-IC runs": bool(rounded)}
        report.write_paper_report(tmp, runs, rounded, paper=PAPER_RMS, settings=report_settings)
        report.write_paper_exports(tmp, runs, rounded, settings={"dt": study.dt, "T": study.t_final})
    return out
