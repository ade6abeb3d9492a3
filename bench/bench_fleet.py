"""Fleets at real time: the largest number of vehicles ``glmav-stack up --vehicles N --speed 1``
holds at real time on this machine, over the TCP sim link (PX4's ports) and over zenoh.

For each transport, N rises (``--start``, ``--step``) until a fleet fails: every vehicle must keep
its simulator's lockstep factor (simulated over wall time while in lockstep, the simulator's own
end-of-run figure) >= ``--min-factor`` (0.98) over ``--seconds`` simulated seconds (60) of the
``--scenario`` (hover), as the stack runs it by default (logger included; with udp each
simulator + autopilot pair pinned to one CPU, pairs round the CPUs). Vehicles run as instances
``--first-instance`` + i (default 180: no default port is touched). Prints one row per fleet
(min / median / max factor over its vehicles, the stalls the simulators counted, the wall time)
and the largest N that held, per transport.

    .venv/bin/python bench/bench_fleet.py                         # udp and zenoh, 60 s each
    .venv/bin/python bench/bench_fleet.py --transports udp --seconds 20 --start 8 --step 4
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
_FACTOR = re.compile(r"real-time factor ([\d.]+|nan) in lockstep \(([\d.]+) overall")
_STALLS = re.compile(r"stalls (\d+)")


def fleet(n: int, transport: str, seconds: float, scenario: str, first: int,
          zenoh_port: int) -> tuple[list[float], int, float]:
    """(each vehicle's lockstep factor, stalls in all, wall s) of one fleet run."""
    run = Path(tempfile.mkdtemp(prefix=f"bench-fleet-{transport}-{n}-"))
    argv = [sys.executable, "-m", "gcs_tools.stack.stack", "up", "--vehicles", str(n),
            "--speed", "1", "--duration", str(seconds), "--scenario", scenario,
            "--first-instance", str(first), "--transport", transport, "--run-dir", str(run)]
    if transport == "zenoh":
        argv += ["--zenoh-port", str(zenoh_port), "--no-bridge"]
    t0 = time.perf_counter()
    cp = subprocess.run(argv, cwd=ROOT, capture_output=True, text=True,
                        timeout=seconds * 4 + 120)
    wall = time.perf_counter() - t0
    factors, stalls = [], 0
    for i in range(n):
        log = run / f"sitl-{i}.log"
        text = log.read_text() if log.is_file() else ""
        m = _FACTOR.search(text)
        if m is None:
            raise SystemExit(f"fleet of {n} ({transport}): no lockstep figure from vehicle {i}"
                             f" (exit {cp.returncode}):\n{cp.stderr[-2000:]}\n{text[-2000:]}")
        factors.append(float(m.group(1)))
        s = _STALLS.search(text)
        stalls += int(s.group(1)) if s else 0
    return factors, stalls, wall


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--transports", default="udp,zenoh")
    ap.add_argument("--seconds", type=float, default=60.0, help="simulated s per fleet")
    ap.add_argument("--scenario", default="hover")
    ap.add_argument("--start", type=int, default=8)
    ap.add_argument("--step", type=int, default=4)
    ap.add_argument("--max", type=int, default=48)
    ap.add_argument("--min-factor", type=float, default=0.98)
    ap.add_argument("--first-instance", type=int, default=180)
    ap.add_argument("--zenoh-port", type=int, default=17990)
    args = ap.parse_args(argv)
    held = {}
    for transport in args.transports.split(","):
        print(f"\n{transport}: glmav-stack up --speed 1, {args.scenario}, {args.seconds:g} s "
              f"simulated, pass = every vehicle's lockstep factor >= {args.min_factor}")
        print(f"{'vehicles':>8} {'min':>6} {'median':>7} {'max':>6} {'stalls':>7} "
              f"{'wall s':>7}  result")
        held[transport] = 0
        n = args.start
        while n <= args.max:
            fs, stalls, wall = fleet(n, transport, args.seconds, args.scenario,
                                     args.first_instance, args.zenoh_port)
            fs_sorted = sorted(fs)
            ok = fs_sorted[0] >= args.min_factor
            print(f"{n:>8} {fs_sorted[0]:>6.3f} {fs_sorted[len(fs) // 2]:>7.3f} "
                  f"{fs_sorted[-1]:>6.3f} {stalls:>7} {wall:>7.1f}  {'held' if ok else 'FAILED'}",
                  flush=True)
            if not ok:
                break
            held[transport] = n
            n += args.step
    print("\nlargest fleet at real time: " + ", ".join(f"{t} {v}" for t, v in held.items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
