"""`ukdyn robustness` prints how many Monte-Carlo runs diverged (review2: the table showed only
'inf' in every column, with no count)."""

import pytest

from ukdyn.cli import main


def test_table_counts_diverged_runs(tmp_path, capsys):
    base = ["robustness", "--trajectory", "ellipse", "--controllers", "paper", "--runs", "2", "--t-final", "0.05",
            "--workers", "1", "--no-figures", "--no-progress"]
    # the 5 cm initial offset exceeds a 1 cm divergence threshold at t = 0: both runs diverge
    assert main([*base, "--out", str(tmp_path / "a"), "--divergence-error", "0.01"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].split()[-1] == "diverged"
    assert lines[1].split()[0] == "ellipse/paper" and lines[1].split()[-1] == "2/2"
    assert main([*base, "--out", str(tmp_path / "b")]) == 0
    assert capsys.readouterr().out.splitlines()[1].split()[-1] == "0/2"


def test_custom_expressions_with_a_builtin_trajectory_are_refused(tmp_path, capsys):
    # review2: `--trajectory ellipse --xi ...` silently ran the custom plan (or complained that
    # "--trajectory custom needs --xi, --eta and --gamma-law")
    out = tmp_path / "o"
    argv = ["robustness", "--trajectory", "ellipse", "--xi", "cos(gamma)", "--eta", "sin(gamma)",
            "--gamma-law", "t", "--runs", "1", "--out", str(out)]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert "cannot be combined with --trajectory ellipse" in err and len(err.splitlines()) == 1
    assert not out.exists()
    with pytest.raises(SystemExit) as exc:
        main(["robustness", "--external-force", "1,2,3", "--out", str(out)])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "two comma-separated ones, got 3" in err and "tangential" not in err


def _settings(out):
    import json

    return json.loads((out / "summary.json").read_text())["settings"]


def test_engine_option_reaches_the_study(tmp_path, capsys):
    """`--engine python` is recorded in the study's settings; an unknown engine is refused by argparse;
    the scenario key is checked with the closest valid choice."""
    from ukdyn.sweep import ScenarioError, parse_scenario

    base = ["robustness", "--trajectory", "ellipse", "--controllers", "paper", "--runs", "1", "--t-final", "0.05",
            "--workers", "1", "--no-figures", "--no-progress"]
    assert main([*base, "--engine", "python", "--out", str(tmp_path / "p")]) == 0
    st = _settings(tmp_path / "p")
    assert st["engine"] == "python"
    with pytest.raises(SystemExit) as exc:
        main([*base, "--engine", "gpu", "--out", str(tmp_path / "g")])
    assert exc.value.code == 2 and "invalid choice: 'gpu'" in capsys.readouterr().err
    text = '[study]\nkind = "robustness"\nruns = 1\nengine = "fats"\n[model]\nrobot = "unicycle"\n' \
           '[[trajectory]]\nbuiltin = "ellipse"\n[controller]\nnames = ["paper"]\n'
    with pytest.raises(ScenarioError, match=r"line 4: study.engine: 'fats' is not one of .*did you mean 'fast'"):
        parse_scenario(text)
    tracking = text.replace('kind = "robustness"', 'kind = "tracking"').replace('engine = "fats"', 'engine = "fast"')
    with pytest.raises(ScenarioError, match="engine is a setting of robustness studies"):
        parse_scenario(tracking)


@pytest.mark.slow
def test_engine_fast_equals_python_through_the_cli(tmp_path):
    """The same CLI study on the compiled loop and on the Python rollouts: the same rows to 1e-9 relative."""
    import csv

    base = ["robustness", "--trajectory", "ellipse", "--controllers", "regular,kanayama", "--runs", "2",
            "--t-final", "0.5", "--workers", "1", "--no-figures", "--no-progress"]
    rows = {}
    for eng in ("fast", "python"):
        out = tmp_path / eng
        assert main([*base, "--engine", eng, "--out", str(out)]) == 0
        assert _settings(out)["engine"] == eng
        with open(out / "results.csv") as f:
            rows[eng] = list(csv.DictReader(f))
    assert len(rows["fast"]) == len(rows["python"]) == 6
    for a, b in zip(rows["fast"], rows["python"]):
        for k, v in b.items():
            try:
                x, y = float(a[k]), float(v)
            except ValueError:
                assert a[k] == v, k
                continue
            assert abs(x - y) <= 1e-9 * abs(y) + 1e-12 or (x != x and y != y), (k, x, y)
