"""numba ports of the study's controllers, equal bit for bit to the Python objects they port.

Ported (the Python classes are unchanged; every port is tested against them):

- :class:`~ukdyn.control.saturation.CorrectionBound` ``.cap`` and ``.scale`` and
  :func:`~ukdyn.control.saturation.authority_scale` (:func:`bound_cap`, :func:`bound_scale`,
  :func:`authority_scale`; parameters from :func:`bound_params`);
- :class:`~ukdyn.control.SampledFeedback`'s ``sample`` and ``apply`` around any law whose value
  the caller computes (:func:`sampled_correction`, :func:`sampled_apply`; feedforward table from
  :func:`sampled_data`);
- :class:`~ukdyn.control.LQRTracking` and :class:`~ukdyn.control.saturation.LateralErrorBound`
  around it, and the sampled correction Δu_k = u(t_k, ẑ_k) − u_ff(t_k) of
  :class:`~ukdyn.control.SampledFeedback` with such a law (:func:`lqr_law`, :func:`lqr_correction`,
  :func:`lqr_sample`; table from :func:`lqr_data`);
- :class:`~ukdyn.control.KanayamaTracking` and :class:`~ukdyn.control.DFLTracking`
  (:func:`kanayama_law`, :func:`dfl_law`; tables from :func:`kanayama_data`, :func:`dfl_data`), with
  the computed-torque inner loop :func:`computed_torque` (Tᵀ B_u u = Tᵀ (M q̈_d − Q)).

Contract
--------
Every kernel is an ``@njit`` function on C-contiguous float64 arrays (row slices ``Z[k]``,
``z[:n]`` and ``buf[a:b].reshape(...)`` are; the products go through ``np.dot``, which needs
contiguous operands) that writes ``out`` and returns a status int (:data:`OK` = 0).  Time-only
data (reference rows, gain schedule, feedforward, the lateral clip, the jerk) are precomputed by
a Python builder ``..._data(obj, t0, h, N) -> (tab, par)`` into a table ``tab`` of shape
(2N + 1, ncol) on the half-step grid of :func:`grid_times`: row j = 2k + (0, 1, 1, 2)[s] serves
stage s of RK4 step k.  Row 2k is the rollout's t_k = t0 + k h,
row 2k + 1 its mid-stage time t_k + h/2 (both exact); stage 3 of step k reads row 2k + 2, whose
time t_{k+1} differs from the rollout's t_k + h by one ulp of t on ~1/4 of the steps (Δt = 5 ms):
the stage-3 input then differs from the Python law's in the last bits (measured on the paper's plans:
up to 8e-14 of max |u| for Kanayama, 5e-13 for DFL, whose gains amplify the ulp of the reference).
Gains and flags are in ``par``; scratch space is ``work`` (float64,
length >= :data:`WORK_SIZE`), so the kernels allocate nothing.

Plant functions: the computed-torque laws take the *outputs* of the plant kernels as arguments
(M (n, n), Q (n,), B_u (n, n_u) of the model at the state the controller sees, nominal
parameters; e.g. ``PlantKernels.mass/forces/input_matrix`` of :mod:`ukdyn.fast.study.plant_kernel`),
not the kernels themselves: no kernel here is specialized per plant, so each compiles once.
:func:`port_law` is the one place that binds plant kernels: it closes over a plant's
``mass``/``forces``/``input_matrix`` and gives an engine a single entry point
``law(t, j, zz, TAB, PRM, u)`` for the Kanayama, DFL and LQR laws (tables from :func:`port_data`),
compiled once per plant.  :func:`bound_cap` and :func:`bound_scale` have the signatures
``(raw, u_ff, speed, par, out)`` and ``(u_ff, du, par, out)``.  Status codes are the values of
:class:`ukdyn.Status`.

Bit-for-bit notes: the matrix products go through ``np.dot`` (the same OpenBLAS kernels as
numpy's ``@``, with their FMA summation order), the 2 × 2 solve replicates LAPACK's ``dgesv``
(partial pivoting, multiplier l = a₁₀ · (1/a₀₀)), ``math.remainder`` is CPython's algorithm, and
the squares that the Python code writes ``x ** 2`` call libm's ``pow`` (the exponent is read from
``par`` at run time; LLVM would turn a constant 2 into x · x, which differs in the last bit for
~0.1 % of x).
"""

from __future__ import annotations

import hashlib
import math
from pathlib import Path
from typing import Any

import numpy as np
from numba import njit

__all__ = [
    "SOURCE_HASH",
    "OK",
    "SINGULAR",
    "NON_FINITE_HEADING",
    "WORK_SIZE",
    "grid_times",
    "bound_params",
    "authority_scale",
    "bound_cap",
    "bound_scale",
    "sampled_data",
    "sampled_correction",
    "sampled_apply",
    "lqr_data",
    "lqr_law",
    "lqr_correction",
    "lqr_sample",
    "computed_torque",
    "kanayama_data",
    "kanayama_law",
    "dfl_data",
    "dfl_law",
    "LQR_U_FF",
    "KAN_COLUMNS",
    "DFL_COLUMNS",
    "PORT_KANAYAMA",
    "PORT_DFL",
    "PORT_LQR",
    "port_data",
    "port_law",
]

SOURCE_HASH = hashlib.sha256(Path(__file__).read_bytes()).hexdigest()[:16]
"""Hash of this module's text: part of the cache key of any disk-cached kernel that calls these
(numba links a callee's machine code into the caller's cache entry)."""

OK = 0
"""Status of a kernel that wrote ``out`` (``Status.SUCCESS``)."""
SINGULAR = -1
"""``Status.FAILED``: the 2 × 2 system Tᵀ B_u u = Tᵀ (M q̈_d − Q) is singular (numpy raises
``LinAlgError``, which ends the Python run with this status)."""
NON_FINITE_HEADING = 6
"""``Status.NON_FINITE``: Kanayama's heading error of an infinite heading (the Python law's
``math.remainder`` raises ``ValueError`` there, which the Python rollout does not catch)."""
WORK_SIZE = 64
"""Length of the scratch array ``work`` every kernel takes."""

# ---------------------------------------------------------------------------------------------
# time grid


def grid_times(t0: float, h: float, N: int) -> np.ndarray:
    """The half-step grid t_j, shape (2N + 1,): t_2k = t0 + k h (the rollout's t_k), t_2k+1 = t_2k + h/2.

    Parameters
    ----------
    t0 : float
        Start time (s).
    h : float
        Step Δt (s), > 0.
    N : int
        Number of steps covered (>= 0).
    """
    if isinstance(N, bool) or not isinstance(N, (int, np.integer)) or N < 0:
        raise ValueError(f"the number of steps N must be an integer >= 0, got {N!r}")
    if not (isinstance(h, (int, float)) and math.isfinite(h) and h > 0):
        raise ValueError(f"the step h must be > 0 and finite (s), got {h!r}")
    t0, h = float(t0), float(h)
    tk = t0 + h * np.arange(int(N) + 1)  # as control.closed_loop.rollout
    out = np.empty(2 * int(N) + 1)
    out[0::2] = tk
    out[1::2] = tk[:-1] + 0.5 * h  # integrators.rk4_step: t + 0.5 * h
    return out


# ---------------------------------------------------------------------------------------------
# small exact helpers


@njit
def _py_min(a: float, b: float) -> float:  # pragma: no cover - compiled
    """Python's ``min(a, b)``: a unless b < a."""
    return b if b < a else a


@njit
def _py_max(a: float, b: float) -> float:  # pragma: no cover - compiled
    """Python's ``max(a, b)``: a unless b > a."""
    return b if b > a else a


@njit
def _np_clip(x: float, lo: float, hi: float) -> float:  # pragma: no cover - compiled
    """``np.clip(x, lo, hi)`` for floats: NaN in any argument gives NaN."""
    if x != x or lo != lo or hi != hi:
        return math.nan
    if x < lo:
        x = lo
    if x > hi:
        x = hi
    return x


@njit
def _remainder(x: float, y: float) -> float:  # pragma: no cover - compiled
    """CPython's ``math.remainder`` for finite x, y != 0 (and NaN for NaN x); callers check inf."""
    if x != x:
        return x
    absx, absy = abs(x), abs(y)
    m = np.fmod(absx, absy)
    c = absy - m
    if m < c:
        r = m
    elif m > c:
        r = -c
    else:
        r = m - 2.0 * np.fmod(0.5 * (absx - m), absy)
    return math.copysign(1.0, x) * r


@njit
def _solve2(a00: float, a01: float, a10: float, a11: float, b0: float, b1: float, out: np.ndarray) -> int:  # pragma: no cover
    """LAPACK dgesv of a 2 × 2 system (OpenBLAS getf2 + trsv, the arithmetic of ``np.linalg.solve``)."""
    if abs(a10) > abs(a00):  # idamax: the first of equal magnitudes
        a00, a01, a10, a11 = a10, a11, a00, a01
        b0, b1 = b1, b0
    if a00 == 0.0:
        return SINGULAR
    l10 = a10 * (1.0 / a00)
    u11 = a11 - l10 * a01
    if u11 == 0.0:
        return SINGULAR
    y1 = b1 - l10 * b0
    x1 = y1 / u11
    out[1] = x1
    out[0] = (b0 - a01 * x1) / a00
    return OK


# ---------------------------------------------------------------------------------------------
# CorrectionBound

_B_NU, _B_CAPS, _B_CHAN, _B_LIM, _B_LIMIT, _B_MARGIN, _B_REL, _B_SPD, _B_V0, _B_TWO = range(10)
_B_HEAD = 10


def bound_params(bound: Any, n_u: int = 2) -> np.ndarray:
    """``par`` of :func:`bound_cap` / :func:`bound_scale` for a :class:`~ukdyn.control.saturation.CorrectionBound`.

    Layout: [n_u, has caps, has channels, has limit, limit, margin, ρ, has v_0, v_0, 2,
    caps (n_u), V (n_u², row-major), V⁻¹ (n_u²)]; ``None`` gives a bound that does nothing
    (the correction as the law gives it, as :class:`~ukdyn.control.SampledFeedback` without ``bound``).

    Parameters
    ----------
    bound : CorrectionBound or None
        The Python bound.
    n_u : int
        Number of inputs (used when ``bound`` has no caps or channels).
    """
    from ...control.saturation import CorrectionBound

    if bound is not None and not isinstance(bound, CorrectionBound):
        raise TypeError(f"bound must be a CorrectionBound or None, got {type(bound).__name__}")
    if bound is not None and bound.channels is not None:
        n_u = int(np.asarray(bound.channels).shape[0])
    elif bound is not None and bound.caps is not None:
        n_u = int(np.asarray(bound.caps).size)
    if isinstance(n_u, bool) or not isinstance(n_u, (int, np.integer)) or not 1 <= n_u <= 4:
        raise ValueError(f"n_u must be an integer in 1..4 (the scratch space holds four inputs), got {n_u!r}")
    par = np.zeros(_B_HEAD + n_u + 2 * n_u * n_u)
    par[_B_NU], par[_B_MARGIN], par[_B_TWO] = n_u, 0.98, 2.0
    V = np.eye(n_u)
    Vinv = np.eye(n_u)
    caps = np.full(n_u, np.inf)
    if bound is not None:
        par[_B_MARGIN] = bound.margin
        par[_B_REL] = bound.relative
        if bound.caps is not None:
            par[_B_CAPS] = 1.0
            caps = np.asarray(bound.caps, float)
        if bound.channels is not None:
            par[_B_CHAN] = 1.0
            V = np.asarray(bound.channels, float)
            Vinv = np.asarray(bound._Vinv, float)
        if bound.torque_limit is not None:
            par[_B_LIM], par[_B_LIMIT] = 1.0, bound.torque_limit
        if bound.speed_scale is not None:
            par[_B_SPD], par[_B_V0] = 1.0, bound.speed_scale
    o = _B_HEAD
    par[o : o + n_u] = caps
    par[o + n_u : o + n_u + n_u * n_u] = V.ravel()
    par[o + n_u + n_u * n_u :] = Vinv.ravel()
    return par


@njit
def authority_scale(u_ff: np.ndarray, du: np.ndarray, limit: float, margin: float) -> float:  # pragma: no cover
    """Largest α ∈ [0, 1] with |u_ff + α du|_i ≤ margin · limit (0 if u_ff alone exceeds it).

    Parameters
    ----------
    u_ff : ndarray, shape (n_u,)
        Feedforward.
    du : ndarray, shape (n_u,)
        Correction.
    limit : float
        Torque limit (N m).
    margin : float
        Fraction of the limit that may be used.
    """
    lim = margin * limit
    alpha = 1.0
    for i in range(u_ff.size):
        a, b = u_ff[i], du[i]
        if abs(a) >= lim:
            return 0.0
        if b > 0:
            alpha = _py_min(alpha, (lim - a) / b)
        elif b < 0:
            alpha = _py_min(alpha, (-lim - a) / b)
    return _py_max(0.0, _py_min(1.0, alpha))


@njit
def bound_scale(u_ff: np.ndarray, du: np.ndarray, par: np.ndarray, out: np.ndarray) -> int:  # pragma: no cover
    """Stage 2 of the bound, ``CorrectionBound.scale``: out = α du (du without a declared limit).

    Parameters
    ----------
    u_ff : ndarray, shape (n_u,)
        Feedforward at the stage.
    du : ndarray, shape (n_u,)
        Held correction.
    par : ndarray
        From :func:`bound_params`.
    out : ndarray, shape (n_u,)
        Written (may be ``du`` itself).
    """
    if par[_B_LIM] == 0.0:
        for i in range(du.size):
            out[i] = du[i]
        return OK
    a = authority_scale(u_ff, du, par[_B_LIMIT], par[_B_MARGIN])
    for i in range(du.size):
        out[i] = a * du[i]
    return OK


@njit
def bound_cap(
    du: np.ndarray, u_ff: np.ndarray, speed: float, par: np.ndarray, out: np.ndarray, work: Any = None
) -> int:  # pragma: no cover
    """Stage 1 of the bound, ``CorrectionBound.cap(du, u_ff, speed)``: channel caps, out shape (n_u,).

    ``u_ff = 0`` and ``speed = 0`` give the same bits as the Python ``None`` defaults.

    Parameters
    ----------
    du : ndarray, shape (n_u,)
        Correction Δu.
    u_ff : ndarray, shape (n_u,)
        Feedforward at the (lead) sample time.
    speed : float
        Planned speed ||ṙ|| (m/s) at that time.
    par : ndarray
        From :func:`bound_params`.
    out : ndarray, shape (n_u,)
        Written (may not be ``du``).
    work : ndarray, shape (>= 3 n_u,), optional
        Scratch (allocated when omitted).
    """
    if work is None:
        work = np.empty(WORK_SIZE)
    nu = du.size
    if par[_B_CAPS] == 0.0:
        for i in range(nu):
            out[i] = du[i]
        return OK
    o = _B_HEAD
    V = par[o + nu : o + nu + nu * nu].reshape(nu, nu)
    Vinv = par[o + nu + nu * nu : o + nu + 2 * nu * nu].reshape(nu, nu)
    c = work[0:nu]
    tmp = work[nu : 2 * nu]
    tmp2 = work[2 * nu : 3 * nu]
    for i in range(nu):
        c[i] = par[o + i]
    if par[_B_SPD] != 0.0:
        s = _py_max(1.0, (speed / par[_B_V0]) ** par[_B_TWO])
        for i in range(nu):
            c[i] = c[i] * s
    if par[_B_REL] != 0.0:
        np.dot(V, u_ff, tmp)
        for i in range(nu):
            c[i] = c[i] + par[_B_REL] * abs(tmp[i])
    if par[_B_CHAN] == 0.0:
        for i in range(nu):
            out[i] = _np_clip(du[i], -c[i], c[i])
        return OK
    np.dot(V, du, tmp)
    for i in range(nu):
        tmp2[i] = _np_clip(tmp[i], -c[i], c[i])
    np.dot(Vinv, tmp2, out)
    return OK


# ---------------------------------------------------------------------------------------------
# SampledFeedback around any law: feedforward table, correction and application


def _lead_of(sampler: Any) -> float:
    """dΔt of a SampledFeedback, as ``SampledFeedback._lead`` computes it."""
    return sampler.delay_steps * sampler.sample_time if sampler.delay_steps else 0.0


def sampled_data(
    sampler: Any, t0: float, h: float, N: int, *, lead: float | None = None, feedforward: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Table [u_ff (n_u), ||ṙ||] at t_j + lead and ``par`` (:func:`bound_params` of its bound) of a
    :class:`~ukdyn.control.SampledFeedback`, for :func:`sampled_correction` and :func:`sampled_apply`.

    u_ff is ``sampler.feedforward`` (the law on the planned state), ||ṙ|| the speed of
    ``sampler.reference_state`` that the channel caps scale with.  ``lead=0`` gives the table of
    the prediction of a delayed design (``SampledFeedback.predict`` runs the feedforward unshifted).

    Parameters
    ----------
    sampler : SampledFeedback
        The Python controller.
    t0 : float
        Start time (s).
    h : float
        Step Δt (s).
    N : int
        Steps covered (2N + 1 rows).
    lead : float, optional
        Shift of the rows (s), default the sampler's dΔt (computed as ``SampledFeedback`` does).
    feedforward : ndarray, shape (2N + 1, n_u), optional
        u_ff at the rows, e.g. the compiled law on the planned state; default ``sampler.feedforward``
        (exact, but ~2 ms a row for a ``FastLaw``).
    """
    from ...control.sampled import SampledFeedback

    if not isinstance(sampler, SampledFeedback):
        raise TypeError(f"sampled_data needs a SampledFeedback, got {type(sampler).__name__}")
    lead = _lead_of(sampler) if lead is None else float(lead)
    ts = grid_times(t0, h, N)
    if feedforward is not None:
        feedforward = np.asarray(feedforward, float)
        if feedforward.ndim != 2 or feedforward.shape[0] != ts.size:
            raise ValueError(f"feedforward must have shape ({ts.size}, n_u) (u_ff at the 2N + 1 rows), got {feedforward.shape}")
    rows = []
    for j, tj in enumerate(ts):
        t = float(tj) + lead if lead else float(tj)
        uf = np.asarray(sampler.feedforward(t), float) if feedforward is None else feedforward[j]
        rows.append([*uf, float(np.linalg.norm(np.asarray(sampler.reference_state(t)[1], float)[:2]))])
    tab = np.array(rows, dtype=float)
    return tab, bound_params(sampler.bound, tab.shape[1] - 1)


@njit
def sampled_correction(
    j: int, u: np.ndarray, tab: np.ndarray, bpar: np.ndarray, work: np.ndarray, out: np.ndarray
) -> int:  # pragma: no cover
    """``SampledFeedback.sample`` given the law's value u = u(t_k (+ dΔt), ẑ): Δu = u − u_ff, then the caps.

    Parameters
    ----------
    j : int
        Row of the sample (2k) in :func:`sampled_data`'s table (with the lead of a delayed design).
    u : ndarray, shape (n_u,)
        The law at the sampled (or predicted) state.
    tab : ndarray
        From :func:`sampled_data`.
    bpar : ndarray
        From :func:`sampled_data` (or :func:`bound_params`).
    work : ndarray, shape (>= WORK_SIZE,)
        Scratch.
    out : ndarray, shape (n_u,)
        Written (may not be ``u``).
    """
    nu = u.size
    du = work[32 : 32 + nu]
    for i in range(nu):
        du[i] = u[i] - tab[j, i]
    return bound_cap(du, tab[j, 0:nu], tab[j, nu], bpar, out, work)


@njit
def sampled_apply(j: int, held: np.ndarray, tab: np.ndarray, bpar: np.ndarray, out: np.ndarray) -> int:  # pragma: no cover
    """``SampledFeedback.apply``: u = u_ff + Δu_k, Δu_k scaled to the authority left under a declared limit.

    Parameters
    ----------
    j : int
        Row of the stage (2k + (0, 1, 1, 2)[s]) in :func:`sampled_data`'s table.
    held : ndarray, shape (n_u,)
        The held correction.
    tab : ndarray
        From :func:`sampled_data`.
    bpar : ndarray
        From :func:`sampled_data` (or :func:`bound_params`).
    out : ndarray, shape (n_u,)
        Written (may not be ``held``).
    """
    nu = held.size
    uf = tab[j, 0:nu]
    bound_scale(uf, held, bpar, out)
    for i in range(nu):
        out[i] = uf[i] + out[i]
    return OK


# ---------------------------------------------------------------------------------------------
# LQRTracking, LateralErrorBound, SampledFeedback's correction

LQR_U_FF = 0
"""First column of u_ff (n_u columns) in :func:`lqr_data`'s table; then the speed ||ṙ||, z_ref (2n),
K (n_u · 2n, row-major), n_φ = (−sin φ, cos φ) and the lateral clip c k_θ / k_n (inf: none)."""
_L_N, _L_NU, _L_BOUNDED = range(3)


def _lqr_cols(n: int, nu: int) -> tuple[int, int, int, int, int]:
    speed = LQR_U_FF + nu
    zref = speed + 1
    gain = zref + 2 * n
    nrm = gain + nu * 2 * n
    return speed, zref, gain, nrm, nrm + 3


def _schedule(lqr: Any, t: np.ndarray) -> np.ndarray:
    """``LQRTracking.gain`` at every t, shape (len(t), n_u, 2n): its interpolation, elementwise (the same bits)."""
    ts, Ks = lqr.gains
    if len(ts) == 1:
        return np.broadcast_to(Ks[0], (t.size, *Ks[0].shape)).copy()
    j = np.clip(np.searchsorted(ts, t) - 1, 0, len(ts) - 2)
    w = np.clip((t - ts[j]) / (ts[j + 1] - ts[j]), 0.0, 1.0)[:, None, None]
    return (1 - w) * Ks[j] + w * Ks[j + 1]


def lqr_data(
    obj: Any, t0: float, h: float, N: int, *, lead: float | None = None, feedforward: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Table and ``par`` of :func:`lqr_law` / :func:`lqr_correction` / :func:`lqr_sample`.

    Rows at t_j + lead (:func:`grid_times`): u_ff(t) (the law's feedforward on the reference,
    equal to ``SampledFeedback.feedforward``), the speed ||ṙ(t)|| of the reference state, z_ref(t),
    K(t) (``LQRTracking.gain``), n_φ and the clip ``LateralErrorBound.bound(t)`` (inf without the wrapper).
    ``par`` = [n, n_u, bounded].

    Parameters
    ----------
    obj : SampledFeedback, LateralErrorBound or LQRTracking
        The Python controller (a SampledFeedback wrapping one of the other two).
    t0 : float
        Start time (s).
    h : float
        Step Δt (s).
    N : int
        Steps covered: 2N + 1 rows (a delayed design samples at t_k + dΔt: its rows are shifted by ``lead``).
    lead : float, optional
        Shift of the rows (s), default the sampler's dΔt (``delay_steps * sample_time``, 0 without
        a delay or a sampler), computed as ``SampledFeedback`` does so that t_k + lead has its bits.
    feedforward : ndarray, shape (2N + 1, n_u), optional
        u_ff at the rows, e.g. the compiled law on the planned state; default the Python law's
        ``feedforward`` on ``reference_state`` (exact, but ~2 ms a row for a ``FastLaw``).
    """
    from ...control.linear import LQRTracking
    from ...control.sampled import SampledFeedback
    from ...control.saturation import LateralErrorBound

    sampler = obj if isinstance(obj, SampledFeedback) else None
    law = sampler.law if sampler is not None else obj
    leb = law if isinstance(law, LateralErrorBound) else None
    lqr = leb.law if leb is not None else law
    if not isinstance(lqr, LQRTracking):
        raise TypeError(
            f"lqr_data needs an LQRTracking (optionally in LateralErrorBound and SampledFeedback), got {type(obj).__name__}"
        )
    lead = (_lead_of(sampler) if sampler is not None else 0.0) if lead is None else float(lead)
    ref = sampler.reference_state if sampler is not None else lqr.plan.state
    plan_state = ref == lqr.plan.state  # its q'_r[:2] = (ξ̇, η̇) of reference_state: no second evaluation
    n, nu = lqr.plant.n, lqr.plant.n_inputs
    speed, zref, gain, nrm, ncol = _lqr_cols(n, nu)
    ts = grid_times(t0, h, N)
    times = ts + lead if lead else ts
    if feedforward is not None:
        feedforward = np.asarray(feedforward, float)
        if feedforward.shape != (ts.size, nu):
            raise ValueError(f"feedforward must have shape ({ts.size}, {nu}) (u_ff at the 2N + 1 rows), got {feedforward.shape}")
    tab = np.empty((ts.size, ncol))
    Ks = _schedule(lqr, times)
    tab[:, gain:nrm] = Ks.reshape(ts.size, -1)
    for j in range(ts.size):
        t = float(times[j])
        z = lqr.reference_state(t)
        if feedforward is None:
            tab[j, LQR_U_FF:speed] = np.asarray(lqr.feedforward(t, z[:n], z[n:]), float)
        else:
            tab[j, LQR_U_FF:speed] = feedforward[j]
        tab[j, speed] = float(np.linalg.norm(z[n : n + 2] if plan_state else np.asarray(ref(t)[1], float)[:2]))
        tab[j, zref:gain] = z
        phi = float(z[2])
        tab[j, nrm], tab[j, nrm + 1] = -math.sin(phi), math.cos(phi)
        if leb is None:
            tab[j, nrm + 2] = math.inf
        else:  # LateralErrorBound.bound(t), from the K(t) and φ(t) above
            K = Ks[j]
            k_n = float(np.linalg.norm(K[:, 0] * -math.sin(phi) + K[:, 1] * math.cos(phi)))
            k_th = float(np.linalg.norm(K[:, 2]))
            tab[j, nrm + 2] = math.inf if k_n == 0.0 else leb.max_heading_correction * k_th / k_n
    par = np.array([n, nu, 1.0 if leb is not None else 0.0])
    return tab, par


@njit
def lqr_law(
    j: int, q: np.ndarray, qd: np.ndarray, tab: np.ndarray, par: np.ndarray, work: np.ndarray, out: np.ndarray
) -> int:  # pragma: no cover
    """u = u_ff − K (z − z_ref) at row j (``LQRTracking.__call__``), with the lateral error of (x, y)
    clipped first when the table is a ``LateralErrorBound``'s (its ``__call__``); out shape (n_u,).

    Parameters
    ----------
    j : int
        Row of the table.
    q, qd : ndarray, shape (n,)
        State the controller sees.
    tab, par : ndarray
        From :func:`lqr_data`.
    work : ndarray, shape (>= WORK_SIZE,)
        Scratch.
    out : ndarray, shape (n_u,)
        Written.
    """
    n, nu = int(par[_L_N]), int(par[_L_NU])
    speed = LQR_U_FF + nu
    zref = speed + 1
    gain = zref + 2 * n
    nrm = gain + nu * 2 * n
    e = work[0 : 2 * n]
    kx = work[2 * n : 2 * n + nu]
    for i in range(n):
        e[i] = q[i]
        e[n + i] = qd[i]
    if par[_L_BOUNDED] != 0.0:
        nx, ny, b = tab[j, nrm], tab[j, nrm + 1], tab[j, nrm + 2]
        e_n = nx * (q[0] - tab[j, zref]) + ny * (q[1] - tab[j, zref + 1])
        if abs(e_n) > b:
            shift = math.copysign(b, e_n) - e_n
            e[0] += shift * nx
            e[1] += shift * ny
    for i in range(2 * n):
        e[i] = e[i] - tab[j, zref + i]
    K = tab[j, gain:nrm].reshape(nu, 2 * n)
    np.dot(K, e, kx)
    for i in range(nu):
        out[i] = tab[j, LQR_U_FF + i] - kx[i]
    return OK


@njit
def lqr_correction(
    j: int, q: np.ndarray, qd: np.ndarray, tab: np.ndarray, par: np.ndarray, work: np.ndarray, out: np.ndarray
) -> int:  # pragma: no cover
    """Δu = u(t, q, qd) − u_ff(t) of :func:`lqr_law` (``SampledFeedback.sample`` without a bound).

    Parameters
    ----------
    j : int
        Row (the sample's, 2k; the table carries the lead of a delayed design).
    q, qd : ndarray, shape (n,)
        Sampled (estimated or predicted) state.
    tab, par : ndarray
        From :func:`lqr_data`.
    work : ndarray, shape (>= WORK_SIZE,)
        Scratch.
    out : ndarray, shape (n_u,)
        Written.
    """
    st = lqr_law(j, q, qd, tab, par, work, out)
    nu = int(par[_L_NU])
    for i in range(nu):
        out[i] = out[i] - tab[j, LQR_U_FF + i]
    return st


@njit
def lqr_sample(
    j: int,
    q: np.ndarray,
    qd: np.ndarray,
    tab: np.ndarray,
    par: np.ndarray,
    bpar: np.ndarray,
    work: np.ndarray,
    out: np.ndarray,
) -> int:  # pragma: no cover
    """``SampledFeedback.sample`` of an LQR design: :func:`lqr_correction`, then :func:`bound_cap`
    with the table's u_ff and speed (``bpar`` from :func:`bound_params`).

    Parameters
    ----------
    j : int
        Row of the sample (2k).
    q, qd : ndarray, shape (n,)
        Sampled state.
    tab, par : ndarray
        From :func:`lqr_data`.
    bpar : ndarray
        From :func:`bound_params` (of the sampler's bound, or None).
    work : ndarray, shape (>= WORK_SIZE,)
        Scratch.
    out : ndarray, shape (n_u,)
        Written.
    """
    nu = int(par[_L_NU])
    du = work[32 : 32 + nu]
    st = lqr_correction(j, q, qd, tab, par, work, du)
    if st != OK:
        return st
    return bound_cap(du, tab[j, LQR_U_FF : LQR_U_FF + nu], tab[j, LQR_U_FF + nu], bpar, out, work)


# ---------------------------------------------------------------------------------------------
# computed torque, Kanayama, DFL


@njit
def computed_torque(
    q: np.ndarray,
    qd: np.ndarray,
    a_v: float,
    a_w: float,
    M: np.ndarray,
    Qf: np.ndarray,
    B: np.ndarray,
    work: np.ndarray,
    out: np.ndarray,
) -> int:  # pragma: no cover
    """Wheel torques u, shape (2,), of ``control.baselines.computed_torque``: Tᵀ B_u u = Tᵀ (M q̈_d − Q).

    Parameters
    ----------
    q, qd : ndarray, shape (3,)
        (x, y, θ) and velocities.
    a_v, a_w : float
        Demanded forward and yaw accelerations.
    M : ndarray, shape (3, 3)
        Mass matrix of the model at (t, q).
    Qf : ndarray, shape (3,)
        Forces Q of the model at (t, z).
    B : ndarray, shape (3, 2)
        Input matrix B_u of the model at (t, q).
    work : ndarray, shape (>= WORK_SIZE,)
        Scratch.
    out : ndarray, shape (2,)
        Written.
    """
    th = q[2]
    c, s = math.cos(th), math.sin(th)
    v = c * qd[0] + s * qd[1]
    w = qd[2]
    qdd = work[0:3]
    mq = work[3:6]
    T = work[6:12].reshape(3, 2)
    TB = work[12:16].reshape(2, 2)
    Tr = work[16:18]
    qdd[0] = c * a_v - s * v * w
    qdd[1] = s * a_v + c * v * w
    qdd[2] = a_w
    np.dot(M, qdd, mq)
    for i in range(3):
        mq[i] = mq[i] - Qf[i]
    T[0, 0], T[0, 1] = c, 0.0
    T[1, 0], T[1, 1] = s, 0.0
    T[2, 0], T[2, 1] = 0.0, 1.0
    Tt = T.T
    np.dot(Tt, B, TB)
    np.dot(Tt, mq, Tr)
    return _solve2(TB[0, 0], TB[0, 1], TB[1, 0], TB[1, 1], Tr[0], Tr[1], out)


_RV_KEYS = ("xi", "eta", "phi", "v", "v_d", "w", "w_d", "xi_d", "eta_d", "xi_dd", "eta_dd")
KAN_COLUMNS = ("xi", "eta", "phi", "v", "v_d", "w", "w_d")
"""Columns of :func:`kanayama_data`'s table (``control.baselines.reference_velocities``)."""
DFL_COLUMNS = ("xi", "eta", "xi_d", "eta_d", "xi_dd", "eta_dd", "v", "jerk_x", "jerk_y")
"""Columns of :func:`dfl_data`'s table (reference values and the jerk r⃛)."""


def kanayama_data(obj: Any, t0: float, h: float, N: int) -> tuple[np.ndarray, np.ndarray]:
    """Table (:data:`KAN_COLUMNS` at :func:`grid_times`) and ``par`` = [K_x, K_y, K_θ, k_v, k_ω] of :func:`kanayama_law`.

    Parameters
    ----------
    obj : KanayamaTracking
        The Python law.
    t0, h : float
        Start time and step (s).
    N : int
        Steps covered (2N + 1 rows).
    """
    from ...control.baselines import KanayamaTracking, reference_velocities

    if not isinstance(obj, KanayamaTracking):
        raise TypeError(f"kanayama_data needs a KanayamaTracking, got {type(obj).__name__}")
    ts = grid_times(t0, h, N)
    tab = np.empty((ts.size, len(KAN_COLUMNS)))
    for j, t in enumerate(ts):
        r = reference_velocities(obj.plan, float(t))
        tab[j] = [r[k] for k in KAN_COLUMNS]
    g, k = obj.gains, obj.inner
    return tab, np.array([g["K_x"], g["K_y"], g["K_theta"], k["k_v"], k["k_omega"]])


@njit
def kanayama_law(
    j: int,
    q: np.ndarray,
    qd: np.ndarray,
    tab: np.ndarray,
    par: np.ndarray,
    M: np.ndarray,
    Qf: np.ndarray,
    B: np.ndarray,
    work: np.ndarray,
    out: np.ndarray,
) -> int:  # pragma: no cover
    """u, shape (2,), of ``KanayamaTracking.__call__`` at row j (M, Qf, B: see :func:`computed_torque`).

    Parameters
    ----------
    j : int
        Row of the table.
    q, qd : ndarray, shape (3,)
        State the controller sees.
    tab, par : ndarray
        From :func:`kanayama_data`.
    M, Qf, B : ndarray
        The model's mass matrix, forces and input matrix at this state (nominal parameters).
    work : ndarray, shape (>= WORK_SIZE,)
        Scratch.
    out : ndarray, shape (2,)
        Written.
    """
    Kx, Ky, Kt, kv, kw = par[0], par[1], par[2], par[3], par[4]
    xi, eta, phi, vr, vr_d, wr, wr_d = tab[j, 0], tab[j, 1], tab[j, 2], tab[j, 3], tab[j, 4], tab[j, 5], tab[j, 6]
    th = q[2]
    c, s = math.cos(th), math.sin(th)
    v = c * qd[0] + s * qd[1]
    w = qd[2]
    dx, dy = xi - q[0], eta - q[1]
    ex, ey = c * dx + s * dy, -s * dx + c * dy
    d = phi - th
    if math.isinf(d):
        return NON_FINITE_HEADING
    et = _remainder(d, 2 * math.pi)
    sg = 1.0 if vr >= 0 else -1.0
    v_c = vr * math.cos(et) + Kx * ex
    w_c = wr + vr * Ky * ey + abs(vr) * Kt * math.sin(et)
    ex_d = w * ey - v + vr * math.cos(et)
    ey_d = -w * ex + vr * math.sin(et)
    et_d = wr - w
    v_c_d = vr_d * math.cos(et) - vr * math.sin(et) * et_d + Kx * ex_d
    w_c_d = wr_d + Ky * (vr_d * ey + vr * ey_d) + Kt * (sg * vr_d * math.sin(et) + abs(vr) * math.cos(et) * et_d)
    v2 = math.cos(th) * qd[0] + math.sin(th) * qd[1]
    return computed_torque(q, qd, v_c_d + kv * (v_c - v2), w_c_d + kw * (w_c - qd[2]), M, Qf, B, work, out)


def dfl_data(obj: Any, t0: float, h: float, N: int) -> tuple[np.ndarray, np.ndarray]:
    """Table (:data:`DFL_COLUMNS` at :func:`grid_times`) and ``par`` = [K_p, K_d, k_ω, v_min, 2] of :func:`dfl_law`.

    Parameters
    ----------
    obj : DFLTracking
        The Python law.
    t0, h : float
        Start time and step (s).
    N : int
        Steps covered (2N + 1 rows).
    """
    from ...control.baselines import DFLTracking, reference_velocities

    if not isinstance(obj, DFLTracking):
        raise TypeError(f"dfl_data needs a DFLTracking, got {type(obj).__name__}")
    ts = grid_times(t0, h, N)
    tab = np.empty((ts.size, len(DFL_COLUMNS)))
    for j, t in enumerate(ts):
        r = reference_velocities(obj.plan, float(t))
        tab[j, :7] = [r[k] for k in DFL_COLUMNS[:7]]
        tab[j, 7:] = np.asarray(obj._jerk(float(t)), float).reshape(2)
    return tab, np.array([obj.gains["K_p"], obj.gains["K_d"], obj.inner["k_omega"], obj.min_speed, 2.0])


@njit
def dfl_law(
    j: int,
    q: np.ndarray,
    qd: np.ndarray,
    tab: np.ndarray,
    par: np.ndarray,
    M: np.ndarray,
    Qf: np.ndarray,
    B: np.ndarray,
    work: np.ndarray,
    out: np.ndarray,
) -> int:  # pragma: no cover
    """u, shape (2,), of ``DFLTracking.__call__`` at row j (M, Qf, B: see :func:`computed_torque`).

    Parameters
    ----------
    j : int
        Row of the table.
    q, qd : ndarray, shape (3,)
        State the controller sees.
    tab, par : ndarray
        From :func:`dfl_data`.
    M, Qf, B : ndarray
        The model's mass matrix, forces and input matrix at this state (nominal parameters).
    work : ndarray, shape (>= WORK_SIZE,)
        Scratch.
    out : ndarray, shape (2,)
        Written.
    """
    Kp, Kd, kw, vmin, two = par[0], par[1], par[2], par[3], par[4]
    rx, ry, rdx, rdy, rddx, rddy, rv, jx, jy = (
        tab[j, 0],
        tab[j, 1],
        tab[j, 2],
        tab[j, 3],
        tab[j, 4],
        tab[j, 5],
        tab[j, 6],
        tab[j, 7],
        tab[j, 8],
    )
    th = q[2]
    tx, ty = math.cos(th), math.sin(th)
    nx, ny = -ty, tx
    v = tx * qd[0] + ty * qd[1]
    w = qd[2]
    wl0 = rddx + Kd * (rdx - qd[0]) + Kp * (rx - q[0])
    wl1 = rddy + Kd * (rdy - qd[1]) + Kp * (ry - q[1])
    if abs(v) < vmin:
        if v != 0.0:
            sgn = v
        elif rv != 0.0:
            sgn = rv
        else:
            sgn = 1.0
        v = math.copysign(vmin, sgn)
    a_v = tx * wl0 + ty * wl1
    nw = nx * wl0 + ny * wl1
    w_c = nw / v
    wd0 = jx + Kd * (rddx - wl0) + Kp * (rdx - qd[0])
    wd1 = jy + Kd * (rddy - wl1) + Kp * (rdy - qd[1])
    w_c_d = (nx * wd0 + ny * wd1 - w * (tx * wl0 + ty * wl1)) / v - nw * a_v / v**two
    return computed_torque(q, qd, a_v, w_c_d + kw * (w_c - w), M, Qf, B, work, out)


# ---------------------------------------------------------------------------------------------
# one continuous-law entry point for an engine: u = law(t, j, zz, TAB, PRM)

PORT_KANAYAMA, PORT_DFL, PORT_LQR = 1, 2, 3
"""``PRM[0]`` of :func:`port_data`: the ported law."""
_PORT_LAWS: dict[str, Any] = {}


def port_data(obj: Any, t0: float, h: float, N: int) -> tuple[np.ndarray, np.ndarray]:
    """(TAB, PRM) of the law returned by :func:`port_law`, for a Kanayama, DFL or LQR law (the last
    optionally in a LateralErrorBound).

    PRM = [kind (:data:`PORT_KANAYAMA`, :data:`PORT_DFL`, :data:`PORT_LQR`), n_p, the law's
    model parameters (n_p, nominal), the law's ``par``]; TAB is the law's table
    (:func:`kanayama_data`, :func:`dfl_data`, :func:`lqr_data` without lead).

    Parameters
    ----------
    obj : KanayamaTracking, DFLTracking, LQRTracking or LateralErrorBound
        The Python law (for a SampledFeedback pass its ``law``).
    t0, h : float
        Start time and step (s).
    N : int
        Steps covered (2N + 1 rows).
    """
    from ...control.baselines import DFLTracking, KanayamaTracking

    if isinstance(obj, KanayamaTracking):
        kind, (tab, par), p = PORT_KANAYAMA, kanayama_data(obj, t0, h, N), obj.plant.nominal
    elif isinstance(obj, DFLTracking):
        kind, (tab, par), p = PORT_DFL, dfl_data(obj, t0, h, N), obj.plant.nominal
    else:
        kind, (tab, par), p = PORT_LQR, lqr_data(obj, t0, h, N, lead=0.0), np.zeros(0)
    p = np.asarray(p, float)
    return tab, np.concatenate([[float(kind), float(p.size)], p, par])


def port_law(plant: Any) -> Any:
    """The njit law ``law(t, j, zz, TAB, PRM, u) -> status`` of :func:`port_data`'s tables, bound to
    the compiled model ``plant`` (its ``mass``, ``forces``, ``input_matrix`` give M, Q, B_u of the
    computed-torque inner loop at (t, zz)); one per plant (memoized), compiled on the first call.

    Parameters
    ----------
    plant : PlantKernels
        From :func:`ukdyn.fast.study.plant_kernel.compile_plant` (numba backend).
    """
    if getattr(plant, "backend", None) != "numba":
        raise ValueError(
            f"port_law needs numba plant kernels (compile_plant with numba), got backend {getattr(plant, 'backend', None)!r}"
        )
    key = str(plant.key)
    known = _PORT_LAWS.get(key)
    if known is not None:
        return known
    n, nu = int(plant.n), int(plant.n_inputs)
    if (n, nu) != (3, 2):
        raise ValueError(f"the ported laws are the unicycle's (n = 3, n_u = 2), got n = {n}, n_u = {nu}")
    mass, forces, input_matrix = plant.mass, plant.forces, plant.input_matrix

    @njit
    def law(t, j, zz, TAB, PRM, u):  # pragma: no cover - compiled
        kind = int(PRM[0])
        npar = int(PRM[1])
        work = np.empty(WORK_SIZE)
        q, qd = zz[:3], zz[3:6]
        par = PRM[2 + npar :]
        if kind == PORT_LQR:
            return lqr_law(j, q, qd, TAB, par, work, u)
        p = PRM[2 : 2 + npar]
        M = work[20:29].reshape(3, 3)
        Qf = work[29:32]
        B = work[32:38].reshape(3, 2)
        mass(t, q, p, M)
        forces(t, zz, p, Qf)
        input_matrix(t, q, p, B)
        if kind == PORT_KANAYAMA:
            return kanayama_law(j, q, qd, TAB, par, M, Qf, B, work, u)
        return dfl_law(j, q, qd, TAB, par, M, Qf, B, work, u)

    _PORT_LAWS[key] = law
    return law
