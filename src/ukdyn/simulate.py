"""simulate(...) -> SimulationResult: the constrained ODE of Eq. (92) integrated in time."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any, Callable, cast

import numpy as np

from .divergence import DEFAULT_BLOWUP, DEFAULT_DRIFT_TOL, Divergence, DivergenceMonitor
from .dynamics import (
    Controller,
    SampledController,
    _state,
    call_controller,
    forward_dynamics,
    is_sampled,
    state_function,
    uncallable_law_hint,
)
from .errors import ArgumentError, ConstraintError, NonFiniteError, UkdynError
from .integrators import RK4, ButcherTableau, integrate_fixed_step
from .model import MechanicalSystem, NumericSystem, as_numeric
from .results import TimeHistory
from .status import Status, status_of_exception
from .validation import as_bool, as_float, as_positive_float, as_tolerance, refuses_text, time_steps

__all__ = ["SimulationResult", "simulate", "time_grid"]

_SCIPY_METHODS = ("RK45", "RK23", "DOP853", "Radau", "BDF", "LSODA")


@dataclass(frozen=True, eq=False, kw_only=True)
class SimulationResult(TimeHistory):
    """Time histories of one simulation (time-major arrays).

    Attributes
    ----------
    t : ndarray, shape (N+1,)
    q, qd, qdd : ndarray, shape (N+1, n)
    lam : ndarray, shape (N+1, n_c)
        Lagrange multipliers of the physical constraints, Eq. (20).
    Qc : ndarray, shape (N+1, n)
        Physical constraint force, Eq. (26).
    u : ndarray, shape (N+1, n_u) or None
        Inputs applied by the controller.
    residual_f : ndarray, shape (N+1, n_f) or None
        Holonomic constraint values f(q, t) (position drift).
    residual_g : ndarray, shape (N+1, n_v) or None
        Velocity-level residuals (f_q q' + f_t and g(q, q', t)).
    residual_acc : ndarray, shape (N+1,)
        ||A q'' - b|| at each grid point.
    status : Status
        :class:`ukdyn.status.Status` (an IntEnum): 0 on success; on failure the arrays end at
        the last grid point that could be evaluated.  ``BLOWUP`` (7) / ``DRIFT`` (8): the run
        diverged (state blow-up or constraint drift beyond the tolerances of :func:`simulate`),
        the arrays end at the grid point where it was detected and ``info["divergence"]`` holds
        its time, quantity, value and limit; ``FAILED`` (-1) an adaptive scipy method stopped;
        the members of the run-time errors (``SINGULAR_CONFIGURATION``, ``MASS_MATRIX``,
        ``NON_FINITE``, ...) a failure of the dynamics during the run.
    message : str
        What happened and, on failure, what to try.
    method : str
        Name of the integration method that produced the run.
    coordinate_names : tuple of str
        Names of the coordinates q, in column order.
    input_names : tuple of str
        Names of the inputs u, in column order.
    info : dict
        Further diagnostics of the run (``"divergence"`` when it diverged; the Lie-group
        integrator of :mod:`ukdyn.multibody` stores ``nq``, ``nv`` and the configuration names).
    """

    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    lam: np.ndarray
    Qc: np.ndarray
    u: np.ndarray | None
    residual_f: np.ndarray | None
    residual_g: np.ndarray | None
    residual_acc: np.ndarray
    method: str
    coordinate_names: tuple[str, ...] = ()
    input_names: tuple[str, ...] = ()
    info: dict = field(default_factory=dict)

    @property
    def z(self) -> np.ndarray:
        """State z = [q; q'] (Eq. (91)), shape (N+1, 2n)."""
        return np.hstack([self.q, self.qd])


def time_grid(t_final: float, dt: float, *, t0: float = 0.0) -> int:
    """Number of steps N = T/Δt of Eq. (93), checking that T is a multiple of Δt.

    Raises
    ------
    ArgumentError
        (a ValueError) For text, non-positive or non-finite Δt or T, T not a
        multiple of Δt, or more than :data:`ukdyn.validation.MAX_STEPS` steps
        (see :func:`ukdyn.validation.time_steps`).
    """
    return time_steps(t_final, dt, t0=t0)


@refuses_text(text=("method",))
def simulate(
    system: MechanicalSystem | NumericSystem,
    q0: np.ndarray,
    qd0: np.ndarray,
    *,
    t_final: float,
    dt: float,
    t0: float = 0.0,
    method: str | ButcherTableau = "rk4",
    controller: Controller | None = None,
    rtol: float | None = None,
    ode_rtol: float = 1e-9,
    ode_atol: float = 1e-11,
    progress: Callable[[int, int], None] | None = None,
    check_initial: bool = True,
    initial_atol: float = 1e-8,
    drift_tol: float | None = DEFAULT_DRIFT_TOL,
    blowup: float | None = DEFAULT_BLOWUP,
) -> SimulationResult:
    """Simulate a constrained (and possibly controlled) mechanical system.

    Parameters
    ----------
    system : MechanicalSystem or NumericSystem
    q0, qd0 : ndarray, shape (n,)
        Initial conditions of Eq. (11).
    t_final, dt : float
        Final time T and output step Δt (the fixed step for RK methods), Eq. (93).
    t0 : float
    method : {"rk4"} or ButcherTableau or one of scipy's solve_ivp methods
        ``"rk4"`` is the classical fixed-step RK4 of Eqs. (94)–(95).  scipy
        methods are adaptive and report on the grid t0 + i Δt.
    controller : callable ``(t, q, qd) -> u``, optional
        Evaluated at every stage from the current state.  A sampled controller
        (with ``sample`` and ``apply``, e.g. :class:`ukdyn.control.SampledFeedback`)
        is sampled at every grid point t0 + i Δt and applied with the held
        correction in between (fixed-step methods only).
    rtol : float, optional
        Pseudoinverse tolerance of the Udwadia–Kalaba solve.
    ode_rtol, ode_atol : float
        Tolerances of adaptive scipy methods.
    progress : callable ``(done, total)``, optional
        Called about 100 times during a fixed-step run.
    check_initial : bool
        Refuse initial conditions that violate the constraints (enforced or
        monitored): |f(q0, t0)| and |f_q q'0 + f_t|, |g(q0, q'0, t0)| must not
        exceed ``initial_atol`` scaled by max(1, ||q0||) resp. max(1, ||q'0||).
        The index-one form only keeps f'' = 0 and g' = 0, so a violated
        constraint stays violated for the whole run.
    initial_atol : float
    drift_tol : float or None
        Constraint drift that ends the run with status ``DRIFT`` (8): at every grid
        point, max |f(q, t) - f(q0, t0)| must not exceed
        ``drift_tol * max(1, ||q0||)`` and max |g(q, q', t) - g(q0, q'0, t0)|
        (velocity level, f_q q' + f_t included) not ``drift_tol * max(1, ||q'0||)``
        (the scales of ``initial_atol``).  Default 1e-2: an RK4 run that
        resolves its dynamics drifts by 1e-8 or less.  None switches it off.
    blowup : float or None
        The run ends with status ``BLOWUP`` (7) when ||z|| exceeds
        ``blowup * max(1, ||z0||)`` (default 1e8), an unstable step.  Must be
        greater than 1; None switches it off.

    Returns
    -------
    SimulationResult
        A failure during the run does not raise (the policy of :mod:`ukdyn.status`, shared with
        :func:`ukdyn.control.rollout` and :meth:`ukdyn.fast.CompiledSystem.rollout`): divergence,
        a singular configuration, an indefinite mass matrix, NaN/inf, ... end the run with the
        :class:`~ukdyn.status.Status` of the failure and a message with its time and what to try;
        the arrays end at the last grid point that could be evaluated (the initial point alone,
        with NaN accelerations, when not even it could; an adaptive scipy method, which keeps no
        partial solution, is rerun up to the last grid point before the failure).  ``result.raise_for_status()`` raises instead.

    Raises
    ------
    ukdyn.errors.UkdynError
        Bad input, before the run: arguments, shapes, an initial state off the constraints;
        also a controller that returns the wrong shape or text during the run (the errors of
        :data:`ukdyn.status.INPUT_ERRORS`).  Exceptions that ukdyn did not raise (a bug in a
        controller) propagate, with a note of the time.
    """
    sysn = as_numeric(system)
    q0, qd0 = _state(sysn, q0, qd0)
    n_steps = time_grid(t_final, dt, t0=t0)
    t0, dt, t_final = float(t0), float(dt), float(t_final)
    rtol = as_tolerance(rtol, "rtol (pseudoinverse tolerance)")
    ode_rtol, ode_atol = as_positive_float(ode_rtol, "ode_rtol"), as_positive_float(ode_atol, "ode_atol")
    initial_atol = as_float(initial_atol, "initial_atol", low=0.0)
    check_initial = as_bool(check_initial, "check_initial")
    if not (
        isinstance(method, ButcherTableau) or (isinstance(method, str) and (method.lower() == "rk4" or method in _SCIPY_METHODS))
    ):
        raise ArgumentError(f"unknown method {str(method)[:40]!r}; use 'rk4', a ButcherTableau, or one of {_SCIPY_METHODS}")
    if progress is not None and not callable(progress):
        raise ArgumentError(f"progress must be callable (done, total), got {type(progress).__name__}")
    if check_initial:
        _check_initial_state(sysn, t0, q0, qd0, initial_atol)
    sampled = is_sampled(controller)
    if controller is not None and not callable(controller) and not sampled:
        hint = uncallable_law_hint(controller)
        raise ArgumentError(
            f"controller must be callable (t, q, qd) -> u or a sampled controller, got {type(controller).__name__}{hint}"
        )
    held: list = [None]  # a sampled controller's correction, held over each step
    if sampled:
        ctl = cast(SampledController, controller)
        controller = lambda tt, qq, qqd: ctl.apply(tt, held[0])  # noqa: E731
    f_raw = state_function(sysn, controller=controller, rtol=rtol)

    last_t = [t0]  # the time of the latest evaluation: where an adaptive run failed

    def f(t: float, z: np.ndarray) -> np.ndarray:
        last_t[0] = t
        try:
            return f_raw(t, z)
        except UkdynError as exc:
            if str(exc).startswith("at t = "):
                raise
            raise type(exc)(f"at t = {t:.6g}: {exc}") from exc

    z0 = np.concatenate([q0, qd0])
    status, message = Status.SUCCESS, "integration finished"
    monitor = DivergenceMonitor(sysn, t0, q0, qd0, drift_tol=drift_tol, blowup=blowup)
    div: Divergence | None = None
    failure: BaseException | None = None  # a run-time error that ended the run (ukdyn.status)
    fixed = isinstance(method, ButcherTableau) or (isinstance(method, str) and method.lower() == "rk4")
    if sampled and not fixed:
        raise ValueError(
            f"the controller is sampled (it has sample() and apply()), which needs a fixed-step "
            f"method with the step as sampling period; got method={method!r}: use 'rk4'"
        )

    def step_hook(tt: float, zz: np.ndarray) -> None:
        try:
            held[0] = ctl.sample(tt, zz[: sysn.n], zz[sysn.n :])
        except UkdynError as exc:
            raise type(exc)(f"at t = {tt:.6g} (sampling the controller): {exc}") from exc

    if fixed:
        tab = method if isinstance(method, ButcherTableau) else RK4
        method_name = tab.name
        rows: list[np.ndarray] = []  # the grid states, to end the run where it diverges or fails
        found: list[Divergence] = []

        def watch(tt: float, zz: np.ndarray) -> None:
            rows.append(zz.copy())
            if monitor.active:
                d = monitor.check(len(rows) - 1, tt, zz)
                if d is not None:
                    found.append(d)
                    raise _Diverged
            if sampled:
                step_hook(tt, zz)

        try:
            t, Z = integrate_fixed_step(f, z0, t0=t0, dt=dt, n_steps=n_steps, tableau=tab, progress=progress, before_step=watch)
        except _Diverged:
            div = found[0]
            Z = np.array(rows)
            t = t0 + dt * np.arange(Z.shape[0])
        except Exception as exc:  # noqa: BLE001 - sorted by status_of_exception: run-time failures end the run
            if status_of_exception(exc) is None:
                raise
            failure = exc
            Z = np.array(rows)
            t = t0 + dt * np.arange(Z.shape[0])
        else:
            if monitor.active:
                try:
                    div = monitor.check(n_steps, float(t[-1]), Z[-1])
                except NonFiniteError as exc:
                    failure = exc
    elif isinstance(method, str) and method in _SCIPY_METHODS:
        from scipy.integrate import solve_ivp

        method_name = method
        grid = t0 + dt * np.arange(n_steps + 1)
        grid[-1] = min(grid[-1], t_final)

        def run_ivp(t_eval: np.ndarray) -> Any:
            return solve_ivp(f, (t0, float(t_eval[-1])), z0, method=method, t_eval=t_eval, rtol=ode_rtol, atol=ode_atol)

        try:
            sol = run_ivp(grid)
        except Exception as exc:  # noqa: BLE001 - as in the fixed-step branch
            if status_of_exception(exc) is None:
                raise
            failure = exc
            # an adaptive method keeps no partial solution: recompute up to the last grid point
            # before the failure (the same steps, the last one shortened); t0 alone if that fails too
            keep = grid[grid < last_t[0]]
            sol = None
            if keep.size >= 2:
                try:
                    sol = run_ivp(keep)
                except Exception as again:  # noqa: BLE001
                    if status_of_exception(again) is None:
                        raise
            if sol is None or not sol.success:
                sol = None
        if sol is None:
            t, Z = grid[:1], z0[None, :]
        else:
            t, Z = sol.t, sol.y.T
        if monitor.active:
            for i in range(t.shape[0]):
                try:
                    div = monitor.check(i, float(t[i]), Z[i])
                except NonFiniteError as exc:
                    failure = failure or exc
                    break
                if div is not None:
                    t, Z = t[: i + 1], Z[: i + 1]
                    failure = None  # the divergence came first
                    break
        if sol is not None and failure is None:
            if not sol.success:
                status = Status.FAILED
                message = (
                    f"{method} stopped at t = {t[-1] if t.size else t0:.6g}: {sol.message}. "
                    "The dynamics may be singular there (check the controller near that time), "
                    "or try method='rk4' with a smaller dt, or method='Radau' for stiff problems"
                )
    else:
        raise ValueError(f"unknown method {method!r}; use 'rk4', a ButcherTableau, or one of {_SCIPY_METHODS}")
    finite = np.all(np.isfinite(Z), axis=1)
    if not np.all(finite):
        bad = int(np.argmax(~finite))
        if failure is None:
            failure = NonFiniteError(f"state became NaN/inf at t = {t[bad]:.6g}; try a smaller dt")
        t, Z = t[:bad], Z[:bad]
    record_hook: Callable[[int], None] | None = None
    if sampled:

        def record_hook(i: int) -> None:
            step_hook(t[i], Z[i])

    if failure is not None:
        return _record_failed(sysn, t, Z, controller, rtol, monitor, failure, method_name, record_hook, t0, z0)
    if div is not None:
        return _record_diverged(sysn, t, Z, controller, rtol, monitor, div, dt, method_name, record_hook)
    rf, rg = monitor.residuals(t.shape[0])
    return _record(sysn, t, Z, controller, rtol, status, message, method_name, before=record_hook, rf=rf, rg=rg)


class _Diverged(Exception):
    """Ends the fixed-step loop at the grid point where the run diverged (never leaves simulate)."""


def _record_diverged(
    sysn: NumericSystem,
    t: np.ndarray,
    Z: np.ndarray,
    controller: Controller | None,
    rtol: float | None,
    monitor: DivergenceMonitor,
    div: Divergence,
    dt: float,
    method: str,
    before: Callable[[int], None] | None,
) -> SimulationResult:
    """The result up to and including the diverged grid point (without it when it cannot be evaluated)."""
    message = monitor.message(div, dt=dt, method=method)
    try:
        rf, rg = monitor.residuals(t.shape[0])
        res = _record(sysn, t, Z, controller, rtol, div.status, message, method, before=before, rf=rf, rg=rg)
    except UkdynError as exc:
        rf, rg = monitor.residuals(t.shape[0] - 1)
        message += f" (the diverged state itself cannot be evaluated: {exc})"
        res = _record(sysn, t[:-1], Z[:-1], controller, rtol, div.status, message, method, before=before, rf=rf, rg=rg)
    info = {**res.info, "divergence": dataclasses.asdict(div)}
    return dataclasses.replace(res, info=info)


def _record_failed(
    sysn: NumericSystem,
    t: np.ndarray,
    Z: np.ndarray,
    controller: Controller | None,
    rtol: float | None,
    monitor: DivergenceMonitor,
    exc: BaseException,
    method: str,
    before: Callable[[int], None] | None,
    t0: float,
    z0: np.ndarray,
) -> SimulationResult:
    """The result of a run ended by a run-time error: the grid points that can be evaluated.

    A grid state at which the dynamics fail (the failing step started there) is dropped; when
    none is left, the initial point alone with NaN accelerations and forces.
    """
    st = status_of_exception(exc) or Status.FAILED
    for rows in (t.shape[0], t.shape[0] - 1):
        if rows < 1:
            break
        try:
            rf, rg = monitor.residuals(rows)
            res = _record(sysn, t[:rows], Z[:rows], controller, rtol, st, "", method, before=before, rf=rf, rg=rg)
        except Exception as again:  # noqa: BLE001 - the failing state itself: drop it
            if status_of_exception(again) is None:
                raise
            continue
        break
    else:
        rows = 0
    end = float(res.t[-1]) if rows >= 1 else t0
    message = (
        f"the run failed ({type(exc).__name__}): {exc}. The result ends at t = {end:.6g}, the last grid "
        f"point that could be evaluated. {st.hint[:1].upper()}{st.hint[1:]}"
    )
    if rows >= 1:
        return dataclasses.replace(res, message=message)
    n = sysn.n
    n_c = sum(int(k) for _, k in sysn.groups)
    nan = np.full((1, n), np.nan)
    rf0, rg0 = monitor.residuals(1)
    return SimulationResult(
        t=np.array([t0]),
        q=z0[None, :n].copy(),
        qd=z0[None, n:].copy(),
        qdd=nan,
        lam=np.full((1, n_c), np.nan),
        Qc=nan.copy(),
        u=None,
        residual_f=rf0,
        residual_g=rg0,
        residual_acc=np.full(1, np.nan),
        status=st,
        message=message,
        method=method,
        coordinate_names=sysn.coordinate_names,
        input_names=sysn.input_names,
    )


def _check_initial_state(sysn: NumericSystem, t0: float, q0: np.ndarray, qd0: np.ndarray, atol: float) -> None:
    problems = []
    if sysn.position_residual is not None:
        f = np.asarray(sysn.position_residual(t0, q0), dtype=float).reshape(-1)
        tol = atol * max(1.0, float(np.linalg.norm(q0)))
        if f.size and np.max(np.abs(f)) > tol:
            problems.append(f"position constraints f(q0) = {f.tolist()} (tolerance {tol:.1e})")
    if sysn.velocity_residual is not None:
        g = np.asarray(sysn.velocity_residual(t0, q0, qd0), dtype=float).reshape(-1)
        tol = atol * max(1.0, float(np.linalg.norm(qd0)))
        if g.size and np.max(np.abs(g)) > tol:
            problems.append(f"velocity-level constraints (f_q q' + f_t, g) = {g.tolist()} (tolerance {tol:.1e})")
    if problems:
        raise ConstraintError(
            f"{sysn.name}: the initial state violates the constraints: "
            + "; ".join(problems)
            + f". q0 = {q0.tolist()}, qd0 = {qd0.tolist()}. The index-one form (Eqs. 13-17) keeps a "
            "violation constant, it never removes it: start on the constraint manifold, or pass "
            "check_initial=False to simulate the violated case on purpose"
        )


def _record(
    sysn: NumericSystem,
    t: np.ndarray,
    Z: np.ndarray,
    controller: Controller | None,
    rtol: float | None,
    status: Status,
    message: str,
    method: str,
    before: Callable[[int], None] | None = None,
    rf: np.ndarray | None = None,
    rg: np.ndarray | None = None,
) -> SimulationResult:
    n = sysn.n
    N = t.shape[0]
    q, qd = Z[:, :n], Z[:, n:]
    qdd = np.empty((N, n))
    Qc = np.empty((N, n))
    lam_rows: list[np.ndarray] = []
    u_rows: list[np.ndarray] = []
    racc = np.empty(N)
    for i in range(N):
        try:
            if before is not None:  # a sampled controller: the input applied from t^i on, as in the run
                before(i)
            u = call_controller(controller, t[i], q[i], qd[i])
            res = forward_dynamics(sysn, t[i], q[i], qd[i], u=u, rtol=rtol)
        except UkdynError as exc:
            raise type(exc)(f"at t = {t[i]:.6g}: {exc}") from exc
        qdd[i] = res.qdd
        Qc[i] = res.Qc
        lam_rows.append(res.lam)
        racc[i] = res.residual
        if u is not None:
            u_rows.append(np.asarray(u, dtype=float))
    # rf, rg: the same values already evaluated by the divergence monitor, when it kept every row
    if rf is None and sysn.position_residual:
        rf = np.array([sysn.position_residual(t[i], q[i]) for i in range(N)])
    if rg is None and sysn.velocity_residual:
        rg = np.array([sysn.velocity_residual(t[i], q[i], qd[i]) for i in range(N)])
    return SimulationResult(
        t=t,
        q=q,
        qd=qd,
        qdd=qdd,
        lam=np.array(lam_rows).reshape(N, -1),
        Qc=Qc,
        u=np.array(u_rows) if u_rows else None,
        residual_f=rf,
        residual_g=rg,
        residual_acc=racc,
        status=status,
        message=message,
        method=method,
        coordinate_names=sysn.coordinate_names,
        input_names=sysn.input_names,
    )
