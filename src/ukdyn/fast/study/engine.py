"""Compiled closed-loop rollouts of the robustness study, with the semantics of :func:`ukdyn.control.rollout`.

:func:`study_kernel` turns one of the study's controllers (a :class:`~ukdyn.control.FastLaw` of a
Plan, a :class:`~ukdyn.control.SampledFeedback` of one or of an :class:`~ukdyn.control.LQRTracking`)
into a :class:`ControllerKernel`: its time-only values (feedforward u_ff, LQR gain schedule K(t),
planned state z_r(t)) tabulated on the half-step grid t0 + j Δt/2, the compiled loop of
:mod:`._engine_src` bound to the compiled plant (:mod:`.plant_kernel`), and the compiled law
(:mod:`.law_kernel`) as the loop's first-class function argument ``law_rhs``: one loop per plant,
compiled once (and kept in numba's disk cache) for every law, each law compiling only its own ``rhs``.
:func:`fast_rollout` runs it with the arguments of :func:`ukdyn.control.rollout` and returns the same
:class:`~ukdyn.control.Rollout` (status at the same step, the states to rounding).
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from ...control.closed_loop import Disturbances, Rollout
from ...control.ekf import ExtendedKalmanFilter
from ...control.linear import LQRTracking
from ...control.plant import FastLaw, ParametricPlant
from ...control.sampled import SampledFeedback
from ...divergence import DEFAULT_BLOWUP
from ...errors import ArgumentError, UkdynError
from ...planning import Plan
from ...simulate import time_grid
from ...status import Status
from ...validation import refuses_text
from .. import cache as _cache
from ..codegen import header
from ..system import available_backends
from . import _engine_src as S
from .law_kernel import LawKernel, compile_law, first_class, law_plan
from .plant_kernel import PlantKernels, compile_plant

__all__ = ["NotCovered", "ControllerKernel", "study_kernel", "fast_rollout", "coverage", "FALLBACKS"]

ENGINE_VERSION = "3"


class NotCovered(UkdynError, ValueError):
    """A controller or a perturbation that the compiled study engine does not run (use the Python rollout)."""


@dataclass(frozen=True, eq=False)
class ControllerKernel:
    """A study controller ready for the compiled loop (built by :func:`study_kernel`).

    Attributes
    ----------
    name : str
        Kind of the controller (``"law"``, ``"sampled-law"``, ``"sampled-lqr"``).
    kind : int
        The loop's code of that kind (:mod:`._engine_src`).
    run : callable
        The compiled loop (``rollout_kernel``) of the plant's engine module.
    law_rhs : object
        The loop's ``law_rhs`` argument: the law's ``rhs`` as a numba first-class function
        (:attr:`LawKernel.entry`), the engine's placeholder ``_no_law_rhs`` (same signature) for a
        controller without a compiled law; plain functions on the Python backend.
    plant : PlantKernels
    law : LawKernel or None
    tables : dict of str to ndarray
        ``FF`` (J, n_u) feedforward of a sampled controller, ``UFL`` (J, n_u), ``KT`` (J, n_u, 2n),
        ``ZR`` (J, 2n) of the LQR, ``SPD`` (J,) planned speed, ``TAB``/``PRM`` of a ported controller,
        ``BPRM`` of a correction bound; J = 2 (N + d_c) + 1 rows on the half-step grid.
    t0, dt : float
    N : int
    delay : int
        Declared delay d_c of a sampled controller (its lead and prediction), 0 otherwise.
    sampled, has_ff : bool
    bflag : int
        0 without a correction bound.
    """

    name: str
    kind: int
    run: Callable[..., Any]
    law_rhs: Any
    plant: PlantKernels
    law: LawKernel | None
    tables: dict = field(default_factory=dict)
    t0: float = 0.0
    dt: float = 0.0
    N: int = 0
    delay: int = 0
    sampled: bool = False
    has_ff: bool = False
    bflag: int = 0


# ----------------------------------------------------------------------------- engine modules
_ENGINES: dict[str, Any] = {}


def _ports() -> Any:
    """The module of the controller ports (:mod:`ukdyn.fast.study.controllers`), or None without it."""
    import importlib

    try:
        return importlib.import_module(f"{__package__}.controllers")
    except ImportError:
        return None


def _ports_fingerprint() -> str:
    """SHA-256 of the ports' source: the compiled loop embeds them (a change gives a new engine key)."""
    import inspect

    mod = _ports()
    return "none" if mod is None else hashlib.sha256(inspect.getsource(mod).encode()).hexdigest()


def _engine(plant: PlantKernels, salt: str = "") -> Any:
    """The generated loop module bound to ``plant`` (one per plant and backend, kept in the private cache).

    The law is not part of the module: :func:`rollout_kernel` takes it as its argument ``law_rhs``
    (:func:`_law_argument`), so the module's numba cache holds one loop for every law of the plant.
    A non-empty ``salt`` gives another module of the same text (a separately compiled loop, for tests).
    """
    be = plant.backend
    src_body = S.source()
    parts = [ENGINE_VERSION, src_body, plant.key, be, _ports_fingerprint()] + ([salt] if salt else [])
    key = "study_" + hashlib.sha256("\x1f".join(parts).encode()).hexdigest()[:24]
    mod = _ENGINES.get(key)
    if mod is not None:
        return mod
    text = "\n".join(
        [
            f'"""Generated by ukdyn.fast.study.engine (version {ENGINE_VERSION}); plant {plant.key}. Do not edit."""',
            "import math",
            "import numpy as np",
            header(be),
            src_body,
            "",
        ]
    )
    mod = _cache.load_module(key, be) or _cache.write_module(key, be, text) or _cache.memory_module(key, be, text)
    g = mod.__dict__
    g["_plant_rhs"] = plant.rhs
    g["_plant_jac"] = plant.jacobian_z
    g["_plant_cforce"] = plant.constrained_force
    ports = _ports()
    if ports is not None and be == "numba":
        g["_port_law"] = ports.port_law(plant)
        g["_bound_cap"] = ports.bound_cap
        g["_bound_scale"] = ports.bound_scale
    else:
        g["_port_law"] = g["_no_port_law"]
        g["_bound_cap"] = g["_no_bound_cap"]
        g["_bound_scale"] = g["_no_bound_scale"]
    _ENGINES[key] = mod
    return mod


_NO_LAW: dict[str, Any] = {}


def _law_argument(mod: Any, law: LawKernel | None, backend: str) -> Any:
    """The loop's ``law_rhs`` for ``law``: its first-class ``rhs``, or the engine's ``_no_law_rhs`` of
    the same signature (the loop's argument type is then the same for every controller)."""
    if law is not None:
        return law.entry
    key = mod.__name__
    hit = _NO_LAW.get(key)
    if hit is None:
        fn = mod._no_law_rhs
        hit = first_class(fn) if backend == "numba" else fn
        _NO_LAW[key] = hit
    return hit


# ----------------------------------------------------------------------------- tables
def _grid(t0: float, dt: float, J: int) -> np.ndarray:
    """The stage times of the loop on the half-step grid: row 2k = t_k, 2k + 1 = t_k + Δt/2."""
    k = np.arange(J) // 2
    tk = t0 + dt * k
    return np.where(np.arange(J) % 2 == 1, tk + 0.5 * dt, tk)


_STATES: dict[tuple, tuple[Plan, np.ndarray]] = {}


def _plan_states(plan: Plan, t: np.ndarray) -> np.ndarray:
    """z_r(t) = (q_r, q'_r) of :meth:`Plan.state` at the grid times, shape (J, 2n) (memoized per plan and grid)."""
    key = (id(plan), t.size, float(t[0]), float(t[-1]))
    hit = _STATES.get(key)
    if hit is not None and hit[0] is plan:
        return hit[1]
    Z = np.array([np.concatenate(plan.state(float(tt))) for tt in t])
    _STATES[key] = (plan, Z)
    return Z


def _law_table(law: LawKernel, t: np.ndarray, Zr: np.ndarray, nu: int) -> np.ndarray:
    """u of the compiled law on the planned state at the grid times (the sampled feedforward u_ff)."""
    out = np.empty(Zr.shape[1])
    s = law.s0.copy()
    F = np.empty((t.size, nu))
    u = np.empty(nu)
    for j in range(t.size):
        code = law.rhs(float(t[j]), Zr[j], law.p, law.pp, s, out, u)
        if code:
            raise NotCovered(f"the compiled feedforward fails at t = {t[j]:.6g} (code {int(code)})")
        F[j] = u
    return F


def _describe(controller: object) -> str:
    return type(controller).__name__


@refuses_text()
def coverage(controller: object) -> str | None:
    """Why the compiled engine does not run ``controller`` (None when it does).

    Parameters
    ----------
    controller : object
        A controller of the study (:func:`ukdyn.robots.unicycle_robustness.make_controller`).
    """
    if "numba" not in available_backends():
        return "numba is not installed"
    from ...control.baselines import DFLTracking, KanayamaTracking
    from ...control.saturation import CorrectionBound, LateralErrorBound

    ports = _ports()
    if isinstance(controller, FastLaw):
        return None if law_plan(controller) is not None else "a FastLaw not bound to a Plan"
    if type(controller) in (KanayamaTracking, DFLTracking):
        return None if ports is not None else f"{_describe(controller)} (no compiled port)"
    if isinstance(controller, SampledFeedback):
        if controller.bound is not None and (type(controller.bound) is not CorrectionBound or ports is None):
            return "a SampledFeedback with a correction bound (no compiled port)"
        law = controller.law
        ref = getattr(controller.reference_state, "__self__", None)
        if not isinstance(ref, Plan) or getattr(controller.reference_state, "__func__", None) is not Plan.state:
            return "a SampledFeedback whose reference_state is not Plan.state"
        if isinstance(law, FastLaw):
            return None if law_plan(law) is not None else "a FastLaw not bound to a Plan"
        if type(law) is LateralErrorBound and type(law.law) is LQRTracking:
            law = law.law
            if ports is None:
                return "a LateralErrorBound (no compiled port)"
        if type(law) is LQRTracking:
            ff = law.feedforward
            if isinstance(ff, FastLaw) and law_plan(ff) is not None:
                return None
            return "an LQRTracking whose feedforward is not a FastLaw"
        return f"a SampledFeedback of {_describe(law)} (no compiled port)"
    return f"{_describe(controller)} (no compiled port)"


def _lateral_bound_table(
    leb: Any, t: np.ndarray, UFL: np.ndarray, Zref: np.ndarray, KT: np.ndarray, Zr: np.ndarray, n: int, nu: int
) -> tuple[np.ndarray, np.ndarray]:
    """(TAB, PRM) of the ported LQR law in a LateralErrorBound (the layout of the ports' ``lqr_data`` /
    ``port_data``), with u_ff from the compiled feedforward instead of the Python law at every row."""
    ports = _ports()
    speed, zref, gain, nrm, ncol = ports._lqr_cols(n, nu)
    tab = np.empty((t.size, ncol))
    tab[:, ports.LQR_U_FF : speed] = UFL
    tab[:, speed] = [float(np.linalg.norm(z[n : n + 2])) for z in Zr]
    tab[:, zref:gain] = Zref
    tab[:, gain:nrm] = KT.reshape(t.size, -1)
    tab[:, nrm] = [-math.sin(float(phi)) for phi in Zref[:, 2]]
    tab[:, nrm + 1] = [math.cos(float(phi)) for phi in Zref[:, 2]]
    tab[:, nrm + 2] = [leb.bound(float(tt)) for tt in t]
    prm = np.array([float(ports.PORT_LQR), 0.0, float(n), float(nu), 1.0])
    return tab, prm


_KERNELS: dict[tuple, tuple[object, ControllerKernel]] = {}

FALLBACKS: list[tuple[str, int, int]] = []
"""(kind, code, step) of every rollout that the compiled law stopped and the Python rollout repeated."""


@refuses_text()
def study_kernel(controller: object, plant: ParametricPlant, *, dt: float, N: int, t0: float = 0.0) -> ControllerKernel:
    """The compiled form of one study controller on the grid t0 + k Δt, k = 0..N (memoized per controller).

    Parameters
    ----------
    controller : FastLaw or SampledFeedback
        As :func:`ukdyn.robots.unicycle_robustness.make_controller` builds them.
    plant : ParametricPlant
        The model (nominal parameters) of the laws, the LQR design and the predictions.
    dt : float
        Step Δt (s), the sampling period.
    N : int
        Number of steps.
    t0 : float
        Initial time (s).

    Returns
    -------
    ControllerKernel

    Raises
    ------
    NotCovered
        For a controller the engine does not run (:func:`coverage` says why).
    """
    why = coverage(controller)
    if why is not None:
        raise NotCovered(f"the compiled study engine does not run {why}")
    key = (id(controller), id(plant), float(dt), int(N), float(t0))
    hit = _KERNELS.get(key)
    if hit is not None and hit[0] is controller:
        return hit[1]
    pk = compile_plant(plant)
    nu = plant.n_inputs
    n2 = 2 * plant.n
    tables: dict[str, np.ndarray] = {}
    bflag = 0
    if isinstance(controller, FastLaw):
        law = compile_law(controller, plant)
        J = 2 * N + 1
        name, kind, dc, sampled, has_ff = "law", S.KIND_LAW, 0, False, False
        tables["FF"] = np.zeros((J, nu))
    elif not isinstance(controller, SampledFeedback):  # a ported continuous law (Kanayama, DFL)
        ports = _ports()
        law = None
        J = 2 * N + 1
        name, kind, dc, sampled, has_ff = "port", S.KIND_PORT, 0, False, False
        tables["TAB"], tables["PRM"] = ports.port_data(controller, t0, dt, N)
        tables["FF"] = np.zeros((J, nu))
    else:
        sf = controller
        assert isinstance(sf, SampledFeedback)
        plan = sf.reference_state.__self__  # type: ignore[attr-defined]
        dc = int(sf.delay_steps)
        J = 2 * (N + dc) + 1
        t = _grid(t0, dt, J)
        Zr = _plan_states(plan, t)
        sampled, has_ff = True, True
        if isinstance(sf.law, FastLaw):
            law = compile_law(sf.law, plant)
            name, kind = "sampled-law", S.KIND_SAMPLED_LAW
            tables["FF"] = _law_table(law, t, Zr, nu)
        else:
            leb: Any = None if isinstance(sf.law, LQRTracking) else sf.law  # LateralErrorBound(LQRTracking)
            lqr: Any = sf.law if leb is None else leb.law
            law = None
            ff_law = compile_law(lqr.feedforward, plant)
            Zref = np.array([lqr.reference_state(float(tt)) for tt in t])
            UFL = _law_table(ff_law, t, Zref, nu)
            KT = np.array([lqr.gain(float(tt)) for tt in t])
            # SampledFeedback.feedforward: the law on the planned state (the lateral clip is inactive there)
            tables["FF"] = UFL - np.einsum("jab,jb->ja", KT, Zr - Zref)
            if leb is None:
                name, kind = "sampled-lqr", S.KIND_SAMPLED_LQR
                tables["UFL"] = UFL
                tables["KT"] = np.ascontiguousarray(KT)
                tables["ZR"] = Zref
            else:
                name, kind = "sampled-port", S.KIND_SAMPLED_PORT
                tables["TAB"], tables["PRM"] = _lateral_bound_table(leb, t, UFL, Zref, KT, Zr, plant.n, nu)
        tables["SPD"] = np.array([float(np.linalg.norm(z[plant.n : plant.n + 2])) for z in Zr])
        if sf.bound is not None:
            bflag = 1
            tables["BPRM"] = _ports().bound_params(sf.bound, nu)
    for nm, shape in (("UFL", (J, nu)), ("KT", (J, nu, n2)), ("ZR", (J, n2)), ("SPD", (J,))):
        tables.setdefault(nm, np.zeros(shape))
    tables.setdefault("TAB", np.zeros((1, 1)))
    tables.setdefault("PRM", np.zeros(1))
    tables.setdefault("BPRM", np.zeros(1))
    mod = _engine(pk)
    ck = ControllerKernel(
        name=name,
        kind=kind,
        run=mod.rollout_kernel,
        law_rhs=_law_argument(mod, law, pk.backend),
        plant=pk,
        law=law,
        tables={k: np.ascontiguousarray(v, dtype=float) for k, v in tables.items()},
        t0=float(t0),
        dt=float(dt),
        N=int(N),
        delay=dc,
        sampled=sampled,
        has_ff=has_ff,
        bflag=bflag,
    )
    _KERNELS[key] = (controller, ck)
    return ck


# ----------------------------------------------------------------------------- one rollout
def _pose_sensor(estimator: ExtendedKalmanFilter, n: int) -> tuple[np.ndarray, np.ndarray, int]:
    """Indices, sigma and period of the single pose-type sensor of ``estimator`` (else NotCovered)."""
    if len(estimator.sensors) != 1:
        raise NotCovered("the compiled study engine runs the EKF with one pose sensor only")
    sn = estimator.sensors[0]
    probe = np.arange(2 * n, dtype=float) + 1.0
    y, H = sn.h(0.0, probe)
    idx = np.asarray(np.round(np.asarray(y) - 1.0), dtype=np.int64)
    Hs = np.zeros((idx.size, 2 * n))
    if idx.size:
        Hs[np.arange(idx.size), idx] = 1.0
    if not (np.array_equal(np.asarray(y), probe[idx]) and np.array_equal(np.asarray(H), Hs)):
        raise NotCovered(f"the compiled study engine runs a pose sensor z[idx] only, not {sn.name!r}")
    step = estimator.step
    if getattr(step, "__qualname__", "") != "make_ekf.<locals>.step":
        raise NotCovered("the compiled study engine runs the EKF of ukdyn.control.make_ekf only")
    return idx, np.asarray(sn.sigma, float), int(sn.every)


def _external(external_force: object) -> np.ndarray | None:
    if external_force is None:
        return None
    owner = getattr(external_force, "__self__", None)
    if isinstance(owner, Disturbances) and getattr(external_force, "__func__", None) is Disturbances.external_generalized_force:
        Fx, Fy = map(float, owner.external_force)
        if Fx == 0.0 and Fy == 0.0:
            return None
        return np.array([Fx, Fy, float(owner.force_arm)])
    raise NotCovered("the compiled study engine runs the external force of Disturbances only")


def _message(code: int, k: int, t: float, info: np.ndarray, opts: dict) -> tuple[Status, str]:
    if code == 0:
        return Status.SUCCESS, "closed loop finished"
    st = Status(int(code))
    if st == Status.DIVERGED and info[2] == 1.0:
        text = f"diverged: position error {info[0]:.3g} m > {opts['divergence_error']:.3g} m at t = {t:.6g}"
    elif st == Status.DIVERGED:
        text = f"diverged: demanded input {info[0]:.3g} N m > {opts['divergence_torque']:.1g} at t = {t:.6g}"
    elif st == Status.BLOWUP:
        text = (
            f"the state blew up: ||z|| = {info[0]:.3g} exceeds {info[1]:.3g} (blowup = {opts['blowup']:g} times "
            f"max(1, ||z0||)) at t = {t:.6g}; {Status.BLOWUP.hint}"
        )
    elif st == Status.NON_FINITE:
        text = f"state or input became NaN/inf at t = {t:.6g}"
    else:
        text = f"{st.message} (compiled study engine)"
    return st, f"closed loop failed at t = {t:.6g}: {text}"


@refuses_text()
def fast_rollout(
    plant: ParametricPlant,
    controller: object,
    q0: np.ndarray,
    qd0: np.ndarray,
    *,
    t_final: float,
    dt: float,
    t0: float = 0.0,
    true_parameters: np.ndarray | None = None,
    estimator: ExtendedKalmanFilter | None = None,
    zhat0: np.ndarray | None = None,
    P0: np.ndarray | None = None,
    sensor_noise: np.ndarray | None = None,
    process_force: np.ndarray | None = None,
    torque_limit: float | None = None,
    divergence_torque: float = 1e9,
    external_force: Callable | None = None,
    delay_steps: int = 0,
    measurement_bias: np.ndarray | None = None,
    reference_path: np.ndarray | None = None,
    divergence_error: float | None = None,
    blowup: float | None = DEFAULT_BLOWUP,
) -> Rollout:
    """:func:`ukdyn.control.rollout` in the compiled loop (same arguments, same :class:`Rollout`).

    Parameters
    ----------
    plant : ParametricPlant
    controller : FastLaw or SampledFeedback
        A controller :func:`coverage` accepts.
    q0, qd0 : ndarray, shape (n,)
    t_final, dt, t0 : float
    true_parameters : ndarray, optional
    estimator : ExtendedKalmanFilter, optional
        From :func:`ukdyn.control.make_ekf` with its pose sensor.
    zhat0 : ndarray, optional
    P0 : ndarray, optional
    sensor_noise : ndarray, shape (N+1, m), optional
    process_force : ndarray, shape (N, n), optional
    torque_limit : float, optional
    divergence_torque : float
    external_force : callable, optional
        :meth:`Disturbances.external_generalized_force` of a :class:`Disturbances`.
    delay_steps : int
    measurement_bias : ndarray, optional
    reference_path : ndarray, shape (N+1, 2), optional
    divergence_error : float, optional
    blowup : float or None

    Returns
    -------
    Rollout

    Raises
    ------
    NotCovered
        For a controller or an option the compiled loop does not run.
    """
    if not isinstance(plant, ParametricPlant):
        raise NotCovered(f"the compiled study engine runs a ParametricPlant, got {type(plant).__name__}")
    if isinstance(delay_steps, bool) or not isinstance(delay_steps, (int, np.integer)) or delay_steps < 0:
        raise ArgumentError(f"delay_steps must be an integer >= 0, got {delay_steps!r}")
    d = int(delay_steps)
    n = plant.n
    n2 = 2 * n
    nu = plant.n_inputs
    N = time_grid(t_final, dt, t0=t0)
    t0, dt = float(t0), float(dt)
    ck = study_kernel(controller, plant, dt=dt, N=N, t0=t0)
    z0 = np.concatenate([np.asarray(q0, float).reshape(n), np.asarray(qd0, float).reshape(n)])
    zh0 = z0.copy() if zhat0 is None else np.array(zhat0, dtype=float).reshape(n2)
    p_true = plant.nominal.copy() if true_parameters is None else np.array(true_parameters, dtype=float)
    p_mod = plant.nominal.copy()
    est = estimator is not None
    if est:
        assert estimator is not None
        sidx, sigma, every = _pose_sensor(estimator, n)
        P = np.eye(n2) * 1e-6 if P0 is None else np.array(P0, dtype=float)
        Qd = np.ascontiguousarray(estimator.process_cov, dtype=float)
        m = sidx.size
        noise = np.zeros((N + 1, m)) if sensor_noise is None else np.ascontiguousarray(sensor_noise, dtype=float)
        if noise.shape != (N + 1, m):
            raise ArgumentError(f"sensor_noise must have shape ({N + 1}, {m}), got {noise.shape}")
        bias = np.zeros(m) if measurement_bias is None else np.array(measurement_bias, dtype=float).reshape(m)
    else:
        sidx, sigma, every = np.zeros(1, dtype=np.int64), np.ones(1), 1
        P, Qd, noise, bias = np.zeros((n2, n2)), np.zeros((n2, n2)), np.zeros((1, 1)), np.zeros(1)
    has_w = process_force is not None
    W = np.ascontiguousarray(process_force, dtype=float) if has_w else np.zeros((1, n))
    ext = _external(external_force)
    has_ext = ext is not None
    has_lim = torque_limit is not None
    has_div = reference_path is not None and divergence_error is not None
    RP = np.ascontiguousarray(reference_path, dtype=float) if has_div else np.zeros((1, 2))
    Z = np.full((N + 1, n2), np.nan)
    ZH = np.full((N + 1, n2), np.nan)
    U = np.full((N + 1, nu), np.nan)
    UD = np.full((N + 1, nu), np.nan)
    sat = np.zeros(N + 1, dtype=np.bool_)
    info = np.zeros(4)
    law = ck.law
    lp = law.p if law is not None else np.zeros(1)
    lpp = law.pp if law is not None else np.zeros(1)
    ls = law.s0.copy() if law is not None else np.zeros(2)
    tb = ck.tables
    wants_pending = ck.sampled and ck.delay > 0
    code, k = ck.run(
        ck.kind,
        ck.law_rhs,
        N,
        t0,
        dt,
        d,
        ck.delay,
        wants_pending,
        z0,
        zh0,
        est,
        P,
        Qd,
        p_true,
        p_mod,
        lp,
        lpp,
        ls,
        tb["FF"],
        tb["UFL"],
        tb["KT"],
        tb["ZR"],
        tb["TAB"],
        tb["PRM"],
        ck.has_ff,
        ck.bflag,
        tb["BPRM"],
        tb["SPD"],
        sidx,
        sigma,
        int(every),
        noise,
        bias,
        W,
        has_w,
        ext if has_ext else np.zeros(3),
        has_ext,
        float(torque_limit) if torque_limit is not None else 0.0,
        has_lim,
        RP,
        float(divergence_error) if divergence_error is not None else 0.0,
        has_div,
        float(divergence_torque),
        float(blowup) if blowup is not None else 0.0,
        blowup is not None,
        Z,
        ZH,
        U,
        UD,
        sat,
        info,
    )
    if int(code) > 0 and int(code) not in (Status.NON_FINITE, Status.BLOWUP):
        # the compiled law refused a state (a singular configuration, ...) where the Python law applies its
        # least-squares force and goes on: this run is repeated by the Python rollout (same semantics)
        FALLBACKS.append((ck.name, int(code), int(k)))
        from ...control.closed_loop import rollout

        return rollout(
            plant,
            controller,  # type: ignore[arg-type]
            q0,
            qd0,
            t_final=t_final,
            dt=dt,
            t0=t0,
            true_parameters=true_parameters,
            estimator=estimator,
            zhat0=zhat0,
            P0=P0,
            sensor_noise=sensor_noise,
            process_force=process_force,
            torque_limit=torque_limit,
            divergence_torque=divergence_torque,
            external_force=external_force,
            delay_steps=delay_steps,
            measurement_bias=measurement_bias,
            reference_path=reference_path,
            divergence_error=divergence_error,
            blowup=blowup,
        )
    t = t0 + dt * np.arange(N + 1)
    opts = {
        "divergence_error": divergence_error,
        "divergence_torque": divergence_torque,
        "blowup": blowup,
    }
    status, message = _message(int(code), int(k), float(t[int(k)]), info, opts)
    return Rollout(t=t, z=Z, zhat=ZH, u=U, u_demand=UD, saturated=sat, status=status, message=message)
