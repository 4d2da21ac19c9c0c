"""Exports to .mat and HDF5: read the files back, check values, units and attributes."""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp
from scipy.io import loadmat

import ukdyn
from ukdyn.errors import ModelError, OutputExistsError
from ukdyn.export import export_hdf5, export_mat, result_variables

h5py = pytest.importorskip("h5py")


@pytest.fixture(scope="module")
def pendulum_result():
    c = ukdyn.coordinates("x theta")
    x, th = c.q
    m, g = sp.symbols("m g", positive=True)
    # a cart on a line (x) with a free rotor (theta), force input on x: simple and unit-mixed
    sysm = ukdyn.MechanicalSystem(coords=c, mass_matrix=sp.diag(m, 2 * m), forces=sp.Matrix([0, -m * g * sp.sin(th)]),
                                  constraints=[ukdyn.HolonomicConstraint(x - th, name="gear")],
                                  parameters={"m": 1.0, "g": 9.81})
    return ukdyn.simulate(sysm, [0.1, 0.1], [0.0, 0.0], t_final=0.2, dt=0.01)


def test_mat_roundtrip_values_units_metadata(tmp_path, pendulum_result):
    r = pendulum_result
    p = export_mat(r, tmp_path / "run.mat", coordinate_units={"x": "m", "theta": "rad"},
                   metadata={"seed": 3, "note": "test"})
    d = loadmat(p, squeeze_me=True, simplify_cells=True)
    np.testing.assert_array_equal(d["t"], r.t)
    np.testing.assert_array_equal(d["q"], r.q)
    np.testing.assert_array_equal(d["Qc"], r.Qc)
    np.testing.assert_array_equal(d["lam"].reshape(r.lam.shape), r.lam)
    np.testing.assert_array_equal(d["residual_f"].reshape(r.residual_f.shape), r.residual_f)
    assert d["units"]["t"] == "s"
    assert list(d["units"]["q"]) == ["m", "rad"]
    assert list(d["units"]["qd"]) == ["m/s", "rad/s"]
    assert list(d["units"]["qdd"]) == ["m/s^2", "rad/s^2"]
    assert list(d["units"]["Qc"]) == ["N", "N m"]
    assert list(d["columns"]["q"]) == ["x", "theta"]
    meta = d["metadata"]
    assert meta["method"] == "RK4" or meta["method"] == r.method
    assert meta["status"] == 0 and meta["seed"] == 3 and meta["note"] == "test"
    assert meta["dt"] == pytest.approx(0.01, rel=1e-12) and meta["t_final"] == pytest.approx(0.2)
    assert meta["version_ukdyn"] == ukdyn.__version__
    assert "Pappalardo" in meta["references"]


def test_hdf5_roundtrip_values_units_attributes(tmp_path, pendulum_result):
    r = pendulum_result
    p = export_hdf5(r, tmp_path / "run.h5", coordinate_units={"x": "m", "theta": "rad"}, metadata={"seed": 3})
    with h5py.File(p, "r") as f:
        np.testing.assert_array_equal(f["t"][()], r.t)
        np.testing.assert_array_equal(f["qd"][()], r.qd)
        np.testing.assert_array_equal(f["residual_acc"][()], r.residual_acc)
        assert f["t"].attrs["units"] == "s"
        assert [s.decode() if isinstance(s, bytes) else s for s in f["q"].attrs["units"]] == ["m", "rad"]
        assert [s.decode() if isinstance(s, bytes) else s for s in f["Qc"].attrs["units"]] == ["N", "N m"]
        assert list(f["lam"].attrs["units"]) == ["unknown"]  # never guessed
        assert "Eq. (26)" in f["Qc"].attrs["description"]
        assert f["q"].dims[0][0].name == "/t"  # t is the time dimension scale
        assert f.attrs["status"] == 0 and f.attrs["seed"] == 3
        assert f.attrs["version_numpy"] == np.__version__
        assert f.attrs["n_steps"] == r.t.size - 1


def test_units_default_to_unknown_not_a_guess(pendulum_result):
    v = result_variables(pendulum_result)
    assert v["q"].units == ("unknown", "unknown")
    assert v["Qc"].units == ("unknown", "unknown")


def test_bad_input_is_refused(tmp_path, pendulum_result):
    with pytest.raises(ModelError, match="theta_typo"):
        export_mat(pendulum_result, tmp_path / "a.mat", coordinate_units={"theta_typo": "rad"})
    with pytest.raises(ModelError, match="no inputs"):
        export_mat(pendulum_result, tmp_path / "a.mat", input_units={"u1": "N"})
    with pytest.raises(ModelError, match=".mat"):
        export_mat(pendulum_result, tmp_path / "a.txt")
    with pytest.raises(ModelError, match="identifier"):
        export_hdf5({"1bad": pendulum_result}, tmp_path / "a.h5")
    with pytest.raises(ModelError, match="metadata value"):
        export_hdf5(pendulum_result, tmp_path / "a.h5", metadata={"x": [1, 2]})
    with pytest.raises(TypeError, match="SimulationResult"):
        export_mat({"a": 1.0}, tmp_path / "a.mat")
    export_mat(pendulum_result, tmp_path / "b.mat")
    with pytest.raises(OutputExistsError):
        export_mat(pendulum_result, tmp_path / "b.mat")
    export_mat(pendulum_result, tmp_path / "b.mat", overwrite=True)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["b.mat"]  # no temporary files left


@pytest.fixture(scope="module")
def paper_runs():
    from ukdyn.robots.paper_study import run_tracking

    plan = ukdyn.paper_ellipse()
    return {"ellipse": run_tracking(plan, dt=5e-3, t_final=0.05)}


@pytest.mark.slow  # ~10 s: the unicycle's law is derived for the fixture
def test_paper_study_export_carries_reference_and_units(tmp_path, paper_runs):
    run = paper_runs["ellipse"]
    pm = export_mat(paper_runs, tmp_path / "paper.mat")
    ph = export_hdf5(paper_runs, tmp_path / "paper.h5")
    d = loadmat(pm, squeeze_me=True, simplify_cells=True)
    e = d["ellipse"]
    np.testing.assert_array_equal(e["q"], run.result.q)
    np.testing.assert_array_equal(e["reference_eta"], run.reference["eta"])
    np.testing.assert_array_equal(e["u"], run.result.u)
    assert list(e["units"]["q"]) == ["m", "m", "rad"] and list(e["units"]["u"]) == ["N m", "N m"]
    assert e["units"]["reference_phi"] == "rad"
    assert list(np.atleast_1d(e["units"]["residual_g"])) == ["m/s"]  # a 1x1 cell, squeezed by loadmat
    assert d["metadata"]["results"] == "ellipse"
    with h5py.File(ph, "r") as f:
        g = f["ellipse"]
        np.testing.assert_array_equal(g["v"][()], run.v)
        assert g.attrs["y_rms_eq100"] == run.y_rms and g.attrs["rms_unit"] == "m"
        # recompute Eq. (100) from the exported arrays
        q, eta = g["q"][()], g["reference_eta"][()]
        assert np.sqrt(np.mean((q[1:, 1] - eta[1:]) ** 2)) == pytest.approx(run.y_rms, rel=1e-14)


def test_lie_group_result_names_q_by_configuration_and_v_by_velocity(tmp_path):
    """A free-flyer run has q with nq = 19 columns and v with nv = 18: q's columns were labelled with the 18
    velocity names (qx under 'root_joint_wx', the last column unnamed)."""
    pytest.importorskip("pinocchio")
    h5py = pytest.importorskip("h5py")
    from ukdyn.multibody import box_quadruped, simulate

    r = box_quadruped()
    q0 = r.neutral()
    q0[7:] = np.tile([0.0, 0.6, -1.2], 4)
    run = simulate(r, q0, np.zeros(r.nv), t_final=0.02, dt=0.01)
    units = {"root_joint_x": "m", "root_joint_qw": "1", "root_joint_vx": "m", "FL_HFE": "rad"}
    v = result_variables(run, coordinate_units=units)
    assert v["q"].columns[:7] == ("root_joint_x", "root_joint_y", "root_joint_z", "root_joint_qx", "root_joint_qy",
                                  "root_joint_qz", "root_joint_qw")
    assert len(v["q"].columns) == 19 and len(v["q"].units) == 19 and v["q"].columns[8] == "FL_HFE"
    assert v["q"].units[0] == "m" and v["q"].units[6] == "1" and v["q"].units[8] == "rad"
    assert v["qd"].columns[0] == "root_joint_vx" and v["qd"].units[0] == "m/s" and v["qd"].units[7] == "rad/s"
    export_hdf5(run, tmp_path / "quad.h5", coordinate_units=units)
    with h5py.File(tmp_path / "quad.h5") as f:
        assert list(f["q"].attrs["columns"])[3] == "root_joint_qx" and np.array_equal(f["q"][()], run.q)
    export_mat(run, tmp_path / "quad.mat")
    mat = loadmat(tmp_path / "quad.mat", squeeze_me=True, simplify_cells=True)
    assert len(mat["columns"]["q"]) == 19 and mat["columns"]["q"][6] == "root_joint_qw"
    with pytest.raises(ModelError, match="root_joint_vxx"):
        result_variables(run, coordinate_units={"root_joint_vxx": "m"})


def test_a_mapping_keeps_each_runs_status_not_the_firsts(tmp_path, pendulum_result):
    """The file-level metadata of a mapping once carried the first run's status, Δt and T for all of them:
    status 0 for a file whose second run had diverged."""
    h5py = pytest.importorskip("h5py")
    c = ukdyn.coordinates("x y")
    x, y = c.q
    p = ukdyn.MechanicalSystem(coords=c, mass_matrix=sp.eye(2), forces=sp.Matrix([0, -9.81]),
                               constraints=[ukdyn.HolonomicConstraint(x**2 + y**2 - 1, name="rod")])
    bad = ukdyn.simulate(p, [1.0, 0.0], [0.0, 0.0], t_final=400.0, dt=100.0)
    assert bad.status == 7  # Status.BLOWUP (simulate said -2 for any divergence before the one status enum)
    runs = {"ok": pendulum_result, "bad": bad}
    export_mat(runs, tmp_path / "two.mat", metadata={"seed": 3})
    d = loadmat(tmp_path / "two.mat", squeeze_me=True, simplify_cells=True)
    assert "status" not in d["metadata"] and d["metadata"]["seed"] == 3 and d["metadata"]["results"] == "ok, bad"
    assert d["ok"]["metadata"]["status"] == pendulum_result.status and d["bad"]["metadata"]["status"] == 7
    assert d["bad"]["metadata"]["dt"] == 100.0 and "diverged" in d["bad"]["metadata"]["message"]
    export_hdf5(runs, tmp_path / "two.h5")
    with h5py.File(tmp_path / "two.h5") as f:
        assert "status" not in f.attrs and "version_ukdyn" in f.attrs
        assert f["bad"].attrs["status"] == 7 and f["ok"].attrs["status"] == pendulum_result.status
