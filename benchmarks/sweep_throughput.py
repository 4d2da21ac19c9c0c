"""Throughput of the paper's job through ukdyn sweep (issue 15), every baseline in the same run.

The job: the built-in ``paper-ellipse`` scenario (Table 1 robot, ellipse of Eqs. (96)-(97), UK/UEP
law of Eq. (88), RK4 dt = 5 ms over 5 s = 1000 steps; m, I_zz and the initial y drawn per rollout).

Rows (rollouts per second, all on the same inputs):

* batch kernel, single process: ``CompiledSystem.rollout_batch`` on the pre-drawn inputs, numba
  threads = 1 and = 2 (the floor every other path is compared with);
* fork pool of today: ``ukdyn.parallel.fork_map`` over ``run_trackings`` jobs (``ukdyn.simulate``
  per rollout, what ukdyn had for many runs of the paper's job), and fork_map over chunks of the
  batch kernel (forked after compiling: the best a fork pool can do);
* ukdyn sweep: local backend; Dask LocalCluster with 1 and 2 single-threaded workers (threads of this
  process, the default for compiled kernels; 2 worker processes for comparison), warm (job built and
  kernels loaded on every worker before the clock starts) and cold (cluster start, model derivation
  and kernel load included).

Overhead of the cluster path = warm Dask rate vs the single-process batch kernel with as many
threads as workers (target <= 10 %).

``--million`` also runs 10^6 rollouts through ``ukdyn sweep`` (CLI, Dask on the cores) and prints
its wall time and peak memory; ``--scale N`` runs N rollouts through the CLI at two sizes (N and
2N) to show memory flat in the number of rollouts and extrapolates 10^6 from the measured rate.

Whole-run overhead (both backends, one run): one ``run_sweep`` call from an empty directory (store,
chunks, final table, summary.json, optionally the figures; for Dask the LocalCluster's start and
shutdown too) against one ``rollout_batch`` call on the same rollouts with as many numba threads as
workers, in wall time and in CPU (this process plus the cluster's processes, load-independent).
The kernels come from the disk cache: the one-off JIT is excluded.

    PYTHONPATH=src python benchmarks/sweep_throughput.py [--rollouts 20000] [--scale 100000] [--million]
    PYTHONPATH=src python benchmarks/sweep_throughput.py --overhead 40000 400000
    PYTHONPATH=src python benchmarks/sweep_throughput.py --storage 40000 1000000

``--storage N`` times the serial storage path alone (chunk files, final table, summary.json) on
rollouts computed beforehand, in CPU: the part of the whole-run overhead that does not move with
the kernel's load-dependent CPU time.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def scenario(runs: int, chunk: int | None = None):
    from ukdyn.sweep import parse_scenario
    from ukdyn.sweep.schema import builtin_scenario_path

    text = builtin_scenario_path("paper-ellipse").read_text().replace("runs = 10000", f"runs = {runs}")
    if chunk:
        text = text.replace("[study]\n", f"[study]\nchunk_size = {chunk}\n")
    return parse_scenario(text), text


def set_threads(n: int) -> None:
    import numba

    numba.set_num_threads(n)


def batch_baseline(sc, threads: int) -> tuple[float, np.ndarray]:
    """Rollouts/s of one rollout_batch call on the sweep's own inputs (drawn beforehand, not timed)."""
    from ukdyn.sweep.engines import _reorder, get_job
    from ukdyn.sweep.layout import layout_of

    job = get_job(sc.data, sc.fingerprint)
    lay = layout_of(sc.data, chunk_size=10**9)
    inp = job.inputs(lay, range(lay.n_cases))
    Q0, QD0, P = job.state_and_params(0, inp["values"])
    cs = job.compiled(0)
    P = _reorder(P, job.param_names, cs.parameter_names)
    set_threads(threads)
    cs.rollout_batch(Q0[:8], QD0[:8], t_final=0.01, dt=5e-3, params=P[:8])
    w, c = time.perf_counter(), time.process_time()
    r = cs.rollout_batch(Q0, QD0, t_final=5.0, dt=5e-3, params=P)
    el, cpu = time.perf_counter() - w, time.process_time() - c
    return lay.n_cases / el, cpu / lay.n_cases, r.rms["y"]


_FORK = None


def _fork_chunk(sl):
    cs, Q0, QD0, P = _FORK
    return cs.rollout_batch(Q0[sl], QD0[sl], t_final=5.0, dt=5e-3, params=P[sl]).rms["y"]


def fork_kernel(sc, workers: int) -> float:
    global _FORK
    from ukdyn.parallel import fork_map
    from ukdyn.sweep.engines import _reorder, get_job
    from ukdyn.sweep.layout import layout_of

    job = get_job(sc.data, sc.fingerprint)
    lay = layout_of(sc.data, chunk_size=10**9)
    inp = job.inputs(lay, range(lay.n_cases))
    Q0, QD0, P = job.state_and_params(0, inp["values"])
    cs = job.compiled(0)
    _FORK = (cs, Q0, QD0, _reorder(P, job.param_names, cs.parameter_names))
    set_threads(1)
    B = lay.n_cases
    step = -(-B // (4 * workers))
    w = time.perf_counter()
    c0 = os.times()
    list(fork_map(_fork_chunk, [slice(a, a + step) for a in range(0, B, step)], workers))
    c1 = os.times()
    cpu = (c1.user - c0.user) + (c1.system - c0.system) + (c1.children_user - c0.children_user) \
        + (c1.children_system - c0.children_system)
    return B / (time.perf_counter() - w), cpu / B


def fork_today(n: int, workers: int) -> float:
    """run_trackings (ukdyn.simulate per rollout) over n perturbed paper jobs in the fork pool."""
    import ukdyn
    from ukdyn.robots.paper_study import TrackingJob, run_trackings

    plan = ukdyn.paper_ellipse()
    q0, qd0 = plan.initial_state()
    rng = np.random.default_rng(0)
    jobs = [TrackingJob(name=f"j{i}", plan=plan, q0=q0 + np.array([0, rng.normal(0, 1e-4), 0]), qd0=qd0,
                        warn_off_plan=False) for i in range(n)]
    run_trackings(jobs[:1], workers=1)  # derive before timing
    w = time.perf_counter()
    c0 = os.times()
    run_trackings(jobs, workers=workers)
    c1 = os.times()
    cpu = (c1.user - c0.user) + (c1.system - c0.system) + (c1.children_user - c0.children_user) \
        + (c1.children_system - c0.children_system)
    return n / (time.perf_counter() - w), cpu / n


def per_chunk_overhead(sc, reps: int = 5) -> tuple[float, float, float, int]:
    """CPU of one chunk through the sweep's worker function, of the same rollouts in one batch-kernel
    call, and of the client's write of the chunk (Parquet + manifest); medians over ``reps``."""
    from ukdyn.sweep.engines import _reorder, get_job, run_chunk
    from ukdyn.sweep.layout import layout_of
    from ukdyn.sweep.storage import ChunkStore

    set_threads(1)
    job = get_job(sc.data, sc.fingerprint)
    lay = layout_of(sc.data)
    cs = job.compiled(0)
    run_chunk(sc.data, sc.fingerprint, 0, lay.chunk_size)
    store = ChunkStore(Path(tempfile.mkdtemp(prefix="ukdyn-sweep-bench-")) / "o", sc, lay)
    tc, tk, tw = [], [], []
    for _ in range(reps):
        c = time.process_time()
        cols = run_chunk(sc.data, sc.fingerprint, 1, lay.chunk_size)
        tc.append(time.process_time() - c)
        inp = job.inputs(lay, lay.chunk(1))
        Q0, QD0, P = job.state_and_params(0, inp["values"])
        P = _reorder(P, job.param_names, cs.parameter_names)
        c = time.process_time()
        cs.rollout_batch(Q0, QD0, t_final=5.0, dt=5e-3, params=P)
        tk.append(time.process_time() - c)
        c = time.process_time()
        store.write_chunk(1, cols)
        tw.append(time.process_time() - c)
    return float(np.median(tc)), float(np.median(tk)), float(np.median(tw)), lay.chunk_size


def storage_cost(n: int, reps: int = 3) -> None:
    """CPU of the sweep's serial storage path alone, on n rollouts computed beforehand (not timed):
    every chunk stored (Parquet + manifest, and the final table as the chunks arrive), finalize
    (the rest of results.parquet), write_report without figures; medians over ``reps``.  No kernel
    in the timed part, so it hardly moves with the load of the machine."""
    from ukdyn.sweep.engines import run_chunk
    from ukdyn.sweep.layout import layout_of
    from ukdyn.sweep.report import write_report
    from ukdyn.sweep.storage import ChunkStore

    sc, _ = scenario(n)
    lay = layout_of(sc.data)
    chunks = [run_chunk(sc.data, sc.fingerprint, c, lay.chunk_size) for c in range(lay.n_chunks)]
    tw, tf, tr = [], [], []
    for _ in range(reps):
        store = ChunkStore(Path(tempfile.mkdtemp(prefix="ukdyn-sweep-bench-")) / "o", sc, lay)
        c0 = time.process_time()
        for c, cols in enumerate(chunks):
            store.write_chunk(c, cols)
        c1 = time.process_time()
        store.finalize([])
        c2 = time.process_time()
        write_report(store.out, figures=False)
        c3 = time.process_time()
        tw.append(c1 - c0)
        tf.append(c2 - c1)
        tr.append(c3 - c2)
    w, f, r = (float(np.median(x)) for x in (tw, tf, tr))
    print(f"storage path, {n} rollouts in {lay.n_chunks} chunks (CPU, median of {reps}): chunks stored {w:.3f} s, "
          f"finalize {f:.3f} s, summary.json {r:.3f} s, total {w + f + r:.3f} s; load {os.getloadavg()[0]:.1f}",
          flush=True)


def sweep_rate(sc, *, backend: str, workers: int | None = None, warm: bool, processes: bool = False) -> tuple[float, float]:
    """(rate of the chunk phase, total wall) of run_sweep; warm: cluster up and workers loaded first."""
    import dask

    from ukdyn.sweep import run_sweep
    from ukdyn.sweep.backends import QUIET
    from ukdyn.sweep.engines import get_job

    d = tempfile.mkdtemp(prefix="ukdyn-sweep-bench-")
    if backend == "local":
        set_threads(workers or 1)
        w, c = time.perf_counter(), time.process_time()
        r = run_sweep(sc, Path(d) / "o", backend="local", progress=False, figures=False, kernel_threads=workers)
        return r.rate, time.perf_counter() - w, (time.process_time() - c) / r.rollouts
    from distributed import Client, LocalCluster

    w = time.perf_counter()
    with dask.config.set(QUIET):  # as DaskBackend starts its own cluster
        lc = LocalCluster(n_workers=workers, threads_per_worker=1, processes=processes, dashboard_address=None,
                          silence_logs=50, **({} if processes else {"memory_limit": 0}))
    client = Client(lc)
    try:
        if warm:
            client.run(lambda data, fp: get_job(data, fp).compiled(0).rollout_batch(
                [1.5, 0, -1.5708], [0, 1, 6], t_final=0.01, dt=5e-3) and None, sc.data, sc.fingerprint)
            w = time.perf_counter()
        cw0, cc0 = client.run(time.process_time), time.process_time()  # workers, and client + scheduler
        r = run_sweep(sc, Path(d) / "o", client=client, progress=False, figures=False)
        cw1, cc1 = client.run(time.process_time), time.process_time()
        cpu = sum(cw1[k] - cw0[k] for k in cw1 if k in cw0) + (cc1 - cc0)
        rate = r.rate if warm else r.rollouts / (time.perf_counter() - w)
        return rate, time.perf_counter() - w, cpu / r.rollouts
    finally:
        client.close()
        lc.close()


class _Descendants:
    """CPU seconds of every process below this one, sampled every 0.1 s while a run lasts: the
    local cluster's worker processes are children of a fork server that outlives the run, so
    RUSAGE_CHILDREN does not see them (the last < 0.1 s of each process's life is not counted)."""

    def __enter__(self):
        import threading

        import psutil

        self.seen: dict = {}
        self.base = {p.pid: sum(p.cpu_times()[:2]) for p in psutil.Process().children(recursive=True)}
        self.stop = threading.Event()

        def sample() -> None:
            while not self.stop.is_set():
                for p in psutil.Process().children(recursive=True):
                    try:
                        self.seen[(p.pid, p.create_time())] = (p.pid, sum(p.cpu_times()[:2]))
                    except psutil.Error:
                        pass
                time.sleep(0.1)

        self.thread = threading.Thread(target=sample, daemon=True)
        self.thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self.stop.set()
        self.thread.join()

    def cpu(self) -> float:
        return sum(c - self.base.get(pid, 0.0) for pid, c in self.seen.values())


def whole_run(sc, *, backend: str, workers: int, figures: bool, processes: bool | None = None) -> tuple[float, float]:
    """(wall, CPU incl. the cluster's processes) of one whole ``run_sweep``: store, chunks, final table,
    summary (and figures); for Dask also the cluster's start and shutdown.  The kernels are in the disk
    cache already (one-off JIT excluded)."""
    import resource

    from ukdyn.sweep import run_sweep

    d = tempfile.mkdtemp(prefix="ukdyn-sweep-bench-")
    set_threads(workers)
    s0 = resource.getrusage(resource.RUSAGE_SELF)
    with _Descendants() as kids:
        w = time.perf_counter()
        run_sweep(sc, Path(d) / "o", backend=backend, workers=workers if backend == "dask" else None,
                  kernel_threads=workers if backend == "local" else None, progress=False, figures=figures,
                  processes=processes)
        wall = time.perf_counter() - w
    s1 = resource.getrusage(resource.RUSAGE_SELF)
    return wall, (s1.ru_utime + s1.ru_stime) - (s0.ru_utime + s0.ru_stime) + kids.cpu()


def overhead_table(sc, n: int, workers: int = 2, figure_variants: tuple[bool, ...] = (False, True),
                   processes: bool = True) -> None:
    """Whole-run overhead of both backends against the single-process batch kernel, in one run.

    The baseline is measured again after every variant and each variant is compared with the mean of
    the baselines just before and after it: on a shared machine the kernel's own CPU time moves with
    the load (other jobs' use of the caches and memory bus) by more than the overhead measured here."""
    def base() -> tuple[float, float]:
        b, k, _ = batch_baseline(sc, workers)  # wall rate with `workers` numba threads, CPU per rollout
        return n / b, k * n

    variants = [("local", None, "local backend, 2 numba threads"),
                ("dask", None, f"Dask LocalCluster {workers} worker threads (default)")]
    if processes:
        variants.append(("dask", True, f"Dask LocalCluster {workers} worker processes (--processes)"))
    print(f"whole-run overhead, {n} rollouts, vs one rollout_batch call with {workers} threads on the same rollouts "
          f"(measured before and after each variant); kernels from the disk cache (one-off JIT excluded); "
          f"load {os.getloadavg()[0]:.1f}", flush=True)
    before = base()
    bases = [before]
    for backend, procs, what in variants:
        for figures in figure_variants:
            wall, cpu = whole_run(sc, backend=backend, workers=workers, figures=figures, processes=procs)
            after = base()
            bases.append(after)
            kw, kc = (before[0] + after[0]) / 2, (before[1] + after[1]) / 2
            print(f"  {what:58s} {'summary + figures' if figures else 'summary.json only':18s} "
                  f"wall {wall:7.2f} s ({100 * (wall / kw - 1):+6.1f} %)  "
                  f"CPU {cpu:7.2f} s ({100 * (cpu / kc - 1):+6.1f} %)  load {os.getloadavg()[0]:.1f}", flush=True)
            before = after
    print(f"  baseline kernel: wall {min(b[0] for b in bases):.2f}-{max(b[0] for b in bases):.2f} s, "
          f"CPU {min(b[1] for b in bases):.2f}-{max(b[1] for b in bases):.2f} s over {len(bases)} measurements",
          flush=True)


def cli_run(n: int, out: Path) -> tuple[float, float]:
    """Wall time and peak RSS (MB, the largest process: client or a worker) of `ukdyn sweep` on n rollouts."""
    f = out.with_suffix(".toml")
    f.write_text(scenario(n)[1])
    code = ("import resource, runpy, sys, time; sys.argv = ['ukdyn', 'sweep', %r, '--out', %r, '--no-figures', "
            "'--backend', 'dask', '--no-progress'];"
            "w = time.perf_counter()\n"
            "from ukdyn.cli import main\n"
            "rc = main(sys.argv[1:])\n"
            "print('WALL', time.perf_counter() - w)\n"
            "print('RSS_SELF', resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)\n"
            "print('RSS_CHILDREN', resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024)\n"
            "sys.exit(rc)" % (str(f), str(out)))
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=os.environ)
    if r.returncode:
        raise RuntimeError(r.stderr[-2000:])
    vals = dict(line.split() for line in r.stdout.splitlines() if line.split()[0] in ("WALL", "RSS_SELF", "RSS_CHILDREN"))
    return float(vals["WALL"]), max(float(vals["RSS_SELF"]), float(vals["RSS_CHILDREN"]))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--rollouts", type=int, default=20000)
    ap.add_argument("--today", type=int, default=40, help="rollouts of the fork pool of today (slow)")
    ap.add_argument("--scale", type=int, default=0, help="also run N and 2N rollouts through the CLI")
    ap.add_argument("--million", action="store_true")
    ap.add_argument("--cli-only", action="store_true", help="only the --scale and --million runs through the CLI")
    ap.add_argument("--overhead", type=int, nargs="*", default=None, metavar="N",
                    help="only the whole-run overhead table of both backends, at these study sizes (default 40000)")
    ap.add_argument("--summary-only", action="store_true", help="overhead table without the figure variants")
    ap.add_argument("--no-processes", action="store_true", help="overhead table without the worker-processes variant")
    ap.add_argument("--storage", type=int, nargs="*", default=None, metavar="N",
                    help="only the CPU of the storage path (chunk files, final table, summary) at these sizes")
    a = ap.parse_args()
    print(f"load average {os.getloadavg()}; cores {os.cpu_count()}; rollouts {a.rollouts} (1000 RK4 steps each)")
    if a.storage is not None:
        for n in a.storage or [40000]:
            storage_cost(n)
        return
    if a.overhead is not None:
        for n in a.overhead or [40000]:
            overhead_table(scenario(n)[0], n, figure_variants=(False,) if a.summary_only else (False, True),
                           processes=not a.no_processes)
        return
    if a.cli_only:
        cli_runs(a.scale, a.million)
        return
    sc, _ = scenario(a.rollouts)
    rows = []
    b1, k1, y1 = batch_baseline(sc, 1)
    rows.append(("batch kernel, 1 process, 1 thread (floor)", b1, k1))
    b2, k2, y2 = batch_baseline(sc, 2)
    rows.append(("batch kernel, 1 process, 2 threads", b2, k2))
    assert np.array_equal(y1, y2, equal_nan=True)
    ft, fk = fork_today(a.today, 2)
    rows.append((f"fork pool of today: run_trackings (simulate), 2 procs, {a.today} runs", ft, fk))
    rows.append(("fork pool over batch-kernel chunks, 2 procs", *fork_kernel(sc, 2)))
    loc, _, lk = sweep_rate(sc, backend="local", workers=2, warm=False)
    rows.append(("ukdyn sweep, local backend (2 numba threads)", loc, lk))
    d1, _, dk1 = sweep_rate(sc, backend="dask", workers=1, warm=True)
    rows.append(("ukdyn sweep, Dask 1 worker thread, warm", d1, dk1))
    d2, _, dk2 = sweep_rate(sc, backend="dask", workers=2, warm=True)
    rows.append(("ukdyn sweep, Dask 2 worker threads, warm", d2, dk2))
    p2, _, pk2 = sweep_rate(sc, backend="dask", workers=2, warm=True, processes=True)
    rows.append(("ukdyn sweep, Dask 2 worker processes, warm", p2, pk2))
    c2, c2_wall, ck2 = sweep_rate(sc, backend="dask", workers=2, warm=False)
    rows.append((f"ukdyn sweep, Dask 2 worker threads, cold (start + load, {c2_wall:.1f} s wall)", c2, ck2))
    print(f"{'path':72s} {'rollouts/s':>11s} {'CPU us/rollout':>15s} {'CPU vs floor':>13s}")
    for name, r, k in rows:
        print(f"{name:72s} {r:11.4g} {1e6 * k:15.1f} {k / k1:12.3f}x", flush=True)
    print(f"cluster overhead in CPU per rollout (load-independent): 1 worker {100 * (dk1 / k1 - 1):+.1f} %, "
          f"2 workers {100 * (dk2 / k1 - 1):+.1f} %, local backend {100 * (lk / k1 - 1):+.1f} % (vs the 1-thread kernel)")
    print(f"cluster overhead in wall rate: 1 worker vs 1 thread {100 * (1 - d1 / b1):+.1f} %, "
          f"2 workers vs 2 threads {100 * (1 - d2 / b2):+.1f} % (meaningful on a quiet machine only; load "
          f"{os.getloadavg()[0]:.1f})")
    tc, tk, tw, cs = per_chunk_overhead(sc)
    print(f"steady state, one chunk of {cs}: worker {1e3 * tc:.1f} ms CPU vs batch kernel {1e3 * tk:.1f} ms "
          f"({100 * (tc / tk - 1):+.1f} %), client write {1e3 * tw:.1f} ms ({100 * tw / tk:.1f} %): "
          f"per-rollout overhead of the cluster path {100 * ((tc + tw) / tk - 1):+.1f} %; the rest of the "
          "totals above is per-run (cluster start, model derivation per worker, final table, summary)")
    print(f"10^6 rollouts on 2 idle cores from the warm 2-worker CPU cost: {1e6 * dk2 / 2 / 60:.1f} min "
          f"(+ {c2_wall - a.rollouts / d2 if d2 else 0:.0f} s start-up)")
    overhead_table(sc, a.rollouts)
    cli_runs(a.scale, a.million)


def cli_runs(scale: int, million: bool) -> None:
    if scale:
        with tempfile.TemporaryDirectory() as d:
            for n in (scale, 2 * scale):
                wall, rss = cli_run(n, Path(d) / f"n{n}")
                print(f"ukdyn sweep CLI, {n} rollouts: {wall:.1f} s wall ({n / wall:.0f}/s), peak RSS {rss:.0f} MB; "
                      f"10^6 extrapolated: {wall / n * 1e6 / 60:.1f} min; load {os.getloadavg()[0]:.1f}", flush=True)
    if million:
        with tempfile.TemporaryDirectory() as d:
            load = os.getloadavg()[0]
            wall, rss = cli_run(10**6, Path(d) / "million")
            print(f"ukdyn sweep CLI, 10^6 rollouts: {wall:.1f} s ({wall / 60:.2f} min), peak RSS {rss:.0f} MB; "
                  f"load {load:.1f} before, {os.getloadavg()[0]:.1f} after", flush=True)


if __name__ == "__main__":
    main()
