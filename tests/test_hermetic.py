"""The default-port sentinel of tests/hermetic.py sees what it must see."""

from __future__ import annotations

import socket
import time

from tests.hermetic import touched_ports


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
