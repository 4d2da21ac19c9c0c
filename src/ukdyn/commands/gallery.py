"""``ukdyn gallery NAME``: run a gallery system, write figures and an animation."""

from __future__ import annotations

import argparse
import json

from ._common import (
    add_deprecated_alias,
    add_output_options,
    add_progress_option,
    add_time_options,
    default_out,
    phase,
    positive_float,
)

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from ..systems.gallery import DEMOS, ROBOT_DEMOS

    parser.add_argument("name", choices=[*sorted(DEMOS), *sorted(ROBOT_DEMOS), "list"], help="system to run, or 'list'")
    add_output_options(parser, default=None, required_note=f"(default: {default_out('gallery', 'NAME')})")
    add_time_options(parser, t_final=None, dt=None)
    parser.add_argument(
        "--stabilize",
        choices=["none", "baumgarte", "projection"],
        default="projection",
        help="constraint stabilization (default projection)",
    )
    parser.add_argument(
        "--baumgarte-rate",
        type=positive_float,
        default=1.0,
        metavar="RATE",
        help="Baumgarte rate in 1/s, used with --stabilize baumgarte (default 1.0)",
    )
    add_deprecated_alias(parser, "--alpha", "--baumgarte-rate", dest="baumgarte_rate", type=positive_float)
    parser.add_argument("--no-animation", action="store_true", help="skip the GIF")
    add_progress_option(parser)


def run(args: argparse.Namespace) -> int:
    from ..io import check_output_dir
    from ..systems.gallery import DEMOS, ROBOT_DEMOS, run_demo

    if args.name == "list":
        for name, make in sorted({**DEMOS, **ROBOT_DEMOS}.items()):
            print(f"{name:16s} {(make.__doc__ or '').strip().splitlines()[0]}")
        return 0
    out_dir = args.out or default_out("gallery", args.name)
    check_output_dir(out_dir, overwrite=args.overwrite)
    what = "derive, simulate, draw the figures" + ("" if args.no_animation else " and the animation")
    phase("ukdyn gallery", f"{args.name}: {what} (about 10 s) ...", enabled=not args.no_progress)
    out = run_demo(
        args.name,
        out_dir,
        t_final=args.t_final,
        dt=args.dt,
        stabilization=args.stabilize,
        alpha=args.baumgarte_rate,
        animation=not args.no_animation,
        overwrite=args.overwrite,
    )
    print(json.dumps(out.summary, indent=2))
    print(f"wrote {', '.join(out.files)} to {out.out_dir}")
    return 0
