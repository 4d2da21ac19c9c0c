"""The robustness study on the compiled loop (ukdyn.fast.study) against the Python rollouts.

Runs ``robustness_study`` of every controller on both paper plans with ``--runs`` Monte-Carlo runs
(default 100, the combined perturbation) on the compiled engine, and the same study with a few runs
(``--python-runs``, default 1) on the Python rollouts in one process, extrapolated to ``--runs`` on the
workers; prints
both wall times, the set-up (controller design, shared by both engines) and the ratio.  Run it twice
to see the warm start (kernels from the private cache); ``--cold`` empties that cache first and prints
where the compile went: the study's kernels (one loop per plant, with the plant kernels and the
controller ports, and one ``rhs`` per compiled law) compile in parallel in forked workers
(:func:`ukdyn.fast.study.warm.precompile`) before the first rollout, each job timed there.

    PYTHONPATH=src python benchmarks/study_speed.py
    PYTHONPATH=src python benchmarks/study_speed.py --runs 100 --python-runs 1 --cold
"""

from __future__ import annotations

import argparse
import os
import time

from ukdyn.robots.unicycle_robustness import ALL_CONTROLLERS, build_study_context, robustness_study


def _setup_time(controllers: tuple[str, ...]) -> float:
    w0 = time.perf_counter()
    build_study_context(controllers=controllers, engine="python")
    return time.perf_counter() - w0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=100)
    ap.add_argument("--python-runs", type=int, default=1, help="runs of the Python study (0: skip it)")
    ap.add_argument("--controllers", default=",".join(ALL_CONTROLLERS))
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--cold", action="store_true", help="empty the kernel cache first (cold start)")
    a = ap.parse_args()
    ctrls = tuple(a.controllers.split(","))
    if a.cold:
        from ukdyn.fast import clear_cache

        print(f"cleared {clear_cache()} cached files")
    w0 = time.perf_counter()
    fast = robustness_study(runs=a.runs, controllers=ctrls, workers=a.workers, engine="fast")
    t_fast = time.perf_counter() - w0
    n_fast = len(fast.rows)
    print(f"fast: {a.runs} runs x {len(ctrls)} controllers x 2 plans (+ ideal) = {n_fast} rollouts in {t_fast:.1f} s")
    if a.cold:
        from ukdyn.fast.study.warm import LAST_TIMINGS

        jobs = {k: v for k, v in LAST_TIMINGS.items() if k != "wall"}
        if jobs:
            print(f"  compile in parallel: {LAST_TIMINGS['wall']:.1f} s wall, {sum(jobs.values()):.1f} s in {len(jobs)} jobs:")
            for k, v in jobs.items():
                print(f"    {v:6.1f} s  {k}")
        print(f"  load average {os.getloadavg()[0]:.2f}")
    if a.python_runs > 0:
        t_setup = _setup_time(ctrls)
        w0 = time.perf_counter()
        py = robustness_study(runs=a.python_runs, controllers=ctrls, workers=1, engine="python")
        t_py = time.perf_counter() - w0
        per = (t_py - t_setup) / len(py.rows)
        workers = a.workers or os.cpu_count() or 1
        est = t_setup + per * n_fast / workers
        print(
            f"python: {len(py.rows)} rollouts in {t_py:.1f} s on one worker (set-up {t_setup:.1f} s, {per:.2f} s per "
            f"rollout); {a.runs} runs extrapolated to {workers} workers: {est:.0f} s"
        )
        print(f"ratio python / fast: {est / t_fast:.0f}x")


if __name__ == "__main__":
    main()
