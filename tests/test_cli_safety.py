"""The CLI as a careless or hostile user meets it, driven in subprocesses.

Every case runs ``python -m ukdyn`` with a time limit, in a scratch directory
holding canary files, and checks the exit status, that stderr is one line
without a traceback, and that nothing outside ukdyn's own output changed.
Signals (SIGINT, SIGTERM, SIGKILL) are sent while the output is being written;
the directory is inspected afterwards and a rerun must clean up.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"
LIMIT = 60.0  # s per subprocess; the fast cases take ~1-3 s on one core
GALLERY = ["gallery", "pendulum", "--t-final", "0.1", "--no-animation", "--no-progress"]  # ~2 s, writes 4 files


@pytest.fixture()
def work(tmp_path: Path) -> Path:
    """A scratch current directory with the user's own files in it."""
    w = tmp_path / "work"
    (w / "mine").mkdir(parents=True)
    (w / "notes.txt").write_text("the user's notes\n")
    (w / "mine" / "keep.txt").write_text("keep me\n")
    (tmp_path / "home").mkdir()
    return w


def _env(work: Path) -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(SRC)
    env["MPLBACKEND"] = "Agg"
    env["HOME"] = str(work.parent / "home")  # `--out ~` must be refused: point it at a scratch home
    env["MPLCONFIGDIR"] = str(work.parent / "mplconfig")
    env.setdefault("UKDYN_CACHE_DIR", str(work.parent / "cache"))
    env.pop("PYTHONWARNINGS", None)
    return env


def ukdyn(work: Path, *argv: str, limit: float = LIMIT) -> subprocess.CompletedProcess:
    """Run the CLI in ``work`` and return the finished process (fails the test after ``limit`` s)."""
    try:
        return subprocess.run([sys.executable, "-m", "ukdyn", *argv], cwd=work, env=_env(work), capture_output=True,
                              text=True, timeout=limit)
    except subprocess.TimeoutExpired:
        pytest.fail(f"ukdyn {' '.join(argv)} took longer than {limit} s")


def snapshot(root: Path) -> dict[str, str]:
    """Every path below ``root`` with the content of its files (not the caches of the runs)."""
    out = {}
    for p in sorted(root.rglob("*")):
        rel = p.relative_to(root).as_posix()
        if rel.split("/")[0] in ("cache", "mplconfig"):
            continue
        out[rel] = p.read_text(errors="replace") if p.is_file() and not p.is_symlink() else ("<dir>" if p.is_dir() else "<link>")
    return out


def one_line_error(proc: subprocess.CompletedProcess, rc: int = 2) -> str:
    err = proc.stderr.strip()
    assert proc.returncode == rc, (proc.returncode, proc.stderr)
    assert "Traceback" not in err, err
    assert len(err.splitlines()) == 1, err
    return err


def leftovers(d: Path) -> list[str]:
    return sorted(p.name for p in d.iterdir() if p.name.startswith(".") and (".tmp-" in p.name or ".old-" in p.name))


def marked_output(path: Path, files: dict[str, str]) -> None:
    """An earlier ukdyn output (written through the library, marker included)."""
    from ukdyn.io import atomic_output_dir

    with atomic_output_dir(path) as tmp:
        for name, text in files.items():
            (tmp / name).write_text(text)


# ----------------------------------------------------------- no data loss
@pytest.mark.parametrize("argv, says", [
    (["simulate", "--out", ".", "--overwrite"], "it is the current directory"),
    (["simulate", "--out", "", "--overwrite"], "argument --out: needs a directory name"),
    (["gallery", "pendulum", "--out", "..", "--overwrite"], "it contains your home directory"),  # HOME = ../home
    (["gallery", "pendulum", "--out", "../..", "--overwrite"], "it contains"),
    (["simulate", "--out", "/", "--overwrite"], "root directory"),
    (["simulate", "--out", "~HOME~", "--overwrite"], "your home directory"),
    (["simulate", "--out", "mine", "--overwrite"], "ukdyn did not write it"),
    (["simulate", "--out", "mine"], "exists and is not empty"),
    (["paper", "--out", "mine", "--overwrite"], "ukdyn did not write it"),
    (["robustness", "--out", "mine", "--overwrite"], "ukdyn did not write it"),
    (["simulate", "--out", "notes.txt"], "not a directory"),
    (["simulate", "--out", "notes.txt/run"], "notes.txt is a file"),
    (["simulate", "--out", "/proc/ukdyn-run"], "is not writable"),
])
def test_refused_output_leaves_every_file(work, argv, says):
    argv = [str(work.parent / "home") if a == "~HOME~" else a for a in argv]
    before = snapshot(work.parent)
    t0 = time.perf_counter()
    err = one_line_error(ukdyn(work, *argv, "--no-progress"))
    assert says in err, err
    assert "--out" in err or "output" in err
    assert snapshot(work.parent) == before
    assert time.perf_counter() - t0 < LIMIT / 2  # refused before any work, not after the run


def test_marked_output_with_a_foreign_file_is_not_replaced(work):
    marked_output(work / "run", {"history.csv": "t\n0\n"})
    (work / "run" / "my-analysis.ipynb").write_text("{}")
    before = snapshot(work)
    err = one_line_error(ukdyn(work, *GALLERY, "--out", "run", "--overwrite"))
    assert "files ukdyn did not write (my-analysis.ipynb)" in err
    assert snapshot(work) == before


def test_symlink_output_is_refused(work):
    (work / "link").symlink_to(work / "mine", target_is_directory=True)
    before = snapshot(work)
    err = one_line_error(ukdyn(work, "simulate", "--out", "link", "--overwrite", "--no-progress"))
    assert "symbolic link" in err
    assert snapshot(work) == before


@pytest.mark.skipif(not hasattr(os, "geteuid") or os.geteuid() == 0, reason="root writes everywhere")
def test_unwritable_parent_is_refused_before_work(work):
    ro = work / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        err = one_line_error(ukdyn(work, *GALLERY, "--out", "ro/run"))
    finally:
        ro.chmod(0o700)
    assert "not writable" in err and not list(ro.iterdir())


def test_overwrite_replaces_own_output_only(work):
    proc = ukdyn(work, *GALLERY, "--out", "run")
    assert proc.returncode == 0, proc.stderr
    marker = json.loads((work / "run" / ".ukdyn-output").read_text())
    assert marker["writer"] == "ukdyn" and marker["state"] == "complete"
    assert marker["command"].startswith("ukdyn gallery pendulum")
    assert set(marker["files"]) == {p.name for p in (work / "run").iterdir()} - {".ukdyn-output"}
    # without --overwrite: refused at once
    err = one_line_error(ukdyn(work, *GALLERY, "--out", "run"))
    assert "pass --overwrite" in err
    assert (work / "notes.txt").read_text() == "the user's notes\n" and leftovers(work) == []
    # replacing it with --overwrite: test_sigkill_mid_write_then_rerun_cleans_up


# ----------------------------------------------------------- bad arguments
# (tracebacks and wrong messages; the other argument checks run in-process in test_cli_vocabulary.py)
@pytest.mark.parametrize("argv, says", [
    (["simulate", "--a", "0"], "argument --a: must be nonzero"),
    (["simulate", "--beta", "0"], "argument --beta: must be nonzero"),
    (["robustness", "--dt", "0"], "argument --dt: must be positive"),
    (["robustness", "--dt", "nan"], "argument --dt: must be positive and finite"),
    (["robustness", "--runs", "1000000000"], "argument --runs: must be between 1 and"),
    (["robustness", "--controllers", ","], "argument --controllers: no controller"),
    (["simulate", "--t", "3"], "unrecognized arguments: --t 3"),  # no prefix abbreviation to --trajectory
])
def test_bad_arguments_one_line_no_side_effect(work, argv, says):
    before = snapshot(work.parent)
    err = one_line_error(ukdyn(work, *argv, "--out", "never", "--no-progress"))
    assert says in err, err
    assert snapshot(work.parent) == before


def test_debug_shows_the_traceback(work):
    proc = ukdyn(work, "simulate", "--out", "notes.txt", "--debug")
    assert proc.returncode != 0 and "Traceback" in proc.stderr and "OutputExistsError" in proc.stderr


# ----------------------------------------------------------------- signals
def _start(work: Path, *argv: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "ukdyn", *argv], cwd=work, env=_env(work), text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True)


def _wait_for_tmp(work: Path, proc: subprocess.Popen, name: str) -> Path:
    """Block until the run's temporary output directory exists with its marker (it is writing)."""
    deadline = time.monotonic() + LIMIT
    while time.monotonic() < deadline:
        tmp = [p for p in work.iterdir() if p.name.startswith(f".{name}.tmp-") and (p / ".ukdyn-output").exists()]
        if tmp:
            return tmp[0]
        if proc.poll() is not None:
            pytest.fail(f"ukdyn finished before writing: rc={proc.returncode} {proc.stderr.read()}")
        time.sleep(0.002)
    proc.kill()
    pytest.fail("no temporary output directory appeared")


def _finish(proc: subprocess.Popen) -> tuple[int, str]:
    try:
        _, err = proc.communicate(timeout=LIMIT)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        pytest.fail("ukdyn did not stop after the signal")
    return proc.returncode, err


@pytest.mark.parametrize("sig, rc, says", [(signal.SIGINT, 130, "interrupted (SIGINT)"),
                                           (signal.SIGTERM, 143, "terminated (SIGTERM)")])
def test_signal_mid_write_keeps_the_old_output(work, sig, rc, says):
    marked_output(work / "run", {"old.txt": "previous results\n"})
    before = snapshot(work)
    proc = _start(work, *GALLERY, "--out", "run", "--overwrite")
    _wait_for_tmp(work, proc, "run")
    proc.send_signal(sig)
    code, err = _finish(proc)
    assert code == rc, err
    assert err.strip().splitlines() == [f"ukdyn gallery: {says}; no partial output was left"], err
    assert leftovers(work) == []  # the temporary directory was removed on the way out
    assert snapshot(work) == before  # the old output is in place, untouched


def test_sigkill_mid_write_then_rerun_cleans_up(work):
    marked_output(work / "run", {"old.txt": "previous results\n"})
    proc = _start(work, *GALLERY, "--out", "run", "--overwrite")
    tmp = _wait_for_tmp(work, proc, "run")
    proc.send_signal(signal.SIGKILL)
    code, _ = _finish(proc)
    assert code == -signal.SIGKILL
    assert (work / "run" / "old.txt").read_text() == "previous results\n"  # old output in place
    assert tmp.is_dir() and (tmp / ".ukdyn-output").is_file()  # a leftover a killed run cannot remove
    proc = ukdyn(work, *GALLERY, "--out", "run", "--overwrite")
    assert proc.returncode == 0, proc.stderr
    assert f"removed the temporary directory {tmp} an interrupted run left" in proc.stderr
    assert leftovers(work) == []
    assert not (work / "run" / "old.txt").exists() and (work / "run" / "summary.json").is_file()
    assert (work / "notes.txt").read_text() == "the user's notes\n"


def _dead_pid() -> int:
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


def test_rerun_restores_a_backup_of_a_swap_cut_in_two(work):
    """Killed between the two renames: the old output sits in its backup and the new one in tmp."""
    import shutil

    dead = _dead_pid()
    elsewhere = work.parent / "elsewhere"
    elsewhere.mkdir()
    marked_output(elsewhere / "old", {"old.txt": "previous results\n"})
    marked_output(elsewhere / "new", {"new.txt": "new, complete\n"})
    shutil.copytree(elsewhere / "old", work / f".run.old-{dead}-0-abcd1234")
    shutil.copytree(elsewhere / "new", work / f".run.tmp-{dead}-0-xyz")
    shutil.copytree(elsewhere / "new", work / f".run.tmp-{os.getpid()}-0-live")  # owner alive: not touched
    (work / f".notes.tmp-{dead}-0-zz").mkdir()
    (work / f".notes.tmp-{dead}-0-zz" / "user.txt").write_text("no marker: not ukdyn's")
    # a run into the same parent that stops at once (custom path without expressions) still recovers
    proc = ukdyn(work, "simulate", "--trajectory", "custom", "--out", "other", "--no-progress")
    assert proc.returncode == 2 and "needs --xi" in proc.stderr.splitlines()[-1]
    assert f"restored {work / 'run'} from the backup" in proc.stderr
    assert (work / "run" / "old.txt").read_text() == "previous results\n"
    assert leftovers(work) == [f".notes.tmp-{dead}-0-zz", f".run.tmp-{os.getpid()}-0-live"]
    assert not (work / "other").exists()


@pytest.mark.slow
def test_ctrl_c_during_parallel_study_is_one_line(work):
    """Ctrl-C reaches the whole process group: the forked workers must stay silent."""
    proc = _start(work, "robustness", "--trajectory", "ellipse", "--runs", "6", "--workers", "2", "--t-final", "1",
                  "--controllers", "regular", "--no-figures", "--no-progress", "--out", "study")
    deadline = time.monotonic() + 4 * LIMIT
    children = Path(f"/proc/{proc.pid}/task/{proc.pid}/children")
    while time.monotonic() < deadline and proc.poll() is None:
        if children.exists() and len(children.read_text().split()) >= 2:
            break
        time.sleep(0.01)
    else:
        proc.kill()
        pytest.fail("the study did not start its workers")
    time.sleep(0.3)
    os.killpg(proc.pid, signal.SIGINT)
    code, err = _finish(proc)
    assert code == 130, err
    assert err.strip().splitlines() == ["ukdyn robustness: interrupted (SIGINT); no partial output was left"], err
    assert not (work / "study").exists() and leftovers(work) == []
