"""Disturbances, saturation, the study and the CLI."""

import json

import numpy as np
import pytest

import ukdyn
from ukdyn.cli import main
from ukdyn.control import (COMBINED, Disturbances, FastLaw, ParametricPlant, perturbed_initial_state,
                           regular_law, robustness_study, rollout, tracking_metrics, travel_direction,
                           write_study)
from ukdyn.robots.unicycle import unicycle


def test_disturbances_validation():
    with pytest.raises(ValueError, match="both position_noise and heading_noise"):
        Disturbances(position_noise=1e-3)
    with pytest.raises(ValueError, match="torque_limit"):
        Disturbances(torque_limit=0.0)
    with pytest.raises(ValueError, match="parameter_scale"):
        Disturbances(parameter_scale={"m": -1.0})


def test_unknown_parameter_refused():
    plant = ParametricPlant(unicycle().eliminate_constraints(on_manifold=True))
    with pytest.raises(KeyError, match="mass"):
        plant.parameters(scale={"mass": 1.1})


def test_saturation_reported():
    plant = ParametricPlant(unicycle().eliminate_constraints(on_manifold=True))
    plan = ukdyn.paper_ellipse()
    q0, qd0 = perturbed_initial_state(plan, Disturbances(lateral=0.05))
    law = FastLaw(regular_law(direction=travel_direction(plan)), plan.reference)
    ro = rollout(plant, law, q0, qd0, t_final=0.2, dt=5e-3, torque_limit=0.1)
    m = tracking_metrics(plan, ro)
    assert m.saturated_fraction > 0
    assert np.nanmax(np.abs(ro.u)) <= 0.1 + 1e-15
    assert m.peak_torque > 0.1


def _small(seed, workers=None):
    return robustness_study(trajectories=("ellipse",), runs=2, seed=seed, disturbances=COMBINED,
                            t_final=0.5, dt=5e-3, window=(0.0, 0.5), include_ideal=False, workers=workers)


@pytest.mark.slow
def test_study_reproducible_from_seed():
    a, b, c = _small(7), _small(7), _small(8)
    key = lambda r: (r["controller"], r["case"], r["pos_rms"])
    assert [key(r) for r in a.rows] == [key(r) for r in b.rows]
    assert [key(r) for r in a.rows] != [key(r) for r in c.rows]
    assert {r["controller"] for r in a.rows} == {"paper", "regular", "lqr"}


@pytest.mark.slow
def test_study_does_not_depend_on_the_number_of_workers():
    """Forked workers (2) and the in-process loop (1) give identical rows, errors and paths."""
    a, b = _small(3, workers=1), _small(3, workers=2)
    assert a.rows == b.rows
    assert a.errors.keys() == b.errors.keys()
    for k in a.errors:
        np.testing.assert_array_equal(a.errors[k], b.errors[k])
        np.testing.assert_array_equal(a.paths[k], b.paths[k])
    with pytest.raises(ValueError, match="workers"):
        _small(3, workers=0)


def test_write_study_atomic_and_refuses_existing(tmp_path):
    res = _small(1)
    out = write_study(res, tmp_path / "out", figures=True)
    assert sorted(p.name for p in out.iterdir()) == [".ukdyn-output", "error_distribution.png", "error_distribution.svg",
                                                      "error_vs_time.png", "error_vs_time.svg", "paths.png", "paths.svg",
                                                      "report.html", "results.csv", "summary.json"]
    svg = (out / "paths.svg").read_bytes()
    assert svg.startswith(b"<?xml") and b"<dc:date>" not in svg  # no time stamp: the same bytes on every run
    summ = json.loads((out / "summary.json").read_text())
    assert summ["summary"]["ellipse/regular"]["runs"] == 2
    with pytest.raises(FileExistsError):
        write_study(res, tmp_path / "out")
    assert [p.name for p in tmp_path.iterdir()] == ["out"]  # no temp dirs left


def test_cli_robustness(tmp_path, capsys):
    rc = main(["robustness", "--trajectory", "eight", "--runs", "1", "--t-final", "0.3", "--no-figures",
               "--no-progress", "--out", str(tmp_path / "cli")])
    assert rc == 0
    assert (tmp_path / "cli" / "results.csv").read_text().count("\n") == 7  # header + 3 ideal + 3 runs (paper, regular, lqr)
    assert "eight/regular" in capsys.readouterr().out
    with pytest.raises(SystemExit) as info:  # refused by the argument parser
        main(["robustness", "--runs", "0", "--out", str(tmp_path / "bad")])
    assert info.value.code == 2 and not (tmp_path / "bad").exists()


def test_figures_survive_failed_and_diverged_runs(tmp_path):
    """A 100-run study once died in plotting (log axis over inf errors) and lost its results."""
    from ukdyn.control.robustness import StudyResult, _figures

    t = np.linspace(0.0, 1.0, 11)
    ok = np.tile(np.linspace(1e-4, 2e-4, 11), (3, 1))
    bad = ok.copy()
    bad[0, 5:] = np.inf  # failed run
    bad[1, :] = 1e69  # diverged run
    bad[2, :] = np.nan
    ref = np.column_stack([np.cos(t), np.sin(t)])
    rows = [{"trajectory": "ellipse", "controller": c, "case": k, "pos_rms": v}
            for c in ("paper", "regular") for k, v in ((0, float("inf")), (1, 1e-3), (2, 2e-3))]
    res = StudyResult(rows=rows, t=t, errors={("ellipse", "paper"): bad, ("ellipse", "regular"): ok},
                      paths={("ellipse", "paper"): ref * np.inf, ("ellipse", "regular"): ref},
                      references={"ellipse": ref}, settings={"controllers": ["paper", "regular"], "window": (0.2, 1.0)})
    names = _figures(res, tmp_path)
    assert all((tmp_path / n).stat().st_size > 0 for n in names)


@pytest.mark.slow
def test_cli_gain_pairs_and_bad_gains(tmp_path):
    """--omega 'tangential,heading' reaches the law (settings record it); malformed values exit 2."""
    out = tmp_path / "pair"
    rc = main(["robustness", "--trajectory", "ellipse", "--runs", "1", "--t-final", "0.2", "--no-figures",
               "--no-progress", "--controllers", "regular", "--omega", "80,40", "--kappa", "24",
               "--max-heading-correction", "0.15", "--out", str(out)])
    assert rc == 0
    settings = json.loads((out / "summary.json").read_text())["settings"]
    assert settings["omega"] == [80.0, 40.0] and settings["max_heading_correction"] == 0.15
    with pytest.raises(SystemExit) as info:
        main(["robustness", "--omega", "1,2,3", "--out", str(tmp_path / "bad")])
    assert info.value.code == 2 and not (tmp_path / "bad").exists()


@pytest.mark.slow
def test_window_defaults_to_the_last_60_percent_and_is_checked():
    """T = 1 s: the default window is (0.4, 1.0), pos_rms is the RMS of the error over it; a window outside the run is refused."""
    res = robustness_study(trajectories=("ellipse",), runs=1, seed=0, t_final=1.0, dt=5e-3,
                           controllers=("regular",), include_ideal=False, workers=1)
    assert res.settings["window"] == [0.4, 1.0]
    # pos_rms is the RMS of the stored error history ||p - r|| over t in [0.4, 1.0], recomputed here
    err = res.errors[("ellipse", "regular")][0]
    inside = (res.t >= 0.4 - 1e-12) & (res.t <= 1.0 + 1e-12)
    assert inside.sum() == 121  # 0.4, 0.405, ..., 1.0 at dt = 5e-3
    (row,) = [r for r in res.rows if r["case"] == 0]
    assert row["pos_rms"] == pytest.approx(float(np.sqrt(np.mean(err[inside] ** 2))), rel=1e-12)
    with pytest.raises(ValueError, match="overlap"):
        robustness_study(trajectories=("ellipse",), runs=1, t_final=1.0, window=(2.0, 5.0), workers=1)


@pytest.mark.slow
def test_lqr_controller_in_the_study():
    """'lqr' (feedforward + sampled discrete LQR) runs in the study; an unknown name lists the choices."""
    res = robustness_study(trajectories=("eight",), runs=1, seed=0, t_final=0.5, dt=5e-3,
                           controllers=("lqr",), workers=1)
    assert {r["case"] for r in res.rows} == {"ideal", 0}
    assert all(r["failed"] == 0.0 and np.isfinite(r["pos_rms"]) for r in res.rows)
    with pytest.raises(ValueError, match="lqr"):
        robustness_study(trajectories=("eight",), runs=1, t_final=0.5, controllers=("pid",), workers=1)


@pytest.mark.slow
def test_per_trajectory_final_times_draw_their_own_grids(tmp_path):
    """Two plans with their own T: each panel is drawn on its own time grid (no figures_error)."""
    res = robustness_study(trajectories=(("ellipse", 0.1), ("eight", 0.2)), runs=1, seed=0, dt=5e-3,
                           controllers=("regular",), include_ideal=False, workers=1)
    assert res.times["ellipse"].size == 21 and res.times["eight"].size == 41
    out = write_study(res, tmp_path / "study")
    summary = json.loads((out / "summary.json").read_text())
    assert "figures_error" not in summary and (out / "error_vs_time.png").stat().st_size > 0


def test_runs_bounded_before_any_work():
    """runs = 10⁹ from Python is refused at once (it used to build every case first)."""
    from ukdyn.control.robustness import MAX_RUNS

    for bad in (10**9, MAX_RUNS + 1, 0, 2.5, True):
        with pytest.raises(ukdyn.ArgumentError, match="runs must be an integer from 1 to"):
            robustness_study(trajectories=("ellipse",), runs=bad, controllers=("paper",), workers=1)
