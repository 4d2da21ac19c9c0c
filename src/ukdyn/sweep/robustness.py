"""``ukdyn robustness`` as one built-in scenario, run through the sweep runner.

:func:`robustness_scenario` turns the options of
:func:`ukdyn.control.robustness_study` into a robustness scenario (the
``robustness`` built-in with those options); :func:`run_robustness` runs it
with :func:`~ukdyn.sweep.run_sweep` (in this process or forked workers by
default, a Dask cluster with ``scheduler=``), rebuilds the
:class:`~ukdyn.control.StudyResult` from the stored chunks
(:func:`study_result`) and writes ``results.csv``, ``summary.json`` and the
figures with :func:`~ukdyn.control.write_study`.  Every case draws from
``default_rng([seed, j, i])`` as the study does, so the numbers are the same
for the same seed.

The chunks stream to ``<out>.sweep`` while the study runs; an interrupted run
restarted with the same options resumes there, and the directory is removed
once ``out`` is written.
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import cast

import numpy as np

from ..control.closed_loop import DIVERGENCE_ERROR, Disturbances
from ..errors import ArgumentError
from .schema import Scenario, parse_scenario, scenario_text

__all__ = ["robustness_scenario", "run_robustness", "study_result"]

_UNSUPPORTED = ("position_bias", "heading_bias", "divergence_torque")


def _disturbance_table(d: Disturbances) -> dict:
    """``[disturbances]`` of a :class:`Disturbances` (keys that differ from the defaults only, where optional)."""
    default = Disturbances()
    for k in _UNSUPPORTED:
        if getattr(d, k) != getattr(default, k):
            raise ArgumentError(
                f"disturbances.{k} is not a key of robustness scenarios; run ukdyn.control.robustness_study for it"
            )
    out: dict = {
        "parameter_scale": {k: float(v) for k, v in d.parameter_scale.items()},
        "lateral": float(d.lateral),
        "longitudinal": float(d.longitudinal),
        "heading": float(d.heading),
        "position_noise": float(d.position_noise),
        "heading_noise": float(d.heading_noise),
        "measure_every": int(d.measure_every),
    }
    if len(d.process_noise):
        out["process_noise"] = [float(x) for x in d.process_noise]
    if d.torque_limit is not None:
        out["torque_limit"] = float(d.torque_limit)
    if d.delay_steps:
        out["delay_steps"] = int(d.delay_steps)
    if any(d.external_force):
        out["external_force"] = [float(x) for x in d.external_force]
    if d.force_arm:
        out["force_arm"] = float(d.force_arm)
    if d.divergence_error != DIVERGENCE_ERROR:
        out["divergence_error"] = float(d.divergence_error)
    return out


def robustness_scenario(
    *,
    trajectories: Sequence = ("ellipse", "eight"),
    runs: int = 10,
    seed: int = 0,
    disturbances: Disturbances | None = None,
    controllers: Sequence[str] = ("paper", "regular", "lqr"),
    t_final: float = 5.0,
    dt: float = 5e-3,
    window: tuple[float, float] | None = None,
    omega: float | tuple[float, float] = 40.0,
    zeta: float | tuple[float, float] = 1.0,
    kappa: float = 8.0,
    accel_std: float = 20.0,
    max_heading_correction: float | None = None,
    histories: bool = True,
    chunk_size: int | None = None,
    engine: str = "auto",
    parameters: Mapping[str, float] | None = None,
) -> Scenario:
    """The robustness scenario of these study options (validated in full).

    Parameters
    ----------
    trajectories : sequence of str or mapping
        Built-in names (``"ellipse"``, ``"eight"``, Eqs. (96)–(99)) or
        ``[[trajectory]]`` tables ``{"name", "xi", "eta", "time_law", "heading"}``
        (expression texts, read by the restricted parser).
    runs : int
        Monte-Carlo runs per trajectory.
    seed : int
    disturbances : Disturbances, optional
        Default :data:`~ukdyn.robots.unicycle_robustness.COMBINED`.
    controllers : sequence of str
    t_final, dt : float
        Final time and step (s).
    window : (float, float), optional
        Window of ``pos_rms``; default the last 60 % of the run.
    omega, zeta, kappa, accel_std, max_heading_correction
        Gains, as :func:`ukdyn.control.robustness_study`.
    histories : bool
        Store every rollout's position-error history and run 0's path (for
        the study's figures).
    chunk_size : int, optional
        Cases per chunk (default: chosen from the study size).
    engine : {"auto", "fast", "python"}
        Where each case's closed loop runs: the compiled study loop
        (:mod:`ukdyn.fast.study`), the Python rollouts, or ``"auto"`` (as
        :func:`ukdyn.control.robustness_study`).  Written to the scenario only
        when it is not ``"auto"``.
    parameters : mapping, optional
        The robot's nominal parameters, some of ``L, R, m, I_zz, sigma, H``
        (``[model] parameters``; default Table 1), as
        :func:`ukdyn.control.robustness_study`.

    Returns
    -------
    Scenario

    Raises
    ------
    ScenarioError
        Every problem of the options, by scenario key.
    """
    from ..robots.unicycle_robustness import COMBINED, METRICS

    dist = COMBINED if disturbances is None else disturbances
    if not isinstance(dist, Disturbances):
        raise ArgumentError(f"disturbances must be a ukdyn.control.Disturbances, got {type(dist).__name__}")
    if isinstance(trajectories, str) or isinstance(controllers, str):
        raise ArgumentError("trajectories and controllers must be sequences, e.g. ('ellipse',), not a single string")
    trs = []
    for tr in trajectories:
        if isinstance(tr, str):
            trs.append({"builtin": tr})
        elif isinstance(tr, Mapping):
            trs.append(dict(tr))
        else:
            raise ArgumentError(f"a trajectory is a built-in name or a [[trajectory]] table, got {type(tr).__name__}")
    t0s = {float(tr.get("t0", 0.0)) for tr in trs}
    if window is None:
        if len(t0s) != 1:
            raise ArgumentError("trajectories with different t0 need an explicit window=(start, end)")
        t0 = t0s.pop()
        window = (t0 + 0.4 * t_final, t0 + t_final)

    def gain(v):
        return [float(x) for x in v] if isinstance(v, (tuple, list)) else float(v)

    study: dict = {
        "kind": "robustness",
        "name": "robustness",
        "runs": runs,
        "seed": seed,
        "dt": float(dt),
        "t_final": float(t_final),
        "window": [float(window[0]), float(window[1])],
        "include_ideal": True,
        "metrics": list(METRICS),
        "histories": bool(histories),
    }
    if chunk_size is not None:
        study["chunk_size"] = chunk_size
    if engine != "auto":  # the default keeps the scenario (and its fingerprint) as before
        study["engine"] = engine
    ctrl: dict = {
        "names": list(controllers),
        "omega": gain(omega),
        "zeta": gain(zeta),
        "kappa": float(kappa),
        "accel_std": float(accel_std),
    }
    if max_heading_correction is not None:
        ctrl["max_heading_correction"] = float(max_heading_correction)
    data = {
        "study": study,
        "model": {"robot": "unicycle", **({"parameters": {k: float(v) for k, v in parameters.items()}} if parameters else {})},
        "trajectory": trs,
        "controller": ctrl,
        "disturbances": _disturbance_table(dist),
    }
    return parse_scenario(scenario_text(data), source="ukdyn robustness options")


def study_result(sweep_dir: str | os.PathLike):
    """The :class:`~ukdyn.control.StudyResult` of a finished robustness sweep stored with ``histories``.

    Parameters
    ----------
    sweep_dir : str or os.PathLike
        Output directory of :func:`~ukdyn.sweep.run_sweep` of a robustness scenario.

    Returns
    -------
    StudyResult
        Rows in the order of :func:`~ukdyn.control.robustness_study` (case by
        case, controller by controller), the error histories and run 0's paths.
    """
    from ..robots.unicycle_robustness import METRICS, StudyResult, study_references, study_settings
    from .engines import get_job
    from .storage import list_column, read_results

    table, man = read_results(sweep_dir)
    if man.get("kind") != "robustness" or not man.get("complete"):
        raise ArgumentError(f"{sweep_dir} holds no finished robustness sweep")
    if "error_history" not in table.column_names:
        raise ArgumentError(f"{sweep_dir} was run without [study] histories = true; the study's figures need them")
    sc = parse_scenario(Path(sweep_dir, "scenario.toml").read_text(encoding="utf-8"), source=str(sweep_dir), full=False)
    ctx = get_job(sc.data, sc.fingerprint).ctx
    cols = {k: table.column(k).to_pylist() for k in ("trajectory", "controller", "case", *METRICS)}
    err = list_column(table, "error_history")
    px, py = list_column(table, "path_x"), list_column(table, "path_y")
    rows: list[dict] = []
    errors: dict = {}
    paths: dict = {}
    times: dict = {}
    for r in range(table.num_rows):
        tr, c, i = cols["trajectory"][r], cols["controller"][r], cols["case"][r]
        rows.append({"trajectory": tr, "controller": c, "case": "ideal" if i < 0 else i, **{m: cols[m][r] for m in METRICS}})
        if i >= 0:
            errors.setdefault((tr, c), []).append(err[r])
            if i == 0:
                paths[(tr, c)] = np.column_stack([px[r], py[r]])
    t_grid = None
    for su in ctx.setups:  # the rollouts' grid t0 + Δt k (ukdyn.control.rollout)
        times[su.name] = float(su.plan.t0) + float(ctx.dt) * np.arange(su.N + 1)
        t_grid = times[su.name]
    runs = int(sc.data["study"]["runs"])
    return StudyResult(
        rows=rows,
        t=cast(np.ndarray, t_grid),
        errors={k: np.array(v) for k, v in errors.items()},
        paths=paths,
        references=study_references(ctx),
        settings=study_settings(ctx, runs),
        times=times,
    )


def run_robustness(
    scenario: Scenario,
    out: str | os.PathLike,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    progress: bool = True,
    figures: bool = True,
    overwrite: bool = False,
):
    """Run a robustness scenario through the sweep runner and write the study's files to ``out``.

    Parameters
    ----------
    scenario : Scenario
        From :func:`robustness_scenario` (``histories`` on).
    out : str or os.PathLike
        Output directory of ``results.csv``, ``summary.json`` and the figures.
    workers : int, optional
        Processes forked for the rollouts (default 1); with ``scheduler``, unused.
    scheduler : str, optional
        Address of a Dask scheduler to run the chunks on.
    progress, figures, overwrite : bool
        Progress on stderr; draw the figures; replace an earlier ``out``.

    Returns
    -------
    (StudyResult, Path)
        The study and the directory written.
    """
    from ..io import check_output_dir
    from ..robots.unicycle_robustness import write_study
    from .runner import run_sweep

    out = check_output_dir(out, overwrite=overwrite)
    staging = out.with_name(out.name + ".sweep")
    if not scheduler:  # this process builds the study first (the workers inherit it): compile its kernels in parallel
        from .engines import RobustnessJob, get_job

        job = get_job(scenario.data, scenario.fingerprint)
        if isinstance(job, RobustnessJob):
            job.precompile(workers)
    run_sweep(
        scenario,
        staging,
        backend="dask" if scheduler else "local",
        scheduler=scheduler,
        workers=None if scheduler else workers,
        overwrite=True,
        progress=progress,
        figures=False,
    )
    res = study_result(staging)
    written = write_study(res, out, figures=figures, overwrite=overwrite)
    shutil.rmtree(staging)
    return res, written
