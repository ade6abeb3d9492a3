"""The sim link's two ends over TCP (PX4's simulator_mavlink contract) or zenoh.

Both servers talk to a *sim stream*: ``recv_frames(spin_s)`` (the checked frames waiting now;
LinkClosed when the other end is gone), ``send(bytes)``, ``wait(timeout)``, ``fd`` (for
``select`` next to the ground-station sockets, when ``selectable``), ``check()`` and ``close()``.

* TCP: one connection per stream, parsed as a byte stream. The simulator listens
  (:class:`TcpSimListener`), the autopilot connects (:class:`TcpSimConnector`).
* zenoh (keys ``glmav/<sysid>/sim/{sensor,actuator}``): one link per process for its whole run.
  Each sample (the frames of one step) is parsed on its own, so garbage published on a key never
  holds back the next step. "Connected" is zenoh's matching status: the autopilot subscribes to
  the sensor frames only once its actuator publisher matches the simulator's subscriber, and the
  simulator starts serving when its sensor publisher matches that subscriber, so the first
  sensor frames always find their answer's way back. An end whose publisher stops matching (the
  other process ended or was killed, its session closed) reports the link lost, as a closed TCP
  connection would; a frozen peer is a stall, waited out as on TCP (sitl.server, autopilot.server).
"""

from __future__ import annotations

import time

from glmav.mav.codec import Frame, StreamParser
from glmav.mav.connection import ConnectionSpec, parse_connection
from glmav.mav.links import SIM_TCP_PORT, LinkClosed, TcpServer, TcpStream, tcp_connect


class TcpSimStream:
    """One TCP connection of the sim link."""

    resend_s = 0.0  # TCP does not lose the first frames: no resend while waiting for lockstep
    selectable = True  # wait with select() on ``fd`` next to other sockets

    def __init__(self, stream: TcpStream, describe: str):
        self.stream = stream
        self.describe = describe
        self.parser = StreamParser()
        self.fd = stream.sock

    def recv_frames(self, spin_s: float = 0.0) -> list[Frame]:
        return self.parser.feed(self.stream.recv_spin(spin_s))

    def recv_step(self, core, spin_s: float = 0.0, wait_s: float = 0.0) -> tuple[int, bytes]:
        """The frames waiting now handed to ``core`` (an ``AutopilotCore``): (how many, its
        answer), ``core.handle(self.recv_frames(spin_s))`` in one compiled call where it can
        (``AutopilotCore.handle_bytes``). ``wait_s`` > 0: the bytes that arrive within
        ``wait_s`` s (one blocking ``recv``) instead; (0, b"") when none did."""
        stream = self.stream
        data = stream.recv_wait(wait_s) if wait_s > 0.0 else stream.recv_spin(spin_s)
        return core.handle_bytes(self.parser, data)

    def recv_answer(self, wire, want_usec: int | None, spin_s: float = 0.0,
                    wait_s: float = 0.0):
        """The frames waiting now handed to ``wire`` (a ``SimWire``): (how many, the command
        of the last answer to ``want_usec`` or None), ``wire.actuator_command(
        self.recv_frames(spin_s), want_usec)`` in one compiled call where it can
        (``SimWire.answer``). ``wait_s`` > 0: the bytes that arrive within ``wait_s`` s (one
        blocking ``recv``: ``TcpStream.recv_wait``) instead of those waiting now."""
        stream = self.stream
        data = stream.recv_wait(wait_s) if wait_s > 0.0 else stream.recv_spin(spin_s)
        return wire.answer(self.parser, data, want_usec)

    def send(self, data: bytes) -> None:
        self.stream.send(data)

    def wait(self, timeout: float) -> bool:
        return self.stream.wait(timeout)

    def check(self) -> None:
        """LinkClosed when the peer is known to be gone (TCP learns it from recv)."""

    def close(self) -> None:
        self.stream.close()


class ZenohSimStream:
    """The zenoh sim link seen as one connection (see the module doc)."""

    resend_s = 0.1  # before lockstep: repeat the first sensor frames (answers are idempotent)
    selectable = False  # wait() only: the sim link waits in zenoh's recv (SimZenohLink)

    def __init__(self, link, describe: str):
        self.link = link
        self.describe = describe
        self.parser = StreamParser()

    @property
    def fd(self) -> int:
        return self.link.fileno()

    def recv_frames(self, spin_s: float = 0.0) -> list[Frame]:
        payloads = self.link.recv_payloads(spin_s)
        if not payloads:
            self.check()
            return []
        p = self.parser
        if len(payloads) == 1:  # the usual case: one step's frames
            return p.feed(payloads[0]) + p.flush()
        out: list[Frame] = []
        for data in payloads:
            out += p.feed(data)
            out += p.flush()
        return out

    def _payloads(self, spin_s: float, wait_s: float) -> list:
        """The samples waiting, or those that come within ``wait_s`` s when none is there."""
        payloads = self.link.recv_payloads(spin_s)
        if not payloads and wait_s > 0.0 and self.wait(wait_s):
            payloads = self.link.recv_payloads()
        return payloads

    def recv_step(self, core, spin_s: float = 0.0, wait_s: float = 0.0) -> tuple[int, bytes]:
        """``TcpSimStream.recv_step`` over zenoh: each sample through ``core.handle_bytes``
        (the compiled scan and decode, as on TCP), then what a cut frame at its end hid
        (``flush``) through ``core.handle``: the frames and answers of :meth:`recv_frames`
        (after waiting up to ``wait_s`` s for a sample, when none is there)."""
        payloads = self._payloads(spin_s, wait_s)
        if not payloads:
            self.check()
            return 0, b""
        p = self.parser
        n, out = 0, b""
        for data in payloads:
            k, reply = core.handle_bytes(p, data)
            rest = p.flush() if p.buffered else []
            if rest:
                reply += core.handle(rest)
            n += k + len(rest)
            out += reply
        return n, out

    def recv_answer(self, wire, want_usec: int | None, spin_s: float = 0.0,
                    wait_s: float = 0.0):
        """``TcpSimStream.recv_answer`` over zenoh: each sample through ``wire.answer`` (the
        compiled scan and decode), then what ``flush`` finds behind a cut frame at its end
        through ``wire.actuator_command``: the command of :meth:`recv_frames`' frames (after
        waiting up to ``wait_s`` s for a sample, when none is there)."""
        payloads = self._payloads(spin_s, wait_s)
        if not payloads:
            self.check()
            return 0, None
        p = self.parser
        n, cmd = 0, None
        for data in payloads:
            k, got = wire.answer(p, data, want_usec)
            rest = p.flush() if p.buffered else []
            if rest:
                later = wire.actuator_command(rest, want_usec)
                got = got if later is None else later
            n += k + len(rest)
            if got is not None:
                cmd = got
        return n, cmd

    def send(self, data: bytes) -> None:
        self.link.send(data)

    def wait(self, timeout: float) -> bool:
        return self.link.wait(timeout)

    def check(self) -> None:
        if not self.link.matched:
            raise LinkClosed("the other end left zenoh")

    def close(self) -> None:
        """The link outlives the stream (the next "connection" reuses it)."""


class TcpSimListener:
    """Simulator side over TCP: serves one autopilot connection at a time."""

    def __init__(self, host: str, port: int):
        self.server = TcpServer(host, port)

    def open(self) -> TcpSimListener:
        self.server.open()
        return self

    @property
    def describe(self) -> str:
        return f"tcp {self.server.host}:{self.server.port}"

    def accept(self, timeout: float) -> TcpSimStream | None:
        s = self.server.accept(timeout)
        return None if s is None else TcpSimStream(s, self.describe)

    def close(self) -> None:
        self.server.close()


class ZenohSimEnd:
    """Either end over zenoh: ``accept``/``connect`` return the stream once the other end's
    subscriber matches this end's publisher, None until then (after waiting ``timeout``)."""

    token = None  # the liveliness token of the sysid, once claimed

    def __init__(self, link, describe: str):
        self.link = link
        self.describe = describe
        self._stream = ZenohSimStream(link, describe)

    def open(self) -> ZenohSimEnd:
        self.link.open()
        self.link.watch_matching()
        return self

    def accept(self, timeout: float) -> ZenohSimStream | None:
        end = time.monotonic() + timeout
        while not self.link.matched:
            if time.monotonic() >= end:
                return None
            time.sleep(0.01)
        self.link.declare_subscriber()  # no-op when subscribed at open
        self._stream.parser = StreamParser()
        return self._stream

    connect = accept

    def close(self) -> None:
        self.link.close()


def _zenoh_end(cs: ConnectionSpec, role: str, sysid: int) -> ZenohSimEnd:
    from glmav.mav import zenoh_link as zl

    opts = cs.zenoh
    assert opts is not None
    if opts.sysid is not None and opts.sysid != sysid:
        raise ValueError(f"sysid={opts.sysid} in the connection string, but this vehicle's "
                         f"sysid is {sysid} (set by --instance)")
    base = f"zenoh glmav/{sysid}/sim"
    if role == "sitl":
        return ZenohSimEnd(zl.sitl_sim_link(opts, sysid), base)
    return ZenohSimEnd(zl.autopilot_sim_link(opts, sysid, subscribe=False), base)


def sim_link_spec(spec: str | None, host: str | None, port: int | None, instance: int, *,
                  listen: bool, flags: tuple[str, str, str]) -> str:
    """The sim-link connection string of a process's options: ``spec`` as given, or else TCP on
    ``host`` (default loopback) and ``port`` (default PX4's SIM_TCP_PORT + vehicle ``instance``),
    ``tcpin:`` for the simulator that listens (``listen``; port 0 = any free one) and ``tcp:``
    for the autopilot that connects. ``flags`` names the three options (spec, host, port) in the
    one-line ValueError for giving both forms or a port out of range."""
    opt_spec, opt_host, opt_port = flags
    if spec is not None:
        if host is not None or port is not None:
            raise ValueError(f"{opt_spec} replaces {opt_host}/{opt_port}: give one or the other")
        return spec
    port = SIM_TCP_PORT + instance if port is None else port
    lo = 0 if listen else 1
    if not lo <= port <= 65535:
        raise ValueError(f"{opt_port}: must be in [{lo}, 65535], got {port}")
    return f"{'tcpin' if listen else 'tcp'}:{host or '127.0.0.1'}:{port}"


def sim_listener(spec: str, sysid: int):
    """The simulator's end for ``spec`` (``tcpin:HOST:PORT`` or ``zenoh:...``), not opened.
    ValueError (one line) for anything else."""
    cs = parse_connection(spec)
    if cs.scheme == "tcpin":
        return TcpSimListener(cs.host, cs.port)
    if cs.scheme == "zenoh":
        return _zenoh_end(cs, "sitl", sysid)
    raise ValueError(f"{spec!r}: the simulator's link is tcpin:HOST:PORT or zenoh:...")


class TcpSimConnector:
    """Autopilot side over TCP: one connection attempt per ``connect`` call."""

    def __init__(self, host: str, port: int):
        self.host, self.port = host, port
        self.describe = f"tcp {host}:{port}"

    def open(self) -> TcpSimConnector:
        return self

    def connect(self, timeout: float) -> TcpSimStream | None:
        s = tcp_connect(self.host, self.port, timeout=timeout)
        return None if s is None else TcpSimStream(s, self.describe)

    def close(self) -> None:
        pass


def sim_connector(spec: str, sysid: int):
    """The autopilot's end for ``spec`` (``tcp:HOST:PORT`` or ``zenoh:...``), not opened."""
    cs = parse_connection(spec)
    if cs.scheme == "tcp":
        return TcpSimConnector(cs.host, cs.port)
    if cs.scheme == "zenoh":
        return _zenoh_end(cs, "autopilot-sim", sysid)
    raise ValueError(f"{spec!r}: the autopilot's sim link is tcp:HOST:PORT or zenoh:...")
