"""The one-call encoders of the hot path (glmav.mav.hil_fast) give the bytes of the
message-tuple route (which tests/glmav/mav/test_hil.py checks against pymavlink), written out here
and as the named references of glmav.mav.hil, over random and edge-case inputs."""

from __future__ import annotations

import math

import numpy as np
import pytest

from glmav.mav import hil, hil_fast
from glmav.params import load_vehicle
from glmav.signals import ActuatorCommand

HOME = (math.radians(48.58), math.radians(7.75), 150.0)
RNG = np.random.default_rng(16)


def _vec(scale: float, n: int = 3) -> tuple[float, ...]:
    return tuple(float(v) for v in RNG.normal(0.0, scale, n))


@pytest.mark.parametrize("i", range(200))
def test_hil_state_si_is_the_tuple_route(i):
    scale = 10.0 ** RNG.uniform(-3, 3.7)  # up to 5 km and 5000 m/s: the int16 fields saturate
    t = float(RNG.uniform(0, 1e5))
    q = _vec(1.0, 4)
    args = (t, _vec(scale), _vec(scale), q, _vec(scale), _vec(scale), HOME)
    seq, sysid, compid = int(RNG.integers(0, 256)), int(RNG.integers(1, 256)), 1
    want = hil.encode_hil_state_quaternion(hil.hil_state_from_truth(*args), seq, sysid, compid)
    assert hil_fast.encode_hil_state_si(*args, seq, sysid, compid) == want
    assert hil.encode_hil_state_si(*args, seq, sysid, compid) == want


def test_hil_state_si_saturates_like_the_tuple_route():
    big = (1e6, -1e6, 327.675)
    args = (0.001, (0.0, 0.0, 0.0), big, (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), big, HOME)
    assert hil_fast.encode_hil_state_si(*args) == hil.encode_hil_state_quaternion(
        hil.hil_state_from_truth(*args))
    msg = hil.decode_hil_state_quaternion(hil_fast.encode_hil_state_si(*args)[10:-2])
    assert (msg.vx, msg.vy, msg.vz) == (32767, -32768, 32768 - 1)


@pytest.mark.parametrize("i", range(200))
def test_hil_sensor_si_is_the_tuple_route(i):
    t = float(RNG.uniform(0, 1e5))
    args = (t, _vec(20.0), _vec(5.0), _vec(0.5), float(RNG.uniform(500, 1100)), 0.0,
            float(RNG.normal(100, 300)), float(RNG.normal(15, 10)),
            hil.FIELDS_ACCEL | hil.FIELDS_GYRO | hil.FIELDS_MAG | hil.FIELDS_BARO)
    seq = int(RNG.integers(0, 256))
    want = hil.encode_hil_sensor(hil.hil_sensor_from_si(*args), seq, 7, 1)
    assert hil_fast.encode_hil_sensor_si(*args, seq, 7, 1) == want
    assert hil.encode_hil_sensor_si(*args, seq, 7, 1) == want


VEHICLE = load_vehicle(nominal=True)
EDGES = [ActuatorCommand(0.0, 0.0, 0.0, 0.0), ActuatorCommand(1e9, -5.0, 3.0, -3.0),
         ActuatorCommand(float("nan"), 100.0, float("nan"), 0.01),
         ActuatorCommand(VEHICLE.omega1_max_rad_s, VEHICLE.omega2_max_rad_s,
                         VEHICLE.delta_max_rad, -VEHICLE.delta_max_rad)]


@pytest.mark.parametrize("cmd", EDGES + [ActuatorCommand(*(float(v) for v in RNG.uniform(
    -100, 800, 4))) for _ in range(50)])
@pytest.mark.parametrize(("armed", "deploy"), [(True, False), (False, False), (True, True)])
def test_actuator_command_encoder_is_the_tuple_route(cmd, armed, deploy):
    usec = int(RNG.integers(0, 2**40))
    controls = hil.controls_from_actuators(cmd, VEHICLE)
    if deploy:
        controls = hil.with_deploy(controls)
    ref = hil.encode_hil_actuator_controls(hil.hil_actuator_controls(usec, controls, armed),
                                           200, 3, 1)
    assert hil_fast.encode_actuator_command(usec, cmd, VEHICLE, armed, deploy, 200, 3, 1) == ref
    assert hil.encode_actuator_command(usec, cmd, VEHICLE, armed, deploy, 200, 3, 1) == ref
