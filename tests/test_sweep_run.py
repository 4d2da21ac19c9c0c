"""ukdyn.sweep in this process: rows checked against independent single rollouts, chunk-size
invariance bit for bit, failed rollouts as rows, resume of missing chunks, the report, the CLI, and
the built-in robustness scenario against robustness_study."""

import json
import os

import numpy as np
import pyarrow.parquet as pq
import pytest
import sympy as sp

import ukdyn
import ukdyn.robots
from ukdyn import fast
from ukdyn.cli import main
from ukdyn.robots.unicycle import TABLE1
from ukdyn.sweep import parse_scenario, read_results, run_sweep, write_report
from ukdyn.sweep.schema import builtin_scenario_path

pytest.importorskip("numba")

TRACK = """\
[study]
name = "test"
runs = 40
seed = 7
t_final = 0.25
chunk_size = 16
metrics = ["x_rms", "y_rms", "final_error", "final_heading_error"]
[model]
robot = "unicycle"
[[trajectory]]
builtin = "ellipse"
[perturbations.parameters.m]
dist = "normal"
mean = 1.0
std = 0.05
[perturbations.parameters.R]
grid = [0.9, 1.1]
[perturbations.q0.y]
dist = "uniform"
low = -1e-3
high = 1e-3
"""


@pytest.fixture(scope="module")
def scenario():
    return parse_scenario(TRACK)


def _bytes(d):
    with open(os.path.join(d, "results.parquet"), "rb") as f:
        return f.read()


@pytest.mark.slow
def test_rows_equal_independent_single_rollouts(scenario, tmp_path):
    res = run_sweep(scenario, tmp_path / "a", backend="local", progress=False, figures=False)
    assert res.rollouts == 80 and res.computed_chunks == 5
    tab = pq.read_table(res.results)
    c = {k: tab.column(k).to_numpy(zero_copy_only=False) for k in tab.column_names}
    assert list(c["rollout"]) == list(range(80)) and set(c["status_name"]) == {"ok"}
    # the draws: case k = (trajectory 0, grid g, run i); perturbation r takes uint64 word r of
    # SeedSequence([7, 0, g, i]) (NumPy's own here, the sweep's is vectorized) as u in (0, 1)
    from scipy.special import ndtri

    tr = ukdyn.robots.unicycle_tracking()
    plan = ukdyn.paper_ellipse()
    q, t = tr.plant.coords.q, tr.plant.coords.t
    cs = fast.compile_system(tr.plant, law=tr.law, reference=plan,
                             outputs={"x": q[0] - sp.Function("xi")(t), "y": q[1] - sp.Function("eta")(t)})
    for k in (0, 39, 40, 79):
        g, i = divmod(k, 40)
        w = np.random.SeedSequence([7, 0, g, i]).generate_state(2, np.uint64)
        u = ((w >> np.uint64(11)).astype(float) + 0.5) * 2.0**-53
        m, y0 = 1.0 + 0.05 * ndtri(u[0]), -1e-3 + 2e-3 * u[1]
        assert c["parameters.m"][k] == m and c["q0.y"][k] == y0 and c["parameters.R"][k] == [0.9, 1.1][g]
        q0, qd0 = plan.initial_state()
        q0 = q0 + np.array([0.0, y0, 0.0])
        p = {"m": TABLE1["m"] * m, "R": TABLE1["R"] * [0.9, 1.1][g]}
        one = cs.rollout(q0, qd0, t_final=0.25, dt=5e-3, params=p)
        assert c["y_rms"][k] == one.rms["y"] and c["x_rms"][k] == one.rms["x"]
        r = plan.evaluate(0.25)
        assert c["final_error"][k] == pytest.approx(np.hypot(one.q[-1, 0] - r["xi"], one.q[-1, 1] - r["eta"]),
                                                    rel=1e-14, abs=1e-18)
    # summary and figures from the stored rows, and again from --report: the same summary
    s1 = write_report(res.out)
    s2 = json.loads((res.out / "summary.json").read_text())
    assert s2["rollouts"] == 80 and s2["status"] == {"ok": 80} and s2["primary_metric"] == "y_rms"
    assert s2["groups"]["ellipse/paper"]["y_rms"]["worst"] == float(np.max(c["y_rms"]))
    assert s2["worst_cases"][0]["rollout"] == int(np.argmax(c["y_rms"]))
    assert {"figures/distribution.png", "figures/worst_cases.svg", "figures/metric_vs_parameters_m.png"} <= set(s2["files"])
    assert s1 == s2


def test_chunk_size_does_not_change_a_bit_and_resume(scenario, tmp_path):
    a = run_sweep(scenario, tmp_path / "a", backend="local", progress=False, figures=False)
    b = run_sweep(scenario, tmp_path / "b", backend="local", progress=False, figures=False, chunk_size=7)
    assert b.computed_chunks == 12 and _bytes(a.out) == _bytes(b.out)
    # resume: remove two chunks and the final table, rerun the same command: only those two are computed
    for c in (1, 3):
        (a.out / "chunks" / f"chunk-{c:06d}.parquet").unlink()
    (a.out / "results.parquet").unlink()
    again = run_sweep(scenario, tmp_path / "a", backend="local", progress=False, figures=False)
    assert (again.computed_chunks, again.resumed_chunks) == (2, 3)
    assert _bytes(again.out) == _bytes(b.out)
    # a different study in the same directory is refused, not mixed in
    other = parse_scenario(TRACK.replace("seed = 7", "seed = 8"))
    with pytest.raises(ukdyn.errors.OutputExistsError, match="another scenario"):
        run_sweep(other, tmp_path / "a", backend="local", progress=False, figures=False)
    with pytest.raises(ukdyn.errors.OutputExistsError, match="chunk size"):
        run_sweep(scenario, tmp_path / "a", backend="local", progress=False, figures=False, chunk_size=5)


def test_failed_rollouts_are_rows(tmp_path):
    # m = -1: the mass matrix is not positive definite; the kernel reports it per rollout
    sc = parse_scenario(TRACK.replace('[perturbations.parameters.R]\ngrid = [0.9, 1.1]',
                                      '[perturbations.parameters.R]\ngrid = [1.0]')
                        .replace('dist = "normal"\nmean = 1.0\nstd = 0.05', 'grid = [1.0, -1.0]\napply = "value"')
                        .replace("runs = 40", "runs = 3"))
    res = run_sweep(sc, tmp_path / "f", backend="local", progress=False, figures=False)
    tab, _ = read_results(res.out)
    c = tab.to_pydict()
    assert len(c["rollout"]) == 6
    bad = [i for i, m in enumerate(c["parameters.m"]) if m < 0]
    assert bad == [3, 4, 5]
    assert all(c["status_name"][i] == "MassMatrixError" and c["status"][i] > 0 for i in bad)
    assert all(np.isnan(c["y_rms"][i]) and c["fail_time"][i] == 0.0 for i in bad)
    assert all(c["status_name"][i] == "ok" for i in range(3))
    s = res.summary
    assert s["status"] == {"MassMatrixError": 3, "ok": 3}


def test_cli_runs_checks_and_reports(tmp_path, capsys):
    f = tmp_path / "s.toml"
    f.write_text(TRACK.replace("runs = 40", "runs = 4"))
    assert main(["sweep", str(f), "--check"]) == 0
    assert "valid tracking scenario" in capsys.readouterr().out
    out = tmp_path / "o"
    assert main(["sweep", str(f), "--out", str(out), "--backend", "local", "--no-progress", "--no-figures"]) == 0
    text = capsys.readouterr().out
    assert "8 rollouts" in text and "compiled ukdyn.fast batch kernels" in text
    assert main(["sweep", "--report", str(out), "--no-figures"]) == 0
    f.write_text(TRACK.replace("runs = 40", "runs = -4").replace("seed", "sead"))
    assert main(["sweep", str(f), "--out", str(tmp_path / "p")]) == 2
    err = capsys.readouterr().err
    assert "line 3: study.runs: must be >= 1" in err and "line 4: study.sead: unknown key 'sead'; did you mean 'seed'?" in err
    assert not (tmp_path / "p").exists()  # nothing written before the scenario is valid


@pytest.mark.slow
def test_builtin_robustness_scenario_equals_robustness_study(tmp_path):
    from ukdyn.control.robustness import robustness_study

    text = builtin_scenario_path("robustness").read_text()
    for a, b in (("runs = 10", "runs = 2"), ("t_final = 5.0", "t_final = 0.3"), ("window = [2.0, 5.0]", "window = [0.12, 0.3]"),
                 ("seed = 0", "seed = 5"), ('names = ["paper", "regular", "lqr"]', 'names = ["paper", "regular"]'),
                 ('[[trajectory]]\nbuiltin = "eight"\n', "")):
        assert a in text
        text = text.replace(a, b)
    res = run_sweep(parse_scenario(text), tmp_path / "r", backend="local", progress=False, figures=False, chunk_size=2)
    ref = robustness_study(trajectories=("ellipse",), runs=2, seed=5, t_final=0.3, controllers=("paper", "regular"),
                           workers=1)
    c = read_results(res.out)[0].to_pydict()
    rows = list(zip(c["trajectory"], c["controller"], c["case"]))
    assert len(rows) == len(ref.rows) == 6
    for r in ref.rows:
        i = rows.index((r["trajectory"], r["controller"], -1 if r["case"] == "ideal" else r["case"]))
        for m in ("x_rms", "y_rms", "pos_rms", "final_error", "max_heading_error", "peak_torque",
                  "saturated_fraction", "failed"):
            assert c[m][i] == r[m], (r, m)
    said = "compiled closed loop (ukdyn.fast.study" if ref.settings["engine"] == "fast" else "Python closed-loop rollout"
    assert any(said in n for n in res.summary["engine"]), res.summary["engine"]


@pytest.mark.slow
@pytest.mark.parametrize("options, study", [
    # the defaults' disturbances on one trajectory, two forked workers (chunks come back in order)
    (["--trajectory", "ellipse", "--controllers", "paper,regular", "--workers", "2"],
     dict(trajectories=("ellipse",), controllers=("paper", "regular"))),
    # a custom plan, and the newer perturbations (declared torque limit and delay, external force, process noise)
    (["--trajectory", "custom", "--xi", "1.5*cos(gamma)", "--eta", "0.5*sin(gamma)", "--gamma-law", "2*t",
      "--controllers", "regular,lqr-bounded", "--torque-limit", "3", "--delay-steps", "1", "--external-force", "0.2,0",
      "--force-arm", "0.05", "--process-noise", "0.01", "--mass-error", "0.2", "--workers", "1"],
     dict(custom=True, controllers=("regular", "lqr-bounded"),
          disturbances=dict(parameter_scale={"m": 1.2, "I_zz": 1.1}, torque_limit=3.0, delay_steps=1,
                            external_force=(0.2, 0.0), force_arm=0.05, process_noise=(0.01,) * 3))),
])
def test_robustness_command_runs_the_scenario_with_the_study_numbers(tmp_path, options, study):
    """`ukdyn robustness` (now a scenario through the sweep runner) writes the files of robustness_study +
    write_study byte for byte: results.csv, summary.json (settings, medians, worst) and report.html."""
    import filecmp

    from ukdyn.control import Disturbances, robustness_study, write_study
    from ukdyn.planning import GAMMA, T, Path, Plan, TimeLaw

    base = ["robustness", "--runs", "2", "--seed", "5", "--t-final", "0.3", "--no-progress", "--no-figures"]
    assert main([*base, *options, "--out", str(tmp_path / "cli")]) == 0
    assert not (tmp_path / "cli.sweep").exists()  # the chunks are removed once the study is written
    d = dict(lateral=0.05, heading=0.05, position_noise=1e-3, heading_noise=1e-3)
    d.update(study.get("disturbances", {}))
    d.setdefault("parameter_scale", {"m": 1.1, "I_zz": 1.1})
    trajs = study.get("trajectories")
    if study.get("custom"):
        trajs = (Plan(Path(1.5 * sp.cos(GAMMA), 0.5 * sp.sin(GAMMA), name="custom"), TimeLaw(2 * T, name="custom"),
                      heading="forward", name="custom"),)
    ref = robustness_study(trajectories=trajs, runs=2, seed=5, t_final=0.3, controllers=study["controllers"],
                           disturbances=Disturbances(**d), workers=1)
    write_study(ref, tmp_path / "lib", figures=False)
    for f in ("results.csv", "summary.json"):
        assert filecmp.cmp(tmp_path / "cli" / f, tmp_path / "lib" / f, shallow=False), f


def test_overwrite_never_deletes_files_ukdyn_did_not_write(scenario, tmp_path, monkeypatch):
    # review2: `ukdyn sweep S --out . --overwrite` used to empty the current directory, and
    # `--overwrite` on any foreign non-empty directory deleted its files
    from ukdyn.sweep.layout import layout_of
    from ukdyn.sweep.storage import ChunkStore

    layout = layout_of(scenario.data)
    work = tmp_path / "work"
    (work / "sub").mkdir(parents=True)
    (work / "keep.txt").write_text("mine")
    monkeypatch.chdir(work)
    for out in (".", str(work), str(tmp_path)):
        with pytest.raises(ukdyn.errors.OutputPathError, match="current directory"):
            ChunkStore(out, scenario, layout, overwrite=True)
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "precious.txt").write_text("x")
    with pytest.raises(ukdyn.errors.OutputExistsError, match="did not write it"):
        ChunkStore(foreign, scenario, layout, overwrite=True)
    # a sweep directory with a stranger's file in it: refused too, even for another scenario
    sw = tmp_path / "sw"
    ChunkStore(sw, scenario, layout)
    (sw / "notes.txt").write_text("x")
    other = parse_scenario(TRACK.replace("seed = 7", "seed = 8"))
    with pytest.raises(ukdyn.errors.OutputPathError, match="notes.txt"):
        ChunkStore(sw, other, layout_of(other.data), overwrite=True)
    assert (work / "keep.txt").read_text() == "mine" and (work / "sub").is_dir()
    assert (foreign / "precious.txt").exists() and (sw / "notes.txt").exists()
    # a sweep directory holding only its own files is still replaced by --overwrite
    (sw / "notes.txt").unlink()
    ChunkStore(sw, other, layout_of(other.data), overwrite=True)
    assert json.loads((sw / "manifest.json").read_text())["fingerprint"] == other.fingerprint
