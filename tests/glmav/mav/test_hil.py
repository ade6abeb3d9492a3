"""HIL messages: byte-for-byte vs pymavlink, NaN/inf rejection, SI round trips, actuator mapping."""

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as c

from glmav.mav import codec, hil, hil_fast

F32 = st.floats(width=32, allow_nan=False, allow_infinity=True)
U8, U16, U32 = st.integers(0, 2**8 - 1), st.integers(0, 2**16 - 1), st.integers(0, 2**32 - 1)
U64 = st.integers(0, 2**64 - 1)
I16, I32 = st.integers(-(2**15), 2**15 - 1), st.integers(-(2**31), 2**31 - 1)

sensors = st.builds(hil.HilSensor, U64, *[F32] * 13, U32, U8)
gpss = st.builds(hil.HilGps, U64, I32, I32, I32, U16, U16, U16, I16, I16, I16, U16, U8, U8, U8,
                 U16)
states = st.builds(hil.HilStateQuaternion, U64, st.tuples(F32, F32, F32, F32), F32, F32, F32,
                   I32, I32, I32, I16, I16, I16, U16, U16, I16, I16, I16)
actuators = st.builds(hil.HilActuatorControls, U64, U64, st.tuples(*[F32] * 16), U8)

CASES = {
    "HIL_SENSOR": (sensors, hil.encode_hil_sensor, hil.decode_hil_sensor,
                   c.MAVLink_hil_sensor_message),
    "HIL_GPS": (gpss, hil.encode_hil_gps, hil.decode_hil_gps, c.MAVLink_hil_gps_message),
    "HIL_STATE_QUATERNION": (states, hil.encode_hil_state_quaternion,
                             hil.decode_hil_state_quaternion,
                             c.MAVLink_hil_state_quaternion_message),
    "HIL_ACTUATOR_CONTROLS": (actuators, hil.encode_hil_actuator_controls,
                              hil.decode_hil_actuator_controls,
                              c.MAVLink_hil_actuator_controls_message),
}


def _pymavlink_msg(cls, msg):
    kw = {k: (list(v) if isinstance(v, tuple) else v) for k, v in msg._asdict().items()}
    return cls(**kw)


def _wire_values(msg):
    return tuple(tuple(v) if isinstance(v, (tuple, list)) else v for v in msg)


@pytest.mark.parametrize("name", CASES)
def test_struct_layout_matches_pymavlink(name):
    cls = CASES[name][3]
    ours = {"HIL_SENSOR": hil._S_SENSOR, "HIL_GPS": hil._S_GPS,
            "HIL_STATE_QUATERNION": hil._S_STATE, "HIL_ACTUATOR_CONTROLS": hil._S_ACT}[name]
    assert ours.format == cls.unpacker.format
    assert ours.size == codec.REGISTRY[cls.id].max_len


@pytest.mark.parametrize("name", CASES)
def test_namedtuple_fields_are_the_wire_order(name):
    nt = {"HIL_SENSOR": hil.HilSensor, "HIL_GPS": hil.HilGps,
          "HIL_STATE_QUATERNION": hil.HilStateQuaternion,
          "HIL_ACTUATOR_CONTROLS": hil.HilActuatorControls}[name]
    assert list(nt._fields) == CASES[name][3].ordered_fieldnames


def _make_byte_test(name):
    strategy, encode, decode, cls = CASES[name]

    @settings(max_examples=120, deadline=None)
    @given(strategy, U8, st.integers(1, 255), U8)
    def check(msg, seq, sysid, compid):
        ours = encode(msg, seq, sysid, compid)
        mav = c.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        mav.seq = seq
        assert ours == _pymavlink_msg(cls, msg).pack(mav)
        # pymavlink parses our frame to the same values
        (parsed,) = c.MAVLink(None).parse_buffer(ours)
        for field in cls.fieldnames:
            want = getattr(msg, field)
            want = list(want) if isinstance(want, tuple) else want
            assert getattr(parsed, field) == want, field
        # our parser + decoder give the message back (floats are float32 already)
        (frame,) = codec.StreamParser().feed(ours)
        assert (frame.seq, frame.sysid, frame.compid) == (seq, sysid, compid)
        q = getattr(msg, "attitude_quaternion", (1.0,))
        if not all(math.isfinite(x) for x in _floats(msg)):
            with pytest.raises(hil.NonFiniteError):
                decode(frame.payload)
        elif not q[0] * q[0] + sum(a * a for a in q[1:]):  # no attitude (zero norm)
            with pytest.raises(hil.HilDecodeError, match="zero norm"):
                decode(frame.payload)
        else:
            assert _wire_values(decode(frame.payload)) == _wire_values(msg)

    return check


def _floats(msg):
    out = []
    for v in msg:
        if isinstance(v, tuple):
            out += [x for x in v if isinstance(x, float)]
        elif isinstance(v, float):
            out.append(v)
    return out


test_hil_sensor_bytes = _make_byte_test("HIL_SENSOR")
test_hil_gps_bytes = _make_byte_test("HIL_GPS")
test_hil_state_quaternion_bytes = _make_byte_test("HIL_STATE_QUATERNION")
test_hil_actuator_controls_bytes = _make_byte_test("HIL_ACTUATOR_CONTROLS")


def _sensor(**kw):
    # float32-exact values, so the wire round trip is exact
    base = hil.HilSensor(1000, 0.125, 0.25, -9.75, 0.0625, -0.5, 0.03125, 0.25, 0.0, 0.375,
                         1013.25, 0.5, 100.0, 15.0, 0x1FFF, 0)
    return base._replace(**kw)


def test_truncated_payload_is_zero_extended():
    msg = _sensor(temperature=0.0, fields_updated=0, id=0)
    frame = hil.encode_hil_sensor(msg)
    assert frame[1] == 65 - 9  # temperature (4), fields_updated (4) and id (1) were truncated
    (f,) = codec.StreamParser().feed(frame)
    assert _wire_values(hil.decode_hil_sensor(f.payload)) == _wire_values(msg)
    assert hil.decode_hil_gps(b"\x01") == hil.HilGps(1, *[0] * 14)


def test_too_long_payload_is_an_error():
    with pytest.raises(hil.HilDecodeError):
        hil.decode_hil_gps(bytes(40))


NON_FINITE = [math.nan, math.inf, -math.inf]


@pytest.mark.parametrize("bad", NON_FINITE)
@pytest.mark.parametrize("field", hil.HilSensor._fields[1:14])
def test_hil_sensor_rejects_non_finite(field, bad):
    payload = hil.encode_hil_sensor(_sensor(**{field: bad}))[10:-2]
    with pytest.raises(hil.NonFiniteError) as exc:
        hil.decode_hil_sensor(payload)
    assert exc.value.field == field


@pytest.mark.parametrize("bad", NON_FINITE)
@pytest.mark.parametrize("k", range(7))
def test_hil_state_rejects_non_finite(k, bad):
    vals = [1.0, 0.0, 0.0, 0.0, 0.1, 0.2, 0.3]
    vals[k] = bad
    msg = hil.HilStateQuaternion(1, tuple(vals[:4]), *vals[4:], 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11)
    with pytest.raises(hil.NonFiniteError) as exc:
        hil.decode_hil_state_quaternion(hil.encode_hil_state_quaternion(msg)[10:-2])
    assert exc.value.field == hil._STATE_FLOATS[k]


@pytest.mark.parametrize("bad", NON_FINITE)
@pytest.mark.parametrize("k", [0, 3, 15])
def test_hil_actuator_controls_rejects_non_finite(k, bad):
    controls = [0.5] * 16
    controls[k] = bad
    msg = hil.hil_actuator_controls(7, controls, armed=True)
    with pytest.raises(hil.NonFiniteError) as exc:
        hil.decode_hil_actuator_controls(hil.encode_hil_actuator_controls(msg)[10:-2])
    assert exc.value.field == f"controls[{k}]"


@pytest.mark.parametrize("q", [(0.0, 0.0, 0.0, 0.0), (-0.0, 0.0, 0.0, 0.0),
                               (1e-200, 0.0, -1e-200, 0.0)])  # the last one's square underflows
def test_hil_state_with_no_attitude_is_an_error_not_a_crash(q):
    """A quaternion of zero norm carries no attitude: both decoders refuse it with the decode
    error the autopilot counts as a rejected message (it divided by zero before)."""
    msg = hil.HilStateQuaternion(1, q, 0.1, 0.2, 0.3, 473977420, 85455940, 488000, 1, 2, 3, 4,
                                 5, 6, 7, 8)
    payload = hil.encode_hil_state_quaternion(msg)[10:-2]
    with pytest.raises(hil.HilDecodeError, match="zero norm"):
        hil.decode_hil_state_quaternion(payload)
    for home in ((math.radians(47.397742), math.radians(8.545594), 488.0), (0, 0, 0)):
        for decoder in (hil_fast.StateDecoder(home), hil.StateDecoder(home)):
            with pytest.raises(hil.HilDecodeError, match="zero norm"):
                decoder(payload)


def test_the_autopilot_rejects_a_state_with_no_attitude_and_flies_on():
    from autopilot.control.gains import load_gains
    from autopilot.navigation.flight_plan import load_flight_plan
    from experiments.closed_loop import make_cores
    from glmav.params import load_vehicle
    from sitl.scenario import load_scenario
    from sitl.wire import SimWire

    sc, plan = load_scenario("hover"), load_flight_plan("hover")
    sim, ap = make_cores(sc, plan, load_gains("robust"), load_vehicle(),
                         load_vehicle(nominal=True))
    wire = SimWire(load_vehicle(), sim.home)
    parser = codec.StreamParser()
    good = parser.feed(wire.sensor_frames(sim.sensors()))
    assert ap.handle(good)  # answered
    bad = hil.HilStateQuaternion(2000, (0.0, 0.0, 0.0, 0.0), 0.0, 0.0, 0.0, 473977420,
                                 85455940, 488000, 0, 0, 0, 0, 0, 0, 0, 0)
    frames = parser.feed(hil.encode_hil_state_quaternion(bad))
    assert len(frames) == 1
    before = ap._n["rejected"]
    assert ap.handle(frames) == b""
    assert ap._n["rejected"] == before + 1
    sim.step()
    assert ap.handle(parser.feed(wire.sensor_frames(sim.sensors())))  # and goes on answering
