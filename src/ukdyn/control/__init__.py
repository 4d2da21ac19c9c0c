"""Feedback, estimation and robustness around the UK + UEP inverse dynamics.

* :func:`stabilized_constraint` — stabilized virtual constraints (f̈ + 2ζω ḟ + ω² f = 0).
* :func:`paper_law`, :func:`regular_law` — the paper's formulation (Eq. (77))
  and a regular tangential/heading formulation for the unicycle.
* :func:`linearize`, :func:`manifold_basis`, :func:`lqr_gain`, :func:`place_gain`,
  :class:`LQRTracking` — Jacobian linearization about the reference and gains;
  :func:`manifold_lqr` — LQR on a constrained :func:`ukdyn.linearize` result, and
  :func:`uk_ekf_step`, :func:`constraint_sensor` — an EKF model step of a constrained
  system and a pseudo-measurement that keeps the estimate on its constraints.
* :class:`ExtendedKalmanFilter`, :func:`pose_sensor`, :func:`odometry_sensor`.
* :class:`SampledFeedback` — UK/UEP feedforward on the plan plus a feedback
  correction sampled once per control period.
* :class:`Disturbances`, :func:`rollout`, :func:`tracking_metrics` (:class:`TrackingMetrics`).
* :func:`robustness_study`, :func:`write_study`, :func:`make_controller`.
* :class:`KanayamaTracking`, :class:`DFLTracking` — classic baselines (:mod:`.baselines`).
* :class:`CorrectionBound` — saturation-aware corrections (:mod:`.saturation`);
  :class:`LateralErrorBound` — the lateral error of a linear design clipped (no heading wind-up).
* :class:`ConstrainedPlant` — a plant that keeps its constraints (numeric UK solve,
  Jacobians by :func:`ukdyn.linearize`), for :func:`rollout` and :func:`make_ekf` on models
  that cannot be eliminated; :func:`consistent_state`; :class:`Plant`, what both plants provide.
"""

from typing import TYPE_CHECKING

from .baselines import DFL_GAINS, INNER_GAINS, KANAYAMA_GAINS, DFLTracking, KanayamaTracking, computed_torque
from .closed_loop import (
    DIVERGENCE_ERROR,
    SETTLING_ERROR,
    Disturbances,
    Rollout,
    make_ekf,
    perturbed_initial_state,
    rollout,
    tracking_metrics,
)
from .metrics import TrackingMetrics
from .ekf import ExtendedKalmanFilter, Sensor, observability_matrix, odometry_sensor, pose_sensor
from .errors import EstimatorError, GainDesignError, ObservabilityError
from .linear import (
    LQRTracking,
    constraint_sensor,
    dlqr_gain,
    linearize,
    lqr_gain,
    manifold_basis,
    manifold_lqr,
    place_gain,
    uk_ekf_step,
    zoh_discretize,
)
from .constrained_plant import ConstrainedPlant, consistent_state
from .plant import FastLaw, ParametricPlant
from .plant_protocol import Plant as Plant  # a typing.Protocol: importable, not in __all__ (no constructor)
from .sampled import SampledFeedback, SamplingDesignError, SamplingError, is_sampled
from .saturation import LQR_HEADING_CORRECTION, UNICYCLE_CORRECTION_CAPS, CorrectionBound, LateralErrorBound, unicycle_channels
from .stabilized import baumgarte as baumgarte  # deprecated name of stabilized_constraint, not in __all__
from .stabilized import check_second_order_gains, stabilized_constraint

if TYPE_CHECKING:  # pragma: no cover -- for type checkers only; at run time see __getattr__ below
    from ..robots.unicycle_laws import paper_law, regular_law, travel_direction
    from ..robots.unicycle_robustness import (
        ALL_CONTROLLERS,
        BASELINES,
        COMBINED,
        LQR_Q,
        LQR_R,
        REGULAR_GAINS,
        StudyResult,
        make_controller,
        planned_torque,
        robustness_study,
        write_study,
    )

__all__ = [
    "COMBINED",
    "ConstrainedPlant",
    "consistent_state",
    "Disturbances",
    "EstimatorError",
    "ExtendedKalmanFilter",
    "FastLaw",
    "GainDesignError",
    "LQRTracking",
    "ObservabilityError",
    "ParametricPlant",
    "Rollout",
    "SampledFeedback",
    "SamplingError",
    "Sensor",
    "StudyResult",
    "TrackingMetrics",
    "stabilized_constraint",
    "check_second_order_gains",
    "dlqr_gain",
    "zoh_discretize",
    "linearize",
    "lqr_gain",
    "make_ekf",
    "manifold_basis",
    "manifold_lqr",
    "uk_ekf_step",
    "constraint_sensor",
    "observability_matrix",
    "odometry_sensor",
    "paper_law",
    "perturbed_initial_state",
    "place_gain",
    "pose_sensor",
    "regular_law",
    "is_sampled",
    "robustness_study",
    "rollout",
    "tracking_metrics",
    "travel_direction",
    "write_study",
    "ALL_CONTROLLERS",
    "BASELINES",
    "CorrectionBound",
    "DFLTracking",
    "DFL_GAINS",
    "DIVERGENCE_ERROR",
    "INNER_GAINS",
    "KANAYAMA_GAINS",
    "KanayamaTracking",
    "LQR_Q",
    "LQR_R",
    "REGULAR_GAINS",
    "SETTLING_ERROR",
    "SamplingDesignError",
    "UNICYCLE_CORRECTION_CAPS",
    "computed_torque",
    "make_controller",
    "planned_torque",
    "unicycle_channels",
    "LateralErrorBound",
    "LQR_HEADING_CORRECTION",
]

# The unicycle's laws and robustness study live in ukdyn.robots (the case study sits above the
# generic control code); their names stay importable from here, loaded on first use (PEP 562).
_CASE_STUDY = {
    **dict.fromkeys(("paper_law", "regular_law", "travel_direction"), "unicycle_laws"),
    **dict.fromkeys(
        (
            "ALL_CONTROLLERS",
            "BASELINES",
            "COMBINED",
            "LQR_Q",
            "LQR_R",
            "REGULAR_GAINS",
            "StudyResult",
            "make_controller",
            "planned_torque",
            "robustness_study",
            "write_study",
        ),
        "unicycle_robustness",
    ),
}


def __getattr__(name: str) -> object:
    module = _CASE_STUDY.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(f"ukdyn.robots.{module}"), name)
    globals()[name] = value
    return value
