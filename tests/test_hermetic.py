"""The default-port sentinel of tests/hermetic.py sees what it must see."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time

import pytest

from tests.hermetic import default_port_of, held_message, touched_ports
from tests.procs import ROOT


def test_sentinel_counts_datagrams_and_connections():
    udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    udp.bind(("127.0.0.1", 0))
    udp.setblocking(False)
    tcp = socket.socket()
    tcp.bind(("127.0.0.1", 0))
    tcp.listen(4)
    tcp.setblocking(False)
    quiet = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    quiet.bind(("127.0.0.1", 0))
    quiet.setblocking(False)
    sockets = [("udp", 1, udp), ("tcp", 2, tcp), ("udp", 3, quiet)]
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as out:
            for _ in range(3):
                out.sendto(b"x", udp.getsockname())
        c = socket.create_connection(tcp.getsockname())
        time.sleep(0.05)  # the datagrams and the connection are local: delivered at once
        assert touched_ports(sockets) == ["udp 1 (3 datagrams)", "tcp 2 (1 connections)"]
        assert touched_ports(sockets) == []  # drained
        c.close()
    finally:
        for _, _, s in sockets:
            s.close()


def test_free_instance_keeps_clear_of_the_ports_live_vehicles_send_to():
    """A live vehicle k sends telemetry to 14550 + k without binding it: that port looks free,
    yet it is the scripts port (14540 + k') of instance k' = k + 10, so k' is not free."""
    from tests.procs import free_instance, vehicle_ports

    assert vehicle_ports(250) & vehicle_ports(260) == {14800}
    assert free_instance([260, 261], taken={250}) == 261
    assert free_instance([250, 290], taken={250}) is None  # 290: 14540 + 290 = 14580 + 250


@pytest.mark.parametrize("k", [10, 30, 40, 4030])
def test_free_instance_never_takes_nor_probes_an_instance_on_a_default_port(k):
    """14540 + 10 = 14550, 14550 + 30 = 14580, 14540 + 40 = 14580, 14540 + 4030 = 18570: such an
    instance is skipped without a bind (a probe of a default port is itself a hermetic failure)."""
    from tests.procs import DEFAULT_UDP, free_instance, vehicle_ports

    assert vehicle_ports(k) & DEFAULT_UDP
    assert free_instance([k]) is None
    assert free_instance([k, 261]) == 261


@pytest.mark.parametrize(("kind", "address", "port"), [
    (socket.SOCK_DGRAM, ("127.0.0.1", 14550), 14550),
    (socket.SOCK_DGRAM, ("10.0.0.2", 14540), 14540),  # any host: a GCS elsewhere on the LAN
    (socket.SOCK_DGRAM, ("127.0.0.1", 4560), None),  # 4560 is the simulator's TCP port
    (socket.SOCK_STREAM, ("127.0.0.1", 4560), 4560),
    (socket.SOCK_STREAM, ("127.0.0.1", 7447), 7447),
    (socket.SOCK_STREAM, ("127.0.0.1", 14550), None),
    (socket.SOCK_DGRAM, ("127.0.0.1", 14551), None),
    (socket.SOCK_DGRAM, ("127.0.0.1", 0), None),
])
def test_default_port_of_names_the_guarded_ports_by_socket_type(kind, address, port):
    with socket.socket(socket.AF_INET, kind) as s:
        assert default_port_of(s, address) == port


def test_held_message_names_every_held_port():
    line = held_message(["udp 14550", "tcp 4560"])
    assert line.startswith("WARNING: default ports already held by another program")
    assert "udp 14550, tcp 4560" in line and "\n" not in line


_GUARDED_RUN = '''
import socket, subprocess, sys
import pytest

def test_sends_to_14550():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.sendto(b"x", ("127.0.0.1", 14550))

def test_sends_to_14540_and_swallows_the_error():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.sendto(b"x", ("127.0.0.1", 14540))
        except OSError:
            pass

def test_binds_4560():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 4560))

def test_connects_to_7447():
    with socket.socket() as s:
        s.connect_ex(("127.0.0.1", 7447))

def test_starts_a_process_unmarked():
    subprocess.run([sys.executable, "-c", "pass"], check=True)

@pytest.mark.processes
def test_starts_a_process_marked():
    subprocess.run([sys.executable, "-c", "pass"], check=True)

def test_sends_to_a_free_port():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as r, \\
            socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        r.bind(("127.0.0.1", 0))
        s.sendto(b"x", r.getsockname())
        assert r.recv(1) == b"x"
'''


@pytest.mark.processes
def test_the_guards_fail_a_run_that_uses_a_default_port_or_an_unmarked_process(tmp_path):
    """A pytest run with this plugin on a tiny test file: each use of a default port and the
    unmarked process fail their test (by name and port), the clean tests pass, and the ports
    this very session's sentinel holds are reported as held by another program."""
    (tmp_path / "conftest.py").write_text("from tests.hermetic import *  # noqa: F403\n")
    (tmp_path / "pytest.ini").write_text("[pytest]\nmarkers =\n    processes: starts processes\n")
    (tmp_path / "test_guarded.py").write_text(_GUARDED_RUN)
    r = subprocess.run([sys.executable, "-m", "pytest", "-p", "no:cacheprovider", "-rf",
                        str(tmp_path)], cwd=tmp_path, capture_output=True, text=True,
                       timeout=120, env=dict(os.environ, PYTHONPATH=str(ROOT)))
    out = r.stdout
    assert r.returncode == 1, out + r.stderr
    assert "5 failed, 2 passed" in out, out
    for name, what in [("test_sends_to_14550", "sendto to the default port udp 14550"),
                       ("test_sends_to_14540_and_swallows_the_error",
                        "sendto to the default port udp 14540"),
                       ("test_binds_4560", "bind to the default port tcp 4560"),
                       ("test_connects_to_7447", "connect_ex to the default port tcp 7447"),
                       ("test_starts_a_process_unmarked", "starts a process")]:
        assert f"not hermetic: test_guarded.py::{name}: {what}" in out, (name, out)
    held = [line for line in out.splitlines() if line.startswith("WARNING: default ports")]
    assert len(held) == 2, out  # the header and the summary
    assert all("udp 14550" in line and "tcp 4560" in line for line in held), held
