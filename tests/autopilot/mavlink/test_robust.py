"""Bad input never escapes handle(): random bytes, random field values (NaN, inf, huge) in
the handled messages; MAVLink 2 signing: unsigned / wrongly signed / replayed ignored and
counted, signed accepted, responses signed."""

from __future__ import annotations

import math

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from autopilot.mavlink.surface import SigningConfig, load_signing_key
from tests.gcs_surface import Link, M, make, meas, of_type, step

HANDLED = [M.MAVLink_command_long_message, M.MAVLink_command_int_message,
           M.MAVLink_set_position_target_local_ned_message, M.MAVLink_param_set_message,
           M.MAVLink_param_request_read_message, M.MAVLink_mission_count_message,
           M.MAVLink_mission_item_int_message, M.MAVLink_mission_item_message,
           M.MAVLink_mission_request_int_message, M.MAVLink_timesync_message,
           M.MAVLink_heartbeat_message, M.MAVLink_mission_clear_all_message]
INT_RANGES = {"uint8_t": (0, 255), "int8_t": (-128, 127), "uint16_t": (0, 65535),
              "int16_t": (-32768, 32767), "uint32_t": (0, 2**32 - 1),
              "int32_t": (-2**31, 2**31 - 1), "uint64_t": (0, 2**64 - 1),
              "int64_t": (-2**63, 2**63 - 1)}
SETTINGS = settings(max_examples=150, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow])


def field_values(cls):
    types = dict(zip(cls.fieldnames, cls.fieldtypes, strict=True))
    lengths = dict(zip(cls.ordered_fieldnames, cls.lengths, strict=True))
    out = {}
    for name in cls.fieldnames:
        tp = types[name]
        if tp == "float":
            s = st.one_of(st.floats(width=32), st.sampled_from([math.nan, math.inf, -math.inf,
                                                                3e38, -3e38, 0.0, 1.0]))
        elif tp == "char":
            s = st.binary(max_size=lengths[name])
        else:
            lo, hi = INT_RANGES[tp]
            s = st.one_of(st.integers(lo, hi), st.sampled_from([lo, hi, 0, 1]))
        if tp != "char" and lengths[name] > 1:
            s = st.lists(s, min_size=lengths[name], max_size=lengths[name])
        if name in ("target_system", "target_component"):
            s = st.sampled_from([0, 1, 1, 1, 2])
        out[name] = s
    return st.fixed_dictionaries(out)


@st.composite
def messages(draw):
    cls = draw(st.sampled_from(HANDLED))
    return cls(**draw(field_values(cls)))


def surface(airborne):
    s, fm = make()
    step(fm, meas(0.0, (0.0, 0.0, -5.0) if airborne else (0.0, 0.0, 0.0)))
    if airborne:
        fm.arm(0.0, force=True)
    return s, fm


@SETTINGS
@given(msgs=st.lists(messages(), min_size=1, max_size=6), airborne=st.booleans())
def test_random_field_values_never_raise(msgs, airborne):
    s, fm = surface(airborne)
    link = Link()
    for k, m in enumerate(msgs):
        if m.get_type() == "MISSION_COUNT" and m.count == 0:
            continue
        out = s.handle(link.wire(m), 0.1 * k, "fuzz")
        Link.decode(out)  # everything we send parses
        Link.decode(s.tick(0.1 * k + 0.05, None))
    assert s.counters["internal_errors"] == 0


@SETTINGS
@given(data=st.binary(max_size=400))
def test_random_bytes_never_raise(data):
    s, fm = surface(False)
    s.handle_bytes(data, 0.0, "fuzz")
    assert s.counters["internal_errors"] == 0


@pytest.mark.parametrize("obj", [None, object(), M.MAVLink_bad_data(b"\x01", "x"),
                                 M.MAVLink_command_long_message(1, 1, 400, 0, "a", None,
                                                                0, 0, 0, 0, 0)])
def test_garbage_objects_are_counted(obj):
    s, fm = surface(False)
    s.handle(obj, 0.0, "x")
    assert s.counters["bad_messages"] == 1 and not fm.armed()


KEY = bytes(range(32))
T0 = 10**12  # signing timestamp at t_s = 0


def signed_surface():
    s, fm = make(signing=SigningConfig(KEY, link_id=0, timestamp0=T0))
    step(fm, meas(0.0))
    return s, fm


def arm_msg():
    return M.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)


@pytest.mark.parametrize("key, ts", [(None, T0), (bytes(32), T0), (KEY, T0 - 10**8)])
def test_unsigned_wrong_or_stale_ignored_and_counted(key, ts):
    s, fm = signed_surface()
    link = Link(key=key)
    if key is not None:
        link.mav.signing.timestamp = ts
    assert link.send(s, arm_msg(), 0.0) == [] and not fm.armed()
    assert s.counters["signature_rejects"] == 1
    st_ = of_type(Link.decode(s.tick(0.0, None)), "SYS_STATUS")[0]
    assert st_.errors_count1 == 1


def test_signed_accepted_replay_rejected_and_answers_signed():
    s, fm = signed_surface()
    link = Link(key=KEY)
    link.mav.signing.timestamp = T0
    wire = link.wire(arm_msg())
    out = s.handle(wire, 0.0, "gcs")
    verifier = M.MAVLink(None)
    verifier.signing.secret_key = KEY
    ack = verifier.parse_buffer(out[0])[0]
    assert ack.get_type() == "COMMAND_ACK" and ack._signed and ack.result == 0 and fm.armed()
    assert s.handle(wire, 0.1, "gcs") == [] and s.counters["signature_rejects"] == 1


def test_signing_key_file(tmp_path):
    good = tmp_path / "key.bin"
    good.write_bytes(KEY)
    assert load_signing_key(good) == KEY
    bad = tmp_path / "short.bin"
    bad.write_bytes(b"123")
    with pytest.raises(ValueError, match="32 bytes"):
        load_signing_key(bad)


def test_forged_future_timestamp_does_not_lock_out_the_signer():
    """A wrongly signed frame claiming the signer's stream (link id, sysid, compid) with a far
    future timestamp is rejected without moving that stream's timestamp: the real signer's
    next command is still accepted."""
    s, fm = signed_surface()
    forger = Link(key=bytes(32))
    forger.mav.signing.timestamp = 2**47
    assert forger.send(s, M.MAVLink_command_long_message(1, 1, 512, 0, 148, 0, 0, 0, 0, 0, 0),
                       0.0) == []
    link = Link(key=KEY)
    link.mav.signing.timestamp = T0 + 5
    acks = of_type(link.send(s, arm_msg(), 0.01), "COMMAND_ACK")
    assert [a.result for a in acks] == [M.MAV_RESULT_ACCEPTED] and fm.armed()
    assert s.counters["signature_rejects"] == 1


@SETTINGS
@given(junk=st.one_of(st.binary(max_size=300), st.binary(max_size=60).map(lambda b: b"\xfd" + b),
                      st.binary(max_size=60).map(lambda b: b"\xfe" + b)))
def test_junk_datagram_does_not_swallow_the_next_command(junk):
    """A datagram of junk (e.g. a frame header promising 255 bytes) from a source, then a
    well-formed command in the next datagram: the command is answered."""
    s, fm = surface(False)
    s.handle_bytes(junk, 0.0, "gcs")
    cmd = M.MAVLink_command_long_message(1, 1, 31337, 0, 0, 0, 0, 0, 0, 0, 0)
    frame = cmd.pack(M.MAVLink(None, srcSystem=255, srcComponent=190))
    out = Link.decode(s.handle_bytes(frame, 0.0, "gcs"))
    assert [m.result for m in of_type(out, "COMMAND_ACK")] == [M.MAV_RESULT_UNSUPPORTED]
