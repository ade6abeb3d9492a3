"""Hermetic test runs: a sentinel on the default ports proves no test touches them.

While the suite runs, every default port that is free (a vehicle started by hand or by
``make sim`` may hold some of them) is bound by this module: the PX4 SITL ports a user's vehicle
uses (sim TCP 4560, GCS UDP 14550 / 14540 that autopilots send to, UDP 18570 / 14580 that
vehicle 0 binds) and zenoh's 7447. A test that binds one of them then fails at once (the port is
taken), and one that sends to one (an autopilot started on instance 0 streams telemetry to 14550
and 14540) or connects to one is counted here; at the end of the session the run fails, naming
the ports, so a test that would disturb (or be disturbed by) a live vehicle cannot pass.
"""

from __future__ import annotations

import errno
import socket

import pytest

SENTINEL_UDP = (14540, 14550, 14580, 18570)
SENTINEL_TCP = (4560, 7447)

_sockets: list[tuple[str, int, socket.socket]] = []


def _bind(kind: int, port: int) -> socket.socket | None:
    s = socket.socket(socket.AF_INET, kind)
    try:
        s.bind(("127.0.0.1", port))
    except OSError as e:
        s.close()
        if e.errno == errno.EADDRINUSE:
            return None  # someone else's vehicle (or another test run): nothing to guard here
        raise
    if kind == socket.SOCK_STREAM:
        s.listen(16)
    s.setblocking(False)
    return s


def pytest_sessionstart(session):
    for port in SENTINEL_UDP:
        s = _bind(socket.SOCK_DGRAM, port)
        if s is not None:
            _sockets.append(("udp", port, s))
    for port in SENTINEL_TCP:
        s = _bind(socket.SOCK_STREAM, port)
        if s is not None:
            _sockets.append(("tcp", port, s))


def touched_ports(sockets) -> list[str]:
    """``"udp 14550 (3 datagrams)"`` per sentinel socket that received anything."""
    hits = []
    for kind, port, s in sockets:
        n = 0
        while True:
            try:
                if kind == "udp":
                    s.recv(65536)
                else:
                    conn, _ = s.accept()
                    conn.close()
            except (BlockingIOError, InterruptedError):
                break
            n += 1
        if n:
            hits.append(f"{kind} {port} ({n} {'datagrams' if kind == 'udp' else 'connections'})")
    return hits


def pytest_sessionfinish(session, exitstatus):
    hits = touched_ports(_sockets)
    for _, _, s in _sockets:
        s.close()
    _sockets.clear()
    if hits:
        session.config.pluginmanager.get_plugin("terminalreporter").write_line(
            "not hermetic: tests used the default ports " + ", ".join(hits), red=True)
        session.exitstatus = pytest.ExitCode.TESTS_FAILED
