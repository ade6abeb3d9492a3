"""Connection strings: golden parses, one-line errors naming the bad part, open_link round trips."""

import json
import re
import socket
import time

import pytest
from pymavlink.dialects.v20 import common as c

from glmav.mav import connection as cn
from glmav.mav.links import TcpServer, TcpStream
from glmav.mav.simlink import sim_link_spec
from glmav.mav.zenoh_config import (
    EPHEMERAL_LOOPBACK,
    RENDEZVOUS,
    ZenohOptions,
    build_config,
)
from tests.procs import free_port

Z = ZenohOptions


@pytest.mark.parametrize("spec, expected", [
    ("tcp:127.0.0.1:4560", cn.ConnectionSpec("tcp", "127.0.0.1", 4560)),
    ("tcpin:0.0.0.0:4561", cn.ConnectionSpec("tcpin", "0.0.0.0", 4561)),
    ("tcpin:localhost:0", cn.ConnectionSpec("tcpin", "localhost", 0)),
    ("udp:127.0.0.1:14550", cn.ConnectionSpec("udp", "127.0.0.1", 14550)),
    ("udpout:10.0.0.2:14550", cn.ConnectionSpec("udp", "10.0.0.2", 14550)),
    ("UDPIN:0.0.0.0:14540", cn.ConnectionSpec("udpin", "0.0.0.0", 14540)),
    ("udpin:[::1]:14540", cn.ConnectionSpec("udpin", "::1", 14540)),
    ("zenoh:", cn.ConnectionSpec("zenoh", zenoh=Z())),
    ("zenoh:?", cn.ConnectionSpec("zenoh", zenoh=Z())),
    ("zenoh:?mode=peer&sysid=3", cn.ConnectionSpec("zenoh", zenoh=Z(sysid=3))),
    ("zenoh:?mode=client&connect=tcp/127.0.0.1:7447",
     cn.ConnectionSpec("zenoh", zenoh=Z(mode="client", connect=("tcp/127.0.0.1:7447",)))),
    ("zenoh:?connect=tcp/127.0.0.1:7447,tcp/127.0.0.1:7448&listen=tcp/127.0.0.1:0",
     cn.ConnectionSpec("zenoh", zenoh=Z(connect=("tcp/127.0.0.1:7447", "tcp/127.0.0.1:7448"),
                                        listen=("tcp/127.0.0.1:0",)))),
    ("zenoh:?listen=tcp/127.0.0.1:9&listen=udp/127.0.0.1:10&telemetry=1&queue=16&session=a.b",
     cn.ConnectionSpec("zenoh", zenoh=Z(listen=("tcp/127.0.0.1:9", "udp/127.0.0.1:10"),
                                        telemetry=True, queue_len=16, session="a.b"))),
    ("zenoh:?lowlatency=0", cn.ConnectionSpec("zenoh", zenoh=Z(lowlatency=False))),
    ("zenoh:?mode=router&listen=tcp/[::1]:7447",
     cn.ConnectionSpec("zenoh", zenoh=Z(mode="router", listen=("tcp/[::1]:7447",)))),
])
def test_parse_golden(spec, expected):
    assert cn.parse_connection(spec) == expected


@pytest.mark.parametrize("spec, fragment", [
    ("", "empty"),
    ("127.0.0.1:14550", "unknown scheme '127.0.0.1'"),
    ("serial:/dev/ttyUSB0", "unknown scheme 'serial'"),
    ("tcp", "expected SCHEME"),
    ("tcp:127.0.0.1", "expected tcp:HOST:PORT"),
    ("tcp::4560", "expected tcp:HOST:PORT"),
    ("tcp:127.0.0.1:port", "bad port 'port'"),
    ("udp:127.0.0.1:70000", "bad port '70000'"),
    ("udp:127.0.0.1:0", "port 0 is only allowed"),
    ("tcpin:bad host:4560", "bad host 'bad host'"),
    ("zenoh:mode=peer", "start with '?'"),
    ("zenoh:?mode=server", "bad mode='server'"),
    ("zenoh:?connect=127.0.0.1:7447", "bad zenoh endpoint '127.0.0.1:7447'"),
    ("zenoh:?connect=tcp/127.0.0.1", "expected tcp/HOST:PORT"),
    ("zenoh:?listen=tcp/127.0.0.1:99999", "'tcp/127.0.0.1:99999'"),
    ("zenoh:?connect=", "connect= needs an endpoint"),
    ("zenoh:?sysid=0", "bad sysid='0'"),
    ("zenoh:?sysid=256", "bad sysid='256'"),
    ("zenoh:?sysid=x", "bad sysid='x'"),
    ("zenoh:?queue=0", "bad queue='0'"),
    ("zenoh:?telemetry=yes", "bad telemetry='yes'"),
    ("zenoh:?colour=red", "unknown zenoh option 'colour'"),
    ("zenoh:?sysid", "option 'sysid' needs a value"),
    ("zenoh:?config=/nonexistent/z.json5", "config file '/nonexistent/z.json5' not found"),
    ("zenoh:?session=a/b", "bad session='a/b'"),
    ("zenoh:?lowlatency=2", "bad lowlatency='2'"),
    ("zenoh:?mode=client&listen=tcp/127.0.0.1:1", "a client does not listen"),
])
def test_parse_errors_are_one_line_and_name_the_bad_part(spec, fragment):
    with pytest.raises(ValueError) as ei:
        cn.parse_connection(spec)
    msg = str(ei.value)
    assert fragment in msg
    assert "\n" not in msg


def test_zenoh_config_file_is_accepted(tmp_path):
    f = tmp_path / "z.json5"
    f.write_text('{ mode: "peer", scouting: { multicast: { enabled: false } } // comment\n}')
    cs = cn.parse_connection(f"zenoh:?config={f}&listen=tcp/127.0.0.1:0")
    cfg = build_config(cs.zenoh)
    assert json.loads(cfg.get_json("scouting/multicast/enabled")) is False
    assert json.loads(cfg.get_json("listen/endpoints")) == ["tcp/127.0.0.1:0"]


@pytest.mark.parametrize("opts, connect, listen", [
    (Z(), [RENDEZVOUS], [RENDEZVOUS, EPHEMERAL_LOOPBACK]),
    (Z(connect=("tcp/127.0.0.1:9000",)), ["tcp/127.0.0.1:9000"], [EPHEMERAL_LOOPBACK]),
    (Z(listen=("tcp/127.0.0.1:9001",)), [], ["tcp/127.0.0.1:9001"]),
    (Z(mode="client"), [RENDEZVOUS], []),
    (Z(mode="router"), [], [RENDEZVOUS]),
])
def test_default_config_is_loopback_without_multicast(opts, connect, listen):
    cfg = build_config(opts)
    assert json.loads(cfg.get_json("mode")) == opts.mode
    assert json.loads(cfg.get_json("scouting/multicast/enabled")) is False
    assert json.loads(cfg.get_json("connect/endpoints")) == connect
    assert json.loads(cfg.get_json("listen/endpoints")) == listen
    for ep in connect + listen:
        assert ep.startswith("tcp/127.0.0.1:")
    assert json.loads(cfg.get_json("transport/unicast/lowlatency")) is True
    assert json.loads(cfg.get_json("transport/unicast/qos/enabled")) is False


def test_lowlatency_off_keeps_zenoh_transport_defaults():
    cfg = build_config(Z(lowlatency=False))
    assert json.loads(cfg.get_json("transport/unicast/lowlatency")) is False
    assert json.loads(cfg.get_json("transport/unicast/qos/enabled")) is True


def _heartbeat(sysid=1) -> bytes:
    return c.MAVLink_heartbeat_message(2, 12, 129, 7, 4, 3).pack(c.MAVLink(None, sysid, 1))


def _recv_until(link, timeout=2.0) -> bytes:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        link.wait(0.05)
        data = link.recv()
        if data:
            return data
    return b""


def test_open_link_tcpin_and_tcp_round_trip():
    srv = cn.open_link("tcpin:127.0.0.1:0")
    try:
        cli = cn.open_link(f"tcp:127.0.0.1:{srv.port}")
        assert isinstance(cli, TcpStream)
        hb = _heartbeat()
        cli.send(hb)
        assert _recv_until(srv) == hb
        srv.send(hb[::-1])
        assert _recv_until(cli) == hb[::-1]
        cli.close()
    finally:
        srv.close()


def test_open_link_tcp_refused_when_nobody_listens():
    srv = TcpServer("127.0.0.1", 0).open()
    port = srv.port
    srv.close()
    with pytest.raises(ConnectionRefusedError, match=f"tcp:127.0.0.1:{port}"):
        cn.open_link(f"tcp:127.0.0.1:{port}")


def test_open_link_udp_and_udpin_round_trip():
    port = free_port(socket.SOCK_DGRAM)
    server = cn.open_link(f"udpin:127.0.0.1:{port}")
    client = cn.open_link(f"udp:127.0.0.1:{port}")
    try:
        hb = _heartbeat()
        client.send(hb)
        assert _recv_until(server) == hb
        server.send(hb[:5])  # answers whoever talked
        assert _recv_until(client) == hb[:5]
    finally:
        client.close()
        server.close()


def test_open_link_rejects_unknown_role():
    with pytest.raises(ValueError, match="unknown role 'pilot'"):
        cn.open_link("udpin:127.0.0.1:0", role="pilot")


# --- the sim-link spec of the two servers' options (glmav.mav.simlink.sim_link_spec) ------------

SITL_FLAGS, AP_FLAGS = ("--link", "--host", "--port"), ("--sim", "--sim-host", "--sim-port")


@pytest.mark.parametrize("args,listen,flags,expected", [
    ((None, None, None, 0), True, SITL_FLAGS, "tcpin:127.0.0.1:4560"),
    ((None, None, None, 3), False, AP_FLAGS, "tcp:127.0.0.1:4563"),  # PX4: 4560 + instance
    ((None, "10.0.0.2", 5000, 3), False, AP_FLAGS, "tcp:10.0.0.2:5000"),
    ((None, None, 0, 0), True, SITL_FLAGS, "tcpin:127.0.0.1:0"),  # listen on any free port
    (("zenoh:?connect=tcp/127.0.0.1:7447", None, None, 0), True, SITL_FLAGS,
     "zenoh:?connect=tcp/127.0.0.1:7447"),
])
def test_sim_link_spec(args, listen, flags, expected):
    assert sim_link_spec(*args, listen=listen, flags=flags) == expected


@pytest.mark.parametrize("args,listen,flags,message", [
    (("tcp:h:1", None, 4561, 0), False, AP_FLAGS, "--sim replaces --sim-host/--sim-port"),
    (("tcpin:h:1", "h", None, 0), True, SITL_FLAGS, "--link replaces --host/--port"),
    ((None, None, 0, 0), False, AP_FLAGS, "--sim-port: must be in [1, 65535], got 0"),
    ((None, None, 70000, 0), True, SITL_FLAGS, "--port: must be in [0, 65535], got 70000"),
])
def test_sim_link_spec_errors(args, listen, flags, message):
    with pytest.raises(ValueError, match=re.escape(message)):
        sim_link_spec(*args, listen=listen, flags=flags)
