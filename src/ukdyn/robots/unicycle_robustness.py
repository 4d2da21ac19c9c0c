"""Monte-Carlo robustness study: the paper's law vs the regular stabilized law.

Every controller sees the same perturbed cases: for run i of trajectory j the
random numbers (sensor noise, process force) come from
``numpy.random.default_rng([seed, j, i])`` and are drawn before any rollout,
so the study is reproducible from the seed.  The rollout function is a
parameter (``rollout_fn``) so that a compiled rollout can be plugged in.
"""

from __future__ import annotations

import math
import os
import warnings
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping, NamedTuple, Sequence, cast

import numpy as np

from ..io import atomic_output_dir, write_json, write_rows_csv
from ..parallel import fork_map, resolve_workers
from ..planning import Plan, paper_eight, paper_ellipse
from ..control.closed_loop import (
    Disturbances,
    make_ekf,
    perturbed_initial_state,
    rollout,
    tracking_metrics,
)
from ..control.linear import LQRTracking
from ..control.plant import FastLaw, ParametricPlant
from ..control.sampled import SampledFeedback
from ..errors import ArgumentError, UnrealizableTrajectoryWarning
from ..validation import refuses_text
from .unicycle import TABLE1, unicycle
from .unicycle_laws import paper_law, regular_law, travel_direction

__all__ = [
    "StudyResult",
    "StudySetup",
    "StudyContext",
    "CaseRun",
    "build_study_context",
    "run_case",
    "study_settings",
    "study_references",
    "robustness_study",
    "write_study",
    "make_controller",
    "planned_torque",
    "default_plant",
    "law_parameters",
    "TRAJECTORIES",
    "CONTROLLERS",
    "BASELINES",
    "ALL_CONTROLLERS",
    "COMBINED",
    "LQR_Q",
    "LQR_R",
    "REGULAR_GAINS",
    "METRICS",
    "BOUNDED_LATERAL_RATE",
    "NOISY_REGULAR_GAINS",
    "NOISY_LQR_Q",
    "NOISY_LQR_R",
    "NOISY_MAX_UNCERTAINTY",
    "SLOW_PLAN_GAINS",
]

TRAJECTORIES: dict[str, Callable[[], Plan]] = {"ellipse": paper_ellipse, "eight": paper_eight}
CONTROLLERS = ("paper", "regular", "lqr")
BASELINES = ("kanayama", "dfl")
"""Classic laws of :mod:`ukdyn.control.baselines`: Kanayama et al. (1990) and De Luca–Oriolo–Vendittelli
(2000) dynamic feedback linearization, both with a computed-torque inner loop."""
ALL_CONTROLLERS = (
    "paper",
    "paper-stabilized",
    "regular",
    "regular-continuous",
    "lqr",
    "regular-bounded",
    "lqr-bounded",
    "kanayama",
    "dfl",
)
"""``regular``: feedforward along the plan plus the regular law's correction sampled
once per step (:class:`~ukdyn.control.SampledFeedback`); ``regular-continuous``:
the same law evaluated at every RK stage; ``lqr``: the same feedforward plus a
discrete LQR on the linearization about the plan (ZOH, period Δt, weights
:data:`LQR_Q`, :data:`LQR_R`), sampled once per step.  Under a declared torque
limit both scale their correction to the authority left (no clipping, no wind-up)
and under a declared delay they predict the state (:class:`SampledFeedback`).
``regular-bounded`` / ``lqr-bounded``: the same with the correction's force and
moment capped (:data:`~ukdyn.control.saturation.UNICYCLE_CORRECTION_CAPS`) whatever
the limit: bounded torque demands for large offsets; ``lqr-bounded`` also sees its
lateral error clipped so that the heading correction it implies stays within
:data:`~ukdyn.control.saturation.LQR_HEADING_CORRECTION`
(:class:`~ukdyn.control.saturation.LateralErrorBound`, no wind-up of the heading loop).  On slow plans
``regular-bounded`` uses :data:`SLOW_PLAN_GAINS`; under declared pose noise ``regular-bounded`` and
``lqr-bounded`` use :data:`NOISY_REGULAR_GAINS` and :data:`NOISY_LQR_Q` / :data:`NOISY_LQR_R`, unless a model error above
:data:`NOISY_MAX_UNCERTAINTY` is declared too.  ``kanayama``, ``dfl``:
:data:`BASELINES`."""
COMBINED = Disturbances(
    parameter_scale={"m": 1.1, "I_zz": 1.1}, lateral=0.05, heading=0.05, position_noise=1e-3, heading_noise=1e-3
)
"""The combined perturbation of the robustness study: m and I_zz +10 %, 5 cm lateral and 0.05 rad
heading offset, pose noise 1 mm / 1 mrad every step through the EKF."""

MAX_RUNS = 10_000
"""Upper bound of ``runs`` of :func:`robustness_study`: every run's error history is kept in
memory (~50 kB per run); :mod:`ukdyn.sweep` streams larger studies to disk."""

METRICS = (
    "x_rms",
    "y_rms",
    "pos_rms",
    "final_error",
    "max_heading_error",
    "peak_torque",
    "saturated_fraction",
    "failed",
    "max_error",
    "diverged",
    "effort",
    "peak_applied_torque",
    "saturation_time",
    "settling_time",
)
METRIC_UNITS = {
    "x_rms": "m",
    "y_rms": "m",
    "pos_rms": "m",
    "final_error": "m",
    "max_heading_error": "rad",
    "peak_torque": "N m",
    "saturated_fraction": "-",
    "failed": "-",
    "max_error": "m",
    "diverged": "-",
    "effort": "N² m² s",
    "peak_applied_torque": "N m",
    "saturation_time": "s",
    "settling_time": "s",
}
"""Units of the metrics (the ``results.csv`` header reads ``name [unit]``)."""
REGULAR_GAINS: dict[str, float] = {"omega": 40.0, "zeta": 1.0, "kappa": 8.0}
"""Defaults of the regular law in the study: ω (rad/s), ζ, κ (1/m)."""


@dataclass(frozen=True, eq=False)
class StudyResult:
    """Rows of the study and the error histories for the figures.

    Attributes
    ----------
    rows : list of dict
        One per (trajectory, controller, case); case is ``"ideal"`` or the run index.
    t : ndarray, shape (N+1,)
    errors : dict of (trajectory, controller) to ndarray, shape (runs, N+1)
        Position error ||p − r|| of every Monte-Carlo run.
    paths : dict of (trajectory, controller) to ndarray, shape (N+1, 2)
        Path of run 0.
    references : dict of trajectory to ndarray, shape (N+1, 2)
        Planned path (m) of each trajectory.
    settings : dict
        The study's options, as written to ``summary.json``.
    times : dict of trajectory to ndarray
        Time grid (s) of each trajectory's runs (their durations may differ).
    """

    rows: list[dict]
    t: np.ndarray
    errors: dict
    paths: dict
    references: dict
    settings: dict = field(default_factory=dict)
    times: dict = field(default_factory=dict)
    """Time grid of each trajectory, shape (N_j+1,) (trajectories may have their own T)."""

    def summary(self) -> dict:
        """Median and worst of every metric over the Monte-Carlo runs, plus the ideal case."""
        out: dict = {}
        for r in self.rows:
            key = f"{r['trajectory']}/{r['controller']}"
            d = out.setdefault(key, {"ideal": {}, "runs": 0, "median": {}, "worst": {}})
            if r["case"] == "ideal":
                d["ideal"] = {m: r[m] for m in METRICS if m in r}
        for key, d in out.items():
            traj, ctrl = key.rsplit("/", 1)
            mc = [r for r in self.rows if r["trajectory"] == traj and r["controller"] == ctrl and r["case"] != "ideal"]
            d["runs"] = len(mc)
            for m in METRICS:
                if not mc or m not in mc[0]:
                    continue
                vals = np.array([r[m] for r in mc], dtype=float)
                if vals.size:
                    d["median"][m] = float(np.median(vals))
                    d["worst"][m] = float(np.max(vals))
        return out


LQR_Q = np.diag([2e5, 2e5, 1e3, 10.0, 10.0, 1.0])
"""State weight of the ``lqr`` controller (x, y, θ, ẋ, ẏ, θ̇; projected on the rolling manifold)."""
LQR_R = np.eye(2)
"""Input weight of the ``lqr`` controller (wheel torques)."""

BOUNDED_LATERAL_RATE = 8.0
"""Lateral decay rate |v| κ (1/s) that the ``-bounded`` designs keep on slow plans: κ = max(κ, rate / v̄)."""

NOISY_REGULAR_GAINS: dict[str, float] = {"omega": 10.0, "kappa": 3.0, "kappa_rate": 3.0, "max_speed": 5.0}
"""Lower-bandwidth gains of ``regular-bounded`` under declared pose noise: ω (rad/s), κ (1/m) and the
lateral rate (1/s) are capped at these values (the high-gain defaults follow the estimate's noise), on
plans whose median speed is at most ``max_speed`` (m/s); faster plans keep the defaults (on an eight
at ~18 m/s, ω = 10 rad/s tracks worse under 5 mm noise than ω = 40 rad/s)."""

NOISY_LQR_Q: tuple[tuple[float, np.ndarray], ...] = (
    (5.0, LQR_Q / 3e5),
    (math.inf, np.diag([150.0, 150.0, 1.0, 0.1, 0.1, 0.6])),
)
"""State weights of ``lqr-bounded`` under declared pose noise, by speed band: pairs (v_max, Q), the
first whose v_max (m/s) is at least the plan's median planned speed is used (with the input weight of
:data:`NOISY_LQR_R` for the same band).  Up to 5 m/s: :data:`LQR_Q` / 3·10⁵, the gain of R = 3·10⁵ ·
:data:`LQR_R` (the position loop's bandwidth scales as (Q/R)^(1/4), ≈ 23× lower) but better conditioned
(with R scaled instead, the Schur reordering of the discrete Riccati solve fails on a 0.1 m/s plan).
Faster plans: ≈ 10³× lower position and heading weights, low velocity weights and a yaw-rate weight
of 0.6 (the ~18 m/s eight under 5 mm noise, 8 runs, R = :data:`LQR_R`: the earlier diag(200, 200, 1, 1,
1, 0.1) 2.96 mm, diag(200, 200, 1, 1, 1, 1) 2.79 mm, diag(200, 200, 1, 1, 1, 3) 3.10 mm, this Q 2.74 mm)."""

NOISY_LQR_R: tuple[tuple[float, np.ndarray], ...] = (
    (5.0, LQR_R),
    (math.inf, np.array([[1.0, 0.95], [0.95, 1.0]])),
)
"""Input weights of ``lqr-bounded`` under declared pose noise, by the speed bands of :data:`NOISY_LQR_Q`.
On faster plans the common mode of the wheel torques (the forward force) weighs 1.95 and the
differential mode (the yaw moment) 0.05: a 39× lower along-track bandwidth, which passes less pose
noise to the forward force while the heading loop keeps correcting the cross-track error (the
Kanayama baseline's K_x = 10 s⁻¹ is low in the same way).  On the ~18 m/s eight under 5 mm noise: 2.74 →
2.59 mm over 8 runs (Kanayama 2.73 mm) and 2.90 mm over 16 others (Kanayama 2.90 mm).  On the slow band
the same split is worse (5-turn spiral: 1.18 → 1.86 mm), so it keeps :data:`LQR_R`."""

NOISY_MAX_UNCERTAINTY = 0.02
"""Largest declared relative model uncertainty (``model_uncertainty`` of :func:`make_controller`) under
which the ``-bounded`` designs switch to their low-bandwidth noisy gains (:data:`NOISY_REGULAR_GAINS`,
:data:`NOISY_LQR_Q`).  They have no integral action: a lower bandwidth passes less pose noise to the
wheels but rejects a model error less.  With 5 mm noise and an exact model the noisy ``lqr-bounded``
tracks the spiral to 1.1 mm against 3.6 mm with the default Q; with m and I_zz 10 % off and 1 mm noise
(the combined perturbation) it tracks the ellipse to 14.7 mm against 0.81 mm (medians of 20 runs; the
spiral: means of 8)."""

SLOW_PLAN_GAINS: dict[str, float] = {
    "max_speed": 0.5,
    "tangent_blend": 0.0,
    "max_heading_correction": 1.3,
    "kappa_rate": 20.0,
    "yaw_cap": 6.0,
}
"""``regular-bounded`` on slow plans (median planned speed at most ``max_speed``, m/s): the tangential
error is measured along the reference tangent (``tangent_blend`` λ = 0 of :func:`regular_law`), the
heading correction is bounded by ``max_heading_correction`` c (rad, when none is given) and the lateral
rate is at least ``kappa_rate`` (1/s).  With the robot's tangent (λ = 1) the robot must run ahead of the
reference by e_n tan γ to correct a lateral error e_n, which caps the correction at ≈ v/(2√2) whatever
κ (a 20 cm offset at 0.1 m/s settles at 1.34 s, 2.7 cm off at 2 s with the earlier 60 N force cap);
along the reference tangent it drives at v / cos γ and
corrects at up to v tan c (0.36 m/s for c = 1.3 rad at 0.1 m/s).  c stays below π/2 with a margin for
the heading transient (the first two rows of A_t are singular at |θ − φ| = π/2 for λ = 0).  The yaw-moment
cap of the correction is ``yaw_cap`` (N m, when no ``correction_caps`` are given; the force cap stays
UNICYCLE_CORRECTION_CAPS's): after a 20 cm / 0.3 rad start on the 0.1 m/s circle (benchmarks/
closed_loop_generalization.py) it settles in 0.735 s with 0.81 N m, against 0.93 s with 1.0 N m at the
default 10 N m (yaw caps 5 / 7 / 8 N m: 0.86 / 0.71 / 0.85 s)."""

_PLANT: list = []


def _mismatch(d: Disturbances) -> float:
    """Largest relative error |scale - 1| of the plant's parameters (0 for an exact model)."""
    return max((abs(float(v) - 1.0) for v in d.parameter_scale.values()), default=0.0)


def _typical_speed(plan: Plan, t_final: float) -> float:
    """Median planned speed ||ṙ|| (m/s) over [t0, t_final]."""
    ev = plan.evaluate(np.linspace(plan.t0, max(t_final, plan.t0 + 1e-3), 201))
    return max(float(np.median(np.hypot(ev["xi_d"], ev["eta_d"]))), 1e-6)


_PLANTS: dict[tuple, ParametricPlant] = {}


def _full_parameters(parameters: Mapping[str, float] | None) -> dict[str, float] | None:
    """Table 1 with ``parameters`` replacing some values (None: Table 1 itself), names checked."""
    if parameters is None:
        return None
    if not isinstance(parameters, Mapping):
        raise ArgumentError(f"parameters must be a mapping NAME -> value of {sorted(TABLE1)}, got {type(parameters).__name__}")
    unknown = sorted(set(parameters) - set(TABLE1))
    if unknown:
        raise ArgumentError(f"unknown unicycle parameter(s) {unknown}; the parameters are {sorted(TABLE1)} (Table 1)")
    bad = {k: v for k, v in parameters.items() if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v)}
    if bad:
        raise ArgumentError(f"unicycle parameters must be finite numbers, got {bad}")
    full = {**TABLE1, **{k: float(v) for k, v in parameters.items()}}
    return None if full == TABLE1 else full


@refuses_text(keyed=("parameters",))
def default_plant(parameters: Mapping[str, float] | None = None) -> ParametricPlant:
    """The unicycle with the rolling constraint eliminated (Sect. 3.3), built once per parameter set.

    Parameters
    ----------
    parameters : mapping, optional
        Nominal values of some of ``L, R, m, I_zz, sigma, H`` (the others from
        Table 1, :data:`~ukdyn.robots.unicycle.TABLE1`); default Table 1.
    """
    full = _full_parameters(parameters)
    if full is None:
        if not _PLANT:
            _PLANT.append(ParametricPlant(unicycle().eliminate_constraints(on_manifold=True)))
        return _PLANT[0]
    key = tuple(sorted(full.items()))
    if key not in _PLANTS:
        _PLANTS[key] = ParametricPlant(unicycle(full).eliminate_constraints(on_manifold=True))
    return _PLANTS[key]


def law_parameters(plant: ParametricPlant) -> dict[str, float] | None:
    """The ``parameters`` of :func:`regular_law` / :func:`paper_law` for the plant's nominal model (None: Table 1).

    Parameters
    ----------
    plant : ParametricPlant
        A unicycle model (:func:`default_plant`).
    """
    if plant is default_plant():
        return None
    nominal = dict(zip(plant.parameter_names, (float(v) for v in plant.nominal)))
    unknown = sorted(set(nominal) - set(TABLE1))
    if unknown:
        raise ArgumentError(f"the controllers of this study are built for the unicycle; the plant has parameters {unknown}")
    return _full_parameters(nominal)


@refuses_text(text=("name",), keyed=("slow_plan_gains",))
def make_controller(
    name: str,
    plan: Plan,
    *,
    plant: ParametricPlant | None = None,
    dt: float = 5e-3,
    t_final: float | None = None,
    omega: float | tuple[float, float] = REGULAR_GAINS["omega"],
    zeta: float | tuple[float, float] = REGULAR_GAINS["zeta"],
    kappa: float = REGULAR_GAINS["kappa"],
    max_heading_correction: float | None = None,
    torque_limit: float | None = None,
    delay_steps: int = 0,
    correction_caps: tuple[float, float] | None = None,
    Q: np.ndarray | None = None,
    R: np.ndarray | None = None,
    kappa_rate: float | None = BOUNDED_LATERAL_RATE,
    position_noise: float = 0.0,
    tangent_blend: float | None = None,
    slow_plan_gains: Mapping[str, float] | None = SLOW_PLAN_GAINS,
    model_uncertainty: float = 0.0,
):
    """A controller of the study for any plan of the unicycle (names: :data:`ALL_CONTROLLERS`).

    Parameters
    ----------
    name : str
    plan : Plan
    plant : ParametricPlant, optional
        Model of every design: the laws' feedforward and feedback (derived for
        its nominal parameters, :func:`law_parameters`), the LQR design, the
        predictions, the caps' channels and the baselines' inner loop (default
        :func:`default_plant`, Table 1; ``default_plant(parameters)`` for another
        unicycle).
    dt : float
        Sampling period of the sampled designs (the rollout's step).
    t_final : float, optional
        Horizon of the LQR gain schedule (default plan.t0 + 5 s).
    omega, zeta, kappa, max_heading_correction
        Gains of :func:`regular_law` (and ω, ζ of ``paper-stabilized``).
    torque_limit : float, optional
        Declared actuator limit (N m): the sampled designs scale their
        correction to the authority left (:class:`~ukdyn.control.saturation.CorrectionBound`).
    delay_steps : int
        Declared actuation delay (steps): the sampled designs predict the state
        and lead the feedforward (:class:`SampledFeedback`).
    correction_caps : (float, float), optional
        Force (N) and moment (N m) caps of the ``-bounded`` designs (default
        :data:`~ukdyn.control.saturation.UNICYCLE_CORRECTION_CAPS`).
    Q, R : ndarray, optional
        LQR weights (default :data:`LQR_Q`, :data:`LQR_R`).
    kappa_rate : float, optional
        ``-bounded`` designs only: the lateral error of the regular law decays
        at |v| κ, so on a slow plan κ is raised to ``kappa_rate`` / v̄ (v̄ the
        median planned speed) to keep that rate (default
        :data:`BOUNDED_LATERAL_RATE`; None keeps κ).
    position_noise : float
        Declared standard deviation (m) of the pose measurement.  If > 0,
        ``regular-bounded`` caps ω, κ and ``kappa_rate`` at
        :data:`NOISY_REGULAR_GAINS` on plans up to its ``max_speed`` (less
        noise passed to the wheels), and ``lqr-bounded`` uses the weights
        :data:`NOISY_LQR_Q` and :data:`NOISY_LQR_R` for the plan's speed
        (unless Q, R are given),
        both only while ``model_uncertainty`` is at most :data:`NOISY_MAX_UNCERTAINTY`.
    model_uncertainty : float
        Declared relative error of the model's parameters (e.g. 0.1 for m and
        I_zz known to ±10 %).  Above :data:`NOISY_MAX_UNCERTAINTY` the
        ``-bounded`` designs keep their default bandwidth under noise: it
        rejects the model error, which the low-bandwidth noisy gains do not.
    tangent_blend : float, optional
        λ of :func:`regular_law` (1: the robot's tangent, 0: the reference
        tangent); default 1, or :data:`SLOW_PLAN_GAINS`'s on a slow plan.
    slow_plan_gains : mapping, optional
        ``regular-bounded`` only: on a plan whose median planned speed is at
        most its ``max_speed`` (m/s), its ``tangent_blend`` (unless given),
        ``max_heading_correction`` (unless given), at least its
        ``kappa_rate`` (1/s, before the noise caps) and its optional
        ``yaw_cap`` (N m, unless ``correction_caps`` are given) are used (default
        :data:`SLOW_PLAN_GAINS`; None disables).

    Returns
    -------
    controller
        A plain ``u(t, q, qd)`` or a :class:`SampledFeedback`.
    """
    from ..control.baselines import DFLTracking, KanayamaTracking
    from ..control.saturation import (
        CAP_SPEED,
        RELATIVE_CAP,
        UNICYCLE_CORRECTION_CAPS,
        CorrectionBound,
        LateralErrorBound,
        unicycle_channels,
    )

    if name not in ALL_CONTROLLERS:
        raise ValueError(f"unknown controller {name!r}; choose from {ALL_CONTROLLERS}")
    if not isinstance(plan, Plan):
        raise TypeError(f"plan must be a ukdyn.Plan, got {type(plan).__name__}")
    plant = default_plant() if plant is None else plant
    t_final = plan.t0 + 5.0 if t_final is None else t_final
    if name == "paper":
        return FastLaw(paper_law(law_parameters(plant)), plan.reference)
    if name == "paper-stabilized":
        return FastLaw(paper_law(law_parameters(plant), omega=omega, zeta=zeta), plan.reference)
    if name == "kanayama":
        return KanayamaTracking(plant, plan)
    if name == "dfl":
        return DFLTracking(plant, plan)
    bounded = name.endswith("-bounded")
    if not (isinstance(position_noise, (int, float)) and math.isfinite(position_noise) and position_noise >= 0):
        raise ArgumentError(f"position_noise must be a standard deviation >= 0 (m), got {position_noise!r}")
    if isinstance(model_uncertainty, bool) or not (
        isinstance(model_uncertainty, (int, float)) and math.isfinite(model_uncertainty) and model_uncertainty >= 0
    ):
        raise ArgumentError(f"model_uncertainty must be a relative error >= 0 (0.1 = ±10 %), got {model_uncertainty!r}")
    # the low-bandwidth gains apply; the tolerance keeps a declared scale of 1.02 (|1.02 - 1| = 0.020000000000000018) in
    noisy = position_noise > 0 and model_uncertainty <= NOISY_MAX_UNCERTAINTY * (1 + 1e-9)
    if slow_plan_gains is not None and not (
        isinstance(slow_plan_gains, Mapping) and set(SLOW_PLAN_GAINS) <= set(slow_plan_gains)
    ):
        raise ArgumentError(
            f"slow_plan_gains must be a mapping with the keys {sorted(SLOW_PLAN_GAINS)} (or None), got {slow_plan_gains!r:.80}"
        )
    speed = _typical_speed(plan, t_final)
    if name == "regular-bounded" and slow_plan_gains is not None and speed <= slow_plan_gains["max_speed"]:
        sg = slow_plan_gains
        tangent_blend = sg["tangent_blend"] if tangent_blend is None else tangent_blend
        max_heading_correction = sg["max_heading_correction"] if max_heading_correction is None else max_heading_correction
        kappa_rate = None if kappa_rate is None else max(kappa_rate, sg["kappa_rate"])
        if correction_caps is None and "yaw_cap" in sg:
            correction_caps = (UNICYCLE_CORRECTION_CAPS[0], sg["yaw_cap"])
    if name == "regular-bounded" and noisy and speed <= NOISY_REGULAR_GAINS["max_speed"]:
        g = NOISY_REGULAR_GAINS
        omega = (
            (min(omega[0], g["omega"]), min(omega[1], g["omega"])) if isinstance(omega, (tuple, list)) else min(omega, g["omega"])
        )
        kappa = min(kappa, g["kappa"])
        kappa_rate = None if kappa_rate is None else min(kappa_rate, g["kappa_rate"])
    bound = None
    if bounded:
        p = dict(zip(plant.parameter_names, plant.nominal))
        bound = CorrectionBound(
            channels=unicycle_channels(p["R"], p["L"]),
            caps=UNICYCLE_CORRECTION_CAPS if correction_caps is None else correction_caps,
            torque_limit=torque_limit,
            relative=RELATIVE_CAP,
            speed_scale=CAP_SPEED,
        )
        if kappa_rate is not None:
            kappa = max(kappa, kappa_rate / speed)
    elif torque_limit is not None:
        bound = CorrectionBound(torque_limit=torque_limit)
    opts: dict[str, Any] = dict(
        bound=bound, delay_steps=delay_steps, predictor=plant if delay_steps else None, sample_time=dt if delay_steps else None
    )
    if name in ("regular", "regular-continuous", "regular-bounded"):
        law = FastLaw(
            regular_law(
                law_parameters(plant),
                direction=travel_direction(plan),
                omega=omega,
                zeta=zeta,
                kappa=kappa,
                max_heading_correction=max_heading_correction,
                tangent_blend=1.0 if tangent_blend is None else tangent_blend,
            ),
            plan.reference,
        )
        return law if name == "regular-continuous" else SampledFeedback(law, plan.state, **opts)
    ff = FastLaw(regular_law(law_parameters(plant), direction=travel_direction(plan)), plan.reference)
    if Q is None:
        Q = LQR_Q
        if name == "lqr-bounded" and noisy:
            Q = next(Qb for vmax, Qb in NOISY_LQR_Q if speed <= vmax)
    if R is None:
        R = LQR_R
        if name == "lqr-bounded" and noisy:
            R = next(Rb for vmax, Rb in NOISY_LQR_R if speed <= vmax)
    lqr = LQRTracking(
        plant=plant,
        feedforward=ff,
        plan=plan,
        Q=Q,
        R=R,
        t_final=t_final,
        sample_time=dt,
    )
    lqr.gains  # noqa: B018 -- designed here, before any worker is forked
    return SampledFeedback(LateralErrorBound(lqr) if bounded else lqr, plan.state, **opts)


def _controller(
    name: str,
    plan: Plan,
    *,
    omega: float,
    zeta: float,
    kappa: float,
    max_heading_correction: float | None = None,
    plant: ParametricPlant | None = None,
    dt: float = 5e-3,
    t_final: float = 5.0,
    **options,
):
    """Kept for callers of the earlier private API: :func:`make_controller`."""
    return make_controller(
        name,
        plan,
        plant=plant,
        dt=dt,
        t_final=t_final,
        omega=omega,
        zeta=zeta,
        kappa=kappa,
        max_heading_correction=max_heading_correction,
        **options,
    )


class _PlainProgress:
    """Minimal stand-in for a tqdm bar: a line on stderr every 10 %."""

    def __init__(self, total: int) -> None:
        self.total, self.done, self._next = max(total, 1), 0, 0.1

    def update(self, k: int = 1) -> None:
        import sys

        self.done += k
        if self.done / self.total >= self._next - 1e-12:
            sys.stderr.write(f"  robustness: {self.done}/{self.total} runs\n")
            self._next += 0.1

    def close(self) -> None:
        return None


@dataclass(frozen=True, eq=False)
class StudySetup:
    """One trajectory of a robustness study, ready to run (built by :func:`build_study_context`).

    Attributes
    ----------
    name : str
        Trajectory name (``Plan.name``), the ``trajectory`` column of the rows.
    plan : Plan
        Reference r(t) = (ξ, η) and heading φ of Eqs. (96)–(99) or a custom plan.
    q0, qd0 : ndarray, shape (3,)
        Perturbed initial state of the Monte-Carlo runs (offsets of the disturbances).
    ekf : object or None
        Pose estimator of the runs (None without measurement noise).
    N : int
        Integration steps, T / Δt.
    ctrls : dict of str to controller
        The study's controllers (:func:`make_controller`), by name.
    ev : dict
        The plan evaluated on the N + 1 steps (``xi``, ``eta``, ...).
    t_final : float, optional
        Final time T (s) of this trajectory (default the context's).
    window : (float, float), optional
        Window of ``pos_rms`` (s) of this trajectory (default the context's).
    """

    name: str
    plan: Plan
    q0: np.ndarray
    qd0: np.ndarray
    ekf: object
    N: int
    ctrls: dict
    ev: dict
    t_final: float | None = None  # per trajectory (default the context's)
    window: tuple[float, float] | None = None


@dataclass(frozen=True, eq=False)
class StudyContext:
    """Everything a case of a robustness study needs (built by :func:`build_study_context`).

    Attributes
    ----------
    plant : ParametricPlant
        The controllers' model, the unicycle of Table 1 (Sect. 3.3) or of the study's ``parameters``.
    p_true : ndarray
        Parameters of the perturbed plant (model values × ``parameter_scale``).
    setups : list of StudySetup
        One per trajectory, in order (index j of a case).
    seed : int
        Case (j, i) draws from ``numpy.random.default_rng([seed, j, i])``.
    disturbances : Disturbances
    t_final, dt : float
        Default final time and the step (s).
    window : (float, float)
        Window of ``pos_rms`` of the first trajectory (s).
    rollout_fn : callable
        :func:`ukdyn.control.rollout` or a drop-in replacement.
    options : dict
        Controller names and gains, for :func:`study_settings`.
    engine : {"python", "fast"}
        How the cases run: ``rollout_fn``, or the compiled loop of :mod:`ukdyn.fast.study`
        (the same semantics, the states to rounding).
    """

    plant: ParametricPlant
    p_true: np.ndarray
    setups: list
    seed: int
    disturbances: Disturbances
    t_final: float
    dt: float
    window: tuple[float, float]
    rollout_fn: Callable
    options: dict = field(default_factory=dict)
    engine: str = "python"


class CaseRun(NamedTuple):
    """One controller on one case (:func:`run_case`)."""

    controller: str
    metrics: dict
    error: np.ndarray | None
    """Position error ||p − r|| at the N + 1 steps (None for the ideal case)."""
    path: np.ndarray | None
    """(x, y) at the steps, shape (N + 1, 2), for Monte-Carlo run 0 only (else None)."""
    t: np.ndarray | None
    """Time grid (s) of the run (None for the ideal case)."""


_CASE_CONTEXT: StudyContext | None = None  # read by forked workers (set only while a study runs)


def _rollout_options(ctx: StudyContext, su: StudySetup) -> dict:
    """Keyword arguments of the new perturbations, passed only where they are used (a drop-in
    ``rollout_fn`` written for the earlier signature keeps working on the earlier cases)."""
    dist = ctx.disturbances
    opts: dict = {}
    if dist.delay_steps:
        opts["delay_steps"] = dist.delay_steps
    if any(dist.external_force):
        opts["external_force"] = dist.external_generalized_force
    if dist.divergence_torque != 1e9:
        opts["divergence_torque"] = dist.divergence_torque
    if ctx.rollout_fn is rollout:
        opts["reference_path"] = np.column_stack([su.ev["xi"], su.ev["eta"]])
        opts["divergence_error"] = dist.divergence_error
    return opts


@refuses_text()
def run_case(context: StudyContext, case: tuple[int, int]) -> list[CaseRun]:
    """Every controller of the study on one case.

    Parameters
    ----------
    context : StudyContext
        From :func:`build_study_context`.
    case : (int, int)
        (j, i): trajectory j, Monte-Carlo run i ≥ 0, or i = −1 for the ideal
        case (exact plant and initial state, no estimator).  The random numbers
        (sensor noise, process force) come from ``default_rng([seed, j, i])``,
        so a case gives the same rows wherever and whenever it runs.

    Returns
    -------
    list of CaseRun
        One per controller, in the order of ``context.setups[j].ctrls``.
    """
    if not isinstance(context, StudyContext):
        raise TypeError(f"context must be a StudyContext (build_study_context), got {type(context).__name__}")
    ctx = context
    j, i = case
    su = ctx.setups[j]
    plan, plant, dist = su.plan, ctx.plant, ctx.disturbances
    T = ctx.t_final if su.t_final is None else su.t_final
    window = ctx.window if su.window is None else su.window
    t0 = plan.t0
    out = []
    opts = _rollout_options(ctx, su)
    run = ctx.rollout_fn
    if ctx.engine == "fast":
        from ..fast.study.engine import fast_rollout as run
    if i < 0:
        q_ref0, qd_ref0 = plan.initial_state()
        ideal = {k: v for k, v in opts.items() if k in ("reference_path", "divergence_error")}
        for c, law in su.ctrls.items():
            ro = run(plant, law, q_ref0, qd_ref0, t_final=T, dt=ctx.dt, **({"t0": t0} if t0 else {}), **ideal)
            out.append(
                CaseRun(
                    c,
                    tracking_metrics(plan, ro, window=window, divergence_error=dist.divergence_error).as_dict(),
                    None,
                    None,
                    None,
                )
            )
        return out
    n, ekf, N = plant.n, su.ekf, su.N
    q_ref0, qd_ref0 = plan.initial_state()
    P0 = np.diag([max(dist.lateral, 1e-3) ** 2] * 2 + [max(dist.heading, 1e-3) ** 2] + [0.1**2] * n)
    rng = np.random.default_rng([ctx.seed, j, i])
    m_y = sum(sn.sigma.size for sn in ekf.sensors) if ekf is not None else 0
    sensor_noise = rng.standard_normal((N + 1, m_y)) if ekf is not None else None
    pn = np.asarray(dist.process_noise, float)
    force = rng.standard_normal((N, n)) * pn if pn.size else None
    if ekf is not None and (any(dist.position_bias) or dist.heading_bias):
        opts["measurement_bias"] = dist.measurement_bias
    for c, law in su.ctrls.items():
        ro = run(
            plant,
            law,
            su.q0,
            su.qd0,
            t_final=T,
            dt=ctx.dt,
            true_parameters=ctx.p_true,
            estimator=ekf,
            zhat0=np.concatenate([q_ref0, qd_ref0]),
            P0=P0 if ekf is not None else None,
            sensor_noise=sensor_noise,
            process_force=force,
            torque_limit=dist.torque_limit,
            **({"t0": t0} if t0 else {}),
            **opts,
        )
        e = np.hypot(ro.z[:, 0] - su.ev["xi"], ro.z[:, 1] - su.ev["eta"])
        out.append(
            CaseRun(
                c,
                tracking_metrics(plan, ro, window=window, divergence_error=dist.divergence_error).as_dict(),
                e,
                ro.z[:, :2].copy() if i == 0 else None,
                ro.t,
            )
        )
    return out


def _run_case(case: tuple[int, int]) -> list[CaseRun]:
    """:func:`run_case` on the study that is running (module-level, for the forked workers)."""
    if _CASE_CONTEXT is None:
        raise RuntimeError("_run_case called outside robustness_study")
    return run_case(_CASE_CONTEXT, case)


def _say(progress: bool, text: str) -> None:
    """A phase message on stderr when progress is shown."""
    if progress:
        import sys

        sys.stderr.write(f"  robustness: {text}\n")
        sys.stderr.flush()


def _progress_bar(total: int):
    import sys

    if not sys.stderr.isatty():  # logs and shared terminals: one line per 10 %, no redrawn bar
        return _PlainProgress(total)
    try:
        from tqdm import tqdm
    except ImportError:  # the control extra is optional: plain progress lines instead
        import sys

        sys.stderr.write("ukdyn: tqdm not installed (pip install 'ukdyn[control]'); plain progress lines\n")
        return _PlainProgress(total)
    tqdm.monitor_interval = 0  # no monitor thread: the workers are forked
    return tqdm(total=total, desc="robustness", unit="run")


def _resolve_trajectories(trajectories, t_final: float) -> list[tuple[str, Plan, float]]:
    out = []
    for tr in trajectories:
        T = t_final
        if isinstance(tr, tuple):
            if len(tr) != 2:
                raise ArgumentError(f"a trajectory with its own T is (plan or name, T), got {tr!r}")
            tr, T = tr
            if isinstance(T, bool) or not isinstance(T, (int, float)) or not (math.isfinite(T) and T > 0):
                raise ArgumentError(f"the final time of trajectory {tr!r} must be > 0 (s), got {T!r}")
        if isinstance(tr, Plan):
            plan = tr
        elif isinstance(tr, str):
            if tr not in TRAJECTORIES:
                raise ArgumentError(f"unknown trajectory {tr!r}; choose from {sorted(TRAJECTORIES)} or pass a ukdyn.Plan")
            plan = TRAJECTORIES[tr]()
        else:
            raise ArgumentError(
                f"a trajectory is a name {sorted(TRAJECTORIES)}, a ukdyn.Plan or (either, T), got {type(tr).__name__}"
            )
        out.append((plan.name, plan, float(T)))
    names = [nm for nm, _, _ in out]
    dup = sorted({nm for nm in names if names.count(nm) > 1})
    if dup:
        raise ArgumentError(f"trajectory names must be unique, {dup} repeat; give the plans distinct name=")
    return out


@refuses_text(text=("trajectories", "controllers", "engine"), keyed=("parameters",))
def robustness_study(
    *,
    trajectories: Sequence = ("ellipse", "eight"),
    runs: int = 10,
    seed: int = 0,
    disturbances: Disturbances = COMBINED,
    controllers: Sequence[str] = CONTROLLERS,
    t_final: float = 5.0,
    dt: float = 5e-3,
    window: tuple[float, float] | None = None,
    omega: float = 40.0,
    zeta: float = 1.0,
    kappa: float = 8.0,
    accel_std: float = 20.0,
    include_ideal: bool = True,
    progress: bool = False,
    rollout_fn: Callable = rollout,
    workers: int | None = None,
    max_heading_correction: float | None = None,
    declare_torque_limit: bool = True,
    declare_delay: bool = True,
    correction_caps: tuple[float, float] | None = None,
    declare_noise: bool = True,
    engine: str = "auto",
    declare_mismatch: bool = True,
    parameters: Mapping[str, float] | None = None,
) -> StudyResult:
    """Run every controller on the ideal case and on ``runs`` perturbed cases per trajectory.

    Parameters
    ----------
    trajectories : sequence of {"ellipse", "eight"}, Plan, or (name or Plan, T)
        Built-in names (:data:`TRAJECTORIES`), any :class:`ukdyn.Plan` (a
        custom path and time law), or a pair with that trajectory's own final
        time T (s).  Names (``Plan.name``) must be unique.
    runs : int
        Monte-Carlo runs per trajectory (≥ 1).
    seed : int
    disturbances : Disturbances
    controllers : sequence of str
        Names of :data:`ALL_CONTROLLERS` (built by :func:`make_controller`).
    t_final, dt : float
        Final time of the trajectories without their own T, and the step.
    window : (float, float), optional
        Time window of ``pos_rms``; default the last 60 % of each run,
        (0.4 T, T) = (2 s, 5 s) for the paper's T = 5 s.  It must overlap (0, T].
    omega, zeta : float or (float, float)
        Gains of the stabilized laws (per constraint row: tangential, heading).
    kappa, max_heading_correction : float
        Lateral gain and bound of the heading correction of :func:`regular_law`.
    accel_std : float
        EKF process-noise level (m/s²).
    include_ideal : bool
        Also run the unperturbed case (exact model and initial state, no estimator).
    progress : bool
        Show a tqdm progress bar (needs the ``control`` extra).
    rollout_fn : callable
        Drop-in replacement of :func:`ukdyn.control.rollout`.
    workers : int, optional
        Worker processes for the Monte-Carlo cases (default ``os.cpu_count()``).
        The cases are forked from this process (no re-derivation); where
        ``fork`` is not available they run here, one after the other.  Every
        case draws its own random numbers from ``[seed, j, i]``, so the result
        does not depend on the number of workers.
    declare_torque_limit, declare_delay : bool
        Tell the sampled designs the disturbances' torque limit and actuation
        delay (:func:`make_controller`); False measures them unaware.
    correction_caps : (float, float), optional
        Caps of the ``-bounded`` designs.
    declare_noise : bool
        Tell the designs the disturbances' pose noise (``position_noise`` of
        :func:`make_controller`); False keeps the noise-free gains.
    engine : {"auto", "fast", "python"}
        ``"fast"`` runs every rollout in the compiled loop of :mod:`ukdyn.fast.study`
        (numba; the closed loop of :func:`ukdyn.control.rollout` with the same
        statuses, the states to rounding), ``"python"`` with ``rollout_fn``;
        ``"auto"`` is ``"fast"`` when numba is importable, ``rollout_fn`` is
        :func:`ukdyn.control.rollout`, the engine runs every controller and
        perturbation of the study and the study is large enough to repay the
        loop's first compile (:data:`AUTO_COMPILE_SECONDS`), else ``"python"``.  The settings record
        the engine used (``engine``) and, for a fall-back, why (``engine_note``).
    declare_mismatch : bool
        Tell the designs how far the plant's parameters are off (the largest
        |scale − 1| of ``disturbances.parameter_scale``, ``model_uncertainty``
        of :func:`make_controller`); False designs as if the model were exact.
    parameters : mapping, optional
        The robot: nominal values of some of ``L, R, m, I_zz, sigma, H`` (the
        others from Table 1), for the model every controller is designed on
        (:func:`default_plant`) and, scaled by ``disturbances.parameter_scale``,
        for the true plant (default Table 1).

    Returns
    -------
    StudyResult
        Its rows carry :data:`METRICS`; a run whose position error exceeds
        ``disturbances.divergence_error`` is stopped and counts as failed and
        diverged.  With a torque limit, ``settings`` also holds each plan's
        ``planned_peak_torque`` (:func:`planned_torque` on the perturbed plant) and the
        ``infeasible`` plans, whose feedforward alone exceeds the limit.

    Warns
    -----
    UnrealizableTrajectoryWarning
        For each infeasible plan (its runs still go ahead).
    """
    if isinstance(runs, bool) or not isinstance(runs, (int, np.integer)) or not 1 <= runs <= MAX_RUNS:
        raise ArgumentError(
            f"runs must be an integer from 1 to {MAX_RUNS} (every run's error history is kept in "
            f"memory, ~50 kB each), got {runs!r:.40}; for larger studies use ukdyn sweep, which "
            "streams its results to disk"
        )
    resolve_workers(workers, 1)  # refuse a bad value before any work
    ctx = build_study_context(
        trajectories=trajectories,
        seed=seed,
        disturbances=disturbances,
        controllers=controllers,
        t_final=t_final,
        dt=dt,
        window=window,
        omega=omega,
        zeta=zeta,
        kappa=kappa,
        accel_std=accel_std,
        rollout_fn=rollout_fn,
        max_heading_correction=max_heading_correction,
        declare_torque_limit=declare_torque_limit,
        declare_delay=declare_delay,
        correction_caps=correction_caps,
        declare_noise=declare_noise,
        progress=progress,
        engine=engine,
        runs=runs,
        declare_mismatch=declare_mismatch,
        parameters=parameters,
    )
    setups = ctx.setups
    global _CASE_CONTEXT
    _CASE_CONTEXT = ctx
    total = len(setups) * len(controllers) * (runs + int(include_ideal))
    cases = [(j, i) for j in range(len(setups)) for i in ([-1] if include_ideal else []) + list(range(runs))]
    bar = _progress_bar(total) if progress else None  # after the set-up, so that it starts moving at once
    rows: list[dict] = []
    errors: dict = {}
    paths: dict = {}
    times: dict = {}
    t_grid = None
    try:
        precompile_study(ctx, workers)
        # The first case of each trajectory runs here: the laws finish their lazy symbolic derivation in it,
        # and the forked workers inherit that instead of each repeating it (cases are independent and
        # deterministic, so where a case runs does not change its result).
        here: dict[tuple[int, int], list] = {}
        for j in range(len(setups)):
            c0 = next(c for c in cases if c[0] == j)
            _say(progress, f"{setups[j].name}: first case here (it completes the derivation the workers inherit) ...")
            here[c0] = run_case(ctx, c0)
            if bar is not None:
                bar.update(len(here[c0]))
        rest = fork_map(_run_case, [c for c in cases if c not in here], workers)
        for j, i in cases:
            out = here[(j, i)] if (j, i) in here else next(rest)
            tr = setups[j].name
            for c, met, e, path, tt in out:
                rows.append({"trajectory": tr, "controller": c, "case": "ideal" if i < 0 else i, **met})
                if i >= 0:
                    errors.setdefault((tr, c), []).append(e)
                    if i == 0:
                        paths[(tr, c)] = path
                    t_grid = tt
                    times[tr] = tt
                if bar is not None and (j, i) not in here:
                    bar.update(1)
    finally:
        _CASE_CONTEXT = None
        if bar is not None:
            bar.close()
    # t_grid: the time grid of the first run
    return StudyResult(
        rows=rows,
        t=cast(np.ndarray, t_grid),
        errors={k: np.array(v) for k, v in errors.items()},
        paths=paths,
        references=study_references(ctx),
        settings=study_settings(ctx, runs),
        times=times,
    )


@refuses_text(text=("trajectories", "controllers", "engine"), keyed=("parameters",))
def build_study_context(
    *,
    trajectories: Sequence = ("ellipse", "eight"),
    seed: int = 0,
    disturbances: Disturbances = COMBINED,
    controllers: Sequence[str] = CONTROLLERS,
    t_final: float = 5.0,
    dt: float = 5e-3,
    window: tuple[float, float] | None = None,
    omega: float | tuple[float, float] = 40.0,
    zeta: float | tuple[float, float] = 1.0,
    kappa: float = 8.0,
    accel_std: float = 20.0,
    rollout_fn: Callable = rollout,
    max_heading_correction: float | None = None,
    declare_torque_limit: bool = True,
    declare_delay: bool = True,
    correction_caps: tuple[float, float] | None = None,
    declare_noise: bool = True,
    progress: bool = False,
    engine: str = "auto",
    runs: int | None = None,
    declare_mismatch: bool = True,
    parameters: Mapping[str, float] | None = None,
) -> StudyContext:
    """Validate the options of a robustness study and build its plant, estimators and controllers.

    The arguments are those of :func:`robustness_study` (without the number
    of runs and the execution options); its cases are then run one by one
    with :func:`run_case`, anywhere (this process, a forked worker, a Dask
    worker of :mod:`ukdyn.sweep`), with the same numbers.

    Parameters
    ----------
    trajectories : sequence of {"ellipse", "eight"}, Plan, or (name or Plan, T)
        As :func:`robustness_study`.
    seed : int
    disturbances : Disturbances
    controllers : sequence of str
        Names of :data:`ALL_CONTROLLERS`.
    t_final, dt : float
        Final time of the trajectories without their own T, and the step (s).
    window : (float, float), optional
        Window of ``pos_rms`` (default the last 60 % of each run).
    omega, zeta : float or (float, float)
        Gains of the stabilized laws.
    kappa, max_heading_correction : float
        Lateral gain and heading-correction bound of :func:`regular_law`.
    accel_std : float
        EKF process-noise level (m/s²).
    rollout_fn : callable
        Drop-in replacement of :func:`ukdyn.control.rollout`.
    declare_torque_limit, declare_delay : bool
        Tell the sampled designs the torque limit and the delay.
    correction_caps : (float, float), optional
        Caps of the ``-bounded`` designs.
    declare_noise : bool
        Tell the designs the disturbances' pose noise (``position_noise`` of
        :func:`make_controller`).
    progress : bool
        Phase messages on stderr.
    engine : {"auto", "fast", "python"}
        As :func:`robustness_study`.
    runs : int, optional
        Monte-Carlo runs the context will serve, for ``engine="auto"`` only: a
        study whose Python rollouts would cost less than compiling the loop
        (:data:`AUTO_PYTHON_STEP_SECONDS` per RK4 step against
        :data:`AUTO_COMPILE_SECONDS` per plan and controller) runs in Python.
        None: a large study.
    declare_mismatch, parameters
        As :func:`robustness_study`.

    Returns
    -------
    StudyContext

    Raises
    ------
    ArgumentError
        An unknown trajectory or controller, repeated trajectory names, a
        window outside the run, an unknown engine, or ``engine="fast"`` for a
        study the compiled loop does not run.
    """
    if not isinstance(engine, str) or engine not in ENGINES:
        raise ArgumentError(f"engine must be one of {ENGINES}, got {engine!r:.60}")
    if isinstance(trajectories, str) or isinstance(controllers, str):
        raise ArgumentError("trajectories and controllers must be sequences of names, e.g. ('ellipse',), not a single string")
    trajs = _resolve_trajectories(trajectories, t_final)
    for c in controllers:
        if not isinstance(c, str) or c not in ALL_CONTROLLERS:
            raise ArgumentError(f"unknown controller {c!r:.60}; choose from {ALL_CONTROLLERS}")
    windows = {}
    for nm, plan, T in trajs:
        w = (plan.t0 + 0.4 * T, plan.t0 + T) if window is None else (float(window[0]), float(window[1]))
        if not (w[0] <= w[1] and w[0] <= plan.t0 + T and w[1] > plan.t0):
            raise ArgumentError(
                f"window {w} must satisfy start <= end and overlap the run ({plan.t0}, {plan.t0 + T}] s "
                f"of {nm!r}; pass window=(start, end) or leave the default (the last 60 % of the run)"
            )
        windows[nm] = w
    plant = default_plant(parameters)
    p_true = plant.parameters(scale=disturbances.parameter_scale)
    declared: dict[str, Any] = {
        "torque_limit": disturbances.torque_limit if declare_torque_limit else None,
        "delay_steps": disturbances.delay_steps if declare_delay else 0,
        "position_noise": disturbances.position_noise if declare_noise else 0.0,
        "model_uncertainty": _mismatch(disturbances) if declare_mismatch else 0.0,
    }
    setups = []
    for nm, plan, T in trajs:
        _say(progress, f"{nm}: deriving and building the controllers {', '.join(controllers)} ...")
        q0, qd0 = perturbed_initial_state(plan, disturbances)
        ekf = make_ekf(plant, dt, disturbances, accel_std=accel_std) if disturbances.estimated else None
        N = round(T / dt)
        setups.append(
            StudySetup(
                name=nm,
                plan=plan,
                q0=q0,
                qd0=qd0,
                ekf=ekf,
                N=N,
                ctrls={
                    c: make_controller(
                        c,
                        plan,
                        omega=omega,
                        zeta=zeta,
                        kappa=kappa,
                        max_heading_correction=max_heading_correction,
                        plant=plant,
                        dt=dt,
                        t_final=plan.t0 + T,
                        correction_caps=correction_caps,
                        **declared,
                    )
                    for c in controllers
                },
                ev=plan.evaluate(plan.t0 + dt * np.arange(N + 1)),
                t_final=T,
                window=windows[nm],
            )
        )
    options: dict[str, Any] = {
        "controllers": list(controllers),
        "omega": omega,
        "zeta": zeta,
        "kappa": kappa,
        "max_heading_correction": max_heading_correction,
        "accel_std": accel_std,
        "declared": declared,
    }
    if _full_parameters(parameters) is not None:
        options["parameters"] = dict(zip(plant.parameter_names, (float(v) for v in plant.nominal)))
    if runs is not None and (isinstance(runs, bool) or not isinstance(runs, (int, np.integer)) or runs < 0):
        raise ArgumentError(f"runs must be an integer >= 0 or None, got {runs!r:.40}")
    if disturbances.torque_limit is not None:
        options["planned_peak_torque"], infeasible = {}, []
        for su in setups:
            peak, at = planned_torque(su.plan, plant, su.plan.t0 + dt * np.arange(su.N + 1), p_true)
            options["planned_peak_torque"][su.name] = peak
            if not peak <= disturbances.torque_limit:
                infeasible.append(su.name)
                warnings.warn(
                    f"trajectory {su.name!r} needs {peak:.3g} N m at t = {at:.3g} s on the perturbed plant (its "
                    f"feedforward alone), above the torque limit of {disturbances.torque_limit:g} N m: no controller "
                    "can track it; its runs are expected to diverge (slow the time law or raise the limit)",
                    UnrealizableTrajectoryWarning,
                    stacklevel=2,
                )
        options["infeasible"] = infeasible
    used, note = _resolve_engine(engine, setups, rollout_fn, runs)
    _say(progress, f"engine: {used}" + (f" ({note})" if note else ""))
    options["engine"] = used
    if note:
        options["engine_note"] = note
    return StudyContext(
        plant=plant,
        p_true=p_true,
        setups=setups,
        seed=seed,
        disturbances=disturbances,
        t_final=t_final,
        dt=dt,
        window=windows[trajs[0][0]],
        rollout_fn=rollout_fn,
        options=options,
        engine=used,
    )


@refuses_text()
def planned_torque(
    plan: Plan, plant: ParametricPlant, times: np.ndarray, parameters: np.ndarray | None = None
) -> tuple[float, float]:
    """Largest wheel torque the plan itself needs: the exact feedforward on the planned motion.

    On the planned state (q_r, q'_r) the inputs that give the planned forward
    and yaw accelerations v̇_r, ω̇_r solve Tᵀ B_u u = Tᵀ (M q̈_r − Q)
    (Eqs. (81)–(84) with no tracking error; :func:`~ukdyn.control.baselines.computed_torque`).
    A torque limit below this peak makes the plan unrealizable for every
    controller: tracking it must fail, whatever the feedback.

    Parameters
    ----------
    plan : Plan
        The planned motion (Eqs. (52)–(57)).
    plant : ParametricPlant
        The unicycle model.
    times : ndarray, shape (N,)
        Times (s) at which the feedforward is evaluated.
    parameters : ndarray, shape (n_p,), optional
        Parameters of the plant in ``plant.parameter_names`` order (default nominal):
        the true plant's for what the actuators must deliver.

    Returns
    -------
    (float, float)
        The peak max_i |u_i| (N m) and the time (s) where it occurs.
    """
    from ..control.baselines import computed_torque, reference_velocities

    if not isinstance(plan, Plan):
        raise ArgumentError(f"plan must be a ukdyn.Plan, got {type(plan).__name__}")
    ts = np.asarray(times, dtype=float).reshape(-1)
    if ts.size == 0 or not np.all(np.isfinite(ts)):
        raise ArgumentError("times must be a non-empty array of finite times (s)")
    peak, at = 0.0, float(ts[0])
    for t in ts:
        r = reference_velocities(plan, float(t))
        q = np.array([r["xi"], r["eta"], r["phi"]])
        qd = np.array([r["xi_d"], r["eta_d"], r["w"]])
        u = computed_torque(plant, float(t), q, qd, r["v_d"], r["w_d"], parameters)
        m = float(np.max(np.abs(u)))
        if m != m:  # NaN: the feedforward is undefined there; the caller's `peak <= limit` check fails
            return m, float(t)
        if m > peak:
            peak, at = m, float(t)
    return peak, at


def precompile_study(context: StudyContext, workers: int | None = None) -> None:
    """From a cold kernel cache, compile the study's loop and laws in forked workers before its first case
    (:func:`ukdyn.fast.study.warm.precompile`); nothing for the Python engine or a warm cache.

    Parameters
    ----------
    context : StudyContext
        From :func:`build_study_context`.
    workers : int, optional
        Processes (default one per CPU; 1: nothing is forked).
    """
    if context.engine != "fast":
        return
    from ..fast.study.warm import precompile

    items = [(context.plant, c, *su.plan.initial_state(), su.plan.t0) for su in context.setups for c in su.ctrls.values()]
    precompile(items, dt=context.dt, workers=workers)


ENGINES = ("auto", "fast", "python")
"""Engines of :func:`robustness_study`: the compiled loop of :mod:`ukdyn.fast.study` or ``rollout_fn``."""


AUTO_PYTHON_STEP_SECONDS = 4e-3
"""Cost of one RK4 step of :func:`ukdyn.control.rollout` in a study (s; 3.9 s per 1000-step rollout
measured with the EKF on a 2-core machine), for ``engine="auto"``."""
AUTO_COMPILE_SECONDS = 30.0
"""Compile cost (s) a plan and controller's Python rollouts must exceed for ``engine="auto"`` to take the
compiled loop: a study whose Python rollouts cost less runs in Python.  From an empty cache the loop
compiles once per plant (~20 s) and each law module in ~3-6 s, in parallel workers (load 1-2), so the
rule is conservative: it keeps small studies (a few runs, as in tests) off the first compile."""


def _resolve_engine(engine: str, setups: list, rollout_fn: Callable, runs: int | None = None) -> tuple[str, str]:
    """The engine a study runs on and, when ``"auto"`` falls back to Python, why."""
    if engine == "python":
        return "python", ""
    if engine == "auto" and runs is not None and rollout_fn is rollout:
        python = max((runs + 1) * su.N * AUTO_PYTHON_STEP_SECONDS for su in setups)
        if python < AUTO_COMPILE_SECONDS:
            return "python", (
                f"compiled loop not used: a small study (about {python:.2g} s of Python rollouts per plan and "
                f"controller, less than the loop's first compile, ~{AUTO_COMPILE_SECONDS:g} s); engine='fast' forces it"
            )
    why: list[str] = []
    if rollout_fn is not rollout:
        why.append("a custom rollout_fn")
    else:
        from ..fast.study.engine import coverage

        for su in setups:
            for c, law in su.ctrls.items():
                w = coverage(law)
                if w is not None:
                    why.append(f"{su.name}/{c}: {w}")
    if not why:
        return "fast", ""
    if engine == "fast":
        raise ArgumentError("engine='fast' cannot run this study: " + "; ".join(why) + "; use engine='auto' or 'python'")
    return "python", "compiled loop not used: " + "; ".join(why)


@refuses_text()
def study_settings(context: StudyContext, runs: int) -> dict:
    """The settings of a study as :attr:`StudyResult.settings` (and ``summary.json``) record them.

    Parameters
    ----------
    context : StudyContext
        From :func:`build_study_context`.
    runs : int
        Monte-Carlo runs per trajectory.
    """
    ctx, o = context, context.options
    omega, zeta = o["omega"], o["zeta"]
    settings = {
        "trajectories": [su.name for su in ctx.setups],
        "runs": runs,
        "seed": ctx.seed,
        "controllers": list(o["controllers"]),
        "t_final": ctx.t_final,
        "dt": ctx.dt,
        "window": list(ctx.window),
        "omega": list(omega) if isinstance(omega, (tuple, list)) else omega,
        "zeta": list(zeta) if isinstance(zeta, (tuple, list)) else zeta,
        "kappa": o["kappa"],
        "max_heading_correction": o["max_heading_correction"],
        "accel_std": o["accel_std"],
        "disturbances": {
            k: (dict(v) if isinstance(v, Mapping) else (list(v) if isinstance(v, tuple) else v))
            for k, v in asdict(ctx.disturbances).items()
        },
        "declared": o["declared"],
        "engine": o.get("engine", context.engine),
    }
    if o.get("engine_note"):
        settings["engine_note"] = o["engine_note"]
    if "parameters" in o:  # a robot other than Table 1's
        settings["parameters"] = dict(o["parameters"])
    if "planned_peak_torque" in o:  # with a torque limit: what each plan needs, and the plans it makes infeasible
        settings["planned_peak_torque"] = dict(o["planned_peak_torque"])
        settings["infeasible"] = list(o["infeasible"])
    same_window = len({su.window for su in ctx.setups}) == 1
    if not same_window or any(su.t_final != ctx.t_final for su in ctx.setups):
        settings["per_trajectory"] = {
            su.name: {
                "t_final": su.t_final,
                "window": list(su.window),
                "path": [str(su.plan.path.xi), str(su.plan.path.eta)],
                "gamma(t)": str(su.plan.law.gamma),
            }
            for su in ctx.setups
        }
    return settings


@refuses_text()
def study_references(context: StudyContext) -> dict:
    """Planned path (ξ, η) at the steps of each trajectory, shape (N+1, 2), as :attr:`StudyResult.references`.

    Parameters
    ----------
    context : StudyContext
        From :func:`build_study_context`.
    """
    return {su.name: np.column_stack([su.ev["xi"], su.ev["eta"]]) for su in context.setups}


def _json_safe(x):
    if isinstance(x, float) and not math.isfinite(x):
        return str(x)
    if isinstance(x, dict):
        return {k: _json_safe(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_json_safe(v) for v in x]
    return x


def _figures(res: StudyResult, out: Path) -> list[str]:
    from ..plotting import robustness_figures

    return robustness_figures(res, out)


def _report(res: StudyResult, out: Path, figures: list[str]) -> str:
    """``report.html``: the summary table with units, the figures, the settings."""
    from ..report import ReportFigure, ReportTable, write_html_report

    rows = []
    for key, d in res.summary().items():
        md, wr, ideal = d["median"], d["worst"], d["ideal"]
        bounded = sum(
            1
            for r in res.rows
            if f"{r['trajectory']}/{r['controller']}" == key
            and r["case"] != "ideal"
            and math.isfinite(r["pos_rms"])
            and not r["failed"]
        )
        rows.append(
            [
                key,
                ideal.get("x_rms", float("nan")),
                ideal.get("y_rms", float("nan")),
                f"{bounded}/{d['runs']}",
                md.get("pos_rms", float("nan")),
                wr.get("pos_rms", float("nan")),
                md.get("final_error", float("nan")),
                wr.get("final_error", float("nan")),
                wr.get("peak_torque", float("nan")),
            ]
        )
    w = res.settings["window"]
    table = ReportTable(
        "Summary over the Monte-Carlo runs",
        [
            "trajectory/controller",
            "ideal x_RMS [m]",
            "ideal y_RMS [m]",
            "finite runs",
            "median position RMS [m]",
            "worst position RMS [m]",
            "median final error [m]",
            "worst final error [m]",
            "worst peak torque [N m]",
        ],
        rows,
        note=f"Position RMS over t ∈ [{w[0]:g}, {w[1]:g}] s; 'inf' marks a run that diverged or failed.",
        float_format="{:.3e}",
    )
    caps = {
        "error_vs_time.png": "position error ‖p − r‖ over time: median and min–max of the bounded runs",
        "paths.png": "paths of Monte-Carlo run 0 against the reference",
        "error_distribution.png": "distribution of the windowed position RMS",
    }
    write_html_report(
        out,
        "ukdyn robustness study",
        [ReportFigure(out / f, caps.get(f, f)) for f in figures if f.endswith(".png")],
        [table],
        res.settings,
    )
    return "report.html"


@refuses_text(text=("out_dir",))
def write_study(res: StudyResult, out_dir: str | os.PathLike, *, figures: bool = True, overwrite: bool = False) -> Path:
    """Write ``results.csv``, ``summary.json`` and the figures atomically.

    Everything is written to a temporary directory next to ``out_dir`` and
    renamed at the end (:func:`ukdyn.io.atomic_output_dir`); on any failure
    nothing is left at ``out_dir``.  A figure that cannot be drawn does not
    discard the tables: the reason is recorded in ``summary.json`` under
    ``figures_error`` and a warning is issued.

    Parameters
    ----------
    res : StudyResult
        The study to write.
    out_dir : str or os.PathLike
        Output directory (created; replaced only with ``overwrite``).
    figures : bool
        Also draw the error and path figures (PNG).
    overwrite : bool
        Replace a non-empty ``out_dir``.

    Raises
    ------
    OutputExistsError
        If ``out_dir`` is a file, or a non-empty directory and ``overwrite`` is False.
    """
    out = Path(out_dir)
    with atomic_output_dir(out, overwrite=overwrite) as tmp:
        cols = ["trajectory", "controller", "case", *METRICS]
        header = [f"{k} [{METRIC_UNITS[k]}]" if k in METRIC_UNITS else k for k in cols]
        write_rows_csv(tmp / "results.csv", header, [[r[k] for k in cols] for r in res.rows])
        files = ["results.csv", "summary.json"]
        extra: dict = {}
        if figures:
            try:
                figs = _figures(res, tmp)
                files += figs + [_report(res, tmp, figs)]
            except Exception as exc:  # noqa: BLE001 - keep the tables, report the figure problem
                extra["figures_error"] = f"{type(exc).__name__}: {exc}"
                warnings.warn(f"robustness figures not written: {extra['figures_error']}", RuntimeWarning, stacklevel=2)
        write_json(
            tmp / "summary.json", _json_safe({"settings": res.settings, "summary": res.summary(), "files": files, **extra})
        )
    return out
