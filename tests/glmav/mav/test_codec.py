"""Frame codec and StreamParser against pymavlink frames, on clean, split and damaged streams."""

import os

import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as c
from pymavlink.generator import mavparse

from glmav.mav import codec


def _mav(seq=0, sysid=1, compid=1, signed=False):
    mav = c.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    mav.seq = seq
    if signed:
        mav.signing.secret_key = bytes(range(32))
        mav.signing.sign_outgoing = True
        mav.signing.link_id = 3
        mav.signing.timestamp = 12345
    return mav


SAMPLES = [
    c.MAVLink_heartbeat_message(2, 12, 129, 7, 4, 3),
    c.MAVLink_attitude_message(1234, 0.1, -0.2, 3.0, 0.01, 0.02, -0.03),
    c.MAVLink_hil_sensor_message(10**9, 0.1, 0.2, -9.8, 0.01, 0.02, 0.03, 0.2, 0.0, 0.4,
                                 1013.25, 0.0, 100.0, 15.0, 0x1FFF, 2),
    c.MAVLink_command_long_message(1, 1, 400, 0, 1.0, 0, 0, 0, 0, 0, 0),
    c.MAVLink_heartbeat_message(0, 0, 0, 0, 0, 0),  # all-zero payload but mavlink_version
    c.MAVLink_hil_actuator_controls_message(0, [0.0] * 16, 0, 0),  # all-zero payload
]


def _frame_bytes(i, seq=0, sysid=1, compid=1, v1=False, signed=False):
    return SAMPLES[i].pack(_mav(seq, sysid, compid, signed), force_mavlink1=v1)


def _expected(i, seq=0, sysid=1, compid=1):
    m = SAMPLES[i]
    raw = _frame_bytes(i, seq, sysid, compid)
    return codec.Frame(type(m).id, sysid, compid, seq, raw[10:-2])


# --- registry -----------------------------------------------------------------------------------


def test_registry_matches_the_dialect_xml():
    """crc_extra, base and full length of every message against pymavlink's own XML parser."""
    base = os.path.join(os.path.dirname(c.__file__))
    xml = {}
    for name in ("minimal.xml", "standard.xml", "common.xml"):
        for m in mavparse.MAVXML(os.path.join(base, name), wire_protocol_version="2.0").message:
            xml[m.id] = m
    assert set(xml) == set(codec.REGISTRY)
    wrong = [
        (mid, info) for mid, info in codec.REGISTRY.items()
        if (info.crc_extra, info.min_len, info.max_len)
        != (xml[mid].crc_extra, xml[mid].wire_min_length, xml[mid].wire_length)
    ]
    assert wrong == []


@pytest.mark.parametrize("name, msgid", [("HEARTBEAT", 0), ("HIL_SENSOR", 107),
                                          ("HIL_ACTUATOR_CONTROLS", 93)])
def test_msgid_of(name, msgid):
    assert codec.msgid_of(name) == msgid
    assert codec.REGISTRY[msgid].name == name


# --- encode / one-shot decode -------------------------------------------------------------------


@pytest.mark.parametrize("i", range(len(SAMPLES)))
@pytest.mark.parametrize("seq, sysid, compid", [(0, 1, 1), (255, 42, 200), (17, 255, 0)])
def test_encode_frame_is_pymavlink_byte_for_byte(i, seq, sysid, compid):
    m = SAMPLES[i]
    ref = _frame_bytes(i, seq, sysid, compid)
    full = ref[10:-2].ljust(codec.REGISTRY[type(m).id].max_len, b"\0")
    assert codec.encode_frame(type(m).id, full, seq, sysid, compid) == ref
    assert codec.FrameEncoder(type(m).id)(full, seq, sysid, compid) == ref
    assert codec.decode_frame(ref) == _expected(i, seq, sysid, compid)


def test_all_zero_payload_keeps_one_byte():
    f = codec.encode_frame(93, bytes(81))
    assert f[1] == 1 and len(f) == 10 + 1 + 2
    assert f == _frame_bytes(5)


def test_seq_wraps():
    assert codec.encode_frame(0, bytes(9), seq=256 + 5)[4] == 5


@pytest.mark.parametrize("i", range(len(SAMPLES)))
def test_decode_mavlink1_frame(i):
    raw = _frame_bytes(i, 9, 3, 4, v1=True)
    assert raw[0] == codec.MAGIC_V1
    f = codec.decode_frame(raw)
    assert (f.msgid, f.sysid, f.compid, f.seq) == (type(SAMPLES[i]).id, 3, 4, 9)
    assert f.payload == raw[6:-2]


def _corrupt(raw, k, value):
    b = bytearray(raw)
    b[k] = value
    return bytes(b)


@pytest.mark.parametrize(
    "make, error",
    [
        (lambda r: b"\x00" + r[1:], codec.BadMagicError),
        (lambda r: r[:5], codec.TruncatedError),
        (lambda r: r[:-1], codec.TruncatedError),
        (lambda r: r + b"\x00", codec.BadLengthError),
        (lambda r: _corrupt(r, 12, r[12] ^ 0x10), codec.CrcError),
        (lambda r: _corrupt(r, 2, 0x04), codec.BadFlagsError),
        (lambda r: _corrupt(r, 9, 0x77), codec.UnknownMsgIdError),
        (lambda r: _corrupt(r, 1, 200), codec.BadLengthError),
    ],
)
def test_decode_frame_errors(make, error):
    raw = _frame_bytes(1)
    with pytest.raises(error):
        codec.decode_frame(make(raw))


# --- stream parser ------------------------------------------------------------------------------


def _check_accounting(p):
    k = p.counters
    assert k.bytes_received == k.bytes_ok + k.bytes_discarded + p.buffered


streams = st.lists(
    st.tuples(st.integers(0, len(SAMPLES) - 1), st.integers(0, 255), st.booleans()),
    min_size=1, max_size=12,
)


def _build(spec):
    frames, expected = [], []
    for i, seq, v1 in spec:
        frames.append(_frame_bytes(i, seq, 7, 8, v1=v1))
        raw = frames[-1]
        hl = 6 if v1 else 10
        expected.append(codec.Frame(type(SAMPLES[i]).id, 7, 8, seq, raw[hl:-2]))
    return frames, expected


def _feed_in_chunks(p, data, cuts):
    out = []
    pos = 0
    for cut in sorted(cuts) + [len(data)]:
        out += p.feed(data[pos:cut])
        pos = max(pos, cut)
    return out


@settings(max_examples=150, deadline=None)
@given(streams, st.lists(st.integers(0, 2000), max_size=20))
def test_concatenated_and_split_streams(spec, cuts):
    frames, expected = _build(spec)
    data = b"".join(frames)
    p = codec.StreamParser()
    got = _feed_in_chunks(p, data, [x for x in cuts if x <= len(data)])
    assert got == expected
    k = p.counters
    assert (k.frames_ok, k.bytes_ok, k.bytes_discarded, k.dropped, p.buffered) == (
        len(frames), len(data), 0, 0, 0)


@settings(max_examples=200, deadline=None)
@given(streams, st.data())
def test_single_bit_flip_loses_exactly_that_frame(spec, data):
    frames, expected = _build(spec)
    j = data.draw(st.integers(0, len(frames) - 1))
    pos = data.draw(st.integers(0, len(frames[j]) - 1))
    bit = data.draw(st.integers(0, 7))
    bad = bytearray(frames[j])
    bad[pos] ^= 1 << bit
    p = codec.StreamParser()
    got = p.feed(b"".join(frames[:j]) + bytes(bad) + b"".join(frames[j + 1:]))
    got += p.flush()
    assert got == expected[:j] + expected[j + 1:]
    _check_accounting(p)
    assert p.buffered == 0
    assert p.counters.dropped + p.counters.bytes_discarded >= 1
    hl = 6 if frames[j][0] == codec.MAGIC_V1 else 10
    if pos >= hl:  # payload or checksum damaged: the CRC catches it
        assert p.counters.crc_errors >= 1


@settings(max_examples=150, deadline=None)
@given(streams, st.data())
def test_truncated_frame_then_valid_frames(spec, data):
    frames, expected = _build(spec)
    j = data.draw(st.integers(0, len(frames) - 1))
    keep = data.draw(st.integers(1, len(frames[j]) - 1))
    rest = frames[j][:keep] + b"".join(frames[j + 1:])
    # the following bytes may complete the cut frame exactly as it was (e.g. its last CRC byte
    # equals the next magic): then it is a valid frame and the stream is ambiguous
    assume(not rest.startswith(frames[j]))
    p = codec.StreamParser()
    got = p.feed(b"".join(frames[:j]) + rest)
    got += p.flush()
    assert got == expected[:j] + expected[j + 1:]
    _check_accounting(p)
    assert p.counters.dropped >= 1
    if j == len(frames) - 1:  # cut off at the end of the stream
        assert p.counters.truncated >= 1


@settings(max_examples=200, deadline=None)
@given(streams, st.lists(st.binary(max_size=60), min_size=1, max_size=13),
       st.lists(st.integers(0, 3000), max_size=10))
def test_valid_frames_after_garbage_are_recovered(spec, garbage, cuts):
    frames, expected = _build(spec)
    parts = []
    for i, f in enumerate(frames):
        parts += [garbage[i % len(garbage)], f]
    parts.append(garbage[-1])
    data = b"".join(parts)
    p = codec.StreamParser()
    got = _feed_in_chunks(p, data, [x for x in cuts if x <= len(data)])
    _check_accounting(p)
    got += p.flush()
    assert got == expected
    _check_accounting(p)
    assert p.buffered == 0
    assert p.counters.bytes_ok == sum(map(len, frames))
    assert p.counters.bytes_discarded == len(data) - sum(map(len, frames))


@settings(max_examples=300, deadline=None)
@given(st.lists(st.binary(max_size=300), max_size=8))
def test_arbitrary_bytes_never_raise(chunks):
    p = codec.StreamParser()
    for ch in chunks:
        p.feed(ch)
        _check_accounting(p)
    p.flush()
    _check_accounting(p)
    assert p.buffered == 0
    assert p.counters.bytes_received == sum(map(len, chunks))


@pytest.mark.parametrize("split", [0, 5, 20, 40])
def test_signed_frame_signature_is_skipped(split):
    signed = _frame_bytes(1, 3, 7, 8, signed=True)
    assert signed[2] & codec.IFLAG_SIGNED and len(signed) == 10 + signed[1] + 2 + 13
    after = _frame_bytes(0, 4, 7, 8)
    data = signed + after
    p = codec.StreamParser()
    got = p.feed(data[:split]) + p.feed(data[split:])
    assert got == [codec.Frame(type(SAMPLES[1]).id, 7, 8, 3, signed[10:10 + signed[1]]),
                   codec.Frame(0, 7, 8, 4, after[10:-2])]
    assert p.counters.signed_frames == 1
    assert p.counters.bytes_ok == len(data)


def test_unknown_msgid_and_bad_flags_are_counted():
    reg = {k: v for k, v in codec.REGISTRY.items() if k != 0}
    hb, att = _frame_bytes(0), _frame_bytes(1)
    p = codec.StreamParser(registry=reg)
    assert p.feed(hb + att) == [codec.decode_frame(att)]
    assert p.counters.unknown_msgid == 1
    _check_accounting(p)
    p = codec.StreamParser()
    assert p.feed(_corrupt(att, 2, 0x02) + hb) == [codec.decode_frame(hb)]
    assert p.counters.bad_flags == 1
    _check_accounting(p)


def test_bad_length_is_counted_without_waiting():
    att = _frame_bytes(1)
    p = codec.StreamParser()
    # ATTITUDE is at most 28 bytes: a length of 200 is rejected at the header
    assert p.feed(_corrupt(att, 1, 200) + att) == [codec.decode_frame(att)]
    assert p.counters.bad_length == 1 and p.buffered == 0


def test_parser_waits_for_a_split_header():
    att = _frame_bytes(1)
    p = codec.StreamParser()
    assert p.feed(att[:3]) == [] and p.buffered == 3
    assert p.feed(att[3:]) == [codec.decode_frame(att)]


@pytest.mark.parametrize("kind", [bytes, bytearray, memoryview])
def test_feed_accepts_bytes_like(kind):
    att, hb = _frame_bytes(1), _frame_bytes(0)
    p = codec.StreamParser()
    got = p.feed(kind(att + hb[:4])) + p.feed(kind(hb[4:]))
    assert got == [codec.decode_frame(att), codec.decode_frame(hb)]
    assert all(type(f.payload) is bytes for f in got)
