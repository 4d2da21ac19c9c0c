"""Run every gallery system briefly and write figures + GIF into a directory.

    python examples/gallery_all.py [OUT_DIR]   (default: a temporary directory)
"""

import sys
import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

from ukdyn.systems.gallery import DEMOS, run_demo  # noqa: E402

out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(tempfile.mkdtemp(prefix="ukdyn-gallery-"))
for name in DEMOS:
    res = run_demo(name, out / name, t_final=1.0, dt=0.01, fps=10, overwrite=True)
    s = res.summary
    print(f"{name:16s} max|f| {s.get('max_f', float('nan')):.1e}  max|g| {s.get('max_g', float('nan')):.1e}  "
          f"energy err {s.get('energy_error', float('nan')):.1e}  tracking err {s.get('tracking_error', float('nan')):.1e}")
print(f"outputs in {out}")
