"""The compiled scan of the stream parser (glmav.mav.codec_kernel) against the reference scan
(StreamParser._scan_reference): the same frames (fields and payload types), the same counters
and the same held-back bytes after every chunk, over drawn streams of good MAVLink 1 and 2
frames, signed frames, frames with a flipped bit, cut short, with unknown ids or flags, and
garbage, fed in drawn chunks (bytes and bytearray), and over buffers longer than one call."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from glmav.mav import hil
from glmav.mav.codec import StreamParser, encode_frame

_FRAMES = [
    hil.encode_hil_sensor(hil.HilSensor(7, *([1.5] * 13), 7167, 0), 3, 1),
    hil.encode_hil_actuator_controls(hil.hil_actuator_controls(1000, (0.5, 0.5, 0.1), True)),
    encode_frame(0, bytes(9), 200, 4, 2),  # HEARTBEAT, all zero: one payload byte kept
    b"\xfe\x09\x01\x01\x01\x00" + bytes(9) + b"\x00\x00",  # MAVLink 1, bad checksum
]
_V1_HEARTBEAT = bytes.fromhex("fe09000101000000000002030351040300")


def _signed(frame: bytes) -> bytes:
    b = bytearray(frame)
    b[2] = 1
    return bytes(b) + bytes(range(13))


@st.composite
def _streams(draw):
    parts = []
    for _ in range(draw(st.integers(1, 10))):
        f = draw(st.sampled_from(_FRAMES + [_V1_HEARTBEAT]))
        kind = draw(st.sampled_from(["good", "good", "cut", "flip", "garbage", "signed",
                                     "flags", "msgid"]))
        if kind == "cut":
            f = f[:draw(st.integers(1, len(f) - 1))]
        elif kind == "flip":
            b = bytearray(f)
            b[draw(st.integers(0, len(b) - 1))] ^= 1 << draw(st.integers(0, 7))
            f = bytes(b)
        elif kind == "garbage":
            f = draw(st.binary(min_size=1, max_size=40))
        elif kind == "signed" and f[0] == 0xFD:
            f = _signed(f)
        elif kind == "flags" and f[0] == 0xFD:
            f = f[:2] + bytes([draw(st.sampled_from([2, 4, 0x80]))]) + f[3:]
        elif kind == "msgid" and f[0] == 0xFD:
            f = f[:7] + bytes([0xFF, 0xFF, 0x7F]) + f[10:]
        parts.append(f)
    data = b"".join(parts)
    cuts = sorted(draw(st.lists(st.integers(0, len(data)), max_size=4)))
    return [data[a:b] for a, b in zip([0, *cuts], [*cuts, len(data)], strict=True)]


def _same(ref: StreamParser, got: StreamParser, fr, fg) -> None:
    assert fg == fr
    assert [type(f.payload) for f in fg] == [type(f.payload) for f in fr]
    assert dataclasses.astuple(got.counters) == dataclasses.astuple(ref.counters)
    assert got.buffered == ref.buffered


@settings(max_examples=400, deadline=None)
@given(chunks=_streams(), as_bytearray=st.booleans())
def test_compiled_scan_is_the_reference_scan(chunks, as_bytearray):
    ref, got = StreamParser(kernel="reference"), StreamParser(kernel="compiled")
    assert (ref.kernel, got.kernel) == ("reference", "compiled")
    for ch in chunks:
        data = bytearray(ch) if as_bytearray else ch
        _same(ref, got, ref.feed(data), got.feed(data))
    _same(ref, got, ref.flush(), got.flush())


def test_a_buffer_of_more_frames_than_one_call_takes():
    rng = np.random.default_rng(3)
    data = b"".join(_FRAMES[int(i)] for i in rng.integers(0, len(_FRAMES), 300))
    ref, got = StreamParser(kernel="reference"), StreamParser(kernel="compiled")
    fr, fg = ref.feed(data), got.feed(data)
    assert len(fr) > 150  # > _DESC_ROWS: several calls
    _same(ref, got, fr, fg)


def test_another_registry_and_the_switch():
    reg = dict(list(StreamParser().registry.items())[:5])  # a smaller dialect
    ref, got = StreamParser(reg, kernel="reference"), StreamParser(reg, kernel="compiled")
    assert got.kernel == "compiled"
    data = b"".join(_FRAMES) * 3
    _same(ref, got, ref.feed(data), got.feed(data))
    assert got.counters.unknown_msgid > 0
    with pytest.raises(ValueError, match="'auto', 'compiled' or 'reference'"):
        StreamParser(kernel="fast")
