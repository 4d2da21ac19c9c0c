"""Robustness studies of a user's own unicycle (`parameters=`, `ukdyn robustness --param`): every
controller is designed on that model, checked against the unicycle's inverse dynamics in closed form."""

import json

import numpy as np
import pytest

import ukdyn
from ukdyn.cli import main
from ukdyn.control import Disturbances, make_controller
from ukdyn.robots import unicycle_robustness as ur
from ukdyn.robots.unicycle import TABLE1

HEAVY = {"m": 6.0, "I_zz": 0.15, "R": 0.05, "sigma": 0.3}


def _inverse_dynamics(plan, t, p):
    """Wheel torques of the planned motion from M q'' = Q_sigma + Q_r + B_u u on the rolling manifold:
    forward force (u1 + u2)/R = m v' + sigma v, yaw moment L (u1 - u2)/R = I_zz phi'' (Eqs. (43), (60))."""
    ev = plan.evaluate(t)
    c, s = np.cos(ev["phi"]), np.sin(ev["phi"])
    v = c * ev["xi_d"] + s * ev["eta_d"]
    vd = c * ev["xi_dd"] + s * ev["eta_dd"]
    f = p["m"] * vd + p["sigma"] * v
    mz = p["I_zz"] * ev["phi_dd"]
    return np.stack([p["R"] / 2 * (f + mz / p["L"]), p["R"] / 2 * (f - mz / p["L"])], axis=-1)


@pytest.mark.parametrize("name", ["regular-bounded", "lqr-bounded", "paper"])
def test_controllers_of_a_custom_robot_feed_its_own_inverse_dynamics(name):
    plan = ukdyn.paper_eight()
    plant = ur.default_plant(HEAVY)
    p = {**TABLE1, **HEAVY}
    c = make_controller(name, plan, plant=plant, t_final=3.0)
    ts = np.linspace(0.3, 2.9, 7)
    if name == "paper":
        u = np.array([c(t, *plan.state(t)) for t in ts])
    else:
        u = np.array([c.feedforward(t) for t in ts])
    ref = _inverse_dynamics(plan, ts, p)
    np.testing.assert_allclose(u, ref, rtol=1e-9, atol=1e-12 * np.abs(ref).max())
    table1 = _inverse_dynamics(plan, ts, TABLE1)
    assert np.abs(table1 - ref).max() > 0.5 * np.abs(ref).max()  # the Table 1 law would be far off


def test_default_plant_parameters_are_checked_and_shared():
    assert ur.default_plant(HEAVY) is ur.default_plant(dict(HEAVY))
    assert ur.default_plant({"m": TABLE1["m"]}) is ur.default_plant()  # Table 1 itself
    assert ur.law_parameters(ur.default_plant()) is None
    assert ur.law_parameters(ur.default_plant(HEAVY)) == {**TABLE1, **HEAVY}
    with pytest.raises(ukdyn.UkdynError, match="unknown unicycle parameter"):
        ur.default_plant({"mass": 3.0})
    with pytest.raises(ukdyn.UkdynError, match="finite numbers"):
        ur.default_plant({"m": float("nan")})
    with pytest.raises(ukdyn.UkdynError, match="must be > 0"):
        ur.default_plant({"m": -1.0})
    with pytest.raises(ukdyn.UkdynError, match="text"):
        ur.default_plant({"m": "3"})


def test_study_of_a_custom_robot_is_exact_in_the_ideal_case():
    """Ideal case (exact plant and start) on the heavy robot: the bounded designs track to < 1e-8 m; the
    settings record the robot."""
    res = ur.robustness_study(trajectories=("ellipse",), runs=1, controllers=("regular-bounded", "lqr-bounded"),
                              t_final=0.6, disturbances=Disturbances(lateral=0.02), engine="python", workers=1,
                              parameters=HEAVY)
    ideal = [r for r in res.rows if r["case"] == "ideal"]
    assert len(ideal) == 2 and all(r["pos_rms"] < 1e-8 for r in ideal)
    assert res.settings["parameters"] == {k: v for k, v in {**TABLE1, **HEAVY}.items() if k != "H"}  # H: geometry only
    run = [r for r in res.rows if r["case"] != "ideal"]
    assert all(r["final_error"] < 1e-3 for r in run)


def test_cli_param(tmp_path):
    out = tmp_path / "heavy"
    rc = main(["robustness", "--param", "m=6", "--param", "R=0.05", "--runs", "1", "--t-final", "0.3", "--trajectory", "eight",
               "--controllers", "regular-bounded", "--position-noise", "0", "--heading-noise", "0", "--no-figures", "--no-progress",
               "--engine", "python", "--out", str(out)])
    assert rc == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["settings"]["parameters"]["m"] == 6.0 and s["settings"]["parameters"]["R"] == 0.05
    import csv

    rows = list(csv.DictReader((out / "results.csv").open()))
    ideal = [r for r in rows if r["case"] == "ideal"]
    assert len(ideal) == 1 and all(float(r["pos_rms [m]"]) < 1e-8 for r in ideal)  # the heavy robot's laws (Table 1's: 7 mm)
    with pytest.raises(SystemExit):
        main(["robustness", "--param", "mass=6", "--runs", "1", "--no-figures", "--out", str(tmp_path / "bad")])


@pytest.mark.slow
def test_custom_robot_fast_engine_equals_python():
    """The compiled study loop on the heavy robot (its own plant kernels, laws and ports) gives the Python
    rollouts' rows: positions to 1e-12 m, torques to 1e-10 N m (measured 2e-14 and 3e-13)."""
    pytest.importorskip("numba")
    d = Disturbances(lateral=0.05, heading=0.05, position_noise=1e-3, heading_noise=1e-3, parameter_scale={"m": 1.1})
    rows = {eng: ur.robustness_study(trajectories=("ellipse",), runs=2, t_final=1.0, disturbances=d, engine=eng,
                                     controllers=("regular-bounded", "lqr-bounded", "kanayama", "dfl", "paper"),
                                     workers=1, parameters=HEAVY).rows for eng in ("python", "fast")}
    assert len(rows["python"]) == len(rows["fast"]) == 15
    for a, b in zip(rows["python"], rows["fast"]):
        assert (a["controller"], a["case"]) == (b["controller"], b["case"])
        np.testing.assert_allclose([a["pos_rms"], a["final_error"]], [b["pos_rms"], b["final_error"]], rtol=0, atol=1e-12)
        np.testing.assert_allclose(a["peak_torque"], b["peak_torque"], rtol=0, atol=1e-10)
