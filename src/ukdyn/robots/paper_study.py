"""The numerical study of Section 3.6: the two tracking runs and the RMS tables.

Everything here is built on the public API: the unicycle model
(:func:`ukdyn.robots.unicycle`), its tracking law, a :class:`ukdyn.Plan` and
:func:`ukdyn.simulate`.  :func:`run_paper_study` runs the whole study (what
``ukdyn paper`` does); :func:`ukdyn.robots.paper_outputs.write_paper_outputs`
writes its files.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Callable, Mapping, Sequence

import numpy as np

from ..parallel import fork_map, resolve_workers
from ..planning import Plan, paper_eight, paper_ellipse
from ..simulate import SimulationResult, simulate, time_grid
from ..tracking_run import TrackingRun, rms_all_samples, rms_deviation
from ..validation import refuses_text
from .unicycle import UnicycleTracking, unicycle_tracking

__all__ = [
    "PAPER_DT",
    "PAPER_RMS",
    "PAPER_T_FINAL",
    "PaperStudy",
    "RmsComparison",
    "TABLE2",
    "TABLE3",
    "TrackingRun",
    "rms_deviation",
    "rms_all_samples",
    "run_tracking",
    "run_trackings",
    "TrackingJob",
    "paper_plans",
    "rounded_initial_state",
    "run_paper_study",
]

PAPER_RMS: dict[str, dict[str, float]] = {
    "ellipse": {"x_rms": 1.996e-11, "y_rms": 3.440e-5},  # Table 4
    "eight": {"x_rms": 1.532e-10, "y_rms": 1.551e-5},  # Table 5
}
"""RMS deviations printed in Tables 4 and 5 (m)."""

PAPER_DT = 5e-3
"""Δt of the paper's runs (s), Eq. (93)."""
PAPER_T_FINAL = 5.0
"""T of the paper's runs (s), Eq. (93)."""

TABLE2 = {"x0": 1.5, "y0": 0.0, "theta0": -1.5708, "xdot0": 0.0, "ydot0": 1.0, "thetadot0": 6.0}
"""Initial conditions of the ellipse as printed (rounded) in Table 2."""
TABLE3 = {"x0": 2.0, "y0": 0.0, "theta0": -1.5708, "xdot0": 0.0, "ydot0": -0.1257, "thetadot0": -0.0628}
"""Initial conditions of the eight as printed (rounded) in Table 3."""


def paper_plans() -> dict[str, Plan]:
    """The two planned trajectories of Section 3.6, keyed ``ellipse`` and ``eight``."""
    return {"ellipse": paper_ellipse(), "eight": paper_eight()}


def rounded_initial_state(name: str) -> tuple[np.ndarray, np.ndarray]:
    """q0, q'0 as printed in Table 2 (``ellipse``) or Table 3 (``eight``)."""
    tab = {"ellipse": TABLE2, "eight": TABLE3}[name]
    return (np.array([tab["x0"], tab["y0"], tab["theta0"]]), np.array([tab["xdot0"], tab["ydot0"], tab["thetadot0"]]))


def run_tracking(
    plan: Plan,
    *,
    name: str | None = None,
    dt: float = 5e-3,
    t_final: float = 5.0,
    q0: np.ndarray | None = None,
    qd0: np.ndarray | None = None,
    tracking: UnicycleTracking | None = None,
    parameters: Mapping[str, float] | None = None,
    method: str = "rk4",
    progress: Callable[[int, int], None] | None = None,
    check_initial: bool = True,
) -> TrackingRun:
    """Simulate the unicycle under the tracking law of Eq. (88) for a plan.

    The plant is M q'' = Q_σ + Q_r + Q_u (Eq. (58)) with Q_r in closed form
    (Eq. (51)), the law evaluated from the current state at every RK stage.

    Parameters
    ----------
    plan : Plan
    name : str, optional
    dt, t_final : float
        Δt and T of Eq. (93); the paper uses 5e-3 s and 5 s.
    q0, qd0 : ndarray, shape (3,), optional
        Initial conditions; by default the consistent ones of the plan.
    tracking : UnicycleTracking, optional
        A prebuilt law (saves the symbolic derivation when running several plans).
    parameters : mapping, optional
        Robot parameters (Table 1 by default); ignored when ``tracking`` is given.
    method : str
        ``"rk4"`` or a scipy solve_ivp method.
    progress : callable ``(done, total)``, optional
    check_initial : bool
        Refuse initial conditions that violate pure rolling (see
        :func:`ukdyn.simulate`); the rounded ICs of Tables 2–3 do (by 3.7e-6 m/s
        for the ellipse), so reproducing them needs False.

    Returns
    -------
    TrackingRun
    """
    tr = tracking if tracking is not None else unicycle_tracking(parameters)
    res = _simulate_tracking(
        plan, tr, dt=dt, t_final=t_final, q0=q0, qd0=qd0, method=method, progress=progress, check_initial=check_initial
    )
    return _tracking_run(plan, res, name)


def _simulate_tracking(
    plan: Plan,
    tr: UnicycleTracking,
    *,
    dt: float,
    t_final: float,
    q0: np.ndarray | None,
    qd0: np.ndarray | None,
    method: str,
    progress: Callable[[int, int], None] | None,
    check_initial: bool,
    warn: bool = True,
) -> SimulationResult:
    plant = tr.plant
    p0, v0 = plan.initial_state()
    q0 = p0 if q0 is None else np.asarray(q0, dtype=float)
    qd0 = v0 if qd0 is None else np.asarray(qd0, dtype=float)
    off = float(np.max(np.abs(np.r_[q0 - p0, qd0 - v0])))
    if off > 1e-9 and warn:
        warnings.warn(
            f"the initial state differs from the plan's by up to {off:.3g} (q0 = {q0.tolist()}, plan "
            f"{p0.tolist()}; qd0 = {qd0.tolist()}, plan {v0.tolist()}): the paper's law (Eq. 88) has no "
            "feedback and never corrects it; near cos θ = 0 it may need an unbounded force",
            RuntimeWarning,
            stacklevel=3,
        )
    return simulate(
        plant,
        q0,
        qd0,
        t_final=t_final,
        dt=dt,
        method=method,
        controller=tr.controller(plan),
        progress=progress,
        check_initial=check_initial,
    )


def _tracking_run(plan: Plan, res: SimulationResult, name: str | None) -> TrackingRun:
    ref = plan.evaluate(res.t)
    u = res.u if res.u is not None else np.zeros((res.t.size, 2))
    v = np.column_stack([u[:, 0] + u[:, 1], u[:, 0] - u[:, 1]])  # Eq. (61)
    measured = res.t.size >= 2  # a run that failed at its first step has no deviation (NaN)
    return TrackingRun(
        name=name or plan.name,
        plan=plan,
        result=res,
        reference=ref,
        v=v,
        x_rms=rms_deviation(res.q[:, 0], ref["xi"]) if measured else float("nan"),
        y_rms=rms_deviation(res.q[:, 1], ref["eta"]) if measured else float("nan"),
    )


@dataclass(frozen=True)
class TrackingJob:
    """One run of :func:`run_trackings`: a plan and the options of :func:`run_tracking`.

    Attributes
    ----------
    name : str
    plan : Plan
    q0, qd0 : ndarray, shape (3,), optional
    check_initial : bool
    warn_off_plan : bool
        Warn when (q0, qd0) is not the plan's initial state (False for the
        deliberately rounded initial conditions of Tables 2–3).
    progress : callable ``(done, total)``, optional
    """

    name: str
    plan: Plan
    q0: np.ndarray | None = None
    qd0: np.ndarray | None = None
    check_initial: bool = True
    warn_off_plan: bool = True
    progress: Callable[[int, int], None] | None = None


_BATCH: tuple | None = None  # (jobs, tracking, dt, t_final, method), read by forked workers


def _batch_job(i: int) -> SimulationResult:
    if _BATCH is None:
        raise RuntimeError("_batch_job called outside run_trackings")
    jobs, tr, dt, t_final, method = _BATCH
    j = jobs[i]
    return _simulate_tracking(
        j.plan,
        tr,
        dt=dt,
        t_final=t_final,
        q0=j.q0,
        qd0=j.qd0,
        method=method,
        progress=j.progress,
        check_initial=j.check_initial,
        warn=j.warn_off_plan,
    )


def run_trackings(
    jobs: Sequence[TrackingJob],
    *,
    tracking: UnicycleTracking | None = None,
    dt: float = 5e-3,
    t_final: float = 5.0,
    method: str = "rk4",
    workers: int | None = None,
) -> dict[str, TrackingRun]:
    """Several :func:`run_tracking` runs, in forked worker processes where available.

    The tracking law is derived once (here) and inherited by the workers, so
    the runs cost no symbolic work; results are identical to running them one
    after the other (each run is deterministic).

    Parameters
    ----------
    jobs : sequence of TrackingJob
        Distinct names.
    tracking : UnicycleTracking, optional
        Default: Table 1's.
    dt, t_final, method
        As in :func:`run_tracking`.
    workers : int, optional
        Processes (default ``min(os.cpu_count(), len(jobs))``; 1 runs here).

    Returns
    -------
    dict of str to TrackingRun
        Keyed by job name, in the order of ``jobs``.
    """
    global _BATCH
    jobs = list(jobs)
    names = [j.name for j in jobs]
    if len(set(names)) != len(names):
        raise ValueError(f"job names must be distinct, got {names}")
    resolve_workers(workers, 1)  # refuse a bad value before any work
    tr = tracking if tracking is not None else unicycle_tracking()
    # derive and compile everything before forking, so that no worker repeats it
    tr.plant.numeric  # noqa: B018
    for j in jobs:
        j.plan.heading(j.plan.t0 + t_final)  # the unwrapped heading table
        q_r, qd_r = j.plan.initial_state()
        tr.law.control(j.plan.t0 + 0.5 * dt, q_r, qd_r, j.plan.reference, on_singular="least_squares")
    _BATCH = (jobs, tr, dt, t_final, method)
    try:
        results = list(fork_map(_batch_job, range(len(jobs)), workers))
    finally:
        _BATCH = None
    return {j.name: _tracking_run(j.plan, res, j.name) for j, res in zip(jobs, results)}


# --------------------------------------------------------------------------- the whole study


@dataclass(frozen=True, eq=False)
class RmsComparison:
    """One line of Tables 4–5: an RMS deviation of ukdyn next to the paper's.

    Attributes
    ----------
    trajectory : str
        ``"ellipse"`` (Table 4) or ``"eight"`` (Table 5).
    quantity : str
        ``"x_rms"`` or ``"y_rms"``.
    ukdyn : float
        Eq. (100), averaged over t^1..t^N (m).
    all_samples : float
        The same average over all N+1 samples, t^0 included (m).
    paper : float
        The value printed in the paper (m), :data:`PAPER_RMS`.
    rounded : float or None
        Eq. (100) of the run from the rounded initial conditions of Tables 2–3
        (m); None when that run was not made.
    """

    trajectory: str
    quantity: str
    ukdyn: float
    all_samples: float
    paper: float
    rounded: float | None


@dataclass(frozen=True, eq=False)
class PaperStudy:
    """The runs of Section 3.6, as :func:`run_paper_study` makes them.

    Attributes
    ----------
    runs : dict of str to TrackingRun
        ``ellipse`` and ``eight`` from the exact initial state of each plan.
    rounded : dict of str to TrackingRun
        The same plans from the rounded initial conditions printed in
        Tables 2–3 (empty when not run).
    dt, t_final : float
        Δt and T of Eq. (93) (s).
    """

    runs: dict[str, TrackingRun]
    rounded: dict[str, TrackingRun]
    dt: float
    t_final: float

    @property
    def like_for_like(self) -> bool:
        """True when Δt and T are the paper's (:data:`PAPER_DT`, :data:`PAPER_T_FINAL`)."""
        return (self.dt, self.t_final) == (PAPER_DT, PAPER_T_FINAL)

    def comparison(self) -> list[RmsComparison]:
        """Tables 4–5: per trajectory, x_RMS and y_RMS of ukdyn next to :data:`PAPER_RMS`."""
        out = []
        for name, run in self.runs.items():
            for key, i, ref in (("x_rms", 0, "xi"), ("y_rms", 1, "eta")):
                rr = self.rounded.get(name)
                out.append(
                    RmsComparison(
                        trajectory=name,
                        quantity=key,
                        ukdyn=getattr(run, key),
                        all_samples=rms_all_samples(run.result.q[:, i], run.reference[ref]),
                        paper=PAPER_RMS[name][key],
                        rounded=None if rr is None else getattr(rr, key),
                    )
                )
        return out


@refuses_text()
def run_paper_study(
    *,
    dt: float = PAPER_DT,
    t_final: float = PAPER_T_FINAL,
    rounded: bool = True,
    tracking: UnicycleTracking | None = None,
    progress: Callable[[str, bool], Callable[[int, int], None] | None] | None = None,
    workers: int | None = None,
) -> PaperStudy:
    """The numerical study of Section 3.6: the ellipse and the eight under the law of Eq. (88).

    Each plan (Eqs. (96)–(99)) is run from its exact initial state and, with
    ``rounded``, again from the rounded initial conditions printed in Tables
    2–3 (they violate pure rolling slightly; the law has no feedback, so the
    error they start with is never corrected).  The runs go to forked workers
    (:func:`run_trackings`).

    Parameters
    ----------
    dt, t_final : float
        Δt and T of Eq. (93) (s); T must be a multiple of Δt.  The paper's
        Tables 4–5 are for 5e-3 s and 5 s.
    rounded : bool
        Also run from the rounded initial conditions of Tables 2–3.
    tracking : UnicycleTracking, optional
        A prebuilt law (default: Table 1's, derived here).
    progress : callable ``(label, parallel) -> callback or None``, optional
        Called once per run with the run's label and whether the runs share
        the terminal from parallel workers; the ``(done, total)`` callback it
        returns (or None) reports that run's progress.
    workers : int, optional
        Processes, as in :func:`run_trackings`.

    Returns
    -------
    PaperStudy

    Raises
    ------
    ArgumentError
        If T is not a positive multiple of Δt.
    """
    time_grid(t_final, dt)  # before the derivation
    plans = paper_plans()
    parallel = resolve_workers(workers, len(plans) * (2 if rounded else 1)) > 1

    def report(label: str) -> Callable[[int, int], None] | None:
        return progress(label, parallel) if progress is not None else None

    jobs = []
    for name, plan in plans.items():
        jobs.append(TrackingJob(name=name, plan=plan, progress=report(name)))
        if rounded:
            q0, qd0 = rounded_initial_state(name)  # off the plan on purpose (Tables 2-3 are rounded)
            jobs.append(
                TrackingJob(
                    name=f"{name}{_ROUNDED}",
                    plan=plan,
                    q0=q0,
                    qd0=qd0,
                    check_initial=False,
                    warn_off_plan=False,
                    progress=report(f"{name} (rounded)"),
                )
            )
    done = run_trackings(jobs, tracking=tracking, dt=dt, t_final=t_final, workers=workers)
    return PaperStudy(
        runs={n: r for n, r in done.items() if not n.endswith(_ROUNDED)},
        rounded={n.removesuffix(_ROUNDED): r for n, r in done.items() if n.endswith(_ROUNDED)},
        dt=dt,
        t_final=t_final,
    )


_ROUNDED = "-rounded-ics"
