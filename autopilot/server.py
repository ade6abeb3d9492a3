"""``glmav-autopilot``: the flight-controller process.

Connects to the simulator (TCP 4560 + i), answers every HIL_SENSOR with one
HIL_ACTUATOR_CONTROLS (``autopilot.runtime.AutopilotCore``), and serves ground stations on UDP
(see ``glmav.mav.links`` for the PX4 port plan). Its clock is the simulator's time_usec.

Sim-link faults: silence for more than ``--link-timeout`` s of wall time, or a dropped TCP link,
is reported (log line, STATUSTEXT), the flight logic is told (failsafe: safe state), and the
autopilot reconnects when the simulator returns.

    glmav-autopilot --scenario scenario2 --preset robust
"""

from __future__ import annotations

import argparse
import select
import signal
import sys
import time
from pathlib import Path

from autopilot.flight import TrajectoryFlight, scenario_trajectory
from autopilot.gains import load_gains
from autopilot.runtime import AutopilotCore
from glmav.config import ConfigError
from glmav.mav.codec import StreamParser
from glmav.mav.links import SIM_TCP_PORT, LinkClosed, TcpStream, tcp_connect
from glmav.params import load_vehicle
from sitl.scenario import load_scenario


class Stop(Exception):
    pass


def log(msg: str) -> None:
    print(f"glmav-autopilot: {msg}", file=sys.stderr, flush=True)


class SimLinkClient:
    """The autopilot's end of the sim link: connect, relay, detect silence, reconnect."""

    def __init__(self, core: AutopilotCore, host: str, port: int, *, link_timeout_s: float,
                 gcs=None, once: bool = False):
        self.core, self.host, self.port = core, host, port
        self.link_timeout_s = link_timeout_s
        self.gcs = gcs
        self.once = once
        self.parser = StreamParser()
        self.events: list[str] = []
        self.connections = 0

    def event(self, text: str) -> None:
        log(text)
        self.events.append(text)
        if self.gcs is not None:
            self.gcs.event(text)

    def _connect(self) -> TcpStream:
        announced = False
        while True:
            stream = tcp_connect(self.host, self.port, timeout=0.5)
            if stream is not None:
                self.connections += 1
                log(f"connected to the simulator at tcp {self.host}:{self.port}")
                return stream
            if not announced:
                log(f"waiting for the simulator at tcp {self.host}:{self.port}")
                announced = True
            self._idle(0.2)

    def _idle(self, seconds: float) -> None:
        """Wait, still serving the ground-station links."""
        fds = self.gcs.fds() if self.gcs is not None else []
        if fds:
            r, _, _ = select.select(fds, [], [], seconds)
            if r:
                self.gcs.poll_wall(time.monotonic())
        else:
            time.sleep(seconds)

    def run(self) -> None:
        while True:
            stream = self._connect()
            self.parser = StreamParser()
            try:
                self._serve(stream)
            except LinkClosed as exc:
                self.event(f"sim link lost ({exc}): safe state, reconnecting")
                self.core.sim_link_lost()
            finally:
                stream.close()
            if self.once:
                return

    def _serve(self, stream: TcpStream) -> None:
        core = self.core
        gcs_fds = self.gcs.fds() if self.gcs is not None else []
        fds = [stream.sock, *gcs_fds]
        last_rx = time.monotonic()
        silent = False
        while True:
            r, _, _ = select.select(fds, [], [], 0.1)
            now = time.monotonic()
            if stream.sock in r:
                data = stream.recv()
                frames = self.parser.feed(data)
                if frames:
                    reply = core.handle(frames)
                    if reply:
                        stream.send(reply)
                    last_rx = now
                    if silent:
                        self.event("sim link back")
                        silent = False
                    if self.gcs is not None:
                        self.gcs.tick_sim(core)
            if self.gcs is not None and gcs_fds and any(f is not stream.sock for f in r):
                self.gcs.poll_wall(now)
            if not silent and now - last_rx > self.link_timeout_s:
                silent = True
                self.event(f"sim link silent for {self.link_timeout_s:.1f} s: safe state")
                core.sim_link_lost()
            if silent and self.gcs is not None:
                self.gcs.tick_wall(now)


def _handle_signal(signum, frame):
    raise Stop(signal.Signals(signum).name)


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="glmav-autopilot", description=__doc__.split("\n")[0])
    ap.add_argument("--scenario", default="scenario1",
                    help="scenario name or TOML file: home, start mode and reference")
    ap.add_argument("--preset", default="paper", help="gain preset: paper, robust or a file")
    ap.add_argument("--vehicle", type=Path, default=None, help="nominal vehicle TOML")
    ap.add_argument("--params", type=Path, default=None,
                    help="persistent parameter file (read at start, written on PARAM_SET)")
    ap.add_argument("--instance", type=int, default=0, help="vehicle index i (ports + i)")
    ap.add_argument("--sim-host", default="127.0.0.1")
    ap.add_argument("--sim-port", type=int, default=None, help="default 4560 + i")
    ap.add_argument("--link-timeout", type=float, default=0.5, help="sim-link silence, wall s")
    ap.add_argument("--once", action="store_true",
                    help="exit when the simulator closes the link instead of reconnecting")
    return ap


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        scenario = load_scenario(args.scenario)
        gains = load_gains(args.preset)
        vehicle = load_vehicle(args.vehicle, nominal=True)
        if not 0 <= args.instance < 100:
            raise ConfigError(f"--instance: must be in [0, 100), got {args.instance}")
        if not args.link_timeout > 0:
            raise ConfigError(f"--link-timeout: must be > 0, got {args.link_timeout}")
        airborne = scenario.initial.mode == "airborne"
        flight = TrajectoryFlight(scenario_trajectory(scenario), armed=airborne)
        core = AutopilotCore(vehicle, gains, flight, scenario.home.geodetic_rad(),
                             sysid=1 + args.instance)
    except (ConfigError, ValueError) as exc:
        log(str(exc))
        return 2
    port = SIM_TCP_PORT + args.instance if args.sim_port is None else args.sim_port
    client = SimLinkClient(core, args.sim_host, port, link_timeout_s=args.link_timeout,
                           once=args.once)
    signal.signal(signal.SIGTERM, _handle_signal)
    signal.signal(signal.SIGINT, _handle_signal)
    try:
        client.run()
    except Stop as exc:
        log(f"stopped: {exc}")
    c = core.counters()
    log(f"sensor messages {c.sensor_msgs}, rejected {c.rejected}, out of order "
        f"{c.out_of_order}, rate mismatches {c.rate_mismatch}, "
        f"dropped frames {client.parser.counters.dropped}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
