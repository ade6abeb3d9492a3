"""Benchmark: review of a 1-hour, 50 Hz synthetic flight (tlog, and the same flight as the ULog
the logger writes beside it); target: the interactive review <= 10 s.

Prints one table: log generation and conversion (not timed against the target), then per format
the reading (scan + CRC + decode, or pyulog), the metrics, the HTML page, and the whole
``review()`` call without and with the PNG figures. Wall and CPU (this process) seconds: the
machine is shared, so the wall time includes waiting for other processes: the target is checked
on the wall time of the review without PNGs, or, when the load average exceeds the number of
CPUs (others' work inflating the wall time), on its CPU time; the table says which.
"""

from __future__ import annotations

import os
import sys
import tempfile
import time
from pathlib import Path

from gcs_tools.logs.readers import read_log
from gcs_tools.logs.review import metric_series, review, write_synthetic_log
from gcs_tools.logs.ulog_write import ulogs_beside

TARGET_S = 10.0
DURATION_S = 3600.0
RATE_HZ = 50.0


class Rows:
    def __init__(self):
        self.rows: list[tuple[str, float, float]] = []

    def time(self, name: str, fn):
        w, c = time.perf_counter(), time.process_time()
        out = fn()
        self.rows.append((name, time.perf_counter() - w, time.process_time() - c))
        return out


def main() -> int:
    rows = Rows()
    ok = True
    with tempfile.TemporaryDirectory() as d:
        log = Path(d) / "flight.tlog"
        rows.time("generate 1 h, 50 Hz tlog (pymavlink encode)",
                  lambda: write_synthetic_log(log, duration_s=DURATION_S, rate_hz=RATE_HZ))
        (ulg,) = rows.time("tlog -> ULog (what the logger writes)", lambda: ulogs_beside(log))
        sizes = {"tlog": log.stat().st_size, "ulog": ulg.stat().st_size}
        for kind, path in (("tlog", log), ("ulog", ulg)):
            logs, rep = rows.time(f"{kind}: read (all tracks, modes, events)",
                                  lambda p=path: read_log(p))
            s = rows.time(f"{kind}: metric series", lambda g=logs[0]: metric_series(g))
            assert s is not None and s.t_s.size >= DURATION_S * RATE_HZ - 1
            res = rows.time(f"{kind}: review() HTML only", lambda p=path, k=kind: review(
                p, Path(d) / f"{k}_html", figures=False, write_json=True))
            name, wall, cpu = rows.rows[-1]
            busy = os.getloadavg()[0] > (os.cpu_count() or 1)
            ok &= (cpu if busy else wall) <= TARGET_S
            rows.time(f"{kind}: review() with PNG figures", lambda p=path, k=kind: review(
                p, Path(d) / f"{k}_png", write_json=True))
            page = res.html.stat().st_size
            print(f"{kind}: {sizes[kind] / 1e6:.1f} MB, {rep.records} records/samples, "
                  f"{res.metrics[1]['samples']} position samples, report {page / 1e6:.1f} MB")
    print(f"{'step':<48} {'wall [s]':>9} {'cpu [s]':>9}")
    for name, wall, cpu in rows.rows:
        print(f"{name:<48} {wall:9.3f} {cpu:9.3f}")
    load = os.getloadavg()[0]
    basis = "cpu: machine busy" if load > (os.cpu_count() or 1) else "wall"
    print(f"load average {load:.1f} on {os.cpu_count()} CPUs")
    print(f"{f'target: review() HTML only <= {TARGET_S:g} s ({basis})':<48} "
          f"{'PASS' if ok else 'FAIL':>9}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
