"""The batched CRC path of read_tlog gives the byte-wise reader's result, record for record."""

import numpy as np
import pytest

from gcs_tools.logs import tlog
from gcs_tools.logs.review import write_synthetic_log


def _bytewise(path, monkeypatch):
    with monkeypatch.context() as m:
        m.setattr(tlog, "_walk", lambda chain, i: ([], []))
        return tlog.read_tlog(path)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_batched_equals_bytewise_on_damaged_logs(tmp_path, monkeypatch, seed):
    clean = tmp_path / "c.tlog"
    write_synthetic_log(clean, duration_s=8.0, sysids=(1, 2))
    data = bytearray(clean.read_bytes())
    rng = np.random.default_rng(seed)
    for k in rng.integers(0, len(data), 12):  # flipped bytes
        data[k] ^= 0x5A
    cut = int(rng.integers(len(data) // 2, len(data)))
    data = data[:cut] + bytes(rng.integers(0, 256, 37, dtype=np.uint8)) + data[cut:-5]
    bad = tmp_path / "b.tlog"
    bad.write_bytes(bytes(data))
    fast, rep_fast = tlog.read_tlog(bad)
    slow, rep_slow = _bytewise(bad, monkeypatch)
    assert rep_fast == rep_slow and rep_fast.bytes_skipped > 0
    assert fast == slow


def test_x25_rows_is_mavlinks_crc():
    rng = np.random.default_rng(5)
    rows = rng.integers(0, 256, (20, 33), dtype=np.uint8)
    got = tlog.x25_rows(rows)
    assert [int(g) for g in got] == [tlog._mcrf4xx(bytes(r), 0xFFFF) for r in rows]
