"""Issue 16's faster autopilot-side paths against the references they replace, exactly.

Bytes against pymavlink (frames, the telemetry packer, the stream parser); values bit for
bit (``==`` on floats, NaN-aware through ``repr``) against the composition of the unchanged
reference functions (measurement conversion, minimum-snap hold segments, stream scheduling).
"""

from __future__ import annotations

import bisect
import math
import random

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as M

from autopilot.mavlink.telemetry import DEFAULT_RATES_HZ, Streams
from autopilot.navigation.reference import paper_trajectory
from glmav.frames import euler_from_quat, geodetic_to_ned, geodetic_to_ned_xyz
from glmav.mav import codec, hil, hil_fast
from glmav.mav.units import rad_from_degE7
from glmav.params import load_vehicle
from glmav.signals import ActuatorCommand, Measurement

HOME = (math.radians(47.397742), math.radians(8.545594), 488.0)
FINITE = st.floats(allow_nan=False, allow_infinity=False, width=32)

# --- frames: encoder, parser --------------------------------------------------------------------

MSGIDS = sorted(codec.REGISTRY)


@settings(max_examples=300, deadline=None)
@given(st.sampled_from(MSGIDS), st.data(), st.integers(0, 255), st.integers(0, 255),
       st.integers(0, 255))
def test_frame_encoder_is_encode_frame_and_the_parser_gives_it_back(msgid, data, seq, sysid,
                                                                     compid):
    info = codec.REGISTRY[msgid]
    payload = data.draw(st.binary(min_size=info.max_len, max_size=info.max_len))
    raw = codec.FrameEncoder(msgid)(payload, seq, sysid, compid)
    assert raw == codec.encode_frame(msgid, payload, seq, sysid, compid)
    frames = codec.StreamParser().feed(raw + raw)
    assert frames == [codec.decode_frame(raw)] * 2


def _random_message(cls, rng: random.Random):
    """A pymavlink message of class ``cls`` with random field values (edges included)."""
    ints = {"int8_t": 8, "int16_t": 16, "int32_t": 32, "int64_t": 64}
    types = dict(zip(cls.fieldnames, cls.fieldtypes, strict=True))
    lens = dict(zip(cls.ordered_fieldnames, cls.array_lengths, strict=True))

    def one(tp):
        if tp in ("float", "double"):
            return rng.choice([0.0, -0.0, math.nan, math.inf, 1e-40, rng.uniform(-1e6, 1e6)])
        if tp in ints:
            b = ints[tp]
            return rng.choice([0, -2 ** (b - 1), 2 ** (b - 1) - 1, rng.randint(-100, 100)])
        b = 8 if tp.startswith("uint8") else int(tp[4:-2])
        return rng.choice([0, 2**b - 1, rng.randint(0, 2**b - 1)])

    args = []
    for name in cls.fieldnames:
        tp, n = types[name], lens[name]
        if tp == "char":
            text = bytes(rng.randint(32, 126) for _ in range(max(n, 1)))
            args.append(text[:rng.randint(0, max(n, 1))])
        elif n:
            args.append([one(tp) for _ in range(n)])
        else:
            args.append(one(tp))
    return cls(*args)


@pytest.mark.parametrize("msgid", MSGIDS)
def test_message_packer_is_pymavlink_pack_for_every_message(msgid):
    cls = M.mavlink_map[msgid]
    rng = random.Random(msgid)
    packer = codec.MessagePacker()
    for _ in range(15):
        msg = _random_message(cls, rng)
        seq, sysid, compid = rng.randint(0, 255), rng.randint(1, 255), rng.randint(0, 255)
        mav = M.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        mav.seq = seq
        assert packer(msg, seq, sysid, compid) == msg.pack(mav)


# --- HIL_STATE_QUATERNION -> Measurement ----------------------------------------------------------


def _measurement_reference(msg, home) -> Measurement:
    """measurement_from_hil_state as it was written before issue 16 (numpy position)."""
    p = geodetic_to_ned(rad_from_degE7(msg.lat), rad_from_degE7(msg.lon), msg.alt * 1e-3, home)
    eta = euler_from_quat(msg.attitude_quaternion)
    return Measurement(msg.time_usec * 1e-6, (float(p[0]), float(p[1]), float(p[2])),
                       (msg.vx * 0.01, msg.vy * 0.01, msg.vz * 0.01),
                       (float(eta[0]), float(eta[1]), float(eta[2])),
                       (msg.rollspeed, msg.pitchspeed, msg.yawspeed))


I16 = st.integers(-32768, 32767)


@settings(max_examples=500, deadline=None)
@given(st.integers(0, 2**63), st.tuples(FINITE, FINITE, FINITE, FINITE), FINITE, FINITE, FINITE,
       st.integers(-900_000_000, 900_000_000), st.integers(-1_800_000_000, 1_800_000_000),
       st.integers(-2**31, 2**31 - 1), I16, I16, I16)
def test_measurement_from_hil_state_is_the_reference(t, q, wx, wy, wz, lat, lon, alt, vx, vy, vz):
    if not any(q):
        q = (1.0, 0.0, 0.0, 0.0)
    msg = hil.HilStateQuaternion(t, q, wx, wy, wz, lat, lon, alt, vx, vy, vz, 0, 0, 0, 0, 0)
    # through the wire as the autopilot gets it, and from the tuple as given
    wire = hil.decode_hil_state_quaternion(hil.encode_hil_state_quaternion(msg)[10:-2])
    for m in (msg, wire):
        got, ref = hil.measurement_from_hil_state(m, HOME), _measurement_reference(m, HOME)
        assert repr(got) == repr(ref)  # every float bit for bit (NaN-aware), same types


def _outcome(fn, *args):
    """repr of what fn(*args) returns, or the type and text of what it raises."""
    try:
        return repr(fn(*args))
    except (ValueError, ZeroDivisionError) as exc:
        return f"{type(exc).__name__}: {exc}"


# a float32 with NaN / inf now and then, and some payloads cut short or too long
ANY32 = st.one_of(FINITE, st.sampled_from([math.nan, math.inf, -math.inf, 0.0, -0.0]))
HOMES = st.one_of(st.just(HOME), st.tuples(st.floats(-1.5, 1.5), st.floats(-3.1, 3.1),
                                            st.one_of(st.floats(-500, 9000),
                                                      st.integers(-500, 9000))))


@settings(max_examples=1500, deadline=None)
@given(st.integers(0, 2**64 - 1), st.tuples(ANY32, ANY32, ANY32, ANY32), ANY32, ANY32, ANY32,
       st.integers(-2**31, 2**31 - 1), st.integers(-2**31, 2**31 - 1),
       st.integers(-2**31, 2**31 - 1), I16, I16, I16, st.integers(0, 65535), I16, HOMES,
       st.integers(-64, 4))
def test_state_decoder_is_decode_then_measurement(t, q, wx, wy, wz, lat, lon, alt, vx, vy, vz,
                                                  air, acc, home, cut):
    """hil_fast.StateDecoder (the autopilot's per-step HIL_STATE_QUATERNION path) against
    decode_hil_state_quaternion + measurement_from_hil_state: the same Measurement (repr, so
    bit for bit and the same types), the same message, the same error and message."""
    payload = hil._S_STATE.pack(t, *q, wx, wy, wz, lat, lon, alt, vx, vy, vz, air, air, acc,
                                ~acc, acc)
    # MAVLink 2 truncation as the wire does it, a cut, or bytes too many
    payload = payload.rstrip(b"\0") or payload[:1] if cut > 0 else (
        payload[:cut] or payload[:1] if cut < 0 else payload)
    if cut == 4:
        payload = payload + b"\0"
    decode = hil_fast.StateDecoder(home)

    def reference(p):
        return hil.measurement_from_hil_state(hil.decode_hil_state_quaternion(p), home)

    def named_reference(p):
        return hil.StateDecoder(home)(p)[0]

    def fused(p):
        return decode(p)[0]

    assert _outcome(fused, payload) == _outcome(reference, payload)
    assert _outcome(named_reference, payload) == _outcome(reference, payload)
    if _outcome(reference, payload).startswith("Measurement"):
        assert hil.hil_state_from_wire(decode(payload)[1]) == \
            hil.decode_hil_state_quaternion(payload)
        assert hil.StateDecoder(home)(payload)[1] == decode(payload)[1]


def test_state_decoder_keeps_a_numpy_home_s_number_types():
    home = tuple(np.float64(v) for v in HOME)
    frame = hil.encode_hil_state_quaternion(hil.HilStateQuaternion(
        5, (0.9, 0.1, -0.2, 0.3), 0.1, 0.2, 0.3, 473977420, 85455940, 490000, 1, 2, 3, 0, 0,
        0, 0, 0))
    got = hil_fast.StateDecoder(home)(frame[10:-2])[0]
    ref = hil.measurement_from_hil_state(hil.decode_hil_state_quaternion(frame[10:-2]), home)
    assert repr(got) == repr(ref)


@settings(max_examples=1000, deadline=None)
@given(st.integers(0, 2**64 - 1), st.lists(ANY32, min_size=13, max_size=13),
       st.integers(0, 2**32 - 1), st.integers(0, 255), st.integers(-70, 2))
def test_hil_sensor_time_usec_is_the_decoded_time(t, floats, fields, sid, cut):
    payload = hil._S_SENSOR.pack(t, *floats, fields, sid)
    payload = payload[:cut] or payload[:1] if cut < 0 else payload + bytes(cut)

    def reference(p):
        return hil.decode_hil_sensor(p).time_usec

    assert _outcome(hil_fast.hil_sensor_time_usec, payload) == _outcome(reference, payload)
    assert _outcome(hil.hil_sensor_time_usec, payload) == _outcome(reference, payload)


@settings(max_examples=1500, deadline=None)
@given(st.integers(0, 2**64 - 1), st.tuples(*[st.one_of(
    st.floats(-2000.0, 2000.0), st.sampled_from([math.nan, math.inf, -math.inf, -0.0]))] * 4),
    st.booleans(), st.booleans(), st.integers(0, 100_000), st.integers(0, 255),
    st.integers(0, 255))
def test_actuator_command_frame_is_the_tuple_route(t, cmd, armed, deploy, seq, sysid, compid):
    vehicle = load_vehicle(nominal=True)
    cmd = ActuatorCommand(*cmd)
    assert hil_fast.encode_actuator_command(t, cmd, vehicle, armed, deploy, seq, sysid,
                                            compid) == \
        hil.encode_actuator_command(t, cmd, vehicle, armed, deploy, seq, sysid, compid)


@settings(max_examples=300, deadline=None)
@given(st.floats(-1.5, 1.5), st.floats(-3.1, 3.1), st.floats(-500, 9000))
def test_geodetic_to_ned_xyz_is_geodetic_to_ned(lat, lon, alt):
    got = geodetic_to_ned_xyz(lat, lon, alt, HOME)
    assert all(type(v) is float for v in got)
    assert list(got) == geodetic_to_ned(lat, lon, alt, HOME).tolist()


# --- minimum-snap hold segments -------------------------------------------------------------------


@settings(max_examples=300, deadline=None)
@given(st.floats(-5.0, 60.0))
def test_hold_segments_sample_as_evaluated(t):
    traj = paper_trajectory((1.0, -2.0, -100.0), 0.3)
    knots = traj.knots_s
    if knots[0] < t < knots[-1]:
        i = bisect.bisect_right(knots, t) - 1
        assert repr(traj.sample(t)) == repr(traj.evaluate(i, t))


def test_paper_trajectory_has_hold_segments():
    # the cache is used (else the test above would only compare evaluate with itself)
    traj = paper_trajectory()
    assert sum(h is not None for h in traj._held) == 5


# --- telemetry stream scheduling ----------------------------------------------------------------


def _due_reference(interval_us: dict, nxt: dict, t_s: float) -> list[int]:
    """Streams.due without the early return (the loop as written before issue 16)."""
    out = []
    for mid, iv in interval_us.items():
        if iv < 0:
            continue
        n = nxt.get(mid)
        if n is None or t_s >= n - 1e-9:
            out.append(mid)
            step = iv * 1e-6
            nxt[mid] = t_s + step if n is None or t_s - n >= step else n + step
    return out


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.floats(0.0, 0.05), st.none() | st.tuples(
    st.sampled_from(sorted(DEFAULT_RATES_HZ)), st.sampled_from([-1, 0, 1000, 3333, 20000,
                                                                 1e6]))), max_size=400))
def test_streams_due_is_the_reference_schedule(steps):
    s = Streams()
    ref_iv, ref_next = dict(s.interval_us), {}
    t = 0.0
    for dt, change in steps:
        t += dt
        if change is not None:
            mid, iv = change
            assert s.set_interval(mid, iv)
            ref_iv[mid] = round(1e6 / DEFAULT_RATES_HZ[mid]) if iv == 0 else int(iv)
            ref_next.pop(mid, None)
        assert s.due(t) == _due_reference(ref_iv, ref_next, t)
