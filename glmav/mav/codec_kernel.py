"""The stream parser's scan compiled with numba: the reference
:meth:`glmav.mav.codec.StreamParser._scan_reference` byte for byte, counter for counter.

:func:`scan` walks a buffer from a position as the reference does (MAVLink 2 and 1 headers,
incompat flags, unknown ids, length bounds, X.25 checksum with CRC_EXTRA, signatures skipped,
resynchronisation one magic byte on, garbage skipped to the next magic byte, an incomplete
candidate waited for or, ``final``, dropped) and writes each accepted frame as a row of ``desc``
(msgid, sysid, compid, seq, payload start, payload end) and the counters' increments into
``cnt`` (the order of :data:`COUNTERS`). It stops early when ``desc`` is full; the scan is a
function of the position only, so the caller goes on from where it stopped. The message table
is the parser's registry as a dense array (:func:`tables`). tests/twins/test_codec_kernel.py holds
the frames, the counters and the held-back bytes equal over drawn streams of good, corrupted,
truncated and foreign bytes.
"""

from __future__ import annotations

import numpy as np

from glmav import jit
from glmav.mav.crc import _TABLE

CRC_TABLE = np.array(_TABLE, dtype=np.uint16)


def tables(registry) -> np.ndarray:
    """The scan's message table of a codec registry (msgid -> MessageInfo): rows crc_extra
    (-1: not in the registry), min_len, max_len, one column per msgid up to the largest."""
    t = np.zeros((3, max(registry) + 1), dtype=np.int64)
    t[0] = -1
    for msgid, info in registry.items():
        t[:, msgid] = (info.crc_extra, info.min_len, info.max_len)
    return t


#: what ``cnt`` counts, in order (the ParserCounters fields)
COUNTERS = ("truncated", "bytes_discarded", "bad_flags", "unknown_msgid", "bad_length",
            "crc_errors", "signed_frames", "frames_ok", "bytes_ok")


def _scan(buf, start, n, final, table, desc, cnt):
    """The reference's scan of ``buf[start:n]`` (module doc): (stop position, frames in desc,
    bytes discarded: 0 when nothing was rejected, bytes in the frames)."""
    for i in range(9):
        cnt[i] = 0
    maxf = desc.shape[0]
    max_id = table.shape[1] - 1
    nf = 0
    pos = start
    while pos < n:
        if nf == maxf:
            break
        b0 = buf[pos]
        if b0 == 0xFD:
            if n - pos < 10:
                if final:
                    cnt[0] += 1
                    cnt[1] += 1
                    pos += 1
                    continue
                break
            plen = np.int64(buf[pos + 1])
            incompat = buf[pos + 2]
            seq, sysid, compid = buf[pos + 4], buf[pos + 5], buf[pos + 6]
            msgid = (np.int64(buf[pos + 7]) | (np.int64(buf[pos + 8]) << 8)
                     | (np.int64(buf[pos + 9]) << 16))
            if incompat & 0xFE:
                cnt[2] += 1
                cnt[1] += 1
                pos += 1
                continue
            if msgid > max_id or table[0, msgid] < 0:
                cnt[3] += 1
                cnt[1] += 1
                pos += 1
                continue
            if plen == 0 or plen > table[2, msgid]:
                cnt[4] += 1
                cnt[1] += 1
                pos += 1
                continue
            hlen = 10
            total = 12 + plen + (13 if incompat else 0)
        elif b0 == 0xFE:
            if n - pos < 6:
                if final:
                    cnt[0] += 1
                    cnt[1] += 1
                    pos += 1
                    continue
                break
            plen = np.int64(buf[pos + 1])
            msgid = np.int64(buf[pos + 5])
            if msgid > max_id or table[0, msgid] < 0:
                cnt[3] += 1
                cnt[1] += 1
                pos += 1
                continue
            if plen < table[1, msgid] or plen > table[2, msgid]:
                cnt[4] += 1
                cnt[1] += 1
                pos += 1
                continue
            hlen = 6
            total = 8 + plen
            incompat = 0
            seq, sysid, compid = buf[pos + 2], buf[pos + 3], buf[pos + 4]
        else:
            nxt = pos + 1
            while nxt < n and buf[nxt] != 0xFD and buf[nxt] != 0xFE:
                nxt += 1
            cnt[1] += nxt - pos
            pos = nxt
            continue
        if n - pos < total:
            if final:
                cnt[0] += 1
                cnt[1] += 1
                pos += 1
                continue
            break
        end = pos + hlen + plen
        crc = np.int64(0xFFFF)
        for i in range(pos + 1, end):
            crc = (crc >> 8) ^ CRC_TABLE[(crc ^ buf[i]) & 0xFF]
        crc = (crc >> 8) ^ CRC_TABLE[(crc ^ table[0, msgid]) & 0xFF]
        if crc != (np.int64(buf[end]) | (np.int64(buf[end + 1]) << 8)):
            cnt[5] += 1
            cnt[1] += 1
            pos += 1
            continue
        desc[nf, 0] = msgid
        desc[nf, 1] = sysid
        desc[nf, 2] = compid
        desc[nf, 3] = seq
        desc[nf, 4] = pos + hlen
        desc[nf, 5] = end
        nf += 1
        if incompat:
            cnt[6] += 1
        cnt[7] += 1
        cnt[8] += total
        pos += total
    return pos, nf, cnt[1], cnt[8]


scan = jit.njit(_scan)


def load() -> None:
    """Load :func:`scan` now (compile it, on a first run) for both buffer types the parser
    passes (bytes, bytearray)."""
    desc, cnt, table = np.zeros((1, 6), np.int64), np.zeros(9, np.int64), np.zeros((3, 1), np.int64)
    scan(b"\xfd", 0, 1, False, table, desc, cnt)
    scan(bytearray(b"\xfd"), 0, 1, False, table, desc, cnt)
