"""Closed loop beyond the tuned scenario (issue 14): every controller on the same runs.

Six plans (a circle, a faster eight, a rounded square, a 5-turn spiral, an S, a
0.1 m/s circle) × nine perturbations, each alone (nominal; m and I_zz ±30 %;
wheel radius +5 % and half track −5 %; 5 mm / 5 mrad pose noise through the EKF;
a 5 N side push at 0.1 m ahead of the axle; a 20 cm / 0.3 rad start; the same
start with 2 N m torque limits; one step of actuation delay).  A run whose
position error exceeds 1 m counts as diverged.  A plan whose own feedforward
needs more torque than the case's limit (``planned_torque``) is marked
infeasible: no controller can track it, and it is left out of the comparison.
``--seeds 0,1,2`` repeats every case with other draws of the noise.  Writes a CSV with one row per
(case, plan, controller) and prints, per case, which controller has the lowest
position RMS and the worst of each controller.

    PYTHONPATH=src python benchmarks/closed_loop_generalization.py --t-final 3 --out gen.csv
    PYTHONPATH=src python benchmarks/closed_loop_generalization.py --t-final 2.5 --cases "start + 2Nm limit" \
        --trajectories spiral-5-turns,slow-0.1m/s --controllers lqr,lqr-bounded --out sub.csv
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
import time
import warnings

import sympy as sp

from ukdyn.control import Disturbances, robustness_study
from ukdyn.errors import UnrealizableTrajectoryWarning
from ukdyn.planning import GAMMA, T, Path, Plan, TimeLaw, eight_path

CONTROLLERS = ("regular", "regular-bounded", "lqr", "lqr-bounded", "kanayama", "dfl")


def plans() -> list[Plan]:
    g, t = GAMMA, T
    a = sp.Rational(1, 6)
    return [
        Plan(Path(sp.cos(g), sp.sin(g), name="circle"), TimeLaw(1.0 * t, name="1 rad/s"), name="circle"),
        Plan(eight_path(), TimeLaw(1.5 * t, name="1.5 rad/s"), name="fast-eight"),
        Plan(Path(sp.cos(g) - a * sp.cos(3 * g), sp.sin(g) + a * sp.sin(3 * g), name="rounded square"),
             TimeLaw(1.0 * t, name="1 rad/s"), name="rounded-square"),
        Plan(Path((0.2 + 0.03 * g) * sp.cos(g), (0.2 + 0.03 * g) * sp.sin(g), name="spiral"),
             TimeLaw(2 * sp.pi * t, name="1 turn/s"), name="spiral-5-turns"),
        Plan(Path(g, 0.5 * sp.sin(g), name="S"), TimeLaw(1.0 * t, name="1/s"), name="S"),
        Plan(Path(0.5 * sp.cos(g), 0.5 * sp.sin(g), name="circle"), TimeLaw(0.2 * t, name="0.2 rad/s"),
             name="slow-0.1m/s"),
    ]


CASES = {
    "nominal": Disturbances(),
    "mass+30%": Disturbances(parameter_scale={"m": 1.3, "I_zz": 1.3}),
    "mass-30%": Disturbances(parameter_scale={"m": 0.7, "I_zz": 0.7}),
    "wheel R+5% L-5%": Disturbances(parameter_scale={"R": 1.05, "L": 0.95}),
    "pose noise 5mm": Disturbances(position_noise=5e-3, heading_noise=5e-3),
    "side force 5N": Disturbances(external_force=(0.0, 5.0), force_arm=0.1),
    "start 20cm/0.3rad": Disturbances(lateral=0.2, heading=0.3),
    "start + 2Nm limit": Disturbances(lateral=0.2, heading=0.3, torque_limit=2.0),
    "delay 1 step": Disturbances(delay_steps=1),
}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--t-final", type=float, default=5.0)
    ap.add_argument("--dt", type=float, default=5e-3)
    ap.add_argument("--controllers", default=",".join(CONTROLLERS))
    ap.add_argument("--cases", default=",".join(CASES))
    ap.add_argument("--trajectories", default=",".join(p.name for p in plans()),
                    help="comma-separated plan names (default all six)")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--seeds", default="0", help="comma-separated seeds of the runs (default 0)")
    ap.add_argument("--engine", default="auto", choices=("auto", "fast", "python"))
    ap.add_argument("--out", default="closed_loop_generalization.csv")
    a = ap.parse_args(argv)
    ctrls = tuple(c for c in a.controllers.split(",") if c)
    cols = ["case", "seed", "trajectory", "controller", "pos_rms", "final_error", "max_error", "peak_torque", "effort",
            "settling_time", "saturation_time", "diverged", "failed"]
    wanted = [x for x in a.trajectories.split(",") if x]
    known = {p.name: p for p in plans()}
    unknown = sorted(set(wanted) - set(known))
    if unknown:
        ap.error(f"unknown trajectories {unknown}; choose from {sorted(known)}")
    trajs = [known[x] for x in wanted]
    seeds = [int(x) for x in a.seeds.split(",") if x]
    rows = []
    infeasible: set[tuple[str, str]] = set()  # (case, plan) whose feedforward exceeds the torque limit
    t_start = time.perf_counter()
    with open(a.out, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(cols)
        for case in a.cases.split(","):
            dist = CASES[case]
            for seed in seeds:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore", UnrealizableTrajectoryWarning)  # recorded in the settings
                    res = robustness_study(trajectories=[(p, a.t_final) for p in trajs], runs=1, seed=seed,
                                           disturbances=dist, controllers=ctrls, t_final=a.t_final, dt=a.dt,
                                           include_ideal=False, workers=a.workers, engine=a.engine)
                infeasible |= {(case, nm) for nm in res.settings.get("infeasible", [])}
                for r in res.rows:
                    row = {**r, "case": case, "seed": seed}
                    rows.append(row)
                    w.writerow([row[c] for c in cols])
                fh.flush()
                sys.stderr.write(f"  {case} seed {seed}: done at {time.perf_counter() - t_start:.0f} s\n")
    for case, nm in sorted(infeasible):
        print(f"infeasible: {case}/{nm} (its feedforward alone exceeds the torque limit; left out of the comparison)")
    print(f"{'case':20s} {'trajectory':16s} " + " ".join(f"{c:>16s}" for c in ctrls) + "   (pos_rms m / peak N m)")
    keys = [(case, p.name, seed) for case in a.cases.split(",") for p in trajs for seed in seeds]
    for case, nm, seed in keys:
        cells = []
        for c in ctrls:
            r = next(x for x in rows if (x["case"], x["trajectory"], x["seed"], x["controller"]) == (case, nm, seed, c))
            cells.append("diverged" if r["failed"] else f"{r['pos_rms']:.2e}/{r['peak_torque']:.2g}")
        label = nm + ("*" if (case, nm) in infeasible else "") + (f" s{seed}" if len(seeds) > 1 else "")
        print(f"{case:20s} {label:16s} " + " ".join(f"{x:>16s}" for x in cells))
    feasible = [k for k in keys if k[:2] not in infeasible]
    wins = {c: 0 for c in ctrls}
    def of(case: str, nm: str, seed: int) -> dict[str, dict]:
        return {x["controller"]: x for x in rows if (x["case"], x["trajectory"], x["seed"]) == (case, nm, seed)}

    for k in feasible:
        best = min(of(*k).values(), key=lambda x: (x["failed"], x["pos_rms"] if math.isfinite(x["pos_rms"]) else 1e300))
        wins[best["controller"]] += 1
    print("lowest position RMS (of", len(feasible), "feasible case x plan x seed):", wins)
    ours = [c for c in ("regular", "regular-bounded", "lqr-bounded") if c in ctrls]
    base = [c for c in ("kanayama", "dfl") if c in ctrls]
    if ours and base:
        tally: dict[str, list[str]] = {"lower": [], "tie": [], "higher": []}
        for case, nm, seed in feasible:
            rs = of(case, nm, seed)

            def best(names: list[str]) -> float:
                v = [rs[c]["pos_rms"] for c in names if not rs[c]["failed"] and math.isfinite(rs[c]["pos_rms"])]
                return min(v) if v else math.inf

            o, b = best(ours), best(base)
            key = "tie" if o == b else ("lower" if o < b else "higher")
            tally[key].append(f"{case}/{nm}" + (f"/s{seed}" if len(seeds) > 1 else ""))
        print(f"best of {ours} vs best of {base}: lower on {len(tally['lower'])}, tie on {len(tally['tie'])}"
              f" {tally['tie']}, higher on {len(tally['higher'])} {tally['higher']}")
    ok = [x for x in rows if (x["case"], x["trajectory"]) not in infeasible]
    print("diverged runs on feasible plans:", {c: int(sum(x["failed"] for x in ok if x["controller"] == c)) for c in ctrls})
    print(f"wrote {a.out} in {time.perf_counter() - t_start:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
