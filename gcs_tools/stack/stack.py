"""``glmav-stack up``: sitl + autopilot per vehicle and one logger, as supervised processes.

The same services as ``docker/compose.yaml``, on this machine. Each run gets a directory
``runs/<timestamp>/`` with ``flight.tlog``, the processes' logs and (with ``--review``) the
figures, ``report.html`` and ``metrics.json``; ``--truth-log`` adds each simulator's ground truth
(``truth-<i>.npy``, streamed: memory stays flat, the file grows 634 MB per simulated hour at
1 kHz).
While it runs, one progress line (simulated time, real-time factor, mode per vehicle, read from
the logger's ``flight.tlog`` as it grows: :class:`TlogTail`, :func:`format_progress`) is
refreshed in place on a terminal, or printed every PROGRESS_PLAIN_S of wall time otherwise (and
once at the end); ``--no-log`` shows the wall time only. An interactive world (``ground``,
``hover``) runs until Ctrl-C unless ``--duration`` is given.
Ctrl-C or the end of the simulated flight shuts everything down cleanly; if a service dies, the
others are stopped and the exit code says which (10 + index in the order sitl-0, autopilot-0,
sitl-1, ..., logger[, bridge, router]).

Vehicle i has system id 1 + i (``--instance i``): N vehicles get N distinct sysids by
construction. ``--transport udp`` (default) uses PX4's port plan (sim TCP 4560 + i, GCS UDP
14550 + i / 14540 + i). ``--transport zenoh``: the stack starts one ``glmav-router`` on
``--zenoh-port``; each sim link is a direct zenoh peer-to-peer connection (the simulator listens
on a free loopback port, its autopilot connects to it), so it never depends on the router; the
ground-station side (autopilots' MAVLink, the logger, and a ``glmav-gcs bridge`` to UDP
``--bridge-udp`` ports, 14550 and 14540 by default, for QGC / pymavlink) are zenoh clients of the
router: deterministic routing (peers that join a router at the same moment do not always find
each other by gossip with zenoh 1.10), and a router restart only pauses telemetry while the
vehicles keep flying.

    glmav-stack up --scenario scenario2 --preset robust --review
    glmav-stack up --scenario scenario2 --controller pid --review   # any registered control law
    glmav-stack up --transport zenoh --vehicles 3 --speed 1
"""

from __future__ import annotations

import argparse
import datetime as _dt
import math
import signal
import socket
import struct
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import NamedTuple

from autopilot.control import registry
from autopilot.vehicle import load_nominal_vehicle
from glmav import process_args
from glmav.home import parse_home
from glmav.mav.links import API_REMOTE_PORT, GCS_REMOTE_PORT, SIM_TCP_PORT
from glmav.mav.zenoh_config import DEFAULT_ZENOH_PORT
from glmav.process import Stop, cpu_for_instance, stop_on_signals
from glmav.px4_modes import name_of_custom

EXIT_SERVICE_BASE = 10
PROGRESS_TTY_S = 0.5  # a terminal's progress line is refreshed this often (wall s)
PROGRESS_PLAIN_S = 10.0  # otherwise a plain line this often (wall s)
AUTOPILOT_PRESET = "robust"  # the paper-law gains the stack's autopilots fly without --preset


class Service:
    def __init__(self, name: str, argv: list[str], log_path: Path):
        self.name, self.argv, self.log_path = name, argv, log_path
        self.proc: subprocess.Popen | None = None
        self._log = None

    def start(self) -> None:
        self._log = self.log_path.open("w")
        self.proc = subprocess.Popen(self.argv, stdout=self._log, stderr=subprocess.STDOUT)

    def poll(self) -> int | None:
        return None if self.proc is None else self.proc.poll()

    def stop(self, timeout: float = 5.0) -> None:
        p = self.proc
        if p is not None and p.poll() is None:
            p.send_signal(signal.SIGTERM)
            try:
                p.wait(timeout)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        if self._log is not None:
            self._log.close()
            self._log = None


def free_loopback_ports(n: int) -> list[int]:
    """``n`` distinct free TCP ports on 127.0.0.1: all bound at once before any is released
    (one bound and released at a time, the kernel may hand the same port out twice)."""
    socks = [socket.socket() for _ in range(n)]
    try:
        for s in socks:
            s.bind(("127.0.0.1", 0))
        return [s.getsockname()[1] for s in socks]
    finally:
        for s in socks:
            s.close()


def zenoh_bus(args) -> str:
    """The connection string of the ground-station side of a zenoh stack (router clients)."""
    return f"zenoh:?mode=client&connect=tcp/127.0.0.1:{args.zenoh_port}"


def plan_services(args, run_dir: Path) -> list[Service]:
    """The services of the run, vehicle i with ``--instance k`` = ``--first-instance`` + i
    (sysid 1 + k, ports + k). For zenoh, ``args.sim_ports`` (one free port per vehicle) is
    filled in."""
    py = sys.executable
    out: list[Service] = []
    zen = args.transport == "zenoh"
    if zen:
        args.sim_ports = free_loopback_ports(args.vehicles)
    home = ["--home", args.home] if args.home is not None else []  # the same for both sides
    for i in range(args.vehicles):
        # a lockstep pair never runs both at once: one CPU per pair (glmav.process). Not for
        # zenoh: its I/O threads need a CPU of their own (pinned 1.1-1.3x vs 1.3x unpinned)
        pin = [] if args.no_pin or zen else ["--cpu", str(cpu_for_instance(i))]
        k = args.first_instance + i
        sim = [py, "-m", "sitl.server", "--scenario", args.scenario, "--instance", str(k),
               "--speed", str(args.speed)]
        if args.truth_log:
            sim += ["--truth-log", str(run_dir / f"truth-{i}.npy")]
        if args.duration is not None:
            sim += ["--duration", str(args.duration)]
        sim += home
        if zen:
            sim += ["--link", f"zenoh:?listen=tcp/127.0.0.1:{args.sim_ports[i]}"]
        sim += pin
        out.append(Service(f"sitl-{i}", sim, run_dir / f"sitl-{i}.log"))
        ap = [py, "-m", "autopilot.server", "--scenario", args.scenario, *home, "--instance",
              str(k), "--once", *pin]
        if args.controller is not None:
            ap += ["--controller", args.controller]
        if args.preset is not None or args.controller is None:
            ap += ["--preset", AUTOPILOT_PRESET if args.preset is None else args.preset]
        if zen:
            ap += ["--sim", f"zenoh:?connect=tcp/127.0.0.1:{args.sim_ports[i]}",
                   "--gcs", zenoh_bus(args)]
        out.append(Service(f"autopilot-{i}", ap, run_dir / f"autopilot-{i}.log"))
    if not args.no_log:
        lg = [py, "-m", "gcs_tools.logs.logger", "--out", str(run_dir / "flight.tlog")]
        if zen:
            lg += ["--connect", zenoh_bus(args)]
        else:
            for i in range(args.vehicles):
                lg += ["--connect",
                       f"udpin:127.0.0.1:{GCS_REMOTE_PORT + args.first_instance + i}"]
        out.append(Service("logger", lg, run_dir / "logger.log"))
    if zen and not args.no_bridge:
        br = [py, "-m", "gcs_tools.stack.bridge", "--zenoh", zenoh_bus(args)]
        for port in args.bridge_udp or (GCS_REMOTE_PORT, API_REMOTE_PORT):
            br += ["--udp", str(port)]
        out.append(Service("bridge", br, run_dir / "bridge.log"))
    if zen:
        rt = [py, "-m", "gcs_tools.stack.router", "--listen", f"tcp/127.0.0.1:{args.zenoh_port}"]
        out.append(Service("router", rt, run_dir / "router.log"))
    return out


def wait_listening(port: int, timeout: float) -> bool:
    """True once something accepts TCP connections on loopback ``port`` (within ``timeout``)."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        try:
            socket.create_connection(("127.0.0.1", port), timeout=0.2).close()
            return True
        except OSError:
            time.sleep(0.05)
    return False


def print_plan(args, run_dir: Path) -> None:
    print(f"glmav-stack: run directory {run_dir}")
    if args.transport == "udp":
        for k in range(args.first_instance, args.first_instance + args.vehicles):
            print(f"  vehicle {k + 1}: sim tcp 127.0.0.1:{SIM_TCP_PORT + k}, ground station udp "
                  f"{GCS_REMOTE_PORT + k}, scripts/MAVSDK udp {API_REMOTE_PORT + k}")
        return
    for i in range(args.vehicles):
        k = args.first_instance + i
        print(f"  vehicle {k + 1}: sim zenoh peer-to-peer tcp/127.0.0.1:{args.sim_ports[i]}, "
              f"MAVLink zenoh glmav/{k + 1}/mavlink/out and .../in")
    print(f"  zenoh: {zenoh_bus(args)} (glmav-router on tcp/127.0.0.1:{args.zenoh_port})")
    if not args.no_bridge:
        ports = args.bridge_udp or (GCS_REMOTE_PORT, API_REMOTE_PORT)
        print(f"  UDP (glmav-gcs bridge): QGroundControl / pymavlink on udp "
              f"{', '.join(str(p) for p in ports)} (all vehicles)")


class VehicleStatus(NamedTuple):
    t_s: float  # the vehicle's clock (time_boot_ms: the simulator's time), NaN before any
    mode: str  # its HEARTBEAT's PX4 mode name, "" before any


# what the progress line reads from the log: HEARTBEAT and three streams' time_boot_ms
_HEARTBEAT, _TIMED = 0, frozenset((30, 32, 33))  # ATTITUDE, LOCAL_POSITION_NED, GLOBAL_POS..
_MAV_TYPE_GCS, _MAV_AUTOPILOT_INVALID = 6, 8


class TlogTail:
    """The vehicles' clock and mode from a growing ``.tlog`` (gcs_tools.logs.tlog's format),
    reading only what was appended since the last :meth:`poll`. No CRC check: a display. A
    HEARTBEAT from a ground station or a simulator (autopilot MAV_AUTOPILOT_INVALID) is not a
    vehicle's."""

    def __init__(self, path: Path):
        self.path = path
        self.vehicles: dict[int, VehicleStatus] = {}
        self._pos = 0
        self._rest = b""

    def poll(self) -> dict[int, VehicleStatus]:
        try:
            with self.path.open("rb") as f:
                f.seek(self._pos)
                data = f.read()
        except OSError:  # not written yet
            return self.vehicles
        self._pos += len(data)
        self.feed(data)
        return self.vehicles

    def feed(self, data: bytes) -> None:
        """Records in any chunks (a record cut at the end waits for the rest)."""
        buf = self._rest + data if self._rest else data
        i, n = 0, len(buf)
        while i + 8 < n:
            j = i + 8  # the 8-byte timestamp, then the frame
            magic = buf[j]
            if magic == 0xFD:
                if j + 10 > n:
                    break
                length = 12 + buf[j + 1] + (13 if buf[j + 2] & 1 else 0)
                sysid, msgid = buf[j + 5], int.from_bytes(buf[j + 7:j + 10], "little")
                payload = buf[j + 10:j + 10 + buf[j + 1]]
            elif magic == 0xFE:
                if j + 6 > n:
                    break
                length = 8 + buf[j + 1]
                sysid, msgid = buf[j + 3], buf[j + 5]
                payload = buf[j + 6:j + 6 + buf[j + 1]]
            else:  # not a record: look for the next frame
                i += 1
                continue
            if j + length > n:
                break
            self._see(sysid, msgid, bytes(payload))
            i = j + length
        self._rest = bytes(buf[i:])

    def _see(self, sysid: int, msgid: int, payload: bytes) -> None:
        if msgid == _HEARTBEAT:
            p = payload + bytes(9 - min(len(payload), 9))
            custom, mav_type, autopilot = struct.unpack_from("<IBB", p)
            if mav_type == _MAV_TYPE_GCS or autopilot == _MAV_AUTOPILOT_INVALID:
                return
            old = self.vehicles.get(sysid, VehicleStatus(math.nan, ""))
            mode = name_of_custom(custom) or f"mode {custom}"
            self.vehicles[sysid] = old._replace(mode=mode)
        elif msgid in _TIMED:
            p = payload + bytes(4 - min(len(payload), 4))
            t = struct.unpack_from("<I", p)[0] * 1e-3
            old = self.vehicles.get(sysid, VehicleStatus(math.nan, ""))
            if not t < old.t_s:  # the newest time (NaN at first)
                self.vehicles[sysid] = old._replace(t_s=t)


def format_progress(wall_s: float, vehicles: dict[int, VehicleStatus],
                    rtf: float = math.nan) -> str:
    """One progress line: wall time, the simulated time (the slowest vehicle's), the real-time
    factor ``rtf`` (simulated over wall seconds, NaN: not known yet) and each vehicle's mode by
    system id."""
    head = f"glmav-stack: {wall_s:6.1f} s wall"
    times = [v.t_s for v in vehicles.values() if math.isfinite(v.t_s)]
    if not times:
        return head + ", waiting for telemetry"
    factor = f"{rtf:5.1f}x real time" if math.isfinite(rtf) else "    ?x real time"
    modes = ", ".join(f"sysid {k} {vehicles[k].mode or '?'}" for k in sorted(vehicles))
    return f"{head}, t = {min(times):7.1f} s simulated, {factor} | {modes}"


class ProgressLine:
    """Shows :func:`format_progress` of a :class:`TlogTail` (None: wall time only) on
    ``stream``: refreshed in place on a terminal, a plain line every ``plain_s`` otherwise;
    the real-time factor over the last refresh (the first line's: over the run so far, so that a
    run shorter than one interval still shows one)."""

    def __init__(self, tail: TlogTail | None, stream=None, *, tty: bool | None = None,
                 plain_s: float = PROGRESS_PLAIN_S, clock: Callable[[], float] = time.monotonic):
        self.tail, self.stream = tail, sys.stdout if stream is None else stream
        self.tty = self.stream.isatty() if tty is None else tty
        self.every_s = PROGRESS_TTY_S if self.tty else plain_s
        self.clock = clock
        self.t0 = clock()
        self._next = self.t0 if self.tty else self.t0 + self.every_s
        self._last: tuple[float, float] | None = None  # (wall, simulated) of the last line
        self._rtf = math.nan
        self._width = 0

    def _line(self, now: float) -> str:
        vehicles = self.tail.poll() if self.tail is not None else {}
        times = [v.t_s for v in vehicles.values() if math.isfinite(v.t_s)]
        if times:
            t = min(times)
            if self._last is not None and now > self._last[0]:
                self._rtf = (t - self._last[1]) / (now - self._last[0])
            elif self._last is None and now > self.t0:  # the first line: over the run so far
                self._rtf = t / (now - self.t0)
            self._last = (now, t)
        return format_progress(now - self.t0, vehicles, self._rtf)

    def tick(self) -> None:
        now = self.clock()
        if now < self._next:
            return
        self._next = now + self.every_s
        self._show(self._line(now))

    def _show(self, line: str) -> None:
        if self.tty:
            pad = " " * max(0, self._width - len(line))
            self._width = len(line)
            print(f"\r{line}{pad}", end="", file=self.stream, flush=True)
        else:
            print(line, file=self.stream, flush=True)

    def close(self) -> None:
        """The last line (always printed), then the terminal's line is ended."""
        self._show(self._line(self.clock()))
        if self.tty:
            print(file=self.stream, flush=True)


def supervise(services: list[Service], poll_s: float = 0.1,
              on_tick: Callable[[], None] | None = None) -> tuple[int, str]:
    """Run until every simulator finished (0, "done"), a service failed (code, name), or a
    signal arrived (0, "interrupted"); ``on_tick`` after each look (the progress line)."""
    sims = [s for s in services if s.name.startswith("sitl-")]
    try:
        while True:
            for k, s in enumerate(services):
                rc = s.poll()
                if rc is not None and rc != 0:
                    return EXIT_SERVICE_BASE + k, f"{s.name} exited with code {rc}"
            if all(s.poll() == 0 for s in sims):
                return 0, "done"
            if on_tick is not None:
                on_tick()
            time.sleep(poll_s)
    except Stop:
        return 0, "interrupted"


def limit_violations(metrics: dict, limits: dict[str, float]) -> list[str]:
    """The ``KEY<=VALUE`` bounds a metrics dict breaks (NaN breaks any bound)."""
    bad = []
    for key, bound in limits.items():
        v = metrics.get(key)
        if v is None or not v <= bound:
            bad.append(f"{key} = {v} > {bound}")
    return bad


def review_run(run_dir: Path, limits: dict[str, float]):
    """Review the run's log; exit code 1 when a --limit is violated."""
    from gcs_tools.logs.review import review


    res = review(run_dir / "flight.tlog", run_dir, write_json=True,
                 limits=load_nominal_vehicle())
    bad = {i: limit_violations(m, limits) for i, m in res.metrics.items()}
    return (0 if not any(bad.values()) else 1), res, bad


def parse_limits(items: list[str]) -> dict[str, float]:
    out = {}
    for item in items:
        key, sep, val = item.partition("<=")
        try:
            out[key.strip()] = float(val)
        except ValueError:
            sep = ""
        if not sep:
            raise ValueError(f"--limit: expected KEY<=VALUE, got {item!r}")
    return out


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="glmav-stack", description=__doc__.split("\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    up = sub.add_parser("up", help="start the stack")
    up.add_argument("--scenario", default="scenario2")
    process_args.add_home(up)
    process_args.add_law(up, registry.names(), default_preset=AUTOPILOT_PRESET)
    up.add_argument("--speed", type=float, default=0.0, help="0 = as fast as possible")
    up.add_argument("--vehicles", type=int, default=1)
    up.add_argument("--first-instance", type=int, default=0, metavar="K",
                    help="vehicle i runs as instance K + i (sysid 1 + K + i, PX4 ports + K + i); "
                         "default 0")
    up.add_argument("--transport", choices=("udp", "zenoh"), default="udp",
                    help="udp: PX4 ports (default); zenoh: router + zenoh links + UDP bridge")
    up.add_argument("--zenoh-port", type=int, default=DEFAULT_ZENOH_PORT,
                    help="glmav-router port (zenoh)")
    up.add_argument("--bridge-udp", type=int, action="append", default=None, metavar="PORT",
                    help="UDP port the bridge sends to (repeatable; default 14550 and 14540)")
    up.add_argument("--no-bridge", action="store_true", help="zenoh: no UDP bridge")
    up.add_argument("--duration", type=float, default=None, help="simulated s")
    up.add_argument("--run-dir", type=Path, default=None, help="default runs/<timestamp>")
    up.add_argument("--no-log", action="store_true", help="no logger")
    up.add_argument("--truth-log", action="store_true",
                    help="each simulator streams its ground truth to truth-<i>.npy in the run "
                         "directory (sitl.truth; 634 MB per simulated hour at 1 kHz per vehicle, "
                         "so off by default: the review reads flight.tlog)")
    up.add_argument("--no-pin", action="store_true",
                    help="leave CPU placement to the scheduler (default with udp: each "
                         "sitl+autopilot pair on one CPU, pairs round the CPUs)")
    up.add_argument("--review", action="store_true", help="review the log when done")
    up.add_argument("--limit", action="append", default=[],
                    help="KEY<=VALUE pass/fail bound on a review metric (repeatable)")
    return ap


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        if not 1 <= args.vehicles <= 16:
            raise ValueError(f"--vehicles: must be in [1, 16], got {args.vehicles}")
        if not 0 <= args.first_instance <= 254 - args.vehicles:
            raise ValueError(f"--first-instance: must be in [0, {254 - args.vehicles}], "
                             f"got {args.first_instance}")
        if args.speed < 0:
            raise ValueError("--speed: must be >= 0")
        for p in [args.zenoh_port, *(args.bridge_udp or [])]:
            if not 0 < p < 65536:
                raise ValueError(f"bad port {p} (1-65535)")
        limits = parse_limits(args.limit)
        if args.controller is not None or args.preset is not None:
            registry.select(args.controller, args.preset)  # as glmav-autopilot will read them
        if args.home is not None:
            parse_home(args.home)
        from autopilot.navigation.flight_plan import load_flight_plan
        from sitl.scenario import load_scenario
        load_scenario(args.scenario)  # both parts, as the two processes will read them
        load_flight_plan(args.scenario)
    except ValueError as exc:
        print(f"glmav-stack: {exc}", file=sys.stderr)
        return 2
    stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    run_dir = args.run_dir or Path("runs") / stamp
    run_dir.mkdir(parents=True, exist_ok=True)
    services = plan_services(args, run_dir)
    stop_on_signals()
    print_plan(args, run_dir)
    sys.stdout.flush()
    first = [s for s in services if s.name == "router"]
    first += [s for s in services if s.name in ("logger", "bridge")]  # hear everything
    code, why = 0, ""
    wall0 = time.perf_counter()
    try:
        for s in first + [s for s in services if s not in first]:
            s.start()
            if s.name == "router" and not wait_listening(args.zenoh_port, 10.0):
                code, why = EXIT_SERVICE_BASE + services.index(s), "the router did not start"
                break
    except Stop:
        code, why = 0, "interrupted"
    if not why:
        progress = ProgressLine(None if args.no_log else TlogTail(run_dir / "flight.tlog"))
        try:
            code, why = supervise(services, on_tick=progress.tick)
        finally:
            progress.close()
    for s in services:  # autopilots leave by themselves (--once); logger, bridge, router on SIGTERM
        s.stop()
    print(f"glmav-stack: {why} after {time.perf_counter() - wall0:.1f} s wall")
    if code != 0:
        log = services[code - EXIT_SERVICE_BASE].log_path
        print(f"glmav-stack: see {log}", file=sys.stderr)
        return code
    if args.review and not args.no_log:
        rc, res, bad = review_run(run_dir, limits)
        keys = ("rms_position_error_m", "max_position_error_m", "settling_time_5pct_s",
                "rms_yaw_error_rad", "max_tilt_rad", "saturation_fraction", "duration_s")
        ids = sorted(res.metrics)
        print(f"{'metric':<24}" + "".join(f"{'sysid ' + str(i):>12}" for i in ids))
        for k in keys:
            print(f"{k:<24}" + "".join(f"{res.metrics[i].get(k, float('nan')):>12.4g}"
                                        for i in ids))
        for i in ids:
            if bad[i]:
                print(f"glmav-stack: sysid {i} fails: {'; '.join(bad[i])}", file=sys.stderr)
        print(f"report: {res.html}")
        return rc
    return 0


if __name__ == "__main__":
    sys.exit(main())
