"""Files a person looks at for tracking runs: time-history CSV, figures, tables, an HTML report.

:func:`write_html_report` writes one self-contained HTML page (figures embedded
as data URIs, inline CSS, no script, a Content-Security-Policy that forbids
every external request), so the report opens offline and can be mailed as a
single file.  :func:`write_paper_report` builds it for ``ukdyn paper``.
"""

from __future__ import annotations

import base64
import datetime as _dt
import html
import os
import re
import struct
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from .errors import ModelError
from .io import write_csv
from .tracking_run import TrackingRun

__all__ = ["history_columns", "write_history", "write_run_figures", "run_summary", "run_record", "write_run_outputs",
           "ReportFigure", "ReportTable", "write_html_report", "paper_tables", "write_paper_report",
           "write_paper_exports"]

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
    return {"trajectory": plan.name, **settings,
            "path": {"xi": str(plan.path.xi), "eta": str(plan.path.eta), "gamma(t)": str(plan.law.gamma)},
            "heading0": float(q0[2]), "q0": q0.tolist(), "qd0": qd0.tolist(),
            "status": res.status, "message": res.message, **run_summary(run)}


def write_run_outputs(run: TrackingRun, out_dir: str | os.PathLike, *, record: Mapping[str, object],
                      label: int = 1, overwrite: bool = False) -> Path:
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
    from .io import atomic_output_dir, write_json

    out = Path(out_dir)
    with atomic_output_dir(out, overwrite=overwrite) as tmp:
        write_history(run, tmp / "history.csv")
        write_json(tmp / "summary.json", dict(record))
        write_run_figures(run, tmp, label=label, stem=run.plan.name)
    return out


# --------------------------------------------------------------------------- HTML report

@dataclass(frozen=True)
class ReportFigure:
    """A figure of a report: an image file (``.svg`` or ``.png``) and its caption."""

    path: Path
    caption: str


@dataclass(frozen=True)
class ReportTable:
    """A table of a report.

    Attributes
    ----------
    title : str
    columns : sequence of str
        Headers, with units (``"x_RMS [m]"``).
    rows : sequence of sequences
        Cells; floats are printed with ``float_format``.
    note : str
    float_format : str
    """

    title: str
    columns: Sequence[str]
    rows: Sequence[Sequence[object]]
    note: str = ""
    float_format: str = "{:.4e}"

    def __post_init__(self) -> None:
        for i, r in enumerate(self.rows):
            if len(r) != len(self.columns):
                raise ModelError(f"table {self.title!r}: row {i} has {len(r)} cells for {len(self.columns)} columns")


_CSP = "default-src 'none'; img-src data:; style-src 'unsafe-inline'"

_CSS = """
body { font-family: system-ui, -apple-system, "Segoe UI", Roboto, "DejaVu Sans", sans-serif; margin: 0 auto;
       max-width: 1100px; padding: 1.5em; color: #1a1a1a; background: #fff; line-height: 1.45; }
h1 { font-size: 1.6em; margin-bottom: 0.2em; } h2 { font-size: 1.25em; border-bottom: 1px solid #ccc;
  padding-bottom: 0.2em; margin-top: 2em; }
.meta { color: #555; font-size: 0.9em; }
figure { margin: 1.2em 0; padding: 0.5em; border: 1px solid #e2e2e2; border-radius: 4px; background: #fafafa; }
figure img { display: block; max-width: 100%; height: auto; margin: 0 auto; background: #fff; }
figcaption { font-size: 0.92em; color: #333; margin-top: 0.4em; }
table { border-collapse: collapse; margin: 0.6em 0; font-size: 0.92em; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.6em; text-align: right; font-variant-numeric: tabular-nums; }
td { white-space: nowrap; }
th { background: #f0f0f0; } td:first-child, th:first-child { text-align: left; }
.note { font-size: 0.9em; color: #444; max-width: 60em; }
dl.settings { display: grid; grid-template-columns: max-content auto; gap: 0.15em 1em; font-size: 0.9em; }
dl.settings dt { font-weight: 600; } dl.settings dd { margin: 0; font-family: ui-monospace, monospace; }
"""


def _image_size(data: bytes, suffix: str) -> tuple[int, int]:
    """Display width and height in CSS px (96 per inch) of a PNG or a matplotlib SVG.

    A PNG is shown at the resolution recorded in its pHYs chunk (matplotlib writes the
    ``dpi`` of ``savefig`` there; 96 dpi when absent); an SVG at its width/height (pt or px).
    """
    if suffix == ".png":
        if data[:8] != b"\x89PNG\r\n\x1a\n":
            raise ModelError("not a PNG file")
        w, h = struct.unpack(">II", data[16:24])
        dpi = 96.0
        i = data.find(b"pHYs", 8)
        if i > 0:
            ppx, _, unit = struct.unpack(">IIB", data[i + 4:i + 13])
            if unit == 1 and ppx > 0:
                dpi = ppx * 0.0254
        return round(w * 96.0 / dpi), round(h * 96.0 / dpi)
    head = data[:2000].decode("utf-8", "replace")
    m = re.search(r'<svg[^>]*\swidth="([\d.]+)(pt|px)?"[^>]*\sheight="([\d.]+)(pt|px)?"', head, re.S)
    if not m:
        raise ModelError("SVG without width/height attributes")
    scale = 4.0 / 3.0 if (m.group(2) or "px") == "pt" else 1.0
    return round(float(m.group(1)) * scale), round(float(m.group(3)) * scale)


def _embed(fig: ReportFigure, index: int) -> str:
    p = Path(fig.path)
    suffix = p.suffix.lower()
    if suffix not in (".png", ".svg"):
        raise ModelError(f"report figure {p} must be a .png or .svg file")
    data = p.read_bytes()
    w, h = _image_size(data, suffix)
    mime = "image/svg+xml" if suffix == ".svg" else "image/png"
    b64 = base64.b64encode(data).decode("ascii")
    cap = html.escape(fig.caption)
    return (f'<figure id="figure-{index}"><img src="data:{mime};base64,{b64}" width="{w}" height="{h}" '
            f'alt="{cap}"><figcaption><b>Figure {index}.</b> {cap}</figcaption></figure>')


def _cell(v: object, fmt: str) -> str:
    if isinstance(v, (float, np.floating)):
        return html.escape(fmt.format(float(v)) if np.isfinite(v) else str(float(v)))
    return html.escape(str(v))


def _table(t: ReportTable, index: int) -> str:
    head = "".join(f"<th>{html.escape(str(c))}</th>" for c in t.columns)
    body = "".join("<tr>" + "".join(f"<td>{_cell(v, t.float_format)}</td>" for v in r) + "</tr>" for r in t.rows)
    note = f'<p class="note">{html.escape(t.note)}</p>' if t.note else ""
    return (f'<section class="table" id="table-{index}"><h3>{html.escape(t.title)}</h3>'
            f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>{note}</section>")


def _flatten(d: Mapping[str, object], prefix: str = "") -> list[tuple[str, str]]:
    out: list[tuple[str, str]] = []
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping):
            out += _flatten(v, key + ".")
        else:
            out.append((key, str(v)))
    return out


def write_html_report(directory: str | os.PathLike, title: str, figures: Sequence[ReportFigure],
                      tables: Sequence[ReportTable], settings: Mapping[str, object], *,
                      intro: str = "", filename: str = "report.html") -> Path:
    """Write one self-contained HTML report into ``directory``.

    Figures are embedded as base64 data URIs (SVG preferred, PNG accepted),
    styles are inline, there is no script and no external URL; a
    Content-Security-Policy (``default-src 'none'``) makes the browser refuse
    any request the page might still make, so it opens offline and the same
    everywhere.  The page ends with the run's settings and the software
    versions (:func:`ukdyn.export.software_versions`).

    Parameters
    ----------
    directory : path
        Existing directory; the report is ``directory / filename``.
    title : str
    figures : sequence of ReportFigure
    tables : sequence of ReportTable
    settings : mapping
        The run's settings (nested mappings are flattened as ``a.b``).
    intro : str, optional
        A paragraph under the title.
    filename : str

    Returns
    -------
    Path

    Raises
    ------
    ModelError
        A figure that is not a readable .png/.svg, or a malformed table.
    """
    from .export import PAPER_REFERENCE, software_versions

    d = Path(directory)
    if not d.is_dir():
        raise ModelError(f"report directory {d} does not exist; create it first")
    for f in figures:
        if not isinstance(f, ReportFigure):
            raise TypeError(f"figures must be ReportFigure objects, got {type(f).__name__}")
    for t in tables:
        if not isinstance(t, ReportTable):
            raise TypeError(f"tables must be ReportTable objects, got {type(t).__name__}")
    created = _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    parts = [
        "<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
        f'<meta http-equiv="Content-Security-Policy" content="{_CSP}">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        f"<title>{html.escape(title)}</title><style>{_CSS}</style></head><body>",
        f"<h1>{html.escape(title)}</h1>",
        f'<p class="meta">ukdyn — Udwadia–Kalaba equations and the Underactuation Equivalence Principle, after '
        f"{html.escape(PAPER_REFERENCE)}. Written {created}.</p>",
    ]
    if intro:
        parts.append(f"<p>{html.escape(intro)}</p>")
    if tables:
        parts.append("<h2>Tables</h2>")
        parts += [_table(t, i + 1) for i, t in enumerate(tables)]
    if figures:
        parts.append("<h2>Figures</h2>")
        parts += [_embed(f, i + 1) for i, f in enumerate(figures)]
    rows = _flatten(settings)
    parts.append("<h2>Settings</h2>")
    parts.append('<dl class="settings" id="settings">' + "".join(
        f"<dt>{html.escape(k)}</dt><dd>{html.escape(v)}</dd>" for k, v in rows) + "</dl>")
    parts.append("<h2>Software</h2>")
    parts.append('<dl class="settings" id="versions">' + "".join(
        f"<dt>{html.escape(k)}</dt><dd>{html.escape(v)}</dd>" for k, v in software_versions().items()) + "</dl>")
    parts.append("</body></html>")
    out = d / filename
    out.write_text("\n".join(parts) + "\n", encoding="utf-8")
    return out


def paper_tables(runs: Mapping[str, TrackingRun], rounded: Mapping[str, TrackingRun],
                 paper: Mapping[str, Mapping[str, float]]) -> list[ReportTable]:
    """Tables 4–5 of the paper next to ukdyn's Eq. (100), the all-samples variant and the rounded ICs."""
    from .tracking_run import rms_all_samples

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
            rows.append([k, f"{ref:.3e}", f"{ours:.4e}", f"{abs(ours - ref) / ref:.1e}", f"{alls:.4e}",
                         f"{abs(alls - ref) / ref:.1e}", rr])
        out.append(ReportTable(
            title=f"{tab} — RMS deviations, {name}",
            columns=["quantity", "paper [m]", "ukdyn, Eq. (100) [m]", "rel. diff. [–]", "ukdyn, all N+1 samples [m]",
                     "rel. diff. [–]", "ukdyn, rounded ICs of Tables 2–3 [m]"],
            rows=rows,
            note="Eq. (100) averages over t^1..t^N; averaging over all N+1 samples (t^0 included) reproduces "
                 "the printed digits of Tables 4–5. The rounded initial conditions violate pure rolling and, "
                 "with no feedback in the law of Eq. (88), their error is never corrected."))
    return out


def write_paper_report(directory: str | os.PathLike, runs: Mapping[str, TrackingRun],
                       rounded: Mapping[str, TrackingRun], *, paper: Mapping[str, Mapping[str, float]],
                       settings: Mapping[str, object]) -> Path:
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
    captions = {"time_law": "time law γ(t)", "controls": "control actions v₁, v₂ (Eq. (85)) and wheel torques "
                "u₁, u₂ (Eq. (87))", "configuration": "x, y, θ and the planar path, desired drawn over simulated",
                "deviations": "deviations x − ξ and y − η whose RMS is Eq. (100)"}
    figs = []
    for name in runs:
        for p in sorted(d.glob(f"*_{name}.svg"), key=lambda q: (not q.name.startswith("fig"), q.name)):
            m = re.match(r"(?:fig(\d)_)?(time_law|controls|configuration|deviations)_", p.name)
            if not m:
                continue
            num = f"Fig. {m.group(1)} of the paper: " if m.group(1) else ""
            figs.append(ReportFigure(p, f"{num}{name}, {captions[m.group(2)]}."))
    intro = ("Reproduction of the numerical study of Section 3.6: RK4 on the unicycle of Table 1 under the "
             "UK + UEP tracking law of Eq. (88), for the ellipse (Table 2) and the eight (Table 3).")
    t = next(iter(runs.values())).result.t
    dt, T = float(t[1] - t[0]), float(t[-1] - t[0])
    if not (abs(dt - 5e-3) < 1e-12 and abs(T - 5.0) < 1e-9):
        intro += (f" This run used Δt = {dt:g} s and T = {T:g} s; the paper's Tables 4–5 are for Δt = 5·10⁻³ s and "
                  "T = 5 s, so the comparison below is not like for like.")
    first = next(iter(runs.values())).result
    full = {"integrator": first.method, "steps N": int(first.t.size - 1), "trajectories": ", ".join(runs),
            **settings}
    return write_html_report(d, "ukdyn paper: Figs. 2–7 and Tables 4–5", figs, paper_tables(runs, rounded, paper),
                             full, intro=intro)


def write_paper_exports(directory: str | os.PathLike, runs: Mapping[str, TrackingRun],
                        rounded: Mapping[str, TrackingRun], *, settings: Mapping[str, object]) -> list[Path]:
    """``paper_results.mat`` and (with h5py) ``paper_results.h5``: every run with units and metadata.

    Runs from the rounded initial conditions are stored as ``NAME_rounded_ics``.
    """
    from .export import export_hdf5, export_mat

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
