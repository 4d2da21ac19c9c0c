"""Chaplygin sleigh and vertical rolling disk vs hand-derived reduced
(minimal-velocity) models; energy and constraint work; drift."""

import numpy as np
import pytest

import ukdyn
from ukdyn.systems import rolling_disk as rd
from ukdyn.systems import sleigh as sl
from ukdyn.stabilization import drift, simulate_projected

RTOL = 1e-10


def test_sleigh_matches_reduced_equations():
    s = sl.chaplygin_sleigh()
    m, I, a = sl.DEFAULTS["m"], sl.DEFAULTS["I_G"], sl.DEFAULTS["a"]
    rng = np.random.default_rng(5)
    for _ in range(20):
        x, y, th, v, w = rng.uniform(-2, 2, 5)
        q, qd = sl.sleigh_state(s, x, y, th, v, w)
        # reduced model: v' = a ω², ω' = -m a v ω / (I + m a²); lateral speed a ω
        vd = a * w**2
        wd = -m * a * v * w / (I + m * a**2)
        lat, latd = a * w, a * wd
        e, n = np.array([np.cos(th), np.sin(th)]), np.array([-np.sin(th), np.cos(th)])
        acc = (vd - lat * w) * e + (latd + v * w) * n
        qdd = np.array([*acc, wd])
        F = m * (latd + v * w)  # lateral edge force
        res = ukdyn.forward_dynamics(s, 0.0, q, qd)
        np.testing.assert_allclose(res.qdd, qdd, rtol=0, atol=RTOL * np.linalg.norm(qdd))
        Qc = F * np.array([-np.sin(th), np.cos(th), -a])
        np.testing.assert_allclose(res.Qc, Qc, rtol=0, atol=RTOL * max(np.linalg.norm(Qc), 1e-300) + 1e-14)
        assert abs(res.Qc @ qd) <= 1e-12 * (np.linalg.norm(res.Qc) * np.linalg.norm(qd) + 1e-300)


def test_rolling_disk_matches_reduced_equations():
    s = rd.rolling_disk()
    m, R, g, al = (rd.DEFAULTS[k] for k in ("m", "R", "g", "alpha"))
    Ia = m * R**2 / 2
    rng = np.random.default_rng(6)
    for _ in range(20):
        x, y, th, ph, w, sp_ = rng.uniform(-3, 3, 6)
        q, qd = rd.disk_state(s, x, y, th, ph, w, sp_)
        # Chaplygin reduction: θ'' = 0, (m R² + I_a) φ'' = m g sin α R cos θ
        thdd, phdd = 0.0, m * g * np.sin(al) * R * np.cos(th) / (m * R**2 + Ia)
        xdd = R * (np.cos(th) * phdd - np.sin(th) * w * sp_)
        ydd = R * (np.sin(th) * phdd + np.cos(th) * w * sp_)
        qdd = np.array([xdd, ydd, thdd, phdd])
        res = ukdyn.forward_dynamics(s, 0.0, q, qd)
        np.testing.assert_allclose(res.qdd, qdd, rtol=0, atol=RTOL * np.linalg.norm(qdd))
        Qc = np.diag([m, m, m * R**2 / 4, Ia]) @ qdd - np.array([m * g * np.sin(al), 0, 0, 0])
        np.testing.assert_allclose(res.Qc, Qc, rtol=0, atol=RTOL * np.linalg.norm(Qc))
        assert abs(res.Qc @ qd) <= 1e-12 * np.linalg.norm(res.Qc) * np.linalg.norm(qd)


@pytest.mark.parametrize("make", [sl.demo, rd.demo])
def test_energy_and_drift(make):
    d = make()
    r = ukdyn.simulate(d.system, d.q0, d.qd0, t_final=2.0, dt=0.01)
    E = np.array([d.energy(t, q, v) for t, q, v in zip(r.t, r.q, r.qd)])
    assert np.ptp(E) <= 1e-8 * max(1.0, abs(E[0]))  # measured ≤ 1e-9 over 10 s
    rp = simulate_projected(d.system, d.q0, d.qd0, t_final=1.0, dt=0.01)
    assert drift(d.system, rp)["g"].max() <= 1e-12


def test_sleigh_settles_on_a_straight_line():
    d = sl.demo()
    r = ukdyn.simulate(d.system, d.q0, d.qd0, t_final=6.0, dt=0.01)
    assert abs(r.qd[-1, 2]) < 0.05 * abs(d.qd0[2])  # yaw rate decays (ω' ∝ -v ω)
