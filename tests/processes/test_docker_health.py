"""docker/healthcheck.py against real processes holding real sockets: it must see sockets by
inode, owned by the process it checks, never somebody else's on the same port."""

from __future__ import annotations

import socket
import subprocess
import sys
import time

import pytest

from tests.docker.test_docker_tools import hc
from tests.procs import free_port

pytestmark = pytest.mark.processes


_HOLDER = """
import socket, sys, time
kind, host, port = sys.argv[1], sys.argv[2], int(sys.argv[3])
if kind == "tcp-listen":
    s = socket.socket(); s.bind((host, port)); s.listen()
elif kind == "tcp-connect":
    s = socket.create_connection((host, port))
else:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM); s.bind((host, port))
print("ready", flush=True)
time.sleep(60)
"""


@pytest.fixture
def holders():
    procs = []

    def start(kind: str, port: int) -> int:
        p = subprocess.Popen([sys.executable, "-c", _HOLDER, kind, "127.0.0.1", str(port)],
                             stdout=subprocess.PIPE, text=True)
        procs.append(p)
        assert p.stdout.readline().strip() == "ready"
        return p.pid

    yield start
    for p in procs:
        p.kill()
        p.wait(5)


@pytest.mark.processes
def test_sitl_healthy_only_with_its_own_listening_socket(holders):
    port = free_port()
    pid = holders("tcp-listen", port)
    argv = ["glmav-sitl", "--port", str(port)]
    assert hc.check("sitl", argv, hc.socket_inodes(pid), 0) is None
    # the same port held by another process does not make this one healthy
    other = holders("udp", free_port(socket.SOCK_DGRAM))
    why = hc.check("sitl", argv, hc.socket_inodes(other), 0)
    assert why == f"sitl: no socket on tcp port {port}"


@pytest.mark.processes
def test_autopilot_needs_gcs_socket_and_sim_connection(holders):
    sim = free_port()
    listener = holders("tcp-listen", sim)
    gcs_port = free_port(socket.SOCK_DGRAM)
    instance = gcs_port - hc.GCS_LOCAL_PORT  # so that 18570 + i is the port bound below
    udp = holders("udp", gcs_port)
    client = holders("tcp-connect", sim)
    argv = ["glmav-autopilot", "--sim-port", str(sim)]
    both = hc.socket_inodes(udp) | hc.socket_inodes(client)
    assert hc.check("autopilot", argv, both, instance) is None
    assert "not connected to the simulator" in hc.check("autopilot", argv,
                                                        hc.socket_inodes(udp), instance)
    # the simulator's listening socket on that port is not a connection to it
    assert "not connected" in hc.check("autopilot", argv, hc.socket_inodes(udp)
                                       | hc.socket_inodes(listener), instance)
    assert "ground-station link" in hc.check("autopilot", argv, hc.socket_inodes(client),
                                             instance)


@pytest.mark.processes
def test_logger_healthy_while_its_file_changes(holders, tmp_path, monkeypatch):
    port = free_port(socket.SOCK_DGRAM)
    pid = holders("udp", port)
    out = tmp_path / "flight.tlog"
    argv = ["glmav-gcs", "log", "--connect", f"udpin:127.0.0.1:{port}", "--out", str(out)]
    inodes = hc.socket_inodes(pid)
    assert "not written yet" in hc.check("logger", argv, inodes, 0)
    out.write_bytes(b"x")
    assert hc.check("logger", argv, inodes, 0) is None
    monkeypatch.setenv("GLMAV_HEALTH_STALE_S", "0.05")
    time.sleep(0.2)
    assert "nothing recorded" in hc.check("logger", argv, inodes, 0)


@pytest.mark.processes
def test_fleet_healthy_only_when_every_vehicle_process_is(holders, capsys):
    """The fleet service (glmav-stack in one container): each child checked on its own."""
    venv = "/opt/glmav/bin"
    assert hc.role_of([f"{venv}/python3", f"{venv}/glmav-stack", "up"]) == "fleet"
    p1, p2 = free_port(), free_port()
    a = holders("tcp-listen", p1)
    stack = (1, [f"{venv}/glmav-stack", "up", "--vehicles", "2"], "fleet")
    sims = [(a, ["python", "-m", "sitl.server", "--instance", "0", "--port", str(p1)], "sitl"),
            (a + 1, ["python", "-m", "sitl.server", "--instance", "1", "--port", str(p2)],
             "sitl")]
    assert hc.check_fleet([stack], set()) == 1
    assert "no sitl/autopilot/logger process yet" in capsys.readouterr().out
    assert hc.check_fleet([stack, *sims], hc.socket_inodes(a)) == 1
    assert f"no socket on tcp port {p2}" in capsys.readouterr().out
    b = holders("tcp-listen", p2)
    assert hc.check_fleet([stack, *sims], hc.socket_inodes(a) | hc.socket_inodes(b)) == 0
    assert "healthy: fleet (2 processes)" in capsys.readouterr().out
