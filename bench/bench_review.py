"""Benchmark: review of a 10-minute, 50 Hz synthetic flight log (target <= 5 s).

Prints a table: log generation, read_tlog (validate + CRC), series build, metrics, figures,
and the whole review() call.
"""

from __future__ import annotations

import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

from gcs_tools.logs.metrics import tracking_metrics
from gcs_tools.logs.review import build_series, review, write_synthetic_log
from gcs_tools.logs.tlog import read_tlog

TARGET_S = 5.0


def main() -> int:
    with tempfile.TemporaryDirectory() as d:
        log = Path(d) / "flight.tlog"
        t = time.perf_counter()
        write_synthetic_log(log, duration_s=600.0, rate_hz=50.0)
        rows = [("generate 10 min log (pymavlink encode)", time.perf_counter() - t)]
        t = time.perf_counter()
        records, rep = read_tlog(log)
        rows.append(("read_tlog", time.perf_counter() - t))
        groups = defaultdict(list)
        for r in records:
            if r.sysid == 1:
                groups[r.msgid].append(r.payload)
        t = time.perf_counter()
        s = build_series(1, groups)
        rows.append(("build_series (column decode + interp)", time.perf_counter() - t))
        t = time.perf_counter()
        tracking_metrics(s.t_s, s.p, s.p_d, s.eta[:, 2], s.psi_d, s.eta, s.saturated)
        rows.append(("tracking_metrics", time.perf_counter() - t))
        t = time.perf_counter()
        res = review(log, Path(d) / "out", write_json=True, write_csv=True)
        total = time.perf_counter() - t
        rows.append(("review() total (incl. figures, csv, json, html)", total))
    print(f"log: {rep.bytes_total / 1e6:.1f} MB, {rep.records} records, "
          f"{res.metrics[1]['samples']} position samples")
    print(f"{'step':<50} {'time [s]':>9}")
    for name, dt in rows:
        print(f"{name:<50} {dt:9.3f}")
    ok = total <= TARGET_S
    print(f"{'target: review <= 5 s':<50} {'PASS' if ok else 'FAIL':>9}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
