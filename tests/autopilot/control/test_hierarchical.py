"""The hierarchical loops' pieces (autopilot.control.hierarchical) against known answers."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from autopilot.control.hierarchical import (
    attitude_from_axis,
    body_rates_from_euler_rates,
    gyroscopic,
    inner_loop_moments,
    outer_loop_accel,
    thrust_vector,
)
from glmav.frames import rotation_rows

ANG = st.floats(-1.2, 1.2)


@settings(max_examples=200, deadline=None)
@given(ANG, ANG, st.floats(-math.pi, math.pi))
def test_attitude_from_axis_inverts_r_e3(phi, theta, psi):
    """attitude_from_axis(R(phi, theta, psi) e3, psi) = (phi, theta) (ZYX, |angles| < pi/2)."""
    r = rotation_rows(phi, theta, psi)
    b3 = (r[2], r[5], r[8])
    assert_allclose(attitude_from_axis(b3, psi), (phi, theta), atol=1e-9)


@settings(max_examples=200, deadline=None)
@given(ANG, ANG, st.floats(-3.0, 3.0), st.floats(-3.0, 3.0), st.floats(-3.0, 3.0))
def test_body_rates_invert_eq3(phi, theta, p, q, r):
    """W(eta) Q(eta) w = w, with Q of Eq. 3 (eta' = Q w)."""
    sf, cf, tt, ct = math.sin(phi), math.cos(phi), math.tan(theta), math.cos(theta)
    deta = (p + (sf * q + cf * r) * tt, cf * q - sf * r, (sf * q + cf * r) / ct)
    assert_allclose(body_rates_from_euler_rates((phi, theta, 0.3), deta), (p, q, r), atol=1e-9)


def test_thrust_vector_hover_tilt_and_limits():
    m, g = 0.41, 9.81
    tz, b3, lim = thrust_vector((0.0, 0.0, 0.0), m, g, 0.6, 0.2 * m * g)
    assert_allclose((tz, *b3), (-m * g, 0.0, 0.0, 1.0), rtol=1e-15) and not lim
    # a = (g tan 20deg, 0, 0): T = m g / cos 20deg, body z tilted back by 20 deg (pitch up)
    a20 = math.radians(20.0)
    tz, b3, lim = thrust_vector((-g * math.tan(a20), 0.0, 0.0), m, g, 0.6, 0.2 * m * g)
    assert_allclose(tz, -m * g / math.cos(a20), rtol=1e-12) and not lim
    assert_allclose(attitude_from_axis(b3, 0.0), (0.0, a20), atol=1e-12)
    # beyond the tilt limit: clipped to it, vertical part kept
    tz, b3, lim = thrust_vector((-3.0 * g, 0.0, 0.0), m, g, 0.6, 0.2 * m * g)
    assert lim and math.isclose(math.atan2(math.hypot(b3[0], b3[1]), b3[2]), 0.6, rel_tol=1e-12)
    assert_allclose(-tz * b3[2], m * g, rtol=1e-12)
    # free fall asked for: the thrust floor
    tz, b3, lim = thrust_vector((0.0, 0.0, 2.0 * g), m, g, 0.6, 0.2 * m * g)
    assert lim and math.isclose(tz, -0.2 * m * g, rel_tol=1e-12)


def test_outer_loop_is_feedforward_minus_pd_minus_estimate():
    ref = ((1.0, 2.0, -3.0), (0.5, 0.0, 0.0), (0.1, 0.2, 0.3), (0.0,) * 3, (0.0,) * 3)
    mu = outer_loop_accel((1.5, 2.0, -3.0), (0.5, -1.0, 0.0), ref, 2.0, 3.0, (0.1, 0.0, -0.2))
    assert_allclose(mu, (0.1 - 2.0 * 0.5 - 0.1, 0.2 + 3.0, 0.3 + 0.2), rtol=1e-15)


def test_inner_loop_cancels_gyroscopic_and_estimate():
    """Level, on the desired attitude, spinning: tau = w x J w - J d_hat exactly."""
    j = (1.383e-3, 1.383e-3, 2.72e-4)
    w = (0.0, 0.0, 0.0)
    tau = inner_loop_moments((0.0, 0.0, 0.0), w, 0.0, 0.0, (0.0, 0.0, 0.0), 100.0, 20.0,
                             25.0, 10.0, j, (1.0, -2.0, 0.5))
    assert_allclose(tau, (-j[0], 2.0 * j[1], -0.5 * j[2]), rtol=1e-14)
    w = (0.3, -0.2, 0.0)  # no yaw rate: the roll/pitch rate terms only, plus gyroscopic
    tau = inner_loop_moments((0.0, 0.0, 0.0), w, 0.0, 0.0, (0.0, 0.0, 0.0), 100.0, 20.0,
                             25.0, 10.0, j, (0.0, 0.0, 0.0))
    gyro = gyroscopic(w, *j)
    assert_allclose(tau, (-20.0 * 0.3 * j[0] + gyro[0], 20.0 * 0.2 * j[1] + gyro[1],
                          gyro[2]), rtol=1e-12, atol=1e-18)
    assert_allclose(gyro, np.cross(w, np.multiply(j, w)), atol=1e-18)
