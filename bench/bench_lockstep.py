"""Lockstep real-time factor and sensor->actuator latency at 1 kHz, beside the in-process loop.

Runs, in this order and on the same machine:
  1. in-process closed loop, cores joined directly (no codec),
  2. in-process closed loop exchanging the real MAVLink frames (--wire),
  3. the two processes (glmav-sitl + glmav-autopilot) in lockstep over TCP loopback, placed by
     the scheduler, busy-polling, and pinned to one CPU (--cpu, what glmav-stack does).
Prints a table. Targets (issue 4): >= 5x real time at 1 kHz for 3., p99 latency <= 1 ms.

    .venv/bin/python bench/bench_lockstep.py [--seconds 10] [--scenario hover]
"""

from __future__ import annotations

import argparse
import re
import socket
import subprocess
import sys
import time
from pathlib import Path

from autopilot.control.gains import load_gains
from autopilot.navigation.flight_plan import load_flight_plan
from gcs_tools.launch.paper import run_closed_loop
from glmav.process import available_cpus
from sitl.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
SPIN = ("--spin-us", "1000")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def lockstep(scenario: str, seconds: float, preset: str, extra: tuple[str, ...] = ()) -> dict:
    port = free_port()
    py = sys.executable
    sim = subprocess.Popen([py, "-m", "sitl.server", "--scenario", scenario, "--duration",
                            str(seconds), "--port", str(port), *extra],
                           cwd=ROOT,
                           stderr=subprocess.PIPE, text=True)
    time.sleep(1.0)
    ap = subprocess.Popen([py, "-m", "autopilot.server", "--scenario", scenario, "--preset",
                           preset, "--sim-port", str(port), "--once", "--instance",
                           str(150 + port % 100), *extra], cwd=ROOT,
                          stderr=subprocess.DEVNULL)
    _, err = sim.communicate(timeout=600)
    ap.wait(timeout=30)
    m = re.search(r"latency median (\d+) us, p99 (\d+) us .* real-time factor ([\d.]+)", err)
    if m is None:
        raise SystemExit("lockstep run failed:\n" + err)
    return {"rtf": float(m.group(3)), "median_us": float(m.group(1)),
            "p99_us": float(m.group(2))}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--scenario", default="scenario2")
    ap.add_argument("--preset", default="robust")
    args = ap.parse_args()
    sc, gains = load_scenario(args.scenario), load_gains(args.preset)
    plan = load_flight_plan(args.scenario)
    rows = []
    for label, wire in (("in-process, direct", False), ("in-process, MAVLink frames", True)):
        rec = run_closed_loop(sc, plan, gains, duration_s=args.seconds, wire=wire)
        rows.append((label, args.seconds / rec.wall_s, float("nan"), float("nan")))
    cpu = str(available_cpus()[0])
    for how, extra in (("scheduler's placement", ()), ("busy-poll 1000 us", SPIN),
                       (f"both on CPU {cpu}", ("--cpu", cpu))):
        r = lockstep(args.scenario, args.seconds, args.preset, extra)
        rows.append((f"two processes, TCP, {how}", r["rtf"], r["median_us"], r["p99_us"]))
    print(f"\n{args.scenario} / {args.preset}, {args.seconds:g} s simulated at 1 kHz")
    print(f"{'loop':<48} {'x real time':>12} {'latency median us':>18} {'p99 us':>8}")
    for label, rtf, med, p99 in rows:
        print(f"{label:<48} {rtf:>12.2f} {med:>18.0f} {p99:>8.0f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
