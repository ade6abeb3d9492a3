"""Telemetry datagrams: one tick's frames packed as PX4 does, several whole frames a datagram."""

from __future__ import annotations

from hypothesis import given
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as mavlink2

from autopilot.mavlink.links import DATAGRAM_BYTES, pack_datagrams

frames_st = st.lists(st.binary(min_size=1, max_size=300), max_size=40)


@given(frames_st, st.integers(min_value=1, max_value=1500))
def test_datagrams_hold_whole_frames_in_order_within_the_limit(frames, limit):
    out = pack_datagrams(frames, limit)
    assert b"".join(out) == b"".join(frames)
    # every datagram is a run of whole frames: re-split by the frame lengths
    k = 0
    for d in out:
        n = 0
        start = k
        while k < len(frames) and n + len(frames[k]) <= max(limit, len(frames[start])):
            n += len(frames[k])
            k += 1
            if n == len(d):
                break
        assert n == len(d)
        assert len(d) <= limit or k - start == 1  # only a lone frame may exceed the limit
    assert k == len(frames)
    # greedy packing is minimal: no two neighbours would fit in one datagram together
    for a, b in zip(out, out[1:], strict=False):
        first_of_b = next(f for f in frames if b.startswith(f))
        assert len(a) + len(first_of_b) > limit


def test_pymavlink_reads_every_message_of_a_packed_datagram():
    """A receiver parsing the datagram as a byte stream (pymavlink, QGC) gets every message."""
    mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    msgs = [mavlink2.MAVLink_heartbeat_message(2, 12, 129, 0, 4, 3),
            *(mavlink2.MAVLink_named_value_float_message(k, b"TZ", float(k)) for k in range(150))]
    frames = [m.pack(mav) for m in msgs]
    datagrams = pack_datagrams(frames)
    assert 1 < len(datagrams) < len(frames) and max(map(len, datagrams)) <= DATAGRAM_BYTES
    rx = mavlink2.MAVLink(None)
    got = [m for d in datagrams for m in rx.parse_buffer(d) or []]
    assert [m.get_type() for m in got] == ["HEARTBEAT"] + ["NAMED_VALUE_FLOAT"] * 150
    assert [m.value for m in got[1:]] == [float(k) for k in range(150)]
