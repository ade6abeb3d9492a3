"""MAVLink telemetry logs in the standard ``.tlog`` format, written live and read robustly.

Format (what QGroundControl, MAVProxy, pymavlink's ``mavutil`` and ``mavlogdump.py`` use): a plain
concatenation of records, each an 8-byte **big-endian uint64 of microseconds since the Unix
epoch** followed by one raw MAVLink frame (v1 ``0xFE`` or v2 ``0xFD``, signed v2 frames included).
Nothing else: no file header, no index. Several vehicles share one log simply as frames with
different system ids.

Writing (:class:`TlogWriter`): every record is handed to the operating system with one unbuffered
``write`` call, so killing the logging process loses nothing already received (a power cut can
still lose what the OS had not written back; ``fsync`` per message would cost ~1 ms). Rotation by
size and/or age produces *segments* named ``path``, ``path.1``, ``path.2``, ... in chronological
order (files are never renamed, so a reader tailing a segment is never surprised); a new segment
starts before a record that would make the current one exceed ``rotate_bytes``, or when the record
is ``rotate_s`` or more after the segment's first record. :func:`tlog_segments` lists them.

Splitting a live byte stream into frames (:func:`split_frames`, :class:`FrameSplitter`) uses the
length byte of the MAVLink header only -- no CRC, no decoding -- which is what a logger needs:
record what arrived, cheaply; validating is the reader's job.

Reading (:func:`read_tlog`) validates every record (magic, complete length, CRC with the
message's CRC_EXTRA from pymavlink's ``ardupilotmega`` dialect, a superset of ``common``) and,
on anything invalid -- a truncated tail, flipped bits, inserted garbage -- advances one byte at a
time until a valid record starts again, counting every byte it skips. A record whose message id
the dialect does not know cannot be CRC-checked; it is accepted when the bytes after it look like
the start of a record (or end the file), and counted in ``unknown_msgid_records``. Runs of
well-formed records are checked in batches (:func:`x25_rows`: the CRC of many frames at once,
column by column in numpy); the byte-wise path takes over at the first record a batch rejects, so
the result is the same record for record.
"""

from __future__ import annotations

import struct
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as _dialect

try:  # pymavlink depends on fastcrc; fall back to its own (slow, pure Python) x25 CRC
    from fastcrc.crc16 import mcrf4xx as _mcrf4xx
except ImportError:  # pragma: no cover - only without fastcrc
    def _mcrf4xx(data: bytes, crc: int = 0xFFFF) -> int:
        c = _dialect.x25crc()
        c.crc = crc
        c.accumulate(data)
        return c.crc

MAGIC_V1 = 0xFE
MAGIC_V2 = 0xFD
HEADER_LEN_V1 = 6  # magic, len, seq, sysid, compid, msgid
HEADER_LEN_V2 = 10  # magic, len, incompat, compat, seq, sysid, compid, msgid (3 bytes)
SIGNATURE_LEN = 13
IFLAG_SIGNED = 0x01
TIMESTAMP_LEN = 8
_TS = struct.Struct(">Q")
_CRC_EXTRA = {msgid: cls.crc_extra for msgid, cls in _dialect.mavlink_map.items()}


def now_us() -> int:
    """Microseconds since the Unix epoch (the default clock of :class:`TlogWriter`)."""
    return time.time_ns() // 1000


def frame_length(buf: bytes, i: int = 0) -> int:
    """Length in bytes of the MAVLink frame starting at ``buf[i]``, from its header alone.

    Returns 0 if ``buf[i]`` is not a MAVLink magic byte, -1 if the header is incomplete.
    """
    n = len(buf)
    if i >= n:
        return -1
    magic = buf[i]
    if magic == MAGIC_V2:
        if i + 3 > n:
            return -1
        sig = SIGNATURE_LEN if buf[i + 2] & IFLAG_SIGNED else 0
        return HEADER_LEN_V2 + buf[i + 1] + 2 + sig
    if magic == MAGIC_V1:
        if i + 2 > n:
            return -1
        return HEADER_LEN_V1 + buf[i + 1] + 2
    return 0


def split_frames(buf: bytes) -> tuple[list[bytes], int, int]:
    """Split ``buf`` into MAVLink frames by their header lengths (no CRC check, no decode).

    Returns ``(frames, consumed, skipped)``: the complete frames found, how many bytes of ``buf``
    they and any skipped bytes used (an incomplete frame at the end is left unconsumed, for a
    stream; a UDP datagram holds whole frames), and how many non-frame bytes were skipped while
    looking for a magic byte.
    """
    frames = []
    i = 0
    skipped = 0
    n = len(buf)
    while i < n:
        length = frame_length(buf, i)
        if length == 0:
            j1 = buf.find(b"\xfd", i + 1)
            j2 = buf.find(b"\xfe", i + 1)
            j = min(j for j in (j1, j2, n) if j >= 0)
            skipped += j - i
            i = j
            continue
        if length < 0 or i + length > n:
            break
        frames.append(bytes(buf[i:i + length]))
        i += length
    return frames, i, skipped


class FrameSplitter:
    """Stream version of :func:`split_frames`: feed bytes in any chunks, get whole frames out."""

    def __init__(self) -> None:
        self._rest = b""
        self.skipped_bytes = 0

    def feed(self, data: bytes) -> list[bytes]:
        buf = self._rest + data if self._rest else data
        frames, consumed, skipped = split_frames(buf)
        self.skipped_bytes += skipped
        self._rest = bytes(buf[consumed:])
        return frames


def tlog_segments(path: str | Path) -> list[Path]:
    """The segments of a (possibly rotated) log in chronological order: path, path.1, ..."""
    p = Path(path)
    out = [p] if p.exists() else []
    k = 1
    while True:
        q = p.with_name(f"{p.name}.{k}")
        if not q.exists():
            return out
        out.append(q)
        k += 1


class TlogWriter:
    """Append MAVLink frames to a ``.tlog``, one unbuffered write per record (see module doc).

    ``clock()`` returns integer microseconds since the Unix epoch (default :func:`now_us`); it is
    used when ``write`` gets no ``t_us``. An existing file is an error unless ``overwrite``.
    """

    def __init__(
        self,
        path: str | Path,
        rotate_bytes: int | None = None,
        rotate_s: float | None = None,
        clock: Callable[[], int] | None = None,
        *,
        overwrite: bool = False,
    ) -> None:
        if rotate_bytes is not None and rotate_bytes <= TIMESTAMP_LEN:
            raise ValueError(f"rotate_bytes must exceed {TIMESTAMP_LEN}, got {rotate_bytes}")
        if rotate_s is not None and not rotate_s > 0.0:
            raise ValueError(f"rotate_s must be > 0, got {rotate_s}")
        self.path = Path(path)
        self.rotate_bytes = rotate_bytes
        self._rotate_us = None if rotate_s is None else rotate_s * 1e6
        self._clock = clock if clock is not None else now_us
        self._mode = "wb" if overwrite else "xb"
        self.paths: list[Path] = []
        self.messages_written = 0
        self.bytes_written = 0
        self._f = None
        self._size = 0
        self._seg_start_us: int | None = None
        self._open_segment()

    def _open_segment(self) -> None:
        k = len(self.paths)
        p = self.path if k == 0 else self.path.with_name(f"{self.path.name}.{k}")
        self._f = open(p, self._mode, buffering=0)  # noqa: SIM115 - closed in close()
        self.paths.append(p)
        self._size = 0
        self._seg_start_us = None

    def _rotate_if_needed(self, t_us: int, nbytes: int) -> None:
        if self._size == 0:
            return
        too_big = self.rotate_bytes is not None and self._size + nbytes > self.rotate_bytes
        too_old = self._rotate_us is not None and t_us - self._seg_start_us >= self._rotate_us
        if too_big or too_old:
            self._f.close()
            self._open_segment()

    def _write_record(self, data: bytes, t_us: int) -> None:
        self._rotate_if_needed(t_us, len(data))
        view = memoryview(data)
        while view:
            n = self._f.write(view)
            view = view[n:]
        if self._seg_start_us is None:
            self._seg_start_us = t_us
        self._size += len(data)
        self.bytes_written += len(data)

    def write(self, frame: bytes, t_us: int | None = None) -> None:
        """Log one MAVLink frame with timestamp ``t_us`` (microseconds since the epoch)."""
        if self._f is None:
            raise ValueError("TlogWriter is closed")
        t = self._clock() if t_us is None else int(t_us)
        self._write_record(_TS.pack(t) + frame, t)
        self.messages_written += 1

    def write_datagram(self, data: bytes, t_us: int | None = None) -> int:
        """Split ``data`` (whole frames, e.g. one UDP datagram) and log every frame, one stamp.

        Returns the number of non-frame bytes skipped.
        """
        frames, _, skipped = split_frames(data)
        t = self._clock() if t_us is None else int(t_us)
        for fr in frames:
            self.write(fr, t)
        return skipped

    def close(self) -> None:
        if self._f is not None:
            self._f.close()
            self._f = None

    def __enter__(self) -> TlogWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class TlogRecord(NamedTuple):
    """One valid record: its stamp, header fields, the raw frame and its offset in the file."""

    t_us: int
    sysid: int
    compid: int
    msgid: int
    frame: bytes
    offset: int

    @property
    def payload(self) -> bytes:
        """The frame's payload (MAVLink 2 payloads may be truncated of trailing zeros)."""
        h = HEADER_LEN_V2 if self.frame[0] == MAGIC_V2 else HEADER_LEN_V1
        return self.frame[h:h + self.frame[1]]


@dataclass
class TlogReport:
    """What :func:`read_tlog` found; ``bytes_skipped`` counts every byte not in a valid record."""

    path: str
    bytes_total: int = 0
    records: int = 0
    bytes_skipped: int = 0
    skip_events: int = 0  # runs of consecutive skipped bytes
    truncated_tail_bytes: int = 0  # part of bytes_skipped: an incomplete record at the end
    unknown_msgid_records: int = 0

    def summary(self) -> str:
        if self.bytes_skipped == 0:
            return f"{self.path}: {self.records} records, {self.bytes_total} bytes, clean"
        return (f"{self.path}: {self.records} records, skipped {self.bytes_skipped} of "
                f"{self.bytes_total} bytes in {self.skip_events} place(s) "
                f"(truncated tail {self.truncated_tail_bytes} bytes)")


def _check_record(data: bytes, i: int, n: int) -> tuple[int, int, int, int, bool] | None:
    """Validate the record at ``i``: (end, sysid, compid, msgid, unknown), None if invalid."""
    f = i + TIMESTAMP_LEN
    length = frame_length(data, f)
    if length <= 0 or f + length > n:
        return None
    plen = data[f + 1]
    if data[f] == MAGIC_V2:
        msgid = data[f + 7] | (data[f + 8] << 8) | (data[f + 9] << 16)
        sysid, compid, hlen = data[f + 5], data[f + 6], HEADER_LEN_V2
    else:
        msgid, sysid, compid, hlen = data[f + 5], data[f + 3], data[f + 4], HEADER_LEN_V1
    end = f + length
    extra = _CRC_EXTRA.get(msgid)
    if extra is None:
        nxt = frame_length(data, end + TIMESTAMP_LEN) if end < n else 1
        if end != n and nxt == 0:
            return None
        return end, sysid, compid, msgid, True
    c = f + hlen + plen
    crc = _mcrf4xx(data[f + 1:c] + bytes((extra,)), 0xFFFF)
    if crc != (data[c] | (data[c + 1] << 8)):
        return None
    return end, sysid, compid, msgid, False


BATCH_RECORDS = 65536


def x25_rows(rows: np.ndarray) -> np.ndarray:
    """MAVLink's X.25 (MCRF4XX) CRC of every row of an (N, L) uint8 array, at once."""
    crc = np.full(rows.shape[0], 0xFFFF, dtype=np.uint32)
    for k in range(rows.shape[1]):
        tmp = (rows[:, k].astype(np.uint32) ^ (crc & 0xFF))
        tmp = (tmp ^ (tmp << 4)) & 0xFF
        crc = ((crc >> 8) ^ (tmp << 8) ^ (tmp << 3) ^ (tmp >> 4)) & 0xFFFF
    return crc


class _Chain:
    """Every place a record could start (a magic byte 8 bytes on) with its frame length from
    the header, and which candidate follows it: the header-length walk of a whole file, in numpy,
    so that :meth:`walk` only follows pointers."""

    def __init__(self, buf: np.ndarray):
        n = buf.size
        r = np.flatnonzero((buf[TIMESTAMP_LEN:] == MAGIC_V2) | (buf[TIMESTAMP_LEN:] == MAGIC_V1))
        f = r + TIMESTAMP_LEN
        at = lambda k: buf[np.minimum(f + k, n - 1)].astype(np.int64)  # noqa: E731
        v2 = buf[f] == MAGIC_V2
        length = np.where(v2, HEADER_LEN_V2 + at(1) + 2 + np.where(at(2) & IFLAG_SIGNED,
                                                                   SIGNATURE_LEN, 0),
                          HEADER_LEN_V1 + at(1) + 2)
        head_ok = np.where(v2, f + 3 <= n, f + 2 <= n)
        end = f + length
        complete = head_ok & (end <= n)
        k = np.searchsorted(r, end)
        follows = (k < r.size) & (r[np.minimum(k, r.size - 1)] == end)
        self.r = r
        self._r = r.tolist()
        self._len = length.tolist()
        self._ok = complete.tolist()
        self._next = np.where(follows, k, -1).tolist()

    def walk(self, i: int) -> tuple[list[int], list[int]]:
        """Offsets and frame lengths of up to BATCH_RECORDS consecutive well-formed records
        from ``i`` (header lengths only), stopping at the first that is not."""
        k = int(np.searchsorted(self.r, i))
        starts: list[int] = []
        lens: list[int] = []
        if k >= len(self._r) or self._r[k] != i:
            return starts, lens
        rr, ln, ok, nxt = self._r, self._len, self._ok, self._next
        while len(starts) < BATCH_RECORDS and ok[k]:
            starts.append(rr[k])
            lens.append(ln[k])
            k = nxt[k]
            if k < 0:
                break
        return starts, lens


def _walk(chain: _Chain, i: int) -> tuple[list[int], list[int]]:
    return chain.walk(i)


def _valid_prefix(buf: np.ndarray, starts: list[int], lens: list[int]):
    """How many of the walked records, from the first, pass the CRC with a known message id;
    with their (sysid, compid, msgid) arrays."""
    s = np.asarray(starts, dtype=np.int64)
    f = s + TIMESTAMP_LEN
    v2 = buf[f] == MAGIC_V2
    n = buf.size
    at = lambda k: buf[np.minimum(f + k, n - 1)].astype(np.int64)  # noqa: E731
    plen = at(1)
    msgid = np.where(v2, at(7) | (at(8) << 8) | (at(9) << 16), at(5))
    sysid = np.where(v2, at(5), at(3))
    compid = np.where(v2, at(6), at(4))
    hlen = np.where(v2, HEADER_LEN_V2, HEADER_LEN_V1)
    uniq, inv = np.unique(msgid, return_inverse=True)
    extra = np.array([_CRC_EXTRA.get(int(u), -1) for u in uniq], dtype=np.int64)[inv]
    ok = extra >= 0
    span = hlen - 1 + plen  # CRC'd header bytes (after the magic) and payload
    for length in np.unique(span[ok]):
        sel = np.flatnonzero(ok & (span == length))
        rows = np.empty((sel.size, int(length) + 1), dtype=np.uint8)
        rows[:, :length] = buf[f[sel, None] + 1 + np.arange(length)]
        rows[:, length] = extra[sel]
        c = f[sel] + 1 + length
        stored = buf[c].astype(np.uint32) | (buf[c + 1].astype(np.uint32) << 8)
        ok[sel] = x25_rows(rows) == stored
    k = int(np.argmin(ok)) if not ok.all() else ok.size
    return k, sysid, compid, msgid


@dataclass
class TlogIndex:
    """Every valid record of a tlog as arrays over the file's bytes ``buf``: record offset,
    frame length, stamp, header fields (one segment, or several concatenated: ``buf`` then holds
    them all and ``offset`` indexes into it)."""

    buf: np.ndarray
    offset: np.ndarray
    length: np.ndarray
    t_us: np.ndarray
    sysid: np.ndarray
    compid: np.ndarray
    msgid: np.ndarray

    def payload_start(self) -> np.ndarray:
        if "_pstart" not in self.__dict__:
            f = self.offset + TIMESTAMP_LEN
            self._pstart = f + np.where(self.buf[f] == MAGIC_V2, HEADER_LEN_V2, HEADER_LEN_V1)
        return self._pstart

    def payload_len(self) -> np.ndarray:
        if "_plen" not in self.__dict__:
            self._plen = self.buf[self.offset + TIMESTAMP_LEN + 1].astype(np.int64)
        return self._plen

    def __len__(self) -> int:
        return int(self.offset.size)


def scan_tlog(path: str | Path) -> tuple[TlogIndex, TlogReport]:
    """Find every valid record of a ``.tlog``, resynchronising past damage (module doc)."""
    p = Path(path)
    data = p.read_bytes()
    n = len(data)
    report = TlogReport(path=str(p), bytes_total=n)
    parts: list[tuple] = []  # (offsets, lengths, sysid, compid, msgid) arrays
    i = 0
    skipping = False
    buf = np.frombuffer(data, dtype=np.uint8)
    chain = _Chain(buf)
    while i < n:
        starts, lens = _walk(chain, i)
        if starts:
            k, sysid, compid, msgid = _valid_prefix(buf, starts, lens)
            if k:
                skipping = False
                parts.append((np.asarray(starts[:k], np.int64), np.asarray(lens[:k], np.int64),
                              sysid[:k], compid[:k], msgid[:k]))
                i = starts[k - 1] + TIMESTAMP_LEN + lens[k - 1]
                continue
        ok = _check_record(data, i, n) if i + TIMESTAMP_LEN < n else None
        if ok is None:
            if not skipping:
                report.skip_events += 1
                skipping = True
                skip_start = i
            # the next candidate record start k needs a magic byte at k + 8
            j = n
            for magic in (b"\xfd", b"\xfe"):
                m = data.find(magic, i + 1 + TIMESTAMP_LEN)
                if 0 <= m < j:
                    j = m
            j = n if j == n else j - TIMESTAMP_LEN
            report.bytes_skipped += j - i
            i = j
            continue
        skipping = False
        end, sysid, compid, msgid, unknown = ok
        parts.append((np.array([i]), np.array([end - i - TIMESTAMP_LEN]), np.array([sysid]),
                      np.array([compid]), np.array([msgid])))
        report.unknown_msgid_records += unknown
        i = end
    if skipping:
        report.truncated_tail_bytes = n - skip_start
    cols = [np.concatenate([pt[k] for pt in parts]).astype(np.int64) if parts
            else np.zeros(0, np.int64) for k in range(5)]
    off = cols[0]
    ts = np.zeros(off.size, dtype=np.uint64)
    for k in range(TIMESTAMP_LEN):  # big-endian stamps
        ts = (ts << np.uint64(8)) | buf[off + k].astype(np.uint64)
    report.records = int(off.size)
    return TlogIndex(buf, off, cols[1], ts.astype(np.int64), *cols[2:]), report


def read_tlog(path: str | Path) -> tuple[list[TlogRecord], TlogReport]:
    """Read every valid record of a ``.tlog``, resynchronising past damage (see module doc)."""
    idx, report = scan_tlog(path)
    data = idx.buf.tobytes()
    t = TIMESTAMP_LEN
    records = [TlogRecord(ts, sy, co, mi, data[a + t:a + t + ln], a)
               for ts, sy, co, mi, a, ln in zip(idx.t_us.tolist(), idx.sysid.tolist(),
                                                idx.compid.tolist(), idx.msgid.tolist(),
                                                idx.offset.tolist(), idx.length.tolist(),
                                                strict=True)]
    return records, report


def _sum_reports(path, reports: list[TlogReport], segments: int) -> TlogReport:
    total = TlogReport(path=f"{path} (+{segments - 1} rotated segments)")
    for rep in reports:
        for name in ("bytes_total", "records", "bytes_skipped", "skip_events",
                     "truncated_tail_bytes", "unknown_msgid_records"):
            setattr(total, name, getattr(total, name) + getattr(rep, name))
    return total


def read_tlog_set(path: str | Path) -> tuple[list[TlogRecord], TlogReport]:
    """:func:`read_tlog` over every segment of a rotated log (``path``, ``path.1``, ...), in
    order; one report for the set (its path names the number of segments). A log that was never
    rotated reads as itself."""
    segments = tlog_segments(path)
    if len(segments) <= 1:
        return read_tlog(path)
    records: list[TlogRecord] = []
    reports = []
    for seg in segments:
        recs, rep = read_tlog(seg)
        records.extend(recs)
        reports.append(rep)
    return records, _sum_reports(path, reports, len(segments))


def scan_tlog_set(path: str | Path) -> tuple[TlogIndex, TlogReport]:
    """:func:`scan_tlog` over every segment of a rotated log, as one index (``buf`` holds the
    segments one after the other)."""
    segments = tlog_segments(path)
    if len(segments) <= 1:
        return scan_tlog(path)
    idxs, reports = zip(*(scan_tlog(s) for s in segments), strict=True)
    base = np.cumsum([0] + [ix.buf.size for ix in idxs[:-1]])
    idx = TlogIndex(np.concatenate([ix.buf for ix in idxs]),
                    np.concatenate([ix.offset + b for ix, b in zip(idxs, base, strict=True)]),
                    *(np.concatenate([getattr(ix, k) for ix in idxs])
                      for k in ("length", "t_us", "sysid", "compid", "msgid")))
    return idx, _sum_reports(path, list(reports), len(segments))


def write_records(path: str | Path, records, *, overwrite: bool = False) -> Path:
    """Write ``(t_us, frame)`` pairs (or :class:`TlogRecord`) to a new tlog; returns the path."""
    with TlogWriter(path, overwrite=overwrite) as w:
        for rec in records:
            if isinstance(rec, TlogRecord):
                w.write(rec.frame, rec.t_us)
            else:
                w.write(rec[1], rec[0])
    return Path(path)


__all__ = [
    "FrameSplitter", "TlogIndex", "TlogRecord", "TlogReport", "TlogWriter", "frame_length",
    "now_us", "read_tlog", "read_tlog_set", "scan_tlog", "scan_tlog_set", "split_frames",
    "tlog_segments", "write_records",
]
