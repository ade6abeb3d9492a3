"""tlog writing, reading, resynchronisation, rotation and frame splitting."""

import struct

import numpy as np
import pytest
from numpy.testing import assert_allclose
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs_tools.logs.tlog import (
    FrameSplitter,
    TlogWriter,
    frame_length,
    read_tlog,
    split_frames,
    tlog_segments,
)

T0 = 1_700_000_000_000_000


def _frames(n=30, sysids=(1, 2)):
    """(t_us, frame, msg) for n messages per vehicle, alternating types; mixed v2 sizes."""
    links = {s: mavlink.MAVLink(None, srcSystem=s, srcComponent=1) for s in sysids}
    out = []
    for k in range(n):
        for s, mav in links.items():
            msgs = [mavlink.MAVLink_local_position_ned_message(k * 20, k, -k, -10.0, 1, 2, 3),
                    mavlink.MAVLink_heartbeat_message(2, 12, 129, k, 4, 3)]
            if k % 7 == 0:
                msgs.append(mavlink.MAVLink_statustext_message(6, b"hello %d" % k))
            for m in msgs:
                out.append((T0 + 20_000 * k + s, m.pack(mav), m))
    return out


def _write(path, frames):
    with TlogWriter(path) as w:
        for t, f, _ in frames:
            w.write(f, t)
    return path


def test_round_trip_and_pymavlink_reads_it(tmp_path):
    frames = _frames()
    path = _write(tmp_path / "a.tlog", frames)
    assert path.stat().st_size == sum(8 + len(f) for _, f, _ in frames)
    records, rep = read_tlog(path)
    assert rep.bytes_skipped == 0 and rep.records == len(frames)
    assert [(r.t_us, r.frame) for r in records] == [(t, f) for t, f, _ in frames]
    assert [r.sysid for r in records] == [m.get_srcSystem() for _, _, m in frames]
    assert [r.msgid for r in records] == [m.get_msgId() for _, _, m in frames]
    conn = mavutil.mavlink_connection(str(path))
    got = []
    while (m := conn.recv_match()) is not None:
        got.append(m)
    assert [m.get_type() for m in got] == [m.get_type() for _, _, m in frames]
    assert [m.get_srcSystem() for m in got] == [m.get_srcSystem() for _, _, m in frames]
    assert_allclose([m._timestamp for m in got], [t * 1e-6 for t, _, _ in frames], atol=1e-6)
    pos = [m for m in got if m.get_type() == "LOCAL_POSITION_NED"]
    assert_allclose([m.x for m in pos], np.repeat(np.arange(30.0), 2))


def test_timestamps_are_big_endian_us(tmp_path):
    _, f, _ = _frames(1, (1,))[0]
    with TlogWriter(tmp_path / "b.tlog", clock=lambda: 123456789) as w:
        w.write(f)
        w.write(f, t_us=42)
    data = (tmp_path / "b.tlog").read_bytes()
    assert struct.unpack(">Q", data[:8])[0] == 123456789
    assert struct.unpack(">Q", data[8 + len(f):16 + len(f)])[0] == 42
    assert data[8:8 + len(f)] == f


def test_flushed_per_message(tmp_path):
    frames = _frames(3, (1,))
    w = TlogWriter(tmp_path / "c.tlog")
    for k, (t, f, _) in enumerate(frames):
        w.write(f, t)
        # another reader sees every record at once, before close (a kill loses nothing)
        records, rep = read_tlog(tmp_path / "c.tlog")
        assert rep.records == k + 1 and rep.bytes_skipped == 0
    w.close()


def test_existing_file_is_not_overwritten(tmp_path):
    p = tmp_path / "d.tlog"
    p.write_bytes(b"keep")
    with pytest.raises(FileExistsError):
        TlogWriter(p)
    with TlogWriter(p, overwrite=True):
        pass
    assert p.read_bytes() == b""


@pytest.mark.parametrize("cut", [1, 5, 8, 9, 20])
def test_truncated_tail(tmp_path, cut):
    frames = _frames(5)
    path = _write(tmp_path / "t.tlog", frames)
    data = path.read_bytes()
    last = 8 + len(frames[-1][1])
    path.write_bytes(data[:len(data) - last + cut])
    records, rep = read_tlog(path)
    assert rep.records == len(frames) - 1
    assert rep.bytes_skipped == cut and rep.truncated_tail_bytes == cut
    assert rep.skip_events == 1


@pytest.mark.parametrize(
    "victim,byte", [(0, 8), (0, 9), (3, 12), (3, 13), (7, 20), (10, -1), (10, 2)])
def test_corrupted_record_skipped_exactly(tmp_path, victim, byte):
    frames = _frames(5)
    path = _write(tmp_path / "x.tlog", frames)
    data = bytearray(path.read_bytes())
    starts = np.cumsum([0] + [8 + len(f) for _, f, _ in frames])
    rec_len = 8 + len(frames[victim][1])
    pos = starts[victim] + (byte if byte >= 0 else rec_len + byte)
    if byte == 2:  # a timestamp byte: not covered by the CRC, the record stays valid
        data[pos] ^= 0xFF
        path.write_bytes(bytes(data))
        records, rep = read_tlog(path)
        assert rep.bytes_skipped == 0 and rep.records == len(frames)
        assert records[victim].t_us != frames[victim][0]
        return
    data[pos] ^= 0x55
    path.write_bytes(bytes(data))
    records, rep = read_tlog(path)
    assert rep.bytes_skipped == rec_len and rep.skip_events == 1
    assert rep.records == len(frames) - 1
    expected = [f for k, (_, f, _) in enumerate(frames) if k != victim]
    assert [r.frame for r in records] == expected


@pytest.mark.parametrize("junk", [b"\x00" * 17, b"\xfd\x09garbage\xfe\x01", bytes(range(256))])
def test_inserted_garbage_skipped_exactly(tmp_path, junk):
    frames = _frames(4)
    path = _write(tmp_path / "g.tlog", frames)
    data = path.read_bytes()
    cut = 8 + len(frames[0][1]) + 8 + len(frames[1][1])
    path.write_bytes(data[:cut] + junk + data[cut:] + junk)
    records, rep = read_tlog(path)
    assert rep.records == len(frames)
    assert rep.bytes_skipped == 2 * len(junk) and rep.skip_events == 2
    assert rep.truncated_tail_bytes == len(junk)
    assert "skipped" in rep.summary()


def test_empty_and_garbage_only(tmp_path):
    (tmp_path / "e.tlog").write_bytes(b"")
    records, rep = read_tlog(tmp_path / "e.tlog")
    assert records == [] and rep.bytes_skipped == 0
    (tmp_path / "j.tlog").write_bytes(bytes(range(256)) * 4)
    records, rep = read_tlog(tmp_path / "j.tlog")
    assert records == [] and rep.bytes_skipped == 1024


def test_mavlink1_and_signed_v2_frames(tmp_path):
    m1 = mavlink.MAVLink(None, srcSystem=3, srcComponent=1)
    m1.WIRE_PROTOCOL_VERSION = "1.0"
    msg = mavlink.MAVLink_heartbeat_message(2, 12, 0, 0, 4, 3)
    v1 = msg.pack(m1, force_mavlink1=True)
    m2 = mavlink.MAVLink(None, srcSystem=4, srcComponent=1)
    m2.signing.secret_key = bytes(32)
    m2.signing.sign_outgoing = True
    m2.signing.timestamp = 1
    v2s = mavlink.MAVLink_heartbeat_message(2, 12, 0, 0, 4, 3).pack(m2)
    assert v1[0] == 0xFE and v2s[0] == 0xFD and v2s[2] & 1
    assert frame_length(v1) == len(v1) and frame_length(v2s) == len(v2s)
    path = tmp_path / "v.tlog"
    with TlogWriter(path) as w:
        w.write(v1, 1)
        w.write(v2s, 2)
    records, rep = read_tlog(path)
    assert rep.bytes_skipped == 0 and [r.sysid for r in records] == [3, 4]
    assert [r.frame for r in records] == [v1, v2s]


def test_rotation_by_size(tmp_path):
    frames = _frames(20)
    path = tmp_path / "r.tlog"
    limit = 1000
    with TlogWriter(path, rotate_bytes=limit) as w:
        for t, f, _ in frames:
            w.write(f, t)
    segs = tlog_segments(path)
    assert segs == w.paths and len(segs) > 2
    assert segs[1].name == "r.tlog.1"
    assert all(s.stat().st_size <= limit for s in segs)
    got = [r.frame for s in segs for r in read_tlog(s)[0]]
    assert got == [f for _, f, _ in frames]


def test_rotation_by_time(tmp_path):
    frames = _frames(50, (1,))  # 20 ms apart, 2-3 messages per step
    path = tmp_path / "rt.tlog"
    with TlogWriter(path, rotate_s=0.2) as w:
        for t, f, _ in frames:
            w.write(f, t)
    segs = tlog_segments(path)
    assert len(segs) == 5  # 50 steps * 20 ms = 1 s in 0.2 s segments
    for s in segs:
        ts = [r.t_us for r in read_tlog(s)[0]]
        assert ts[-1] - ts[0] < 200_000


def test_split_frames_and_stream_splitter():
    frames = [f for _, f, _ in _frames(10)]
    blob = b"".join(frames)
    got, used, skipped = split_frames(b"\x01\x02" + blob)
    assert got == frames and used == len(blob) + 2 and skipped == 2
    got, used, _ = split_frames(blob[:-3])
    assert got == frames[:-1] and used == len(blob) - len(frames[-1])
    sp = FrameSplitter()
    rng = np.random.default_rng(7)
    out = []
    i = 0
    while i < len(blob):
        n = int(rng.integers(1, 60))
        out += sp.feed(blob[i:i + n])
        i += n
    assert out == frames and sp.skipped_bytes == 0


def test_write_datagram(tmp_path):
    frames = [f for _, f, _ in _frames(3)]
    with TlogWriter(tmp_path / "dg.tlog", clock=lambda: 99) as w:
        assert w.write_datagram(b"".join(frames)) == 0
    records, rep = read_tlog(tmp_path / "dg.tlog")
    assert [r.frame for r in records] == frames and {r.t_us for r in records} == {99}
