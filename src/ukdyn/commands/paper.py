"""``ukdyn paper``: reproduce figures 2–7 and Tables 4–5 of the paper."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from ._common import (
    add_output_options,
    add_progress_option,
    add_time_options,
    default_out,
    phase,
    progress_printer,
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_output_options(p, default=default_out("paper"))
    add_time_options(p, t_final=5.0, dt=5e-3)
    p.add_argument(
        "--no-rounded", action="store_true", help="skip the extra runs from the rounded initial conditions printed in Tables 2-3"
    )
    add_progress_option(p)


def run(args: argparse.Namespace) -> int:
    import matplotlib

    matplotlib.use("Agg")
    from ..io import check_output_dir
    from ..robots import unicycle_tracking
    from ..robots.paper_outputs import write_paper_outputs
    from ..robots.paper_study import run_paper_study
    from ..simulate import time_grid

    time_grid(args.t_final, args.dt)  # validate before anything is written
    out = Path(args.out)
    check_output_dir(out, overwrite=args.overwrite)
    t_start = time.perf_counter()
    talk = not args.no_progress
    phase("ukdyn paper", "deriving the tracking law (Eqs. 50-88) symbolically ...", enabled=talk)
    tracking = unicycle_tracking()
    which = "ellipse and eight" + ("" if args.no_rounded else ", each also from the rounded ICs of Tables 2-3,")
    phase("ukdyn paper", f"simulating the {which} to T = {args.t_final:g} s, dt = {args.dt:g} s ...", enabled=talk)
    # runs in parallel workers share the terminal: one line per ~10 % each, never one redrawn bar
    study = run_paper_study(
        dt=args.dt,
        t_final=args.t_final,
        rounded=not args.no_rounded,
        tracking=tracking,
        progress=lambda label, parallel: progress_printer(label, enabled=talk, bar=not parallel),
    )
    phase("ukdyn paper", f"writing the figures and tables into {out} ...", enabled=talk)
    write_paper_outputs(study, out, overwrite=args.overwrite)
    if not study.like_for_like:
        print(
            f"note: the paper's Tables 4-5 are for dt = 5e-3 s and T = 5 s; this run used dt = {args.dt}, "
            f"T = {args.t_final}, so the comparison below is not like for like"
        )
    _print_tables(study)
    print(f"wrote {out} in {time.perf_counter() - t_start:.1f} s")
    return 0


def _print_tables(study) -> None:
    rows = study.comparison()
    print()
    for tab, name in (("Table 4", "ellipse"), ("Table 5", "eight")):
        mine = [c for c in rows if c.trajectory == name]
        if not mine:
            continue
        print(f"{tab} — RMS deviations, {name} (m)")
        print(
            f"  {'':6s} {'paper':>10s} {'ukdyn Eq.100':>13s} {'rel. diff':>9s} {'over N+1':>11s} {'rel. diff':>9s}"
            f" {'rounded ICs':>12s}"
        )
        for c in mine:
            rr = f"{'not run':>12s}" if c.rounded is None else f"{c.rounded:12.4e}"
            print(
                f"  {c.quantity:6s} {c.paper:10.3e} {c.ukdyn:13.4e} {abs(c.ukdyn - c.paper) / c.paper:9.1e} "
                f"{c.all_samples:11.4e} {abs(c.all_samples - c.paper) / c.paper:9.1e} {rr}"
            )
        print()
    print(
        "Eq. (100) averages over t^1..t^N; averaging over all N+1 samples (t^0 included) reproduces "
        "every printed digit of Tables 4-5."
    )
