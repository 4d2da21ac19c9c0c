"""Run one chunk of a study where it is shipped: the worker side of a sweep.

:func:`run_chunk` is what every backend calls (in this process or on a Dask
worker).  The study is rebuilt from the scenario data once per process and
kept (:data:`_JOBS`, keyed by the scenario's fingerprint): the symbolic model
is derived once and the kernels compiled once per worker (numba loads them from
the disk cache of :func:`ukdyn.fast.cache_dir` when they are there).

* Tracking studies of a compiled model go through
  :meth:`ukdyn.fast.CompiledSystem.rollout_batch` (one batch call per few
  hundred rollouts, no per-rollout task); the batch kernels equal their single
  rollouts bit for bit, so a row does not depend on its chunk.
* The robustness study's controllers (EKF in the loop, sampled feedback,
  plant-model mismatch, LQR, the baselines) run case by case in the compiled
  closed loop of :mod:`ukdyn.fast.study` when it covers the study (numba
  present), else the Python :func:`ukdyn.control.rollout`; gallery systems that
  bring a Python controller run :func:`ukdyn.simulate` inside the worker.  The
  report says which (:func:`engine_notes`).

A rollout that fails or diverges is a row with its status (:data:`STATUS`),
never an exception that loses the chunk.
"""

from __future__ import annotations

import pickle
import threading
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, cast

import numpy as np
import sympy as sp

from .layout import Layout, case_uniforms, grid_points, layout_of
from .storage import ListColumn
from .models import (
    ResolvedModel,
    build_plans,
    disturbances_of,
    resolve_model,
    trajectory_names,
    wrap_angle,
)

if TYPE_CHECKING:
    from ..model import MechanicalSystem

__all__ = ["STATUS", "engine_notes", "get_job", "model_blob", "run_chunk", "semantic_problems"]

STATUS = {0: "ok", -1: "failed", -2: "diverged"}
"""Status column: 0 ok; > 0 the compiled kernel's error code (:data:`ukdyn.fast.codegen.ERRORS`, named
in ``status_name``); −1 a Python rollout that failed; −2 a run that finished with non-finite metrics or
the kernel's NaN/inf code."""

_JOBS: dict[str, object] = {}
_JOBS_LOCK = threading.RLock()  # the workers of a threaded local cluster share this process's study
_SUB_BATCH = 1024  # rollouts per batch-kernel call, at least (progress granularity, ~0.1 s of one core)
_LANES = 8  # rollouts on the lanes of one SIMD buffer: sub-batches are multiples of it


def _sub_batches(n: int) -> list[slice]:
    """Pieces of range(n) of at least ``_SUB_BATCH`` rollouts (all of it if fewer), multiples of ``_LANES``.

    No short remainder: a piece of a few dozen rollouts would fall below the size at which
    ``rollout_batch`` switches from the scalar C kernel to the SIMD one (about 2.5 times the
    CPU per rollout); 3125 rollouts are cut 1040 + 1040 + 1045, not 1024 + 1024 + 1024 + 53.
    """
    pieces = max(1, n // _SUB_BATCH)
    if pieces == 1:
        return [slice(0, n)]
    size = (n // pieces) // _LANES * _LANES  # >= _SUB_BATCH (a multiple of _LANES); the last piece takes the rest
    return [slice(k * size, (k + 1) * size if k < pieces - 1 else n) for k in range(pieces)]


Report = Callable[[int], None] | None


def _status_names(status: np.ndarray) -> np.ndarray:
    from ..fast.codegen import ERRORS

    out = np.empty(status.shape, dtype=object)
    for i, s in enumerate(status.tolist()):
        out[i] = STATUS.get(s) if s <= 0 else ("diverged" if ERRORS[s][0] == "NonFiniteError" else ERRORS[s][0])
    return out


# ----------------------------------------------------------------------------- tracking studies
class TrackingJob:
    """A tracking study rebuilt from its scenario data (derivation once per process)."""

    def __init__(self, data: dict, model: ResolvedModel | None = None) -> None:
        self.data = data
        st = data["study"]
        self.seed, self.dt, self.t_final = int(st["seed"]), float(st["dt"]), float(st["t_final"])
        self.metrics = list(st["metrics"])
        self.model: ResolvedModel = resolve_model(data["model"]) if model is None else model
        self.plans = build_plans(data["trajectory"])
        self.names = trajectory_names(data["trajectory"]) or [
            data["model"].get("gallery") or data["model"].get("entry_point", "model")
        ]
        self.controllers = tuple(data["controller"]["names"])
        self.perts = [(g, n, s) for g in ("parameters", "q0", "qd0") for n, s in data.get("perturbations", {}).get(g, {}).items()]
        self.grids = grid_points(data)
        self.grid_shape = tuple(len(v) for _, _, v in self.grids) or (1,)
        self._compiled: dict[int, object] = {}
        self._lock = threading.Lock()
        m = self.model
        self.coords = m.coordinates
        self.n = len(self.coords)
        nominal = dict(m.parameters)
        self.param_names = tuple(sorted(nominal))
        self.nominal = np.array([nominal[k] for k in self.param_names], dtype=float)

    # -- kernels -----------------------------------------------------------
    def compiled(self, j: int):
        """The compiled closed loop of trajectory j (built once per process)."""
        cs = self._compiled.get(j)
        if cs is not None:
            return cs
        with self._lock:  # worker threads of one process compile a trajectory's kernels once
            return self._compile(j)

    def _compile(self, j: int):
        cs = self._compiled.get(j)
        if cs is None:
            from ..fast import compile_system

            m = self.model
            plant = cast("MechanicalSystem", m.plant)  # batch_ready: the compiled engine runs symbolic plants only
            plan = self.plans[j] if self.plans else None
            outputs = None
            if plan is not None:
                c = plant.coords
                outputs = {"x": c.q[0] - sp.Function("xi")(c.t), "y": c.q[1] - sp.Function("eta")(c.t)}
            cs = compile_system(plant, law=m.law if self.controllers != ("none",) else None, reference=plan, outputs=outputs)
            self._compiled[j] = cs
        return cs

    def initial(self, j: int) -> tuple[np.ndarray, np.ndarray]:
        ini = self.data.get("initial", {})
        m = self.model
        if "q0" in ini or "qd0" in ini:
            q0 = np.asarray(ini.get("q0", m.q0 if m.q0 is not None else np.zeros(self.n)), float)
            qd0 = np.asarray(ini.get("qd0", m.qd0 if m.qd0 is not None else np.zeros(self.n)), float)
            return q0, qd0
        if m.q0 is not None:
            return m.q0.copy(), cast(np.ndarray, m.qd0).copy()  # q0 and qd0 are given together
        return self.plans[j].initial_state()

    # -- inputs of a case ----------------------------------------------------
    def inputs(self, layout: Layout, cases: range) -> dict:
        """Trajectory, grid point, run and perturbation values of the cases (vectorized draws)."""
        from scipy.special import ndtri

        ks = np.arange(cases.start, cases.stop)
        J, r = np.divmod(ks, layout.per_trajectory)
        G, R = np.divmod(r, layout.runs)
        B = ks.size
        V = np.empty((B, len(self.perts)))
        rand = [c for c, (_, _, s) in enumerate(self.perts) if "grid" not in s]
        U = case_uniforms(self.seed, np.column_stack([J, G, R]), len(rand)) if rand else np.zeros((B, 0))
        gidx = np.unravel_index(G, self.grid_shape) if self.grids else ()
        gpos = {(gr, n): a for (gr, n, _), a in zip(self.grids, gidx)}
        ri = 0
        for col, (group, name, s) in enumerate(self.perts):
            if "grid" in s:
                V[:, col] = np.asarray(s["grid"], float)[gpos[(group, name)]]
                continue
            u = U[:, ri]
            ri += 1
            V[:, col] = s["mean"] + s["std"] * ndtri(u) if s["dist"] == "normal" else s["low"] + (s["high"] - s["low"]) * u
        return {"j": J, "g": G, "i": R, "values": V}

    def state_and_params(self, j: int, values: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        q0, qd0 = self.initial(j)
        B = values.shape[0]
        Q0 = np.tile(q0, (B, 1))
        QD0 = np.tile(qd0, (B, 1))
        P = np.tile(self.nominal, (B, 1))
        for col, (group, name, s) in enumerate(self.perts):
            v = values[:, col]
            if group == "parameters":
                i = self.param_names.index(name)
                P[:, i] = v if s.get("apply", "scale") == "value" else self.nominal[i] * v
            else:
                (Q0 if group == "q0" else QD0)[:, self.coords.index(name)] += v
        return Q0, QD0, P

    # -- one chunk -------------------------------------------------------------
    def run(self, layout: Layout, cases: range, report: Report) -> dict:
        inp = self.inputs(layout, cases)
        B = len(cases)
        n = self.n
        cols: dict[str, np.ndarray] = {}
        status = np.zeros(B, np.int64)
        fail_time = np.full(B, np.nan)
        xr = np.full(B, np.nan)
        yr = np.full(B, np.nan)
        zf = np.full((B, 2 * n), np.nan)
        messages = np.full(B, "", dtype=object)
        done = 0
        for j in np.unique(inp["j"]):
            idx = np.flatnonzero(inp["j"] == j)
            Q0, QD0, P = self.state_and_params(int(j), inp["values"][idx])
            t0 = self.plans[j].t0 if self.plans else 0.0
            for sl in _sub_batches(idx.size):
                rows = idx[sl]
                if self.model.compiled:
                    cs = self.compiled(int(j))
                    Pk = _reorder(P[sl], self.param_names, cs.parameter_names)
                    res = self._batch(cs, Q0[sl], QD0[sl], t_final=self.t_final, dt=self.dt, t0=t0, params=Pk)
                    status[rows] = res.status
                    fail_time[rows] = res.fail_time
                    zf[rows] = res.z_final
                    if "x" in res.rms:
                        xr[rows], yr[rows] = res.rms["x"], res.rms["y"]
                else:
                    self._python(Q0[sl], QD0[sl], rows, status, fail_time, zf, t0, messages)
                done += len(rows)
                if report is not None:
                    report(done * len(self.controllers))
        cols["trajectory"] = np.array([self.names[j] for j in inp["j"]], dtype=object)
        cols["grid"] = inp["g"]
        cols["run"] = inp["i"]
        for c, (group, name, _) in enumerate(self.perts):
            cols[f"{group}.{name}"] = inp["values"][:, c]
        if "x_rms" in self.metrics:
            cols["x_rms"] = xr
        if "y_rms" in self.metrics:
            cols["y_rms"] = yr
        if self.plans and ("final_error" in self.metrics or "final_heading_error" in self.metrics):
            fe = np.full(B, np.nan)
            fh = np.full(B, np.nan)
            for j in np.unique(inp["j"]):
                plan = self.plans[j]
                nsteps = round(self.t_final / self.dt)
                ev = plan.evaluate(plan.t0 + self.dt * nsteps)
                m = inp["j"] == j
                fe[m] = np.hypot(zf[m, 0] - float(ev["xi"]), zf[m, 1] - float(ev["eta"]))
                fh[m] = np.abs(wrap_angle(zf[m, 2] - float(ev["phi"])))
            if "final_error" in self.metrics:
                cols["final_error"] = fe
            if "final_heading_error" in self.metrics:
                cols["final_heading_error"] = fh
        if "final_state" in self.metrics:
            for i, nm in enumerate(self.coords):
                cols[f"zf.{nm}"] = zf[:, i]
            for i, nm in enumerate(self.coords):
                cols[f"zf.{nm}_d"] = zf[:, n + i]
        metric_cols = [k for k in cols if k in ("x_rms", "y_rms", "final_error", "final_heading_error") or k.startswith("zf.")]
        bad = (
            (status == 0) & ~np.all(np.isfinite(np.column_stack([cols[k] for k in metric_cols])), axis=1)
            if metric_cols
            else np.zeros(B, bool)
        )
        status = np.where(bad, -2, status)
        cols["status"] = status
        cols["status_name"] = _status_names(status)
        cols["fail_time"] = fail_time
        if not self.model.compiled:  # the reason of a failed Python rollout (kernels: see status_name)
            cols["message"] = messages
        # one controller per tracking study (the model's law, or none)
        cols["controller"] = np.array([self.controllers[0]] * B, dtype=object)
        return cols

    def _batch(self, cs, *args, **kwargs):
        if getattr(cs, "_numba_loader", None) is None:  # kernels loaded: worker threads run them at once
            return cs.rollout_batch(*args, **kwargs)
        with self._lock:  # rollout_batch loads numba's module on first use: once, not by two threads at a time
            return cs.rollout_batch(*args, **kwargs)

    def _python(self, Q0, QD0, rows, status, fail_time, zf, t0, messages) -> None:
        from ..simulate import simulate

        n = self.n
        for b, r in enumerate(rows):
            try:
                res = simulate(
                    self.model.plant, Q0[b], QD0[b], t_final=self.t_final, dt=self.dt, t0=t0, controller=self.model.controller
                )
            except (ValueError, ArithmeticError) as exc:  # a ukdyn error at the start (e.g. an
                # inconsistent perturbed initial state): a failed row with the reason
                status[r], fail_time[r], messages[r] = -1, t0, f"{type(exc).__name__}: {exc}"[:500]
                continue
            status[r] = 0 if res.status == 0 else -1
            messages[r] = "" if res.status == 0 else str(res.message)[:500]
            if res.status == 0:
                zf[r] = np.r_[res.q[-1, :n], res.qd[-1, :n]]
            else:
                bad = np.flatnonzero(~np.all(np.isfinite(res.q), axis=1))
                fail_time[r] = res.t[bad[0]] if bad.size else res.t[-1]

    def notes(self) -> list[str]:
        if self.model.compiled:
            return [
                f"{self.model.description}: compiled ukdyn.fast batch kernels "
                f"(RK4, dt = {self.dt}, {round(self.t_final / self.dt)} steps)"
            ]
        return [
            f"{self.model.description}: Python rollouts (ukdyn.simulate) inside the worker; this system's "
            "controller is a Python callable, not a compiled UK/UEP law"
        ]


def _reorder(P: np.ndarray, names: tuple[str, ...], target: tuple[str, ...]) -> np.ndarray:
    if names == target:
        return np.ascontiguousarray(P)
    return np.ascontiguousarray(P[:, [names.index(t) for t in target]])


# ----------------------------------------------------------------------------- robustness studies
_WHY = {
    "paper": "the paper's law on an EKF estimate with a mismatched plant",
    "paper-stabilized": "the stabilized paper law on an EKF estimate with a mismatched plant",
    "regular": "sampled feedback (SampledFeedback) on an EKF estimate",
    "regular-continuous": "the regular law on an EKF estimate with a mismatched plant",
    "lqr": "feedforward + sampled discrete LQR on an EKF estimate",
    "regular-bounded": "sampled feedback with capped corrections on an EKF estimate",
    "lqr-bounded": "sampled discrete LQR with capped corrections on an EKF estimate",
    "kanayama": "Kanayama's law with a computed-torque inner loop on an EKF estimate",
    "dfl": "dynamic feedback linearization with a computed-torque inner loop on an EKF estimate",
}


class RobustnessJob:
    """The closed loop of :func:`ukdyn.control.robustness_study`, case by case, from scenario data.

    The study is built by :func:`ukdyn.robots.unicycle_robustness.build_study_context` and every case runs
    :func:`~ukdyn.robots.unicycle_robustness.run_case`, so a row equals the study's row bit for bit.
    """

    def __init__(self, data: dict) -> None:
        from ..robots.unicycle_robustness import build_study_context

        self.data = data
        st, ct = data["study"], data["controller"]
        self.disturbances = disturbances_of(data)
        self.controllers = tuple(ct["names"])
        self.names = trajectory_names(data["trajectory"])
        self.histories = bool(st.get("histories", False))

        def g(v):
            return tuple(v) if isinstance(v, list) else v

        self.ctx = build_study_context(
            trajectories=tuple(build_plans(data["trajectory"])),
            seed=int(st["seed"]),
            disturbances=self.disturbances,
            controllers=self.controllers,
            t_final=float(st["t_final"]),
            dt=float(st["dt"]),
            window=tuple(st["window"]),
            omega=g(ct["omega"]),
            zeta=g(ct["zeta"]),
            kappa=ct["kappa"],
            accel_std=ct["accel_std"],
            max_heading_correction=ct.get("max_heading_correction"),
            runs=int(st["runs"]),
            engine=st.get("engine", "auto"),
            parameters=data.get("model", {}).get("parameters") or None,
        )
        self.metrics = list(st["metrics"])

    def precompile(self, workers: int | None) -> None:
        """Compile the study's kernels in forked workers first when the cache is cold
        (:func:`~ukdyn.robots.unicycle_robustness.precompile_study`)."""
        from ..robots.unicycle_robustness import precompile_study

        precompile_study(self.ctx, workers)

    def run(self, layout: Layout, cases: range, report: Report) -> dict:
        from ..robots.unicycle_robustness import run_case

        rows: dict[str, list] = {k: [] for k in ("trajectory", "case", "controller", *self.metrics)}
        errors: list = []
        paths: list = []
        done = 0
        for k in cases:
            j, _, i = layout.case(k)
            for c, met, e, path, _t in run_case(self.ctx, (j, i)):
                rows["trajectory"].append(self.names[j])
                rows["case"].append(i)
                rows["controller"].append(c)
                for m in self.metrics:
                    rows[m].append(met[m])
                if "failed" not in self.metrics:
                    rows.setdefault("_failed", []).append(met["failed"])
                if self.histories:
                    errors.append(np.empty(0) if e is None else e)
                    paths.append(np.empty((0, 2)) if path is None else path)
            done += len(self.controllers)
            if report is not None:
                report(done)
        cols: dict[str, Any] = {
            k: np.array(v, dtype=object if k in ("trajectory", "controller") else None) for k, v in rows.items()
        }
        failed = cols.pop("_failed", cols.get("failed"))
        status = np.where(np.asarray(failed, float) > 0, -1, 0).astype(np.int64)
        cols["status"] = status
        cols["status_name"] = _status_names(status)
        if self.histories:  # variable-length list columns (empty for the ideal case / for runs other than 0)
            cols["error_history"] = ListColumn(errors)
            cols["path_x"] = ListColumn([p[:, 0] for p in paths])
            cols["path_y"] = ListColumn([p[:, 1] for p in paths])
        return cols

    def notes(self) -> list[str]:
        d = self.disturbances
        what = []
        if d.estimated:
            what.append("EKF in the loop")
        if d.parameter_scale:
            what.append(f"plant-model mismatch {dict(d.parameter_scale)}")
        if d.torque_limit:
            what.append("torque saturation")
        if getattr(self.ctx, "engine", "python") == "fast":
            return [
                f"controller {c!r}: compiled closed loop (ukdyn.fast.study, numba) inside the worker, one case at a "
                f"time ({', '.join(what) or 'closed loop'}); the same rows as ukdyn.control.rollout's to ~1e-13"
                for c in self.controllers
            ]
        return [
            f"controller {c!r}: Python closed-loop rollout (ukdyn.control.rollout) inside the worker, one case "
            f"at a time on one core — {_WHY.get(c, 'a Python closed loop')} "
            f"({', '.join(what) or 'closed loop'}); the ukdyn.fast batch kernels compile a symbolic plant "
            "with its UK/UEP law and reference only, not an estimator, a sampled or saturated controller "
            "or a plant that differs from the law's model"
            for c in self.controllers
        ]


# ----------------------------------------------------------------------------- entry points
def get_job(data: dict, fingerprint: str, model: bytes | None = None):
    """The study of ``data``, built once per process (from the pickled model of :func:`model_blob` if given)."""
    job = _JOBS.get(fingerprint)
    if job is not None:
        return job
    with _JOBS_LOCK:
        job = _JOBS.get(fingerprint)
        if job is None:
            if data["study"]["kind"] == "robustness":
                job = RobustnessJob(data)
            else:
                job = TrackingJob(data, model=pickle.loads(model) if model is not None else None)
            _JOBS.clear()  # one study per worker at a time: drop older ones
            _JOBS[fingerprint] = job
        return job


def model_blob(data: dict, fingerprint: str, *, pickled: bool = True) -> bytes | None:
    """The derived model of a compiled tracking study, pickled, for workers to compile from.

    The model is derived and its kernels compiled (or loaded from the disk
    cache) here, once; a worker that gets the blob skips the symbolic
    derivation (seconds per process).  None where that does not apply (robustness
    studies, Python controllers), the model does not pickle (user code), or
    ``pickled`` is False (workers that are threads of this process: the study and its
    kernels are built here and shared).
    """
    if data["study"]["kind"] != "tracking":
        return None
    job = cast(TrackingJob, get_job(data, fingerprint))
    if not job.model.compiled:
        return None
    try:
        for j in range(max(1, len(job.plans))):
            job.compiled(j)  # the lazy parts of the law are derived now, so the blob carries them
        return pickle.dumps(job.model, protocol=pickle.HIGHEST_PROTOCOL) if pickled else None
    except Exception:  # noqa: BLE001 - an entry point's model that does not pickle: workers derive it
        return None


def engine_notes(data: dict, fingerprint: str) -> list[str]:
    """How the rows of this study are computed (for the report)."""
    return get_job(data, fingerprint).notes()


def run_chunk(
    data: dict,
    fingerprint: str,
    chunk: int,
    chunk_size: int,
    *,
    kernel_threads: int | None = None,
    report: Report = None,
    model: bytes | None = None,
) -> dict:
    """Compute chunk ``chunk`` of the study: its result columns (one row per case and controller).

    Parameters
    ----------
    data, fingerprint
        :attr:`Scenario.data` and :attr:`Scenario.fingerprint`.
    chunk, chunk_size : int
    kernel_threads : int, optional
        numba threads of the batch kernels (1 on Dask workers, which are the parallelism).
    report : callable ``(rows_done_in_chunk)``, optional
        Called after every sub-batch (progress).
    model : bytes, optional
        :func:`model_blob` of the client: the derived model, used if this
        process has not built the study yet.

    Returns
    -------
    dict of str to ndarray
        Columns ``rollout`` (global row number), ``chunk`` and the study's columns.
    """
    if kernel_threads:
        try:
            import numba

            numba.set_num_threads(max(1, min(int(kernel_threads), numba.config.NUMBA_NUM_THREADS)))
        except ImportError:
            pass
    layout = layout_of(data, chunk_size=chunk_size)
    cases = layout.chunk(chunk)
    cols = get_job(data, fingerprint, model).run(layout, cases, report)
    nc = len(layout.controllers)
    rows = len(cases) * nc
    # global row number: case-major, then controller (tracking studies have one controller)
    cols = {"rollout": np.arange(cases.start * nc, cases.start * nc + rows, dtype=np.int64), **cols}
    return cols


# ----------------------------------------------------------------------------- checks needing the model
def semantic_problems(data: dict) -> list[tuple[str, str]]:
    """Problems that need the model (parameter and coordinate names, state sizes): (key path, message)."""
    if data["study"]["kind"] == "robustness":
        return []
    out: list[tuple[str, str]] = []
    try:
        m = resolve_model(data["model"])
    except Exception as exc:  # noqa: BLE001 - any failure of user code is a problem of the scenario
        key = next(iter(k for k in ("entry_point", "gallery", "robot") if k in data["model"]))
        return [(f"model.{key}", f"cannot build the model: {type(exc).__name__}: {exc}")]
    import difflib

    params = sorted(m.parameters)
    for k in data["model"].get("parameters", {}):
        if k not in m.parameters:
            out.append((f"model.parameters.{k}", f"unknown parameter {k!r}; the model has {params}"))
    pert = data.get("perturbations", {})
    for k in pert.get("parameters", {}):
        if k not in m.parameters:
            close = difflib.get_close_matches(k, params, n=1, cutoff=0.5)
            out.append(
                (
                    f"perturbations.parameters.{k}",
                    f"unknown parameter {k!r}; " + (f"did you mean {close[0]!r}?" if close else f"the model has {params}"),
                )
            )
        elif not m.compiled:
            out.append(
                (
                    f"perturbations.parameters.{k}",
                    "this system runs its own Python controller; only initial-state perturbations apply",
                )
            )
    for g in ("q0", "qd0"):
        for k in pert.get(g, {}):
            if k not in m.coordinates:
                close = difflib.get_close_matches(k, m.coordinates, n=1, cutoff=0.4)
                out.append(
                    (
                        f"perturbations.{g}.{k}",
                        f"unknown coordinate {k!r}; "
                        + (f"did you mean {close[0]!r}?" if close else f"coordinates are {list(m.coordinates)}"),
                    )
                )
    ini = data.get("initial", {})
    for g in ("q0", "qd0"):
        if g in ini and len(ini[g]) != len(m.coordinates):
            out.append((f"initial.{g}", f"needs {len(m.coordinates)} values ({list(m.coordinates)}), got {len(ini[g])}"))
    has_plan = bool(data.get("trajectory"))
    if m.law is not None and not has_plan:
        out.append(("trajectory", "a tracking law needs at least one [[trajectory]]"))
    if m.law is None and has_plan and "robot" not in data["model"]:
        out.append(("trajectory", "this model has no tracking law to follow a trajectory; remove [[trajectory]]"))
    if m.q0 is None and "robot" not in data["model"] and "q0" not in ini:
        out.append(("initial", f"this model needs an initial state: [initial] q0 = [...] ({list(m.coordinates)})"))
    for i, met in enumerate(data["study"]["metrics"]):
        if met != "final_state" and not has_plan:
            out.append((f"study.metrics[{i}]", f"metric {met!r} needs a trajectory; use \"final_state\""))
        if met in ("final_error", "final_heading_error") and has_plan and len(m.coordinates) < 3:
            out.append((f"study.metrics[{i}]", f"{met} reads x, y, θ from q[0..2]; the model has {list(m.coordinates)}"))
    if ("none" in data["controller"]["names"]) and m.law is not None:
        out.append(("controller.names", "'none' runs no law; this model has a tracking law (use \"paper\")"))
    if ("paper" in data["controller"]["names"]) and m.law is None:
        out.append(("controller.names", "this model has no tracking law; use [\"none\"]"))
    if has_plan:
        try:
            build_plans(data["trajectory"])
        except Exception as exc:  # noqa: BLE001 - a degenerate path is a scenario problem
            out.append(("trajectory", f"cannot build the trajectory: {exc}"))
    return out
