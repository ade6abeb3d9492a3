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
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from tests.procs import Proc, free_port  # noqa: E402


def when(child: Proc, fragment: str, timeout: float = 60.0) -> float:
    """Arrival time of ``child``'s first line containing ``fragment``; exits the benchmark
    with the child's output if it never comes."""
    t = child.wait_for(fragment, timeout)
    if t is None:
        raise SystemExit(f"no {fragment!r} from {child.p.args}:\n" + child.text())
    return t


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
    sim = Proc("sitl.server", *common, "--duration", str(seconds), "--spin-us", str(spin),
                *sim_link)
    try:
        when(sim, "listening")
    except SystemExit:
        sim.terminate()
        raise
    ap = Proc("autopilot.server", *common, "--once", "--spin-us", str(spin), *ap_link, *gcs)
    try:
        sim.wait(600)
    finally:
        ap.terminate()
        sim.terminate()
    m = _STATS.search(sim.text())
    if m is None:
        raise SystemExit("lockstep run failed:\n" + sim.text() + ap.text())
    return float(m.group(3)), float(m.group(1)), float(m.group(2))


def fleet(n: int, scenario: str, seconds: float, bus: str, first: int) -> tuple[float, float]:
    """(aggregate vehicle-steps/s, mean per-vehicle real-time factor) of n pairs + a logger."""
    tmp = tempfile.mkdtemp(prefix="bench-zenoh-")
    logger = Proc("gcs_tools.logs.logger", "--connect", bus, "--out", f"{tmp}/fleet.tlog")
    sims, aps = [], []
    try:
        when(logger, "recording")
    except SystemExit:
        logger.terminate()
        raise
    for k in range(n):
        port = free_port()
        common = ["--scenario", scenario, "--instance", str(first + k)]
        sims.append(Proc("sitl.server", *common, "--duration", str(seconds),
                          "--link", f"zenoh:?listen=tcp/127.0.0.1:{port}"))
        aps.append(Proc("autopilot.server", *common, "--once", "--gcs", bus,
                         "--sim", f"zenoh:?connect=tcp/127.0.0.1:{port}"))
    try:
        t_on = min(when(s, "lockstep on", 120) for s in sims)
        for s in sims:
            s.wait(900)
        t_end = max(s.lines[-1][0] for s in sims)
    finally:
        for c in (*aps, *sims, logger):
            c.terminate()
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
    router = Proc("gcs_tools.stack.router", "--listen", f"tcp/127.0.0.1:{zport}")
    bus = f"zenoh:?mode=client&connect=tcp/127.0.0.1:{zport}"
    try:
        when(router, "listening on")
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
        router.terminate()
    return 0


if __name__ == "__main__":
    sys.exit(main())
