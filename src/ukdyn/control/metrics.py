"""Tracking errors and effort of one run against its plan: :class:`TrackingMetrics`.

Generic over the time-history results (:class:`ukdyn.control.Rollout`,
:class:`ukdyn.SimulationResult`, :class:`ukdyn.fast.FastResult`): each has ``t``, ``z`` = [q; q'],
``u`` and a :class:`~ukdyn.status.Status`.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from ..planning import Plan
from ..results import TimeHistory
from ..status import Status
from ..validation import refuses_text

__all__ = ["SETTLING_ERROR", "TrackingMetrics", "tracking_metrics"]

SETTLING_ERROR = 0.01
"""Settling band (m): the settling time is the last time ||p − r|| is outside it."""


@dataclass(frozen=True)
class TrackingMetrics:
    """Tracking errors and effort of one run (:func:`tracking_metrics`).

    Failed or diverged runs have inf errors, ``effort`` and ``settling_time``.

    Attributes
    ----------
    x_rms, y_rms : float
        RMS deviations of Eq. (100) (n = 1..N), m.
    pos_rms : float
        RMS of ||p − r|| over the window, m.
    final_error : float
        ||p − r|| at T, m.
    max_heading_error : float
        max |θ − φ|, rad.
    peak_torque : float
        max |u| demanded by the controller, N m.
    saturated_fraction : float
        Fraction of steps with a saturated input.
    failed : bool
        The run failed or diverged (``status`` is not SUCCESS).
    max_error : float
        max ||p − r|| as measured (also for a diverged run), m.
    diverged : bool
        ``max_error`` above ``divergence_error``, or the run stopped as diverged
        (:attr:`Status.diverged`).
    effort : float
        ∫‖u‖² dt of the applied inputs, held over each step (N² m² s).
    peak_applied_torque : float
        max |u| applied, N m.
    saturation_time : float
        Time with a saturated input, s.
    settling_time : float
        s after t0: the last time ||p − r|| > ``settling_error`` (0 if never, inf if it ends outside).
    status : Status
        The run's own status when it failed; else ``DIVERGED`` for a run past ``divergence_error``,
        ``NON_FINITE`` for non-finite errors, ``SUCCESS`` otherwise.
    """

    x_rms: float
    y_rms: float
    pos_rms: float
    final_error: float
    max_heading_error: float
    peak_torque: float
    saturated_fraction: float
    failed: bool
    max_error: float
    diverged: bool
    effort: float
    peak_applied_torque: float
    saturation_time: float
    settling_time: float
    status: Status = Status.SUCCESS

    def as_dict(self) -> dict[str, float]:
        """The metrics as floats for CSV/JSON writers (``failed``, ``diverged`` as 1.0/0.0; no ``status``),
        keyed and ordered as the columns of the robustness study's ``results.csv``."""
        return {f.name: float(getattr(self, f.name)) for f in fields(self) if f.name != "status"}

    @classmethod
    def from_dict(cls, values: dict[str, float], *, status: Status | int = Status.SUCCESS) -> TrackingMetrics:
        """The inverse of :meth:`as_dict` (the status is not in the dict: pass it).

        Parameters
        ----------
        values : dict of str to float
            Every metric of :meth:`as_dict`, no other key.
        status : Status or int
            The status to attach.
        """
        names = [f.name for f in fields(cls) if f.name != "status"]
        extra, missing = sorted(set(values) - set(names)), sorted(set(names) - set(values))
        if extra or missing:
            from ..errors import ArgumentError

            raise ArgumentError(f"tracking metrics: unknown keys {extra}, missing keys {missing}")
        kw = {k: (bool(values[k]) if k in ("failed", "diverged") else float(values[k])) for k in names}
        return cls(**kw, status=Status(status))  # type: ignore[arg-type]


@refuses_text()
def tracking_metrics(
    plan: Plan,
    ro: TimeHistory,
    *,
    window: tuple[float, float] | None = None,
    divergence_error: float | None = None,
    settling_error: float = SETTLING_ERROR,
) -> TrackingMetrics:
    """Tracking errors and effort of a rollout (or a :class:`ukdyn.SimulationResult`) against the plan.

    Parameters
    ----------
    plan : Plan
    ro : Rollout or SimulationResult
        Any time-history result with ``t``, ``z`` = [q; q'] (x, y, θ first), ``u`` and ``status``.
    window : (float, float), optional
        Time window of ``pos_rms`` (default the whole run).
    divergence_error : float, optional
        A run whose position error exceeds this (m) counts as diverged
        (e.g. :data:`ukdyn.control.DIVERGENCE_ERROR`); default: no threshold.
    settling_error : float
        Settling band (m) of ``settling_time``.

    Returns
    -------
    TrackingMetrics
        ``as_dict()`` gives the floats of the study's CSV and JSON files.
    """
    z = ro.z  # type: ignore[attr-defined]  # every time-history result has z = [q, q']
    u_dem = getattr(ro, "u_demand", None)
    u = getattr(ro, "u", None)
    if u_dem is None:
        u_dem = u if u is not None else np.zeros((ro.t.size, 0))
    u_app = u if u is not None else np.zeros((ro.t.size, 0))
    sat = getattr(ro, "saturated", np.zeros(ro.t.size, dtype=bool))
    run_status = Status(ro.status)
    ev = plan.evaluate(ro.t)
    ex = z[:, 0] - ev["xi"]
    ey = z[:, 1] - ev["eta"]
    eth = np.angle(np.exp(1j * (z[:, 2] - ev["phi"])))
    e = np.hypot(ex, ey)
    max_err = float(np.nanmax(e)) if np.any(np.isfinite(e)) else float("inf")
    diverged = run_status.diverged or (divergence_error is not None and not max_err <= divergence_error)
    finite = bool(np.all(np.isfinite(e)))
    failed = not run_status.success or not finite or diverged
    if not run_status.success:
        status = run_status
    else:
        status = Status.DIVERGED if diverged else (Status.SUCCESS if finite else Status.NON_FINITE)
    if window is None:
        mask = np.ones_like(ro.t, dtype=bool)
    else:
        mask = (ro.t >= window[0] - 1e-12) & (ro.t <= window[1] + 1e-12)
    inf = float("inf")
    h = np.diff(ro.t)
    if failed:
        effort, settling = inf, inf
    else:
        effort = float(np.sum(np.sum(u_app[:-1] ** 2, axis=1) * h)) if u_app.size else 0.0
        out = np.nonzero(e > settling_error)[0]
        settling = 0.0 if out.size == 0 else (inf if out[-1] == e.size - 1 else float(ro.t[out[-1] + 1] - ro.t[0]))
    return TrackingMetrics(
        x_rms=inf if failed else float(np.sqrt(np.mean(ex[1:] ** 2))),
        y_rms=inf if failed else float(np.sqrt(np.mean(ey[1:] ** 2))),
        pos_rms=inf if failed else float(np.sqrt(np.mean(e[mask] ** 2))),
        final_error=inf if failed else float(e[-1]),
        max_heading_error=inf if failed else float(np.max(np.abs(eth))),
        peak_torque=float(np.nanmax(np.abs(u_dem))) if np.any(np.isfinite(u_dem)) else inf,
        saturated_fraction=float(np.mean(sat)),
        failed=bool(failed),
        max_error=max_err,
        diverged=bool(diverged),
        effort=effort,
        peak_applied_torque=float(np.nanmax(np.abs(u_app))) if np.any(np.isfinite(u_app)) else inf,
        saturation_time=float(np.sum(sat[:-1] * h)) if sat.size > 1 else 0.0,
        settling_time=settling,
        status=status,
    )
