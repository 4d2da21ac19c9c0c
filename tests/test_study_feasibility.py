"""A torque limit below what the plan itself needs is reported before a study runs (issue: honest metrics).

planned_torque is the feedforward on the planned motion through computed_torque; it is checked against
the paper's UK/UEP tracking law (Eqs. (81)-(84), another code path) evaluated on the planned state."""

import warnings

import numpy as np
import pytest

from ukdyn.control import Disturbances, FastLaw, paper_law
from ukdyn.errors import UnrealizableTrajectoryWarning
from ukdyn.planning import T, Plan, TimeLaw, eight_path, paper_eight
from ukdyn.robots import unicycle_robustness as ur


@pytest.mark.parametrize("t", [0.3, 1.7, 4.2])
def test_planned_torque_equals_the_paper_law_on_the_plan(t):
    plan, plant = paper_eight(), ur.default_plant()
    q, qd = plan.state(t)
    u = FastLaw(paper_law(), plan.reference)(t, q, qd)
    peak, at = ur.planned_torque(plan, plant, np.array([t]))
    assert at == t and peak == pytest.approx(float(np.max(np.abs(u))), rel=1e-10)


def test_planned_torque_scales_with_the_true_plant():
    # the planned accelerations are fixed: M and I_zz x 1.3 scale the inertial part of the torques
    plan, plant = paper_eight(), ur.default_plant()
    ts = np.linspace(0.0, 5.0, 201)
    nominal, _ = ur.planned_torque(plan, plant, ts)
    heavy, _ = ur.planned_torque(plan, plant, ts, plant.parameters(scale={"m": 1.3, "I_zz": 1.3}))
    assert 2.0 < nominal < 3.0 and heavy > nominal
    with pytest.raises(ValueError, match="non-empty array of finite times"):
        ur.planned_torque(plan, plant, np.array([np.nan]))
    bad = plant.parameters(scale={"m": float("nan")})  # a NaN torque is reported, not lost behind later samples
    peak, at = ur.planned_torque(plan, plant, ts, bad)
    assert np.isnan(peak) and at == ts[0]


def test_study_warns_and_records_an_infeasible_plan():
    fast = Plan(eight_path(), TimeLaw(1.5 * T, name="1.5 rad/s"), name="fast-eight")
    limit = Disturbances(lateral=0.2, heading=0.3, torque_limit=2.0)
    with pytest.warns(UnrealizableTrajectoryWarning, match=r"'fast-eight' needs 11.1 N m .* torque limit of 2 N m"):
        ctx = ur.build_study_context(trajectories=("ellipse", (fast, 2.5)), controllers=("kanayama",),
                                     disturbances=limit, engine="python")
    st = ur.study_settings(ctx, 1)
    assert st["infeasible"] == ["fast-eight"]
    assert st["planned_peak_torque"]["ellipse"] < 0.3 < 11.0 < st["planned_peak_torque"]["fast-eight"] < 11.2
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ok = ur.build_study_context(trajectories=("ellipse",), controllers=("kanayama",), disturbances=limit,
                                    engine="python")
    assert ur.study_settings(ok, 1)["infeasible"] == []
    free = ur.build_study_context(trajectories=("ellipse",), controllers=("kanayama",), engine="python")
    assert "infeasible" not in ur.study_settings(free, 1)
