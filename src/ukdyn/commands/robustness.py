"""``ukdyn robustness``: Monte-Carlo study of the paper's law vs the regular stabilized law."""

from __future__ import annotations

import argparse

from ._common import (
    add_deprecated_alias,
    add_output_options,
    add_progress_option,
    add_time_options,
    bounded_int,
    default_out,
    finite_float,
    phase,
    positive_float,
)

__all__ = ["add_arguments", "run"]


from ..robots.unicycle_robustness import MAX_RUNS  # noqa: E402 -- the library's bound, checked at parse time


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of the sub-command."""
    parser.add_argument(
        "--trajectory",
        choices=["ellipse", "eight", "both", "custom"],
        default="both",
        help="paper plans, or custom (--xi/--eta/--gamma-law, as ukdyn simulate)",
    )
    parser.add_argument("--xi", help="custom path abscissa ξ(gamma), e.g. '1.5*cos(gamma)'")
    parser.add_argument("--eta", help="custom path ordinate η(gamma), e.g. '0.5*sin(gamma)'")
    parser.add_argument("--gamma-law", help="custom time law γ(t), e.g. '2*t'")
    parser.add_argument(
        "--plan-heading", default=None, help="heading branch of the custom plan: forward (default), backward, arctan or an angle"
    )
    parser.add_argument(
        "--runs", type=bounded_int(1, MAX_RUNS), default=10, help=f"Monte-Carlo runs per trajectory, 1 to {MAX_RUNS} (default 10)"
    )
    parser.add_argument("--seed", type=bounded_int(0, 2**63 - 1), default=0)
    parser.add_argument(
        "--controllers",
        type=_controller_list,
        default="paper,regular,lqr",
        help="comma list of paper, paper-stabilized, regular (sampled feedforward + feedback), "
        "regular-continuous, lqr (feedforward + sampled discrete LQR), regular-bounded, "
        "lqr-bounded (capped corrections), kanayama, dfl (classic baselines), or all",
    )
    parser.add_argument(
        "--param",
        type=_robot_param,
        action="append",
        default=[],
        help="the robot's nominal parameter NAME=VALUE (L, R, m, I_zz, sigma; others from Table 1); repeatable",
    )
    parser.add_argument("--mass-error", type=_relative_error, default=0.10, help="relative plant error of m")
    parser.add_argument("--inertia-error", type=_relative_error, default=0.10, help="relative plant error of I_zz")
    parser.add_argument("--sigma-error", type=_relative_error, default=0.0, help="relative plant error of sigma")
    parser.add_argument("--radius-error", type=_relative_error, default=0.0, help="relative plant error of R")
    parser.add_argument("--track-error", type=_relative_error, default=0.0, help="relative plant error of L")
    parser.add_argument("--lateral", type=finite_float, default=0.05, help="initial lateral offset (m)")
    parser.add_argument("--longitudinal", type=finite_float, default=0.0, help="initial longitudinal offset (m)")
    parser.add_argument("--heading-offset", type=finite_float, default=0.05, help="initial heading offset (rad)")
    add_deprecated_alias(parser, "--heading", "--heading-offset", dest="heading_offset", type=finite_float)
    parser.add_argument("--position-noise", type=_nonnegative, default=1e-3, help="pose noise (m); 0 = no EKF")
    parser.add_argument("--heading-noise", type=_nonnegative, default=1e-3, help="heading noise (rad)")
    parser.add_argument("--measure-every", type=bounded_int(1, 10**6), default=1, help="pose sampling period in steps")
    parser.add_argument("--process-noise", type=_nonnegative, default=0.0, help="random force std (N, N, N m)")
    parser.add_argument("--torque-limit", type=positive_float, default=None, help="wheel torque saturation (N m)")
    parser.add_argument(
        "--delay-steps", type=bounded_int(0, 1000), default=0, help="actuation delay in steps (declared to the designs)"
    )
    parser.add_argument("--external-force", type=_gains, default=None, help="constant force 'Fx,Fy' (N, world frame)")
    parser.add_argument("--force-arm", type=finite_float, default=0.0, help="its point ahead of the axle (m)")
    parser.add_argument("--divergence-error", type=positive_float, default=1.0, help="position error (m) counted as diverged")
    add_time_options(parser, t_final=5.0, dt=5e-3)
    parser.add_argument(
        "--window",
        type=_gains,
        default=None,
        help="'start,end' of the position-RMS window in s (default: the last 60%% of the run, 2,5 for T = 5)",
    )
    parser.add_argument(
        "--omega", type=_gains, default=40.0, help="constraint-error natural frequency in rad/s, or 'tangential,heading'"
    )
    parser.add_argument("--zeta", type=_gains, default=1.0, help="damping ratio, or 'tangential,heading'")
    parser.add_argument("--kappa", type=finite_float, default=8.0, help="lateral gain (1/m)")
    parser.add_argument(
        "--max-heading-correction",
        type=positive_float,
        default=None,
        help="bound of the lateral heading correction in rad (default: atan, bounded by π/2)",
    )
    parser.add_argument(
        "--workers",
        type=bounded_int(1, 1024),
        default=None,
        help="worker processes for the Monte-Carlo runs (default: one per CPU; 1 = in this process)",
    )
    parser.add_argument(
        "--engine",
        choices=("auto", "fast", "python"),
        default="auto",
        help="where each case's closed loop runs: 'fast' the compiled study loop (numba; compiles once, then "
        "milliseconds per rollout), 'python' the Python rollouts (seconds each), 'auto' the compiled loop unless "
        "the study is small enough that compiling would cost more",
    )
    parser.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        default=None,
        help="run the rollouts on an existing Dask cluster (tcp://host:8786) instead of this machine; needs the sweep extra",
    )
    add_output_options(parser, default=default_out("robustness"))
    parser.add_argument("--no-figures", action="store_true", help="write the tables only")
    add_progress_option(parser)
    for action in parser._actions:  # show every default in --help
        if action.help == argparse.SUPPRESS:
            continue
        if action.dest != "help" and action.default is not argparse.SUPPRESS and "default" not in (action.help or ""):
            action.help = ((action.help + " ") if action.help else "") + "(default: %(default)s)"


def _controller_list(text: str) -> tuple[str, ...]:
    """'paper,regular': known, distinct controller names, at least one ('all': every controller)."""
    from ..robots.unicycle_robustness import ALL_CONTROLLERS

    if text.strip() == "all":
        return tuple(ALL_CONTROLLERS)
    names = [c.strip() for c in text.split(",")]
    names = [c for c in names if c]
    if not names:
        raise argparse.ArgumentTypeError(f"no controller in {text!r}; give a comma list of {', '.join(ALL_CONTROLLERS)}")
    unknown = [c for c in names if c not in ALL_CONTROLLERS]
    if unknown:
        raise argparse.ArgumentTypeError(f"unknown controller(s) {', '.join(unknown)}; choose from {', '.join(ALL_CONTROLLERS)}")
    if len(set(names)) != len(names):
        raise argparse.ArgumentTypeError(f"controller listed twice in {text!r}")
    return tuple(names)


def _robot_param(text: str) -> tuple[str, float]:
    """NAME=VALUE of one of the unicycle's parameters (as ``ukdyn simulate --param``)."""
    from ..robots.unicycle import TABLE1
    from .simulate import _param

    k, v = _param(text)
    if k not in TABLE1:
        raise argparse.ArgumentTypeError(f"{text!r}: unknown parameter {k!r}; the unicycle's are {', '.join(TABLE1)}")
    return k, v


def _relative_error(text: str) -> float:
    """A relative plant error e > -1 (the plant's value is (1 + e) times the model's)."""
    v = finite_float(text)
    if v <= -1:
        raise argparse.ArgumentTypeError(f"must be > -1 (the plant value is (1 + error) x the model's), got {text}")
    return v


def _nonnegative(text: str) -> float:
    v = finite_float(text)
    if v < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text}")
    return v


def _gains(text: str) -> float | tuple[float, float]:
    """'40' or '80,40' (tangential, heading)."""
    parts = [p.strip() for p in text.split(",")]
    try:
        vals = [finite_float(p) for p in parts]
    except argparse.ArgumentTypeError:
        raise argparse.ArgumentTypeError(f"expected a finite number or two comma-separated ones, got {text!r}") from None
    if len(vals) == 1:
        return vals[0]
    if len(vals) == 2:
        return (vals[0], vals[1])
    raise argparse.ArgumentTypeError(f"expected one value or two comma-separated ones, got {len(vals)}: {text!r}")


def _window(value: float | tuple[float, float] | None) -> tuple[float, float] | None:
    if value is None or isinstance(value, tuple):
        return value
    raise ValueError(f"--window needs 'start,end' in s, got {value!r}")


def _pair(flag: str, value: float | tuple[float, float] | None) -> tuple[float, float]:
    if value is None:
        return (0.0, 0.0)
    if isinstance(value, tuple):
        return value
    raise ValueError(f"{flag} needs two comma-separated numbers 'Fx,Fy', got {value!r}")


def run(args: argparse.Namespace) -> int:
    """Build the study's scenario from the options, run it through the sweep runner, write the table and figures."""
    from ..io import check_output_dir
    from ..simulate import time_grid

    time_grid(args.t_final, args.dt)  # a dt that does not divide T, before anything else
    check_output_dir(args.out, overwrite=args.overwrite)  # before minutes of computing
    talk = not args.no_progress
    from ..control.closed_loop import Disturbances
    from ..sweep.robustness import robustness_scenario, run_robustness

    scale = {
        "m": 1 + args.mass_error,
        "I_zz": 1 + args.inertia_error,
        "sigma": 1 + args.sigma_error,
        "R": 1 + args.radius_error,
        "L": 1 + args.track_error,
    }
    dist = Disturbances(
        parameter_scale={k: v for k, v in scale.items() if v != 1.0},
        lateral=args.lateral,
        longitudinal=args.longitudinal,
        heading=args.heading_offset,
        position_noise=args.position_noise,
        heading_noise=args.heading_noise,
        measure_every=args.measure_every,
        process_noise=(args.process_noise,) * 3 if args.process_noise else (),
        torque_limit=args.torque_limit,
        delay_steps=args.delay_steps,
        external_force=_pair("--external-force", args.external_force),
        force_arm=args.force_arm,
        divergence_error=args.divergence_error,
    )
    if args.trajectory in ("ellipse", "eight") and (args.xi or args.eta or args.gamma_law):
        raise ValueError(
            f"--xi/--eta/--gamma-law describe a custom plan; they cannot be combined with "
            f"--trajectory {args.trajectory} (use --trajectory custom)"
        )
    if args.trajectory == "custom" or args.xi or args.eta or args.gamma_law:
        from .simulate import _heading

        if not (args.xi and args.eta and args.gamma_law):
            raise ValueError("--trajectory custom needs --xi, --eta and --gamma-law")
        custom = {"name": "custom", "xi": args.xi, "eta": args.eta, "time_law": args.gamma_law}
        if args.plan_heading is not None:
            custom["heading"] = _heading(args.plan_heading)
        trajs: tuple = (custom,)
    else:
        trajs = ("ellipse", "eight") if args.trajectory == "both" else (args.trajectory,)
    sc = robustness_scenario(
        trajectories=trajs,
        runs=args.runs,
        seed=args.seed,
        disturbances=dist,
        controllers=args.controllers,
        t_final=args.t_final,
        dt=args.dt,
        omega=args.omega,
        zeta=args.zeta,
        kappa=args.kappa,
        max_heading_correction=args.max_heading_correction,
        window=_window(args.window),
        engine=args.engine,
        parameters=dict(args.param) or None,
    )
    n_cases = len(trajs) * (args.runs + 1)
    phase(
        "ukdyn robustness",
        f"deriving the unicycle model, then {n_cases} cases (ideal + {args.runs} perturbed "
        f"per trajectory) x {len(args.controllers)} controller(s) ...",
        enabled=talk,
    )
    import os

    workers = args.workers or os.cpu_count() or 1  # as robustness_study: one per CPU
    res, out = run_robustness(
        sc,
        args.out,
        workers=workers,
        scheduler=args.scheduler,
        progress=talk,
        figures=not args.no_figures,
        overwrite=args.overwrite,
    )
    summ = res.summary()
    print(
        f"{'trajectory/controller':28s} {'ideal x_rms':>11s} {'ideal y_rms':>11s} {'med rms':>9s} "
        f"{'worst rms':>9s} {'med final':>9s} {'worst fin':>9s} {'peak u':>9s} {'diverged':>9s}"
    )
    for key, d in summ.items():
        i, md, wr = d["ideal"], d["median"], d["worst"]
        bad = sum(
            1
            for r in res.rows
            if f"{r['trajectory']}/{r['controller']}" == key and r["case"] != "ideal" and (r.get("diverged") or r.get("failed"))
        )
        print(
            f"{key:28s} {i.get('x_rms', float('nan')):11.3e} {i.get('y_rms', float('nan')):11.3e} "
            f"{md['pos_rms']:9.3e} {wr['pos_rms']:9.3e} {md['final_error']:9.3e} {wr['final_error']:9.3e} "
            f"{wr['peak_torque']:9.3e} {str(bad) + '/' + str(d['runs']):>9s}"
        )
    print(f"wrote {out}")
    return 0
