"""The SE(3) geometric law (autopilot.control.se3) against known answers.

- e_R and e_W on hand-computed cases: R_d = I and R a rotation by a about x (or z) gives
  e_R = sin(a) on that axis; R = I, R_d = Rz(90 deg), W_d = e1 gives R^T R_d W_d = e2.
- The attitude loop on the nominal rigid body (J W' = tau - W x J W, R' = R [W]x, integrated by
  RK4 with the law's moment at every stage): each axis of e_R obeys e'' + kw e' + kr e = 0 near
  R_d, so an initial error with e_W = -lambda e_R on the slow root lambda = (kw - sqrt(kw^2 - 4
  kr)) / 2 decays as exp(-lambda t): the fitted slope of log |e_R| matches -lambda within 3 %.
- The nominal still-air drag is zero at hover and opposes a horizontal velocity.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from autopilot.control.se3 import (
    attitude_error,
    attitude_moment,
    rate_error,
    still_air_drag_ned,
)
from autopilot.vehicle import load_nominal_vehicle
from glmav.frames import rotation_rows

VEHICLE = load_nominal_vehicle()
J = (VEHICLE.jxx_kg_m2, VEHICLE.jyy_kg_m2, VEHICLE.jzz_kg_m2)
I3 = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)


def _rows(m: np.ndarray) -> tuple[float, ...]:
    return tuple(float(x) for x in m.ravel())


def _axis_angle(axis, angle: float) -> np.ndarray:
    k = np.asarray(axis, float) / np.linalg.norm(axis)
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(angle) * kx + (1 - math.cos(angle)) * kx @ kx


@pytest.mark.parametrize("a", [0.1, 0.7, -1.2])
def test_attitude_error_hand_computed(a):
    assert_allclose(attitude_error(rotation_rows(a, 0.0, 0.0), I3), (math.sin(a), 0.0, 0.0),
                    atol=1e-15)
    assert_allclose(attitude_error(rotation_rows(0.0, a, 0.0), I3), (0.0, math.sin(a), 0.0),
                    atol=1e-15)
    assert_allclose(attitude_error(rotation_rows(0.0, 0.0, a), I3), (0.0, 0.0, math.sin(a)),
                    atol=1e-15)
    # the error is that of R relative to R_d: the same rotation on both sides gives 0
    rd = rotation_rows(0.3, -0.2, 2.0)
    assert_allclose(attitude_error(rd, rd), (0.0, 0.0, 0.0), atol=1e-15)
    # R = R_d Rx(a): e_R = (sin a, 0, 0) in the body frame
    r = _rows(np.array(rd).reshape(3, 3) @ np.array(rotation_rows(a, 0, 0)).reshape(3, 3))
    assert_allclose(attitude_error(r, rd), (math.sin(a), 0.0, 0.0), atol=1e-14)


def test_rate_error_hand_computed():
    rd = rotation_rows(0.0, 0.0, math.pi / 2)
    assert_allclose(rate_error(I3, (0.0, 0.0, 0.0), rd, (1.0, 0.0, 0.0)), (0.0, -1.0, 0.0),
                    atol=1e-15)
    assert_allclose(rate_error(rd, (0.2, 0.3, -0.1), rd, (0.2, 0.3, -0.1)), (0.0, 0.0, 0.0),
                    atol=1e-15)


def test_moment_at_rest_on_the_desired_attitude_is_zero_and_restores_otherwise():
    kr, kw = (100.0, 100.0, 25.0), (20.0, 20.0, 10.0)
    z = (0.0, 0.0, 0.0)
    assert_allclose(attitude_moment(I3, z, I3, z, z, J, kr, kw)[0], z, atol=1e-18)
    tau = attitude_moment(rotation_rows(0.1, 0.0, 0.0), z, I3, z, z, J, kr, kw)[0]
    assert_allclose(tau, (-J[0] * kr[0] * math.sin(0.1), 0.0, 0.0), rtol=1e-12, atol=1e-18)


def test_moment_matches_lee_eq16_written_with_matrices():
    """The unrolled hot-path form against Lee Eq. 16 in numpy (K_R = J diag(kr), K_W likewise),
    at random attitudes, rates and desired motion."""
    rng = np.random.default_rng(7)
    kr, kw = (100.0, 120.0, 25.0), (20.0, 22.0, 10.0)
    jm = np.diag(J)
    for _ in range(20):
        r = _axis_angle(rng.normal(size=3), rng.uniform(0, 2.5))
        rd = _axis_angle(rng.normal(size=3), rng.uniform(0, 2.5))
        w, wd, dwd = rng.normal(size=3), rng.normal(size=3), rng.normal(size=3)
        e = rd.T @ r - r.T @ rd
        e_r = 0.5 * np.array([e[2, 1], e[0, 2], e[1, 0]])
        e_w = w - r.T @ rd @ wd
        hat = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
        tau = (-jm @ np.diag(kr) @ e_r - jm @ np.diag(kw) @ e_w + np.cross(w, jm @ w)
               - jm @ (hat @ r.T @ rd @ wd - r.T @ rd @ dwd))
        got, got_ew = attitude_moment(_rows(r), tuple(w), _rows(rd), tuple(wd), tuple(dwd), J,
                                      kr, kw)
        assert_allclose(got, tau, rtol=1e-12, atol=1e-16)
        assert_allclose(got_ew, e_w, rtol=1e-12, atol=1e-15)
        assert_allclose(attitude_error(_rows(r), _rows(rd)), e_r, atol=1e-15)
        assert_allclose(rate_error(_rows(r), tuple(w), _rows(rd), tuple(wd)), e_w, atol=1e-14)


def _rigid_body_flight(r0: np.ndarray, w0: np.ndarray, rd: tuple, kr, kw, t_end: float,
                       dt: float = 1e-3):
    """RK4 of R' = R [W]x, J W' = tau - W x J W with tau = attitude_moment (constant R_d)."""
    jv = np.array(J)
    z = (0.0, 0.0, 0.0)

    def f(r, w):
        tau = np.array(attitude_moment(_rows(r), tuple(w), rd, z, z, J, kr, kw)[0])
        wx = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
        return r @ wx, (tau - np.cross(w, jv * w)) / jv

    r, w = r0.copy(), w0.copy()
    ts, errs = [], []
    for k in range(int(round(t_end / dt)) + 1):
        ts.append(k * dt)
        errs.append(np.linalg.norm(attitude_error(_rows(r), rd)))
        k1 = f(r, w)
        k2 = f(r + 0.5 * dt * k1[0], w + 0.5 * dt * k1[1])
        k3 = f(r + 0.5 * dt * k2[0], w + 0.5 * dt * k2[1])
        k4 = f(r + dt * k3[0], w + dt * k3[1])
        r = r + dt / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        w = w + dt / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        u, _, vt = np.linalg.svd(r)  # re-orthonormalise
        r = u @ vt
    return np.array(ts), np.array(errs)


@pytest.mark.parametrize("angle", [0.05, 0.3])
def test_attitude_error_decays_exponentially_at_the_gains_rate(angle):
    kr_, kw_ = 100.0, 29.0  # roots 4 and 25 1/s
    lam = 0.5 * (kw_ - math.sqrt(kw_ * kw_ - 4 * kr_))
    assert lam == pytest.approx(4.0)
    kr, kw = (kr_,) * 3, (kw_,) * 3
    rd_m = np.array(rotation_rows(0.1, -0.2, 0.6)).reshape(3, 3)
    axis = np.array([1.0, -2.0, 0.5])
    e0 = np.array(attitude_error(_rows(rd_m @ _axis_angle(axis, angle)), _rows(rd_m)))
    # the slow mode only: e_W = W = -lambda e_R (R_d at rest)
    ts, errs = _rigid_body_flight(rd_m @ _axis_angle(axis, angle), -lam * e0, _rows(rd_m),
                                  kr, kw, 2.0)
    win = (ts >= 0.2) & (ts <= 2.0)
    slope = np.polyfit(ts[win], np.log(errs[win]), 1)[0]
    assert_allclose(-slope, lam, rtol=0.03)
    assert errs[-1] < errs[0] * math.exp(-0.95 * lam * 2.0)


def test_a_large_attitude_error_converges():
    """Lee et al.: exponential stability for initial attitude errors below 90 deg (here 80 deg
    about a tilted axis, at rest), with the preset's critically damped roll/pitch gains."""
    kr, kw = (100.0, 100.0, 25.0), (20.0, 20.0, 10.0)
    r0 = _axis_angle([0.3, 1.0, 0.4], math.radians(80.0))
    ts, errs = _rigid_body_flight(r0, np.zeros(3), I3, kr, kw, 3.0)
    assert errs[0] > 0.9
    assert errs[-1] < 1e-3
    assert np.all(np.diff(errs[ts > 0.5]) <= 1e-12)


def test_still_air_drag_is_zero_at_hover_and_opposes_motion():
    w = VEHICLE.weight_N
    assert_allclose(still_air_drag_ned(I3, (0.0, 0.0, 0.0), w, VEHICLE), (0.0, 0.0, 0.0),
                    atol=1e-18)
    d = still_air_drag_ned(rotation_rows(0.0, 0.0, 0.8), (1.0, 0.0, 0.0), w, VEHICLE)
    assert d[0] < 0.0 and abs(d[1]) < 1e-12
