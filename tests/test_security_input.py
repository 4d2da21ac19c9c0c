"""No user text ever runs: the public API, found by introspection, refuses hostile strings.

Every callable in the ``__all__`` of ``ukdyn``, ``ukdyn.control``,
``ukdyn.systems``, ``ukdyn.fast`` and ``ukdyn.robots`` (functions, and classes
through their ``__init__``) is called once per parameter with that parameter
replaced by a payload that SymPy's ``sympify`` would execute (it is Python code
that sets a flag in ``builtins`` and writes a canary file), alone and nested in
lists, an object array and a dict; the other parameters are valid (a small
baseline per callable, :data:`BASELINE`).  Each call must

* run nothing (no flag, no canary file), and
* raise a ukdyn error (:class:`ukdyn.UkdynError`), unless the parameter is in
  :data:`TEXT_PARAMETERS`, the short list of parameters that legitimately take
  text (names, labels, paths); for those only the first condition is checked.

A new public callable without a baseline fails :func:`test_every_public_callable_has_a_baseline`,
so it cannot escape the check; a new one that forwards text to sympify fails the canary.
"""

from __future__ import annotations

import builtins
import importlib
import inspect
import signal
import tempfile
from functools import cached_property
from pathlib import Path

import numpy as np
import pytest
import sympy as sp

import ukdyn

PACKAGES = ("ukdyn", "ukdyn.control", "ukdyn.systems", "ukdyn.fast", "ukdyn.robots")
FLAG = "UKDYN_SECURITY_CANARY"
CANARY = Path(tempfile.mkdtemp(prefix="ukdyn-canary-")) / "CANARY"
PAYLOAD = (f"__import__('builtins').__dict__.__setitem__({FLAG!r}, 1) or "
           f"__import__('pathlib').Path({str(CANARY)!r}).write_text('x')")


def hostile_forms():
    """The payload alone and nested as a matrix, a vector, an object array and a dict."""
    return {
        "text": PAYLOAD,
        "list": [PAYLOAD],
        "matrix": [[PAYLOAD, 0], [0, 1]],
        "object-array": np.array([PAYLOAD, 1.0], dtype=object),
        "dict": {"x": PAYLOAD},
    }


def _ran() -> bool:
    return bool(getattr(builtins, FLAG, False)) or CANARY.exists()


def _reset() -> None:
    if hasattr(builtins, FLAG):
        delattr(builtins, FLAG)
    if CANARY.exists():
        CANARY.unlink()


# Parameters that legitimately take arbitrary text: only "nothing runs" is checked for them.
TEXT_PARAMETERS: dict[tuple[str, str], str] = {
    ("*", "name"): "a label (of a model, constraint, path, sensor, ...); stored and printed, never parsed",
    ("MechanicalSystem", "input_names"): "labels of the inputs; stored and printed only",
    ("NumericSystem", "coordinate_names"): "labels of the coordinates; stored and printed only",
    ("NumericSystem", "input_names"): "labels of the inputs; stored and printed only",
    ("validate_system", "input_names"): "labels of the inputs; counted, never parsed",
    ("run_demo", "out_dir"): "an output directory path; used as a filesystem path only",
    ("write_study", "out_dir"): "an output directory path; used as a filesystem path only",
    ("CompiledSystem", "key"): "the cache key label of a generated module; stored and printed only",
    ("CompiledSystem", "source_path"): "where the generated module lives; stored and printed only",
    ("is_sampled", "controller"): "a predicate on any object; text is simply not a sampled controller",
    ("linearize", "independent_coordinates"): "names (or indices) of coordinates, matched against the model's",
    ("linearize", "independent_speeds"): "names (or indices) of coordinates, matched against the model's",
    ("consistent_state", "independent_coordinates"): "names (or indices) of coordinates, matched against the model's",
    ("consistent_state", "independent_speeds"): "names (or indices) of coordinates, matched against the model's",
}

# Plain result records: they store what they are given and convert nothing; they are built
# with every field set to the payload and must run nothing (no error is required).
RECORDS = {"SimulationResult", "SymbolicUK", "SystemTerms", "UKResult", "InputRecovery", "Rollout",
           "StudyResult", "BatchResult", "FastResult", "UKSolution", "Linearization", "ModelProblem",
           "TrackingMetrics"}


class Fixtures:
    """Valid objects, built once and only when a baseline needs them."""

    @cached_property
    def coords(self):
        return ukdyn.coordinates("x y")

    @cached_property
    def pendulum(self):
        c = self.coords
        x, y = c.q
        m, g, l = sp.symbols("m g l", positive=True)
        return ukdyn.MechanicalSystem(coords=c, mass_matrix=m * sp.eye(2), forces=sp.Matrix([0, -m * g]),
                                      parameters={"m": 1.0, "g": 9.81, "l": 1.0},
                                      constraints=(ukdyn.HolonomicConstraint(x**2 + y**2 - l**2, name="rod"),),
                                      input_matrix=sp.Matrix([[1], [0]]), name="pendulum")

    @cached_property
    def numeric(self):
        return self.pendulum.numeric

    @cached_property
    def unicycle(self):
        from ukdyn.robots import unicycle

        return unicycle()

    @cached_property
    def law(self):
        from ukdyn.control import paper_law

        return paper_law()

    @cached_property
    def plan(self):
        return ukdyn.paper_ellipse()

    @cached_property
    def plant(self):
        from ukdyn.control import ParametricPlant

        return ParametricPlant(self.unicycle.eliminate_constraints(on_manifold=True))

    @cached_property
    def holonomic(self):
        x, y = self.coords.q
        return ukdyn.HolonomicConstraint([x - sp.Function("xi")(self.coords.t)], name="track")

    @cached_property
    def controller(self):
        return lambda t, q, qd: np.zeros(2)

    @cached_property
    def sensor(self):
        from ukdyn.control import pose_sensor

        return pose_sensor(6 // 2, sigma=[1e-3, 1e-3, 1e-3])

    @cached_property
    def ekf(self):
        from ukdyn.control import Disturbances, make_ekf

        return make_ekf(self.plant, 0.01, Disturbances(position_noise=1e-3, heading_noise=1e-3))

    @cached_property
    def compiled(self):
        from ukdyn.fast import compile_system

        return compile_system(self.pendulum, backend="python", cache=False)

    @cached_property
    def study(self):
        from ukdyn.control import StudyResult

        return StudyResult(rows=[], t=np.zeros(1), errors={}, paths={}, references={})


def _sym_args(F):
    return dict(M=sp.eye(2), Q=sp.Matrix([0, -1]), A=sp.Matrix([[1, 0]]), b=sp.Matrix([0]))


def _tmp_out():
    return Path(tempfile.mkdtemp(prefix="ukdyn-sec-out-")) / "out"


# A valid call of every public callable (required parameters at least), as a function of the fixtures.
BASELINE = {
    "ukdyn.AccelerationConstraint": lambda F: dict(h=[F.coords.qdd[0]]),
    "ukdyn.HolonomicConstraint": lambda F: dict(f=[F.coords.q[0]]),
    "ukdyn.VelocityConstraint": lambda F: dict(g=[F.coords.qd[0]]),
    "ukdyn.Constraint": lambda F: dict(exprs=sp.Matrix([F.coords.q[0]]), name="c"),
    "ukdyn.ButcherTableau": lambda F: dict(c=np.array([0.0]), a=np.zeros((1, 1)), b=np.array([1.0]), order=1),
    "ukdyn.Coordinates": lambda F: dict(q=F.coords.q, qd=F.coords.qd, qdd=F.coords.qdd, t=F.coords.t),
    "ukdyn.IndexOneForm": lambda F: dict(A=sp.Matrix([[1, 0]]), b=sp.Matrix([0]), groups=(("c", 1),)),
    "ukdyn.MechanicalSystem": lambda F: dict(coords=F.coords, mass_matrix=sp.eye(2), forces=sp.Matrix([0, -1])),
    "ukdyn.NumericSystem": lambda F: dict(n=2, mass_matrix=lambda t, q: np.eye(2), forces=lambda t, q, qd: np.zeros(2)),
    "ukdyn.Path": lambda F: dict(xi=sp.cos(ukdyn.planning.GAMMA), eta=sp.sin(ukdyn.planning.GAMMA)),
    "ukdyn.TimeLaw": lambda F: dict(gamma=ukdyn.planning.T),
    "ukdyn.Plan": lambda F: dict(path=ukdyn.ellipse_path(), law=ukdyn.linear_time_law()),
    "ukdyn.TrackingLaw": lambda F: dict(system=F.unicycle, trajectory=F.law.trajectory),
    "ukdyn.TrackingDerivation": lambda F: dict(system=F.unicycle, trajectory=F.law.trajectory),
    "ukdyn.NumericTrackingLaw": lambda F: dict(derivation=F.law.derivation),
    "ukdyn.TrackingController": lambda F: dict(law=F.law.numeric, reference=F.plan.reference),
    "ukdyn.coordinates": lambda F: dict(names="x y"),
    "ukdyn.eight_path": lambda F: {},
    "ukdyn.ellipse_path": lambda F: {},
    "ukdyn.linear_time_law": lambda F: {},
    "ukdyn.quadratic_time_law": lambda F: {},
    "ukdyn.paper_eight": lambda F: {},
    "ukdyn.paper_ellipse": lambda F: {},
    "ukdyn.forward_dynamics": lambda F: dict(system=F.pendulum, t=0.0, q=[0.0, -1.0], qd=[0.0, 0.0]),
    "ukdyn.index_one_form": lambda F: dict(constraints=[F.holonomic], coords=F.coords),
    "ukdyn.input_null_space": lambda F: dict(B_u=sp.Matrix([[1], [0]])),
    "ukdyn.input_null_space_numeric": lambda F: dict(B_u=np.array([[1.0], [0.0]])),
    "ukdyn.integrate_fixed_step": lambda F: dict(f=lambda t, z: -z, z0=np.ones(1), t0=0.0, dt=0.1, n_steps=2),
    "ukdyn.rk_step": lambda F: dict(f=lambda t, z: -z, t=0.0, z=np.ones(1), dt=0.1),
    "ukdyn.ratio_constraint": lambda F: dict(M=sp.eye(2), Q_b=sp.Matrix([0, -1]), B=sp.Matrix([[1], [1]]),
                                       coords=F.coords, rows=(0, 1), column=0),
    "ukdyn.recover_inputs": lambda F: dict(B_u=np.eye(2), Q_t=np.ones(2)),
    "ukdyn.simulate": lambda F: dict(system=F.pendulum, q0=[0.0, -1.0], qd0=[0.0, 0.0], t_final=0.02, dt=0.01),
    "ukdyn.state_function": lambda F: dict(system=F.pendulum),
    "ukdyn.symbolic_udwadia_kalaba": lambda F: _sym_args(F),
    "ukdyn.udwadia_kalaba": lambda F: dict(M=np.eye(2), Q=np.ones(2), A=np.ones((1, 2)), b=np.ones(1)),
    "ukdyn.underactuation_constraint": lambda F: dict(M=sp.eye(2), Q_b=sp.Matrix([0, -1]), B_u=sp.Matrix([[1], [0]]),
                                                coords=F.coords),
    "ukdyn.underactuation_terms": lambda F: dict(M=np.eye(2), Q_b=np.ones(2), B_u=np.array([[1.0], [0.0]])),
    "ukdyn.validate_system": lambda F: dict(coords=F.coords, mass_matrix=sp.eye(2), forces=sp.Matrix([0, -1])),
    # ukdyn.control
    "ukdyn.control.Disturbances": lambda F: {},
    "ukdyn.control.CorrectionBound": lambda F: {},
    "ukdyn.control.LateralErrorBound": lambda F: dict(law=importlib.import_module("ukdyn.control").LQRTracking(
        plant=F.plant, feedforward=F.controller, plan=F.plan, Q=np.eye(6), R=np.eye(2), t_final=0.1)),
    "ukdyn.control.KanayamaTracking": lambda F: dict(plant=F.plant, plan=F.plan),
    "ukdyn.control.DFLTracking": lambda F: dict(plant=F.plant, plan=F.plan),
    "ukdyn.control.computed_torque": lambda F: dict(plant=F.plant, t=0.0, q=F.plan.state(0.0)[0],
                                                    qd=F.plan.state(0.0)[1], a_v=0.0, a_w=0.0),
    "ukdyn.control.make_controller": lambda F: dict(name="kanayama", plan=F.plan, plant=F.plant),
    "ukdyn.control.planned_torque": lambda F: dict(plan=F.plan, plant=F.plant, times=np.zeros(1)),
    "ukdyn.control.unicycle_channels": lambda F: dict(R=0.1, L=0.3),
    "ukdyn.control.ExtendedKalmanFilter": lambda F: dict(step=F.ekf.step, sensors=(F.sensor,), process_cov=np.eye(6)),
    "ukdyn.control.FastLaw": lambda F: dict(law=F.law, reference=F.plan.reference),
    "ukdyn.control.LQRTracking": lambda F: dict(plant=F.plant, feedforward=F.controller, plan=F.plan, Q=np.eye(6), R=np.eye(2),
                                  t_final=0.1),
    "ukdyn.control.ParametricPlant": lambda F: dict(system=F.unicycle.eliminate_constraints(on_manifold=True)),
    "ukdyn.control.ConstrainedPlant": lambda F: dict(system=F.unicycle),
    "ukdyn.control.consistent_state": lambda F: dict(system=F.pendulum, q=[0.0, -1.0], qd=[0.0, 0.0]),
    "ukdyn.control.SampledFeedback": lambda F: dict(law=F.controller, reference_state=F.plan.state),
    "ukdyn.control.Sensor": lambda F: dict(name="s", h=F.sensor.h, sigma=np.ones(3)),
    "ukdyn.control.stabilized_constraint": lambda F: dict(constraint=F.holonomic, coords=F.coords, omega=1.0),
    "ukdyn.control.check_second_order_gains": lambda F: dict(omega=1.0, zeta=1.0, size=1),
    "ukdyn.control.dlqr_gain": lambda F: dict(Ad=np.eye(1), Bd=np.eye(1), Q=np.eye(1), R=np.eye(1)),
    "ukdyn.control.zoh_discretize": lambda F: dict(A=-np.eye(1), B=np.eye(1), dt=0.1),
    "ukdyn.control.linearize": lambda F: dict(plant=F.plant, t=0.0, z=np.zeros(6), u=np.zeros(2)),
    "ukdyn.control.lqr_gain": lambda F: dict(A=-np.eye(1), B=np.eye(1), Q=np.eye(1), R=np.eye(1)),
    "ukdyn.control.make_ekf": lambda F: dict(plant=F.plant, dt=0.01, dist=ukdyn.control.Disturbances(position_noise=1e-3,
                                                                                      heading_noise=1e-3)),
    "ukdyn.control.manifold_basis": lambda F: dict(plant=F.plant, t=0.0, z=np.zeros(6)),
    "ukdyn.control.observability_matrix": lambda F: dict(Phi=np.eye(2), H=np.eye(2)),
    "ukdyn.control.odometry_sensor": lambda F: dict(L=0.3, R=0.1, sigma=0.01),
    "ukdyn.control.paper_law": lambda F: {},
    "ukdyn.control.perturbed_initial_state": lambda F: dict(plan=F.plan, dist=ukdyn.control.Disturbances()),
    "ukdyn.control.place_gain": lambda F: dict(A=np.zeros((1, 1)), B=np.eye(1), poles=[-1.0]),
    "ukdyn.control.pose_sensor": lambda F: dict(n=3, sigma=[1e-3, 1e-3, 1e-3]),
    "ukdyn.control.regular_law": lambda F: {},
    "ukdyn.control.is_sampled": lambda F: dict(controller=F.controller),
    "ukdyn.control.robustness_study": lambda F: dict(trajectories=("ellipse",), runs=1, controllers=("paper",), t_final=0.01,
                                       dt=0.005, include_ideal=False, workers=1),
    "ukdyn.control.rollout": lambda F: dict(plant=F.plant, controller=lambda t, q, qd: np.zeros(2), q0=F.plan.state(0.0)[0],
                              qd0=F.plan.state(0.0)[1], t_final=0.01, dt=0.005),
    "ukdyn.control.tracking_metrics": lambda F: dict(plan=F.plan, ro=ukdyn.simulate(
        F.pendulum, [0.0, -1.0], [0.0, 0.0], t_final=0.01, dt=0.01)),
    "ukdyn.control.travel_direction": lambda F: dict(plan=F.plan),
    "ukdyn.control.write_study": lambda F: dict(res=F.study, out_dir=_tmp_out(), figures=False),
    # public callables of other branches (ukdyn.linearize, control.manifold_lqr, ...): used once merged
    "ukdyn.linearize": lambda F: dict(system=F.pendulum, q=[0.0, -1.0], qd=[0.0, 0.0]),
    "ukdyn.control.manifold_lqr": lambda F: dict(lin=ukdyn.linearize(F.pendulum, [0.0, -1.0], [0.0, 0.0]),
                                                 Q=np.eye(4), R=np.eye(1)),
    "ukdyn.control.uk_ekf_step": lambda F: dict(system=F.pendulum, dt=0.01),
    "ukdyn.control.constraint_sensor": lambda F: dict(system=F.pendulum),
    # ukdyn.systems
    "ukdyn.systems.run_demo": lambda F: dict(name="pendulum", out_dir=_tmp_out(), t_final=0.02, dt=0.01, animation=False),
    # ukdyn.fast
    "ukdyn.fast.CompiledSystem": lambda F: dict(module=F.compiled._m, backend="python", key="k", n=2,
                                     defaults={"m": 1.0, "g": 9.81, "l": 1.0}, angle0=np.zeros(2),
                                     from_cache=False, build_time=0.0, source_path="", tableau=ukdyn.RK4),
    "ukdyn.fast.available_backends": lambda F: {},
    "ukdyn.fast.cache_dir": lambda F: {},
    "ukdyn.fast.clear_cache": lambda F: {},
    "ukdyn.fast.compile_system": lambda F: dict(system=F.pendulum, backend="python", cache=False),
    "ukdyn.fast.uk_solve": lambda F: dict(M=np.eye(2), Q=np.ones(2), A=np.ones((1, 2)), b=np.ones(1)),
    "ukdyn.fast.uk_solve_sparse": lambda F: dict(M=np.eye(2), Q=np.ones(2), A=np.ones((1, 2)), b=np.ones(1)),
    # ukdyn.robots
    "ukdyn.robots.UnicycleTracking": lambda F: dict(system=F.unicycle, law=F.law),
    "ukdyn.robots.unicycle": lambda F: {},
    "ukdyn.robots.unicycle_tracking": lambda F: {},
}

# Callables whose call does something other than compute from its arguments (no parameters to attack).
NO_PARAMETERS = {"available_backends", "cache_dir", "clear_cache", "paper_eight", "paper_ellipse"}


def public_callables():
    """``{"package.name": callable}``; an object exported by several packages is listed once."""
    out, seen = {}, set()
    for pkg in PACKAGES:
        mod = importlib.import_module(pkg)
        for name in mod.__all__:
            obj = getattr(mod, name)
            if inspect.isclass(obj) and issubclass(obj, BaseException):
                continue
            if not callable(obj) or name.startswith("_") or id(obj) in seen:
                continue
            seen.add(id(obj))
            out[f"{pkg}.{name}"] = obj
    return out


def _short(key: str) -> str:
    return key.rsplit(".", 1)[1]


CALLABLES = public_callables()


def parameters_of(obj):
    sig = inspect.signature(obj)
    return [p for p in sig.parameters.values()
            if p.kind not in (inspect.Parameter.VAR_POSITIONAL, inspect.Parameter.VAR_KEYWORD)]


CASES = [(key, p.name) for key, obj in sorted(CALLABLES.items()) if _short(key) not in RECORDS
         for p in parameters_of(obj)]

_F = Fixtures()


def test_every_public_callable_has_a_baseline():
    """A new public function or class must get a baseline here (or be a declared record)."""
    missing = sorted(k for k in CALLABLES if k not in BASELINE and _short(k) not in RECORDS)
    assert not missing, f"add a valid baseline call to BASELINE for the new public callables {missing}"
    assert len(CASES) > 150  # the walk found the API (about 300 parameters)


def _is_text_parameter(func: str, param: str) -> bool:
    return ("*", param) in TEXT_PARAMETERS or (_short(func), param) in TEXT_PARAMETERS


class _Timeout(Exception):
    pass


def _call_limited(fn, kwargs, seconds=20):
    def alarm(signum, frame):
        raise _Timeout(f"call took more than {seconds} s")

    old = signal.signal(signal.SIGALRM, alarm)
    signal.alarm(seconds)
    try:
        return fn(**kwargs)
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


SLOW_BASELINES = {"robustness_study"}  # a whole (one-run) study: about 10 s
CACHE_MUTATORS = {"clear_cache"}
"""Callables that delete kernel-cache entries: they run on a temporary cache, never on the user's (the
suite used to empty the developer's and CI's cache, so every later compile started cold)."""


def _isolate(name: str, tmp_path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    if _short(name) in CACHE_MUTATORS:
        monkeypatch.setenv("UKDYN_CACHE_DIR", str(tmp_path / "kernel-cache"))


@pytest.mark.parametrize("name", [pytest.param(k, marks=pytest.mark.slow) if _short(k) in SLOW_BASELINES else k
                                  for k in sorted(CALLABLES) if _short(k) not in RECORDS])
def test_baseline_is_a_valid_call(name, tmp_path, monkeypatch):
    """The baselines are real calls: each one runs without error, so a refusal below is caused
    by the hostile parameter and not by an unrelated bad argument."""
    _isolate(name, tmp_path, monkeypatch)
    _call_limited(CALLABLES[name], BASELINE[name](_F), seconds=60)


def attack(func: str, obj, base: dict, param: str, text_ok: bool) -> list[str]:
    """Every hostile form of ``param``; the problems found (empty when all is well)."""
    problems = []
    for form, value in hostile_forms().items():
        _reset()
        err = None
        try:
            _call_limited(obj, {**base, param: value})
        except _Timeout:
            raise
        except Exception as exc:  # noqa: BLE001 - classified below
            err = exc
        ran = _ran()
        _reset()
        if ran:
            problems.append(f"{func}({param}=<{form} payload>) RAN the payload: text reached eval")
        elif text_ok:
            continue
        elif err is None:
            problems.append(f"{func}({param}=<{form} payload>) accepted text without an error")
        elif not isinstance(err, ukdyn.UkdynError):
            problems.append(f"{func}({param}=<{form} payload>) raised {type(err).__name__}: {err} — expected "
                            "a ukdyn error naming the argument")
    return problems


@pytest.mark.parametrize("func, param", CASES, ids=[f"{f}-{p}" for f, p in CASES])
def test_hostile_text_never_runs(func, param, tmp_path, monkeypatch):
    _isolate(func, tmp_path, monkeypatch)
    problems = attack(func, CALLABLES[func], BASELINE[func](_F), param, _is_text_parameter(func, param))
    assert not problems, "\n".join(problems)


@pytest.mark.filterwarnings("ignore::DeprecationWarning")  # SymPy: non-Expr objects in a Matrix
def test_the_cache_mutators_leave_the_users_cache_alone(tmp_path, monkeypatch):
    from ukdyn import fast

    monkeypatch.setenv("UKDYN_CACHE_DIR", str(tmp_path / "users-cache"))
    real = fast.cache_dir()
    real.mkdir(mode=0o700, parents=True, exist_ok=True)
    entry = real / "k_sentinel_python.py"
    entry.write_text("x = 1\n")
    entry.with_suffix(".idx").write_text("{}")
    for name in sorted(k for k in CALLABLES if _short(k) in CACHE_MUTATORS):
        with monkeypatch.context() as m:
            _isolate(name, tmp_path, m)
            _call_limited(CALLABLES[name], BASELINE[name](_F))
    assert entry.is_file(), "a baseline call emptied the configured kernel cache"
    assert CACHE_MUTATORS <= {_short(k) for k in CALLABLES}
    fast.clear_cache()  # not isolated: the sentinel goes, so the check above can fail
    assert not entry.exists()


@pytest.mark.filterwarnings("ignore::DeprecationWarning")  # SymPy: non-Expr objects in a Matrix
def test_the_attack_catches_a_function_that_forwards_text_to_sympy():
    """The check above can fail: a function handing its argument to sp.Matrix is caught running
    the payload, one refusing with a builtin error is caught as a weak answer."""
    def naive(M):
        return sp.Matrix(M)

    def builtin_error(x):
        raise ValueError("bad")

    assert any("RAN the payload" in p for p in attack("naive", naive, {}, "M", text_ok=False))
    assert any("expected a ukdyn error" in p for p in attack("b", builtin_error, {}, "x", text_ok=False))
    assert not _ran()


@pytest.mark.parametrize("name", sorted(k for k in CALLABLES if _short(k) in RECORDS))
def test_records_store_text_without_running_it(name):
    obj = CALLABLES[name]
    kwargs = {p.name: PAYLOAD for p in parameters_of(obj) if p.default is inspect.Parameter.empty}
    _reset()
    try:
        obj(**kwargs)
    except Exception:  # noqa: BLE001 - a record may refuse; it must not run anything
        pass
    assert not _ran()


@pytest.mark.filterwarnings("ignore::DeprecationWarning")  # SymPy: non-Expr objects in a Matrix
def test_payload_is_live():
    """The payload really runs when SymPy parses it (otherwise the tests above prove nothing)."""
    _reset()
    sp.Matrix([[PAYLOAD]])
    assert _ran()
    _reset()
    assert not _ran()
