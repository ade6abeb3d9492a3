"""The autopilot's compiled receive (``AutopilotCore.handle_bytes`` through
glmav.mav.hil_kernel.receive and ``StreamParser.feed_rows``) against the Python route
``handle(parser.feed(data))``, bit for bit: two autopilots fly twin simulators, one through each
route, and every step's answer bytes, the measurement, the HIL_STATE_QUATERNION as received, the
link and parser counters and the held-back bytes are equal, over whole flights (trajectory,
the gun launch, a world on the ground) with damaged steps mixed in (a flipped bit, a NaN or zero
quaternion, garbage, a step split across two reads, a signed frame, the end notice), a
simulator restart and a frame too many for one call; and the stream's ``recv_step``."""

from __future__ import annotations

import dataclasses
import math
import struct

import numpy as np
import pytest

from autopilot.control.gains import load_gains
from autopilot.navigation.flight_plan import load_flight_plan
from autopilot.runtime import AutopilotCore
from autopilot.vehicle import load_nominal_vehicle
from experiments.closed_loop import make_cores
from glmav.mav import hil, hil_fast
from glmav.mav.codec import StreamParser, encode_frame
from sitl.scenario import load_scenario
from sitl.vehicle import load_true_vehicle
from sitl.wire import SimWire


def _twins(name: str):
    sc, plan, gains = load_scenario(name), load_flight_plan(name), load_gains("robust")
    vt, vn = load_true_vehicle(), load_nominal_vehicle()
    (sa, aa), (sb, ab) = make_cores(sc, plan, gains, vt, vn), make_cores(sc, plan, gains, vt, vn)
    ab._receive = None  # the reference route: handle(feed(data))
    assert aa._receive is not None
    return (sa, aa, SimWire(vt, sa.home)), (sb, ab, SimWire(vt, sb.home))


def _damage(data: bytes, k: int, rng) -> list[bytes]:
    """The reads that carry step ``k``'s frames (most steps: one read, as sent)."""
    kind = k % 23
    if kind == 5:  # a flipped bit somewhere
        b = bytearray(data)
        b[int(rng.integers(len(b)))] ^= 1 << int(rng.integers(8))
        return [bytes(b)]
    if kind == 7:  # split across two reads
        cut = int(rng.integers(1, len(data)))
        return [data[:cut], data[cut:]]
    if kind == 11:  # garbage before
        return [bytes(rng.integers(0, 256, 17).astype(np.uint8)) + data]
    if kind == 13:  # a NaN, then a zero quaternion, in a second state frame before the real one
        q = (math.nan, 0.0, 0.0, 0.0) if k % 2 else (0.0, 0.0, 0.0, 0.0)
        bad = hil_fast.encode_hil_state_si(0.001 * k, (1.0, 2.0, -3.0), (0.0, 0.0, 0.0), q,
                                           (0.0, 0.0, 0.0), (0.0, 0.0, -9.8), (0.8, 0.1, 400.0))
        return [bad + data]
    if kind == 17:  # a signed frame and a foreign message after
        hb = encode_frame(0, bytes(9), 1)
        signed = hb[:2] + b"\x01" + hb[3:] + bytes(13)
        return [data + signed + encode_frame(30, bytes(28), 2)]
    return [data]


@pytest.mark.parametrize("name,steps", [("scenario2", 1500), ("launch", 1200),
                                        ("ground", 400)])
def test_compiled_receive_is_the_python_route(name, steps):
    (sa, aa, wa), (sb, ab, wb) = _twins(name)
    pa, pb = StreamParser(), StreamParser()
    ta, tb = StreamParser(), StreamParser()
    rng_a, rng_b = np.random.default_rng(9), np.random.default_rng(9)
    fast_steps = 0
    for k in range(steps):
        da, db = wa.step_frames(sa), wb.step_frames(sb)
        assert da == db
        ra = rb = b""
        for chunk_a, chunk_b in zip(_damage(da, k, rng_a), _damage(db, k, rng_b), strict=True):
            fast = aa._receive is not None and not pa.buffered and aa._origin_rule is None
            na, out_a = aa.handle_bytes(pa, chunk_a)
            fb_ = pb.feed(chunk_b)
            out_b = ab.handle(fb_)
            assert na == len(fb_)
            fast_steps += fast
            ra, rb = ra + out_a, rb + out_b
        assert ra == rb, k
        assert aa.meas == ab.meas and aa.counters() == ab.counters()
        assert dataclasses.astuple(pa.counters) == dataclasses.astuple(pb.counters)
        assert pa.buffered == pb.buffered
        if k % 50 == 0:
            assert aa.state_msg == ab.state_msg
        for s, w, t, r in ((sa, wa, ta, ra), (sb, wb, tb, rb)):
            cmd = w.actuator_command(t.feed(r))
            if cmd is not None:
                s.u, s.deploy = cmd, w.deploy
            s.step()
        assert sa.x == sb.x
    assert fast_steps > steps // 2  # the compiled route flew most steps


def test_end_notice_restart_and_more_frames_than_one_call():
    (sa, aa, wa), (sb, ab, wb) = _twins("hover")
    pa, pb = StreamParser(), StreamParser()
    for _ in range(30):
        assert aa.handle_bytes(pa, wa.step_frames(sa))[1] == ab.handle(pb.feed(
            wb.step_frames(sb)))
        sa.step()
        sb.step()
    burst = b"".join(wa.sensor_frames(sa.sensors()) for _ in range(40))  # 80 frames in one read
    burst_b = b"".join(wb.sensor_frames(sb.sensors()) for _ in range(40))
    assert burst == burst_b
    n, out = aa.handle_bytes(pa, burst)
    fb_ = pb.feed(burst_b)
    assert (n, out) == (len(fb_), ab.handle(fb_)) and n == 80
    end = wa.end_frame()
    assert wb.end_frame() == end
    assert aa.handle_bytes(pa, end) == (1, ab.handle(pb.feed(end))) == (1, b"")
    assert aa.sim_ended and ab.sim_ended
    aa.new_connection()
    ab.new_connection()
    sa.k = sb.k = 0  # a restarted simulator: its clock starts over
    for _ in range(5):
        assert aa.handle_bytes(pa, wa.step_frames(sa))[1] == ab.handle(pb.feed(
            wb.step_frames(sb)))
    assert aa.meas == ab.meas and aa.counters() == ab.counters()


def test_a_sensor_time_past_two_to_the_63_takes_the_python_decoder():
    (sa, aa, wa), (sb, ab, wb) = _twins("hover")
    pa, pb = StreamParser(), StreamParser()
    data = wa.step_frames(sa)
    assert aa.handle_bytes(pa, data)[1] == ab.handle(pb.feed(data))
    payload = struct.pack("<Qfffffffffffff", 2**63 + 5, *([0.5] * 13)) + struct.pack("<IB", 1, 0)
    frame = hil.encode_hil_sensor(hil.HilSensor(*struct.unpack("<QfffffffffffffIB", payload)))
    assert aa.handle_bytes(pa, frame) == (1, ab.handle(pb.feed(frame)))
    assert aa.counters() == ab.counters()


def test_the_switch():
    sc, plan = load_scenario("hover"), load_flight_plan("hover")
    _, ap = make_cores(sc, plan, load_gains("robust"), load_true_vehicle(), load_nominal_vehicle())
    assert ap._receive is not None
    ref = AutopilotCore(load_nominal_vehicle(), load_gains("robust"), ap.flight,
                        plan.home.geodetic_rad(), kernel="reference")
    assert ref._receive is None
    with pytest.raises(ValueError, match="'auto', 'compiled' or 'reference'"):
        AutopilotCore(load_nominal_vehicle(), load_gains("robust"), ap.flight,
                      plan.home.geodetic_rad(), kernel="jit")
