"""MAVLink's checksum CRC-16/MCRF4XX (X.25: poly 0x1021 reflected = 0x8408, init 0xFFFF, no xorout).

Computed at C speed with the standard library: a reflected CRC equals the bit-reversed result of
the non-reflected CRC with the same polynomial run over bit-reversed input bytes from a
bit-reversed initial value. ``binascii.crc_hqx`` is the non-reflected CRC-16 (poly 0x1021) and
``bytes.translate`` with a 256-entry table reverses the bits of every byte, so

    mcrf4xx(data, init) == rev16(crc_hqx(data.translate(REV8), rev16(init)))

The identity is checked at import time against the table-driven reference loop on the standard
check string ("123456789" -> 0x6F91) and a few other vectors; should it ever fail (an exotic
interpreter), :func:`crc16` falls back to the table loop, which is always correct but ~100x slower.

MAVLink frames checksum ``frame[1:header+payload]`` followed by the message's ``crc_extra`` byte;
:func:`mavlink_crc` does both.

The hot codec paths (glmav.mav.codec) stay in the bit-reversed ("hqx") domain for a whole frame:
they translate the frame bytes once, start :data:`hqx` from :func:`init_skipping` of the magic
byte (the state that becomes ``rev16(CRC_INIT)`` once the magic is run through it, so the
magic need not be sliced off), run the message's bit-reversed ``crc_extra`` byte
(:data:`EXTRA_REV`) after the payload, and compare with the wire checksum read through ``REV8``
(``rev16`` of the little-endian wire value is ``rev(lo) << 8 | rev(hi)``). The tests check this
route byte for byte against pymavlink.
"""

from __future__ import annotations

from binascii import crc_hqx

CRC_INIT = 0xFFFF
_POLY = 0x1021  # CRC-16/MCRF4XX's polynomial, not reflected (0x8408 reflected)

#: byte -> the byte with its 8 bits in reverse order
REV8 = bytes(int(f"{i:08b}"[::-1], 2) for i in range(256))


def _make_table() -> tuple[int, ...]:
    table = []
    for i in range(256):
        c = i
        for _ in range(8):
            c = (c >> 1) ^ 0x8408 if c & 1 else c >> 1
        table.append(c)
    return tuple(table)


_TABLE = _make_table()


def crc16_table(data: bytes, crc: int = CRC_INIT) -> int:
    """Reference CRC-16/MCRF4XX, table-driven byte loop (slow; the fallback and the test oracle)."""
    table = _TABLE
    for b in data:
        crc = (crc >> 8) ^ table[(crc ^ b) & 0xFF]
    return crc


def _rev16(v: int) -> int:
    return (REV8[v & 0xFF] << 8) | REV8[v >> 8]


def crc_hqx_table(data: bytes, crc: int) -> int:
    """The non-reflected CRC-16 (poly 0x1021, no xorout) that ``binascii.crc_hqx`` computes, as a
    bit loop (slow; the fallback of :data:`hqx` and a test oracle)."""
    for b in data:
        crc ^= b << 8
        for _ in range(8):
            crc = ((crc << 1) ^ _POLY) & 0xFFFF if crc & 0x8000 else (crc << 1) & 0xFFFF
    return crc


def _crc16_hqx(data: bytes, crc: int = CRC_INIT) -> int:
    """CRC-16/MCRF4XX through binascii.crc_hqx over bit-reversed bytes (see module doc)."""
    r = crc_hqx(data.translate(REV8), (REV8[crc & 0xFF] << 8) | REV8[crc >> 8])
    return (REV8[r & 0xFF] << 8) | REV8[r >> 8]


def _identity_holds() -> bool:
    vectors = (b"123456789", b"", b"\x00", b"\xff" * 7, bytes(range(256)), b"\xfd\x09\x00\x00")
    if _crc16_hqx(b"123456789") != 0x6F91:
        return False
    return all(
        _crc16_hqx(v, init) == crc16_table(v, init)
        for v in vectors
        for init in (CRC_INIT, 0x0000, 0x1234, 0xBEEF)
    )


#: True when the fast binascii path is in use (checked at import).
FAST_PATH = _identity_holds()

#: CRC-16/MCRF4XX of ``data`` continuing from ``crc`` (default 0xFFFF), as an int.
crc16 = _crc16_hqx if FAST_PATH else crc16_table

#: ``binascii.crc_hqx`` (C speed), or its pure-Python equal should the identity not hold.
hqx = crc_hqx if FAST_PATH else crc_hqx_table

#: crc_extra byte -> that byte bit-reversed, as a 1-byte ``bytes`` to feed :data:`hqx`.
EXTRA_REV = tuple(bytes((REV8[e],)) for e in range(256))


def init_skipping(byte: int, crc: int = CRC_INIT) -> int:
    """The hqx-domain state ``x`` with ``hqx(bytes((REV8[byte],)), x) == rev16(crc)``: started
    there, :data:`hqx` over bit-reversed bytes that begin with ``byte`` gives the state of the
    CRC of the bytes after it (one table step is a bijection of the state, solved here)."""
    y = _rev16(crc)
    b = REV8[byte]
    for i in range(256):  # one step: y = (x << 8 & 0xFFFF) ^ T[(x >> 8) ^ b], T[i] = hqx(i, 0)
        t = hqx(bytes((i,)), 0)
        if t & 0xFF == y & 0xFF:
            x = ((i ^ b) << 8) | ((y ^ t) >> 8)
            if hqx(bytes((b,)), x) == y:
                return x
    raise AssertionError("unreachable: the CRC table step is a bijection")


def mavlink_crc(data: bytes, crc_extra: int) -> int:
    """MAVLink frame checksum: CRC-16/MCRF4XX of ``data`` (frame bytes after the magic, up to the
    end of the payload) followed by the message's ``crc_extra`` byte."""
    crc = crc16(data)
    return (crc >> 8) ^ _TABLE[(crc ^ crc_extra) & 0xFF]


def crc_accumulate_byte(crc: int, byte: int) -> int:
    """One table step: the CRC after one more byte (used for the crc_extra byte)."""
    return (crc >> 8) ^ _TABLE[(crc ^ byte) & 0xFF]
