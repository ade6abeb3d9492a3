"""SI <-> MAVLink conversions of the sim-link messages: round trips within the quantisation."""

import dataclasses
import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from glmav import frames
from glmav.mav import codec, hil
from glmav.params import load_vehicle
from glmav.signals import ActuatorCommand

DEG = math.pi / 180.0
# one degE7 step of latitude, in metres, on the sphere frames uses
LAT_STEP_M = math.radians(1e-7) * frames.EARTH_RADIUS_M  # 1.112 cm
HOMES = [(47.397742 * DEG, 8.545594 * DEG, 488.0), (-33.9 * DEG, 151.2 * DEG, 10.0),
         (64.1 * DEG, -21.9 * DEG, 0.0), (0.0, 0.0, -20.0)]


def _wire(msg):
    """Encode, parse with the StreamParser and decode again: what the other process sees."""
    encode = {hil.HilStateQuaternion: hil.encode_hil_state_quaternion,
              hil.HilSensor: hil.encode_hil_sensor, hil.HilGps: hil.encode_hil_gps,
              hil.HilActuatorControls: hil.encode_hil_actuator_controls}[type(msg)]
    (frame,) = codec.StreamParser().feed(encode(msg, 1, 1, 1))
    return hil.DECODERS[frame.msgid](frame.payload)


def _truth(rng):
    p = rng.uniform(-2000.0, 2000.0, 3)
    v = rng.uniform(-40.0, 40.0, 3)
    eta = np.array([rng.uniform(-1.4, 1.4), rng.uniform(-1.4, 1.4), rng.uniform(-3.1, 3.1)])
    omega = rng.uniform(-5.0, 5.0, 3)
    acc = rng.uniform(-50.0, 50.0, 3)
    return p, v, eta, omega, acc


@pytest.mark.parametrize("home", HOMES)
@pytest.mark.parametrize("seed", range(15))
def test_hil_state_round_trip_within_quantisation(home, seed):
    rng = np.random.default_rng(seed)
    p, v, eta, omega, acc = _truth(rng)
    t = rng.integers(0, 10**6) * 1e-3
    msg = hil.hil_state_from_truth(t, p, v, frames.quat_from_euler(eta), omega, acc, home)
    m = hil.measurement_from_hil_state(_wire(msg), home)
    assert m.t_s == pytest.approx(t, abs=1e-9)
    # half a degE7 step north, half a step * cos(lat) east (+ float rounding), 0.5 mm down
    tol_n = 0.5 * LAT_STEP_M + 1e-6
    tol_e = 0.5 * LAT_STEP_M * math.cos(home[0]) + 2e-5
    assert abs(m.p_ned_m[0] - p[0]) <= tol_n
    assert abs(m.p_ned_m[1] - p[1]) <= tol_e
    assert abs(m.p_ned_m[2] - p[2]) <= 0.0005 + 1e-9
    assert_allclose(m.v_ned_m_s, v, rtol=0, atol=0.005 + 1e-12)
    assert_allclose(m.eta_rad, eta, rtol=0, atol=2e-6)  # float32 quaternion
    assert_allclose(m.omega_frd_rad_s, omega, rtol=1e-7, atol=0)
    assert_allclose(hil.accel_from_hil_state(msg), acc, rtol=0,
                    atol=0.5e-3 * hil.G0_M_S2 + 1e-12)


@pytest.mark.parametrize("k", [1, 3, 5, 9])
def test_position_rounds_to_nearest_not_truncates(k):
    home = HOMES[0]
    # 0.1 steps short of k steps: nearest is k (truncation would give k - 1)
    p = ((k - 0.1) * LAT_STEP_M, 0.0, 0.0)
    msg = hil.hil_state_from_truth(0.0, p, (0, 0, 0), (1, 0, 0, 0), (0, 0, 0), (0, 0, 0), home)
    lat0 = round(math.degrees(home[0]) * 1e7)
    assert msg.lat - lat0 == k


@pytest.mark.parametrize(
    "acc, mg", [((0.0, 0.0, -9.80665), (0, 0, -1000)), ((9.80665e-3, -4.9e-3, 0.0), (1, 0, 0)),
                ((1000.0, -1000.0, 0.0), (32767, -32768, 0))],  # saturates at int16
)
def test_accel_in_milli_g(acc, mg):
    msg = hil.hil_state_from_truth(0.0, (0, 0, 0), (0, 0, 0), (1, 0, 0, 0), (0, 0, 0), acc,
                                   HOMES[0])
    assert (msg.xacc, msg.yacc, msg.zacc) == mg


@pytest.mark.parametrize("k", [0, 1, 999, 1000, 123456789])
def test_time_in_microseconds(k):
    assert hil.usec_from_s(k * 1e-3) == k * 1000


@pytest.mark.parametrize("seed", range(10))
def test_hil_sensor_round_trip(seed):
    rng = np.random.default_rng(seed)
    a, g, mag = rng.normal(0, 10, 3), rng.normal(0, 3, 3), rng.normal(0, 0.5, 3)
    vals = rng.uniform(900.0, 1100.0), rng.uniform(-1, 1), rng.uniform(0, 500), rng.uniform(-20, 40)
    flags = hil.FIELDS_ACCEL | hil.FIELDS_GYRO | hil.FIELDS_BARO
    msg = hil.hil_sensor_from_si(0.004 * seed, a, g, mag, *vals, flags, sensor_id=1)
    r = hil.sensor_reading_from_hil_sensor(_wire(msg))
    assert r.t_s == pytest.approx(0.004 * seed, abs=1e-12)
    for got, want in [(r.accel_frd_m_s2, a), (r.gyro_frd_rad_s, g), (r.mag_frd_gauss, mag),
                      ((r.abs_pressure_hPa, r.diff_pressure_hPa, r.pressure_alt_m,
                        r.temperature_degC), vals)]:
        assert_allclose(got, want, rtol=6e-8, atol=1e-30)  # float32
    assert (r.fields_updated, r.sensor_id) == (flags, 1)


def test_fields_updated_bits_are_the_dialect_enum():
    assert hil.FIELDS_ACCEL == 0b111 and hil.FIELDS_GYRO == 0b111000
    assert hil.FIELDS_MAG == 0b111000000 and hil.FIELDS_BARO == (1 << 9) | (1 << 11) | (1 << 12)


@pytest.mark.parametrize("home", HOMES)
@pytest.mark.parametrize("seed", range(5))
def test_hil_gps_round_trip(home, seed):
    rng = np.random.default_rng(seed)
    lat, lon, alt = frames.ned_to_geodetic(rng.uniform(-1000, 1000, 3), home)
    vel = tuple(rng.uniform(-30, 30, 3))
    yaw = rng.uniform(-3.1, 3.1)
    msg = hil.hil_gps_from_fix(1.5, lat, lon, alt, vel, 0.8, 1.2, 3, 11, yaw_rad=yaw, gps_id=1)
    r = hil.gps_reading_from_hil_gps(_wire(msg))
    half_step = math.radians(0.5e-7) * (1 + 1e-9)
    assert abs(r.lat_rad - lat) <= half_step and abs(r.lon_rad - lon) <= half_step
    assert abs(r.alt_m - alt) <= 0.0005 + 1e-9
    assert_allclose(r.vel_ned_m_s, vel, rtol=0, atol=0.005 + 1e-12)
    assert (r.eph_m, r.epv_m, r.fix_type, r.satellites_visible, r.gps_id) == (0.8, 1.2, 3, 11, 1)
    assert r.yaw_rad == pytest.approx(yaw, abs=math.radians(0.005) + 1e-12)
    assert msg.vel == round(math.hypot(vel[0], vel[1]) * 100)


@pytest.mark.parametrize(
    "vel, cog", [((1.0, 0.0, 0.0), 0), ((0.0, 1.0, 0.0), 9000), ((-1.0, 0.0, 0.0), 18000),
                 ((0.0, -2.0, 5.0), 27000), ((0.001, 0.0, 1.0), 65535)],  # 0.1 cm/s rounds to 0
)
def test_gps_course_over_ground(vel, cog):
    assert hil.hil_gps_from_fix(0.0, 0.0, 0.0, 0.0, vel, 1.0, 1.0, 3, 8).cog == cog


@pytest.mark.parametrize(
    "yaw, wire, back", [(None, 0, None), (0.0, 36000, 0.0), (-math.pi / 2, 27000, -math.pi / 2),
                        (math.pi / 2, 9000, math.pi / 2), (2 * math.pi, 36000, 0.0),
                        (-1e-7, 36000, 0.0)],  # rounds up to 360 deg: north, not "unknown"
)
def test_gps_yaw_encoding(yaw, wire, back):
    msg = hil.hil_gps_from_fix(0.0, 0.0, 0.0, 0.0, (0, 0, 0), None, None, 3, 8, yaw_rad=yaw)
    assert msg.yaw == wire and (msg.eph, msg.epv) == (65535, 65535)
    r = hil.gps_reading_from_hil_gps(msg)
    assert r.eph_m is None and r.epv_m is None
    if back is None:
        assert r.yaw_rad is None
    else:
        assert r.yaw_rad == pytest.approx(back, abs=1e-12)


# --- actuators ----------------------------------------------------------------------------------

TRUE = load_vehicle()


def test_hover_command_round_trip_same_params():
    w1, w2 = TRUE.hover_omegas()
    cmd = ActuatorCommand(w1, w2, 0.05, -0.1)
    controls = hil.controls_from_actuators(cmd, TRUE)
    assert controls[4:] == (0.0,) * 12
    assert_allclose(controls[:4], [w1 / TRUE.omega1_max_rad_s, w2 / TRUE.omega2_max_rad_s,
                                   0.05 / TRUE.delta_max_rad, -0.1 / TRUE.delta_max_rad],
                    rtol=1e-15)
    msg = _wire(hil.hil_actuator_controls(123, controls, armed=True))
    back = hil.actuators_from_controls(msg.controls, TRUE)
    assert_allclose(back, cmd, rtol=6e-8, atol=1e-12)  # float32 on the wire


def test_each_side_scales_by_its_own_params():
    sim = dataclasses.replace(TRUE, omega1_max_rad_s=500.0, omega2_max_rad_s=520.0,
                              delta_max_rad=0.3)
    cmd = ActuatorCommand(200.0, 210.0, 0.1, -0.05)
    back = hil.actuators_from_controls(hil.controls_from_actuators(cmd, TRUE), sim)
    assert_allclose(back, [200.0 * 500.0 / TRUE.omega1_max_rad_s,
                           210.0 * 520.0 / TRUE.omega2_max_rad_s,
                           0.1 * 0.3 / TRUE.delta_max_rad, -0.05 * 0.3 / TRUE.delta_max_rad],
                    rtol=1e-14)


@pytest.mark.parametrize(
    "controls, expected, mask",
    [((0.5, 0.5, 0.0, 0.0), (0.5, 0.5, 0.0, 0.0), 0b0000),
     ((1.5, 0.5, 0.0, 0.0), (1.0, 0.5, 0.0, 0.0), 0b0001),
     ((0.5, -0.2, 0.0, 0.0), (0.5, 0.0, 0.0, 0.0), 0b0010),
     ((0.5, 0.5, -3.0, 1.01), (0.5, 0.5, -1.0, 1.0), 0b1100),
     ((math.nan, 0.5, 0.2, math.nan), (0.0, 0.5, 0.2, 0.0), 0b1001)],
)
def test_actuators_from_controls_clips_and_reports(controls, expected, mask):
    cmd, got_mask = hil.actuators_from_controls_checked(controls + (0.0,) * 12, TRUE)
    scale = (TRUE.omega1_max_rad_s, TRUE.omega2_max_rad_s, TRUE.delta_max_rad, TRUE.delta_max_rad)
    assert_allclose(cmd, [e * s for e, s in zip(expected, scale, strict=True)], rtol=1e-15)
    assert got_mask == mask


@pytest.mark.parametrize(
    "cmd, mask",
    [(ActuatorCommand(100.0, 100.0, 0.0, 0.0), 0), (ActuatorCommand(1e4, 100.0, 0.0, 0.0), 1),
     (ActuatorCommand(100.0, -1.0, 0.0, 0.0), 2), (ActuatorCommand(100.0, 100.0, 1.0, -1.0), 12)],
)
def test_controls_from_actuators_clips_and_reports(cmd, mask):
    controls, got = hil.controls_from_actuators_checked(cmd, TRUE)
    assert got == mask
    assert 0.0 <= controls[0] <= 1.0 and 0.0 <= controls[1] <= 1.0
    assert -1.0 <= controls[2] <= 1.0 and -1.0 <= controls[3] <= 1.0


@pytest.mark.parametrize("armed, mode", [(True, 128 | 1), (False, 1)])  # as PX4 sends it
def test_actuator_controls_message(armed, mode):
    msg = hil.hil_actuator_controls(987654321, (0.25, 0.5), armed)
    assert (msg.time_usec, msg.flags, msg.mode) == (987654321, 1, mode)
    assert msg.controls == (0.25, 0.5) + (0.0,) * 14
    assert hil.is_armed(msg) is armed
    with pytest.raises(ValueError):
        hil.hil_actuator_controls(0, (0.0,) * 17, armed)
