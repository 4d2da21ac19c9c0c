"""Shared test configuration: a fast, deterministic hypothesis profile."""

from __future__ import annotations

from hypothesis import HealthCheck, settings

# Property tests draw a seed and build well-conditioned matrices from it, so a
# few dozen examples per property cover the shapes; derandomize keeps CI stable.
settings.register_profile(
    "ukdyn",
    max_examples=40,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.load_profile("ukdyn")
