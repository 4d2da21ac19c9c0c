"""The self-contained HTML report: :class:`ReportFigure`, :class:`ReportTable`, :func:`write_html_report`.

:func:`write_html_report` writes one self-contained HTML page (figures embedded
as data URIs, inline CSS, no script, a Content-Security-Policy that forbids
every external request), so the report opens offline and can be mailed as a
single file.  The case studies build theirs on it (the paper's study:
:func:`ukdyn.robots.paper_outputs.write_paper_report`).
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

__all__ = ["ReportFigure", "ReportTable", "write_html_report"]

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
            ppx, _, unit = struct.unpack(">IIB", data[i + 4 : i + 13])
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
    return (
        f'<figure id="figure-{index}"><img src="data:{mime};base64,{b64}" width="{w}" height="{h}" '
        f'alt="{cap}"><figcaption><b>Figure {index}.</b> {cap}</figcaption></figure>'
    )


def _cell(v: object, fmt: str) -> str:
    if isinstance(v, (float, np.floating)):
        return html.escape(fmt.format(float(v)) if np.isfinite(v) else str(float(v)))
    return html.escape(str(v))


def _table(t: ReportTable, index: int) -> str:
    head = "".join(f"<th>{html.escape(str(c))}</th>" for c in t.columns)
    body = "".join("<tr>" + "".join(f"<td>{_cell(v, t.float_format)}</td>" for v in r) + "</tr>" for r in t.rows)
    note = f'<p class="note">{html.escape(t.note)}</p>' if t.note else ""
    return (
        f'<section class="table" id="table-{index}"><h3>{html.escape(t.title)}</h3>'
        f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>{note}</section>"
    )


def _flatten(d: Mapping[str, object], prefix: str = "") -> list[tuple[str, str]]:
    out: list[tuple[str, str]] = []
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping):
            out += _flatten(v, key + ".")
        else:
            out.append((key, str(v)))
    return out


def write_html_report(
    directory: str | os.PathLike,
    title: str,
    figures: Sequence[ReportFigure],
    tables: Sequence[ReportTable],
    settings: Mapping[str, object],
    *,
    intro: str = "",
    filename: str = "report.html",
) -> Path:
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
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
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
    parts.append(
        '<dl class="settings" id="settings">'
        + "".join(f"<dt>{html.escape(k)}</dt><dd>{html.escape(v)}</dd>" for k, v in rows)
        + "</dl>"
    )
    parts.append("<h2>Software</h2>")
    parts.append(
        '<dl class="settings" id="versions">'
        + "".join(f"<dt>{html.escape(k)}</dt><dd>{html.escape(v)}</dd>" for k, v in software_versions().items())
        + "</dl>"
    )
    parts.append("</body></html>")
    out = d / filename
    out.write_text("\n".join(parts) + "\n", encoding="utf-8")
    return out
