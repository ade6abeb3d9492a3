"""Sensors: relative measurement noise statistics, ISA barometer, magnetometer, IMU and GPS."""

import math
from dataclasses import replace

import numpy as np
import pytest
from numpy.testing import assert_allclose

from glmav.frames import (
    EARTH_RADIUS_M,
    geodetic_to_ned,
    quat_from_euler,
    quat_to_rotmat,
    rotation_matrix,
)
from glmav.signals import Measurement
from sitl import sensors
from sitl.sensors import (
    MeasurementNoise,
    SensorNoise,
    barometer_sample,
    gps_fix,
    imu_sample,
    isa_atmosphere,
    isa_pressure_altitude,
    mag_field_frd,
    magnetometer_sample,
)

NOISE = MeasurementNoise(0.03, position_floor_m=0.1, velocity_floor_m_s=0.1,
                         euler_floor_rad=0.01, omega_floor_rad_s=0.01,
                         position_ref_ned_m=(0.0, 0.0, -100.0))
TRUTH = Measurement(1.5, (10.0, -0.05, -100.0), (2.0, 0.0, -0.5), (0.1, -0.2, 1.0),
                    (0.0, 0.3, -4.0))
QUIET = SensorNoise(accel_noise_std_m_s2=0.0, gyro_noise_std_rad_s=0.0, mag_noise_std_gauss=0.0,
                    baro_noise_std_Pa=0.0, gps_horizontal_std_m=0.0, gps_vertical_std_m=0.0,
                    gps_velocity_std_m_s=0.0)
HOME = (math.radians(47.397742), math.radians(8.545594), 488.0)


def test_relative_std_definition():
    sp, sv, se, sw = NOISE.std(TRUTH)
    # position: 3 % of the distance from the reference origin, floor 0.1 m
    assert_allclose(sp, (0.3, 0.003, 0.003), rtol=1e-12)
    assert_allclose(sv, (0.06, 0.003, 0.015), rtol=1e-12)
    assert_allclose(se, (0.003, 0.006, 0.03), rtol=1e-12)
    assert_allclose(sw, (0.0003, 0.009, 0.12), rtol=1e-12)


def _samples(noise, truth, seed, n):
    rng = np.random.default_rng(seed)
    out = np.empty((n, 12))
    for i in range(n):
        m = noise.corrupt(truth, rng)
        assert m.t_s == truth.t_s
        out[i] = (*m.p_ned_m, *m.v_ned_m_s, *m.eta_rad, *m.omega_frd_rad_s)
    return out


@pytest.mark.parametrize("seed", [0, 1])
def test_noise_statistics(seed):
    n = 20000
    x = _samples(NOISE, TRUTH, seed, n)
    truth = np.array((*TRUTH.p_ned_m, *TRUTH.v_ned_m_s, *TRUTH.eta_rad, *TRUTH.omega_frd_rad_s))
    std = np.concatenate(NOISE.std(TRUTH))
    err = x - truth
    # sample std of n Gaussian draws has relative spread 1/sqrt(2n) = 0.5 %: 3 % is > 5 sigma
    assert_allclose(err.std(axis=0), std, rtol=0.03)
    # zero mean: |mean| < 5 standard errors
    assert np.all(np.abs(err.mean(axis=0)) < 5.0 * std / math.sqrt(n))
    # independent components: correlation coefficients near 0 (standard error 1/sqrt(n) = 0.007)
    corr = np.corrcoef(err.T)
    assert np.max(np.abs(corr - np.eye(12))) < 0.04


def test_noise_is_reproducible_with_the_seed():
    a = _samples(NOISE, TRUTH, 42, 50)
    b = _samples(NOISE, TRUTH, 42, 50)
    c = _samples(NOISE, TRUTH, 43, 50)
    assert np.array_equal(a, b)
    assert not np.allclose(a, c)


def test_zero_level_returns_the_truth_and_draws_nothing():
    quiet = replace(NOISE, relative_level=0.0)
    rng = np.random.default_rng(5)
    assert quiet.corrupt(TRUTH, rng) == TRUTH
    assert rng.bit_generator.state == np.random.default_rng(5).bit_generator.state


def test_noisy_yaw_stays_wrapped():
    near_pi = TRUTH._replace(eta_rad=(0.0, 0.0, math.pi - 1e-3))
    x = _samples(NOISE, near_pi, 3, 2000)
    assert np.all(x[:, 8] <= math.pi) and np.all(x[:, 8] > -math.pi)
    assert np.any(x[:, 8] < 0.0)  # some draws crossed pi and were wrapped


# US Standard Atmosphere 1976 tables, geometric altitude
@pytest.mark.parametrize("alt_m,p_hpa,t_k", [
    (0.0, 1013.25, 288.15),
    (1000.0, 898.76, 281.65),
    (5000.0, 540.48, 255.68),
    (11000.0, 226.99, 216.77),
    (15000.0, 121.11, 216.65),
])
def test_isa_standard_atmosphere(alt_m, p_hpa, t_k):
    p, t = isa_atmosphere(alt_m)
    assert p / 100.0 == pytest.approx(p_hpa, abs=0.01)
    assert t == pytest.approx(t_k, abs=0.01)
    assert isa_pressure_altitude(p) == pytest.approx(alt_m, abs=1e-6)


@pytest.mark.parametrize("z", [0.0, -100.0, -512.0])
def test_barometer_reads_the_isa_at_home_alt_minus_z(z):
    b = barometer_sample(z, 488.0, np.random.default_rng(0), QUIET)
    p, t = isa_atmosphere(488.0 - z)
    assert b.pressure_hPa == pytest.approx(p / 100.0, rel=1e-12)
    assert b.pressure_altitude_m == pytest.approx(488.0 - z, abs=1e-6)
    assert b.temperature_degC == pytest.approx(t - 273.15, abs=1e-12)


def test_barometer_noise_std():
    rng = np.random.default_rng(1)
    noise = SensorNoise(baro_noise_std_Pa=2.0)
    p = np.array([barometer_sample(-10.0, 0.0, rng, noise).pressure_hPa for _ in range(10000)])
    assert_allclose(p.std() * 100.0, 2.0, rtol=0.05)
    assert_allclose(p.mean() * 100.0, isa_atmosphere(10.0)[0], atol=5 * 2.0 / 100.0)


@pytest.mark.parametrize("seed", range(8))
def test_magnetometer_norm_is_rotation_invariant(seed):
    rng = np.random.default_rng(seed)
    eta = (rng.uniform(-1.4, 1.4), rng.uniform(-1.4, 1.4), rng.uniform(-math.pi, math.pi))
    field = (0.2177, 0.0095, 0.4277)
    b = mag_field_frd(quat_from_euler(eta), field)
    assert_allclose(np.linalg.norm(b), np.linalg.norm(field), rtol=1e-13)
    # the rotation is R^T: mapping back with R restores the NED field
    assert_allclose(rotation_matrix(eta) @ np.array(b), field, atol=1e-14)


@pytest.mark.parametrize("seed", range(4))
def test_magnetometer_matches_frames_for_non_unit_quaternions(seed):
    rng = np.random.default_rng(seed)
    q = rng.normal(size=4) * 3.0
    field = rng.normal(size=3)
    assert_allclose(mag_field_frd(q, field), quat_to_rotmat(q).T @ field, atol=1e-14)


@pytest.mark.parametrize("psi,expected", [(0.0, (1.0, 0.0, 0.5)), (math.pi / 2, (0.0, -1.0, 0.5)),
                                          (math.pi, (-1.0, 0.0, 0.5))])
def test_magnetometer_heading_known_answers(psi, expected):
    b = magnetometer_sample(quat_from_euler((0.0, 0.0, psi)), (1.0, 0.0, 0.5),
                            np.random.default_rng(0), QUIET)
    assert_allclose(b.field_frd_gauss, expected, atol=1e-15)


def test_imu_truth_plus_bias_and_noise_statistics():
    f, w = (0.1, -0.2, -9.81), (0.01, 0.02, -0.03)
    biased = replace(QUIET, accel_bias_m_s2=(0.05, 0.0, -0.1), gyro_bias_rad_s=(1e-3, 0.0, 0.0))
    s = imu_sample(f, w, np.random.default_rng(0), biased)
    assert_allclose(s.accel_frd_m_s2, (0.15, -0.2, -9.91), atol=1e-15)
    assert_allclose(s.gyro_frd_rad_s, (0.011, 0.02, -0.03), atol=1e-15)
    noise = SensorNoise(accel_noise_std_m_s2=0.05, gyro_noise_std_rad_s=0.004)
    rng = np.random.default_rng(2)
    x = np.array([np.concatenate(imu_sample(f, w, rng, noise)) for _ in range(10000)])
    assert_allclose(x.std(axis=0), [0.05] * 3 + [0.004] * 3, rtol=0.05)
    assert_allclose(x.mean(axis=0), (*f, *w), atol=5 * 0.05 / 100.0)


@pytest.mark.parametrize("p", [(0.0, 0.0, 0.0), (1000.0, 0.0, -100.0), (0.0, -250.0, -30.0)])
def test_gps_fix_without_noise(p):
    g = gps_fix(p, (1.0, -2.0, 0.5), HOME, np.random.default_rng(0), QUIET)
    assert g.alt_m == pytest.approx(488.0 - p[2], abs=1e-9)
    assert_allclose(geodetic_to_ned(g.lat_rad, g.lon_rad, g.alt_m, HOME), p, atol=1e-6)
    # small distances: dlat = dN / R, dlon = dE / (R cos lat0), to 1 cm
    assert g.lat_rad - HOME[0] == pytest.approx(p[0] / EARTH_RADIUS_M, abs=0.01 / EARTH_RADIUS_M)
    assert g.lon_rad - HOME[1] == pytest.approx(p[1] / (EARTH_RADIUS_M * math.cos(HOME[0])),
                                                abs=0.01 / EARTH_RADIUS_M)
    assert g.vel_ned_m_s == (1.0, -2.0, 0.5)
    assert g.fix_type == 3


def test_gps_noise_statistics():
    noise = SensorNoise(gps_horizontal_std_m=0.5, gps_vertical_std_m=1.0,
                        gps_velocity_std_m_s=0.1)
    rng = np.random.default_rng(4)
    fixes = [gps_fix((5.0, 5.0, -50.0), (0.0, 0.0, 0.0), HOME, rng, noise) for _ in range(5000)]
    ned = np.array([geodetic_to_ned(g.lat_rad, g.lon_rad, g.alt_m, HOME) for g in fixes])
    vel = np.array([g.vel_ned_m_s for g in fixes])
    assert_allclose(ned.std(axis=0), (0.5, 0.5, 1.0), rtol=0.05)
    assert_allclose(ned.mean(axis=0), (5.0, 5.0, -50.0), atol=5 * 1.0 / math.sqrt(5000))
    assert_allclose(vel.std(axis=0), 0.1, rtol=0.05)
    assert (fixes[0].eph_m, fixes[0].epv_m) == (0.5, 1.0)


@pytest.mark.parametrize("name", ["relative_level", "position_floor_m", "omega_floor_rad_s"])
def test_measurement_noise_rejects_negative_levels(name):
    kwargs = dict(relative_level=0.03, position_floor_m=0.1, velocity_floor_m_s=0.1,
                  euler_floor_rad=0.01, omega_floor_rad_s=0.01)
    kwargs[name] = -1.0
    with pytest.raises(ValueError, match=name):
        MeasurementNoise(**kwargs)


# --- NormalStream: blocks drawn ahead give the draws of one call at a time ---------------------


@pytest.mark.parametrize("block", [1, 5, 16, 4096])
def test_normal_stream_gives_the_generator_draws_in_order(block):
    """numpy's Generator fills arrays element by element: one standard_normal(k) call per
    draw and a stream drawing blocks ahead give the same numbers, whatever the sizes."""
    sizes = [12, 6, 3, 1, 6, 12, 1, 3, 6, 7, 30] * 40
    ref, one = np.random.default_rng(9), np.random.default_rng(9)
    stream = sensors.NormalStream(one, block=block)
    for k in sizes:
        want = ref.standard_normal(k).tolist() if k > 1 else [float(ref.standard_normal())]
        assert stream.take(k) == want


def test_sensor_functions_draw_the_same_from_a_stream_and_a_generator():
    noise = sensors.SensorNoise()
    meas_noise = MeasurementNoise(0.03, 0.01, 0.01, 0.001, 0.001)
    m = Measurement(0.1, (1.0, -2.0, -10.0), (0.5, 0.1, -0.2), (0.1, -0.05, 2.0),
                    (0.01, 0.02, -0.03))

    def draws(rng):
        return [[sensors.gps_fix((1.0, 2.0, -3.0), (0.1, 0.2, 0.3), (0.8, 0.13, 150.0), rng,
                                noise),
                sensors.imu_sample((0.0, 0.0, -9.8), (0.01, 0.02, 0.03), rng, noise),
                sensors.magnetometer_sample((0.99, 0.01, 0.02, 0.1), (0.2, 0.0, 0.4), rng, noise),
                sensors.barometer_sample(-10.0, 150.0, rng, noise),
                meas_noise.corrupt(m, rng)] for _ in range(3)]

    assert draws(sensors.NormalStream(np.random.default_rng(3), block=7)) == \
        draws(np.random.default_rng(3))
