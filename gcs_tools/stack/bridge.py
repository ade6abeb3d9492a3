"""``glmav-gcs bridge``: zenoh vehicles <-> UDP, so QGroundControl, MAVProxy and pymavlink scripts
see them unchanged.

    glmav-gcs bridge [--zenoh 'zenoh:?...'] [--udp 14550] [--udp 14540] [--host 127.0.0.1]

For each UDP remote port the bridge binds an ephemeral UDP port on ``--host``; every frame from
``glmav/*/mavlink/out`` goes to HOST:PORT and to whoever has talked to that port (the 4 latest
senders heard within 10 s: ``glmav.mav.links.PeerTable``).
Datagrams received on UDP are split into frames, checked, and each frame is published to
``glmav/<target_system>/mavlink/in`` (to every vehicle seen so far when the message has no
target_system or targets 0). Zenoh samples and datagrams that are not MAVLink are dropped and
counted, never fatal. Two HEARTBEAT sources with one sysid (another component or zenoh session)
give a warning line.

:func:`route_frames` is the pure routing step; :class:`Bridge` does the I/O (``open``, ``step``,
``close``); :func:`bridge` runs one until a stop event; :func:`main` handles signals.
"""

from __future__ import annotations

import argparse
import select
import sys
import threading
from dataclasses import dataclass, field

from gcs_tools.logs.logger import HeartbeatSources
from glmav.mav import codec
from glmav.mav.connection import parse_connection
from glmav.mav.links import API_REMOTE_PORT, GCS_REMOTE_PORT, UdpLink
from glmav.mav.zenoh_link import GcsZenohLink, gcs_link, target_system_of
from glmav.process import event_on_signals

DEFAULT_UDP_PORTS = (GCS_REMOTE_PORT, API_REMOTE_PORT)


@dataclass
class BridgeStats:
    zenoh_frames: int = 0  # vehicle frames forwarded to UDP
    udp_frames: int = 0  # GCS frames published to zenoh (once per frame, whatever the fan-out)
    no_target: int = 0  # GCS frames dropped: no target and no vehicle seen yet
    zenoh_parser: codec.ParserCounters = field(default_factory=codec.ParserCounters)
    udp_parser: codec.ParserCounters = field(default_factory=codec.ParserCounters)


def valid_frames(data: bytes, parser: codec.StreamParser) -> list[bytes]:
    """The valid MAVLink frames in ``data`` (one sample or datagram) as raw bytes.

    The usual case, exactly one frame, is forwarded byte for byte (signature included). Anything
    else goes through ``parser`` (its counters count the garbage) and the frames it recovers are
    re-encoded as unsigned MAVLink 2 frames."""
    try:
        codec.decode_frame(data)
    except codec.FrameError:
        pass
    else:
        c = parser.counters
        c.bytes_received += len(data)
        c.bytes_ok += len(data)
        c.frames_ok += 1
        return [data]
    frames = parser.feed(data) + parser.flush()
    return [codec.encode_frame(f.msgid, f.payload, f.seq, f.sysid, f.compid) for f in frames]


def route_frames(
    data: bytes, known_vehicles: set[int] | frozenset[int], parser: codec.StreamParser
) -> tuple[list[tuple[int, bytes]], int]:
    """Pure routing of one UDP datagram: ([(target sysid, raw frame)], frames without a target).

    A frame goes to its target_system, or to every known vehicle when it has none or 0."""
    out: list[tuple[int, bytes]] = []
    lost = 0
    for raw in valid_frames(data, parser):
        frame = codec.decode_frame(raw)
        t = target_system_of(frame)
        targets = [t] if t else sorted(known_vehicles)
        if not targets:
            lost += 1
        out.extend((sysid, raw) for sysid in targets)
    return out, lost


def _udp_targets(u: UdpLink) -> list[tuple[str, int]]:
    """The remote and whoever talked to ``u`` (UdpLink.send alone stops at the talkers)."""
    out = [u.default_remote] if u.default_remote is not None else []
    return out + [a for a in u.peers if a != u.default_remote]


class Bridge:
    """One zenoh GCS link and one UDP link per remote port."""

    def __init__(self, zenoh_spec: str = "zenoh:", udp_ports=DEFAULT_UDP_PORTS,
                 host: str = "127.0.0.1"):
        cs = parse_connection(zenoh_spec)
        if cs.scheme != "zenoh":
            raise ValueError(f"{zenoh_spec!r}: the bridge needs a zenoh: connection string")
        for p in udp_ports:
            if not 0 < int(p) < 65536:
                raise ValueError(f"bad UDP port {p!r} (1-65535)")
        self.zlink: GcsZenohLink = gcs_link(cs.zenoh)
        self.udp = [UdpLink(host, 0, (host, int(p))) for p in udp_ports]
        self.stats = BridgeStats()
        self.heartbeats = HeartbeatSources()
        self.warnings: list[str] = []  # duplicate-sysid warnings not yet reported
        self._zparser = codec.StreamParser()
        self._uparser = codec.StreamParser()
        self.stats.zenoh_parser = self._zparser.counters
        self.stats.udp_parser = self._uparser.counters

    @property
    def local_ports(self) -> list[int]:
        """The bridge's own UDP ports (one per remote), where GCS datagrams arrive."""
        return [u.bind_port for u in self.udp]

    def open(self) -> Bridge:
        self.zlink.open()
        try:
            for u in self.udp:
                u.open()
        except OSError:
            self.close()
            raise
        return self

    def step(self, timeout: float) -> int:
        """Wait up to ``timeout`` s for traffic, move all of it; the number of frames moved."""
        fds = [self.zlink.fileno()] + [u.fileno() for u in self.udp]
        if not self.zlink.pending():
            select.select(fds, [], [], timeout)
        moved = 0
        for sample in self.zlink.recv_samples():
            w = self.heartbeats.see(sample.payload, sample.source)
            if w is not None:
                self.warnings.append(w)
            for raw in valid_frames(sample.payload, self._zparser):
                for u in self.udp:
                    for addr in _udp_targets(u):
                        u.send_to(raw, addr)
                self.stats.zenoh_frames += 1
                moved += 1
        for u in self.udp:
            for data, _addr in u.recv():
                routed, lost = route_frames(data, self.zlink.known_vehicles, self._uparser)
                self.stats.no_target += lost
                seen = set()
                for sysid, raw in routed:
                    self.zlink.send_to(sysid, raw)
                    if id(raw) not in seen:
                        seen.add(id(raw))
                        self.stats.udp_frames += 1
                        moved += 1
        return moved

    def close(self) -> None:
        for u in self.udp:
            u.close()
        self.zlink.close()

    def __enter__(self) -> Bridge:
        return self.open()

    def __exit__(self, *exc) -> None:
        self.close()


def bridge(zenoh_spec: str = "zenoh:", udp_ports=DEFAULT_UDP_PORTS, *, host: str = "127.0.0.1",
           stop: threading.Event | None = None, ready=None) -> BridgeStats:
    """Run a bridge until ``stop`` is set (forever when None); its statistics.
    ``ready(bridge)`` is called once it is open (tests read ``local_ports`` there)."""
    stop = stop if stop is not None else threading.Event()
    with Bridge(zenoh_spec, udp_ports, host) as b:
        if ready is not None:
            ready(b)
        while not stop.is_set():
            b.step(0.1)
        return b.stats


class _ArgError(Exception):
    pass


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):
        raise _ArgError(message)


def main(argv: list[str] | None = None) -> int:
    """``glmav-gcs bridge`` (argv without the subcommand). Exits 0 on SIGINT/SIGTERM, 2 on bad
    arguments, 1 when the links cannot open."""
    p = _Parser(prog="glmav-gcs bridge", description="zenoh vehicles <-> UDP ground stations")
    p.add_argument("--zenoh", default="zenoh:", metavar="SPEC",
                   help="zenoh connection string (default zenoh: = loopback peer)")
    p.add_argument("--udp", action="append", type=int, default=None, metavar="PORT",
                   help=f"UDP remote port (repeatable; default {DEFAULT_UDP_PORTS})")
    p.add_argument("--host", default="127.0.0.1", help="UDP host (default 127.0.0.1)")
    try:
        args = p.parse_args(argv)
        b = Bridge(args.zenoh, tuple(args.udp or DEFAULT_UDP_PORTS), args.host)
    except (_ArgError, ValueError) as exc:
        print(f"glmav-gcs bridge: {exc}", file=sys.stderr)
        return 2
    stop = event_on_signals()
    try:
        b.open()
    except (ConnectionError, OSError) as exc:
        print(f"glmav-gcs bridge: cannot open: {exc}".splitlines()[0], file=sys.stderr)
        return 1
    ports = ", ".join(f"{u.bind_port}->{u.default_remote[1]}" for u in b.udp)
    print(f"glmav-gcs bridge: zenoh {args.zenoh} <-> UDP {args.host} ({ports})", flush=True)
    try:
        while not stop.is_set():
            b.step(0.1)
            while b.warnings:
                print(f"glmav-gcs bridge: {b.warnings.pop(0)}", flush=True)
    finally:
        b.close()
    s = b.stats
    print(f"glmav-gcs bridge: stopped; {s.zenoh_frames} frames to UDP, {s.udp_frames} to zenoh, "
          f"{s.zenoh_parser.dropped + s.udp_parser.dropped} rejected, {s.no_target} untargeted",
          flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
