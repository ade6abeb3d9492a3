"""MAVLink's checksum CRC-16/MCRF4XX (X.25: poly 0x1021 reflected = 0x8408, init 0xFFFF, no xorout).

:func:`crc16` runs at C speed, from the first of these that is importable and checked at import
time against the table-driven reference loop on the standard check string ("123456789" ->
0x6F91) and a few other vectors:

1. ``fastcrc.crc16.mcrf4xx`` (a dependency of pymavlink; the fastest, ~0.13 us for 70 bytes);
2. the standard library: a reflected CRC equals the bit-reversed result of the non-reflected
   CRC with the same polynomial run over bit-reversed input bytes from a bit-reversed initial
   value. ``binascii.crc_hqx`` is the non-reflected CRC-16 (poly 0x1021) and
   ``bytes.translate`` with a 256-entry table reverses the bits of every byte, so

       mcrf4xx(data, init) == rev16(crc_hqx(data.translate(REV8), rev16(init)))

3. the table loop, always correct but ~100x slower.

MAVLink frames checksum ``frame[1:header+payload]`` followed by the message's ``crc_extra`` byte;
:func:`mavlink_crc` does both (the codec's hot paths spell it ``crc16(BYTE[crc_extra],
crc16(data))``: one call per part, no concatenation).
"""

from __future__ import annotations

from binascii import crc_hqx

try:
    from fastcrc.crc16 import mcrf4xx as _fastcrc
except ImportError:  # pragma: no cover - pymavlink depends on fastcrc
    _fastcrc = None

CRC_INIT = 0xFFFF

#: byte -> the byte with its 8 bits in reverse order
REV8 = bytes(int(f"{i:08b}"[::-1], 2) for i in range(256))

#: int -> that byte as a 1-byte ``bytes`` (the crc_extra byte to feed crc16)
BYTE = tuple(bytes((i,)) for i in range(256))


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


def _crc16_hqx(data: bytes, crc: int = CRC_INIT) -> int:
    """CRC-16/MCRF4XX through binascii.crc_hqx over bit-reversed bytes (see module doc)."""
    r = crc_hqx(data.translate(REV8), (REV8[crc & 0xFF] << 8) | REV8[crc >> 8])
    return (REV8[r & 0xFF] << 8) | REV8[r >> 8]


def _agrees(fn) -> bool:
    """``fn`` is CRC-16/MCRF4XX: the check value, and the table loop on a few vectors."""
    vectors = (b"123456789", b"", b"\x00", b"\xff" * 7, bytes(range(256)), b"\xfd\x09\x00\x00")
    try:
        if fn(b"123456789") != 0x6F91:
            return False
        return all(fn(v, init) == crc16_table(v, init)
                   for v in vectors for init in (CRC_INIT, 0x0000, 0x1234, 0xBEEF))
    except (TypeError, ValueError):  # an incompatible fastcrc signature
        return False


#: True when the binascii identity of the module doc holds (checked at import).
FAST_PATH = _agrees(_crc16_hqx)

#: True when fastcrc is installed and computes this CRC (checked at import).
FASTCRC = _fastcrc is not None and _agrees(_fastcrc)

#: CRC-16/MCRF4XX of ``data`` (any bytes-like object) continuing from ``crc`` (default 0xFFFF).
crc16 = _fastcrc if FASTCRC else (_crc16_hqx if FAST_PATH else crc16_table)


def mavlink_crc(data: bytes, crc_extra: int) -> int:
    """MAVLink frame checksum: CRC-16/MCRF4XX of ``data`` (frame bytes after the magic, up to the
    end of the payload) followed by the message's ``crc_extra`` byte."""
    return crc16(BYTE[crc_extra], crc16(data))
