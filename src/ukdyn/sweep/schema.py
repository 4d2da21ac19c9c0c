"""Scenario files: the TOML schema of a sweep and its validation.

A scenario is read with :mod:`tomllib` and checked in full before any work
starts: every problem is collected (key path, line number, what to do) and one
:class:`ScenarioError` lists them all.  Unknown keys are refused with the
closest valid one (:func:`difflib.get_close_matches`).  ``tomllib`` gives no
line numbers, so :func:`key_lines` finds them by scanning the text for the
table headers and keys.

The schema (every key optional unless marked)::

    [study]
    kind = "tracking"          # or "robustness" (the closed loop of ukdyn robustness)
    name = "my-study"
    runs = 100                 # Monte-Carlo runs per trajectory and grid point (required)
    seed = 0
    dt = 5e-3
    t_final = 5.0
    chunk_size = 2000          # rollouts per chunk (default: chosen from the study size)
    metrics = ["x_rms", "y_rms", "final_error"]
    window = [2.0, 5.0]        # robustness: window of pos_rms
    include_ideal = true       # robustness: also the unperturbed case
    histories = false          # robustness: store every rollout's error history (and run 0's path)
    engine = "auto"            # robustness: "auto", "fast" (compiled loop) or "python" (rollouts)

    [model]                    # exactly one of robot / gallery / entry_point
    robot = "unicycle"         # the paper's robot (Section 3)
    gallery = "pendulum"       # a system of ukdyn gallery
    entry_point = "pkg.mod:fn" # imports and calls user code: fn() -> model
    parameters = { m = 1.0 }   # nominal parameter values

    [[trajectory]]             # robot / tracking-law models
    builtin = "ellipse"        # "ellipse" or "eight" (Eqs. (96)-(99)), or:
    name = "wavy"
    xi = "1.5*cos(gamma)"      # path r(gamma), restricted parser, never eval
    eta = "0.5*sin(gamma)"
    time_law = "2*t"           # gamma(t)
    heading = -1.5707963       # "forward", "backward", "arctan" or an angle

    [controller]
    names = ["paper"]          # tracking: "paper" (the model's UK/UEP law) or "none";
                               # robustness: paper, paper-stabilized, regular, regular-continuous, lqr,
                               # regular-bounded, lqr-bounded, kanayama, dfl
    omega = 40.0               # robustness gains (number or [tangential, heading])
    zeta = 1.0
    kappa = 8.0
    max_heading_correction = 0.5
    accel_std = 20.0

    [disturbances]             # robustness: ukdyn.control.Disturbances
    parameter_scale = { m = 1.1, I_zz = 1.1 }
    lateral = 0.05
    heading = 0.05
    position_noise = 1e-3
    heading_noise = 1e-3
    measure_every = 1
    process_noise = 0.0        # or [fx, fy, mz]
    torque_limit = 5.0
    longitudinal = 0.0
    delay_steps = 0            # actuation delay (steps, declared to the designs)
    external_force = [0.0, 0.0] # constant force (N, world frame) at force_arm ahead of the axle
    force_arm = 0.0
    divergence_error = 1.0     # position error (m) counted as diverged

    [perturbations.parameters.m]     # tracking: parameter distributions or grids
    dist = "normal"                  # "normal" (mean, std), "uniform" (low, high)
    mean = 1.0
    std = 0.05
    apply = "scale"                  # "scale" (x nominal, default) or "value"
    [perturbations.parameters.R]
    grid = [0.9, 1.0, 1.1]
    [perturbations.q0.y]             # additive offset of an initial coordinate
    dist = "uniform"
    low = -0.01
    high = 0.01

    [initial]                        # entry points: initial state (default: the plan's / the demo's)
    q0 = [0.0, 0.0, 0.0]
    qd0 = [0.0, 0.0, 0.0]
"""

from __future__ import annotations

import copy
import difflib
import hashlib
import json
import math
import os
import re
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from ..errors import UkdynError

__all__ = [
    "DISTRIBUTIONS",
    "ROBUSTNESS_CONTROLLERS",
    "ROBUSTNESS_EXTRA_METRICS",
    "ROBUSTNESS_METRICS",
    "TRACKING_METRICS",
    "Problem",
    "Scenario",
    "ScenarioError",
    "builtin_scenario_path",
    "builtin_scenarios",
    "key_lines",
    "load_scenario",
    "parse_scenario",
    "scenario_text",
]

TRACKING_METRICS = ("x_rms", "y_rms", "final_error", "final_heading_error", "final_state")
"""Metrics of a tracking sweep: RMS of x − ξ and y − η over t¹..tᴺ (Eq. (100)), the final position
error ||p(T) − r(T)||, the final heading error |θ(T) − φ(T)|, the final state columns ``zf.<coordinate>``."""
ROBUSTNESS_METRICS = (
    "x_rms",
    "y_rms",
    "pos_rms",
    "final_error",
    "max_heading_error",
    "peak_torque",
    "saturated_fraction",
    "failed",
)
"""Metrics of :func:`ukdyn.control.tracking_metrics` (the robustness study's)."""
ROBUSTNESS_EXTRA_METRICS = ("max_error", "diverged", "effort", "peak_applied_torque", "saturation_time", "settling_time")
"""Further metrics of :func:`ukdyn.control.tracking_metrics` a robustness study may list (not in the default)."""
ROBUSTNESS_CONTROLLERS = (
    "paper",
    "paper-stabilized",
    "regular",
    "regular-continuous",
    "lqr",
    "regular-bounded",
    "lqr-bounded",
    "kanayama",
    "dfl",
)
"""Controllers of a robustness study: a copy of :data:`ukdyn.robots.unicycle_robustness.ALL_CONTROLLERS`, so that
validating a scenario imports no model code (tests/test_sweep_schema.py keeps the two equal)."""
DISTRIBUTIONS = ("normal", "uniform")
KINDS = ("tracking", "robustness")
STUDY_ENGINES = ("auto", "fast", "python")
"""Engines of a robustness study (:func:`ukdyn.robots.unicycle_robustness.build_study_context`'s ``engine``)."""
ROBOTS = ("unicycle",)
UNICYCLE_PARAMETERS = ("L", "H", "R", "m", "I_zz", "sigma")
"""Names of ``[model] parameters`` of the unicycle: the keys of :data:`ukdyn.robots.unicycle.TABLE1` (a copy,
so that validating a scenario imports no model code; tests/test_sweep_schema.py keeps the two equal)."""
BUILTIN_TRAJECTORIES = ("ellipse", "eight")


class ScenarioError(UkdynError, ValueError):
    """A scenario file with problems; ``problems`` lists every one (key path, line, message)."""

    def __init__(self, source: str, problems: list[Problem]) -> None:
        self.source = source
        self.problems = list(problems)
        lines = "\n".join(f"  ({i}) {p}" for i, p in enumerate(self.problems, 1))  # numbered: readable on one line
        n = len(self.problems)
        super().__init__(f"scenario {source}: {n} problem{'s' if n != 1 else ''}:\n{lines}")


@dataclass(frozen=True)
class Problem:
    """One problem of a scenario: where (key path, line) and what is wrong."""

    path: str
    message: str
    line: int | None = None

    def __str__(self) -> str:
        where = f"line {self.line}: " if self.line else ""
        return f"{where}{self.path}: {self.message}"


# ----------------------------------------------------------------------------- line numbers
_HEADER = re.compile(r"^\s*(\[\[?)\s*([^\]]+?)\s*\]\]?\s*(#.*)?$")
_KEY = re.compile(r"^\s*((?:[A-Za-z0-9_\-]+|\"[^\"]*\"|'[^']*')(?:\s*\.\s*(?:[A-Za-z0-9_\-]+|\"[^\"]*\"|'[^']*'))*)\s*=")
_INLINE_KEY = re.compile(r"(?:[{,]\s*)([A-Za-z0-9_\-]+|\"[^\"]*\")\s*=")


def _split_key(text: str) -> list[str]:
    parts = re.findall(r"\"[^\"]*\"|'[^']*'|[^.\s]+", text)
    return [p[1:-1] if p[:1] in "\"'" else p for p in parts]


def key_lines(text: str) -> dict[str, int]:
    """Line number (1-based) of every table header and key of a TOML text, by key path.

    Key paths are dotted; elements of an array of tables are indexed, e.g.
    ``trajectory[1].xi``; keys of an inline table on a line get that line.
    Multi-line strings and arrays are skipped over (their continuation lines
    carry no keys of their own).
    """
    out: dict[str, int] = {}
    prefix: list[str] = []
    counts: dict[str, int] = {}
    in_multiline: str | None = None
    depth = 0
    for no, raw in enumerate(text.splitlines(), start=1):
        line = raw
        if in_multiline:
            if in_multiline in line:
                in_multiline = None
            continue
        if depth > 0:  # inside a multi-line array
            depth += line.count("[") - line.count("]")
            continue
        m = _HEADER.match(line)
        if m and "=" not in m.group(2):
            parts = _split_key(m.group(2))
            if m.group(1) == "[[":
                base = ".".join(parts)
                idx = counts.get(base, -1) + 1
                counts[base] = idx
                prefix = parts[:-1] + [f"{parts[-1]}[{idx}]"]
                out.setdefault(base, no)
            else:
                prefix = parts
            # a sub-table of the last array element: trajectory.x -> trajectory[k].x
            if m.group(1) == "[" and parts:
                for base, idx in counts.items():
                    bp = base.split(".")
                    if parts[: len(bp)] == bp:
                        prefix = bp[:-1] + [f"{bp[-1]}[{idx}]"] + parts[len(bp) :]
            out.setdefault(".".join(prefix), no)
            continue
        m = _KEY.match(line)
        if not m:
            continue
        key = prefix + _split_key(m.group(1))
        path = ".".join(key)
        out.setdefault(path, no)
        rest = line[m.end() :]
        for mm in _INLINE_KEY.finditer(rest):
            k = mm.group(1).strip("\"'")
            out.setdefault(f"{path}.{k}", no)
        for q in ('"""', "'''"):
            if rest.count(q) == 1:
                in_multiline = q
        stripped = re.sub(r"\"[^\"]*\"|'[^']*'", "", rest.split("#")[0])
        depth = max(0, stripped.count("[") - stripped.count("]"))
    return out


def _line_of(lines: Mapping[str, int], path: str) -> int | None:
    p = path
    while p:
        if p in lines:
            return lines[p]
        cut = max(p.rfind("."), p.rfind("["))
        p = p[:cut] if cut > 0 else ""
    return None


# ----------------------------------------------------------------------------- the checker
class _Checker:
    def __init__(self, lines: Mapping[str, int]) -> None:
        self.lines = lines
        self.problems: list[Problem] = []

    def bad(self, path: str, message: str) -> None:
        self.problems.append(Problem(path, message, _line_of(self.lines, path)))

    def keys(self, table: Mapping[str, Any], path: str, allowed: tuple[str, ...]) -> None:
        for k in table:
            if k not in allowed:
                close = difflib.get_close_matches(k, allowed, n=1, cutoff=0.5)
                hint = f"did you mean {close[0]!r}?" if close else f"valid keys are {list(allowed)}"
                self.bad(f"{path}.{k}" if path else k, f"unknown key {k!r}; {hint}")

    def table(self, d: Mapping[str, Any], key: str, path: str) -> dict:
        v = d.get(key, {})
        if not isinstance(v, dict):
            self.bad(path, f"must be a table, got {type(v).__name__}")
            return {}
        return v

    def number(
        self, d: Mapping[str, Any], key: str, path: str, *, positive: bool = False, nonnegative: bool = False
    ) -> float | None:
        if key not in d:
            return None
        v = d[key]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            self.bad(path, f"must be a finite number, got {v!r}")
            return None
        if positive and not v > 0:
            self.bad(path, f"must be > 0, got {v!r}")
        if nonnegative and v < 0:
            self.bad(path, f"must be >= 0, got {v!r}")
        return float(v)

    def integer(
        self, d: Mapping[str, Any], key: str, path: str, *, minimum: int = 0, maximum: int | None = None, why: str = ""
    ) -> int | None:
        if key not in d:
            return None
        v = d[key]
        if isinstance(v, bool) or not isinstance(v, int):
            self.bad(path, f"must be an integer, got {v!r}")
            return None
        if v < minimum:
            self.bad(path, f"must be >= {minimum}, got {v}")
        if maximum is not None and v > maximum:
            self.bad(path, f"must be <= {maximum:.0e}, got {v}{why}")
        return v

    def string(self, d: Mapping[str, Any], key: str, path: str, *, choices: tuple[str, ...] | None = None) -> str | None:
        if key not in d:
            return None
        v = d[key]
        if not isinstance(v, str):
            self.bad(path, f"must be text, got {v!r}")
            return None
        if choices is not None and v not in choices:
            close = difflib.get_close_matches(v, choices, n=1, cutoff=0.5)
            hint = f"did you mean {close[0]!r}? " if close else ""
            self.bad(path, f"{v!r} is not one of {list(choices)}; {hint}".rstrip("; ").rstrip())
        return v

    def gains(self, d: Mapping[str, Any], key: str, path: str) -> None:
        if key not in d:
            return
        v = d[key]
        vals = v if isinstance(v, list) else [v]
        if len(vals) not in (1, 2) or not all(
            isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) and x > 0 for x in vals
        ):
            self.bad(path, f"must be a positive number or [tangential, heading], got {v!r}")


_TOP = ("study", "model", "trajectory", "controller", "disturbances", "perturbations", "initial")
MAX_RUNS = 10**9
"""Upper bound of ``study.runs`` (per trajectory and controller): a sweep of more runs is refused
at validation, before any work."""

_STUDY = (
    "kind",
    "name",
    "runs",
    "seed",
    "dt",
    "t_final",
    "chunk_size",
    "metrics",
    "window",
    "include_ideal",
    "histories",
    "engine",
)
_MODEL = ("robot", "gallery", "entry_point", "parameters")
_TRAJ = ("builtin", "name", "xi", "eta", "time_law", "heading", "t0")
_CTRL = ("names", "omega", "zeta", "kappa", "max_heading_correction", "accel_std")
_DIST = (
    "parameter_scale",
    "lateral",
    "longitudinal",
    "heading",
    "position_noise",
    "heading_noise",
    "measure_every",
    "process_noise",
    "torque_limit",
    "delay_steps",
    "external_force",
    "force_arm",
    "divergence_error",
)
_PERT = ("parameters", "q0", "qd0")
_ONE = ("dist", "mean", "std", "low", "high", "grid", "apply")
_INITIAL = ("q0", "qd0")


def _check_distribution(ck: _Checker, spec: Any, path: str, *, parameter: bool) -> None:
    if not isinstance(spec, dict):
        ck.bad(path, "must be a table such as { dist = \"normal\", mean = 1.0, std = 0.05 } or { grid = [...] }")
        return
    ck.keys(spec, path, _ONE if parameter else tuple(k for k in _ONE if k != "apply"))
    ck.string(spec, "apply", f"{path}.apply", choices=("scale", "value"))
    if "grid" in spec:
        g = spec["grid"]
        others = sorted(set(spec) - {"grid", "apply"})
        if others:
            ck.bad(path, f"a grid takes no {others}; give either grid = [...] or a distribution")
        if not (
            isinstance(g, list)
            and g
            and all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in g)
        ):
            ck.bad(f"{path}.grid", f"must be a non-empty list of finite numbers, got {g!r}")
        return
    kind = ck.string(spec, "dist", f"{path}.dist", choices=DISTRIBUTIONS)
    if "dist" not in spec:
        ck.bad(path, "needs dist = \"normal\" | \"uniform\" or grid = [...]")
        return
    need = {"normal": ("mean", "std"), "uniform": ("low", "high")}.get(kind or "", ())
    for k in need:
        if k not in spec:
            ck.bad(f"{path}", f"dist {kind!r} needs {k!r}")
    wrong = sorted((set(spec) & set(_ONE)) - {"dist", "apply", *need})  # unknown keys are reported above
    if kind in ("normal", "uniform") and wrong:
        ck.bad(f"{path}.{wrong[0]}", f"dist {kind!r} takes {list(need)}, not {wrong}")
    if kind == "normal":
        ck.number(spec, "mean", f"{path}.mean")
        ck.number(spec, "std", f"{path}.std", nonnegative=True)
    if kind == "uniform":
        lo, hi = ck.number(spec, "low", f"{path}.low"), ck.number(spec, "high", f"{path}.high")
        if lo is not None and hi is not None and not lo <= hi:
            ck.bad(f"{path}.high", f"must be >= low ({lo}), got {hi}")


def _check(data: dict, ck: _Checker) -> None:
    ck.keys(data, "", _TOP)
    st = ck.table(data, "study", "study")
    ck.keys(st, "study", _STUDY)
    kind = ck.string(st, "kind", "study.kind", choices=KINDS) or "tracking"
    if "runs" not in st:
        ck.bad("study", "needs runs = <Monte-Carlo runs per trajectory> (>= 1)")
    ck.integer(
        st,
        "runs",
        "study.runs",
        minimum=1,
        maximum=MAX_RUNS,
        why=" (at ~10⁴ rollouts/s on two cores 10⁹ runs take more than a day; split the study)",
    )
    ck.integer(st, "seed", "study.seed", minimum=0)
    dt = ck.number(st, "dt", "study.dt", positive=True)
    T = ck.number(st, "t_final", "study.t_final", positive=True)
    if dt is not None and T is not None and dt > T:
        ck.bad("study.dt", f"dt = {dt} is longer than t_final = {T}")
    ck.integer(st, "chunk_size", "study.chunk_size", minimum=1)
    ck.string(st, "name", "study.name")
    if "include_ideal" in st and not isinstance(st["include_ideal"], bool):
        ck.bad("study.include_ideal", f"must be true or false, got {st['include_ideal']!r}")
    metrics_ok = ROBUSTNESS_METRICS + ROBUSTNESS_EXTRA_METRICS if kind == "robustness" else TRACKING_METRICS
    if "metrics" in st:
        ms = st["metrics"]
        if not isinstance(ms, list) or not ms:
            ck.bad("study.metrics", f"must be a non-empty list of {list(metrics_ok)}")
        else:
            for i, m in enumerate(ms):
                if m not in metrics_ok:
                    close = difflib.get_close_matches(str(m), metrics_ok, n=1, cutoff=0.5)
                    ck.bad(
                        f"study.metrics[{i}]",
                        f"unknown metric {m!r} for a {kind} study; "
                        + (f"did you mean {close[0]!r}?" if close else f"choose from {list(metrics_ok)}"),
                    )
    if "window" in st:
        w = st["window"]
        if kind != "robustness":
            ck.bad("study.window", "window is a setting of robustness studies (pos_rms)")
        elif not (
            isinstance(w, list)
            and len(w) == 2
            and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in w)
            and w[0] <= w[1]
        ):
            ck.bad("study.window", f"must be [start, end] with start <= end (s), got {w!r}")
        elif T is not None and not (w[0] <= T and w[1] > 0):
            ck.bad("study.window", f"{w} must overlap the run (0, {T}] s")
    if "include_ideal" in st and kind != "robustness":
        ck.bad("study.include_ideal", "include_ideal is a setting of robustness studies")
    if "engine" in st:
        if kind != "robustness":
            ck.bad("study.engine", "engine is a setting of robustness studies (the tracking study runs ukdyn.fast batch kernels)")
        else:
            ck.string(st, "engine", "study.engine", choices=STUDY_ENGINES)
    if "histories" in st:
        if not isinstance(st["histories"], bool):
            ck.bad("study.histories", f"must be true or false, got {st['histories']!r}")
        elif kind != "robustness":
            ck.bad("study.histories", "histories (error vs time per rollout) are stored by robustness studies")

    md = ck.table(data, "model", "model")
    ck.keys(md, "model", _MODEL)
    given = [k for k in ("robot", "gallery", "entry_point") if k in md]
    if len(given) != 1:
        ck.bad("model", f"give exactly one of robot, gallery, entry_point (got {given or 'none'})")
    ck.string(md, "robot", "model.robot", choices=ROBOTS)
    if "gallery" in md:
        from ..systems.gallery import DEMOS

        ck.string(md, "gallery", "model.gallery", choices=tuple(DEMOS))
    ep = ck.string(md, "entry_point", "model.entry_point")
    if ep is not None and not re.fullmatch(r"[A-Za-z_][\w.]*:[A-Za-z_]\w*", ep):
        ck.bad("model.entry_point", f"must be 'package.module:function', got {ep!r}")
    pars = ck.table(md, "parameters", "model.parameters")
    for k in pars:
        ck.number(pars, k, f"model.parameters.{k}")
    unknown = sorted(set(pars) - set(UNICYCLE_PARAMETERS)) if md.get("robot") == "unicycle" else []
    if unknown:
        ck.bad("model.parameters", f"unknown unicycle parameter(s) {unknown}; Table 1 has {list(UNICYCLE_PARAMETERS)}")
    if kind == "robustness" and (given and given != ["robot"]):
        ck.bad("model", "a robustness study runs the paper's robot: robot = \"unicycle\"")

    trajs = data.get("trajectory", [])
    if not isinstance(trajs, list) or not all(isinstance(t, dict) for t in trajs):
        ck.bad("trajectory", "must be an array of tables: [[trajectory]]")
        trajs = []
    needs_plan = "robot" in md or kind == "robustness"
    if needs_plan and not trajs:
        ck.bad("trajectory", "the robot needs at least one [[trajectory]] (builtin = \"ellipse\" or a path)")
    if "gallery" in md and trajs:
        ck.bad("trajectory", "a gallery system brings its own motion; remove [[trajectory]]")
    names = []
    for i, tr in enumerate(trajs):
        p = f"trajectory[{i}]"
        ck.keys(tr, p, _TRAJ)
        b = ck.string(tr, "builtin", f"{p}.builtin", choices=BUILTIN_TRAJECTORIES)
        custom = [k for k in ("xi", "eta", "time_law") if k in tr]
        if b is not None and custom:
            ck.bad(p, f"give builtin or a path (xi, eta, time_law), not both (found {custom})")
        if b is None and "builtin" not in tr:
            for k in ("xi", "eta", "time_law"):
                if k not in tr:
                    ck.bad(p, f"a custom trajectory needs {k!r} (an expression text)")
            for k, var in (("xi", "gamma"), ("eta", "gamma"), ("time_law", "t")):
                if isinstance(tr.get(k), str):
                    _check_expression(ck, tr[k], f"{p}.{k}", var)
                elif k in tr:
                    ck.bad(f"{p}.{k}", f"must be an expression text of {var}, got {tr[k]!r}")
        if "heading" in tr and not (
            isinstance(tr["heading"], str)
            and tr["heading"] in ("forward", "backward", "arctan")
            or isinstance(tr["heading"], (int, float))
            and not isinstance(tr["heading"], bool)
        ):
            ck.bad(f"{p}.heading", f"must be \"forward\", \"backward\", \"arctan\" or an angle (rad), got {tr['heading']!r}")
        if "heading" in tr and b is not None:
            ck.bad(f"{p}.heading", "the built-in trajectories fix their heading branch (-π/2, Tables 2-3)")
        ck.number(tr, "t0", f"{p}.t0")
        nm = tr.get("name", b)
        if nm in names:
            ck.bad(f"{p}.name", f"trajectory name {nm!r} is used twice; give distinct names")
        names.append(nm)
    # the step count of every rollout, as ukdyn.simulate / ukdyn.fast will check it (T a multiple of dt, <= 1e8 steps)
    dt_s, T_s = (st.get("dt", 5e-3), st.get("t_final", 5.0)) if isinstance(st, dict) else (None, None)
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v > 0 for v in (dt_s, T_s)):
        from ..errors import ArgumentError
        from ..validation import time_steps

        t0s = {tr["t0"] if isinstance(tr.get("t0"), (int, float)) and math.isfinite(tr["t0"]) else 0.0 for tr in trajs}
        for t0 in sorted(t0s or {0.0}):
            try:
                time_steps(float(T_s), float(dt_s), t0=float(t0))
            except ArgumentError as exc:
                ck.bad("study.t_final", str(exc))
                break

    ct = ck.table(data, "controller", "controller")
    ck.keys(ct, "controller", _CTRL)
    allowed = ROBUSTNESS_CONTROLLERS if kind == "robustness" else ("paper", "none")
    if "names" in ct:
        nms = ct["names"]
        if not isinstance(nms, list) or not nms or not all(isinstance(x, str) for x in nms):
            ck.bad("controller.names", f"must be a non-empty list of {list(allowed)}")
        else:
            for i, c in enumerate(nms):
                if c not in allowed:
                    close = difflib.get_close_matches(c, allowed, n=1, cutoff=0.5)
                    ck.bad(
                        f"controller.names[{i}]",
                        f"unknown controller {c!r} for a {kind} study; "
                        + (f"did you mean {close[0]!r}?" if close else f"choose from {list(allowed)}"),
                    )
            if len(set(nms)) != len(nms):
                ck.bad("controller.names", f"controllers repeated: {nms}")
    gains = [k for k in ct if k != "names"]
    if kind != "robustness" and gains:
        ck.bad(
            f"controller.{gains[0]}",
            f"{gains} are gains of the robustness controllers; the tracking study runs the model's own UK/UEP law",
        )
    for k in ("omega", "zeta"):
        ck.gains(ct, k, f"controller.{k}")
    for k in ("kappa", "accel_std", "max_heading_correction"):
        ck.number(ct, k, f"controller.{k}", positive=True)

    ds = ck.table(data, "disturbances", "disturbances")
    ck.keys(ds, "disturbances", _DIST)
    if ds and kind != "robustness":
        ck.bad(
            "disturbances",
            "disturbances (EKF, noise, plant-model mismatch) belong to a robustness study; "
            "a tracking study perturbs with [perturbations]",
        )
    for k in ("lateral", "longitudinal", "heading"):
        ck.number(ds, k, f"disturbances.{k}")
    for k in ("position_noise", "heading_noise"):
        ck.number(ds, k, f"disturbances.{k}", nonnegative=True)
    if ("position_noise" in ds or "heading_noise" in ds) and (
        bool(ds.get("position_noise", 0)) != bool(ds.get("heading_noise", 0))
    ):
        ck.bad(
            "disturbances.heading_noise",
            "give both position_noise and heading_noise (> 0) or neither (with one of them zero the EKF's R is singular)",
        )
    ck.integer(ds, "measure_every", "disturbances.measure_every", minimum=1)
    ck.number(ds, "torque_limit", "disturbances.torque_limit", positive=True)
    ck.number(ds, "divergence_error", "disturbances.divergence_error", positive=True)
    ck.number(ds, "force_arm", "disturbances.force_arm")
    ck.integer(ds, "delay_steps", "disturbances.delay_steps", minimum=0, maximum=1000)
    if "external_force" in ds:
        ef = ds["external_force"]
        if not (
            isinstance(ef, list)
            and len(ef) == 2
            and all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in ef)
        ):
            ck.bad("disturbances.external_force", f"must be [Fx, Fy] (N, world frame), got {ef!r}")
    if "process_noise" in ds:
        pn = ds["process_noise"]
        vals = pn if isinstance(pn, list) else [pn]
        if not all(isinstance(x, (int, float)) and not isinstance(x, bool) and x >= 0 for x in vals) or (
            isinstance(pn, list) and len(pn) != 3
        ):
            ck.bad("disturbances.process_noise", f"must be a number >= 0 or [fx, fy, mz] (N, N, N m), got {pn!r}")
    sc = ck.table(ds, "parameter_scale", "disturbances.parameter_scale")
    for k in sc:
        if k not in ("m", "I_zz", "sigma", "R", "L"):
            close = difflib.get_close_matches(k, ("m", "I_zz", "sigma", "R", "L"), n=1, cutoff=0.4)
            ck.bad(
                f"disturbances.parameter_scale.{k}",
                f"unknown parameter {k!r} of the unicycle; "
                + (f"did you mean {close[0]!r}?" if close else "choose from ['I_zz', 'L', 'R', 'm', 'sigma']"),
            )
        ck.number(sc, k, f"disturbances.parameter_scale.{k}", positive=True)

    pt = ck.table(data, "perturbations", "perturbations")
    ck.keys(pt, "perturbations", _PERT)
    if pt and kind == "robustness":
        ck.bad("perturbations", "a robustness study draws its cases from [disturbances]; [perturbations] is for tracking studies")
    for group in _PERT:
        g = ck.table(pt, group, f"perturbations.{group}")
        for name, spec in g.items():
            _check_distribution(ck, spec, f"perturbations.{group}.{name}", parameter=group == "parameters")

    ini = ck.table(data, "initial", "initial")
    ck.keys(ini, "initial", _INITIAL)
    for k in _INITIAL:
        if k in ini and not (
            isinstance(ini[k], list)
            and all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in ini[k])
        ):
            ck.bad(f"initial.{k}", f"must be a list of finite numbers, got {ini[k]!r}")
    if ini and kind == "robustness":
        ck.bad("initial", "a robustness study starts from the plan's state (offsets in [disturbances])")


def _check_expression(ck: _Checker, text: str, path: str, var: str) -> None:
    import sympy as sp

    from ..errors import ExpressionError
    from ..expressions import parse_expression

    try:
        parse_expression(text, {var: sp.Symbol(var, real=True)})
    except ExpressionError as exc:
        ck.bad(path, str(exc))


# ----------------------------------------------------------------------------- the scenario
@dataclass(frozen=True, eq=False)
class Scenario:
    """A validated scenario: the TOML data with defaults filled in.

    Attributes
    ----------
    data : dict
        Plain data (TOML types only), defaults filled in; shipped to workers.
    source : str
        File name (or ``<text>``), for messages.
    text : str
        The original text (kept in the manifest of the output directory).
    lines : dict of str to int
        Line of every key path (:func:`key_lines`).
    """

    data: dict
    source: str
    text: str
    lines: dict = field(default_factory=dict)

    @property
    def kind(self) -> str:
        return self.data["study"]["kind"]

    @property
    def fingerprint(self) -> str:
        """SHA-256 (first 16 hex digits) of the data with defaults: equal for the same study.

        Key order counts (random perturbations draw in file order), so it is kept.
        """
        blob = json.dumps(self.data, separators=(",", ":")).encode()
        return hashlib.sha256(blob).hexdigest()[:16]

    def line(self, path: str) -> int | None:
        return _line_of(self.lines, path)

    def error(self, problems: list[tuple[str, str]]) -> ScenarioError:
        """A :class:`ScenarioError` for (key path, message) pairs found after validation."""
        return ScenarioError(self.source, [Problem(p, m, self.line(p)) for p, m in problems])


def _defaults(data: dict) -> dict:
    d = copy.deepcopy(data)
    st = d.setdefault("study", {})
    kind = st.setdefault("kind", "tracking")
    st.setdefault("seed", 0)
    st.setdefault("dt", 5e-3)
    st.setdefault("t_final", 5.0)
    st.setdefault("name", "sweep")
    st["dt"], st["t_final"] = float(st["dt"]), float(st["t_final"])
    ct = d.setdefault("controller", {})
    md = d.setdefault("model", {})
    if kind == "robustness":
        st.setdefault("metrics", list(ROBUSTNESS_METRICS))
        st.setdefault("include_ideal", True)
        st.setdefault("window", [0.4 * st["t_final"], st["t_final"]])
        st["window"] = [float(x) for x in st["window"]]
        ct.setdefault("names", ["paper", "regular", "lqr"])
        for k, v in (("omega", 40.0), ("zeta", 1.0), ("kappa", 8.0), ("accel_std", 20.0)):
            ct.setdefault(k, v)
        from ..robots.unicycle_robustness import COMBINED

        ds = d.setdefault("disturbances", {})
        if not ds:  # the combined perturbation COMBINED, as ukdyn robustness by default
            ds.update(
                {
                    "parameter_scale": dict(COMBINED.parameter_scale),
                    "lateral": COMBINED.lateral,
                    "heading": COMBINED.heading,
                    "position_noise": COMBINED.position_noise,
                    "heading_noise": COMBINED.heading_noise,
                }
            )
    else:
        st.setdefault("metrics", ["x_rms", "y_rms", "final_error"] if ("robot" in md or d.get("trajectory")) else ["final_state"])
        ct.setdefault("names", ["paper"] if ("robot" in md or d.get("trajectory")) else ["none"])
    d.setdefault("trajectory", [])
    d.setdefault("perturbations", {})
    return d


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            raise ValueError(f"a scenario holds finite numbers only, got {v}")
        return repr(v)  # shortest text that reads back to the same float
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)  # a TOML basic string
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, Mapping):
        return "{ " + ", ".join(f"{_toml_key(k)} = {_toml_value(x)}" for k, x in v.items()) + " }"
    raise TypeError(f"cannot write {type(v).__name__} to a scenario")


def _toml_key(k: str) -> str:
    return k if re.fullmatch(r"[A-Za-z0-9_\-]+", k) else json.dumps(k)


def scenario_text(data: Mapping[str, Any]) -> str:
    """The TOML text of scenario data (top-level tables and arrays of tables of plain values).

    Floats are written with ``repr`` so they read back bit for bit; the text
    parses (:func:`parse_scenario`) to the same data.

    Parameters
    ----------
    data : mapping
        ``{"study": {...}, "trajectory": [{...}, ...], ...}``.
    """
    out: list[str] = []
    for name, table in data.items():
        items = table if isinstance(table, list) else [table]
        for t in items:
            if not isinstance(t, Mapping):
                raise TypeError(f"scenario section {name!r} must be a table or an array of tables")
            out.append(f"[[{name}]]" if isinstance(table, list) else f"[{name}]")
            out += [f"{_toml_key(k)} = {_toml_value(v)}" for k, v in t.items()]
            out.append("")
    return "\n".join(out)


def parse_scenario(text: str, *, source: str = "<text>", full: bool = True) -> Scenario:
    """Validate a scenario text (TOML) in full and return it with defaults filled in.

    With ``full`` (default) the names the scenario uses are also checked against
    the model (parameters, coordinates, state sizes), which builds the model
    (and, for an entry point, imports and runs user code).

    Parameters
    ----------
    text : str
        The scenario as TOML text.
    source : str
        Where the text came from, quoted in error messages.
    full : bool
        Also check the names against the model (builds it).

    Raises
    ------
    ScenarioError
        Listing every problem with its key path and line; a TOML syntax error
        is reported with the line tomllib gives.
    """
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        m = re.search(r"line (\d+)", str(exc))
        raise ScenarioError(source, [Problem("<toml>", f"not valid TOML: {exc}", int(m.group(1)) if m else None)]) from None
    lines = key_lines(text)
    ck = _Checker(lines)
    _check(data, ck)
    problems = list(ck.problems)
    if full and not any(p.path == "model" or p.path.startswith(("model.", "study.kind")) for p in problems):
        # the checks that need the model (parameter / coordinate names, sizes), on the same list
        from .engines import semantic_problems

        try:
            sem = semantic_problems(_defaults(data))
        except Exception as exc:  # noqa: BLE001 - defaults of a broken file: report what was found
            sem = [("model", f"cannot check the names against the model: {type(exc).__name__}: {exc}")]
        seen = {(p.path, p.message) for p in problems}
        traj_bad = any(p.path.startswith("trajectory") for p in problems)  # already said, with its key and line
        problems += [
            Problem(pth, msg, _line_of(lines, pth))
            for pth, msg in sem
            if (pth, msg) not in seen and not (traj_bad and pth == "trajectory" and msg.startswith("cannot build the trajectory"))
        ]
    if problems:
        problems.sort(key=lambda p: (p.line is None, p.line or 0))
        raise ScenarioError(source, problems)
    return Scenario(data=_defaults(data), source=source, text=text, lines=lines)


def load_scenario(path: str | os.PathLike[str], *, full: bool = True) -> Scenario:
    """Read and validate a scenario file, or a built-in one by name (:func:`builtin_scenarios`).

    Parameters
    ----------
    path : str or os.PathLike
        A TOML scenario file, or the name of a built-in scenario.
    full : bool
        Also check the names against the model, as :func:`parse_scenario`.

    Raises
    ------
    ScenarioError
        Every problem of the file at once (key path, line, fix).
    FileNotFoundError
        For a path that does not exist and is not a built-in name.
    """
    p = Path(path)
    if not p.exists() and str(path) in builtin_scenarios():
        p = builtin_scenario_path(str(path))
    if not p.is_file():
        raise FileNotFoundError(f"scenario file {path} not found (built-in scenarios: {builtin_scenarios()})")
    return parse_scenario(p.read_text(encoding="utf-8"), source=str(path), full=full)


def builtin_scenarios() -> list[str]:
    """Names of the scenario files shipped in ``ukdyn/sweep/scenarios``."""
    d = resources.files("ukdyn.sweep") / "scenarios"
    return sorted(f.name[:-5] for f in d.iterdir() if f.name.endswith(".toml"))


def builtin_scenario_path(name: str) -> Path:
    """Path of a built-in scenario (e.g. ``"robustness"``).

    Parameters
    ----------
    name : str
        One of :func:`builtin_scenarios`.
    """
    if name not in builtin_scenarios():
        raise FileNotFoundError(f"no built-in scenario {name!r}; choose from {builtin_scenarios()}")
    return Path(str(resources.files("ukdyn.sweep") / "scenarios" / f"{name}.toml"))
