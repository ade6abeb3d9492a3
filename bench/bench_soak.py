"""Soak: the stack's processes at full speed for a long simulated time, each one's memory flat.

Starts what ``glmav-stack up`` starts for one vehicle on the UDP transport (``glmav-sitl``,
``glmav-autopilot`` pinned with it to one CPU, ``glmav-gcs log`` on the ground-station port), with
the same arguments but as vehicle instance K >= 100 with free ports (4560 + K, 14550 + K, ...; the
default ports may be held by tests), hover at ``--speed 0`` for ``--sim-minutes`` simulated
minutes (60 by default). It reads the simulated time from the tail of the logger's
``flight.tlog`` (ATTITUDE.time_boot_ms) and, every simulated minute, prints the resident memory
(VmRSS) of each process. Meanwhile ``--churn`` one-shot clients a second (default 5) each send
one HEARTBEAT to the vehicle's scripts port (UDP 14580 + K) from a new UDP port, as 1000 runs of a
pymavlink ``udpout:`` script would: they must neither grow the autopilot nor slow the
lockstep. At the end: each process's RSS slope after ``--warmup-minutes`` (least squares,
MB per simulated hour; target <= 1), the lockstep factor the simulator reports, and a figure
``soak.png`` in ``--out``.

    .venv/bin/python bench/bench_soak.py                    # 1 simulated hour (~12-15 min wall)
    .venv/bin/python bench/bench_soak.py --sim-minutes 15   # shorter
    .venv/bin/python bench/bench_soak.py --truth-log        # with the streamed truth log
    .venv/bin/python bench/bench_soak.py --load             # every CPU kept busy meanwhile

``--load [N]`` runs N busy processes (default: one per CPU) for the whole soak, as a machine
that builds or tests while it flies: lockstep must bend the wall clock only, so the summary
counts the sim-link stalls each process waited out, the link failsafes ("watchdog trips") and
the landings (EXTENDED_SYS_STATE leaving IN_AIR) in the logger's telemetry: both of the
latter must stay 0. The load processes end with the bench (each watches its parent).
"""

from __future__ import annotations

import argparse
import os
import re
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from pymavlink.dialects.v20 import common as M

from glmav.mav.links import (
    API_LOCAL_PORT,
    API_REMOTE_PORT,
    GCS_LOCAL_PORT,
    GCS_REMOTE_PORT,
    SIM_TCP_PORT,
)
from glmav.process import cpu_for_instance

ROOT = Path(__file__).resolve().parents[1]
TARGET_MB_PER_H = 1.0
ROLES = ("sitl", "autopilot", "logger")


def rss_mb(pid: int) -> float:
    """Resident set size of ``pid`` in MB (NaN once it is gone)."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return float("nan")


def ports_free(k: int) -> bool:
    """True when every port of vehicle instance ``k`` is free on loopback."""
    for kind, base in (("tcp", SIM_TCP_PORT), ("udp", GCS_REMOTE_PORT), ("udp", API_REMOTE_PORT),
                       ("udp", GCS_LOCAL_PORT), ("udp", API_LOCAL_PORT)):
        s = socket.socket(type=socket.SOCK_STREAM if kind == "tcp" else socket.SOCK_DGRAM)
        try:
            s.bind(("127.0.0.1", base + k))
        except OSError:
            return False
        finally:
            s.close()
    return True


def start_vehicle(k: int, run_dir: Path, sim_s: float, truth: bool) -> dict[str, subprocess.Popen]:
    """glmav-stack's udp plan for one vehicle, as instance ``k`` (see gcs_tools.stack.stack)."""
    py = sys.executable
    pin = ["--cpu", str(cpu_for_instance(0))]
    sim = [py, "-m", "sitl.server", "--scenario", "hover", "--instance", str(k), "--speed", "0",
           "--duration", str(sim_s), *pin]
    if truth:
        sim += ["--truth-log", str(run_dir / "truth-0.npy")]
    ap = [py, "-m", "autopilot.server", "--scenario", "hover", "--preset", "robust",
          "--instance", str(k), "--once", *pin]
    lg = [py, "-m", "gcs_tools.logs.logger", "--out", str(run_dir / "flight.tlog"),
          "--connect", f"udpin:127.0.0.1:{GCS_REMOTE_PORT + k}"]
    procs = {}
    for role, argv in (("logger", lg), ("sitl", sim), ("autopilot", ap)):  # the stack's order
        log = (run_dir / f"{role}.log").open("w")
        procs[role] = subprocess.Popen(argv, cwd=ROOT, stdout=log, stderr=subprocess.STDOUT)
    return procs


class SimClock:
    """The vehicle's simulated time: the newest ATTITUDE.time_boot_ms near the end of the
    logger's .tlog (read from its last ``tail_bytes``; no port of its own)."""

    def __init__(self, tlog: Path, tail_bytes: int = 8192):
        self.tlog, self.tail_bytes = tlog, tail_bytes
        self.t_s = 0.0

    def update(self) -> float:
        try:
            with self.tlog.open("rb") as f:
                f.seek(0, 2)
                f.seek(max(0, f.tell() - self.tail_bytes))
                data = f.read()
        except OSError:
            return self.t_s
        mav = M.MAVLink(None)
        mav.robust_parsing = True
        try:
            msgs = mav.parse_buffer(data) or []
        except M.MAVError:
            msgs = []
        for m in msgs:
            if m.get_type() == "ATTITUDE":
                self.t_s = max(self.t_s, m.time_boot_ms * 1e-3)
        return self.t_s


class Churn:
    """``rate_hz`` one-shot clients a second: one HEARTBEAT each, from a new UDP port."""

    def __init__(self, rate_hz: float, port: int):
        self.rate_hz, self.port, self.sent = rate_hz, port, 0
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        mav = M.MAVLink(None, srcSystem=255, srcComponent=190)
        self.frame = M.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3).pack(mav)

    def _run(self) -> None:
        while self.rate_hz > 0 and not self.stop.wait(1.0 / self.rate_hz):
            with socket.socket(type=socket.SOCK_DGRAM) as s:
                s.sendto(self.frame, ("127.0.0.1", self.port))
            self.sent += 1


# a busy CPU that stops by itself once its parent (this bench) is gone, however it ended
BUSY_LOOP = ("import os\np = os.getppid()\nwhile os.getppid() == p:\n"
             "    for _ in range(200000):\n        pass\n")


def start_load(n: int) -> list[subprocess.Popen]:
    return [subprocess.Popen([sys.executable, "-c", BUSY_LOOP]) for _ in range(n)]


def landings(tlog: Path) -> int:
    """How often the vehicle left the air: EXTENDED_SYS_STATE.landed_state going from IN_AIR to
    anything else (telemetry follows simulated time, so none comes after the run's end)."""
    from gcs_tools.logs.tlog import read_tlog_set

    records, _ = read_tlog_set(tlog)
    count, was_in_air = 0, False
    for r in records:
        if r.msgid != M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE:
            continue
        in_air = M.MAVLink_extended_sys_state_message.unpacker.unpack(
            bytes(r.payload).ljust(2, b"\0")[:2])[1] == M.MAV_LANDED_STATE_IN_AIR
        count += was_in_air and not in_air
        was_in_air = in_air
    return count


def watchdog_trips(ap_log: str, sim_ended: bool) -> int:
    """The autopilot's sim-link failsafes ("safe state"), without the run's own end: the
    simulator closes the link when its duration is over."""
    lines = [line for line in ap_log.splitlines() if "safe state" in line]
    if sim_ended and lines and "sim link lost" in lines[-1]:
        lines.pop()
    return len(lines)


def slope_mb_per_h(t_min: np.ndarray, rss: np.ndarray, warmup_min: float) -> float:
    """Least-squares slope of RSS over simulated time after the warm-up, MB per hour."""
    keep = (t_min >= warmup_min) & np.isfinite(rss)
    if keep.sum() < 2:
        return float("nan")
    return float(np.polyfit(t_min[keep], rss[keep], 1)[0] * 60.0)


def plot(path: Path, t_min, table: dict[str, list[float]], warmup_min: float) -> Path:
    fig = Figure(figsize=(8.0, 4.5))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    for role in ROLES:
        ax.plot(t_min, table[role], marker=".", label=role)
    ax.axvline(warmup_min, color="0.6", linestyle="--", label="end of warm-up")
    ax.set_xlabel("simulated time (min)")
    ax.set_ylabel("RSS (MB)")
    ax.set_title("soak at full speed: resident memory per process")
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig.savefig(path, dpi=110)
    return path


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sim-minutes", type=float, default=60.0, help="simulated duration")
    ap.add_argument("--warmup-minutes", type=float, default=3.0,
                    help="simulated minutes left out of the slope")
    ap.add_argument("--churn", type=float, default=5.0,
                    help="one-shot UDP clients per wall second (0: none)")
    ap.add_argument("--truth-log", action="store_true", help="the simulator streams its truth")
    ap.add_argument("--out", type=Path, default=None, help="figure and run directory")
    ap.add_argument("--load", type=int, nargs="?", const=os.cpu_count() or 2, default=0,
                    metavar="N", help="N busy processes during the soak (alone: one per CPU)")
    args = ap.parse_args(argv)
    if not args.sim_minutes > args.warmup_minutes + 1:
        print("bench_soak: --sim-minutes must exceed --warmup-minutes by > 1", file=sys.stderr)
        return 2
    k = next((k for k in range(100, 200) if ports_free(k)), None)
    if k is None:
        print("bench_soak: no free vehicle instance in 100..199", file=sys.stderr)
        return 1
    out = args.out or Path(tempfile.mkdtemp(prefix="soak-"))
    run_dir = out / "run"
    run_dir.mkdir(parents=True, exist_ok=True)
    clock = SimClock(run_dir / "flight.tlog")
    load = start_load(max(0, args.load))
    procs = start_vehicle(k, run_dir, args.sim_minutes * 60.0, args.truth_log)
    sim = procs["sitl"]
    churn = Churn(args.churn, API_LOCAL_PORT + k)
    churn.thread.start()
    t_rows: list[float] = []
    table: dict[str, list[float]] = {r: [] for r in ROLES}
    print(f"soak: {args.sim_minutes:g} simulated min at full speed (vehicle instance {k}), churn "
          f"{args.churn:g} clients/s, truth log {'on' if args.truth_log else 'off'}, "
          f"{len(load)} busy processes; {run_dir}")
    print(f"{'sim min':>8} {'wall s':>8}" + "".join(f"{r:>11}" for r in ROLES) + "  (RSS MB)")
    wall0 = time.perf_counter()
    next_min = 0.0
    try:
        while sim.poll() is None:
            t_min = clock.update() / 60.0
            if t_min >= next_min and clock.t_s > 0.0:
                t_rows.append(t_min)
                for r in ROLES:
                    table[r].append(rss_mb(procs[r].pid))
                print(f"{t_min:8.2f} {time.perf_counter() - wall0:8.1f}"
                      + "".join(f"{table[r][-1]:11.1f}" for r in ROLES), flush=True)
                next_min = np.floor(t_min) + 1.0
            time.sleep(0.5)
    except KeyboardInterrupt:
        sim.terminate()
    finally:
        churn.stop.set()
        sim.wait(60)
        rc_ap = procs["autopilot"].wait(30)  # --once: it leaves with the simulator
        procs["logger"].terminate()
        procs["logger"].wait(10)
        for p in load:
            p.kill()
            p.wait()
    wall = time.perf_counter() - wall0
    sim_text = (run_dir / "sitl.log").read_text()
    m = re.search(r"real-time factor ([\d.]+) in lockstep", sim_text)
    lat = re.search(r"latency median (\d+) us, p99 (\d+) us", sim_text)
    t = np.array(t_rows)
    print(f"\nsimulator exit {sim.returncode}, autopilot {rc_ap} after {wall:.0f} s wall; "
          f"{churn.sent} one-shot clients; lockstep {m.group(1) if m else '?'}x real time"
          + (f", latency median {lat.group(1)} us, p99 {lat.group(2)} us" if lat else ""))
    ap_text = (run_dir / "autopilot.log").read_text()
    trips = watchdog_trips(ap_text, sim.returncode == 0)
    landed = landings(run_dir / "flight.tlog")
    sim_stalls = re.search(r"timeouts \d+, stalls (\d+)", sim_text)
    ap_stalls = re.search(r"sim link stalls (\d+)", ap_text)
    print(f"\n{'sim-link stalls waited out (sitl / autopilot)':<48}"
          f"{sim_stalls.group(1) if sim_stalls else '?'} / "
          f"{ap_stalls.group(1) if ap_stalls else '?'}")
    print(f"{'watchdog trips (sim-link failsafes)':<48}{trips}  (target 0)")
    print(f"{'landings before the end':<48}{landed}  (target 0)")
    if sim.returncode != 0:
        print(sim_text[-2000:], file=sys.stderr)
    print(f"\n{'process':<13}{'RSS start':>10}{'RSS end':>10}{'slope MB/h':>12}  "
          f"(after {args.warmup_minutes:g} simulated min; target <= {TARGET_MB_PER_H:g})")
    ok = sim.returncode == 0 and t.size > 2 and trips == 0 and landed == 0
    for r in ROLES:
        a = np.array(table[r])
        s = slope_mb_per_h(t, a, args.warmup_minutes)
        good = s <= TARGET_MB_PER_H
        ok = ok and good
        print(f"{r:<13}{a[0] if a.size else np.nan:10.1f}{a[-1] if a.size else np.nan:10.1f}"
              f"{s:12.2f}  {'ok' if good else 'OVER'}")
    if t.size:
        print(f"figure: {plot(out / 'soak.png', t, table, args.warmup_minutes)}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
