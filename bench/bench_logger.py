"""Benchmark: the live logger path (target >= 10 000 messages/s).

Measures, on typical telemetry frames: TlogWriter.write with one unbuffered write (flush) per
message; split_frames over UDP-datagram-sized buffers (header-length splitting, no CRC); the
two together (write_datagram); pymavlink's parse_buffer for comparison; and read_tlog.
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs_tools.logs.tlog import TlogWriter, read_tlog, split_frames

N = 100_000
TARGET = 10_000.0


def _frames() -> list[bytes]:
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    msgs = [mavlink.MAVLink_local_position_ned_message(1000, 1.0, 2.0, -3.0, 0.1, 0.2, 0.3),
            mavlink.MAVLink_attitude_message(1000, 0.1, 0.2, 0.3, 0.0, 0.0, 0.0),
            mavlink.MAVLink_position_target_local_ned_message(1000, 1, 0, 1, 2, -3, 0, 0, 0,
                                                              0, 0, 0, 0.3, 0),
            mavlink.MAVLink_actuator_output_status_message(1000, 4, [225.0, 238.0, 0.0, 0.0]
                                                           + [0.0] * 28),
            mavlink.MAVLink_named_value_float_message(1000, b"SAT", 0.0)]
    return [m.pack(mav) for m in msgs]


def main() -> int:
    frames = _frames()
    stream = [frames[k % len(frames)] for k in range(N)]
    datagrams = [b"".join(stream[k:k + 10]) for k in range(0, N, 10)]
    rows = []
    with tempfile.TemporaryDirectory() as d:
        t = time.perf_counter()
        with TlogWriter(Path(d) / "w.tlog") as w:
            for f in stream:
                w.write(f)
        rows.append(("TlogWriter.write, flush per message", N / (time.perf_counter() - t)))
        t = time.perf_counter()
        n = 0
        for dg in datagrams:
            n += len(split_frames(dg)[0])
        rows.append(("split_frames (10 frames per datagram)", n / (time.perf_counter() - t)))
        t = time.perf_counter()
        with TlogWriter(Path(d) / "dg.tlog") as w:
            for dg in datagrams:
                w.write_datagram(dg)
        rows.append(("write_datagram (split + write)", N / (time.perf_counter() - t)))
        mav = mavlink.MAVLink(None)
        mav.robust_parsing = True
        t = time.perf_counter()
        m = 0
        for dg in datagrams[: len(datagrams) // 5]:
            m += len(mav.parse_buffer(dg) or [])
        rows.append(("pymavlink parse_buffer (comparison)", m / (time.perf_counter() - t)))
        t = time.perf_counter()
        records, _ = read_tlog(Path(d) / "w.tlog")
        rows.append(("read_tlog (CRC-validated)", len(records) / (time.perf_counter() - t)))
    print(f"{'path':<42} {'msg/s':>12}")
    for name, rate in rows:
        print(f"{name:<42} {rate:12,.0f}")
    ok = rows[0][1] >= TARGET and rows[2][1] >= TARGET
    print(f"{'target: logger >= 10 000 msg/s':<42} {'PASS' if ok else 'FAIL':>12}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
