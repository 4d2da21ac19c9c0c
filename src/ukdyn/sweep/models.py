"""From a scenario's ``[model]`` and ``[[trajectory]]`` to ukdyn objects.

* ``robot = "unicycle"``: the paper's robot (Table 1, overridden by
  ``model.parameters``) under its UK/UEP tracking law (Eqs. (67)–(88));
* ``gallery = NAME``: a system of ``ukdyn gallery`` with its initial state
  and controller;
* ``entry_point = "pkg.mod:fn"``: **imports the module and calls** ``fn()``
  (user code runs, in this process and on every worker; the module must be
  importable there).  ``fn()`` returns a :class:`~ukdyn.MechanicalSystem`
  (forward dynamics), a :class:`~ukdyn.TrackingLaw` (tracked along the
  scenario's trajectories) or a gallery ``DemoSpec``.

Trajectory expressions are parsed by :func:`ukdyn.expressions.parse_expression`
(the restricted parser), never evaluated as Python.
"""

from __future__ import annotations

import importlib
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import cast

import numpy as np
import sympy as sp

from ..expressions import parse_expression
from ..inverse import TrackingLaw
from ..model import MechanicalSystem, NumericSystem
from ..planning import GAMMA, Path, Plan, T, TimeLaw, paper_eight, paper_ellipse

__all__ = ["ResolvedModel", "build_plans", "disturbances_of", "resolve_model"]


@dataclass(frozen=True, eq=False)
class ResolvedModel:
    """What a tracking sweep runs.

    Attributes
    ----------
    plant : MechanicalSystem or NumericSystem
        The simulated plant (for a tracking law: its explicit ODE, Sect. 3.3).
    law : TrackingLaw or None
    controller : callable or None
        A Python controller (gallery systems that bring one); such systems run
        with :func:`ukdyn.simulate` inside the worker, not the batch kernels.
    q0, qd0 : ndarray or None
        Initial state (None: the plan's, for the robot).
    parameters : dict of str to float
        Nominal parameter values by name.
    coordinates : tuple of str
    description : str
    """

    plant: MechanicalSystem | NumericSystem
    law: TrackingLaw | None
    controller: Callable | None
    q0: np.ndarray | None
    qd0: np.ndarray | None
    parameters: dict
    coordinates: tuple[str, ...]
    description: str

    @property
    def compiled(self) -> bool:
        """Whether the rollouts go through the :mod:`ukdyn.fast` batch kernels."""
        return isinstance(self.plant, MechanicalSystem) and self.controller is None


def _params(system: object) -> dict:
    ps = getattr(system, "parameters", {}) or {}
    return {(k.name if isinstance(k, sp.Symbol) else str(k)): float(v) for k, v in ps.items()}


def _from_object(obj: object, what: str) -> ResolvedModel:
    from ..systems._spec import DemoSpec

    if isinstance(obj, DemoSpec):
        s = obj.system
        return ResolvedModel(
            plant=s,
            law=None,
            controller=obj.controller,
            q0=np.asarray(obj.q0, float),
            qd0=np.asarray(obj.qd0, float),
            parameters=_params(s),
            coordinates=tuple(getattr(s, "coordinate_names", None) or cast(MechanicalSystem, s).coords.names),
            description=f"{what}: {obj.description}",
        )
    law = getattr(obj, "law", None) if not isinstance(obj, TrackingLaw) else obj
    if isinstance(law, TrackingLaw):
        s = law.system
        plant = s.eliminate_constraints(on_manifold=True) if s.constraints else s
        return ResolvedModel(
            plant=plant,
            law=law,
            controller=None,
            q0=None,
            qd0=None,
            parameters=_params(s),
            coordinates=tuple(s.coords.names),
            description=f"{what}: {s.name} + UK/UEP tracking law",
        )
    if isinstance(obj, MechanicalSystem):
        return ResolvedModel(
            plant=obj,
            law=None,
            controller=None,
            q0=None,
            qd0=None,
            parameters=_params(obj),
            coordinates=tuple(obj.coords.names),
            description=f"{what}: {obj.name}",
        )
    raise TypeError(
        f"{what} returned {type(obj).__name__}; it must return a MechanicalSystem, a TrackingLaw "
        "(or an object with .law) or a gallery DemoSpec"
    )


def resolve_model(model: dict) -> ResolvedModel:
    """The model of a validated ``[model]`` table.

    Raises
    ------
    ImportError, AttributeError, TypeError
        For an entry point that cannot be imported, has no such function, or
        returns something else than a model.
    """
    if "robot" in model:
        from ..robots.unicycle import TABLE1, unicycle_tracking

        unknown = sorted(set(model.get("parameters", {})) - set(TABLE1))
        if unknown:
            raise KeyError(f"unknown unicycle parameters {unknown}; Table 1 has {sorted(TABLE1)}")
        pars = {**TABLE1, **model.get("parameters", {})} if model.get("parameters") else None
        tr = unicycle_tracking(pars)
        return ResolvedModel(
            plant=tr.plant,
            law=tr.law,
            controller=None,
            q0=None,
            qd0=None,
            parameters=_params(tr.system),
            coordinates=tuple(tr.system.coords.names),
            description="the paper's unicycle (Table 1) + UK/UEP tracking law (Eq. (88))",
        )
    if "gallery" in model:
        from ..systems.gallery import DEMOS

        return _from_object(DEMOS[model["gallery"]](), f"gallery {model['gallery']!r}")
    mod_name, fn_name = model["entry_point"].split(":")
    mod = importlib.import_module(mod_name)  # user code, asked for explicitly by the scenario
    fn = getattr(mod, fn_name)
    if not callable(fn):
        raise TypeError(f"entry point {model['entry_point']} is not callable")
    return _from_object(fn(), f"entry point {model['entry_point']}")


def _plan(tr: dict) -> Plan:
    if "builtin" in tr:
        return {"ellipse": paper_ellipse, "eight": paper_eight}[tr["builtin"]]()
    g = GAMMA
    path = Path(
        xi=parse_expression(tr["xi"], {"gamma": g}),
        eta=parse_expression(tr["eta"], {"gamma": g}),
        gamma=g,
        name=tr.get("name", "path"),
    )
    law = TimeLaw(gamma=parse_expression(tr["time_law"], {"t": T}), name="time law")
    heading = tr.get("heading", "forward")
    heading = float(heading) if isinstance(heading, (int, float)) else heading
    return Plan(path, law, heading=heading, t0=float(tr.get("t0", 0.0)), name=tr.get("name", "trajectory"))


def build_plans(trajectories: list[dict]) -> list[Plan]:
    """The plans of ``[[trajectory]]`` (built-in Eqs. (96)–(99), or parsed expressions)."""
    return [_plan(tr) for tr in trajectories]


def disturbances_of(data: dict):
    """The :class:`ukdyn.control.Disturbances` of a robustness scenario's ``[disturbances]``.

    Only the keys given are passed, so a scenario without the newer keys builds
    the same object as before.
    """
    from ..control.closed_loop import Disturbances

    ds = data.get("disturbances", {})
    pn = ds.get("process_noise", 0.0)
    pn = tuple(float(x) for x in pn) if isinstance(pn, list) else ((float(pn),) * 3 if pn else ())
    extra: dict = {}
    if "external_force" in ds:
        extra["external_force"] = tuple(float(x) for x in ds["external_force"])
    for k in ("force_arm", "divergence_error"):
        if k in ds:
            extra[k] = float(ds[k])
    if "delay_steps" in ds:
        extra["delay_steps"] = int(ds["delay_steps"])
    return Disturbances(
        parameter_scale=dict(ds.get("parameter_scale", {})),
        lateral=ds.get("lateral", 0.0),
        longitudinal=ds.get("longitudinal", 0.0),
        heading=ds.get("heading", 0.0),
        position_noise=ds.get("position_noise", 0.0),
        heading_noise=ds.get("heading_noise", 0.0),
        measure_every=ds.get("measure_every", 1),
        process_noise=pn,
        torque_limit=ds.get("torque_limit"),
        **extra,
    )


def trajectory_names(trajectories: list[dict]) -> list[str]:
    return [tr.get("name", tr.get("builtin", f"trajectory{i}")) for i, tr in enumerate(trajectories)]


def wrap_angle(a: np.ndarray) -> np.ndarray:
    """Angle in (−π, π]."""
    return np.asarray(a) - 2 * math.pi * np.round(np.asarray(a) / (2 * math.pi))
