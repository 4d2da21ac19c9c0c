"""Forward dynamics of a constrained system and its explicit ODE, Eqs. (19)–(27), (89)–(92)."""

from __future__ import annotations

from typing import Any, Callable, Protocol

import numpy as np

from .errors import ArgumentError, NonFiniteError, ShapeError, UkdynError
from .model import MechanicalSystem, NumericSystem, as_numeric
from .udwadia_kalaba import InconsistencyPolicy, UKResult, udwadia_kalaba
from .validation import as_float, as_float_array, as_tolerance, refuses_text

__all__ = ["forward_dynamics", "state_function", "call_controller", "is_sampled", "Controller"]

Controller = Callable[[float, np.ndarray, np.ndarray], np.ndarray]


class SampledController(Protocol):
    """A sampled (digital) controller, as :func:`is_sampled` recognises it."""

    def sample(self, t: float, q: np.ndarray, qd: np.ndarray, **kwargs: Any) -> Any:
        """The correction to hold over the next step, from the state at the sampling instant t."""

    def apply(self, t: float, held: Any) -> np.ndarray:
        """The input u at time t while ``held`` is held."""


"""A control law ``u = controller(t, q, qd)`` returning the n_u inputs of Eq. (29)."""


def _state(system: NumericSystem, q: object, qd: object) -> tuple[np.ndarray, np.ndarray]:
    q = as_float_array(q, "q", finite=False).reshape(-1)
    qd = as_float_array(qd, "qd", finite=False).reshape(-1)
    n = system.n
    if q.shape != (n,) or qd.shape != (n,):
        raise ShapeError(f"{system.name}: q and qd must have shape ({n},), got {q.shape} and {qd.shape}")
    if not (np.all(np.isfinite(q)) and np.all(np.isfinite(qd))):
        raise NonFiniteError(f"{system.name}: state contains NaN or inf: q = {q}, qd = {qd}")
    return q, qd


def forward_dynamics(
    system: MechanicalSystem | NumericSystem,
    t: float,
    q: np.ndarray,
    qd: np.ndarray,
    *,
    u: np.ndarray | None = None,
    extra_force: np.ndarray | None = None,
    rtol: float | None = None,
    on_inconsistent: InconsistencyPolicy = "raise",
) -> UKResult:
    """Constrained acceleration and constraint forces at one state.

    Solves M q'' = Q_b + B_u u + Q_extra + Q_c with the physical constraints of
    ``system`` by the Udwadia–Kalaba equations (22)–(27).

    Parameters
    ----------
    system : MechanicalSystem or NumericSystem
    t : float
    q, qd : ndarray, shape (n,)
    u : ndarray, shape (n_u,), optional
        Actuator inputs; adds Q_u = B_u u (Eq. (29), (59)).
    extra_force : ndarray, shape (n,), optional
        Any further generalized force.
    rtol, on_inconsistent
        Passed to :func:`ukdyn.udwadia_kalaba`.

    Returns
    -------
    UKResult
    """
    sysn = as_numeric(system)
    q, qd = _state(sysn, q, qd)
    t = as_float(t, "time t")
    rtol = as_tolerance(rtol, "rtol")
    terms = sysn.evaluate(t, q, qd)
    Q = terms.Q
    if u is not None:
        B = sysn.input_influence(t, q)
        u = as_float_array(u, "inputs u").reshape(-1)
        if u.shape != (B.shape[1],):
            raise ShapeError(f"{sysn.name}: u must have shape ({B.shape[1]},), got {u.shape}")
        Q = Q + B @ u
    if extra_force is not None:
        ef = as_float_array(extra_force, "extra_force").reshape(-1)
        if ef.shape != (sysn.n,):
            raise ShapeError(f"extra_force must have shape ({sysn.n},), got {ef.shape}")
        Q = Q + ef
    return udwadia_kalaba(terms.M, Q, terms.A, terms.b, rtol=rtol, groups=terms.groups, on_inconsistent=on_inconsistent)


def is_sampled(controller: object) -> bool:
    """True for a sampled (digital) controller: one with ``sample(t, q, qd) -> held`` and
    ``apply(t, held) -> u``, like :class:`ukdyn.control.SampledFeedback`.

    Parameters
    ----------
    controller : object
        Any object; only its ``sample`` and ``apply`` attributes are looked at.
    """
    return callable(getattr(controller, "sample", None)) and callable(getattr(controller, "apply", None))


def uncallable_law_hint(obj: object) -> str:
    """The hint appended to a "must be callable" error when ``obj`` is a tracking law that was not
    bound to its reference (a :class:`~ukdyn.TrackingLaw`, :class:`~ukdyn.NumericTrackingLaw` or
    :class:`~ukdyn.TrackingDerivation`); ``""`` for any other object.

    Parameters
    ----------
    obj : object
        The object that was passed where a callable ``(t, q, qd) -> u`` was needed.
    """
    # lazy: the tracking modules sit above dynamics
    from .inverse import TrackingLaw
    from .tracking_derivation import TrackingDerivation
    from .tracking_numeric import NumericTrackingLaw

    if not isinstance(obj, (TrackingLaw, NumericTrackingLaw, TrackingDerivation)):
        return ""
    return (
        f" (a {type(obj).__name__} is not a controller: bind the law to its reference, "
        "FastLaw(law, plan.reference) or law.controller(plan.reference) for a TrackingLaw, "
        "TrackingController(law, plan.reference) for a NumericTrackingLaw, "
        "TrackingController(NumericTrackingLaw(derivation), plan.reference) for a TrackingDerivation)"
    )


def call_controller(controller: Controller | None, t: float, q: np.ndarray, qd: np.ndarray) -> np.ndarray | None:
    """u = controller(t, q, qd); an exception from user code gets a note with t and the state."""
    if controller is None:
        return None
    try:
        return controller(t, q, qd)
    except UkdynError:
        raise
    except Exception as exc:
        exc.add_note(
            f"ukdyn: raised by the controller at t = {t:.6g}, q = {np.asarray(q).tolist()}, qd = {np.asarray(qd).tolist()}"
        )
        raise


@refuses_text()
def state_function(
    system: MechanicalSystem | NumericSystem,
    *,
    controller: Controller | None = None,
    rtol: float | None = None,
) -> Callable[[float, np.ndarray], np.ndarray]:
    """The explicit first-order ODE z' = N(z, t) of Eqs. (91)–(92).

    Parameters
    ----------
    system : MechanicalSystem or NumericSystem
    controller : callable ``(t, q, qd) -> u``, optional
        Inputs fed back through B_u at every evaluation (every RK stage).
    rtol : float, optional
        Pseudoinverse tolerance of the Udwadia–Kalaba solve.

    Returns
    -------
    callable ``N(t, z) -> ndarray (2n,)``
    """
    sysn = as_numeric(system)
    n = sysn.n
    if controller is not None and not callable(controller):
        raise ArgumentError(f"controller must be callable (t, q, qd) -> u, got {type(controller).__name__}")
    rtol = as_tolerance(rtol, "rtol")

    def N(t: float, z: np.ndarray) -> np.ndarray:
        q, qd = z[:n], z[n:]
        u = call_controller(controller, t, q, qd)
        res = forward_dynamics(sysn, t, q, qd, u=u, rtol=rtol)
        return np.concatenate([qd, res.qdd])

    return N
