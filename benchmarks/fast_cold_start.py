"""Cold and cached start of ukdyn.fast, per phase: numba's JIT, the C path, and backend="auto".

For the paper's closed loop (unicycle + UEP tracking law + ellipse) and the 8-coordinate Whipple
bicycle (1 holonomic + 4 rolling constraints), each in fresh subprocesses on a fresh private cache
directory: model build (ukdyn core, not cached), then ``compile_system`` + the first rollout, cold
and cached, with ``CompiledSystem.timings`` (key, spec, codegen, load, cc, jit_rollout).  The first
``rollout_batch`` is timed separately (numba's SIMD kernel, compiled on first use, with "numba" and
"auto"; the scalar C kernel on threads with "c").  Every phase is given in wall seconds and the
start also in CPU seconds of the process (on a loaded machine the wall time is a multiple of it;
the C compiler runs in a child process, counted in the wall time only).  With ``--jit`` the numba
compile of each generated function is listed (CPU seconds, exclusive of its callees).  Baseline of
the same run: numba's cold compile of the hand-written kernel of ``benchmarks/paper_rollout.py``
(a measure of the machine's load).
Run: python benchmarks/fast_cold_start.py [--jit]
"""

import json
import os
import subprocess
import sys
import tempfile

CHILD = r"""
import json, sys, time
import sympy as sp
w0 = time.perf_counter()
events = []
if sys.argv[3] == "1":
    from numba.core import event as ev

    class L(ev.Listener):
        def on_start(self, e):
            events.append((1, e.data["dispatcher"].py_func.__name__, time.process_time()))

        def on_end(self, e):
            events.append((0, e.data["dispatcher"].py_func.__name__, time.process_time()))
    ev.register("numba:compile", L())
import numpy as np
import ukdyn
from ukdyn import fast
which, backend = sys.argv[1], sys.argv[2]
if which == "paper":
    import ukdyn.robots
    tr = ukdyn.robots.unicycle_tracking(); plant = tr.system.eliminate_constraints(on_manifold=True)
    plan = ukdyn.paper_ellipse(); q0, qd0 = plan.initial_state()
    y, t = plant.coords.q[1], plant.coords.t
    kw = dict(law=tr.law, reference=plan, outputs={"y": y - sp.Function("eta")(t)})
    T, DT = 5.0, 5e-3
else:
    from ukdyn.systems import bicycle as bk
    plant = bk.bicycle(inputs=False); kw = {}
    q0, qd0 = bk.upright_state(plant, 5.0); qd0[3] += 0.5
    T, DT = 1.0, 1e-3
w1 = time.perf_counter(); c1 = time.process_time()
cs = fast.compile_system(plant, backend=backend, **kw)
r = cs.rollout(q0, qd0, t_final=T, dt=DT)
w2 = time.perf_counter(); c2 = time.process_time()
numba_imported = "numba" in sys.modules
ts = []
for _ in range(20):
    a = time.perf_counter(); cs.rollout(q0, qd0, t_final=T, dt=DT); ts.append(time.perf_counter() - a)
w3 = time.perf_counter()
cs.rollout_batch(q0, qd0, t_final=2 * DT, dt=DT)
w4 = time.perf_counter()
stack, excl = [], {}
for start, name, ct in events:
    if start:
        stack.append([name, ct, 0.0])
    else:
        nm, c0, child = stack.pop()
        excl[nm] = excl.get(nm, 0.0) + (ct - c0) - child
        if stack:
            stack[-1][2] += ct - c0
print(json.dumps({"model": w1 - w0, "start": w2 - w1, "start_cpu": c2 - c1, "batch_first": w4 - w3,
                  "backend": cs.backend, "jit": excl, "numba_imported": numba_imported,
                  "from_cache": cs.from_cache, "timings": getattr(cs, "timings", {}), "rollout_ms": 1e3 * sorted(ts)[10],
                  "z_end": r.z[-1].tolist()}))
"""

HAND = r"""
import sys, time
sys.path.insert(0, sys.argv[1])
import numpy as np
w = time.perf_counter()
import paper_rollout as pr
pr.hand_kernel(np.zeros(6), np.array([0.15, 0.025, 3.0, 0.0625, 0.1]), 5e-3, 2)
print(time.perf_counter() - w)
"""


def run(which, backend, cache, jit=False):
    env = {**os.environ, "UKDYN_CACHE_DIR": cache}
    r = subprocess.run([sys.executable, "-c", CHILD, which, backend, str(int(jit))], env=env, capture_output=True,
                       text=True)
    if r.returncode != 0:
        raise RuntimeError(r.stderr[-3000:])
    return json.loads(r.stdout.strip().splitlines()[-1])


def main():
    jit = "--jit" in sys.argv[1:]
    here = os.path.dirname(os.path.abspath(__file__))
    hand = float(subprocess.run([sys.executable, "-c", HAND, here], capture_output=True, text=True,
                                check=True).stdout.split()[-1])
    print(f"baseline: cold numba compile of the hand kernel (import + JIT) {hand:.2f} s")
    print(f"{'model':8s} {'asked':6s} {'got':6s} {'start':>6s} {'cold (s)':>9s} {'CPU (s)':>8s} {'model build':>12s} "
          f"{'1st batch':>10s} {'rollout':>10s}  phases (s)")
    for which in ("paper", "bicycle"):
        ends = {}
        for backend in ("numba", "c", "auto"):
            with tempfile.TemporaryDirectory() as d:
                for label in ("cold", "cached"):
                    o = run(which, backend, d, jit and label == "cold")
                    ph = " ".join(f"{k}={v:.2f}" for k, v in o["timings"].items())
                    print(f"{which:8s} {backend:6s} {o['backend']:6s} {label:>6s} {o['start']:9.2f} {o['start_cpu']:8.2f} "
                          f"{o['model']:12.2f} {o['batch_first']:10.2f} {o['rollout_ms']:7.3f} ms  {ph}"
                          + ("" if o["numba_imported"] else "  (numba not imported)"))
                    if o["jit"]:
                        print("    numba JIT, CPU s per function (exclusive): "
                              + " ".join(f"{k}={v:.2f}" for k, v in sorted(o["jit"].items(), key=lambda kv: -kv[1])))
                    ends[backend] = o["z_end"]
        same = ends["c"] == ends["numba"] == ends["auto"]
        print(f"{which}: final state of the C / auto rollout == numba's, bit for bit: {same}")


if __name__ == "__main__":
    main()
