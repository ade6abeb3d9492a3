"""Connection strings: the one parser of the project, and ``open_link`` for every transport.

==========================  =============================================================
``tcp:HOST:PORT``           connect to a TCP server (:class:`glmav.mav.links.TcpStream`)
``tcpin:HOST:PORT``         listen on TCP and serve one client at a time (:class:`TcpListenLink`)
``udp:HOST:PORT``           send to HOST:PORT from an ephemeral port, answer whoever talks back
                            (pymavlink's ``udpout``; ``udpout:`` is accepted as a synonym)
``udpin:HOST:PORT``         bind HOST:PORT and answer whoever talks
``zenoh:[?OPTIONS]``        zenoh; options ``mode=peer|client|router``, ``connect=EP[,EP]``,
                            ``listen=EP[,EP]``, ``config=FILE.json5``, ``sysid=N`` (1-255),
                            ``telemetry=0|1``, ``queue=N`` (receive queue, samples),
                            ``session=NAME`` (a separate session in this process),
                            ``lowlatency=0|1`` (zenoh's low-latency transport, default 1);
                            EP like ``tcp/127.0.0.1:7447``.
                            Repeated ``connect`` / ``listen`` add endpoints.
==========================  =============================================================

Bad strings raise ValueError with a one-line message naming the bad part. Port 0 is allowed for
the listening forms (the system picks a free port; the opened link knows it).
"""

from __future__ import annotations

import os
import re
import select
from dataclasses import dataclass, field
from urllib.parse import parse_qsl

from glmav.mav.links import LinkClosed, TcpServer, TcpStream, UdpLink, tcp_connect
from glmav.mav.zenoh_config import (  # noqa: F401  (SysidInUse: re-exported for the processes)
    DEFAULT_QUEUE_LEN,
    MODES,
    SysidInUse,
    ZenohOptions,
    check_endpoint,
)

SCHEMES = ("tcp", "tcpin", "udp", "udpout", "udpin", "zenoh")
ZENOH_ROLES = ("vehicle", "gcs", "sitl", "autopilot-sim")

_HOST_RE = re.compile(r"^(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_.\-]+)$")


@dataclass(frozen=True)
class ConnectionSpec:
    """A parsed connection string. ``zenoh`` is set for the zenoh scheme only."""

    scheme: str
    host: str = ""
    port: int = 0
    zenoh: ZenohOptions | None = field(default=None)

    @property
    def listens(self) -> bool:
        return self.scheme in ("tcpin", "udpin")


def _host_port(scheme: str, rest: str, spec: str) -> tuple[str, int]:
    host, sep, port_s = rest.rpartition(":")
    if not sep or not host:
        raise ValueError(f"{spec!r}: expected {scheme}:HOST:PORT")
    if not _HOST_RE.match(host):
        raise ValueError(f"{spec!r}: bad host {host!r}")
    if not port_s.isdigit() or int(port_s) > 65535:
        raise ValueError(f"{spec!r}: bad port {port_s!r} (0-65535)")
    port = int(port_s)
    if port == 0 and scheme in ("tcp", "udp", "udpout"):
        raise ValueError(f"{spec!r}: port 0 is only allowed for listening (tcpin/udpin)")
    return host.strip("[]"), port


def _int_option(key: str, value: str, lo: int, hi: int, spec: str) -> int:
    if not value.isdigit() or not lo <= int(value) <= hi:
        raise ValueError(f"{spec!r}: bad {key}={value!r} (an integer {lo}-{hi})")
    return int(value)


def _zenoh_options(rest: str, spec: str) -> ZenohOptions:
    if rest and not rest.startswith("?"):
        raise ValueError(f"{spec!r}: zenoh options start with '?', e.g. zenoh:?mode=peer")
    query = rest[1:]
    mode, config_file = "peer", None
    connect: list[str] = []
    listen: list[str] = []
    sysid: int | None = None
    telemetry, queue, session, lowlatency = False, DEFAULT_QUEUE_LEN, "", True
    for part in filter(None, query.split("&")):
        if "=" not in part:
            raise ValueError(f"{spec!r}: option {part!r} needs a value (KEY=VALUE)")
        ((key, value),) = parse_qsl(part, keep_blank_values=True)
        if key == "mode":
            if value not in MODES:
                raise ValueError(f"{spec!r}: bad mode={value!r} (one of {', '.join(MODES)})")
            mode = value
        elif key in ("connect", "listen"):
            eps = [e for e in value.split(",") if e]
            if not eps:
                raise ValueError(f"{spec!r}: {key}= needs an endpoint like tcp/127.0.0.1:7447")
            for e in eps:
                try:
                    check_endpoint(e)
                except ValueError as exc:
                    raise ValueError(f"{spec!r}: {key}: {exc}") from None
            (connect if key == "connect" else listen).extend(eps)
        elif key == "config":
            if not value:
                raise ValueError(f"{spec!r}: config= needs a file name")
            if not os.path.isfile(value):
                raise ValueError(f"{spec!r}: config file {value!r} not found")
            config_file = value
        elif key == "sysid":
            sysid = _int_option(key, value, 1, 255, spec)
        elif key == "telemetry":
            if value not in ("0", "1", "true", "false"):
                raise ValueError(f"{spec!r}: bad telemetry={value!r} (0 or 1)")
            telemetry = value in ("1", "true")
        elif key == "queue":
            queue = _int_option(key, value, 1, 10**7, spec)
        elif key == "lowlatency":
            if value not in ("0", "1", "true", "false"):
                raise ValueError(f"{spec!r}: bad lowlatency={value!r} (0 or 1)")
            lowlatency = value in ("1", "true")
        elif key == "session":
            if not re.fullmatch(r"[A-Za-z0-9_.\-]+", value):
                raise ValueError(f"{spec!r}: bad session={value!r} (letters, digits, _ . -)")
            session = value
        else:
            raise ValueError(f"{spec!r}: unknown zenoh option {key!r}")
    if mode == "client" and listen:
        raise ValueError(f"{spec!r}: a client does not listen (drop listen= or use mode=peer)")
    return ZenohOptions(mode=mode, connect=tuple(connect), listen=tuple(listen),
                        config_file=config_file, sysid=sysid, telemetry=telemetry,
                        queue_len=queue, session=session, lowlatency=lowlatency)


def parse_connection(spec: str) -> ConnectionSpec:
    """Parse a connection string (see the module docstring); ValueError naming the bad part."""
    if not isinstance(spec, str) or not spec.strip():
        raise ValueError("empty connection string")
    scheme, sep, rest = spec.strip().partition(":")
    if not sep:
        raise ValueError(f"{spec!r}: expected SCHEME:..., scheme one of {', '.join(SCHEMES)}")
    scheme = scheme.lower()
    if scheme not in SCHEMES:
        raise ValueError(f"{spec!r}: unknown scheme {scheme!r} (one of {', '.join(SCHEMES)})")
    if scheme == "zenoh":
        return ConnectionSpec("zenoh", zenoh=_zenoh_options(rest, spec))
    host, port = _host_port(scheme, rest, spec)
    if scheme == "udpout":
        scheme = "udp"
    return ConnectionSpec(scheme, host, port)


class TcpListenLink:
    """``tcpin:``: a TCP server with the link surface; it serves one client at a time and takes
    the next one when the current one goes away. ``send`` drops data while nobody is connected."""

    def __init__(self, host: str, port: int):
        self.server = TcpServer(host, port)
        self.client: TcpStream | None = None

    @property
    def port(self) -> int:
        return self.server.port

    def open(self) -> TcpListenLink:
        self.server.open()
        return self

    def _accept(self) -> None:
        if self.client is None:
            self.client = self.server.accept(0.0)

    def recv(self) -> bytes:
        self._accept()
        if self.client is None:
            return b""
        try:
            return self.client.recv()
        except LinkClosed:
            self.client.close()
            self.client = None
            return b""

    def send(self, data: bytes) -> None:
        self._accept()
        if self.client is None:
            return
        try:
            self.client.send(data)
        except LinkClosed:
            self.client.close()
            self.client = None

    def wait(self, timeout: float) -> bool:
        sock = self.client.sock if self.client is not None else self.server.sock
        assert sock is not None, "open() first"
        r, _, _ = select.select([sock], [], [], timeout)
        return bool(r)

    def close(self) -> None:
        if self.client is not None:
            self.client.close()
            self.client = None
        self.server.close()


class UdpSpecLink(UdpLink):
    """UdpLink whose ``recv()`` returns the bytes (senders are remembered as peers) and whose
    ``wait(timeout)`` selects, so that it has the same surface as the other links."""

    def recv(self) -> bytes:  # type: ignore[override]
        return b"".join(d for d, _ in super().recv())

    def wait(self, timeout: float) -> bool:
        assert self.sock is not None, "open() first"
        r, _, _ = select.select([self.sock], [], [], timeout)
        return bool(r)


def open_link(spec: str | ConnectionSpec, role: str = "gcs", *, connect_timeout: float = 1.0):
    """An opened link for ``spec``. Every link has ``send(bytes)``, ``recv()`` (never blocks),
    ``wait(timeout) -> bool`` and ``close()``.

    ``role`` matters for zenoh only: ``vehicle`` (publish out, receive in), ``gcs`` (receive
    the out key of ``sysid``, or of every vehicle when the string has no ``sysid``; send to the
    in keys), ``sitl`` and ``autopilot-sim`` (the two ends of the sim link). ``tcp:`` raises
    ConnectionRefusedError when nobody listens.
    """
    if role not in ZENOH_ROLES:
        raise ValueError(f"unknown role {role!r} (one of {', '.join(ZENOH_ROLES)})")
    cs = parse_connection(spec) if isinstance(spec, str) else spec
    if cs.scheme == "tcp":
        stream = tcp_connect(cs.host, cs.port, timeout=connect_timeout)
        if stream is None:
            raise ConnectionRefusedError(f"tcp:{cs.host}:{cs.port}: nobody listens")
        return stream
    if cs.scheme == "tcpin":
        return TcpListenLink(cs.host, cs.port).open()
    if cs.scheme == "udp":
        bind = "127.0.0.1" if cs.host in ("127.0.0.1", "localhost") else "0.0.0.0"
        return UdpSpecLink(bind, 0, (cs.host, cs.port)).open()
    if cs.scheme == "udpin":
        return UdpSpecLink(cs.host, cs.port, None).open()
    return _open_zenoh(cs, role)


def _open_zenoh(cs: ConnectionSpec, role: str):
    from glmav.mav import zenoh_link as zl

    opts = cs.zenoh
    assert opts is not None
    if role == "vehicle":
        link = zl.vehicle_link(opts)
    elif role == "gcs":
        link = zl.gcs_link(opts)
    elif role == "sitl":
        link = zl.sitl_sim_link(opts)
    else:
        link = zl.autopilot_sim_link(opts)
    return link.open()
