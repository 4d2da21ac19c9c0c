"""Domain exceptions of ukdyn.

Every exception subclasses a builtin (``ValueError`` or ``TypeError``) so that
generic handlers keep working, and every message names the offending quantity,
quotes its values and says what to try.
"""

from __future__ import annotations

__all__ = [
    "UkdynError",
    "UnrealizableTrajectoryWarning",
    "ArgumentError",
    "ShapeError",
    "NonFiniteError",
    "DivergenceError",
    "MassMatrixError",
    "ConstraintError",
    "InconsistentConstraintsError",
    "NotLinearInAccelerationError",
    "ModelError",
    "InvalidSystemError",
    "ParameterError",
    "SingularConfigurationError",
    "UnrealizableTrajectoryError",
    "ExpressionError",
    "TextNotAllowedError",
    "PlanningError",
    "OutputExistsError",
    "LinearizationError",
    "OutputPathError",
]


class UkdynError(Exception):
    """Base class of every error raised by ukdyn on purpose."""


class ArgumentError(UkdynError, TypeError, ValueError):
    """An argument has the wrong type or a value outside its domain (text where a
    number belongs, dt <= 0, a tolerance outside [0, 1), too many time steps, ...);
    the message names the argument, the value and what is expected."""


class ShapeError(UkdynError, ValueError):
    """An array has the wrong shape (the message names it and the expected shape)."""


class NonFiniteError(UkdynError, ValueError):
    """A state, an input or a computed quantity contains NaN or infinity."""


class DivergenceError(NonFiniteError):
    """The integration diverged: the state grew beyond its stated bound (a step too large for the dynamics)."""


class MassMatrixError(UkdynError, ValueError):
    """The mass matrix M is not square, not symmetric, indefinite, or singular
    where the constraint control matrix C = [M; A] (Eq. 28) is rank-deficient."""


class ConstraintError(UkdynError, ValueError):
    """A constraint is malformed (wrong variables, wrong level, wrong shape)."""


class InconsistentConstraintsError(ConstraintError):
    """A q'' that satisfies A q'' = b does not exist (Eq. 17); the message gives
    the least-squares residual ||A q'' - b||."""


class NotLinearInAccelerationError(ConstraintError):
    """An acceleration constraint h(q, q', q'', t) is not linear in q'' (Eq. 12)."""


class ModelError(UkdynError, ValueError):
    """A model description is invalid; the message lists every problem found."""


class ParameterError(ModelError, KeyError):
    """A parameter is unknown, misspelled, or has no value."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0]) if self.args else ""


class InvalidSystemError(ModelError):
    """A system description has one or more problems, all of them listed at once.

    ``problems`` holds them (:class:`ukdyn.model.ModelProblem`: the quantity, the
    message, the error type the problem alone would be).  The raised object is
    also an instance of each of those error types (see :func:`invalid_system_error`),
    so a handler for, e.g., :class:`ParameterError` or :class:`ShapeError` still
    catches a model whose only problem is of that kind.
    """

    def __init__(self, message: str, problems: tuple = ()) -> None:
        super().__init__(message)
        self.problems = tuple(problems)

    def __str__(self) -> str:  # KeyError (in a combination with ParameterError) would quote the message
        return str(self.args[0]) if self.args else ""

    def __reduce__(self) -> tuple:  # the combined classes are not importable: rebuild them by their bases
        kinds = tuple(b for b in type(self).__bases__ if b is not InvalidSystemError)
        return (invalid_system_error, (self.args[0] if self.args else "", self.problems, kinds))


_COMBINED: dict[tuple[type, ...], type] = {}


def invalid_system_error(message: str, problems: tuple = (), kinds: tuple[type, ...] = ()) -> InvalidSystemError:
    """An :class:`InvalidSystemError` that is also an instance of every error type in ``kinds``.

    Parameters
    ----------
    message : str
        The whole message (every problem listed).
    problems : tuple
        The problems, stored as ``problems`` on the error.
    kinds : tuple of type
        Error types (subclasses of :class:`UkdynError`) the error must also be.

    Returns
    -------
    InvalidSystemError
    """
    bases = [k for k in dict.fromkeys(kinds) if not issubclass(InvalidSystemError, k)]
    bases = [k for k in bases if not any(o is not k and issubclass(o, k) for o in bases)]
    key = tuple(sorted(bases, key=lambda k: k.__qualname__))
    cls = _COMBINED.get(key)
    if cls is None:
        cls = (
            InvalidSystemError
            if not key
            else type(
                "InvalidSystemError",
                (InvalidSystemError, *key),
                {"__module__": __name__, "__qualname__": "InvalidSystemError", "__doc__": InvalidSystemError.__doc__},
            )
        )
        _COMBINED[key] = cls
    return cls(message, problems)


class SingularConfigurationError(UkdynError, ValueError):
    """The configuration makes a control law or a constraint set genuinely
    singular (not a removable 0/0): the required force is unbounded."""


class UnrealizableTrajectoryError(UkdynError, ValueError):
    """The actuators cannot produce the generalized force a prescribed motion
    needs: B_u u = Q_t has no solution (residual given in the message)."""


class UnrealizableTrajectoryWarning(UserWarning):
    """A study runs a plan its actuators cannot follow (e.g. its feedforward torque exceeds the
    torque limit): the runs go ahead, and are expected to diverge."""


class ExpressionError(UkdynError, ValueError):
    """Text given as a mathematical expression is not accepted by the
    restricted parser (unknown name, forbidden construct, syntax error)."""


class TextNotAllowedError(ExpressionError, ArgumentError):
    """Text was given where SymPy objects or numbers belong (anywhere inside an argument):
    it is refused, never evaluated.  Both an :class:`ExpressionError` and an
    :class:`ArgumentError`; the message names the argument and the element's path."""


class PlanningError(UkdynError, ValueError):
    """A planned path or time law is unusable (e.g. a cusp r'(gamma) = 0 where
    the heading of Eq. (55) is undefined)."""


class OutputExistsError(UkdynError, FileExistsError):
    """An output path already exists (a file, or a non-empty directory without overwrite)."""


class LinearizationError(UkdynError, ValueError):
    """A linearization request cannot be met: e.g. the named independent coordinates and
    speeds do not parametrize the constraint manifold (the message gives the rank)."""


class OutputPathError(UkdynError, OSError):
    """An output path cannot or must not be written: under a file, not writable,
    a protected directory (``.``, home, ``/``, an ancestor of the current
    directory), or a directory that ukdyn did not write and ``overwrite`` would delete."""
