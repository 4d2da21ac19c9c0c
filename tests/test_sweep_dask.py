"""ukdyn.sweep for real: a 2-worker LocalCluster started and stopped here, a worker killed
mid-chunk, and the `ukdyn sweep` process SIGKILLed mid-way and restarted — every time the final
table is byte-identical to an uninterrupted in-process run."""

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from ukdyn.sweep import parse_scenario, run_sweep

distributed = pytest.importorskip("distributed")
pytest.importorskip("numba")
pytest.importorskip("pyarrow")

SRC = str(Path(__file__).resolve().parents[1] / "src")

HEAVY = """\
[study]
name = "kill-test"
runs = {runs}
seed = 11
t_final = 5.0
chunk_size = {chunk}
metrics = ["x_rms", "y_rms", "final_error"]
[model]
robot = "unicycle"
[[trajectory]]
builtin = "ellipse"
[perturbations.parameters.m]
dist = "normal"
mean = 1.0
std = 0.05
[perturbations.q0.y]
dist = "normal"
mean = 0.0
std = 1e-4
"""


def _bytes(d):
    return (Path(d) / "results.parquet").read_bytes()


@pytest.fixture(scope="module")
def cluster():
    from distributed import Client, LocalCluster

    env = {"UKDYN_CACHE_DIR": os.environ.get("UKDYN_CACHE_DIR", ""), "PYTHONPATH": SRC + os.pathsep
           + os.environ.get("PYTHONPATH", "")}
    lc = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                      silence_logs=50, env={k: v for k, v in env.items() if v})
    client = Client(lc)
    try:
        yield client
    finally:
        client.close()
        lc.close()


def test_own_cluster_runs_kernels_on_worker_threads_bit_identical(tmp_path):
    # the default local cluster of a compiled study: 2 workers as threads of this process, which share
    # the study; the Dask run first, so both threads load the SIMD kernels at the same time
    sc = parse_scenario(HEAVY.format(runs=2100, chunk=1050).replace("seed = 11", "seed = 12"))
    res = run_sweep(sc, tmp_path / "dask", backend="dask", workers=2, progress=False, figures=False)
    assert "local cluster (threads): 2 workers, 2 threads" in res.backend
    ref = run_sweep(sc, tmp_path / "local", backend="local", progress=False, figures=False, chunk_size=700)
    assert _bytes(ref.out) == _bytes(res.out)


@pytest.mark.parametrize("scenario, processes, expected", [
    ("kernels", None, False),  # the batch kernels release the GIL: threads
    ("kernels", True, True),  # asked for
    ("python", None, True),  # a gallery system's Python controller holds the GIL: processes
    ("robustness", None, True),  # Python closed loops (EKF, sampled feedback, LQR)
    ("robustness", False, False),
])
def test_worker_layout_of_the_own_cluster(monkeypatch, tmp_path, scenario, processes, expected):
    import ukdyn.sweep.runner as runner

    seen = []

    class Started(Exception):
        pass

    def backend(**kw):
        seen.append(kw["processes"])
        raise Started

    monkeypatch.setattr(runner, "DaskBackend", backend)
    sc = {
        "kernels": parse_scenario(HEAVY.format(runs=600, chunk=100)),
        "python": parse_scenario('[study]\nruns = 2\nt_final = 0.2\ndt = 0.01\n[model]\ngallery = "trailer"\n'),
        "robustness": "robustness",
    }[scenario]
    with pytest.raises(Started):
        run_sweep(sc, tmp_path / "o", backend="dask", processes=processes, progress=False, figures=False)
    assert seen == [expected]


@pytest.mark.slow
def test_two_worker_cluster_by_address_equals_local(cluster, tmp_path):
    sc = parse_scenario(HEAVY.format(runs=600, chunk=100).replace("t_final = 5.0", "t_final = 0.5"))
    ref = run_sweep(sc, tmp_path / "local", backend="local", progress=False, figures=False)
    # --scheduler ADDRESS: an existing cluster, reached by its address (a new client of our own)
    res = run_sweep(sc, tmp_path / "dask", scheduler=cluster.scheduler.address, progress=False, figures=False,
                    chunk_size=35)
    assert res.backend.startswith("Dask") and "2 workers" in res.backend
    assert _bytes(ref.out) == _bytes(res.out)


@pytest.mark.slow
def test_worker_killed_mid_chunk_is_retried(cluster, tmp_path):
    sc = parse_scenario(HEAVY.format(runs=6000, chunk=750))
    ref = run_sweep(sc, tmp_path / "local", backend="local", progress=False, figures=False)
    cluster.run(lambda: None)  # both workers up
    pids_before = set(cluster.run(os.getpid).values())
    box: dict = {}

    def go():
        try:
            box["res"] = run_sweep(sc, tmp_path / "dask", client=cluster, progress=False, figures=False)
        except BaseException as exc:  # noqa: BLE001 - reported below
            box["exc"] = exc

    th = threading.Thread(target=go)
    th.start()
    killed = None
    chunks = tmp_path / "dask" / "chunks"
    deadline = time.monotonic() + 120
    while killed is None and th.is_alive() and time.monotonic() < deadline:
        done = len(list(chunks.glob("chunk-*.parquet"))) if chunks.is_dir() else 0
        busy = [w for w, keys in cluster.processing().items() if keys]
        if done >= 1 and busy:
            pid = cluster.run(os.getpid, workers=[busy[0]])[busy[0]]
            os.kill(pid, signal.SIGKILL)  # the worker dies in the middle of its chunk
            killed = pid
        time.sleep(0.02)
    th.join(timeout=300)
    assert "exc" not in box, box.get("exc")
    assert killed is not None, "the sweep finished before a worker could be killed"
    assert killed in pids_before
    res = box["res"]
    assert _bytes(ref.out) == _bytes(res.out)
    assert res.rollouts == 6000


@pytest.mark.slow
def test_sigkill_and_rerun_is_bit_identical(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text(HEAVY.format(runs=8000, chunk=200))
    ref = run_sweep(parse_scenario(f.read_text(), source=str(f)), tmp_path / "ref", backend="local",
                    progress=False, figures=False)
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "ukdyn", "sweep", str(f), "--out", str(out), "--backend", "local", "--no-figures"]
    env = {**os.environ, "PYTHONPATH": SRC + os.pathsep + os.environ.get("PYTHONPATH", "")}
    p = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and p.poll() is None:
        if len(list((out / "chunks").glob("chunk-*.parquet"))) >= 3 if (out / "chunks").is_dir() else False:
            p.send_signal(signal.SIGKILL)
            break
        time.sleep(0.01)
    p.wait(timeout=60)
    assert p.returncode == -signal.SIGKILL, "the sweep ended before it could be killed"
    partial = len(list((out / "chunks").glob("chunk-*.parquet")))
    assert 3 <= partial < 40 and not (out / "results.parquet").exists()
    r = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert f"{40 - partial} chunks computed, {partial} resumed" in r.stdout
    assert _bytes(out) == _bytes(ref.out)
    assert not list(out.rglob(".*.tmp"))  # temporaries of the killed run are removed on resume


UNGUARDED = """\
import sys
from ukdyn.sweep import run_sweep
print("imported as", __name__, flush=True)
out = run_sweep(sys.argv[1], sys.argv[2], backend="dask", workers=2, processes=True, progress=False, figures=False)
print("rollouts", out.rollouts, flush=True)
"""


@pytest.mark.slow
def test_unguarded_script_with_worker_processes_says_what_to_do(tmp_path):
    """A script that calls run_sweep(processes=True) at module level: the worker processes import it as
    __mp_main__, where run_sweep refuses to start a second sweep (multiprocessing's bootstrapping check)
    with the fix in its message; a worker that died of it makes the script's sweep stop with the same
    fix in its SweepError (before: a nested cluster in every worker and 'Nanny failed to start' alone).
    Under the guard the same script completes."""
    sc = tmp_path / "s.toml"
    sc.write_text(HEAVY.format(runs=40, chunk=20))
    env = {**os.environ, "PYTHONPATH": SRC + os.pathsep + os.environ.get("PYTHONPATH", "")}
    fix = 'call run_sweep under `if __name__ == "__main__":`'
    for guarded in (False, True):
        script = tmp_path / f"script_{guarded}.py"
        body = UNGUARDED.replace("out = run_sweep", "if __name__ == '__main__':\n    out = run_sweep").replace(
            'print("rollouts"', '    print("rollouts"') if guarded else UNGUARDED
        script.write_text(body)
        r = subprocess.run([sys.executable, str(script), str(sc), str(tmp_path / f"out_{guarded}")], env=env,
                           capture_output=True, text=True, timeout=300)
        if guarded:
            assert r.returncode == 0, r.stderr[-3000:]
            assert fix not in r.stderr and "rollouts 40" in r.stdout
            continue
        assert "imported as __mp_main__" in r.stdout
        assert fix in r.stderr  # the workers' refusal
        if r.returncode != 0:  # the sweep lost its workers: its own error names the fix too
            assert "SweepError" in r.stderr and "or pass processes=False" in r.stderr, r.stderr[-3000:]
        else:
            assert "rollouts 40" in r.stdout
