"""The self-contained HTML report: static checks, and rendering in headless Chromium.

Chromium is driven through its command line (``--dump-dom``, ``--screenshot``);
the browser tests are skipped, with the reason, only when no chromium binary is
installed (Debian: ``apt-get install -y chromium``).
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from ukdyn.errors import ModelError
from ukdyn.report import ReportFigure, ReportTable, write_html_report

DATA = Path(__file__).parent / "data" / "report"
REFERENCE_PNG = DATA / "report_layout_reference.png"
WINDOW = (1000, 1400)
COARSE = 10  # screenshot compared in 10 x 10 px blocks (100 x 140 grey levels)
MEAN_TOL = 0.03  # mean |difference| of the block means, grey levels in [0, 1]
BLOCK_TOL = 0.30  # no block may differ by more than this

CHROMIUM = next((p for p in (shutil.which(n) for n in ("chromium", "chromium-browser", "google-chrome")) if p), None)
needs_chromium = pytest.mark.skipif(CHROMIUM is None, reason="chromium is not installed (apt-get install -y chromium)")


def _block_png(path: Path, w: int, h: int, colour: tuple[float, float, float]) -> Path:
    """A PNG of w x h px: a coloured frame around a white field with a dark diagonal band (no text)."""
    from matplotlib.image import imsave

    img = np.ones((h, w, 3))
    img[:8], img[-8:], img[:, :8], img[:, -8:] = colour, colour, colour, colour
    yy, xx = np.mgrid[0:h, 0:w]
    img[np.abs(yy / h - xx / w) < 0.05] = 0.2
    imsave(path, img)
    return path


def _synthetic_report(tmp: Path) -> Path:
    """A report with fixed content: two tables, three block figures of known size, settings."""
    # imsave writes 1 image px = 1 file px at 100 dpi; the report shows PNGs at 96 px per inch
    figs = [ReportFigure(_block_png(tmp / "a.png", 900, 450, (0.1, 0.3, 0.8)), "wide blue figure"),
            ReportFigure(_block_png(tmp / "b.png", 600, 600, (0.8, 0.2, 0.1)), "square red figure"),
            ReportFigure(_block_png(tmp / "c.png", 1800, 300, (0.1, 0.6, 0.2)), "very wide green figure")]
    tabs = [ReportTable("Table A", ["quantity", "paper [m]", "ours [m]"], [["x_RMS", "1.996e-11", 1.9969e-11],
                                                                          ["y_RMS", "3.440e-05", 3.4417e-05]],
                        note="a note under the table")]
    return write_html_report(tmp, "Layout test report", figs, tabs, {"dt [s]": 0.005, "nested": {"a": 1}},
                             intro="Fixed content for the layout test.")


# --------------------------------------------------------------------------- static


def test_report_is_self_contained(tmp_path):
    page = _synthetic_report(tmp_path).read_text(encoding="utf-8")
    assert page.startswith("<!DOCTYPE html>")
    assert "default-src 'none'" in page  # the browser refuses any request the page would make
    assert not re.search(r"<script|<link|<iframe|@import|url\(", page, re.I)
    assert not re.search(r"""(src|href)\s*=\s*["'](?!data:)""", page, re.I)  # every source is a data URI
    assert page.count('src="data:image/png;base64,') == 3
    assert "x_RMS" in page and "1.9969e-11" in page and "dt [s]" in page and "nested.a" in page
    assert 'id="versions"' in page and "numpy" in page


def test_report_sizes_come_from_the_images(tmp_path):
    page = _synthetic_report(tmp_path).read_text(encoding="utf-8")
    sizes = [(int(w), int(h)) for w, h in re.findall(r'<img [^>]*width="(\d+)" height="(\d+)"', page)]
    assert sizes == [(864, 432), (576, 576), (1728, 288)]  # at the 100 dpi imsave records in pHYs, 96 px/in


def test_report_refuses_bad_input(tmp_path):
    (tmp_path / "x.gif").write_bytes(b"GIF89a")
    with pytest.raises(ModelError, match=".png or .svg"):
        write_html_report(tmp_path, "t", [ReportFigure(tmp_path / "x.gif", "c")], [], {})
    with pytest.raises(ModelError, match="row 0 has 1 cells for 2 columns"):
        ReportTable("t", ["a [m]", "b [m]"], [[1.0]])
    with pytest.raises(ModelError, match="does not exist"):
        write_html_report(tmp_path / "missing", "t", [], [], {})
    with pytest.raises(TypeError, match="ReportFigure"):
        write_html_report(tmp_path, "t", [tmp_path / "x.gif"], [], {})


# --------------------------------------------------------------------------- Chromium


def _chromium(tmp: Path, *args: str, url: str) -> subprocess.CompletedProcess:
    profile = tmp / "chromium-profile"
    cmd = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
           "--disable-background-networking", "--disable-component-update", "--disable-sync",
           f"--user-data-dir={profile}", "--hide-scrollbars", "--force-device-scale-factor=1",
           f"--window-size={WINDOW[0]},{WINDOW[1]}", "--enable-logging=stderr", "--v=0", *args, url]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=90, check=True)


def _console_messages(stderr: str) -> list[str]:
    return [ln for ln in stderr.splitlines() if ":CONSOLE" in ln]


_MEASURE = """<script>
window.addEventListener('load', () => {
  const boxes = [...document.querySelectorAll('figure')].map(f => {
    const i = f.querySelector('img'), r = i.getBoundingClientRect(), fr = f.getBoundingClientRect();
    return {complete: i.complete, nw: i.naturalWidth, nh: i.naturalHeight, x: r.left, y: r.top + scrollY,
            w: r.width, h: r.height, fig_x: fr.left, fig_w: fr.width, fig_y: fr.top + scrollY, fig_h: fr.height};
  });
  const pre = document.createElement('pre'); pre.id = 'measure';
  pre.textContent = JSON.stringify({boxes, width: document.documentElement.clientWidth});
  document.body.appendChild(pre);
});
</script>"""


def _measure(tmp: Path, report: Path) -> dict:
    """Figure boxes as laid out by Chromium: the report plus a measuring script (test copy only)."""
    page = report.read_text(encoding="utf-8")
    page = page.replace("default-src 'none';", "default-src 'none'; script-src 'unsafe-inline';")
    probe = report.with_name("measure.html")
    probe.write_text(page.replace("</body>", _MEASURE + "</body>"), encoding="utf-8")
    out = _chromium(tmp, "--dump-dom", "--virtual-time-budget=5000", url=probe.as_uri())
    m = re.search(r'<pre id="measure">(.*?)</pre>', out.stdout, re.S)
    assert m, "the measuring script did not run"
    return json.loads(m.group(1).replace("&quot;", '"').replace("&amp;", "&"))


@pytest.fixture(scope="module")
def paper_report(tmp_path_factory):
    """report.html of a short paper study (T = 0.1 s), as ``ukdyn paper`` writes it (~10-20 s: derivation)."""
    from ukdyn.robots.paper_outputs import write_paper_report, write_run_figures
    from ukdyn.robots.paper_study import PAPER_RMS, TrackingJob, paper_plans, run_trackings

    tmp = tmp_path_factory.mktemp("paper-report")
    runs = run_trackings([TrackingJob(name=n, plan=p) for n, p in paper_plans().items()], dt=5e-3, t_final=0.1,
                         workers=1)
    for name, r in runs.items():
        write_run_figures(r, tmp, label={"ellipse": 1, "eight": 2}[name],
                          figure_numbers={"ellipse": (2, 3, 4), "eight": (5, 6, 7)}[name], stem=name)
    return write_paper_report(tmp, runs, {}, paper=PAPER_RMS, settings={"dt [s]": 5e-3, "T [s]": 0.1})


@pytest.mark.slow
def test_paper_report_content(paper_report):
    page = paper_report.read_text(encoding="utf-8")
    assert page.count("<figure") == 8  # Figs. 2-7 and the two deviation figures
    assert "Table 4" in page and "Table 5" in page and "1.996e-11" in page and "3.440e-05" in page
    assert "not like for like" in page  # T = 0.1 s is not the paper's run


@pytest.mark.slow
@needs_chromium
def test_paper_report_loads_without_console_messages(tmp_path, paper_report):
    out = _chromium(tmp_path, "--dump-dom", "--virtual-time-budget=3000", url=paper_report.as_uri())
    assert "Table 4" in out.stdout
    assert _console_messages(out.stderr) == []  # no CSP violation, no failed load, nothing


@pytest.mark.slow
@needs_chromium
def test_every_figure_renders_with_nonzero_size(tmp_path, paper_report):
    m = _measure(tmp_path, paper_report)
    assert len(m["boxes"]) == 8
    for b in m["boxes"]:
        assert b["complete"] and b["nw"] > 100 and b["nh"] > 100  # decoded
        assert b["w"] > 300 and b["h"] > 150  # laid out
        assert b["x"] >= 0 and b["x"] + b["w"] <= m["width"] + 0.5  # inside the page


@needs_chromium
def test_layout_boxes_match_the_expected_layout(tmp_path):
    report = _synthetic_report(tmp_path)
    m = _measure(tmp_path, report)
    boxes = m["boxes"]
    content = min(b["fig_w"] for b in boxes) - 2 * 8 - 2  # figure padding 0.5 em = 8 px, border 1 px
    expected = [(864, 432), (576, 576), (1728, 288)]
    prev_bottom = -1.0
    for b, (w, h) in zip(boxes, expected):
        w_exp = min(w, content)  # max-width: 100 %, height: auto keeps the aspect ratio
        assert b["w"] == pytest.approx(w_exp, abs=1.0)
        assert b["h"] == pytest.approx(w_exp * h / w, abs=1.0)
        assert b["x"] - b["fig_x"] == pytest.approx((b["fig_w"] - b["w"]) / 2, abs=1.0)  # centred
        assert b["fig_y"] > prev_bottom  # stacked in order, no overlap
        prev_bottom = b["fig_y"] + b["fig_h"]


def _coarse(png: Path) -> np.ndarray:
    from matplotlib.image import imread

    img = imread(png)[..., :3].mean(axis=2)
    h, w = (img.shape[0] // COARSE) * COARSE, (img.shape[1] // COARSE) * COARSE
    return img[:h, :w].reshape(h // COARSE, COARSE, w // COARSE, COARSE).mean(axis=(1, 3))


@needs_chromium
def test_screenshot_matches_the_reference_layout(tmp_path):
    """Coarse image comparison (10 px blocks) with a committed reference of the synthetic report.

    Tolerance: mean block difference ≤ 0.03 and every block ≤ 0.30 (grey levels 0..1), loose
    enough for font hinting, tight enough that a moved, missing or resized figure fails
    (a figure box shifted by 30 px changes the mean by ≈ 0.05 and dozens of blocks by > 0.5).
    Regenerate with ``UKDYN_UPDATE_REFERENCE=1`` after an intended layout change and look at it.
    """
    import os

    from matplotlib.image import imsave

    report = _synthetic_report(tmp_path)
    shot = tmp_path / "shot.png"
    _chromium(tmp_path, f"--screenshot={shot}", url=report.as_uri())
    got = _coarse(shot)
    assert got.shape == (WINDOW[1] // COARSE, WINDOW[0] // COARSE)
    if os.environ.get("UKDYN_UPDATE_REFERENCE"):
        DATA.mkdir(exist_ok=True)
        imsave(REFERENCE_PNG, got, cmap="gray", vmin=0.0, vmax=1.0)
    ref = _coarse_reference()
    diff = np.abs(got - ref)
    assert diff.mean() <= MEAN_TOL, f"mean block difference {diff.mean():.3f} > {MEAN_TOL}"
    assert diff.max() <= BLOCK_TOL, f"largest block difference {diff.max():.3f} > {BLOCK_TOL} at {np.unravel_index(diff.argmax(), diff.shape)}"


def _coarse_reference() -> np.ndarray:
    from matplotlib.image import imread

    return imread(REFERENCE_PNG)[..., :3].mean(axis=2)


@needs_chromium
def test_screenshot_comparison_detects_a_moved_figure(tmp_path):
    """The comparison above can fail: the same report with a larger intro paragraph moves every figure."""
    report = _synthetic_report(tmp_path)
    page = report.read_text(encoding="utf-8")
    report.write_text(page.replace("Fixed content for the layout test.", "Fixed content. " * 60), encoding="utf-8")
    shot = tmp_path / "moved.png"
    _chromium(tmp_path, f"--screenshot={shot}", url=report.as_uri())
    diff = np.abs(_coarse(shot) - _coarse_reference())
    assert diff.mean() > MEAN_TOL or diff.max() > BLOCK_TOL
