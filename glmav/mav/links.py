"""Byte transports for MAVLink links: TCP server/client (sim link) and UDP (GCS links).

Thin, non-blocking adapters: they move bytes and never parse them. Constructors do not open
sockets; ``open()`` does. Framing and decoding live in ``glmav.mav.codec``.

Ports follow PX4 SITL: the simulator listens on TCP 4560 + i; the autopilot of vehicle i binds UDP
18570 + i and 14580 + i locally and sends to 14550 + i (ground stations) and 14540 + i (scripts,
MAVSDK), answering whoever talks back.
"""

from __future__ import annotations

import errno
import select
import socket
import time

SIM_TCP_PORT = 4560
GCS_REMOTE_PORT = 14550
GCS_LOCAL_PORT = 18570
API_REMOTE_PORT = 14540
API_LOCAL_PORT = 14580

_RECV_SIZE = 65536


class LinkClosed(ConnectionError):
    """The peer closed the connection or the socket failed."""


def _tune(sock: socket.socket) -> None:
    sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    sock.setblocking(False)


class TcpStream:
    """A connected, non-blocking TCP socket with a send buffer."""

    def __init__(self, sock: socket.socket):
        _tune(sock)
        self.sock = sock
        self._out = bytearray()

    def fileno(self) -> int:
        return self.sock.fileno()

    def send(self, data: bytes) -> None:
        """Queue and try to send; what the kernel does not take now is kept for flush()."""
        if self._out:
            self._out += data
            self.flush()
            return
        try:
            n = self.sock.send(data)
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
                n = self.sock.send(self._out)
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
        try:
            data = self.sock.recv(_RECV_SIZE)
        except BlockingIOError:
            return b""
        except OSError as exc:
            raise LinkClosed(str(exc)) from None
        if not data:
            raise LinkClosed("peer closed the connection")
        return data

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


class UdpLink:
    """A UDP endpoint bound locally that sends to a default remote and to whoever talks back."""

    def __init__(self, bind_host: str, bind_port: int, remote: tuple[str, int] | None):
        self.bind_host, self.bind_port = bind_host, bind_port
        self.default_remote = remote
        self.peers: list[tuple[str, int]] = []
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
                data, addr = self.sock.recvfrom(_RECV_SIZE)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:  # ICMP port unreachable surfaces here on Linux; harmless
                break
            if addr not in self.peers:
                self.peers.append(addr)
            out.append((data, addr))
        return out

    def send(self, data: bytes) -> None:
        """Send to every peer that talked to us, or to the default remote when none has."""
        assert self.sock is not None
        targets = self.peers or ([self.default_remote] if self.default_remote else [])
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
