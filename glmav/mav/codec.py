"""Lean MAVLink framing for the hot sim-link: frame encode/decode, a fault-counting stream parser.

Wire formats (https://mavlink.io/en/guide/serialization.html):

* MAVLink 2: ``0xFD len incompat compat seq sysid compid msgid(3, LE) payload[len] crc(2, LE)
  [signature(13) if incompat & 0x01]``; trailing zero bytes of the payload are truncated on
  sending (at least one byte is kept) and zero-extended on receiving.
* MAVLink 1: ``0xFE len seq sysid compid msgid payload[len] crc(2, LE)``.

The checksum is CRC-16/MCRF4XX over everything after the magic byte up to the end of the payload,
followed by the message's ``crc_extra`` byte (:mod:`glmav.mav.crc`). ``crc_extra`` and the payload
lengths come from pymavlink's ``common`` dialect at import time (:data:`REGISTRY`); nothing is
hard-coded. The minimum (MAVLink 1 / base) length of a message is found by recomputing its
``crc_extra`` over a growing prefix of its wire-ordered fields (``crc_extra`` covers the base
fields only, not the MAVLink 2 extensions).

:class:`StreamParser` never raises on any input. Accounting (checked by the tests):
``counters.bytes_received == counters.bytes_ok + counters.bytes_discarded + parser.buffered``.
Rejections resynchronise by discarding only the magic byte of the rejected candidate and
scanning on, so a valid frame that follows garbage, a corrupted frame or a frame cut short is
always recovered. Signed frames (incompat flag 0x01) are accepted with their 13-byte signature
skipped, not verified (no key on the sim-link).

Limitation (inherent to streaming): when a candidate header announces more bytes than have
arrived, the parser waits for them; frames inside that window come out once the bytes arrive
(or on :meth:`StreamParser.flush` at the end of a stream). A frame cut short in mid-stream is
therefore counted as a ``crc_errors`` (its checksum is read from the next frame's bytes) and as
``truncated`` only when the stream ends inside it.
"""

from __future__ import annotations

import operator
import re
import struct
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from pymavlink.dialects.v20 import common as _dialect

from glmav import jit
from glmav.mav.crc import BYTE, crc16, crc16_table

MAGIC_V2 = 0xFD
MAGIC_V1 = 0xFE
IFLAG_SIGNED = 0x01
SIGNATURE_LEN = 13
HEADER_LEN_V2 = 10
HEADER_LEN_V1 = 6

_HDR_V2 = struct.Struct("<BBBBBBBHB")
_CRC = struct.Struct("<H")
_MAGIC_RE = re.compile(b"[\xfd\xfe]")
_new = tuple.__new__


class Frame(NamedTuple):
    """One checked MAVLink frame. ``payload`` is the wire payload (possibly truncated)."""

    msgid: int
    sysid: int
    compid: int
    seq: int
    payload: bytes


class MessageInfo(NamedTuple):
    """What the codec knows of a message id."""

    name: str
    crc_extra: int
    min_len: int  # base fields only (the MAVLink 1 length)
    max_len: int  # with the MAVLink 2 extension fields


_TYPE_SIZES = {
    "char": 1, "int8_t": 1, "uint8_t": 1, "int16_t": 2, "uint16_t": 2, "int32_t": 4,
    "uint32_t": 4, "float": 4, "int64_t": 8, "uint64_t": 8, "double": 8,
    "uint8_t_mavlink_version": 1,
}


def _base_length(cls) -> int:
    """Payload length of the base (non-extension) fields of pymavlink message class ``cls``.

    mavgen's crc_extra is the folded CRC of ``"NAME "`` and, per base field in wire order,
    ``"type name "`` (+ the array length byte). The base is the shortest prefix of the
    wire-ordered fields that holds the same fields as the declaration-ordered prefix (extensions
    keep their declaration order at the end of both) and reproduces ``cls.crc_extra``. Falls back
    to the full length if none does (the tests check every message against the dialect's XML).
    """
    types_by_name = dict(zip(cls.fieldnames, cls.fieldtypes, strict=True))
    arrays_by_name = dict(zip(cls.ordered_fieldnames, cls.array_lengths, strict=True))  # wire order
    crc = crc16_table(cls.msgname.encode() + b" ")
    size = 0
    base = cls.unpacker.size
    for k, name in enumerate(cls.ordered_fieldnames, start=1):
        tp = types_by_name[name]
        if tp == "uint8_t_mavlink_version":
            tp = "uint8_t"
        alen = arrays_by_name[name]
        crc = crc16_table(f"{tp} {name} ".encode(), crc)
        if alen:
            crc = crc16_table(bytes((alen,)), crc)
        size += _TYPE_SIZES[tp] * max(alen, 1)
        same_fields = set(cls.ordered_fieldnames[:k]) == set(cls.fieldnames[:k])
        if same_fields and ((crc & 0xFF) ^ (crc >> 8)) == cls.crc_extra:
            base = size
    return base


def _build_registry() -> dict[int, MessageInfo]:
    reg = {}
    for msgid, cls in _dialect.mavlink_map.items():
        reg[msgid] = MessageInfo(cls.msgname, cls.crc_extra, _base_length(cls), cls.unpacker.size)
    return reg


#: msgid -> MessageInfo for every message of pymavlink's common dialect.
REGISTRY: dict[int, MessageInfo] = _build_registry()


def msgid_of(name: str) -> int:
    """Message id of a message name ("HIL_SENSOR" -> 107), from the dialect."""
    return getattr(_dialect, "MAVLINK_MSG_ID_" + name)


# --- errors of the one-shot decoder -------------------------------------------------------------


class FrameError(ValueError):
    """A buffer is not one valid frame; ``counter`` names the StreamParser counter it maps to."""

    counter = "bytes_discarded"


class BadMagicError(FrameError):
    counter = "bytes_discarded"


class BadFlagsError(FrameError):
    counter = "bad_flags"


class UnknownMsgIdError(FrameError):
    counter = "unknown_msgid"


class BadLengthError(FrameError):
    counter = "bad_length"


class TruncatedError(FrameError):
    counter = "truncated"


class CrcError(FrameError):
    counter = "crc_errors"


# --- encode -------------------------------------------------------------------------------------


def encode_frame(
    msgid: int, payload: bytes, seq: int = 0, sysid: int = 1, compid: int = 1
) -> bytes:
    """A complete MAVLink 2 frame (unsigned, flags 0) of ``payload`` (the full, untruncated wire
    payload); trailing zeros are truncated as MAVLink 2 requires, keeping at least one byte.
    ``seq`` wraps modulo 256. Raises KeyError for a msgid not in :data:`REGISTRY`."""
    crc_extra = REGISTRY[msgid].crc_extra
    p = payload.rstrip(b"\x00") or payload[:1]
    body = _HDR_V2.pack(
        MAGIC_V2, len(p), 0, 0, seq & 0xFF, sysid, compid, msgid & 0xFFFF, msgid >> 16
    ) + p
    return body + _CRC.pack(crc16(BYTE[crc_extra], crc16(body[1:])))


class FrameEncoder:
    """Encoder for one message id with the crc_extra and header prefix bound once (hot path)."""

    __slots__ = ("msgid", "_extra", "_lo", "_hi")

    def __init__(self, msgid: int):
        self.msgid = msgid
        self._extra = BYTE[REGISTRY[msgid].crc_extra]
        self._lo = msgid & 0xFFFF
        self._hi = msgid >> 16

    def __call__(self, payload: bytes, seq: int, sysid: int, compid: int) -> bytes:
        """Same bytes as :func:`encode_frame` for this msgid."""
        p = payload.rstrip(b"\x00") or payload[:1]
        body = _HDR_V2.pack(MAGIC_V2, len(p), 0, 0, seq & 0xFF, sysid, compid, self._lo, self._hi)
        body += p
        return body + _CRC.pack(crc16(self._extra, crc16(body[1:])))


class MessagePacker:
    """Frames of pymavlink message objects: ``packer(msg, seq, sysid, compid)`` is byte for byte
    ``msg.pack(mav)`` of an unsigned MAVLink 2 ``mav`` with that ``seq``, ``srcSystem`` and
    ``srcComponent`` (the tests compare them over every message of the dialect), without
    pymavlink's per-frame header object and CRC class, and without its side effects on ``msg``
    (``get_msgbuf`` stays unset). Per message class, the field getter (wire order, char arrays
    by their raw bytes as pymavlink packs them) and the :class:`FrameEncoder` are built at its
    first message. Signed links need pymavlink's own ``pack``."""

    def __init__(self) -> None:
        self._by_class: dict[type, tuple] = {}

    def __call__(self, msg, seq: int, sysid: int, compid: int) -> bytes:
        entry = self._by_class.get(type(msg))
        if entry is None:
            entry = self._by_class[type(msg)] = self._build(msg)
        get, arrays, pack, encode = entry
        vals = get(msg)
        if arrays is not None:  # numeric arrays flattened, element by element as pymavlink does
            flat: list = []
            for v, n in zip(vals, arrays, strict=True):
                if n:
                    flat.extend([v[i] for i in range(n)])
                else:
                    flat.append(v)
            vals = flat
        elif type(vals) is not tuple:  # attrgetter of one field
            vals = (vals,)
        return encode(pack(*vals), seq, sysid, compid)

    @staticmethod
    def _build(msg) -> tuple:
        cls = type(msg)
        types = dict(zip(cls.fieldnames, cls.fieldtypes, strict=True))
        names, arrays = [], []
        for name, n in zip(cls.ordered_fieldnames, cls.array_lengths, strict=True):
            if types[name] == "char":  # one "Ns" (or "c") struct field: the raw bytes
                raw = f"_{name}_raw"
                names.append(raw if hasattr(msg, raw) else name)
                arrays.append(0)
            else:
                names.append(name)
                arrays.append(n)
        return (operator.attrgetter(*names), tuple(arrays) if any(arrays) else None,
                cls.unpacker.pack, FrameEncoder(cls.id))


# --- one-shot decode ----------------------------------------------------------------------------


def decode_frame(buf: bytes, registry: dict[int, MessageInfo] | None = None) -> Frame:
    """Decode exactly one MAVLink 1 or 2 frame filling ``buf``; raises a :class:`FrameError`."""
    reg = REGISTRY if registry is None else registry
    if len(buf) < 1 or buf[0] not in (MAGIC_V1, MAGIC_V2):
        raise BadMagicError("no MAVLink magic byte at offset 0")
    v2 = buf[0] == MAGIC_V2
    hlen = HEADER_LEN_V2 if v2 else HEADER_LEN_V1
    if len(buf) < hlen:
        raise TruncatedError(f"{len(buf)} bytes, a header needs {hlen}")
    plen = buf[1]
    if v2:
        incompat = buf[2]
        if incompat & ~IFLAG_SIGNED:
            raise BadFlagsError(f"unknown incompat flags 0x{incompat:02x}")
        seq, sysid, compid = buf[4], buf[5], buf[6]
        msgid = buf[7] | (buf[8] << 8) | (buf[9] << 16)
        total = hlen + plen + 2 + (SIGNATURE_LEN if incompat else 0)
    else:
        seq, sysid, compid, msgid = buf[2], buf[3], buf[4], buf[5]
        total = hlen + plen + 2
    info = reg.get(msgid)
    if info is None:
        raise UnknownMsgIdError(f"msgid {msgid} not in the registry")
    if not _length_ok(v2, plen, info):
        raise BadLengthError(f"{info.name}: payload length {plen} out of range")
    if len(buf) < total:
        raise TruncatedError(f"{info.name}: {len(buf)} bytes of {total}")
    if len(buf) > total:
        raise BadLengthError(f"{info.name}: {len(buf) - total} trailing bytes after the frame")
    end = hlen + plen
    if crc16(BYTE[info.crc_extra], crc16(bytes(buf[1:end]))) != (buf[end] | (buf[end + 1] << 8)):
        raise CrcError(f"{info.name}: checksum mismatch")
    return Frame(msgid, sysid, compid, seq, bytes(buf[hlen:end]))


def _length_ok(v2: bool, plen: int, info: MessageInfo) -> bool:
    if v2:
        return 1 <= plen <= info.max_len
    return info.min_len <= plen <= info.max_len


# --- stream parser ------------------------------------------------------------------------------


@dataclass
class ParserCounters:
    """What a StreamParser saw. Rejection counters count candidate frames, not bytes."""

    bytes_received: int = 0
    bytes_ok: int = 0  # bytes inside accepted frames
    bytes_discarded: int = 0  # garbage and the magic bytes of rejected candidates
    frames_ok: int = 0
    crc_errors: int = 0
    bad_length: int = 0  # length byte out of range for the message id
    truncated: int = 0  # incomplete candidate dropped by flush() at the end of a stream
    unknown_msgid: int = 0
    bad_flags: int = 0  # MAVLink 2 incompat flags other than 0x01 (signed)
    signed_frames: int = 0  # accepted frames that carried a (skipped) signature

    @property
    def dropped(self) -> int:
        """All rejected candidates."""
        return (
            self.crc_errors + self.bad_length + self.truncated + self.unknown_msgid
            + self.bad_flags
        )


def _scan_table(registry: dict[int, MessageInfo]) -> dict[int, tuple[bytes, int, int]]:
    return {k: (BYTE[v.crc_extra], v.min_len, v.max_len) for k, v in registry.items()}


_SCAN_TABLE = _scan_table(REGISTRY)
# the MAVLink 2 header without its magic and compat bytes: len, incompat, seq, sysid, compid,
# msgid (16 + 8 bits)
_HDR_V2_FIELDS = struct.Struct("<xBBxBBBHB")


_DESC_ROWS = 64  # frames per compiled scan call (a longer buffer takes more calls)
_kernel_tables = _codec_kernel = None


def _kernel_module():
    """glmav.mav.codec_kernel, imported at the first compiled use (numba is imported only
    where one is built), with the default registry's table."""
    global _kernel_tables, _codec_kernel
    if _codec_kernel is None:
        from glmav.mav import codec_kernel

        _kernel_tables = codec_kernel.tables(REGISTRY)
        _codec_kernel = codec_kernel
    return _codec_kernel


class StreamParser:
    """Incremental MAVLink 1/2 parser: ``feed(data) -> list[Frame]``; never raises.

    ``kernel="auto" | "compiled" | "reference"`` (``glmav.jit.choose``): the scan is
    :mod:`glmav.mav.codec_kernel`'s compiled twin of :meth:`_scan` (the same frames and
    counters, any registry), or :meth:`_scan_reference` itself; ``auto`` is the reference (for
    the few frames of a step the compiled call costs more than the scan it saves), and
    :meth:`feed_rows` the compiled scan fused with a decoder."""

    def __init__(self, registry: dict[int, MessageInfo] | None = None, *, kernel: str = "auto"):
        self._kernel_asked = kernel
        self.registry = REGISTRY if registry is None else registry
        self.counters = ParserCounters()
        self._buf = bytearray()

    @property
    def registry(self) -> dict[int, MessageInfo]:
        """The messages this parser accepts (default :data:`REGISTRY`)."""
        return self._registry

    @registry.setter
    def registry(self, registry: dict[int, MessageInfo]) -> None:
        self._registry = registry
        # what the scan reads of it: msgid -> (crc_extra as a byte, min_len, max_len)
        self._table = _SCAN_TABLE if registry is REGISTRY else _scan_table(registry)
        jit.choose(self._kernel_asked)  # a word of the switch, or its ValueError
        # 'auto' is the reference: for the few frames of a lockstep step numba's dispatch of a
        # bytes argument costs more than the scan (measured); feed_rows fuses it with a decoder
        self.kernel = "compiled" if self._kernel_asked == "compiled" else "reference"
        self.__dict__.pop("_scan", None)  # the class's: _scan_reference
        self._tables = None
        if self.kernel == "compiled":
            self._load_tables()
            _codec_kernel.load()  # loads or compiles now, not at the first feed
            self._scan = self._scan_compiled

    def _load_tables(self) -> None:
        """The compiled scan's table of the registry (feed_rows: no compile of the parser's own
        scan, the receive kernel has it inside)."""
        _kernel_module()
        reg = self._registry
        self._tables = _kernel_tables if reg is REGISTRY else _codec_kernel.tables(reg)
        self._desc = np.zeros((_DESC_ROWS, 6), np.int64)
        self._cnt = np.zeros(9, np.int64)

    @property
    def buffered(self) -> int:
        """Bytes held back waiting for the rest of a candidate frame."""
        return len(self._buf)

    def feed(self, data: bytes) -> list[Frame]:
        """Append ``data`` (any bytes-like object) and return every complete valid frame, in
        stream order."""
        self.counters.bytes_received += len(data)
        if self._buf:
            self._buf += data
            return self._scan(self._buf, final=False)
        # nothing held back: scan the caller's bytes without copying them into the buffer
        return self._scan(data if type(data) is bytes else bytes(data), final=False)

    def flush(self) -> list[Frame]:
        """End of stream: drop incomplete candidates (``truncated``) and return the valid frames
        found behind them. The parser is empty afterwards and can be fed again."""
        return self._scan(self._buf, final=True)

    def feed_rows(self, data: bytes, receive, *args) -> list[list[int]] | None:
        """``feed(data)`` through a compiled scan-and-decode ``receive(buf, n, table, desc, cnt,
        *args)`` (``glmav.mav.hil_kernel.receive``: ``codec_kernel.scan`` then its decoding of
        each frame into ``args``): the same counters and held-back bytes, the frames as rows
        ``[msgid, sysid, compid, seq, payload start, payload end]`` into ``data`` instead of
        Frame tuples. None, with nothing done, where it does not apply (bytes held back from the
        last feed, ``data`` not ``bytes``, more frames than one call takes): the caller feeds."""
        if self._buf or type(data) is not bytes:
            return None
        if self._tables is None:
            self._load_tables()
        n = len(data)
        desc, cnt = self._desc, self._cnt
        pos, nf, discarded, nbytes = receive(data, n, self._tables, desc, cnt, *args)
        if nf == _DESC_ROWS and pos < n:
            return None  # the counters are not applied yet: feed() starts over
        c = self.counters
        c.bytes_received += n
        c.frames_ok += nf
        c.bytes_ok += nbytes
        if discarded or cnt[6]:
            self._add_counts()
        if pos < n:
            self._buf = bytearray(data[pos:])
        return desc[:nf].tolist() if nf else []

    def _add_counts(self) -> None:
        """The rejection counters of the last compiled scan (``codec_kernel.COUNTERS``)."""
        c, d = self.counters, self._cnt.tolist()
        c.truncated += d[0]
        c.bytes_discarded += d[1]
        c.bad_flags += d[2]
        c.unknown_msgid += d[3]
        c.bad_length += d[4]
        c.crc_errors += d[5]
        c.signed_frames += d[6]

    def _scan_compiled(self, buf: bytes | bytearray, final: bool) -> list[Frame]:
        """:meth:`_scan_reference` through ``codec_kernel.scan``: the same frames, counters and
        held-back bytes."""
        n = len(buf)
        desc, cnt = self._desc, self._cnt
        copy = type(buf) is not bytes
        out: list[Frame] = []
        pos = 0
        c = self.counters
        while True:
            pos, nf, discarded, nbytes = _codec_kernel.scan(buf, pos, n, final, self._tables,
                                                            desc, cnt)
            if nf:
                for msgid, sysid, compid, seq, a, b in desc[:nf].tolist():
                    out.append(_new(Frame, (msgid, sysid, compid, seq,
                                            bytes(buf[a:b]) if copy else buf[a:b])))
                c.frames_ok += nf
                c.bytes_ok += nbytes
            if discarded or cnt[6]:  # a rejection or a signed frame (rare)
                self._add_counts()
            if nf < _DESC_ROWS or pos >= n:
                break
        if pos >= n:
            if self._buf:
                self._buf = bytearray()
        elif buf is self._buf:
            if pos:
                del buf[:pos]
        else:
            self._buf = bytearray(buf[pos:])
        return out

    def _scan_reference(self, buf: bytes | bytearray, final: bool) -> list[Frame]:
        # the constants of the module written out (0xFD MAGIC_V2, 0xFE MAGIC_V1, 0xFE the
        # incompat bits other than IFLAG_SIGNED, 10 / 6 the header lengths, 13 the signature)
        n = len(buf)
        c = self.counters
        table = self._table
        copy = type(buf) is not bytes  # payloads are bytes, not slices of the bytearray
        out: list[Frame] = []
        frames_ok = bytes_ok = 0  # added to the counters at the end
        pos = 0
        while pos < n:
            b0 = buf[pos]
            if b0 == 0xFD:
                if n - pos < 10:
                    if final:
                        c.truncated += 1
                        c.bytes_discarded += 1
                        pos += 1
                        continue
                    break
                plen, incompat, seq, sysid, compid, lo, hi = _HDR_V2_FIELDS.unpack_from(buf, pos)
                if incompat & 0xFE:
                    c.bad_flags += 1
                    c.bytes_discarded += 1
                    pos += 1
                    continue
                msgid = lo | (hi << 16)
                info = table.get(msgid)
                if info is None:
                    c.unknown_msgid += 1
                    c.bytes_discarded += 1
                    pos += 1
                    continue
                if plen == 0 or plen > info[2]:
                    c.bad_length += 1
                    c.bytes_discarded += 1
                    pos += 1
                    continue
                hlen = 10
                total = 12 + plen + (13 if incompat else 0)
            elif b0 == 0xFE:
                if n - pos < 6:
                    if final:
                        c.truncated += 1
                        c.bytes_discarded += 1
                        pos += 1
                        continue
                    break
                plen = buf[pos + 1]
                msgid = buf[pos + 5]
                info = table.get(msgid)
                if info is None:
                    c.unknown_msgid += 1
                    c.bytes_discarded += 1
                    pos += 1
                    continue
                if plen < info[1] or plen > info[2]:
                    c.bad_length += 1
                    c.bytes_discarded += 1
                    pos += 1
                    continue
                hlen = 6
                total = 8 + plen
                incompat = 0
                seq, sysid, compid = buf[pos + 2], buf[pos + 3], buf[pos + 4]
            else:
                m = _MAGIC_RE.search(buf, pos)
                nxt = n if m is None else m.start()
                c.bytes_discarded += nxt - pos
                pos = nxt
                continue
            if n - pos < total:
                if final:
                    c.truncated += 1
                    c.bytes_discarded += 1
                    pos += 1
                    continue
                break
            end = pos + hlen + plen
            if crc16(info[0], crc16(buf[pos + 1:end])) != (buf[end] | (buf[end + 1] << 8)):
                c.crc_errors += 1
                c.bytes_discarded += 1
                pos += 1
                continue
            payload = buf[pos + hlen:end]
            out.append(_new(Frame, (msgid, sysid, compid, seq,
                                    bytes(payload) if copy else payload)))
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

    _scan = _scan_reference  # a compiled parser sets its own (__init__)
