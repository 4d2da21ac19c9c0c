"""Motion planning of Section 3.4: a path r(γ), a time law γ(t), and the heading
that pure rolling imposes (Eqs. (52)–(57)).

The heading of Eq. (55) is returned as a *continuous* angle: φ(t) = ψ(t) + c,
where ψ = atan2(η', ξ') is unwrapped in time and the constant offset c (a
multiple of π) picks the branch at t0 (``heading="arctan"`` is the paper's
branch: the one-sided limit of arctan(η'/ξ') at t0⁺; ``"forward"``, the
default, heads along ṙ; the paper's plans give θ0 of Tables 2–3 explicitly).
"""

from __future__ import annotations

import math
from dataclasses import FrozenInstanceError, dataclass
from typing import Any, Literal, NamedTuple

import numpy as np
import sympy as sp

from .errors import PlanningError
from .expressions import as_expr
from .lambdify import numeric_function
from .validation import as_float, check_instance, refuses_text

__all__ = [
    "Path",
    "TimeLaw",
    "Plan",
    "PlanSignals",
    "ellipse_path",
    "eight_path",
    "linear_time_law",
    "quadratic_time_law",
    "paper_ellipse",
    "paper_eight",
]

GAMMA = sp.Symbol("gamma", real=True)
T = sp.Symbol("t", real=True)


@refuses_text(text=("name",))
@dataclass(frozen=True)
class Path:
    """Planar path r(γ) = [ξ(γ), η(γ)] of a dimensionless parameter γ, Eq. (53).

    Parameters
    ----------
    xi : sympy expression
        ξ(γ), the x coordinate of the path (m), a function of ``gamma`` only.
    eta : sympy expression
        η(γ), the y coordinate of the path (m), a function of ``gamma`` only.
    gamma : sympy.Symbol
        The path parameter γ (default :data:`GAMMA`).
    name : str
        Name of the path in reports.
    """

    xi: sp.Expr
    eta: sp.Expr
    gamma: sp.Symbol = GAMMA
    name: str = "path"

    def __post_init__(self) -> None:
        if not isinstance(self.gamma, sp.Symbol):
            raise PlanningError(f"the path parameter gamma must be a sympy.Symbol, got {type(self.gamma).__name__}")
        for nm in ("xi", "eta"):
            e = as_expr(getattr(self, nm), f"path component {nm}")
            extra = e.free_symbols - {self.gamma}
            if extra:
                raise PlanningError(
                    f"path component {nm} may depend on {self.gamma} only, found "
                    f"{sorted(map(str, extra))}; substitute the path constants"
                )
            object.__setattr__(self, nm, e)


@refuses_text(text=("name",))
@dataclass(frozen=True)
class TimeLaw:
    """Time law γ(t), any SymPy expression of t (Eqs. (97), (99)).

    Parameters
    ----------
    gamma : sympy expression
        γ(t), the dimensionless path parameter as a function of ``t`` only.
    t : sympy.Symbol
        The time symbol (default :data:`T`), in s.
    name : str
        Name of the time law in reports.
    """

    gamma: sp.Expr
    t: sp.Symbol = T
    name: str = "time law"

    def __post_init__(self) -> None:
        if not isinstance(self.t, sp.Symbol):
            raise PlanningError(f"the time symbol t of a time law must be a sympy.Symbol, got {type(self.t).__name__}")
        e = as_expr(self.gamma, "time law")
        extra = e.free_symbols - {self.t}
        if extra:
            raise PlanningError(f"time law may depend on {self.t} only, found {sorted(map(str, extra))}")
        object.__setattr__(self, "gamma", e)


@refuses_text()
def ellipse_path(C: float = 0.0, D: float = 0.0, a: float = 1.5, b: float = 0.5) -> Path:
    """Ellipse ξ = C + a cos γ, η = D + b sin γ, Eq. (96) (paper constants by default).

    Parameters
    ----------
    C, D : float
        Centre of the ellipse (m).
    a, b : float
        Semi-axes along x and y (m).
    """
    g = GAMMA
    C, D, a, b = (as_float(v, nm) for v, nm in ((C, "C"), (D, "D"), (a, "a"), (b, "b")))
    return Path(xi=sp.Float(C) + sp.Float(a) * sp.cos(g), eta=sp.Float(D) + sp.Float(b) * sp.sin(g), name="ellipse")


@refuses_text()
def eight_path(C: float = 0.0, D: float = 0.0, a: float = 2.0, b: float = 1.0) -> Path:
    """Eight-shaped path ξ = C + a cos 2πγ, η = D + b sin 4πγ, Eq. (98).

    Parameters
    ----------
    C, D : float
        Centre of the eight (m).
    a, b : float
        Half-widths along x and y (m).
    """
    g = GAMMA
    C, D, a, b = (as_float(v, nm) for v, nm in ((C, "C"), (D, "D"), (a, "a"), (b, "b")))
    return Path(
        xi=sp.Float(C) + sp.Float(a) * sp.cos(2 * sp.pi * g), eta=sp.Float(D) + sp.Float(b) * sp.sin(4 * sp.pi * g), name="eight"
    )


@refuses_text()
def linear_time_law(beta: float = 2.0, delta: float = 0.0) -> TimeLaw:
    """γ = β t + δ, Eq. (97).

    Parameters
    ----------
    beta : float
        Rate β of the path parameter (1/s).
    delta : float
        Value δ of the path parameter at t = 0 (dimensionless).
    """
    beta, delta = as_float(beta, "beta"), as_float(delta, "delta")
    return TimeLaw(gamma=sp.Float(beta) * T + sp.Float(delta), name="linear")


@refuses_text()
def quadratic_time_law(alpha: float = -0.15, beta: float = -0.01, delta: float = 0.0) -> TimeLaw:
    """γ = ½ α t² + β t + δ, Eq. (99).

    Parameters
    ----------
    alpha : float
        Acceleration α of the path parameter (1/s²).
    beta : float
        Rate β of the path parameter at t = 0 (1/s).
    delta : float
        Value δ of the path parameter at t = 0 (dimensionless).
    """
    alpha, beta, delta = as_float(alpha, "alpha"), as_float(beta, "beta"), as_float(delta, "delta")
    return TimeLaw(gamma=sp.Rational(1, 2) * sp.Float(alpha) * T**2 + sp.Float(beta) * T + sp.Float(delta), name="quadratic")


HeadingChoice = Literal["arctan", "forward", "backward"]


class PlanSignals(NamedTuple):
    """The planned quantities at t, by name (floats for a scalar t, else arrays shaped like t).

    The fields follow the order of the expressions that :class:`Plan` compiles.

    Attributes
    ----------
    xi, xi_d, xi_dd : float or ndarray
        Position ξ(γ(t)) (m), Eq. (53), velocity ξ' γ̇ and acceleration
        ξ'' γ̇² + ξ' γ̈, Eq. (54).
    eta, eta_d, eta_dd : float or ndarray
        The same for η (m, m/s, m/s²).
    phi_d, phi_dd : float or ndarray
        Heading rate φ̇, Eq. (56) (rad/s), and acceleration φ̈, Eq. (57) (rad/s²).
    psi : float or ndarray
        Tangent angle ψ = atan2(η', ξ') in (-π, π] (rad): the heading of
        Eq. (55) before unwrapping and the branch offset.
    speed_gamma : float or ndarray
        ||r'(γ)|| (m), the integrand of the arc length, Eq. (52).
    gamma, gamma_d, gamma_dd : float or ndarray
        The time law γ(t) and its first two time derivatives, Eqs. (97), (99).
    """

    xi: Any
    xi_d: Any
    xi_dd: Any
    eta: Any
    eta_d: Any
    eta_dd: Any
    phi_d: Any
    phi_dd: Any
    psi: Any
    speed_gamma: Any
    gamma: Any
    gamma_d: Any
    gamma_dd: Any


@refuses_text(text=("heading", "name"))
class Plan:
    """A path with a time law: reference signals for tracking (Eqs. (52)–(57)).

    Parameters
    ----------
    path : Path
    law : TimeLaw
    heading : {"arctan", "forward", "backward"} or float
        Branch of the heading at t0: the paper's arctan branch (limit of
        arctan(η'/ξ') at t0⁺), along the velocity ṙ, against it, or the branch
        nearest to a given angle in rad.
    t0 : float
        Initial time (s).
    name : str, optional
        Name in reports (default "<path name> / <time law name>").

    Notes
    -----
    All derivatives are derived symbolically from the given expressions.  A
    plan is immutable: assigning or deleting an attribute raises
    :class:`dataclasses.FrozenInstanceError` (build a new plan instead).
    """

    def __init__(
        self, path: Path, law: TimeLaw, *, heading: HeadingChoice | float = "forward", t0: float = 0.0, name: str | None = None
    ) -> None:
        check_instance(path, Path, "path")
        check_instance(law, TimeLaw, "law")
        if not (isinstance(heading, str) or (isinstance(heading, (int, float)) and not isinstance(heading, bool))):
            raise PlanningError(f"heading must be 'arctan', 'forward', 'backward' or an angle, got {type(heading).__name__}")
        self.path, self.law, self.t0 = path, law, as_float(t0, "t0")
        self.name = name or f"{path.name} / {law.name}"
        g, t = path.gamma, law.t
        gt = law.gamma
        xi_p, eta_p = sp.diff(path.xi, g), sp.diff(path.eta, g)
        xi_pp, eta_pp = sp.diff(xi_p, g), sp.diff(eta_p, g)
        xi_ppp, eta_ppp = sp.diff(xi_pp, g), sp.diff(eta_pp, g)
        self.r_prime = sp.Matrix([xi_p, eta_p])  # r'
        self.r_second = sp.Matrix([xi_pp, eta_pp])  # r''
        self.r_third = sp.Matrix([xi_ppp, eta_ppp])  # r'''
        gd, gdd = sp.diff(gt, t), sp.diff(gt, t, 2)
        on = {g: gt}
        # Eq. (54): ṙ = r' γ̇, r̈ = r'' γ̇² + r' γ̈
        self.rdot = sp.Matrix([xi_p * gd, eta_p * gd]).subs(on)
        self.rddot = sp.Matrix([xi_pp * gd**2 + xi_p * gdd, eta_pp * gd**2 + eta_p * gdd]).subs(on)
        # Eq. (56)
        self.phidot = (gd * (xi_p * eta_pp - xi_pp * eta_p) / (xi_p**2 + eta_p**2)).subs(on)
        # Eq. (57) is the time derivative of Eq. (56); derived here, checked in the tests
        self.phiddot = sp.diff(self.phidot, t)
        exprs = [
            path.xi.subs(on),
            self.rdot[0],
            self.rddot[0],
            path.eta.subs(on),
            self.rdot[1],
            self.rddot[1],
            self.phidot,
            self.phiddot,
            sp.atan2(eta_p, xi_p).subs(on),
            sp.sqrt(xi_p**2 + eta_p**2).subs(on),
            gt,
            gd,
            gdd,
        ]
        self._fn = numeric_function(t, exprs, cse=True)
        self._speed = numeric_function(g, sp.sqrt(xi_p**2 + eta_p**2), cse=False)
        ratio = (eta_p / xi_p).subs(on)
        if ratio.has(sp.zoo, sp.nan):  # ξ' ≡ 0 along the plan: arctan(η'/ξ') = ±π/2, the sign of η'
            ratio = sp.oo * sp.sign(eta_p.subs(on))
        self._arctan_ratio = numeric_function(t, ratio, cse=False)
        self._table: tuple[np.ndarray, np.ndarray] | None = None
        self._offset = self._branch_offset(heading)
        self._frozen = True

    def __setattr__(self, name: str, value: object) -> None:
        if getattr(self, "_frozen", False):
            raise FrozenInstanceError(f"cannot assign to {name!r}: a Plan is immutable; build a new Plan instead")
        object.__setattr__(self, name, value)

    def __delattr__(self, name: str) -> None:
        raise FrozenInstanceError(f"cannot delete {name!r}: a Plan is immutable")

    # ---------------------------------------------------------------- helpers
    def _signals(self, t: np.ndarray | float) -> PlanSignals:  # floats for a scalar t, else arrays shaped like t
        if isinstance(t, (float, int)):
            with np.errstate(divide="ignore", invalid="ignore"):
                return PlanSignals._make(float(v) for v in self._fn(float(t)))
        tt = np.asarray(t, dtype=float)
        with np.errstate(divide="ignore", invalid="ignore"):
            vals = self._fn(tt)
        return PlanSignals._make(np.broadcast_to(np.asarray(v, dtype=float), tt.shape).copy() for v in vals)

    def _check_regular(self, t: np.ndarray) -> None:
        sig = self._signals(t)
        speed = np.atleast_1d(sig.speed_gamma)
        gam = np.atleast_1d(sig.gamma)
        tt = np.atleast_1d(t)
        nonfinite = ~np.isfinite(speed) | ~np.isfinite(gam)
        if np.any(nonfinite):
            i = int(np.argmax(nonfinite))
            raise PlanningError(
                f"{self.name}: the path or its derivative r'(γ) is not finite at t = {tt[i]:.6g}, "
                f"γ = {gam[i]:.6g} (e.g. log or sqrt outside its domain, or overflow); "
                "the path must be smooth and defined over the whole interval"
            )
        scale = float(np.max(speed)) if speed.size else 0.0
        bad = speed <= 1e-10 * max(scale, 1e-300)
        if np.any(bad):
            i = int(np.argmax(bad))
            raise PlanningError(
                f"{self.name}: r'(γ) = 0 (a cusp) at t = {tt[i]:.6g}, γ = {gam[i]:.6g}; the heading "
                "of Eq. (55) is undefined there. Change the path or the interval so that it avoids the cusp"
            )

    def _psi(self, t: float) -> float:
        return float(self._signals(float(t)).psi)

    def _localize_jump(self, a: float, b: float) -> None:
        """Bisect a heading jump between grid points a < b; raise at a cusp.

        Along a regular path the tangent angle ψ = atan2(η', ξ') is continuous,
        so a jump that survives bisection down to 1e-12 s is a reversal of r'
        through zero (a cusp that fell between grid points).
        """
        wrap = lambda x: math.remainder(x, 2 * math.pi)  # noqa: E731
        for _ in range(80):
            if b - a <= 1e-12 * max(1.0, abs(a)):
                break
            mid = 0.5 * (a + b)
            if abs(wrap(self._psi(mid) - self._psi(a))) >= abs(wrap(self._psi(b) - self._psi(mid))):
                b = mid
            else:
                a = mid
        if abs(wrap(self._psi(b) - self._psi(a))) > 1.0:
            tc = 0.5 * (a + b)
            raise PlanningError(
                f"{self.name}: the tangent r'(γ) reverses (a cusp, r' = 0) at t = {tc:.6g}, "
                f"γ = {float(self._signals(tc).gamma):.6g}; the heading of Eq. (55) jumps by π there. "
                "Change the path or the interval so that it avoids the cusp"
            )

    def _branch_offset(self, heading: HeadingChoice | float) -> float:
        t0 = self.t0
        self._check_regular(np.array([t0]))
        psi0 = float(self._signals(t0).psi)
        if isinstance(heading, (int, float)) and not isinstance(heading, bool):
            target = float(heading)
        elif heading == "arctan":
            with np.errstate(divide="ignore", invalid="ignore"):
                ratio = float(self._arctan_ratio(t0))
                if not np.isfinite(ratio):
                    ratio = float(self._arctan_ratio(t0 + 1e-9))
            target = math.atan(ratio)
            if not math.isfinite(target):
                raise PlanningError(
                    f"{self.name}: the arctan heading branch is undefined at t0 = {t0:g} "
                    "(r'(γ) = 0 there); choose heading 'forward', 'backward' or an angle"
                )
        elif heading in ("forward", "backward"):
            sig = self._signals(t0)
            vx, vy = float(sig.xi_d), float(sig.eta_d)
            if math.hypot(vx, vy) == 0.0:
                sig = self._signals(t0 + 1e-9)
                vx, vy = float(sig.xi_d), float(sig.eta_d)
            target = math.remainder(math.atan2(vy, vx) + (math.pi if heading == "backward" else 0.0), 2 * math.pi)
        else:
            raise PlanningError(f"heading must be 'arctan', 'forward', 'backward' or an angle, got {heading!r}")
        k = round((target - psi0) / math.pi)
        return k * math.pi

    def _unwrapped(self, t_max: float) -> tuple[np.ndarray, np.ndarray]:
        table = self._table
        if table is None or table[0][-1] < t_max:
            span = max(t_max - self.t0, 1.0)
            horizon = self.t0 + (span if table is None else 2 * span)
            n = 2001
            while True:
                grid = np.linspace(self.t0, horizon, n)
                self._check_regular(grid)
                psi_u = np.unwrap(self._signals(grid).psi)
                jumps = np.abs(np.diff(psi_u))
                if np.max(jumps) < 0.5:
                    break
                i = int(np.argmax(jumps))
                self._localize_jump(float(grid[i]), float(grid[i + 1]))  # raises at a cusp
                if n > 200_000:
                    raise PlanningError(
                        f"{self.name}: the heading turns by {jumps[i]:.2f} rad between t = {grid[i]:.6g} "
                        f"and {grid[i + 1]:.6g} s even on a {n}-point grid; the path is too sharp to plan"
                    )
                n = 2 * n - 1
            table = (grid, psi_u)
            object.__setattr__(self, "_table", table)  # memo of the unwrapped heading, a pure function of the plan
        return table

    # ---------------------------------------------------------------- public
    def heading(self, t: np.ndarray | float) -> np.ndarray:
        """Continuous heading φ(t) consistent with pure rolling, Eq. (55)."""
        if np.ndim(t) == 0:
            tf = float(t)
            if tf < self.t0:
                raise PlanningError(f"{self.name}: heading asked before t0 = {self.t0}")
            grid, psi_u = self._unwrapped(tf)
            psi_s = self._signals(tf).psi
            k_s = round((float(np.interp(tf, grid, psi_u)) - psi_s) / (2 * np.pi))
            return psi_s + 2 * np.pi * k_s + self._offset
        tt = np.asarray(t, dtype=float)
        if np.any(tt < self.t0):
            raise PlanningError(f"{self.name}: heading asked before t0 = {self.t0}")
        grid, psi_u = self._unwrapped(float(tt.max()))
        approx = np.interp(tt, grid, psi_u)
        psi = self._signals(tt).psi
        k = np.round((approx - psi) / (2 * np.pi))
        return psi + 2 * np.pi * k + self._offset

    def evaluate(self, t: np.ndarray | float) -> dict[str, np.ndarray]:
        """All planned quantities at t (arrays shaped like t).

        Keys: ``xi, xi_d, xi_dd, eta, eta_d, eta_dd`` (Eqs. (53)–(54)),
        ``phi, phi_d, phi_dd`` (Eqs. (55)–(57)), ``gamma, gamma_d, gamma_dd``,
        ``speed_gamma`` = ||r'||.
        """
        out = self._signals(float(t) if np.ndim(t) == 0 else t)._asdict()
        out["phi"] = self.heading(t)
        del out["psi"]
        if not np.all(np.isfinite(out["phi_dd"])):
            self._check_regular(np.atleast_1d(np.asarray(t, float)))
        return out

    def reference(self, t: float) -> dict[str, list[float]]:
        """Reference provider for :class:`ukdyn.TrackingLaw`: value, first and
        second time derivative of ``xi``, ``eta`` and ``phi``."""
        v = self.evaluate(float(t))
        return {
            "xi": [float(v["xi"]), float(v["xi_d"]), float(v["xi_dd"])],
            "eta": [float(v["eta"]), float(v["eta_d"]), float(v["eta_dd"])],
            "phi": [float(v["phi"]), float(v["phi_d"]), float(v["phi_dd"])],
        }

    def state(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Planned state of the unicycle at t: q_r = [ξ, η, φ], q'_r = [ξ̇, η̇, φ̇] (Eqs. (53)–(56)).

        It satisfies pure rolling (Eq. (47)) and is the state about which the
        feedforward of :class:`ukdyn.control.SampledFeedback` is evaluated.
        """
        v = self.evaluate(float(t))
        q = np.array([v["xi"], v["eta"], v["phi"]], dtype=float).reshape(3)
        qd = np.array([v["xi_d"], v["eta_d"], v["phi_d"]], dtype=float).reshape(3)
        return q, qd

    def initial_state(self) -> tuple[np.ndarray, np.ndarray]:
        """Consistent initial conditions q0 = [ξ, η, φ], q'0 = [ξ̇, η̇, φ̇] at t0
        (Eq. (40); Tables 2 and 3 for the paper's plans)."""
        return self.state(self.t0)

    def arc_length(self, t: np.ndarray | float) -> np.ndarray:
        """s = ∫_0^γ(t) ||r'(γ̄)|| dγ̄, Eq. (52) (signed: negative where γ < 0)."""
        from scipy.integrate import quad

        tt = np.atleast_1d(np.asarray(t, dtype=float))
        gam = self._signals(tt).gamma
        out = np.array([quad(lambda x: float(self._speed(x)), 0.0, float(gk), limit=200)[0] for gk in gam])
        return out if np.ndim(t) else out[0]


def paper_ellipse() -> Plan:
    """Trajectory 1 of the paper: ellipse (Eq. 96) with linear time law (Eq. 97).

    The heading branch is θ0 = -π/2 of Table 2: the robot runs the ellipse
    backwards (its velocity at t = 0 is +y).
    """
    return Plan(ellipse_path(), linear_time_law(), heading=-math.pi / 2, name="ellipse")


def paper_eight() -> Plan:
    """Trajectory 2 of the paper: eight (Eq. 98) with quadratic time law (Eq. 99).

    The heading branch is θ0 = -π/2 of Table 3 (forward along ṙ(0) = -0.04π ĵ).
    """
    return Plan(eight_path(), quadratic_time_law(), heading=-math.pi / 2, name="eight")
