"""The simulator's step frames in one compiled call (sitl.wire_kernel, what
``SimWire.step_frames`` runs) against the Python route ``sensor_frames(core.sensors())``, bit
for bit: every step's bytes, the sequence numbers and the draws left in both noise streams,
over whole flights of drawn commands in every kind of world (sine and constant loads, Kaimal
wind, on the ground, a launch, no measurement noise, a 50 Hz GPS), and the fallbacks."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from glmav.frames import DegenerateQuaternion
from glmav.signals import ActuatorCommand
from sitl.runtime import SimCore
from sitl.scenario import LoadsConfig, NoiseConfig, WindConfig, load_scenario
from sitl.vehicle import load_true_vehicle
from sitl.wire import SimWire


def _worlds():
    s3 = load_scenario("scenario3")
    yield "scenario2", load_scenario("scenario2")
    yield "scenario3", s3
    yield "scenario4", load_scenario("scenario4")
    yield "ground", load_scenario("ground")
    yield "launch", load_scenario("launch")
    yield "no measurement noise", dataclasses.replace(s3, noise=NoiseConfig(0.0))
    yield "constant loads and wind", dataclasses.replace(
        s3, loads=LoadsConfig("constant", (0.5, -0.2, 0.1), (1e-3, 0.0, -2e-3)),
        wind=WindConfig("constant", speed_m_s=4.0, direction_rad=0.7, up_m_s=0.3),
        noise=NoiseConfig(0.05, position_ref_ned_m=(0.0, 0.0, -100.0)))


@pytest.mark.parametrize("name,scenario", list(_worlds()),
                         ids=lambda v: v if isinstance(v, str) else "")
@pytest.mark.parametrize("gps_hz", [10.0, 50.0])
def test_step_frames_are_the_python_route(name, scenario, gps_hz):
    vehicle = load_true_vehicle()
    a = SimCore(scenario, vehicle, gps_rate_hz=gps_hz)
    b = SimCore(scenario, vehicle, gps_rate_hz=gps_hz)
    fast = SimWire(vehicle, a.home, sysid=9, kernel="compiled")
    ref = SimWire(vehicle, b.home, sysid=9, kernel="reference")
    assert (fast.kernel, ref.kernel) == ("compiled", "reference")
    rng = np.random.default_rng(4)
    hover = a.u
    for k in range(700):  # past two wraps of the sequence number
        assert fast.step_frames(a) == ref.step_frames(b), k
        if k % 3 == 0 and hover[0] > 0.0:
            s = rng.uniform(0.9, 1.1, 2)
            d = rng.uniform(-0.1, 0.1, 2)
            a.u = b.u = ActuatorCommand(float(hover[0] * s[0]), float(hover[1] * s[1]),
                                        float(d[0]), float(d[1]))
        a.step()
        b.step()
        assert a.x == b.x
    assert fast._seq == ref._seq
    assert a.rng_meas.take(7) == b.rng_meas.take(7)
    assert a.rng_sensors.take(7) == b.rng_sensors.take(7)


def test_a_zero_quaternion_raises_as_the_reference_does():
    vehicle = load_true_vehicle()
    core = SimCore(load_scenario("scenario3"), vehicle)
    core.step()
    x = list(core.x)
    x[6:10] = [0.0, 0.0, 0.0, 0.0]
    core.x = tuple(x)
    with pytest.raises(DegenerateQuaternion):
        SimWire(vehicle, core.home, kernel="compiled").step_frames(core)


def test_the_switch():
    vehicle = load_true_vehicle()
    home = (math.radians(47.0), math.radians(8.0), 400.0)
    assert SimWire(vehicle, home).kernel == "compiled"
    assert SimWire(vehicle, (0.8, 0.1, 400)).kernel == "reference"  # an int altitude
    with pytest.raises(ValueError, match="plain floats"):
        SimWire(vehicle, (0.8, 0.1, 400), kernel="compiled")
    with pytest.raises(ValueError, match="'auto', 'compiled' or 'reference'"):
        SimWire(vehicle, home, kernel="numba")
