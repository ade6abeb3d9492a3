"""Frames: Eq. 2, 3-4 and the quaternion/geodetic helpers against independent answers."""

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.spatial.transform import Rotation

from glmav import frames


def random_eta(rng):
    return np.array([rng.uniform(-1.4, 1.4), rng.uniform(-1.4, 1.4),
                     rng.uniform(-math.pi, math.pi)])


@pytest.mark.parametrize("seed", range(20))
def test_rotation_matrix_is_orthonormal_and_matches_scipy(seed):
    rng = np.random.default_rng(seed)
    eta = random_eta(rng)
    r = frames.rotation_matrix(eta)
    assert_allclose(r @ r.T, np.eye(3), atol=1e-14)
    assert np.linalg.det(r) == pytest.approx(1.0, abs=1e-14)
    ref = Rotation.from_euler("ZYX", [eta[2], eta[1], eta[0]]).as_matrix()
    assert_allclose(r, ref, atol=1e-14)


@pytest.mark.parametrize("seed", range(10))
def test_quaternion_round_trip_and_matrix(seed):
    rng = np.random.default_rng(seed)
    eta = random_eta(rng)
    q = frames.quat_from_euler(eta)
    assert np.linalg.norm(q) == pytest.approx(1.0, abs=1e-15)
    assert_allclose(frames.quat_to_rotmat(q), frames.rotation_matrix(eta), atol=1e-14)
    assert_allclose(frames.euler_from_quat(q), eta, atol=1e-12)
    # scipy uses scalar-last
    ref = Rotation.from_quat([q[1], q[2], q[3], q[0]]).as_matrix()
    assert_allclose(frames.quat_to_rotmat(q), ref, atol=1e-14)


@pytest.mark.parametrize("seed", range(10))
def test_euler_rate_matrix_matches_numerical_derivative(seed):
    """Q_eta: rotate with constant body rate omega; d(eta)/dt by central difference == Q omega."""
    rng = np.random.default_rng(seed)
    eta = random_eta(rng) * np.array([0.8, 0.8, 1.0])
    omega = rng.normal(size=3)
    r0 = frames.rotation_matrix(eta)
    h = 1e-6

    def eta_at(t):
        rot = r0 @ Rotation.from_rotvec(omega * t).as_matrix()  # body-frame rate
        return np.array(frames.euler_from_quat(Rotation.from_matrix(rot).as_quat()[[3, 0, 1, 2]]))

    d = (eta_at(h) - eta_at(-h)) / (2 * h)
    d[2] = frames.wrap_pi(d[2] * 2 * h) / (2 * h)
    assert_allclose(frames.euler_rate_matrix(eta) @ omega, d, rtol=1e-6, atol=1e-7)


@pytest.mark.parametrize("seed", range(5))
def test_euler_rate_matrix_dot_matches_finite_difference(seed):
    rng = np.random.default_rng(seed)
    eta = random_eta(rng) * 0.8
    eta_dot = rng.normal(size=3)
    h = 1e-6
    num = (frames.euler_rate_matrix(eta + h * eta_dot)
           - frames.euler_rate_matrix(eta - h * eta_dot)) / (2 * h)
    assert_allclose(frames.euler_rate_matrix_dot(eta, eta_dot), num, rtol=1e-6, atol=1e-6)


def test_skew_is_cross_product():
    a, b = np.array([1.0, -2.0, 0.5]), np.array([0.3, 0.7, -1.1])
    assert_allclose(frames.skew(a) @ b, np.cross(a, b), atol=1e-15)


@pytest.mark.parametrize("angle,expected", [
    (math.pi, math.pi), (-math.pi, math.pi), (3 * math.pi, math.pi),
    (0.1, 0.1), (2 * math.pi + 0.1, 0.1), (-0.1 - 4 * math.pi, -0.1)])
def test_wrap_pi(angle, expected):
    assert frames.wrap_pi(angle) == pytest.approx(expected, abs=1e-12)


def test_geodetic_round_trip_and_scale():
    home = (math.radians(47.397742), math.radians(8.545594), 488.0)
    ned = np.array([1234.5, -678.9, -42.0])
    lat, lon, alt = frames.ned_to_geodetic(ned, home)
    assert_allclose(frames.geodetic_to_ned(lat, lon, alt, home), ned, atol=1e-6)
    assert alt == pytest.approx(530.0)
    # 1 km north is 1000/R rad of latitude
    lat1, _, _ = frames.ned_to_geodetic([1000.0, 0.0, 0.0], home)
    assert lat1 - home[0] == pytest.approx(1000.0 / frames.EARTH_RADIUS_M, rel=1e-9)
