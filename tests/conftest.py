"""Shared test configuration: a fast, deterministic hypothesis profile."""

from __future__ import annotations

from hypothesis import HealthCheck, settings

# Property tests draw a seed and build well-conditioned matrices from it, so a
# few dozen examples per property cover the shapes; derandomize keeps CI stable.
settings.register_profile(
    "ukdyn",
    max_examples=40,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.load_profile("ukdyn")


# --- shared models (fixtures here, never imported from another test module) ---------------------

import pytest  # noqa: E402
import sympy as sp  # noqa: E402

import ukdyn  # noqa: E402


@pytest.fixture
def rod_pendulum() -> ukdyn.MechanicalSystem:
    """A point mass on a massless rod in Cartesian coordinates (x, y), one holonomic constraint
    x² + y² = ℓ², m = 1.3 kg, g = 9.81 m/s², ℓ = 0.7 m."""
    c = ukdyn.coordinates("x y")
    x, y = c.q
    m, g, ell = sp.symbols("m g ell", positive=True)
    f = ukdyn.HolonomicConstraint(x**2 + y**2 - ell**2, name="rod")
    return ukdyn.MechanicalSystem(coords=c, mass_matrix=sp.diag(m, m), forces=sp.Matrix([0, -m * g]),
                                  parameters={"m": 1.3, "g": 9.81, "ell": 0.7}, constraints=(f,))


@pytest.fixture(scope="session")
def paper():
    """The paper's unicycle with the tracking law of Eq. (88) on the ellipse, compiled by ukdyn.fast
    with numba and as pure Python: ``(tracking, plant, plan, compiled, pure)``."""
    pytest.importorskip("numba")
    from ukdyn import fast
    from ukdyn.robots import unicycle_tracking

    tr = unicycle_tracking()
    plant = tr.system.eliminate_constraints(on_manifold=True)
    plan = ukdyn.paper_ellipse()
    y, t = plant.coords.q[1], plant.coords.t
    outs = {"y": y - sp.Function("eta")(t)}
    comp = fast.compile_system(plant, law=tr.law, reference=plan, outputs=outs, backend="numba")
    pure = fast.compile_system(plant, law=tr.law, reference=plan, outputs=outs, backend="python")
    return tr, plant, plan, comp, pure


# --- shared multibody states (factories: the tests choose the robot and the angles) -------------

import numpy as np  # noqa: E402


def _standing_quadruped(robot, *, height=0.35, hfe=0.6, kfe=-1.2):
    """A standing configuration of the shipped box quadruped."""
    q = robot.neutral()
    for leg in ("FL", "FR", "HL", "HR"):
        q[robot.model.joints[robot.joint_id(leg + "_HFE")].idx_q] = hfe
        q[robot.model.joints[robot.joint_id(leg + "_KFE")].idx_q] = kfe
    q[2] = height
    return q


def _four_bar_state(theta, omega):
    """Consistent parallelogram four-bar state at crank angle theta and rate omega."""
    return np.array([theta, -theta, theta]), np.array([omega, -omega, omega])


@pytest.fixture(scope="session")
def standing_quadruped():
    """``standing_quadruped(robot, *, height=0.35, hfe=0.6, kfe=-1.2)``: a standing configuration q of
    the shipped box quadruped (base height, hip and knee flexion of every leg)."""
    return _standing_quadruped


@pytest.fixture(scope="session")
def four_bar_state():
    """``four_bar_state(theta, omega)``: a consistent (q, v) of the parallelogram four-bar at crank
    angle theta and crank rate omega."""
    return _four_bar_state
