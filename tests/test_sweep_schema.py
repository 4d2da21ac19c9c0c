"""Scenario files: every problem listed at once, with key path and line; unknown keys get the closest one."""

import numpy as np
import pytest

from ukdyn.sweep import ScenarioError, builtin_scenarios, load_scenario, parse_scenario
from ukdyn.sweep.layout import case_rng, case_states, case_uniforms, layout_of
from ukdyn.sweep.schema import key_lines

BAD = """\
[study]
runs = 0
sed = 3
dt = -1
metrics = ["y_rms", "y_rsm"]

[model]
robot = "unicycle"

[[trajectory]]
builtin = "ellipse"

[[trajectory]]
name = "wavy"
xi = "1.5*cos(gamma)"
eta = "__import__('os').system('true')"
time_law = "2*t"

[perturbations.parameters.m]
dist = "normal"
mean = 1.0
sdt = 0.1

[perturbations.q0.y]
dist = "uniform"
low = 1
high = 0

[controler]
names = ["paper"]
"""


def _problems(text, full=False):
    with pytest.raises(ScenarioError) as ei:
        parse_scenario(text, source="bad.toml", full=full)
    return ei.value


def test_every_problem_listed_with_key_path_and_line():
    err = _problems(BAD)
    got = {(p.line, p.path) for p in err.problems}
    assert (2, "study.runs") in got
    assert (3, "study.sed") in got
    assert (4, "study.dt") in got
    assert (5, "study.metrics[1]") in got
    assert (16, "trajectory[1].eta") in got
    assert (22, "perturbations.parameters.m.sdt") in got
    assert (27, "perturbations.q0.y.high") in got
    assert (29, "controler") in got
    text = str(err)
    assert "did you mean 'seed'?" in text and "did you mean 'std'?" in text
    assert "did you mean 'y_rms'?" in text and "did you mean 'controller'?" in text
    assert "is not allowed" in text and "trajectory[1].eta" in text  # the restricted parser, never eval
    assert text.startswith("scenario bad.toml: ")
    # listed in line order, one line each
    lines = [p.line for p in err.problems]
    assert lines == sorted(lines)


def test_names_checked_against_the_model_in_the_same_list():
    text = BAD.replace("runs = 0", "runs = 2").replace("[perturbations.q0.y]", "[perturbations.q0.yy]") \
        .replace("[perturbations.parameters.m]", "[perturbations.parameters.mass]")
    text = text.replace("sed = 3", "seed = 3").replace("dt = -1", "dt = 0.01").replace('"y_rsm"', '"x_rms"') \
        .replace("__import__('os').system('true')", "sin(gamma)").replace("sdt", "std").replace("high = 0", "high = 2") \
        .replace("[controler]", "[controller]")
    err = _problems(text, full=True)
    assert [(p.line, p.path) for p in err.problems] == [(19, "perturbations.parameters.mass"),
                                                        (24, "perturbations.q0.yy")]
    assert "did you mean 'y'?" in str(err) and "['I_zz', 'L', 'R', 'm', 'sigma']" in str(err)


def test_toml_syntax_error_has_its_line():
    err = _problems("[study]\nruns = 3\nseed = = 1\n")
    assert err.problems[0].line == 3 and "not valid TOML" in err.problems[0].message


def test_structure_errors():
    err = _problems("[study]\nkind = \"trackin\"\n[model]\nrobot = \"unicycle\"\ngallery = \"pendulum\"\n")
    msgs = str(err)
    assert "line 2: study.kind: 'trackin' is not one of ['tracking', 'robustness']; did you mean 'tracking'?" in msgs
    assert "study: needs runs" in msgs
    assert "line 3: model: give exactly one of robot, gallery, entry_point" in msgs
    err = _problems('[study]\nruns = 2\n[model]\nentry_point = "not a path"\n[perturbations.parameters.m]\n'
                    'grid = [1, "x"]\n')
    assert {p.path for p in err.problems} == {"model.entry_point", "perturbations.parameters.m.grid"}


def test_key_lines_arrays_inline_and_multiline():
    text = ('a = 1\nb = [\n  1,\n  2,\n]\n[[t]]\nx = "s"\n[[t]]\nx = { p = 1, q = 2 }\n[t.sub]\ny = 3\n'
            '[u."quoted key"]\nz = 1\n')
    kl = key_lines(text)
    assert kl["a"] == 1 and kl["b"] == 2 and kl["t[0].x"] == 7 and kl["t[1].x"] == 9
    assert kl["t[1].x.q"] == 9 and kl["t[1].sub.y"] == 11 and kl["u.quoted key.z"] == 13


def test_builtin_scenarios_are_valid():
    assert {"robustness", "paper-ellipse"} <= set(builtin_scenarios())
    sc = load_scenario("robustness", full=False)
    assert sc.kind == "robustness" and sc.data["study"]["runs"] == 10
    lay = layout_of(sc.data)
    assert lay.n_cases == 2 * 11 and lay.n_rows == 66  # 2 trajectories x (ideal + 10) x 3 controllers
    sc2 = load_scenario("paper-ellipse", full=False)
    assert sc2.fingerprint != sc.fingerprint


def test_layout_cases_and_seeds_do_not_depend_on_chunks():
    sc = parse_scenario('[study]\nruns = 5\n[model]\nrobot = "unicycle"\n[[trajectory]]\nbuiltin = "ellipse"\n'
                        '[[trajectory]]\nbuiltin = "eight"\n[perturbations.parameters.R]\ngrid = [0.9, 1.0, 1.1]\n',
                        full=False)
    a, b = layout_of(sc.data, chunk_size=4), layout_of(sc.data, chunk_size=7)
    assert a.n_cases == b.n_cases == 2 * 3 * 5
    cases_a = [k for c in a.chunks() for k in a.chunk(c)]
    cases_b = [k for c in b.chunks() for k in b.chunk(c)]
    assert cases_a == cases_b == list(range(30))
    assert a.case(17) == (1, 0, 2) and a.key(17) == (1, 0, 2)
    x = case_rng(3, a.key(17)).standard_normal(4)
    y = np.random.default_rng(np.random.SeedSequence([3, 1, 0, 2])).standard_normal(4)
    assert np.array_equal(x, y)
    rb = load_scenario("robustness", full=False)
    lay = layout_of(rb.data)
    # robustness: the ideal case first, then runs; the key is the study's default_rng([seed, j, i])
    assert lay.case(0) == (0, 0, -1) and lay.case(11) == (1, 0, -1) and lay.key(13) == (1, 1)


@pytest.mark.parametrize("seed", [0, 1, 12345, 2**32 - 1, 2**40 + 3])
def test_vectorized_seed_states_equal_numpy_seedsequence(seed):
    keys = np.random.default_rng(seed % 97).integers(0, 2**32, size=(40, 3))
    keys[0] = 0
    got = case_states(seed, keys, 6)
    ref = np.array([np.random.SeedSequence([seed, *map(int, k)]).generate_state(6) for k in keys])
    assert got.dtype == np.uint32 and np.array_equal(got, ref)
    u = case_uniforms(seed, keys[:5], 3)
    w = np.array([np.random.SeedSequence([seed, *map(int, k)]).generate_state(3, np.uint64) for k in keys[:5]])
    assert np.array_equal(u, ((w >> np.uint64(11)).astype(float) + 0.5) * 2.0**-53)
    assert np.all((u > 0) & (u < 1))


@pytest.mark.parametrize("study, says", [
    ("t_final = 1.0\ndt = 0.003", "study.t_final: T - t0 = 1.0 is not an integer multiple of dt = 0.003"),
    ("t_final = 1e300\ndt = 0.005", "study.t_final: (T - t0)/dt = 2e+302 steps is more than the limit"),
])
def test_step_count_checked_before_any_work(study, says, tmp_path, capsys):
    # review2: these passed --check, then every chunk failed and the sweep said "rerun to compute the rest"
    text = f'[study]\nruns = 2\n{study}\n[model]\nrobot = "unicycle"\n[[trajectory]]\nbuiltin = "ellipse"\n'
    err = _problems(text)
    assert [(p.line, p.path) for p in err.problems] == [(3, "study.t_final")] and says in str(err)
    from ukdyn.cli import main

    f = tmp_path / "s.toml"
    f.write_text(text.replace("runs = 2", "runs = 2\nseeed = 1"))
    assert main(["sweep", str(f), "--check"]) == 2
    line = capsys.readouterr().err.strip()
    assert len(line.splitlines()) == 1 and "2 problems: (1) line 3: study.seeed: unknown key" in line
    assert "(2) line 4: study.t_final" in line


def test_sweep_takes_the_old_quiet_spelling_with_a_warning(capsys):
    # review2: every command accepts --quiet (deprecated) except sweep, which refused it
    from ukdyn.cli import main

    assert main(["sweep", "paper-ellipse", "--check", "--quiet"]) == 0
    assert "--quiet is deprecated; use --no-progress" in capsys.readouterr().err


def test_a_bad_expression_is_reported_once():
    # review2: a too-deep xi was listed twice, at trajectory[0].xi and again as "cannot build the trajectory"
    deep = "(" * 45 + "gamma" + ")" * 45
    text = f'[study]\nruns = 2\n[model]\nrobot = "unicycle"\n[[trajectory]]\nxi = "{deep}"\neta = "sin(gamma)"\ntime_law = "t"\n'
    err = _problems(text, full=True)
    assert [(p.line, p.path) for p in err.problems] == [(6, "trajectory[0].xi")]
    assert "nested more than 40 brackets deep" in str(err)


def test_runs_bounded_at_validation():
    """runs = 10¹² (years of work) is a scenario problem at its line, not a sweep that starts."""
    text = '[study]\nruns = 1000000000000\n[model]\nrobot = "unicycle"\n[[trajectory]]\nbuiltin = "ellipse"\n'
    err = _problems(text)
    assert [(p.line, p.path) for p in err.problems] == [(2, "study.runs")] and "must be <= 1e+09" in str(err)


def test_robustness_options_as_a_scenario_read_back_bit_for_bit():
    # `ukdyn robustness` writes its options as a scenario: floats round-trip exactly through the TOML
    # text, the newer keys are accepted, a bad one is refused with its key
    from ukdyn.control import Disturbances
    from ukdyn.sweep.robustness import robustness_scenario
    from ukdyn.sweep.schema import scenario_text

    d = Disturbances(parameter_scale={"m": 1 + 0.1, "R": 0.1 + 0.2}, lateral=0.05, heading=1 / 3, position_noise=1e-3,
                     heading_noise=1e-3, delay_steps=2, external_force=(0.2, -1e-7), force_arm=0.05,
                     divergence_error=0.5, torque_limit=3.0, process_noise=(0.01, 0.02, 0.03))
    sc = robustness_scenario(trajectories=("ellipse", {"name": "wavy", "xi": "1.5*cos(gamma)", "eta": "sin(gamma)",
                                                       "time_law": "2*t", "heading": "backward"}),
                             runs=3, disturbances=d, controllers=("kanayama", "lqr-bounded"), t_final=0.7,
                             omega=(80.0, 40.0))
    assert parse_scenario(scenario_text(sc.data)).data == sc.data
    ds = sc.data["disturbances"]
    assert ds["parameter_scale"] == {"m": 1.1, "R": 0.30000000000000004} and ds["heading"] == 1 / 3
    assert ds["external_force"] == [0.2, -1e-7] and ds["delay_steps"] == 2 and ds["divergence_error"] == 0.5
    assert sc.data["study"]["window"] == [0.4 * 0.7, 0.7] and sc.data["study"]["histories"] is True
    text = sc.text.replace("delay_steps = 2", "delay_steps = -1").replace("force_arm = 0.05", "force_arm = \"x\"")
    with pytest.raises(ScenarioError) as exc:
        parse_scenario(text)
    msgs = str(exc.value)
    assert "disturbances.delay_steps: must be >= 0" in msgs and "disturbances.force_arm: must be a finite number" in msgs
    with pytest.raises(ScenarioError, match="histories are stored by robustness studies|histories"):
        parse_scenario(load_scenario("paper-ellipse", full=False).text.replace("[study]\n", "[study]\nhistories = true\n"))


def test_robustness_names_match_the_study():
    """The schema keeps its own copy of the study's controller and metric names (so that validating a
    scenario imports no model code); the copies must stay equal to the study's."""
    from ukdyn.robots import unicycle_robustness as ur
    from ukdyn.robots.unicycle import TABLE1
    from ukdyn.sweep import schema

    assert schema.ROBUSTNESS_CONTROLLERS == ur.ALL_CONTROLLERS
    assert set(schema.UNICYCLE_PARAMETERS) == set(TABLE1)
    assert schema.ROBUSTNESS_METRICS + schema.ROBUSTNESS_EXTRA_METRICS == ur.METRICS


def test_robustness_scenario_of_a_custom_robot():
    """[model] parameters of a robustness scenario (ukdyn robustness --param): written by robustness_scenario,
    read back, and an unknown name is refused with the known ones, before any work."""
    from ukdyn.sweep.robustness import robustness_scenario
    from ukdyn.sweep.schema import scenario_text

    sc = robustness_scenario(trajectories=("ellipse",), runs=1, controllers=("kanayama",), t_final=0.2,
                             parameters={"m": 6.0, "R": 0.05})
    assert sc.data["model"] == {"robot": "unicycle", "parameters": {"m": 6.0, "R": 0.05}}
    assert parse_scenario(scenario_text(sc.data)).data == sc.data
    assert "parameters" not in robustness_scenario(trajectories=("ellipse",), runs=1, controllers=("kanayama",),
                                                   t_final=0.2).data["model"]
    with pytest.raises(ScenarioError, match=r"model.parameters: unknown unicycle parameter\(s\) \['mass'\]"):
        parse_scenario(sc.text.replace("m = 6.0", "mass = 6.0"))
