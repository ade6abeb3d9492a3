"""codec.StreamParser against the parser it replaced (issue 16), kept here as the reference:
the same frames (payloads as bytes), the same counters and the same bytes held back, after every
feed and after the flush, over streams of valid MAVLink 1 / 2 (signed too) frames mixed with
garbage, corrupted bytes and cuts at random places."""

from __future__ import annotations

import dataclasses

from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as c

from glmav.mav import codec
from glmav.mav.crc import BYTE, crc16

MAGIC_V2, MAGIC_V1, IFLAG_SIGNED = codec.MAGIC_V2, codec.MAGIC_V1, codec.IFLAG_SIGNED
HEADER_LEN_V2, HEADER_LEN_V1, SIGNATURE_LEN = (codec.HEADER_LEN_V2, codec.HEADER_LEN_V1,
                                               codec.SIGNATURE_LEN)
_new = tuple.__new__


class ReferenceParser(codec.StreamParser):
    """StreamParser with the scan as it was written before issue 16's second round."""

    def _scan(self, buf, final):
        n = len(buf)
        c = self.counters
        reg = self.registry
        out = []
        frames_ok = bytes_ok = 0
        pos = 0
        while pos < n:
            b0 = buf[pos]
            if b0 != MAGIC_V2 and b0 != MAGIC_V1:
                m = codec._MAGIC_RE.search(buf, pos)
                nxt = n if m is None else m.start()
                c.bytes_discarded += nxt - pos
                pos = nxt
                continue
            avail = n - pos
            if b0 == MAGIC_V2:
                if avail < HEADER_LEN_V2:
                    if final:
                        c.truncated += 1
                        c.bytes_discarded += 1
                        pos += 1
                        continue
                    break
                _, plen, incompat, _, seq, sysid, compid, lo, hi = codec._HDR_V2.unpack_from(
                    buf, pos)
                if incompat & ~IFLAG_SIGNED:
                    c.bad_flags += 1
                    c.bytes_discarded += 1
                    pos += 1
                    continue
                msgid = lo | (hi << 16)
                info = reg.get(msgid)
                if info is None:
                    c.unknown_msgid += 1
                    c.bytes_discarded += 1
                    pos += 1
                    continue
                if plen == 0 or plen > info.max_len:
                    c.bad_length += 1
                    c.bytes_discarded += 1
                    pos += 1
                    continue
                hlen = HEADER_LEN_V2
                total = HEADER_LEN_V2 + 2 + plen + (SIGNATURE_LEN if incompat else 0)
            else:
                if avail < HEADER_LEN_V1:
                    if final:
                        c.truncated += 1
                        c.bytes_discarded += 1
                        pos += 1
                        continue
                    break
                plen = buf[pos + 1]
                msgid = buf[pos + 5]
                info = reg.get(msgid)
                if info is None:
                    c.unknown_msgid += 1
                    c.bytes_discarded += 1
                    pos += 1
                    continue
                if plen < info.min_len or plen > info.max_len:
                    c.bad_length += 1
                    c.bytes_discarded += 1
                    pos += 1
                    continue
                hlen = HEADER_LEN_V1
                total = HEADER_LEN_V1 + 2 + plen
                incompat = 0
                seq, sysid, compid = buf[pos + 2], buf[pos + 3], buf[pos + 4]
            if avail < total:
                if final:
                    c.truncated += 1
                    c.bytes_discarded += 1
                    pos += 1
                    continue
                break
            end = pos + hlen + plen
            if crc16(BYTE[info.crc_extra], crc16(buf[pos + 1:end])) != \
                    (buf[end] | (buf[end + 1] << 8)):
                c.crc_errors += 1
                c.bytes_discarded += 1
                pos += 1
                continue
            out.append(_new(codec.Frame, (msgid, sysid, compid, seq,
                                          bytes(buf[pos + hlen:end]))))
            if incompat:
                c.signed_frames += 1
            frames_ok += 1
            bytes_ok += total
            pos += total
        c.frames_ok += frames_ok
        c.bytes_ok += bytes_ok
        if pos >= n:
            if self._buf:
                self._buf = bytearray()
        elif buf is self._buf:
            if pos:
                del buf[:pos]
        else:
            self._buf = bytearray(buf[pos:])
        return out


MESSAGES = [
    c.MAVLink_heartbeat_message(2, 12, 129, 7, 4, 3),
    c.MAVLink_attitude_message(1234, 0.1, -0.2, 3.0, 0.01, 0.02, -0.03),
    c.MAVLink_hil_sensor_message(10**9, 0.1, 0.2, -9.8, 0.01, 0.02, 0.03, 0.2, 0.0, 0.4,
                                 1013.25, 0.0, 100.0, 15.0, 0x1FFF, 0),
    c.MAVLink_hil_actuator_controls_message(7, [0.5] * 4 + [0.0] * 12, 129, 1),
    c.MAVLink_hil_state_quaternion_message(5, [1.0, 0.0, 0.0, 0.0], 0.1, 0.2, 0.3, 1, 2, 3,
                                           4, 5, 6, 7, 8, 9, 10, 11),
    c.MAVLink_command_long_message(1, 1, 400, 0, 1.0, 0, 0, 0, 0, 0, 0),
]


def _frame(i: int, seq: int, v1: bool, signed: bool) -> bytes:
    mav = c.MAVLink(None, srcSystem=1, srcComponent=1)
    mav.seq = seq
    if signed and not v1:
        mav.signing.secret_key = bytes(range(32))
        mav.signing.link_id = 1
        mav.signing.timestamp = 1
        mav.signing.sign_outgoing = True
    return MESSAGES[i].pack(mav, force_mavlink1=v1)


piece = st.one_of(
    st.builds(_frame, st.integers(0, len(MESSAGES) - 1), st.integers(0, 255), st.booleans(),
              st.booleans()),
    st.binary(max_size=12),  # garbage
    st.sampled_from([b"\xfd", b"\xfe", b"\xfd\x10\x02", b"\xfe\xff"]),  # false starts
)


@st.composite
def streams(draw):
    data = bytearray(b"".join(draw(st.lists(piece, min_size=1, max_size=10))))
    for _ in range(draw(st.integers(0, 3))):  # corrupted bytes
        if data:
            data[draw(st.integers(0, len(data) - 1))] = draw(st.integers(0, 255))
    cuts = sorted(draw(st.lists(st.integers(0, len(data)), max_size=4)))
    return bytes(data), cuts


@settings(max_examples=1500, deadline=None)
@given(streams(), st.booleans())
def test_stream_parser_is_the_reference(stream, as_bytearray):
    data, cuts = stream
    new, ref = codec.StreamParser(), ReferenceParser()
    bounds = [0, *cuts, len(data)]
    for a, b in zip(bounds, bounds[1:], strict=False):
        chunk = bytearray(data[a:b]) if as_bytearray else data[a:b]
        got, want = new.feed(chunk), ref.feed(chunk)
        assert got == want
        assert [type(f.payload) for f in got] == [bytes] * len(want)
        assert dataclasses.asdict(new.counters) == dataclasses.asdict(ref.counters)
        assert bytes(new._buf) == bytes(ref._buf)
    assert new.flush() == ref.flush()
    assert dataclasses.asdict(new.counters) == dataclasses.asdict(ref.counters)
    assert new.buffered == ref.buffered == 0


def test_a_registry_without_a_message_rejects_it_like_the_reference():
    reg = {k: v for k, v in codec.REGISTRY.items() if k != 0}
    data = _frame(0, 1, False, False) + _frame(1, 2, False, False) + _frame(0, 3, True, False)
    new, ref = codec.StreamParser(registry=reg), ReferenceParser(registry=reg)
    assert new.feed(data) == ref.feed(data) == [codec.decode_frame(_frame(1, 2, False, False))]
    assert new.counters == ref.counters and new.counters.unknown_msgid == 2
    new.registry = codec.REGISTRY  # the scan follows a new registry
    assert len(new.feed(data)) == 3
