"""The simulator's step frames in one compiled call (sitl.wire_kernel, what
``SimWire.step_frames`` runs) against the Python route ``sensor_frames(core.sensors())``, bit
for bit: every step's bytes, the sequence numbers and the draws left in both noise streams,
over whole flights of drawn commands in every kind of world (sine and constant loads, Kaimal
wind, on the ground, a launch, no measurement noise, a 50 Hz GPS), and the fallbacks; and the
answer's compiled receive (``SimWire.answer``) against ``actuator_command`` of the fed frames
(the command, the clip and bad-frame counters, the deployment latch, the parser)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from glmav.frames import DegenerateQuaternion
from glmav.mav import hil
from glmav.mav.codec import StreamParser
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


# --- the answer: SimWire.answer against actuator_command(parser.feed(data)) --------------------

_channel = st.one_of(st.floats(-1.5, 1.5, width=32), st.sampled_from(
    [0.0, -0.0, 1.0, -1.0, math.nan, math.inf, -math.inf, 1.0000001, -1e-30, 0.5, 0.50000006]))


@settings(max_examples=300, deadline=None)
@given(replies=st.lists(st.tuples(st.sampled_from([1000, 2000, 2**63 + 1]),
                                  st.tuples(_channel, _channel, _channel, _channel, _channel)),
                        min_size=0, max_size=5),
       want=st.sampled_from([None, 1000, 3000]), cut=st.integers(0, 400),
       extra=st.sampled_from([b"", b"\xfd\x01garbage", b"\xfe"]))
def test_answer_is_actuator_command_of_the_fed_frames(replies, want, cut, extra):
    vehicle = load_true_vehicle()
    fast = SimWire(vehicle, (0.8, 0.15, 488.0), kernel="compiled")
    ref = SimWire(vehicle, (0.8, 0.15, 488.0), kernel="reference")
    data = b"".join(hil.encode_hil_actuator_controls(hil.hil_actuator_controls(t, c, True))
                    for t, c in replies) + extra
    pa, pb = StreamParser(), StreamParser()
    for chunk in (data[:cut], data[cut:]):
        n, got = fast.answer(pa, chunk, want)
        frames = pb.feed(chunk)
        want_cmd = ref.actuator_command(frames, want)
        assert n == len(frames)
        assert got == want_cmd and type(got) is type(want_cmd)
        assert (fast.actuator_clips, fast.deploy, fast.bad_actuator_frames) == \
            (ref.actuator_clips, ref.deploy, ref.bad_actuator_frames)
        assert dataclasses.astuple(pa.counters) == dataclasses.astuple(pb.counters)
        assert pa.buffered == pb.buffered


@pytest.mark.parametrize("block", [1, 5, 13, 4096])
def test_window_and_skip_hand_out_what_take_hands_out(block):
    from sitl.sensors import NormalStream

    a = NormalStream(np.random.default_rng(2), block=block)
    b = NormalStream(np.random.default_rng(2), block=block)
    rng = np.random.default_rng(3)
    for _ in range(300):
        k = int(rng.integers(0, 17))
        arr, i = a.window(k)
        got = arr[i:i + k].tolist()
        a.skip(k)
        assert got == b.take(k)
        if rng.random() < 0.3:  # the two ways mixed on one stream
            assert a.take(3) == b.take(3)
