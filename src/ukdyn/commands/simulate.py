"""``ukdyn simulate``: one unicycle tracking run with your own path, time law, Δt, T, ICs or parameters."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from ._common import (
    add_output_options,
    add_progress_option,
    add_time_options,
    api_to_cli,
    finite_float,
    nonzero_float,
    phase,
    progress_printer,
)

_TRAJ = ("ellipse", "eight", "custom")
METHODS = ("rk4", "RK45", "RK23", "DOP853", "Radau", "BDF", "LSODA")


def _vector3(text: str) -> list[float]:
    parts = [p for p in text.replace(";", ",").split(",") if p.strip()]
    try:
        vals = [float(p) for p in parts]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected three numbers like 1.5,0,-1.5708") from None
    if len(vals) != 3 or not all(math.isfinite(v) for v in vals):
        raise argparse.ArgumentTypeError(f"{text!r}: expected three finite numbers")
    return vals


def _param(text: str) -> tuple[str, float]:
    if "=" not in text:
        raise argparse.ArgumentTypeError(f"{text!r}: expected NAME=VALUE, e.g. m=3.3")
    k, v = text.split("=", 1)
    try:
        val = float(v)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: {v!r} is not a number") from None
    if not math.isfinite(val):
        raise argparse.ArgumentTypeError(f"{text!r}: the value must be finite")
    return k.strip(), val


def _heading(text: str) -> str | float:
    if text in ("forward", "backward", "arctan"):
        return text
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError("heading must be forward, backward, arctan or an angle in rad") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"heading angle must be finite, got {text}")
    return v


METHOD_HELP = (
    "integrator: rk4 (default, fixed step Δt) or a scipy solve_ivp method: RK45, RK23, DOP853, Radau, BDF, "
    "LSODA. The adaptive scipy methods cannot run the paper's law on the paper's paths: they probe states "
    "just off the reference next to cos θ = 0, where that law (Eq. 79) needs an unbounded force, and stop "
    "there with a singular-configuration error (RK45: t = 1.5708 s on the ellipse); use rk4 for the paper's "
    "law (README, 'Which integrators work')"
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--trajectory",
        choices=_TRAJ,
        default="ellipse",
        help="ellipse (Eqs. 96-97), eight (Eqs. 98-99) or custom (--xi/--eta/--gamma-law)",
    )
    p.add_argument("--xi", help="custom path abscissa ξ(gamma), e.g. '1.5*cos(gamma)'")
    p.add_argument("--eta", help="custom path ordinate η(gamma), e.g. '0.5*sin(gamma)'")
    p.add_argument("--gamma-law", help="custom time law γ(t), e.g. '2*t'")
    for k in ("C", "D"):
        p.add_argument(f"--{k}", type=finite_float, help=f"path centre constant {k} of Eq. (96)/(98)")
    for k in ("a", "b"):
        p.add_argument(f"--{k}", type=nonzero_float, help=f"path semi-axis {k} of Eq. (96)/(98), nonzero")
    p.add_argument("--alpha", type=finite_float, help="time-law constant α of Eq. (99) (eight only)")
    p.add_argument(
        "--beta",
        type=nonzero_float,
        help="time-law constant β of Eq. (97)/(99), nonzero (β = 0 starts the robot at rest, where "
        "the heading of Eq. (55) is undefined)",
    )
    p.add_argument("--delta", type=finite_float, help="time-law constant δ of Eq. (97)/(99)")
    p.add_argument(
        "--heading",
        type=_heading,
        default=None,
        help="initial heading branch: forward, backward, arctan or an angle "
        "(default: Table 2/3 value, -pi/2, for the paper's paths; forward otherwise)",
    )
    add_time_options(p, t_final=5.0, dt=5e-3, what="time step")
    p.add_argument("--q0", type=_vector3, help="initial x,y,theta (default: from the plan)")
    p.add_argument("--qd0", type=_vector3, help="initial xdot,ydot,thetadot (default: from the plan)")
    p.add_argument(
        "--no-check-initial",
        action="store_true",
        help="simulate initial conditions that violate pure rolling (refused by default)",
    )
    p.add_argument(
        "--param", type=_param, action="append", default=[], help="robot parameter NAME=VALUE (L, R, m, I_zz, sigma); repeatable"
    )
    p.add_argument("--method", default="rk4", choices=METHODS, metavar="METHOD", help=METHOD_HELP)
    add_output_options(p, default=None, required_note="(default: write nothing, print the summary)")
    add_progress_option(p)


def build_plan(args: argparse.Namespace):
    """The Plan described by the arguments (restricted parser for custom text)."""
    from .. import planning as pl
    from ..expressions import parse_expression

    consts = {k: getattr(args, k) for k in ("a", "b", "C", "D") if getattr(args, k) is not None}
    law = {k: getattr(args, k) for k in ("alpha", "beta", "delta") if getattr(args, k) is not None}
    if args.trajectory == "custom":
        if not (args.xi and args.eta and args.gamma_law):
            raise ValueError("--trajectory custom needs --xi, --eta and --gamma-law")
        if consts or law:
            raise ValueError("path/time-law constants apply to ellipse and eight only; write them into the custom expressions")
        path = pl.Path(
            parse_expression(args.xi, {"gamma": pl.GAMMA}), parse_expression(args.eta, {"gamma": pl.GAMMA}), name="custom"
        )
        tl = pl.TimeLaw(parse_expression(args.gamma_law, {"t": pl.T}), name="custom")
        return pl.Plan(path, tl, heading=args.heading if args.heading is not None else "forward", name="custom")
    if args.xi or args.eta or args.gamma_law:
        raise ValueError("--xi/--eta/--gamma-law need --trajectory custom")
    if args.trajectory == "ellipse":
        if "alpha" in law:
            raise ValueError("the ellipse has a linear time law (Eq. 97): --alpha does not apply")
        path, tl = pl.ellipse_path(**consts), pl.linear_time_law(**law)
    else:
        path, tl = pl.eight_path(**consts), pl.quadratic_time_law(**law)
    heading = args.heading if args.heading is not None else -math.pi / 2
    return pl.Plan(path, tl, heading=heading, name=args.trajectory)


def run(args: argparse.Namespace) -> int:
    from ..errors import UkdynError

    try:
        return _run(args)
    except UkdynError as exc:  # name the CLI flag where the library advises a keyword
        raise api_to_cli(exc) from exc.__cause__


def _run(args: argparse.Namespace) -> int:
    from ..io import check_output_dir
    from ..robots import TABLE1, unicycle_tracking
    from ..robots.paper_study import run_tracking
    from ..simulate import time_grid

    time_grid(args.t_final, args.dt)
    params = dict(TABLE1)
    params.pop("H")
    for k, v in args.param:
        if k not in params and k != "H":
            raise ValueError(f"unknown robot parameter {k!r}; known: {sorted(params)}")
        params[k] = v
    out = Path(args.out) if args.out else None
    if out is not None:
        check_output_dir(out, overwrite=args.overwrite)
    plan = build_plan(args)
    phase("ukdyn simulate", "deriving the tracking law (Eqs. 50-88) symbolically ...", enabled=not args.no_progress)
    tracking = unicycle_tracking(params)
    phase(
        "ukdyn simulate",
        f"simulating {plan.name} to T = {args.t_final:g} s with {args.method}, dt = {args.dt:g} s ...",
        enabled=not args.no_progress,
    )
    run_ = run_tracking(
        plan,
        name=plan.name,
        dt=args.dt,
        t_final=args.t_final,
        q0=args.q0,
        qd0=args.qd0,
        tracking=tracking,
        method=args.method,
        check_initial=not args.no_check_initial,
        progress=progress_printer(plan.name, enabled=not args.no_progress),
    )
    from ..robots.paper_outputs import run_record, write_run_outputs

    summary = run_record(run_, settings={"dt": args.dt, "T": args.t_final, "method": args.method, "parameters": params})
    if out is not None:
        import matplotlib

        matplotlib.use("Agg")
        phase("ukdyn simulate", f"writing {out} ...", enabled=not args.no_progress)
        write_run_outputs(run_, out, record=summary, label=1, overwrite=args.overwrite)
    print(json.dumps(summary, indent=2))
    if not run_.result.success:
        import sys

        sys.stderr.write(
            f"ukdyn simulate: the run failed (status {run_.result.status}): {' '.join(str(run_.result.message).split())}\n"
        )
        return 1
    return 0
