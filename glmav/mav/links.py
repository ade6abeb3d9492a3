"""Byte transports for MAVLink links: TCP server/client (sim link) and UDP (GCS links).

Thin, non-blocking adapters: they move bytes and never parse them. Constructors do not open
sockets; ``open()`` does. Framing and decoding live in ``glmav.mav.codec``.

Ports follow PX4 SITL: the simulator listens on TCP 4560 + i; the autopilot of vehicle i binds UDP
18570 + i and 14580 + i locally and sends to 14550 + i (ground stations) and 14540 + i (scripts,
MAVSDK), answering whoever talks back.

Bounded by construction, whatever the run length or the number of clients: a TCP stream queues at
most ``max_queue_bytes`` (then drops whole sends, counted), and a UDP link's telemetry peers
(:class:`PeerTable`) are at most ``MAX_PEERS``, each forgotten after ``PEER_TIMEOUT_S`` of silence;
when none is left, telemetry goes back to the default remote.
"""

from __future__ import annotations

import errno
import select
import socket
import struct
import time
from collections import OrderedDict
from collections.abc import Callable, Iterator

SIM_TCP_PORT = 4560
GCS_REMOTE_PORT = 14550
GCS_LOCAL_PORT = 18570
API_REMOTE_PORT = 14540
API_LOCAL_PORT = 14580

RECV_SIZE = 65536
TCP_QUEUE_BYTES = 1 << 20  # a stream's send queue; a peer that stops reading loses what is beyond
PEER_TIMEOUT_S = 10.0  # a telemetry peer silent this long is forgotten (PX4's COM_DL_LOSS_T)
MAX_PEERS = 4  # telemetry peers per UDP link; a new one replaces the longest silent
# one call that does not block on a blocking socket (Linux, the BSDs); 0 where there is none:
# TcpStream.recv_wait then polls and reads, as recv + wait + recv
DONTWAIT = getattr(socket, "MSG_DONTWAIT", 0)
_TIMEVAL = struct.Struct("@ll")  # struct timeval of SO_RCVTIMEO


#: LinkClosed's message when the peer closed a TCP stream
PEER_CLOSED = "peer closed the connection"


class LinkClosed(ConnectionError):
    """The peer closed the connection or the socket failed."""


def _tune(sock: socket.socket) -> None:
    sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    sock.setblocking(False)


class TcpStream:
    """A connected TCP socket with a send buffer; every call but :meth:`recv_wait` returns at
    once (the socket is non-blocking, or each call says MSG_DONTWAIT once ``recv_wait`` made
    the socket blocking: one ``recv`` that waits instead of recv + select + recv)."""

    def __init__(self, sock: socket.socket, max_queue_bytes: int = TCP_QUEUE_BYTES):
        _tune(sock)
        self.sock = sock
        self._out = bytearray()
        self.max_queue_bytes = max_queue_bytes
        self.dropped_bytes = 0  # sends refused because the queue was full (whole sends only)
        self._rcvtimeo = None  # recv_wait's SO_RCVTIMEO, s, once the socket is blocking

    def fileno(self) -> int:
        return self.sock.fileno()

    def send(self, data: bytes) -> None:
        """Queue and try to send; what the kernel does not take now is kept for flush(). A send
        that would grow the queue past ``max_queue_bytes`` is dropped whole (the byte stream
        stays a sequence of whole sends, so the framing survives)."""
        if self._out:
            self.flush()
            if len(self._out) + len(data) > self.max_queue_bytes:
                self.dropped_bytes += len(data)
                return
            self._out += data
            self.flush()
            return
        try:
            n = self.sock.send(data, DONTWAIT)
        except BlockingIOError:
            n = 0
        except OSError as exc:
            raise LinkClosed(str(exc)) from None
        if n < len(data):
            self._out += data[n:]

    def flush(self, timeout: float = 0.0) -> bool:
        """Send queued bytes; True when the queue is empty."""
        while self._out:
            try:
                n = self.sock.send(self._out, DONTWAIT)
                del self._out[:n]
            except BlockingIOError:
                if timeout <= 0.0:
                    return False
                _, w, _ = select.select([], [self.sock], [], timeout)
                if not w:
                    return False
            except OSError as exc:
                raise LinkClosed(str(exc)) from None
        return True

    def recv(self) -> bytes:
        """Whatever bytes are available now (b"" when none); LinkClosed when the peer is gone."""
        return self._recv(DONTWAIT)

    def _recv(self, flags: int) -> bytes:
        """One ``recv`` with ``flags``: b"" when nothing came (would block, or SO_RCVTIMEO ran
        out), LinkClosed when the peer is gone."""
        try:
            data = self.sock.recv(RECV_SIZE, flags)
        except BlockingIOError:
            return b""
        except OSError as exc:
            raise LinkClosed(str(exc)) from None
        if not data:
            raise LinkClosed(PEER_CLOSED)
        return data

    def recv_wait(self, timeout: float) -> bytes:
        """The bytes that arrive within ``timeout`` s (b"" when none did; at once when some
        are waiting); LinkClosed when the peer is gone. One blocking ``recv`` bounded by
        SO_RCVTIMEO, set when ``timeout`` changes (a lockstep peer answers within
        microseconds: recv + select + recv were three system calls where one does). Where
        MSG_DONTWAIT is missing, or ``timeout`` is below SO_RCVTIMEO's microsecond (0 there
        means no limit): recv, wait, recv."""
        if not self.arm_wait(timeout):
            data = self.recv()
            if data or timeout <= 0.0 or not self.wait(timeout):
                return data
            return self.recv()
        return self._recv(0)  # blocking, bounded by SO_RCVTIMEO

    def arm_wait(self, timeout: float) -> bool:
        """Make a plain ``recv`` on the socket wait up to ``timeout`` s (the socket blocking,
        SO_RCVTIMEO set when ``timeout`` changes; every other call says MSG_DONTWAIT): what
        :meth:`recv_wait` receives with, and a compiled loop on :meth:`fileno` too. False
        where that is not how this stream waits (no MSG_DONTWAIT, or ``timeout`` below
        SO_RCVTIMEO's microsecond): nothing changed."""
        if not DONTWAIT or timeout < 1e-6:
            return False
        if timeout != self._rcvtimeo:
            sock = self.sock
            if self._rcvtimeo is None:
                sock.setblocking(True)  # every other call passes MSG_DONTWAIT
            sec = int(timeout)
            usec = min(999_999, max(0 if sec else 1, round((timeout - sec) * 1e6)))
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVTIMEO, _TIMEVAL.pack(sec, usec))
            self._rcvtimeo = timeout
        return True

    @property
    def queued(self) -> int:
        """Bytes sent but not yet taken by the kernel (kept for :meth:`flush`)."""
        return len(self._out)

    def keep(self, data: bytes) -> None:
        """Queue the part of a send the kernel did not take (a compiled loop's send on
        :meth:`fileno`): the next :meth:`send` or :meth:`flush` sends it first, as with the
        rest of a :meth:`send` (within ``max_queue_bytes``, else dropped whole, counted)."""
        if len(self._out) + len(data) > self.max_queue_bytes:
            self.dropped_bytes += len(data)
            return
        self._out += data

    def wait(self, timeout: float) -> bool:
        """Block until readable or timeout; True when readable."""
        r, _, _ = select.select([self.sock], [], [], timeout)
        return bool(r)

    def recv_spin(self, spin_s: float) -> bytes:
        """recv(), polling without sleeping for up to ``spin_s`` s first: in a lockstep
        ping-pong the answer comes within tens of microseconds, and a blocking wait adds the
        scheduler's wake-up latency (~90 us measured here) to every step."""
        data = self.recv()
        if data or spin_s <= 0.0:
            return data
        end = time.perf_counter() + spin_s
        while not data and time.perf_counter() < end:
            data = self.recv()
        return data

    def close(self) -> None:
        try:
            self.sock.close()
        except OSError:
            pass


class TcpServer:
    """Listening socket (the simulator's side of the sim link)."""

    def __init__(self, host: str = "127.0.0.1", port: int = SIM_TCP_PORT):
        self.host, self.port = host, port
        self.sock: socket.socket | None = None

    def open(self) -> TcpServer:
        s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        s.bind((self.host, self.port))
        s.listen(1)
        s.setblocking(False)
        self.sock = s
        self.port = s.getsockname()[1]
        return self

    def accept(self, timeout: float) -> TcpStream | None:
        """A connected client within ``timeout`` seconds, or None."""
        assert self.sock is not None, "open() first"
        r, _, _ = select.select([self.sock], [], [], timeout)
        if not r:
            return None
        try:
            conn, _ = self.sock.accept()
        except BlockingIOError:
            return None
        return TcpStream(conn)

    def close(self) -> None:
        if self.sock is not None:
            self.sock.close()
            self.sock = None


def tcp_connect(host: str, port: int, timeout: float = 1.0) -> TcpStream | None:
    """Connect once; None when nobody listens (the caller retries)."""
    s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    s.settimeout(timeout)
    try:
        s.connect((host, port))
    except OSError as exc:
        s.close()
        if isinstance(exc, (ConnectionRefusedError, TimeoutError)) or exc.errno in (
            errno.ECONNREFUSED, errno.ETIMEDOUT, errno.EHOSTUNREACH,
        ):
            return None
        raise
    return TcpStream(s)


class PeerTable:
    """The telemetry peers of one UDP link: at most ``max_peers`` addresses, each kept while it
    was heard within ``timeout_s`` (``clock``: seconds, monotonic). PX4 keeps one partner per
    link, the latest sender; this keeps the ``max_peers`` latest, so a ground station and a script
    on the same port both get telemetry, and a sender that goes quiet (a one-shot script, or a
    spoofed datagram) stops costing a send per datagram after ``timeout_s``."""

    def __init__(self, timeout_s: float = PEER_TIMEOUT_S, max_peers: int = MAX_PEERS,
                 clock: Callable[[], float] = time.monotonic):
        if not timeout_s > 0 or max_peers < 1:
            raise ValueError("PeerTable needs timeout_s > 0 and max_peers >= 1")
        self.timeout_s, self.max_peers, self.clock = timeout_s, max_peers, clock
        self._heard: OrderedDict[tuple[str, int], float] = OrderedDict()  # oldest first
        self.evicted = 0  # peers replaced by a newer sender while the table was full
        self.expired = 0  # peers forgotten after timeout_s of silence

    def heard(self, addr: tuple[str, int]) -> None:
        """``addr`` sent something that counts (the caller decides what does)."""
        h = self._heard
        if addr in h:
            h.move_to_end(addr)
        elif len(h) >= self.max_peers:
            h.popitem(last=False)
            self.evicted += 1
        h[addr] = self.clock()

    def expire(self) -> None:
        cutoff = self.clock() - self.timeout_s
        h = self._heard
        while h:
            addr, t = next(iter(h.items()))
            if t >= cutoff:
                break
            del h[addr]
            self.expired += 1

    def active(self) -> list[tuple[str, int]]:
        """The peers heard within the timeout, oldest first."""
        self.expire()
        return list(self._heard)

    def __contains__(self, addr) -> bool:
        self.expire()
        return addr in self._heard

    def __iter__(self) -> Iterator[tuple[str, int]]:
        return iter(self.active())

    def __len__(self) -> int:
        self.expire()
        return len(self._heard)


class UdpLink:
    """A UDP endpoint bound locally that sends to a default remote and to whoever talks back
    (its :class:`PeerTable`). ``learn_peers``: every sender becomes a peer on ``recv``; a
    caller that decides which senders count (the autopilot: well-formed, signed if signing)
    sets it False and calls ``peers.heard(addr)`` itself."""

    def __init__(self, bind_host: str, bind_port: int, remote: tuple[str, int] | None, *,
                 peers: PeerTable | None = None, learn_peers: bool = True):
        self.bind_host, self.bind_port = bind_host, bind_port
        self.default_remote = remote
        self.peers = PeerTable() if peers is None else peers
        self.learn_peers = learn_peers
        self.sock: socket.socket | None = None

    def open(self) -> UdpLink:
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        s.bind((self.bind_host, self.bind_port))
        s.setblocking(False)
        self.sock = s
        self.bind_port = s.getsockname()[1]
        return self

    def fileno(self) -> int:
        assert self.sock is not None
        return self.sock.fileno()

    def recv(self) -> list[tuple[bytes, tuple[str, int]]]:
        """All datagrams waiting now, with their senders (remembered as peers)."""
        out = []
        assert self.sock is not None
        while True:
            try:
                data, addr = self.sock.recvfrom(RECV_SIZE)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:  # ICMP port unreachable surfaces here on Linux; harmless
                break
            if self.learn_peers:
                self.peers.heard(addr)
            out.append((data, addr))
        return out

    def send(self, data: bytes) -> None:
        """Send to every current peer, or to the default remote when there is none."""
        assert self.sock is not None
        targets = self.peers.active() or ([self.default_remote] if self.default_remote else [])
        for addr in targets:
            try:
                self.sock.sendto(data, addr)
            except OSError:  # nobody listening: UDP drops it, and so do we
                pass

    def send_to(self, data: bytes, addr: tuple[str, int]) -> None:
        assert self.sock is not None
        try:
            self.sock.sendto(data, addr)
        except OSError:
            pass

    def close(self) -> None:
        if self.sock is not None:
            self.sock.close()
            self.sock = None
