"""One compiled study loop per plant for every law (the law is the loop's first-class argument), and
the parallel compile of a study's kernels before its first rollout (ukdyn.fast.study.warm)."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("numba")

import numba  # noqa: E402

from ukdyn.fast.study import engine as E  # noqa: E402
from ukdyn.fast.study import warm as W  # noqa: E402
from ukdyn.robots import unicycle_robustness as ur  # noqa: E402

T_FINAL = 0.3  # s: 60 steps of 5 ms


@pytest.fixture(scope="module")
def ctx():
    return ur.build_study_context(
        trajectories=("ellipse",), controllers=("paper", "regular", "lqr", "kanayama"), t_final=T_FINAL, engine="fast"
    )


def _run(ctx, name):
    su = ctx.setups[0]
    q0, qd0 = su.plan.initial_state()
    return E.fast_rollout(ctx.plant, su.ctrls[name], q0 + np.array([0.02, -0.01, 0.03]), qd0, t_final=T_FINAL, dt=ctx.dt)


def _same(a, b):
    for f in ("z", "zhat", "u", "u_demand", "saturated"):
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f), err_msg=f)
    assert (a.status, a.message) == (b.status, b.message)


def test_every_controller_of_a_plant_runs_one_compiled_loop(ctx):
    """A law, a sampled law, an LQR and a ported controller share the loop (one numba overload); the law
    arguments differ but have one numba type; the loop runs each law (their inputs differ)."""
    runs = {c: _run(ctx, c) for c in ("paper", "regular", "lqr", "kanayama")}
    su = ctx.setups[0]
    kernels = {c: E.study_kernel(su.ctrls[c], ctx.plant, dt=ctx.dt, N=runs[c].t.size - 1) for c in runs}
    loops = {id(k.run) for k in kernels.values()}
    assert len(loops) == 1
    loop = kernels["paper"].run
    assert len(loop.overloads) == 1
    assert len({numba.typeof(k.law_rhs) for k in kernels.values()}) == 1
    assert kernels["paper"].law_rhs is not kernels["regular"].law_rhs
    assert all(r.status == 0 for r in runs.values())
    assert not np.allclose(runs["paper"].u, runs["regular"].u, atol=1e-6)
    again = _run(ctx, "paper")  # after the other laws went through the same loop: nothing carried over
    _same(runs["paper"], again)


@pytest.mark.slow
def test_shared_loop_equals_a_separately_compiled_loop_bit_for_bit(ctx, monkeypatch):
    """Each law through the shared loop equals the same law through its own, separately compiled loop."""
    shared = {c: _run(ctx, c) for c in ("paper", "regular")}
    orig = E._engine
    for c in ("paper", "regular"):
        monkeypatch.setattr(E, "_KERNELS", {})
        monkeypatch.setattr(E, "_engine", lambda pk, c=c: orig(pk, salt=f"test-{c}"))
        solo = _run(ctx, c)
        assert E.study_kernel(ctx.setups[0].ctrls[c], ctx.plant, dt=ctx.dt, N=solo.t.size - 1).run is not None
        _same(shared[c], solo)


def _jobs(ctx, monkeypatch, *, cached=False, laws_cached=None, workers=2):
    got = []
    monkeypatch.setattr(W, "_loop_cached", lambda plant: cached)
    monkeypatch.setattr(W, "_law_cached", lambda law, plant: cached if laws_cached is None else laws_cached)
    monkeypatch.setattr(W, "fork_map", lambda fn, items, n: got.extend(W._JOBS[i] for i in items) or iter(()))
    items = [(ctx.plant, c, *su.plan.initial_state(), su.plan.t0) for su in ctx.setups for c in su.ctrls.values()]
    W.precompile(items, dt=ctx.dt, workers=workers)
    return got


def test_precompile_jobs_one_loop_per_plant_and_one_per_generated_law(ctx, monkeypatch):
    """paper, regular (sampled), lqr (its feedforward is the regular law) and kanayama: one loop job
    (with kanayama, which has no law) and one job per distinct generated law module (paper, regular)."""
    jobs = _jobs(ctx, monkeypatch)
    assert [j[0] for j in jobs] == ["loop", "law", "law"]
    su = ctx.setups[0]
    assert jobs[0][2] is su.ctrls["kanayama"]
    assert {id(j[2]) for j in jobs[1:]} == {id(su.ctrls["paper"]), id(su.ctrls["regular"].law)}
    assert _jobs(ctx, monkeypatch, cached=True) == []  # a warm cache: nothing to do
    warm_loop = _jobs(ctx, monkeypatch, cached=True, laws_cached=False)  # the loop cached, a new plan's laws not
    assert [j[0] for j in warm_loop] == ["law", "law"]
    assert {id(j[2]) for j in warm_loop} == {id(j[2]) for j in jobs[1:]}
    assert _jobs(ctx, monkeypatch, workers=1) == []  # one process: the study compiles as it goes


def test_law_cache_state_follows_compile_law(ctx, tmp_path, monkeypatch):
    """law_cache_key is the key compile_law's module gets; _law_cached is False in an empty cache and True
    once the law is compiled (generated module in the private cache, its rhs in numba's disk cache)."""
    from ukdyn.fast.study import law_kernel as LK

    su = ctx.setups[0]
    law = su.ctrls["paper"]
    assert LK.law_cache_key(law, ctx.plant) == LK.compile_law(law, ctx.plant).key
    assert W._law_cached(law, ctx.plant)  # compiled above, in this process
    monkeypatch.setenv("UKDYN_CACHE_DIR", str(tmp_path / "empty"))
    (tmp_path / "empty").mkdir(mode=0o700)
    monkeypatch.setattr(LK, "_MEMO", {})
    assert not W._law_cached(law, ctx.plant)


def test_precompile_refuses_a_bad_step(ctx):
    with pytest.raises(ValueError, match="dt must be a number > 0"):
        W.precompile([], dt=0.0)


CHILD = """
import json, sys
from ukdyn.fast.study import warm
from ukdyn.robots import unicycle_robustness as ur
if sys.argv[1] == "inline":
    warm.precompile = lambda *a, **k: {}
res = ur.robustness_study(trajectories=("ellipse",), controllers=("regular", "kanayama"), runs=2, t_final=0.5,
                          engine="fast", workers=2)
print(json.dumps({"rows": res.rows, "jobs": sorted(k for k in warm.LAST_TIMINGS if k != "wall")}))
"""


@pytest.mark.slow
def test_precompiled_kernels_give_the_same_study(tmp_path):
    """A study from an empty cache with its kernels compiled in forked workers (then loaded from the disk
    cache) equals, row for row, the same study compiled in the process as it goes (another empty cache)."""
    import json
    import os
    import subprocess
    import sys

    out = {}
    for how in ("forked", "inline"):
        d = tmp_path / how
        d.mkdir(mode=0o700)
        env = {**os.environ, "UKDYN_CACHE_DIR": str(d)}
        r = subprocess.run([sys.executable, "-c", CHILD, how], env=env, capture_output=True, text=True, timeout=600)
        assert r.returncode == 0, r.stderr[-2000:]
        out[how] = json.loads(r.stdout.strip().splitlines()[-1])
    assert len(out["forked"]["jobs"]) == 2 and out["inline"]["jobs"] == []  # the loop (kanayama) and regular's law
    assert out["forked"]["rows"] == out["inline"]["rows"]
