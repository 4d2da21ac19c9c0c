"""Figures of the gallery and the robustness study: labels with units, separate axes, floors, notes."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from ukdyn import plotting  # noqa: E402


def _texts(fig) -> list[str]:
    return [t.get_text() for ax in fig.axes for t in ax.texts] + [t.get_text() for t in fig.texts]


@pytest.fixture(autouse=True)
def _close():
    yield
    plt.close("all")


T = np.linspace(0.0, 1.0, 101)


def test_motion_figure_one_axis_per_unit_each_labelled():
    q = np.column_stack([np.sin(T), np.cos(T), T])
    fig = plotting.gallery_motion_figure(T, q, ["x", "y", "theta"], ["m", "m", "rad"], title="demo")
    assert [ax.get_ylabel() for ax in fig.axes] == ["lengths (m)", "angles (rad)"]
    assert [len(ax.lines) for ax in fig.axes] == [2, 1]
    for ax in fig.axes:  # legends outside the axes (to the right)
        assert ax.get_legend() is not None and ax.get_legend().get_bbox_to_anchor().x0 >= ax.bbox.x1 - 1


def test_force_figure_separates_forces_and_moments_and_notes_no_constraints():
    Qc = np.column_stack([T, 2 * T, 3 * T])
    fig = plotting.gallery_force_figure(T, Qc, ["x", "y", "phi"], ["m", "m", "rad"], title="d", constrained=True)
    assert [ax.get_ylabel() for ax in fig.axes] == ["constraint forces (N)", "constraint moments (N m)"]
    fig = plotting.gallery_force_figure(T, 0 * Qc, ["x", "y", "phi"], ["m", "m", "rad"], title="d",
                                        constrained=False)
    assert not fig.axes and any("No physical constraints" in s for s in _texts(fig))


def test_inputs_figure_units_per_input():
    fig = plotting.gallery_inputs_figure(T, np.column_stack([T, T]), ["F", "tau"], ["N", "N m"], title="d")
    assert [ax.get_ylabel() for ax in fig.axes] == ["input forces (N)", "input torques (N m)"]


def test_drift_figure_separate_log_axes_with_a_stated_floor():
    f = np.where(T < 0.5, 0.0, 1e-14)  # exact zeros: drawn at the floor, and the floor is said
    E = 1e-6 * T
    fig = plotting.gallery_drift_figure(T, f=f, g=None, energy_error=E, title="d", stabilization="none")
    assert len(fig.axes) == 2
    assert "‖f(q, t)‖" in fig.axes[0].get_ylabel() and "(J)" in fig.axes[1].get_ylabel()
    assert all(ax.get_yscale() == "log" for ax in fig.axes)
    y = fig.axes[0].lines[0].get_ydata()
    assert y.min() == plotting.LOG_FLOOR  # not 1e-18
    assert any("floor 1e-16" in s for s in _texts(fig))
    assert fig.axes[0].get_ylim()[0] < plotting.LOG_FLOOR  # the floor line is visible
    nothing = plotting.gallery_drift_figure(T, f=None, g=None, energy_error=None, title="d", stabilization="none")
    assert any("nothing" in s.lower() or "no physical constraints" in s.lower() for s in _texts(nothing))


def test_animation_is_framed_to_the_motion(tmp_path):
    from PIL import Image

    q = np.column_stack([np.linspace(0.0, 3.0, T.size)])  # a body sliding 3 m along x

    def draw(qq):
        x = qq[0]
        return [np.array([[x - 0.1, 0.0], [x + 0.1, 0.0], [x + 0.1, 0.2], [x - 0.1, 0.2]])]

    p = plotting.gallery_animation(tmp_path / "a.gif", T, q, draw, title="slide", fps=10)
    im = Image.open(p)
    w, h = im.size
    assert w > 2 * h  # wide motion, wide frame: not a square mostly blank
    assert im.n_frames == 11


class _Study:
    """The parts of a StudyResult the figures read."""

    def __init__(self, all_diverged: bool):
        rng = np.random.default_rng(0)
        self.t = np.linspace(0.0, 1.0, 51)
        self.references = {"ellipse": np.column_stack([np.cos(self.t), 0.5 * np.sin(self.t)])}
        self.settings = {"controllers": ["paper", "regular"], "window": [0.4, 1.0]}
        ok = 1e-3 * (1 + rng.random((4, self.t.size)))
        bad = np.full((4, self.t.size), np.inf) if all_diverged else 10 * ok
        self.errors = {("ellipse", "paper"): bad, ("ellipse", "regular"): ok}
        self.paths = {("ellipse", c): self.references["ellipse"] + (50.0 if c == "paper" else 0.0)
                      for c in ("paper", "regular")}
        self.rows = [{"trajectory": "ellipse", "controller": c, "case": i,
                      "pos_rms": (float("inf") if (c == "paper" and all_diverged) else 1e-3), "failed": 0.0}
                     for c in ("paper", "regular") for i in range(4)]


def test_robustness_figures_say_when_every_run_diverged(tmp_path):
    s = _Study(all_diverged=True)
    err = plotting.robustness_error_figure(s)
    assert any("paper: all 4 runs diverged" in x for x in _texts(err))
    assert err.axes[0].get_ylabel() == "position error ‖p − r‖ (m)"
    dist = plotting.robustness_distribution_figure(s)
    assert any("all 4 runs\ndiverged" in x for x in _texts(dist))
    assert [t.get_text() for t in dist.axes[0].get_xticklabels()] == ["paper\n0/4 bounded", "regular\n4/4 bounded"]
    assert "(m)" in dist.axes[0].get_ylabel()
    paths = plotting.robustness_paths_figure(s)
    labels = [t.get_text() for t in paths.axes[0].get_legend().get_texts()]
    assert "paper (run 0) — leaves the frame" in labels
    assert plotting.robustness_figures(s, tmp_path) == ["error_vs_time.png", "error_vs_time.svg", "paths.png", "paths.svg",
                                                        "error_distribution.png", "error_distribution.svg"]


def test_robustness_legend_counts_bounded_runs():
    err = plotting.robustness_error_figure(_Study(all_diverged=False))
    legend = err.legends[0]
    assert [t.get_text().split(":")[0] for t in legend.get_texts()] == ["paper", "regular"]
    assert all("ellipse 4/4" in t.get_text() for t in legend.get_texts())


# ------------------------------------------------------------------ drawing into the caller's axes / figure

def _run():
    """The parts of a TrackingRun the paper's figures read: x = ξ + 1e-9 sin t, y = η, θ = φ."""
    from types import SimpleNamespace

    ref = {"xi": np.cos(T), "eta": 0.5 * np.sin(T), "phi": T, "gamma": 2 * T}
    q = np.column_stack([ref["xi"] + 1e-9 * np.sin(T), ref["eta"], ref["phi"]])
    res = SimpleNamespace(t=T, q=q, qd=np.gradient(q, T, axis=0), u=np.column_stack([T, -T]))
    return SimpleNamespace(name="demo", result=res, reference=ref, v=np.column_stack([0 * T, 2 * T]),
                           x_rms=1e-9, y_rms=0.0)


def _drawn(fig) -> list[np.ndarray]:
    return [np.asarray(ln.get_ydata(), dtype=float) for ax in fig.axes for ln in ax.lines]


def test_time_law_draws_into_the_given_axes():
    fig, (left, right) = plt.subplots(1, 2)
    assert plotting.time_law_figure(_run(), label=1, ax=right) is fig
    assert not left.lines and len(right.lines) == 1
    np.testing.assert_array_equal(right.lines[0].get_ydata(), 2 * T)  # γ(t), nothing else


@pytest.mark.parametrize("draw", [
    lambda fig: plotting.controls_figure(_run(), label=1, fig=fig),
    lambda fig: plotting.configuration_figure(_run(), label=1, fig=fig),
    lambda fig: plotting.tracking_error_figure(_run(), fig=fig),
    lambda fig: plotting.gallery_motion_figure(T, np.column_stack([T, T]), ["x", "a"], ["m", "rad"], title="d",
                                               fig=fig),
    lambda fig: plotting.gallery_drift_figure(T, f=T, g=None, energy_error=None, title="d", stabilization="none",
                                              fig=fig),
    lambda fig: plotting.robustness_error_figure(_Study(all_diverged=False), fig=fig),
    lambda fig: plotting.robustness_paths_figure(_Study(all_diverged=False), fig=fig),
])
def test_multi_panel_figures_draw_into_the_given_empty_figure(draw):
    mine = plt.figure()
    assert draw(mine) is mine
    own = draw(None)  # the same drawing in a figure of its own
    assert len(mine.axes) == len(own.axes) > 0
    for a, b in zip(_drawn(mine), _drawn(own)):
        np.testing.assert_array_equal(a, b)


def test_a_figure_that_is_not_empty_is_refused():
    import ukdyn

    fig, _ = plt.subplots()
    with pytest.raises(ukdyn.ArgumentError, match="fig already holds 1 axes.*empty figure"):
        plotting.controls_figure(_run(), label=1, fig=fig)
    with pytest.raises(ukdyn.ArgumentError, match="fig must be a matplotlib Figure.*ax="):
        plotting.tracking_error_figure(_run(), fig=fig.axes[0])
