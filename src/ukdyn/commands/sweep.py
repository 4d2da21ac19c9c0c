"""``ukdyn sweep``: run a scenario file (Monte-Carlo / parameter sweep) with resumable results."""

from __future__ import annotations

import argparse

from ._common import add_progress_option

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of the sub-command."""
    parser.add_argument(
        "scenario",
        nargs="?",
        help="scenario file (TOML), or a built-in one: robustness, paper-ellipse. A scenario with "
        "[model] entry_point = 'pkg.mod:fn' imports and runs that module here and on every "
        "worker (user code, on purpose); expressions are parsed, never evaluated",
    )
    parser.add_argument("--out", help="output directory; rerunning the same command resumes an interrupted sweep")
    parser.add_argument("--report", metavar="DIR", help="only redo summary.json and the figures of DIR from its chunks")
    parser.add_argument("--check", action="store_true", help="validate the scenario and exit")
    parser.add_argument(
        "--backend",
        choices=["auto", "dask", "local"],
        default="auto",
        help="auto: a Dask LocalCluster sized to the machine when dask is installed and the study "
        "is not small (more than one chunk; for compiled rollouts more than 50,000), else this "
        "process",
    )
    parser.add_argument("--scheduler", metavar="ADDRESS", help="run on an existing Dask cluster (tcp://host:8786)")
    parser.add_argument("--workers", type=int, default=None, help="workers of the local cluster (default: the cores)")
    parser.add_argument(
        "--processes",
        action="store_true",
        default=None,
        help="local cluster of worker processes also for compiled kernels (default: threads for those, processes "
        "for Python rollouts)",
    )
    parser.add_argument(
        "--chunk-size", type=int, default=None, help="cases per chunk (default: the scenario's, else about 1/64 of the study)"
    )
    parser.add_argument("--retries", type=int, default=2, help="retries of a chunk whose task raised")
    parser.add_argument(
        "--overwrite", action="store_true", help="replace a different sweep found in --out (the same scenario is always resumed)"
    )
    parser.add_argument("--no-figures", action="store_true", help="write summary.json only, no figures")
    add_progress_option(parser)  # --no-progress, and the old --quiet (warns) as in every command


def run(args: argparse.Namespace) -> int:
    """Validate, run or resume, summarize."""
    from ..sweep import load_scenario, run_sweep, write_report

    if args.report:
        if args.scenario or args.out:
            raise ValueError("--report DIR takes no scenario and no --out")
        s = write_report(args.report, figures=not args.no_figures)
        print(
            f"{s['rollouts']} rollouts ({s['status']}); wrote {args.report}/summary.json"
            + (f" and {len(s['files'])} figure files" if s.get("files") else "")
        )
        return 0
    if not args.scenario:
        raise ValueError("give a scenario file (or a built-in name), or --report DIR")
    if args.check:
        sc = load_scenario(args.scenario)
    else:
        from ..sweep import ScenarioError

        try:  # the checks against the model run in run_sweep, while a Dask cluster starts
            sc = load_scenario(args.scenario, full=False)
        except ScenarioError:
            sc = load_scenario(args.scenario)  # every problem at once, the model's names too
    if args.check:
        print(f"{args.scenario}: valid {sc.kind} scenario (fingerprint {sc.fingerprint})")
        return 0
    if not args.out:
        raise ValueError("--out DIR is required to run a sweep")
    try:
        res = run_sweep(
            sc,
            args.out,
            backend=args.backend,
            scheduler=args.scheduler,
            workers=args.workers,
            processes=args.processes,
            chunk_size=args.chunk_size,
            overwrite=args.overwrite,
            progress=not args.no_progress,
            figures=not args.no_figures,
            retries=args.retries,
        )
    except KeyboardInterrupt:
        import sys

        print(
            f"ukdyn sweep: interrupted; the finished chunks are kept in {args.out}: rerun the same command to resume",
            file=sys.stderr,
        )
        return 130
    s = res.summary
    print(
        f"{res.rollouts} rollouts: {res.computed_chunks} chunks computed, {res.resumed_chunks} resumed; "
        f"{res.backend}; {res.seconds:.1f} s" + (f" ({res.rate:,.4g} rollouts/s)" if res.rate else "")
    )
    print(f"status: {s['status']}")
    prim = s.get("primary_metric")
    for key, g in s["groups"].items():
        if prim and g.get(prim, {}).get("finite"):
            m = g[prim]
            print(f"  {key:28s} {prim} median {m['median']:.3e}  p95 {m['p95']:.3e}  worst {m['worst']:.3e}")
    for note in s.get("engine", []):
        print(f"  note: {note}")
    print(f"wrote {res.out}")
    return 0
