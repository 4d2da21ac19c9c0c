"""Track a path of your own with the paper's UEP + Udwadia–Kalaba law.

Run:  python examples/unicycle_tracking.py [OUT_DIR]
"""

import sys
import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import sympy as sp  # noqa: E402

import ukdyn  # noqa: E402
from ukdyn.planning import GAMMA, T  # noqa: E402
from ukdyn.robots.paper_outputs import run_summary, write_run_figures  # noqa: E402
from ukdyn.robots import unicycle_tracking  # noqa: E402
from ukdyn.robots.paper_study import run_tracking  # noqa: E402

out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(tempfile.mkdtemp(prefix="ukdyn-example-"))
out.mkdir(parents=True, exist_ok=True)

# a limaçon-like closed path and a smooth start-up time law
path = ukdyn.Path(xi=(1 + 0.4 * sp.cos(GAMMA)) * sp.cos(GAMMA), eta=(1 + 0.4 * sp.cos(GAMMA)) * sp.sin(GAMMA))
law = ukdyn.TimeLaw(gamma=0.8 * T + 0.2 * sp.sin(T))
plan = ukdyn.Plan(path, law, heading="forward", name="limacon")

tracking = unicycle_tracking({"L": 0.15, "R": 0.025, "m": 3.0, "I_zz": 0.0625, "sigma": 0.1})
print("control law u_t (Eq. 87):")
sp.pprint(tracking.law.inputs)

run = run_tracking(plan, tracking=tracking, dt=5e-3, t_final=3.0)
for k, v in run_summary(run).items():
    print(f"{k:>22s} = {v:.4e}")
write_run_figures(run, out, label=1, stem="limacon")
print(f"figures in {out}")
