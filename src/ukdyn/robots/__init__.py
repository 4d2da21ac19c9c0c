"""Case studies built only on the public API."""

from .unicycle import TABLE1, UnicycleTracking, unicycle, unicycle_tracking

__all__ = ["TABLE1", "UnicycleTracking", "unicycle", "unicycle_tracking"]
