"""The differential-flatness map (autopilot.control.flatness) against known answers.

Known answers: at hover (p'' = 0) the map is the identity attitude at psi_d with T_z = -m g and
no rates; along an analytic trajectory (sines in every axis, a sine in yaw) the returned thrust
and attitude reproduce p'' through the model (F1), the ZYX yaw is psi_d, and every derivative the
map returns equals the central finite difference of the quantity below it (R' = R [w]x, w', T_z',
T_z'', eta', eta'') within the difference's truncation error.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from autopilot.control.flatness import (
    attitude_from_thrust_axis,
    euler_from_rotation,
    euler_rates,
    flat_state,
)
from autopilot.control.hierarchical import attitude_from_axis
from glmav.frames import euler_rate_matrix, euler_rate_matrix_dot, rotation_rows, wrap_pi

M, G = 0.41, 9.81
# p(t) = A sin(W t + P) per axis (NED, m), psi(t) = psi0 + B sin(WP t)
A = np.array([1.5, -2.0, 0.8])
W = np.array([1.1, 0.7, 1.9])
P = np.array([0.3, -1.2, 0.5])
PSI0, B, WP = 2.8, 1.1, 0.9


def _traj(t: float):
    ph = W * t + P
    d = [A * np.sin(ph), A * W * np.cos(ph), -A * W**2 * np.sin(ph), -A * W**3 * np.cos(ph),
         A * W**4 * np.sin(ph)]
    psi = (wrap_pi(PSI0 + B * math.sin(WP * t)), B * WP * math.cos(WP * t),
           -B * WP * WP * math.sin(WP * t))
    return [tuple(map(float, v)) for v in d], psi


def _flat(t: float):
    d, psi = _traj(t)
    return flat_state(d[2], d[3], d[4], psi, M, G)


@pytest.mark.parametrize("psi", [0.0, 0.7, -2.5, math.pi])
def test_hover_is_the_identity_attitude_at_the_heading(psi):
    z = (0.0, 0.0, 0.0)
    f = flat_state(z, z, z, (psi, 0.0, 0.0), M, G)
    assert_allclose(f.t_z_N, -M * G, rtol=1e-15)
    assert_allclose(f.rotation, rotation_rows(0.0, 0.0, psi), atol=1e-15)
    assert_allclose(f.eta_rad[:2], (0.0, 0.0), atol=1e-15)
    assert_allclose(math.cos(f.eta_rad[2] - psi), 1.0, rtol=1e-15)
    for v in (f.omega_frd_rad_s, f.omega_dot_frd_rad_s2, f.eta_dot_rad_s, f.eta_ddot_rad_s2):
        assert_allclose(v, (0.0, 0.0, 0.0), atol=1e-15)
    assert f.t_z_dot_N_s == 0.0 and f.t_z_ddot_N_s2 == 0.0


def test_hover_with_a_yaw_rate_is_a_pure_yaw_rate():
    z = (0.0, 0.0, 0.0)
    f = flat_state(z, z, z, (0.4, 0.3, -0.2), M, G)
    assert_allclose(f.omega_frd_rad_s, (0.0, 0.0, 0.3), atol=1e-15)
    assert_allclose(f.omega_dot_frd_rad_s2, (0.0, 0.0, -0.2), atol=1e-15)


def test_a_known_forward_acceleration_pitches_nose_down():
    """p'' = (a, 0, 0) at psi = 0: theta = -atan(a / g), T_z = -m sqrt(a^2 + g^2)."""
    a = 2.0
    z = (0.0, 0.0, 0.0)
    f = flat_state((a, 0.0, 0.0), z, z, (0.0, 0.0, 0.0), M, G)
    assert_allclose(f.eta_rad, (0.0, -math.atan(a / G), 0.0), atol=1e-15)
    assert_allclose(f.t_z_N, -M * math.hypot(a, G), rtol=1e-15)
    # a forward jerk j at hover: w_y = -j / g (nose down faster)
    f = flat_state(z, (0.5, 0.0, 0.0), z, (0.0, 0.0, 0.0), M, G)
    assert_allclose(f.omega_frd_rad_s, (0.0, -0.5 / G, 0.0), atol=1e-15)


@pytest.mark.parametrize("t", np.linspace(0.0, 9.0, 7))
def test_attitude_and_thrust_reproduce_the_acceleration(t):
    d, psi = _traj(t)
    f = _flat(t)
    r = np.array(f.rotation).reshape(3, 3)
    assert_allclose(r @ r.T, np.eye(3), atol=1e-14)
    assert_allclose(np.linalg.det(r), 1.0, rtol=1e-14)
    assert_allclose(f.t_z_N / M * r[:, 2] + np.array([0.0, 0.0, G]), d[2], atol=1e-13)  # F1
    assert_allclose(rotation_rows(*f.eta_rad), f.rotation, atol=1e-14)
    assert_allclose(wrap_pi(f.eta_rad[2] - psi[0]), 0.0, atol=1e-14)
    # the hierarchical loops' own roll/pitch from the thrust axis agree
    assert_allclose(attitude_from_axis(tuple(r[:, 2]), psi[0]), f.eta_rad[:2], atol=1e-13)
    # Euler rates against the numpy Q (frames.euler_rate_matrix, _dot)
    deta = euler_rate_matrix(f.eta_rad) @ f.omega_frd_rad_s
    assert_allclose(f.eta_dot_rad_s, deta, atol=1e-14)
    dd = (euler_rate_matrix(f.eta_rad) @ f.omega_dot_frd_rad_s2
          + euler_rate_matrix_dot(f.eta_rad, deta) @ f.omega_frd_rad_s)
    assert_allclose(f.eta_ddot_rad_s2, dd, atol=1e-13)


H = 1e-4  # central differences: truncation ~ H^2 |f'''| / 6 ~ 1e-9 on these signals


@pytest.mark.parametrize("t", np.linspace(0.2, 9.0, 9))
def test_derivatives_match_finite_differences(t):
    f, fp, fm = _flat(t), _flat(t + H), _flat(t - H)
    r = np.array(f.rotation).reshape(3, 3)
    dr = (np.array(fp.rotation) - np.array(fm.rotation)).reshape(3, 3) / (2 * H)
    wx, wy, wz = f.omega_frd_rad_s
    assert_allclose(r.T @ dr, [[0.0, -wz, wy], [wz, 0.0, -wx], [-wy, wx, 0.0]], atol=1e-7)
    tol = dict(atol=1e-7, rtol=1e-7)
    fd = lambda a, b: (np.asarray(a) - np.asarray(b)) / (2 * H)  # noqa: E731
    assert_allclose(f.omega_dot_frd_rad_s2, fd(fp.omega_frd_rad_s, fm.omega_frd_rad_s), **tol)
    assert_allclose(f.t_z_dot_N_s, fd(fp.t_z_N, fm.t_z_N), **tol)
    assert_allclose(f.t_z_ddot_N_s2, fd(fp.t_z_dot_N_s, fm.t_z_dot_N_s), **tol)
    deta = fd(fp.eta_rad, fm.eta_rad)
    deta[2] = wrap_pi(fp.eta_rad[2] - fm.eta_rad[2]) / (2 * H)
    assert_allclose(f.eta_dot_rad_s, deta, **tol)
    assert_allclose(f.eta_ddot_rad_s2, fd(fp.eta_dot_rad_s, fm.eta_dot_rad_s), **tol)


def test_the_trajectory_is_not_trivial():
    """The sampled flight tilts, turns and changes thrust (the checks above are not at 0)."""
    fs = [_flat(t) for t in np.linspace(0.0, 9.0, 50)]
    assert max(abs(f.eta_rad[0]) for f in fs) > 0.15 and max(abs(f.eta_rad[1]) for f in fs) > 0.15
    assert max(np.linalg.norm(f.omega_frd_rad_s) for f in fs) > 0.5
    assert max(np.linalg.norm(f.omega_dot_frd_rad_s2) for f in fs) > 0.5
    assert max(abs(f.t_z_dot_N_s) for f in fs) > 0.1


def test_euler_rates_and_rotation_helpers():
    eta = (0.3, -0.4, 2.0)
    assert_allclose(euler_from_rotation(rotation_rows(*eta)), eta, atol=1e-14)
    w, dw = (0.2, -0.1, 0.4), (0.0, 0.0, 0.0)
    assert_allclose(euler_rates(eta, w, dw)[0], euler_rate_matrix(eta) @ w, atol=1e-15)
    x_b, y_b, z_b = attitude_from_thrust_axis((0.0, 0.0, 1.0), 0.5)
    assert_allclose(np.column_stack([x_b, y_b, z_b]).ravel(), rotation_rows(0.0, 0.0, 0.5),
                    atol=1e-15)


def test_singular_inputs_raise():
    z = (0.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="free fall"):
        flat_state((0.0, 0.0, G), z, z, (0.0, 0.0, 0.0), M, G)
    with pytest.raises(ValueError, match="90 deg"):
        attitude_from_thrust_axis((0.0, 1.0, 0.0), 0.0)
    # a diverged loop's NaN is named as such, not as free fall (a campaign's crash reason)
    with pytest.raises(ValueError, match="wanted acceleration is not finite"):
        flat_state((math.nan, 0.0, 0.0), z, z, (0.0, 0.0, 0.0), M, G)
