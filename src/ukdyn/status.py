"""One status vocabulary for every run: :class:`Status`, with a message and a hint per member.

Every time-history result (:class:`ukdyn.SimulationResult`, :class:`ukdyn.fast.FastResult`,
:class:`ukdyn.control.Rollout`, :class:`ukdyn.tracking_run.TrackingRun`), the per-member status
arrays of :class:`ukdyn.fast.BatchResult` and the status of the tracking metrics use these codes.
The values are the ones the compiled kernels return (1-8; their table
:data:`ukdyn.fast.codegen.ERRORS` is built from these members) and the earlier Python codes (0, -1,
-2); as an :class:`enum.IntEnum` a member compares equal to its integer, so ``result.status == 0``
keeps working.

The failure policy shared by :func:`ukdyn.simulate`, :func:`ukdyn.control.rollout` and
:meth:`ukdyn.fast.CompiledSystem.rollout`:

* bad input is refused before the run, with an exception (a wrong shape, text, dt <= 0, an
  initial state off the constraints, a controller that returns the wrong shape);
* a failure during the run (a singular configuration, an indefinite mass matrix, NaN/inf, a
  blow-up, constraint drift, a failed factorization) ends the run: the result ends at the last
  grid point that could be evaluated and carries the member of the failure, a message with the
  time and what to try (:meth:`Status.hint`); :meth:`ukdyn.results.TimeHistory.raise_for_status`
  turns it into the exception of :attr:`Status.exception`.
"""

from __future__ import annotations

import enum

import numpy as np

from . import errors as _errors

__all__ = ["Status", "status_of_exception", "RUN_TIME_ERRORS", "INPUT_ERRORS"]


class Status(enum.IntEnum):
    """Outcome of one run; the value is the integer stored in results, batches and sweep files.

    Members: ``SUCCESS`` (0); ``FAILED`` (-1, a numerical failure without a more specific member,
    or an adaptive scipy method that stopped); ``DIVERGED`` (-2, a closed loop that left its plan
    or demanded an unbounded input); the compiled kernels' codes ``TRACKING_MASS_MATRIX`` (1),
    ``SINGULAR_CONFIGURATION`` (2, Eq. (79) needs an unbounded force), ``UNREALIZABLE`` (3,
    B_u u ≠ Q_t, Eq. (84)), ``MASS_MATRIX`` (4), ``INCONSISTENT_CONSTRAINTS`` (5, A q'' = b has no
    solution, Eq. (17)), ``NON_FINITE`` (6), ``BLOWUP`` (7, ||z|| beyond ``blowup`` times
    max(1, ||z0||)) and ``DRIFT`` (8, constraint drift beyond ``drift_tol``).
    """

    SUCCESS = 0
    FAILED = -1
    DIVERGED = -2
    TRACKING_MASS_MATRIX = 1
    SINGULAR_CONFIGURATION = 2
    UNREALIZABLE = 3
    MASS_MATRIX = 4
    INCONSISTENT_CONSTRAINTS = 5
    NON_FINITE = 6
    BLOWUP = 7
    DRIFT = 8

    @classmethod
    def _missing_(cls, value: object) -> Status:
        raise _errors.ArgumentError(
            f"{value!r:.60} is not a ukdyn status code; the codes are "
            f"{sorted(int(m) for m in cls)} ({', '.join(m.name for m in cls)})"
        )

    @property
    def success(self) -> bool:
        """True for :attr:`SUCCESS` only."""
        return self is Status.SUCCESS

    @property
    def diverged(self) -> bool:
        """True for the members that mean the run grew without bound or left its constraints/plan."""
        return self in (Status.DIVERGED, Status.BLOWUP, Status.DRIFT)

    @property
    def message(self) -> str:
        """What the status means (one sentence, no run-specific numbers)."""
        return _TEXT[self][0]

    @property
    def hint(self) -> str:
        """What to try next (empty for :attr:`SUCCESS`)."""
        return _TEXT[self][1]

    @property
    def exception(self) -> type[Exception]:
        """The ukdyn exception class of this failure (:class:`ukdyn.UkdynError` for SUCCESS)."""
        return _EXCEPTION[self]


_TEXT: dict[Status, tuple[str, str]] = {
    Status.SUCCESS: ("the run finished", ""),
    Status.FAILED: (
        "the run stopped on a numerical failure",
        "read the message for the time and the cause; the dynamics may be singular there (check "
        "the controller near that time), or try a smaller dt (method='Radau' for stiff problems)",
    ),
    Status.DIVERGED: (
        "the closed loop diverged: it left the plan by more than divergence_error, or demanded an input beyond divergence_torque",
        "try a smaller initial error or disturbance, gentler gains, a smaller dt, or a larger "
        "divergence_error if the excursion is expected",
    ),
    Status.TRACKING_MASS_MATRIX: (
        "the mass matrix of the tracking law is not positive definite",
        "check the model parameters of the law (masses, inertias) and the configuration at that time",
    ),
    Status.SINGULAR_CONFIGURATION: (
        "the tracking constraints A_t q'' = b_t are inconsistent: the prescribed motion needs an unbounded control force here",
        "choose a trajectory that avoids this configuration (Eq. (79))",
    ),
    Status.UNREALIZABLE: (
        "the actuators cannot produce the required control force (B_u u ≠ Q_t)",
        "add the underactuation constraint (UEP) or prescribe fewer coordinates",
    ),
    Status.MASS_MATRIX: (
        "the mass matrix of the plant is not positive definite",
        "check the parameters and the configuration at that time (the compiled path has no "
        "singular-mass augmentation; use ukdyn.simulate)",
    ),
    Status.INCONSISTENT_CONSTRAINTS: (
        "the physical constraints A q'' = b of the plant are inconsistent",
        "remove redundant or contradictory constraints, or start on the constraint manifold",
    ),
    Status.NON_FINITE: ("the state became NaN/inf", "try a smaller dt"),
    Status.BLOWUP: (
        "the state blew up: ||z|| grew beyond blowup times max(1, ||z0||)",
        "the explicit Runge-Kutta step is unstable for these dynamics: try a smaller dt (or an "
        "adaptive method such as method='RK45' in ukdyn.simulate)",
    ),
    Status.DRIFT: (
        "constraint drift: max |f - f0| or |g - g0| grew beyond drift_tol",
        "try a smaller dt, or constraint stabilization (ukdyn.systems.stabilization), or a larger drift_tol",
    ),
}

_EXCEPTION: dict[Status, type[Exception]] = {
    Status.SUCCESS: _errors.UkdynError,
    Status.FAILED: _errors.UkdynError,
    Status.DIVERGED: _errors.DivergenceError,
    Status.TRACKING_MASS_MATRIX: _errors.MassMatrixError,
    Status.SINGULAR_CONFIGURATION: _errors.SingularConfigurationError,
    Status.UNREALIZABLE: _errors.UnrealizableTrajectoryError,
    Status.MASS_MATRIX: _errors.MassMatrixError,
    Status.INCONSISTENT_CONSTRAINTS: _errors.InconsistentConstraintsError,
    Status.NON_FINITE: _errors.NonFiniteError,
    Status.BLOWUP: _errors.DivergenceError,
    Status.DRIFT: _errors.DivergenceError,
}

INPUT_ERRORS: tuple[type[Exception], ...] = (
    _errors.ArgumentError,
    _errors.ShapeError,
    _errors.ModelError,
    _errors.ExpressionError,
)
"""ukdyn errors that mean bad input (also when met during a run, e.g. a controller's wrong shape): raised."""

RUN_TIME_ERRORS: tuple[type[Exception], ...] = (_errors.UkdynError, np.linalg.LinAlgError, FloatingPointError, OverflowError)
"""Exceptions that end a run with a failure status (except those of :data:`INPUT_ERRORS`)."""

# most specific first: DivergenceError is a NonFiniteError
_BY_EXCEPTION: tuple[tuple[type[Exception], Status], ...] = (
    (_errors.DivergenceError, Status.BLOWUP),
    (_errors.NonFiniteError, Status.NON_FINITE),
    (_errors.MassMatrixError, Status.MASS_MATRIX),
    (_errors.SingularConfigurationError, Status.SINGULAR_CONFIGURATION),
    (_errors.UnrealizableTrajectoryError, Status.UNREALIZABLE),
    (_errors.InconsistentConstraintsError, Status.INCONSISTENT_CONSTRAINTS),
)


def status_of_exception(exc: BaseException) -> Status | None:
    """The status a run ends with when ``exc`` is raised during it; None when it must propagate.

    Parameters
    ----------
    exc : BaseException
        An exception raised while the run was integrating.

    Returns
    -------
    Status or None
        None for bad input (:data:`INPUT_ERRORS`) and for exceptions that ukdyn did not raise on
        purpose (a bug in a user's controller); :attr:`Status.FAILED` for a run-time failure
        without a more specific member.
    """
    if isinstance(exc, INPUT_ERRORS) or not isinstance(exc, RUN_TIME_ERRORS):
        return None
    for cls, st in _BY_EXCEPTION:
        if isinstance(exc, cls):
            return st
    return Status.FAILED
