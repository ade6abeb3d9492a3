"""Start-ups by hand under load: ``glmav-sitl`` + ``glmav-autopilot`` with ``--pair auto``.

Each round starts a simulator (hover, ``--sim-seconds`` simulated, as fast as possible, on a free
port) and its autopilot (``--once --no-gcs``), both with the default ``--pair auto``, while
``--load`` processes (default: one per CPU) keep every CPU busy, as a user's machine that builds
or runs tests does. A round is a stall when the pair has not reached lockstep ("lockstep on")
within ``--stall-s`` wall seconds of the autopilot's "connected", or has not finished within
``--stall-s`` after that; its logs are kept in ``--out``. At the end: rounds, stalls, how the pair
was placed (paired on one CPU / why not), wall seconds from the autopilot's start to lockstep
(median, p90, max) and to the end.

    .venv/bin/python bench/bench_pairing.py --rounds 200
    .venv/bin/python bench/bench_pairing.py --rounds 20 --load 0     # an idle machine
    .venv/bin/python bench/bench_pairing.py --rounds 10 --cold 3     # 3 with empty numba caches

Why: early paired runs sat silent for tens of seconds after both ends connected, twice in about
eight, under load. The likely cause, from the history: the numba kernels were then compiled in
the first lockstep steps, after each end had pinned itself to the one CPU they share with the
load, so both compiles queued on one busy CPU (the simulator logs nothing until its first step
is done). They are loaded or compiled while the
cores are built, before the link and the pinning (``--cold`` rounds check that nothing compiles
afterwards: a compile inside a step is a stall both ends report).
"""

from __future__ import annotations

import argparse
import os
import re
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections import Counter
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
# a busy CPU that stops by itself once its parent (this bench) is gone, however it ended
BUSY_LOOP = ("import os\np = os.getppid()\nwhile os.getppid() == p:\n"
             "    for _ in range(200000):\n        pass\n")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Child:
    """A process whose output lines are read with their arrival times."""

    def __init__(self, argv: list[str], env: dict | None = None):
        self.p = subprocess.Popen(argv, cwd=ROOT, stdout=subprocess.PIPE,
                                  stderr=subprocess.STDOUT, text=True,
                                  env=dict(os.environ, PYTHONUNBUFFERED="1", **(env or {})))
        self.lines: list[tuple[float, str]] = []
        self.t = threading.Thread(target=self._read, daemon=True)
        self.t.start()

    def _read(self) -> None:
        for line in self.p.stdout:
            self.lines.append((time.monotonic(), line.rstrip("\n")))

    def first(self, fragment: str) -> float | None:
        return next((t for t, line in list(self.lines) if fragment in line), None)

    def text(self) -> str:
        return "\n".join(line for _, line in self.lines)

    def stop(self) -> None:
        if self.p.poll() is None:
            self.p.kill()
        self.p.wait(10)
        self.t.join(2)


def one_round(sim_s: float, stall_s: float, env: dict | None = None,
              start_s: float = 180.0) -> dict:
    port = free_port()
    py = sys.executable
    sim = Child([py, "-m", "sitl.server", "--scenario", "hover", "--duration", str(sim_s),
                 "--port", str(port)], env)
    t0 = time.monotonic()
    while (sim.first("listening") is None and sim.p.poll() is None
           and time.monotonic() - t0 < start_s):
        time.sleep(0.01)
    t_ap = time.monotonic()
    ap = Child([py, "-m", "autopilot.server", "--scenario", "hover", "--sim-port", str(port),
                "--once", "--no-gcs"], env)
    out = {"stall": None}
    try:
        while True:
            now = time.monotonic()
            t_conn = ap.first("connected to the simulator")
            t_lock = sim.first("lockstep on")
            if sim.p.poll() is not None and ap.p.poll() is not None:
                break
            if t_conn is not None and t_lock is None and now - t_conn > stall_s:
                out["stall"] = f"no lockstep {stall_s:g} s after the autopilot connected"
                break
            if t_conn is None and now - t_ap > start_s:  # start-up (imports, kernels) too slow
                out["stall"] = f"the autopilot did not connect within {start_s:g} s"
                break
            if t_lock is not None and now - t_lock > stall_s + sim_s * 10:
                out["stall"] = "lockstep on, but the run did not end"
                break
            time.sleep(0.01)
    finally:
        sim.stop()
        ap.stop()
    t_lock, t_end = sim.first("lockstep on"), sim.first("simulated in")
    out["to_lockstep"] = None if t_lock is None else t_lock - t_ap
    out["to_end"] = None if t_end is None else t_end - t_ap
    both = sim.text() + "\n" + ap.text()
    if "paired with the" in both:
        out["placement"] = "paired" if both.count("paired with the") == 2 else "one end paired"
    else:
        out["placement"] = next((line.split(": ", 1)[1] for _, line in ap.lines + sim.lines
                                 if "not pairing" in line), "not paired, no reason given")
    out["logs"] = f"--- sitl\n{sim.text()}\n--- autopilot\n{ap.text()}\n"
    out["rc"] = (sim.p.returncode, ap.p.returncode)
    m_sim = re.search(r"timeouts \d+, stalls (\d+)", sim.text())
    m_ap = re.search(r"sim link stalls (\d+)", ap.text())
    out["stalls"] = (int(m_sim.group(1)) if m_sim else 0) + (int(m_ap.group(1)) if m_ap else 0)
    return out


def _interrupt(signum, frame):
    raise KeyboardInterrupt


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rounds", type=int, default=200)
    ap.add_argument("--load", type=int, default=os.cpu_count() or 2,
                    help="busy processes for the whole bench (default one per CPU)")
    ap.add_argument("--sim-seconds", type=float, default=1.0)
    ap.add_argument("--stall-s", type=float, default=20.0)
    ap.add_argument("--out", type=Path, default=None, help="where the logs of stalls go")
    ap.add_argument("--cold", type=int, default=0, metavar="N",
                    help="the first N rounds on an empty numba cache each (everything compiles "
                         "before the link; nothing may compile after it)")
    args = ap.parse_args(argv)
    signal.signal(signal.SIGTERM, _interrupt)  # a `timeout` still gets the summary
    out = args.out or Path(tempfile.mkdtemp(prefix="pairing-"))
    out.mkdir(parents=True, exist_ok=True)
    load = [subprocess.Popen([sys.executable, "-c", BUSY_LOOP]) for _ in range(max(0, args.load))]
    rows, stalls, placements, bad_rc, waits = [], 0, Counter(), 0, 0
    wall0 = time.monotonic()
    try:
        for k in range(args.rounds):
            env = ({"NUMBA_CACHE_DIR": tempfile.mkdtemp(prefix="numba-", dir=out)}
                   if k < args.cold else None)
            r = one_round(args.sim_seconds, args.stall_s, env)
            waits += r["stalls"]
            placements[r["placement"]] += 1
            if r["stall"] is not None:
                stalls += 1
                (out / f"stall-{k:04d}.log").write_text(r["stall"] + "\n" + r["logs"])
            elif r["rc"] != (0, 0):
                bad_rc += 1
                (out / f"exit-{k:04d}.log").write_text(f"exit codes {r['rc']}\n" + r["logs"])
            else:
                rows.append((r["to_lockstep"], r["to_end"]))
            print(f"round {k + 1}/{args.rounds}: "
                  + (f"STALL ({r['stall']})" if r["stall"] else
                     f"lockstep after {r['to_lockstep']:.2f} s, end {r['to_end']:.2f} s"
                     if r["to_end"] is not None else f"exit codes {r['rc']}")
                  + f", {r['placement']}", flush=True)
    except KeyboardInterrupt:
        pass
    finally:
        for p in load:
            p.kill()
            p.wait()
    n = len(rows) + stalls + bad_rc
    print(f"\n{n} start-ups with --pair auto, {args.load} busy processes, "
          f"{time.monotonic() - wall0:.0f} s wall; logs of failures in {out}")
    print(f"{'stalls':<28}{stalls}")
    print(f"{'other failures (exit code)':<28}{bad_rc}")
    print(f"{'lockstep waits > 0.5 s':<28}{waits}  (stalls waited out, sitl + autopilot)")
    for what, count in placements.most_common():
        label = f"placement: {what}"
        print(f"{label:<28}{count}" if len(label) < 28 else f"{label}: {count}")
    if rows:
        a = np.array(rows, dtype=float)
        for j, name in enumerate(("to lockstep", "to the end")):
            print(f"{'s from start, ' + name:<28}median {np.median(a[:, j]):.2f}, "
                  f"p90 {np.quantile(a[:, j], 0.9):.2f}, max {a[:, j].max():.2f}")
    return 0 if stalls == 0 and bad_rc == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
