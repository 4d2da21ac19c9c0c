"""Regression against the paper's Tables 4 and 5, and the cos θ → 0 handling of the law."""

import json
import math
import warnings

import numpy as np
import pytest

import ukdyn
from ukdyn.robots import unicycle_tracking
from ukdyn.robots.paper_study import PAPER_RMS, paper_plans, rounded_initial_state, run_tracking
from ukdyn.status import Status

from golden import PAPER_RMS_OURS as OURS  # our own values (origin stated there)


@pytest.fixture(scope="module")
def tracking():
    return unicycle_tracking()


@pytest.fixture(scope="module")
def runs(tracking):
    return {n: run_tracking(p, name=n, tracking=tracking) for n, p in paper_plans().items()}


@pytest.mark.parametrize("name", ["ellipse", "eight"])
@pytest.mark.parametrize("key", ["x_rms", "y_rms"])
def test_tables_4_and_5(runs, name, key):
    ours = getattr(runs[name], key)
    # three significant digits of the paper
    assert ours == pytest.approx(PAPER_RMS[name][key], rel=1e-3)
    # and our own value, pinned tighter (changes here need an explanation); x_RMS ~ 1e-11 m is
    # rounding-level and moves by ~1e-4 relative with the order of floating-point operations
    assert ours == pytest.approx(OURS[name][key], rel=3e-4 if key == "x_rms" else 1e-6)
    # averaged over all N+1 samples (t^0 included), every printed digit of the paper comes out
    from ukdyn.robots.paper_study import rms_all_samples

    i, ref = (0, "xi") if key == "x_rms" else (1, "eta")
    alls = rms_all_samples(runs[name].result.q[:, i], runs[name].reference[ref])
    printed = PAPER_RMS[name][key]
    half_digit = 0.5 * 10 ** (math.floor(math.log10(printed)) - 3)
    assert abs(alls - printed) < half_digit


def test_runs_are_finite_and_consistent(runs):
    for r in runs.values():
        res = r.result
        assert res.success and res.u is not None
        assert np.all(np.isfinite(res.u)) and np.all(np.isfinite(r.v))
        # N m; measured peaks 0.23 (ellipse) and 2.66 (eight, which speeds up quadratically)
        assert np.max(np.abs(res.u)) < {"ellipse": 0.3, "eight": 3.0}[r.name]
        # pure rolling holds along the run (drift of the velocity constraint)
        assert np.max(np.abs(res.residual_g)) < 1e-5
        # theta follows the reference to RK4 accuracy: θ'' = φ'' exactly (Eq. (77)), no feedback,
        # so the quadrature error of φ'' accumulates (measured 1.7e-7 rad on the eight)
        assert np.max(np.abs(res.q[:, 2] - r.reference["phi"])) < 1e-6


def test_rounded_table_ics_change_the_eight_by_two_orders(tracking):
    plan = paper_plans()["eight"]
    q0, qd0 = rounded_initial_state("eight")
    with pytest.raises(ukdyn.ConstraintError, match="violates the constraints"):
        run_tracking(plan, tracking=tracking, q0=q0, qd0=qd0, t_final=5.0)  # they violate pure rolling
    r = run_tracking(plan, tracking=tracking, q0=q0, qd0=qd0, t_final=5.0, check_initial=False)
    assert r.y_rms / PAPER_RMS["eight"]["y_rms"] > 100


def test_exact_singular_point_is_the_removable_0_over_0(tracking):
    """At t = 0 on the ellipse cos θ = 6e-17: A_t loses rank, the constraints stay
    consistent, and the Gauss-minimal (Moore–Penrose) solution gives finite inputs."""
    plan = paper_plans()["ellipse"]
    q0, qd0 = plan.initial_state()
    assert abs(math.cos(q0[2])) < 1e-16
    Qt, u = tracking.law.control(0.0, q0, qd0, plan.reference)
    assert np.all(np.isfinite(Qt)) and np.all(np.isfinite(u))
    np.testing.assert_allclose(u, [0.0, 0.0], atol=1e-12)  # a1 = 0 exactly there


def test_near_singular_but_regular_configuration_gives_finite_inputs(tracking):
    plan = paper_plans()["ellipse"]
    q0, qd0 = plan.initial_state()
    q = q0 + np.array([0.0, 0.0, 1e-4])  # cos θ = 1e-4
    Qt, u = tracking.law.control(0.0, q, qd0, plan.reference)
    assert np.all(np.isfinite(u))
    # independent check of what the law imposes (Eqs. (77), (79)): the plant's acceleration
    # under u meets the prescribed ẍ = ξ̈ and θ̈ = φ̈ there, however small cos θ is
    plant = tracking.plant
    res = ukdyn.forward_dynamics(plant, 0.0, q, qd0, u=u)
    ref = plan.reference(0.0)
    np.testing.assert_allclose(res.qdd[[0, 2]], [ref["xi"][2], ref["phi"][2]], rtol=1e-9, atol=1e-12)


def test_genuine_singularity_raises_with_time_and_state(tracking):
    """cos θ = 0 while the prescribed ẍ differs from what the unactuated direction
    gives: the required longitudinal force is unbounded (not a 0/0)."""
    plan = paper_plans()["ellipse"]
    q0, qd0 = plan.initial_state()
    qd = qd0 + np.array([0.3, 0.0, 0.0])  # sideways speed: a1 != 0 at cos θ = 0
    with pytest.raises(ukdyn.SingularConfigurationError, match=r"t = 0\b.*q = "):
        tracking.law.control(0.0, q0, qd, plan.reference)


def test_cli_paper_end_to_end(tmp_path, capsys):
    from ukdyn.cli import main

    out = tmp_path / "res"
    assert main(["paper", "--out", str(out), "--no-rounded", "--no-progress", "--dt", "0.01", "--t-final", "1"]) == 0
    data = json.loads((out / "rms.json").read_text())
    assert set(data) == {"ellipse", "eight"}
    assert set(data["ellipse"]) == {"x_rms", "y_rms"}
    for n in range(2, 8):
        stems = list(out.glob(f"fig{n}_*"))
        assert {p.suffix for p in stems} == {".png", ".svg"}, n
    header = (out / "history_ellipse.csv").read_text().splitlines()[0]
    assert header.startswith("t [s],x [m],y [m],theta [rad]")
    assert "Table 4" in capsys.readouterr().out


@pytest.mark.parametrize("argv, msg", [
    (["--dt", "-1"], "must be positive"),
    (["--dt", "0.003"], "not an integer multiple"),
])
def test_cli_rejects_bad_arguments_without_output(tmp_path, capsys, argv, msg):
    from ukdyn.cli import main

    out = tmp_path / "never"
    try:
        rc = main(["paper", "--out", str(out), *argv])
    except SystemExit as exc:  # argparse
        rc = exc.code
    assert rc == 2
    err = capsys.readouterr().err.strip()
    assert msg in err and len(err.splitlines()) == 1
    assert not out.exists()


def test_cli_unknown_trajectory(capsys):
    from ukdyn.cli import main

    with pytest.raises(SystemExit) as exc:
        main(["simulate", "--trajectory", "circle"])
    assert exc.value.code == 2
    assert "invalid choice" in capsys.readouterr().err


def test_failure_while_writing_leaves_no_partial_directory(tmp_path, monkeypatch):
    from ukdyn.cli import main
    from ukdyn.robots import paper_outputs

    def boom(*a, **k):
        raise RuntimeError("disk full")

    monkeypatch.setattr(paper_outputs, "write_history", boom)
    out = tmp_path / "partial"
    assert main(["paper", "--out", str(out), "--no-rounded", "--no-progress", "--dt", "0.05", "--t-final", "0.5"]) == 1
    assert not out.exists()
    assert not [p for p in tmp_path.iterdir()]  # the temporary directory is gone too


def test_cli_simulate_custom_path(tmp_path, capsys):
    from ukdyn.cli import main

    out = tmp_path / "sim"
    rc = main(["simulate", "--trajectory", "custom", "--xi", "cos(gamma)", "--eta", "sin(2*gamma)/2",
               "--gamma-law", "t + 0.1*t^2", "--t-final", "1", "--dt", "0.01", "--no-progress", "--out", str(out)])
    assert rc == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["x_rms"] < 1e-9 and summary["y_rms"] < 1e-5
    assert (out / "history.csv").exists() and list(out.glob("*.svg"))


def test_paper_law_under_adaptive_integration_stops_with_a_clear_error(tracking):
    """RK45 probes states just off the reference next to cos θ = 0, where the paper's
    law (Eq. 79) needs an unbounded force: it must stop with status SINGULAR_CONFIGURATION
    at the first crossing (t = π/2 on the ellipse), never with NaN or a wrong force."""
    plan = paper_plans()["ellipse"]
    plant = tracking.system.eliminate_constraints(on_manifold=True)
    q0, qd0 = plan.initial_state()
    res = ukdyn.simulate(plant, q0, qd0, t_final=2.0, dt=5e-3, method="RK45", ode_rtol=1e-10, ode_atol=1e-12,
                         controller=tracking.controller(plan))
    # a run-time failure is a status, not an exception (ukdyn.status); the adaptive method is rerun
    # up to the last grid point before the failure, which still tracks the plan
    assert res.status is Status.SINGULAR_CONFIGURATION and res.t[-1] == pytest.approx(1.57)
    ev = plan.evaluate(res.t)
    assert np.max(np.hypot(res.q[:, 0] - ev["xi"], res.q[:, 1] - ev["eta"])) < 1e-6
    with pytest.raises(ukdyn.SingularConfigurationError, match=r"at t = 1\.570"):
        res.raise_for_status()


@pytest.mark.parametrize("argv, msg", [
    (["simulate", "--param", "R=0"], "R = 0.0 (must be > 0)"),
    (["simulate", "--param", "sigma=-1"], "sigma = -1.0"),
    (["simulate", "--heading", "1e400"], "finite"),
    (["simulate", "--trajectory", "custom", "--xi", "abs(gamma)", "--eta", "gamma", "--gamma-law", "t"], "'abs' is not allowed"),
])
def test_cli_user_errors_are_one_line(capsys, argv, msg):
    from ukdyn.cli import main

    try:
        rc = main([*argv, "--t-final", "0.1", "--no-progress"])
    except SystemExit as exc:
        rc = exc.code
    err = capsys.readouterr().err.strip()
    assert rc == 2 and msg in err and len(err.splitlines()) == 1, err


def test_cli_output_path_is_a_file(tmp_path, capsys):
    from ukdyn.cli import main

    f = tmp_path / "afile"
    f.write_text("x")
    assert main(["paper", "--out", str(f), "--no-progress"]) == 2
    assert "not a directory" in capsys.readouterr().err
    assert f.read_text() == "x"


def test_run_trackings_in_workers_equals_one_by_one(tracking):
    """Forked workers give bit-identical histories to sequential run_tracking (0.5 s of each plan,
    the eight also from its rounded ICs); bad job lists are refused."""
    from ukdyn.robots.paper_study import TrackingJob, run_trackings

    plans = paper_plans()
    q0, qd0 = rounded_initial_state("eight")
    jobs = [TrackingJob("ellipse", plans["ellipse"]), TrackingJob("eight", plans["eight"]),
            TrackingJob("eight-r", plans["eight"], q0=q0, qd0=qd0, check_initial=False, warn_off_plan=False)]
    par = run_trackings(jobs, tracking=tracking, t_final=0.5, workers=2)
    assert list(par) == ["ellipse", "eight", "eight-r"]
    for j in jobs:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # the rounded ICs are off the plan on purpose
            seq = run_tracking(j.plan, tracking=tracking, t_final=0.5, q0=j.q0, qd0=j.qd0,
                               check_initial=j.check_initial)
        np.testing.assert_array_equal(par[j.name].result.q, seq.result.q)
        np.testing.assert_array_equal(par[j.name].result.u, seq.result.u)
        assert par[j.name].y_rms == seq.y_rms
    with pytest.raises(ValueError, match="distinct"):
        run_trackings([jobs[0], jobs[0]], tracking=tracking, t_final=0.5)
    with pytest.raises(ValueError, match="workers"):
        run_trackings(jobs, tracking=tracking, t_final=0.5, workers=0)


def test_run_paper_study_is_the_four_runs(tracking):
    """The library's study (what ``ukdyn paper`` calls): the same histories as run_tracking one by one
    (0.1 s of each plan, and of each from the rounded ICs of Tables 2-3) and Tables 4-5 rows from
    independent sums; the files are checked end to end by test_cli_paper_end_to_end."""
    from ukdyn.robots.paper_outputs import write_paper_outputs
    from ukdyn.robots.paper_study import PaperStudy, run_paper_study

    seen = []
    study = run_paper_study(dt=5e-3, t_final=0.1, tracking=tracking, workers=1,
                            progress=lambda label, parallel: seen.append((label, parallel)))
    assert seen == [("ellipse", False), ("ellipse (rounded)", False), ("eight", False), ("eight (rounded)", False)]
    assert list(study.runs) == list(study.rounded) == ["ellipse", "eight"] and not study.like_for_like
    for name, plan in paper_plans().items():
        one = run_tracking(plan, tracking=tracking, t_final=0.1)
        np.testing.assert_array_equal(study.runs[name].result.q, one.result.q)
        q0, qd0 = rounded_initial_state(name)
        np.testing.assert_array_equal(study.rounded[name].result.q[0], q0)
        np.testing.assert_array_equal(study.rounded[name].result.qd[0], qd0)
    rows = study.comparison()
    assert [(c.trajectory, c.quantity) for c in rows] == [("ellipse", "x_rms"), ("ellipse", "y_rms"),
                                                          ("eight", "x_rms"), ("eight", "y_rms")]
    for c in rows:
        r = study.runs[c.trajectory]
        i, ref = (0, "xi") if c.quantity == "x_rms" else (1, "eta")
        e = r.result.q[:, i] - r.reference[ref]
        assert c.ukdyn == pytest.approx(math.sqrt(np.sum(e[1:] ** 2) / (e.size - 1)), rel=1e-12)  # Eq. (100)
        assert c.all_samples == pytest.approx(math.sqrt(np.sum(e ** 2) / e.size), rel=1e-12)
        assert c.paper == PAPER_RMS[c.trajectory][c.quantity]
        assert c.rounded == getattr(study.rounded[c.trajectory], c.quantity)
    none = PaperStudy(runs=study.runs, rounded={}, dt=5e-3, t_final=0.1)
    assert {c.rounded for c in none.comparison()} == {None}
    assert PaperStudy(runs={}, rounded={}, dt=5e-3, t_final=5.0).like_for_like
    with pytest.raises(TypeError, match="PaperStudy"):
        write_paper_outputs(study.runs["ellipse"], "never")
    with pytest.raises(ukdyn.ArgumentError):
        run_paper_study(dt=0.003, t_final=0.2, tracking=tracking)  # T not a multiple of dt, before any run
