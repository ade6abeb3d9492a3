"""The autopilot's ground-station links: UDP sockets or zenoh around
``autopilot.mavlink.surface.GcsSurface``.

Default, PX4 SITL's port plan (``glmav.mav.links``): vehicle i binds UDP 18570 + i (ground
stations) and 14580 + i (scripts, MAVSDK) on loopback (``--gcs-host`` to widen), sends telemetry
to 14550 + i and 14540 + i, and answers whoever talks back. The ports are bound exclusively (no
SO_REUSEADDR), so a second autopilot of the same instance fails to bind instead of sharing them
unnoticed. ``--gcs SPEC`` replaces the default with any number of links: ``udp:HOST:PORT`` (send
there from an ephemeral port, answer whoever talks), ``udpin:HOST:PORT`` (bind, answer whoever
talks), ``zenoh:?...`` (``glmav/<sysid>/mavlink/{out,in}``; answers are published on ``out``).

Telemetry is timed by the simulator's clock (lockstep: a run at 10x real time streams at 10x the
rate); while the sim link is silent or down, a 1 Hz HEARTBEAT + SYS_STATUS and every event's
STATUSTEXT keep going on the wall clock (``GcsSurface.keepalive``) so ground stations still see
the vehicle and learn why.
"""

from __future__ import annotations

import socket

from autopilot.mavlink.surface import GcsSurface
from autopilot.mavlink.telemetry import Snapshot
from autopilot.runtime import AutopilotCore
from glmav.mav.connection import parse_connection
from glmav.mav.links import (
    API_LOCAL_PORT,
    API_REMOTE_PORT,
    GCS_LOCAL_PORT,
    GCS_REMOTE_PORT,
    UdpLink,
)

TICK_S = 0.005  # telemetry scheduling granularity in simulated time (streams run <= 50 Hz)


DATAGRAM_BYTES = 1400  # below a 1500-byte MTU with IP/UDP headers: no fragmentation off loopback


def pack_datagrams(frames: list[bytes], limit: int = DATAGRAM_BYTES) -> list[bytes]:
    """``frames`` joined in order into as few byte strings of at most ``limit`` as whole frames
    allow (a frame longer than ``limit`` goes alone)."""
    out: list[bytes] = []
    cur: list[bytes] = []
    size = 0
    for f in frames:
        if cur and size + len(f) > limit:
            out.append(b"".join(cur))
            cur, size = [], 0
        cur.append(f)
        size += len(f)
    if cur:
        out.append(b"".join(cur))
    return out


class PortInUse(OSError):
    """A UDP port of the ground-station links is taken (by another vehicle, usually)."""


class ExclusiveUdpLink(UdpLink):
    """UdpLink bound without SO_REUSEADDR: on Linux two UDP sockets that both set it share a
    port silently; here the second bind fails (PortInUse)."""

    def open(self) -> ExclusiveUdpLink:
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            s.bind((self.bind_host, self.bind_port))
        except OSError as exc:
            s.close()
            raise PortInUse(f"udp {self.bind_host}:{self.bind_port} is taken ({exc.strerror})") \
                from None
        s.setblocking(False)
        self.sock = s
        self.bind_port = s.getsockname()[1]
        return self


class UdpPort:
    """One UDP link: answers go back to their sender, telemetry to every peer (or the remote)."""

    def __init__(self, link: UdpLink):
        self.link = link
        link.learn_peers = False  # a peer is a sender that poll() trusts, nobody else

    @property
    def describe(self) -> str:
        r = self.link.default_remote
        return f"udp {r[0]}:{r[1]}" if r else f"udp in {self.link.bind_host}:{self.link.bind_port}"

    def open(self) -> None:
        self.link.open()

    def fd(self):
        return self.link.sock

    def poll(self, surface: GcsSurface, t_s: float) -> None:
        """A sender becomes (or stays) a telemetry peer only with a datagram that held a
        well-formed (signed) message: garbage or unsigned datagrams neither divert the telemetry
        from the ground stations nor keep a peer alive (``glmav.mav.links.PeerTable``: bounded,
        expiring). The sender is taken out of ``trusted_sources`` again after each datagram, so
        that set does not grow with the number of senders."""
        trusted = surface.trusted_sources
        for data, addr in self.link.recv():
            trusted.discard(addr)
            for reply in surface.handle_bytes(data, t_s, addr):
                self.link.send_to(reply, addr)
            if addr in trusted:
                trusted.discard(addr)
                self.link.peers.heard(addr)

    def send(self, data: bytes) -> None:
        self.link.send(data)

    def close(self) -> None:
        self.link.close()


class ZenohPort:
    """The vehicle side of zenoh: frames in on ``.../mavlink/in``, everything out on ``out``."""

    def __init__(self, link):
        self.link = link
        self.describe = f"zenoh {link.pub_key}"

    def open(self) -> None:
        self.link.open()

    def fd(self):
        return self.link.fileno()

    def poll(self, surface: GcsSurface, t_s: float) -> None:
        for sample in self.link.recv_samples():
            for reply in surface.handle_bytes(sample.payload, t_s, "zenoh"):
                self.link.send(reply)

    def send(self, data: bytes) -> None:
        self.link.send(data)

    def close(self) -> None:
        self.link.close()


def port_for_spec(spec: str, sysid: int):
    """The ground-station link of one ``--gcs`` string (not opened); ValueError (one line)."""
    cs = parse_connection(spec)
    if cs.scheme == "udp":
        bind = "127.0.0.1" if cs.host in ("127.0.0.1", "localhost") else "0.0.0.0"
        return UdpPort(ExclusiveUdpLink(bind, 0, (cs.host, cs.port)))
    if cs.scheme == "udpin":
        return UdpPort(ExclusiveUdpLink(cs.host, cs.port, None))
    if cs.scheme == "zenoh":
        from glmav.mav.zenoh_link import vehicle_link

        opts = cs.zenoh
        if opts.sysid is not None and opts.sysid != sysid:
            raise ValueError(f"{spec!r}: sysid={opts.sysid}, but this vehicle's sysid is {sysid} "
                             "(set by --instance)")
        return ZenohPort(vehicle_link(opts, sysid))
    raise ValueError(f"{spec!r}: a ground-station link is udp:, udpin: or zenoh:")


def px4_ports(instance: int, bind_host: str, remote_host: str) -> list[UdpPort]:
    i = instance
    return [UdpPort(ExclusiveUdpLink(bind_host, local + i, (remote_host, remote + i)))
            for local, remote in ((GCS_LOCAL_PORT, GCS_REMOTE_PORT),
                                  (API_LOCAL_PORT, API_REMOTE_PORT))]


class GcsLinks:
    """Moves bytes between the links and the GcsSurface (no protocol logic here). ``ports``:
    from :func:`port_for_spec`; default the PX4 UDP pair of ``instance``."""

    def __init__(self, surface: GcsSurface, core: AutopilotCore, *, instance: int = 0,
                 bind_host: str = "127.0.0.1", remote_host: str = "127.0.0.1", ports=None):
        self.surface, self.core = surface, core
        self.ports = px4_ports(instance, bind_host, remote_host) if ports is None else list(ports)
        self._next_tick = 0.0
        self._wall_next = 0.0
        self._t_sim = 0.0
        self._home = core.home  # the core's origin the surface is about

    def open(self) -> GcsLinks:
        try:
            for p in self.ports:
                p.open()
        except (OSError, ConnectionError):
            self.close()
            raise
        return self

    def close(self) -> None:
        for p in self.ports:
            p.close()

    def zenoh_session(self):
        """The zenoh session of the first zenoh link (None when there is none)."""
        for p in self.ports:
            if isinstance(p, ZenohPort):
                return p.link.session
        return None

    def fds(self) -> list:
        return [p.fd() for p in self.ports]

    def _broadcast(self, frames: list[bytes]) -> None:
        """One tick's frames, packed into datagrams of at most DATAGRAM_BYTES (as PX4 does:
        receivers parse a datagram as a byte stream), each to every port."""
        for b in pack_datagrams(frames):
            for p in self.ports:
                p.send(b)

    def announce(self, severity: int, text: str) -> None:
        """A STATUSTEXT from the server now, not a flight event (the sim link's stall reports:
        they must not enter the flight logic, whose events follow simulated time)."""
        self._broadcast([self.surface.statustext(severity, text)])

    def poll_wall(self, now: float) -> None:
        """Handle whatever the ground stations sent; answers go back to the sender."""
        for p in self.ports:
            p.poll(self.surface, self._t_sim)

    def tick_sim(self, core: AutopilotCore) -> None:
        """After each sim step: telemetry due at the simulator's time."""
        if core.meas is None:
            return
        if core.home is not self._home:  # the origin from the simulator's first fix
            self._home = core.home
            self.surface.set_home(core.home)
        t = core.meas.t_s
        self._t_sim = t
        if t + 1e-9 < self._next_tick:
            return
        self._next_tick = t + TICK_S
        frames = self.surface.tick(t, Snapshot.from_core(core, t))
        if frames:  # (no frames, no datagram)
            self._broadcast(frames)

    def tick_wall(self, now: float) -> None:
        """Sim link silent or down: pending events at once, HEARTBEAT + SYS_STATUS at 1 Hz of
        wall time ``now`` (simulated time stands still, so the streams pause)."""
        due = now >= self._wall_next
        if due:
            self._wall_next = now + 1.0
        frames = self.surface.keepalive(heartbeat=due)
        if frames:
            self._broadcast(frames)
