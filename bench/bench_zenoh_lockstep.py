"""Lockstep over zenoh against TCP (the two real processes), and many vehicles over zenoh.

    .venv/bin/python bench/bench_zenoh_lockstep.py [--seconds 10] [--vehicles 1,4,16]

Table 1, one vehicle at 1 kHz, the same scenario in one run:
  tcp                 glmav-sitl --port P / glmav-autopilot --sim-port P (no GCS link)
  zenoh               sim link zenoh peer to peer (listen / connect), no GCS link
  zenoh + GCS         the same plus the autopilot's MAVLink on zenoh via a glmav-router
each without and with --spin-us 1000 (busy-poll of the sim link). Real-time factor and the
simulator's sensor->actuator latency (median, p99).

Table 2, N vehicles over zenoh as ``glmav-stack --transport zenoh`` runs them (router, sim links
peer to peer, GCS links and one logger through the router): aggregate vehicle-steps per second
from the first "lockstep on" to the last simulator's exit, and per vehicle real-time factor.
"""

from __future__ import annotations

import argparse
import re
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PY = sys.executable


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Child:
    """A child whose output lines are kept with their arrival times."""

    def __init__(self, *argv: str):
        self.p = subprocess.Popen([PY, "-m", *argv], cwd=ROOT, stdout=subprocess.PIPE,
                                  stderr=subprocess.STDOUT, text=True)
        self.lines: list[tuple[float, str]] = []
        self.t = threading.Thread(target=self._read, daemon=True)
        self.t.start()

    def _read(self) -> None:
        for line in self.p.stdout:
            self.lines.append((time.perf_counter(), line.rstrip()))

    def when(self, fragment: str, timeout: float = 60.0) -> float:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            for t, line in list(self.lines):
                if fragment in line:
                    return t
            if self.p.poll() is not None and not self.t.is_alive():
                break
            time.sleep(0.01)
        raise SystemExit(f"no {fragment!r} from {self.p.args}:\n" + self.text())

    def text(self) -> str:
        return "\n".join(line for _, line in self.lines)

    def stop(self) -> None:
        if self.p.poll() is None:
            self.p.terminate()
            try:
                self.p.wait(5)
            except subprocess.TimeoutExpired:
                self.p.kill()


_STATS = re.compile(r"latency median (\d+) us, p99 (\d+) us .* real-time factor ([\d.]+)")


def one_pair(kind: str, scenario: str, seconds: float, spin: float, bus: str | None,
             instance: int) -> tuple[float, float, float]:
    """(real-time factor, median us, p99 us) of one lockstep run."""
    port = free_port()
    common = ["--scenario", scenario, "--instance", str(instance)]
    if kind == "tcp":
        sim_link, ap_link = ["--port", str(port)], ["--sim-port", str(port)]
    else:
        sim_link = ["--link", f"zenoh:?listen=tcp/127.0.0.1:{port}"]
        ap_link = ["--sim", f"zenoh:?connect=tcp/127.0.0.1:{port}"]
    gcs = ["--gcs", bus] if bus else ["--no-gcs"]
    sim = Child("sitl.server", *common, "--duration", str(seconds), "--spin-us", str(spin),
                *sim_link)
    try:
        sim.when("listening")
    except SystemExit:
        sim.stop()
        raise
    ap = Child("autopilot.server", *common, "--once", "--spin-us", str(spin), *ap_link, *gcs)
    try:
        sim.p.wait(600)
        sim.t.join(5)
    finally:
        ap.stop()
        sim.stop()
    m = _STATS.search(sim.text())
    if m is None:
        raise SystemExit("lockstep run failed:\n" + sim.text() + ap.text())
    return float(m.group(3)), float(m.group(1)), float(m.group(2))


def fleet(n: int, scenario: str, seconds: float, bus: str, first: int) -> tuple[float, float]:
    """(aggregate vehicle-steps/s, mean per-vehicle real-time factor) of n pairs + a logger."""
    tmp = tempfile.mkdtemp(prefix="bench-zenoh-")
    logger = Child("gcs_tools.logger", "--connect", bus, "--out", f"{tmp}/fleet.tlog")
    sims, aps = [], []
    try:
        logger.when("recording")
    except SystemExit:
        logger.stop()
        raise
    for k in range(n):
        port = free_port()
        common = ["--scenario", scenario, "--instance", str(first + k)]
        sims.append(Child("sitl.server", *common, "--duration", str(seconds),
                          "--link", f"zenoh:?listen=tcp/127.0.0.1:{port}"))
        aps.append(Child("autopilot.server", *common, "--once", "--gcs", bus,
                         "--sim", f"zenoh:?connect=tcp/127.0.0.1:{port}"))
    try:
        t_on = min(s.when("lockstep on", 120) for s in sims)
        for s in sims:
            s.p.wait(900)
            s.t.join(5)
        t_end = max(s.lines[-1][0] for s in sims)
    finally:
        for c in (*aps, *sims, logger):
            c.stop()
    steps = 0
    rtfs = []
    for s in sims:
        m = re.search(r"lockstep steps (\d+)", s.text())
        steps += int(m.group(1)) if m else 0
        r = _STATS.search(s.text())
        rtfs.append(float(r.group(3)) if r else float("nan"))
    return steps / (t_end - t_on), sum(rtfs) / len(rtfs)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seconds", type=float, default=10.0, help="simulated s per single run")
    ap.add_argument("--scenario", default="hover")
    ap.add_argument("--vehicles", default="1,4,16")
    args = ap.parse_args()
    zport = free_port()
    router = Child("gcs_tools.router", "--listen", f"tcp/127.0.0.1:{zport}")
    bus = f"zenoh:?mode=client&connect=tcp/127.0.0.1:{zport}"
    try:
        router.when("listening on")
        rows = []
        for spin in (0.0, 1000.0):
            for label, kind, b in (("tcp", "tcp", None), ("zenoh", "zenoh", None),
                                   ("zenoh + GCS (router)", "zenoh", bus)):
                rtf, med, p99 = one_pair(kind, args.scenario, args.seconds, spin, b, 150)
                rows.append((label + (f", spin {spin:.0f} us" if spin else ""), rtf, med, p99))
        print(f"\nlockstep, {args.scenario}, {args.seconds:g} s simulated at 1 kHz, two processes")
        print(f"{'sim link':<34} {'x real time':>12} {'median us':>10} {'p99 us':>8}")
        for label, rtf, med, p99 in rows:
            print(f"{label:<34} {rtf:>12.2f} {med:>10.0f} {p99:>8.0f}")
        print(f"\nmany vehicles over zenoh ({args.scenario}, speed 0, router + logger)")
        print(f"{'vehicles':>8} {'sim s each':>10} {'vehicle-steps/s':>16} "
              f"{'x real time each':>17}")
        for n in (int(v) for v in args.vehicles.split(",")):
            secs = max(2.0, args.seconds / max(1, n // 2))
            rate, rtf = fleet(n, args.scenario, secs, bus, 160)
            print(f"{n:>8} {secs:>10.1f} {rate:>16.0f} {rtf:>17.2f}")
    finally:
        router.stop()
    return 0


if __name__ == "__main__":
    sys.exit(main())
