"""TcpStream.recv_wait: one blocking receive bounded by its timeout, the other calls still
returning at once on the socket it made blocking."""

import threading
import time

import pytest

from glmav.mav import links
from glmav.mav.links import LinkClosed, TcpServer, tcp_connect


@pytest.fixture
def pair():
    srv = TcpServer("127.0.0.1", 0).open()
    client = tcp_connect("127.0.0.1", srv.port, timeout=5.0)
    server = srv.accept(5.0)
    assert client is not None and server is not None
    try:
        yield client, server
    finally:
        client.close()
        server.close()
        srv.close()


@pytest.mark.parametrize("dontwait", [links.DONTWAIT, 0], ids=["one-recv", "recv-wait-recv"])
def test_recv_wait_times_out_empty_then_takes_what_comes(pair, monkeypatch, dontwait):
    monkeypatch.setattr(links, "DONTWAIT", dontwait)
    a, b = pair
    t0 = time.perf_counter()
    assert b.recv_wait(0.05) == b""
    assert time.perf_counter() - t0 >= 0.045  # SO_RCVTIMEO (or the select) waited it out
    a.send(b"now")
    t0 = time.perf_counter()
    assert b.recv_wait(5.0) == b"now"  # waiting bytes: at once, not after the timeout
    assert time.perf_counter() - t0 < 1.0
    later = threading.Timer(0.05, a.send, (b"later",))
    later.start()
    assert b.recv_wait(5.0) == b"later"  # bytes that come during the wait end it
    later.join()


def test_the_other_calls_do_not_block_once_recv_wait_made_the_socket_blocking(pair):
    a, b = pair
    assert b.recv_wait(0.01) == b""
    t0 = time.perf_counter()
    assert b.recv() == b""  # nothing waiting: at once (MSG_DONTWAIT), not SO_RCVTIMEO later
    assert b.recv_spin(0.0) == b""
    assert time.perf_counter() - t0 < 0.01
    # more than the kernel buffers take: send queues the rest and returns, flush says so
    big = b"x" * (8 << 20)
    b.max_queue_bytes = len(big)
    t0 = time.perf_counter()
    b.send(big)
    assert not b.flush()
    assert time.perf_counter() - t0 < 1.0
    got = 0
    while got < len(big):
        got += len(a.recv_wait(1.0))
        b.flush()
    assert got == len(big) and b.flush()


def test_a_timeout_below_a_microsecond_is_a_plain_receive(pair):
    a, b = pair
    t0 = time.perf_counter()
    assert b.recv_wait(1e-9) == b""  # SO_RCVTIMEO of 0 would wait for ever
    assert time.perf_counter() - t0 < 0.5
    a.send(b"x")
    deadline = time.monotonic() + 5.0
    data = b""
    while not data and time.monotonic() < deadline:
        data = b.recv_wait(1e-9)
    assert data == b"x"


def test_recv_wait_reports_a_closed_peer(pair):
    a, b = pair
    a.close()
    with pytest.raises(LinkClosed):
        b.recv_wait(5.0)
