"""Exceptions of the feedback / estimation layer (subclass builtins via ukdyn's errors)."""

from __future__ import annotations

from ..errors import UkdynError

__all__ = ["GainDesignError", "ObservabilityError", "EstimatorError"]


class GainDesignError(UkdynError, ValueError):
    """A feedback-gain request is unstable or ill-posed (RHP poles, non-PD
    weights, an unstabilizable pair); the message names the cause."""


class ObservabilityError(UkdynError, ValueError):
    """The measurement set of an estimator does not make the state observable."""


class EstimatorError(UkdynError, ValueError):
    """An estimator is configured inconsistently (shapes, non-PD covariances)."""
