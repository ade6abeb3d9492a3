"""sitl.wire.SimWire, the simulator's one MAVLink adapter: a step's frames decode back to the
SensorStep SimCore produced, and actuator replies map to the true vehicle's command."""

from __future__ import annotations

import numpy as np

from glmav.mav import hil
from glmav.mav.codec import StreamParser
from glmav.params import load_vehicle
from sitl.runtime import SimCore
from sitl.scenario import load_scenario
from sitl.wire import SENSOR_FIELDS, SimWire


def _frames(data: bytes):
    return StreamParser().feed(data)


def test_step_frames_decode_to_the_sensor_step():
    vehicle = load_vehicle()
    core = SimCore(load_scenario("circle"), vehicle)
    wire = SimWire(vehicle, core.home, sysid=7)
    kinds = []
    for k in range(201):
        s = core.sensors()
        fr = _frames(wire.sensor_frames(s))
        kinds.append(tuple(f.msgid for f in fr))
        assert {f.sysid for f in fr} == {7}
        sensor = hil.decode_hil_sensor(fr[-1].payload)
        assert sensor.time_usec == core.time_usec == round(k * 1000)
        np.testing.assert_allclose([sensor.xacc, sensor.yacc, sensor.zacc],
                                   s.imu.accel_frd_m_s2, rtol=1e-6, atol=1e-6)  # float32
        np.testing.assert_allclose([sensor.xgyro, sensor.ygyro, sensor.zgyro],
                                   s.imu.gyro_frd_rad_s, rtol=1e-6, atol=1e-7)
        np.testing.assert_allclose(sensor.abs_pressure, s.baro.pressure_hPa, rtol=1e-6)
        assert sensor.fields_updated == SENSOR_FIELDS
        core.step()
    with_gps = (hil.MSG_ID_HIL_STATE_QUATERNION, hil.MSG_ID_HIL_GPS, hil.MSG_ID_HIL_SENSOR)
    without = (hil.MSG_ID_HIL_STATE_QUATERNION, hil.MSG_ID_HIL_SENSOR)
    assert [k for k, x in enumerate(kinds) if x == with_gps] == [0, 100, 200]  # GPS at 10 Hz
    assert all(x in (with_gps, without) for x in kinds)
    seqs = [f.seq for f in _frames(wire.sensor_frames(core.sensors()))]
    assert seqs == [(len(kinds) * 2 + 3) % 256, (len(kinds) * 2 + 4) % 256]  # one counter


def test_actuator_command_echoing_the_step_time_last_one_wins_and_is_scaled():
    vehicle = load_vehicle()
    wire = SimWire(vehicle, (0.8, 0.15, 488.0))

    def frame(t_us, controls):
        return hil.encode_hil_actuator_controls(hil.hil_actuator_controls(t_us, controls, True))

    data = frame(1000, (0.5, 0.6, 0.1, -0.2)) + frame(2000, (0.7, 0.8, 0.0, 0.0)) \
        + frame(1000, (0.9, 0.4, -0.5, 0.5))
    cmd = wire.actuator_command(_frames(data), want_usec=1000)
    np.testing.assert_allclose(cmd, (0.9 * vehicle.omega1_max_rad_s, 0.4 * vehicle.omega2_max_rad_s,
                                     -0.5 * vehicle.delta_max_rad, 0.5 * vehicle.delta_max_rad),
                               rtol=1e-6)
    assert wire.actuator_command(_frames(data), want_usec=3000) is None
    assert wire.actuator_command(_frames(frame(5, (1.5, 0.5, 0.0, 0.0))))[0] == \
        vehicle.omega1_max_rad_s  # clipped to the true vehicle's limit, and counted
    assert wire.actuator_clips == 1
