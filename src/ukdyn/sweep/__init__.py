"""Sweeps that outgrow one machine: scenario files, Dask, streamed and resumable results.

* :mod:`~ukdyn.sweep.schema` — the TOML scenario and its validation;
* :mod:`~ukdyn.sweep.layout` — cases, chunks and per-case seeds;
* :mod:`~ukdyn.sweep.models` — model and trajectories of a scenario;
* :mod:`~ukdyn.sweep.engines` — one chunk on a worker (batch kernels or Python rollouts);
* :mod:`~ukdyn.sweep.backends` — in-process and Dask execution;
* :mod:`~ukdyn.sweep.storage` — Parquet chunks, manifest, resume;
* :mod:`~ukdyn.sweep.progress`, :mod:`~ukdyn.sweep.report` — progress and the summary.

Install the optional pieces with ``pip install 'ukdyn[sweep]'`` (dask.distributed, pyarrow).
"""

from .report import write_report
from .runner import SweepError, SweepOutcome, run_sweep, validate
from .schema import (
    Scenario,
    ScenarioError,
    builtin_scenario_path,
    builtin_scenarios,
    load_scenario,
    parse_scenario,
)
from .storage import read_results

__all__ = [
    "Scenario",
    "ScenarioError",
    "SweepError",
    "SweepOutcome",
    "builtin_scenario_path",
    "builtin_scenarios",
    "load_scenario",
    "parse_scenario",
    "read_results",
    "run_sweep",
    "validate",
    "write_report",
]
