"""Zenoh session options, the key layout and the per-process session pool.

Key layout (one MAVLink frame per sample on the ``mavlink`` keys, encoding
application/octet-stream):

* ``glmav/<sysid>/mavlink/out``  frames from the vehicle (autopilot -> ground stations)
* ``glmav/<sysid>/mavlink/in``   frames to the vehicle (ground stations -> autopilot)
* ``glmav/<sysid>/sim/sensor``   sim link, sitl -> autopilot; one sample = the frames of one step
* ``glmav/<sysid>/sim/actuator`` sim link, autopilot -> sitl
* ``glmav/<sysid>/telemetry/<MSG_NAME>`` optional decoded JSON (pymavlink ``to_dict``)
* ``glmav/<sysid>/alive``        liveliness token of the autopilot holding the system id
* ``glmav/<sysid>/sim/alive``    liveliness token of the simulator of that vehicle

A process taking a system id asks for its token first and refuses to start when another live
session holds it (:func:`claim_token`); HEARTBEAT samples of vehicle links carry their
session id as attachment, so a ground station can tell two publishers of one sysid apart.

Default session (no ``config=`` file): peer mode on loopback only. Multicast scouting is off (no
packet leaves the machine); instead every peer tries to listen on the rendezvous endpoint
``tcp/127.0.0.1:7447`` (best effort: the first process gets it, or a ``glmav-router`` does), also
listens on an ephemeral loopback port, and connects to the rendezvous. Gossip scouting then tells
each peer the others' ephemeral endpoints, so the peers end up fully meshed and do not depend on
the first process staying alive. Explicit ``connect=`` / ``listen=`` replace these defaults.

Default sessions use zenoh's low-latency unicast transport (QoS off): a shorter round trip on
loopback (bench/bench_zenoh.py). A session with zenoh's standard transport (a stock zenohd, or
``lowlatency=0``) still connects and exchanges samples with it (tested); ``lowlatency=0`` keeps
zenoh's defaults, priorities included.

A zenoh JSON5 file given as ``config`` is used as is (transport included); explicit mode /
connect / listen options are applied on top of it.

One session per process and configuration: :func:`acquire_session` opens it on first use and
counts users; :func:`release_session` closes it with the last one.
"""

from __future__ import annotations

import json
import re
import threading
import time
from dataclasses import dataclass

import zenoh

DEFAULT_ZENOH_PORT = 7447
RENDEZVOUS = f"tcp/127.0.0.1:{DEFAULT_ZENOH_PORT}"
EPHEMERAL_LOOPBACK = "tcp/127.0.0.1:0"
MODES = ("peer", "client", "router")
DEFAULT_QUEUE_LEN = 4096

ENCODING_MAVLINK = zenoh.Encoding.APPLICATION_OCTET_STREAM
ENCODING_JSON = zenoh.Encoding.APPLICATION_JSON

_ENDPOINT_RE = re.compile(r"^(tcp|udp|tls|quic|ws|unixsock-stream)/(.+)$")
_HOSTPORT_RE = re.compile(r"^(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_.\-]+):(\d{1,5})$")


class SysidInUse(RuntimeError):
    """Another live session already holds this system id's liveliness token."""


@dataclass(frozen=True)
class ZenohOptions:
    """What a ``zenoh:`` connection string says. Empty connect/listen mean the defaults above."""

    mode: str = "peer"
    connect: tuple[str, ...] = ()
    listen: tuple[str, ...] = ()
    config_file: str | None = None
    sysid: int | None = None  # None: not given (vehicle roles use 1, the GCS role all)
    telemetry: bool = False
    queue_len: int = DEFAULT_QUEUE_LEN
    session: str = ""  # links with different names get different sessions in one process
    lowlatency: bool = True  # zenoh's low-latency unicast transport (QoS off)

    def session_key(self) -> tuple:
        """What identifies the session these options need (sysid, telemetry, queue do not)."""
        return (self.mode, self.connect, self.listen, self.config_file, self.session,
                self.lowlatency)


def check_endpoint(endpoint: str) -> str:
    """``endpoint`` if it is a zenoh locator like ``tcp/127.0.0.1:7447``; ValueError otherwise."""
    m = _ENDPOINT_RE.match(endpoint)
    if m is None:
        raise ValueError(f"bad zenoh endpoint {endpoint!r}: expected PROTO/ADDRESS, "
                         f"e.g. tcp/127.0.0.1:{DEFAULT_ZENOH_PORT}")
    proto, addr = m.groups()
    if proto in ("tcp", "udp", "tls", "quic"):
        hp = _HOSTPORT_RE.match(addr)
        if hp is None or int(hp.group(2)) > 65535:
            raise ValueError(f"bad zenoh endpoint {endpoint!r}: expected {proto}/HOST:PORT")
    return endpoint


def _endpoints_config(opts: ZenohOptions) -> tuple[list[str], list[str], bool]:
    """(connect, listen, listen_best_effort) for ``opts``: the loopback defaults or the explicit
    endpoints."""
    if opts.mode == "router":
        return list(opts.connect), list(opts.listen or (RENDEZVOUS,)), False
    if opts.mode == "client":
        return list(opts.connect or (RENDEZVOUS,)), list(opts.listen), False
    if opts.connect or opts.listen:
        listen = list(opts.listen or (EPHEMERAL_LOOPBACK,))
        return list(opts.connect), listen, False
    return [RENDEZVOUS], [RENDEZVOUS, EPHEMERAL_LOOPBACK], True


def build_config(opts: ZenohOptions) -> zenoh.Config:
    """The zenoh.Config of ``opts`` (see the module docstring)."""
    connect, listen, best_effort = _endpoints_config(opts)
    if opts.config_file is not None:
        cfg = zenoh.Config.from_file(opts.config_file)
        cfg.insert_json5("mode", json.dumps(opts.mode))
        if opts.connect:
            cfg.insert_json5("connect/endpoints", json.dumps(connect))
        if opts.listen:
            cfg.insert_json5("listen/endpoints", json.dumps(listen))
        return cfg
    doc = {
        "mode": opts.mode,
        "connect": {"endpoints": connect},
        "listen": {"endpoints": listen},
        "scouting": {
            "multicast": {"enabled": False},
            "gossip": {"enabled": True},
        },
    }
    if opts.lowlatency:
        # shorter loopback round trips (bench/bench_zenoh.py); turns zenoh's priorities off
        doc["transport"] = {"unicast": {"lowlatency": True, "qos": {"enabled": False}}}
    if best_effort:
        # the rendezvous port may already be taken by another peer or a router: not an error
        doc["listen"]["exit_on_failure"] = False
        doc["listen"]["timeout_ms"] = 0
        doc["connect"]["exit_on_failure"] = False
        doc["connect"]["timeout_ms"] = 0
    if opts.mode == "peer" and opts.connect and not opts.listen:
        doc["connect"]["exit_on_failure"] = False
    return zenoh.Config.from_json5(json.dumps(doc))


# --- keys ---------------------------------------------------------------------------------------

_KEY_SYSID_RE = re.compile(r"^glmav/(\d+)/")


def key_mavlink_out(sysid: int | str) -> str:
    return f"glmav/{sysid}/mavlink/out"


def key_mavlink_in(sysid: int | str) -> str:
    return f"glmav/{sysid}/mavlink/in"


def key_sim_sensor(sysid: int) -> str:
    return f"glmav/{sysid}/sim/sensor"


def key_sim_actuator(sysid: int) -> str:
    return f"glmav/{sysid}/sim/actuator"


def key_telemetry(sysid: int, msg_name: str) -> str:
    return f"glmav/{sysid}/telemetry/{msg_name}"


def key_alive(sysid: int) -> str:
    return f"glmav/{sysid}/alive"


def key_sim_alive(sysid: int) -> str:
    return f"glmav/{sysid}/sim/alive"


def sysid_of_key(key: str) -> int | None:
    """The system id in a ``glmav/<sysid>/...`` key, or None when the key has none (or > 255)."""
    m = _KEY_SYSID_RE.match(key)
    if m is None:
        return None
    v = int(m.group(1))
    return v if 0 < v < 256 else None


# --- session pool -------------------------------------------------------------------------------

_pool_lock = threading.Lock()
_pool: dict[tuple, list] = {}  # session_key -> [session, users]


def acquire_session(opts: ZenohOptions) -> zenoh.Session:
    """The process's session for ``opts``, opened on first use. Pair with release_session().
    A session that cannot open (client with no router, busy listen port) raises ConnectionError."""
    key = opts.session_key()
    with _pool_lock:
        entry = _pool.get(key)
        if entry is None or entry[0].is_closed():
            try:
                session = zenoh.open(build_config(opts))
            except zenoh.ZError as exc:
                raise ConnectionError(f"zenoh session ({opts.mode}) did not open: {exc}") from None
            entry = [session, 0]
            _pool[key] = entry
        entry[1] += 1
        return entry[0]


def release_session(opts: ZenohOptions) -> None:
    """Drop one user of the session of ``opts``; the last one closes it."""
    key = opts.session_key()
    with _pool_lock:
        entry = _pool.get(key)
        if entry is None:
            return
        entry[1] -= 1
        if entry[1] <= 0:
            del _pool[key]
            entry[0].close()


def claim_token(session: zenoh.Session, key: str, *, settle_s: float = 0.3,
                connect_s: float = 2.0) -> zenoh.LivelinessToken:
    """Declare the liveliness token ``key`` unless another session holds it (SysidInUse).

    Waits up to ``connect_s`` for the session to reach a router or peer, then asks for the
    token during ``settle_s`` (declarations need tens of ms to propagate: one query right after
    opening can miss a token that is there)."""
    end = time.monotonic() + connect_s
    info = session.info
    while time.monotonic() < end and not (list(info.routers_zid()) or list(info.peers_zid())):
        time.sleep(0.01)
    end = time.monotonic() + settle_s
    while True:
        replies = session.liveliness().get(key, timeout=min(settle_s, 0.2))
        if any(r.ok is not None for r in replies):
            raise SysidInUse(key)
        if time.monotonic() >= end:
            break
        time.sleep(0.05)
    return session.liveliness().declare_token(key)


def open_sessions() -> int:
    """How many pooled sessions are open (for tests and diagnostics)."""
    with _pool_lock:
        return len(_pool)
