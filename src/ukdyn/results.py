"""The shared base of time-history results: grid, status and message, and what follows from them.

:class:`TimeHistory` is the frozen base of :class:`ukdyn.SimulationResult`,
:class:`ukdyn.fast.FastResult` and :class:`ukdyn.control.Rollout`;
:class:`ukdyn.tracking_run.TrackingRun` composes a SimulationResult and exposes the same
properties.  Arrays are time-major, ``(N+1, ...)``, on the grid t^i of Eq. (93).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .status import Status

__all__ = ["TimeHistory"]


@dataclass(frozen=True, eq=False, kw_only=True)
class TimeHistory:
    """Base of every time-history result: the grid, the :class:`~ukdyn.status.Status` and its message.

    Subclasses hold the states: either ``q`` and ``qd`` (then ``z`` is derived) or ``z``
    (then ``q`` and ``qd`` are derived).

    Attributes
    ----------
    t : ndarray, shape (N+1,)
        Grid times t^i (s), Eq. (93); a failed run ends at its last evaluable grid point.
    status : Status
        The outcome (an int is converted; :attr:`Status.SUCCESS` is 0).
    message : str
        What happened and, on failure, when and what to try.
    """

    t: np.ndarray
    status: Status
    message: str

    def __post_init__(self) -> None:
        object.__setattr__(self, "status", Status(self.status))

    @property
    def success(self) -> bool:
        """True when the run finished (status 0)."""
        return self.status == Status.SUCCESS

    @property
    def hint(self) -> str:
        """What to try next (:attr:`Status.hint`; empty on success)."""
        return self.status.hint

    def raise_for_status(self) -> None:
        """Raise the ukdyn exception of a failed run (:attr:`Status.exception`) with its message.

        Raises
        ------
        UkdynError
            The exception class of :attr:`status` (e.g. :class:`~ukdyn.errors.DivergenceError`
            for a blow-up), unless the run succeeded.
        """
        if not self.success:
            raise self.status.exception(self.message)

    def to_dict(self) -> dict[str, object]:
        """The result's fields as a dict (arrays not copied), with ``status`` as its int and its name."""
        from dataclasses import fields

        out: dict[str, object] = {f.name: getattr(self, f.name) for f in fields(self)}
        out["status"] = int(self.status)
        out["status_name"] = self.status.name
        return out


def split_state(z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(q, q') of a time-major state z = [q; q'] (Eq. (91)), shape (N+1, 2n) -> two (N+1, n)."""
    n = z.shape[1] // 2
    return z[:, :n], z[:, n:]
