"""Automatic pairing of a lockstep pair on one CPU (glmav.process, --pair auto)."""

from __future__ import annotations

import socket

import pytest

from glmav.process import pair_cpu, same_host


@pytest.mark.parametrize(("port", "cpus", "cpu"), [
    (4560, [0, 1], 0), (4561, [0, 1], 1), (4562, [0, 1], 0), (4563, [2, 5, 7], 2),
    (4564, [2, 5, 7], 5),
    (50001, [0, 1], 1),  # any port: (port - 4560) round the CPUs, as both ends compute it
])
def test_the_cpu_of_a_sim_port_is_that_of_its_instance(port, cpus, cpu):
    assert pair_cpu(port, cpus) == cpu


def test_a_loopback_connection_is_same_host_and_a_socketpair_is_not_ip():
    srv = socket.create_server(("127.0.0.1", 0))
    try:
        cli = socket.create_connection(srv.getsockname())
        conn, _ = srv.accept()
        assert same_host(cli) and same_host(conn)
        cli.close()
        conn.close()
    finally:
        srv.close()
    a, b = socket.socketpair()
    assert not same_host(a)  # AF_UNIX: no address to compare
    a.close()
    b.close()


def test_unconnected_socket_is_not_same_host():
    s = socket.socket()
    assert not same_host(s)
    s.close()
