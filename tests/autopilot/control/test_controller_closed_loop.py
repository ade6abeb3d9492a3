"""Closed loop on the Eq. 13 plant (tests/plant_eq13.py, RK4 1 kHz): exactness and scenarios."""

import dataclasses
import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

import autopilot.control.controller as ctl
from autopilot.control.controller import Controller
from autopilot.control.gains import load_gains
from glmav.params import load_vehicle
from glmav.signals import Measurement, Reference
from tests.plant_eq13 import (
    hover_state,
    no_loads,
    scenario2_loads,
    simulate_continuous,
    simulate_discrete,
)

VP = load_vehicle(nominal=True)
PAPER = load_gains("paper")
ROBUST = load_gains("robust")
HOLD = Reference.hold((0.0, 0.0, -100.0), 0.0)


def moving(a=2.0, w=0.8, yaw=0.4, yaw0=0.0):
    """A reference with non-zero derivatives up to p_d^(4) and psi_d'' (ERRATA 1, 4)."""

    def f(t):
        def d(k, phase=0.0):  # k-th derivative of sin(w t + phase)
            return w**k * math.sin(w * t + phase + k * math.pi / 2)

        p = tuple((a * d(k), a * d(k, math.pi / 2), (-100.0 if k == 0 else 0.0) + 0.5 * a * d(k))
                  for k in range(5))
        return Reference(p, (yaw0 + yaw * d(0), yaw * d(1), yaw * d(2)))

    return f


def circle(a=5.0, w=0.3):
    def f(t):
        s, c = math.sin(w * t), math.cos(w * t)
        p = ((a * s, a * (1 - c), -100.0 - 0.5 * a * s),
             (a * w * c, a * w * s, -0.5 * a * w * c),
             (-a * w**2 * s, a * w**2 * c, 0.5 * a * w**2 * s),
             (-a * w**3 * c, -a * w**3 * s, 0.5 * a * w**3 * c),
             (a * w**4 * s, -a * w**4 * c, -0.5 * a * w**4 * s))
        return Reference(p, (0.3 * s, 0.3 * w * c, -0.3 * w * w * s))

    return f


def _exact_gains():
    return dataclasses.replace(PAPER, feedback="state", mbar_Nm=0.0, f2bar_N_per_s2=0.0)


START = [  # (position offset, eta, omega, psi_d offset): tilted, spinning
    ((0.5, -0.4, 0.3), (0.1, -0.05, 0.0), (0.2, 0.1, -0.3), 0.0),
    ((-1.0, 0.2, -0.5), (-0.15, 0.2, 1.0), (-0.3, 0.4, 0.5), 0.0),
    # yaw 3.0 against psi_d = -3.0: the wrapped error (ERRATA 8) is -0.28 rad, through +-pi
    ((0.3, 0.3, 0.0), (0.05, 0.05, 3.0), (0.0, 0.0, 0.2), -3.0),
]


@pytest.mark.parametrize("dp, eta, w, yaw0", START)
def test_state_feedback_cancels_exactly(dp, eta, w, yaw0):
    # With M_bar = F2_bar = 0 and no loads, Eq. 29 and Eq. 32 are r' = -c r exactly: any misprint
    # of Eq. 18/20/26/30/31/34 (ERRATA 1, 4, 5, 8) would break it.
    c = Controller(VP, _exact_gains())
    ref = moving(yaw0=yaw0)
    x0 = tuple(np.r_[np.array(ref(0.0).p[0]) + dp, ref(0.0).p[1], eta, w])
    r = simulate_continuous(c, x0, 4.0, 1e-3, ref)
    t = r["t"]
    if yaw0:
        assert abs(r["x"][-1, 8] - ref(t[-1]).psi[0] - 2 * math.pi) < 1e-2  # the short way
    assert_allclose(r["r_p"], r["r_p"][0] * np.exp(-PAPER.cp_per_s * t)[:, None],
                    rtol=0, atol=1e-8 * np.abs(r["r_p"][0]).max())
    assert_allclose(r["r_psi"], r["r_psi"][0] * np.exp(-PAPER.cpsi_per_s * t),
                    rtol=0, atol=1e-8 * abs(r["r_psi"][0]))


def _misprint_yaw_drift(eta, w, jxx, jyy, jzz):
    """ERRATA 5's misprint: -Q w instead of -Q' w in X2 (Eq. 34)."""
    phi, theta = eta[0], eta[1]
    q_w = (math.sin(phi) * w[1] + math.cos(phi) * w[2]) / math.cos(theta)
    gy = (jxx - jzz) * w[2] * w[0] / jyy
    gz = (jyy - jxx) * w[0] * w[1] / jzz
    return q_w - (math.sin(phi) * gy + math.cos(phi) * gz) / math.cos(theta)


def test_exactness_test_detects_errata5_misprint(monkeypatch):
    monkeypatch.setattr(ctl, "yaw_drift_eq26", _misprint_yaw_drift)
    c = Controller(VP, _exact_gains())
    dp, eta, w, _ = START[0]
    ref = moving()
    x0 = tuple(np.r_[np.array(ref(0.0).p[0]) + dp, ref(0.0).p[1], eta, w])
    r = simulate_continuous(c, x0, 2.0, 1e-3, ref)
    dev = np.abs(r["r_psi"] - r["r_psi"][0] * np.exp(-PAPER.cpsi_per_s * r["t"])).max()
    assert dev > 1e-3


def _run(gains, ref_fn, loads, t_end, lateral=False, noise=None, x0=None):
    c = Controller(VP, gains)
    r = simulate_discrete(c, x0 or hover_state(), t_end, ref_fn, loads, lateral=lateral,
                          noise=noise)
    err = r["x"][:, :3] - r["ref_p"]
    return r, err


def test_paper_preset_converges_without_loads():
    r, err = _run(PAPER, lambda t: Reference.hold((0.0, 0.0, -100.0), 0.5), no_loads, 25.0,
                  x0=hover_state((1.0, -1.0, -99.0)))
    assert not r["singular"].any()
    # ERRATA: 5 % settling ~ 6 s, 2 % ~ 8 s (slow poles -0.5 +- 0.87j); after 25 s < 1 mm
    e = np.linalg.norm(err, axis=1) / np.linalg.norm(err[0])
    t = r["t"]
    assert e[t > 8.5].max() < 0.02 < e[t < 6.0].max()
    assert np.abs(err[-1]).max() < 1e-3
    assert_allclose(r["x"][-1, 8], 0.5, atol=1e-4)


def test_paper_preset_shows_errata_offset_under_scenario2():
    r, err = _run(PAPER, lambda t: HOLD, scenario2_loads, 30.0)
    late = r["t"] > 15.0
    mean = err[late].mean(axis=0)
    assert 1.5 < abs(mean[0]) < 3.5 and 1.5 < abs(mean[1]) < 3.5  # ERRATA: ~2.5 m per axis
    assert abs(mean[2]) < 0.2


@pytest.mark.parametrize("ref_fn", [lambda t: HOLD, circle()], ids=["hold", "circle"])
def test_robust_preset_rejects_scenario2(ref_fn):
    r, err = _run(ROBUST, ref_fn, scenario2_loads, 30.0, lateral=True)
    late = r["t"] > 10.0
    rms = math.sqrt((err[late] ** 2).sum(axis=1).mean())
    assert rms <= 0.05
    # the extended state carries the constant part of Phi_p (ERRATA: ~14 m/s^4)
    assert 8.0 < np.abs(r["phi_p_hat"][late, :2].mean(axis=0)).min() < 20.0


def _noise(seed, level=0.03, floors=(0.1, 0.1, 0.01, 0.01), p_ref=(0.0, 0.0, -100.0)):
    """Scenario 3 noise: std_k = level max(|x_k - x_ref_k|, floor) (the scenario files' rule)."""
    rng = np.random.default_rng(seed)

    def corrupt(m):
        def c(v, fl, ref):
            return tuple(v[i] + rng.normal() * level * max(abs(v[i] - ref[i]), fl)
                         for i in range(3))

        z = (0.0, 0.0, 0.0)
        return Measurement(m.t_s, c(m.p_ned_m, floors[0], p_ref), c(m.v_ned_m_s, floors[1], z),
                           c(m.eta_rad, floors[2], z), c(m.omega_frd_rad_s, floors[3], z))

    return corrupt


def test_robust_preset_sane_with_3_percent_noise():
    r, err = _run(ROBUST, circle(), scenario2_loads, 30.0, lateral=True, noise=_noise(3))
    late = r["t"] > 10.0
    rms = math.sqrt((err[late] ** 2).sum(axis=1).mean())
    assert rms <= 0.05
    assert not r["singular"].any()
    assert np.degrees(np.abs(r["x"][:, 6:8]).max()) < 30.0
