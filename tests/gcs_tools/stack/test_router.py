"""glmav-router: arguments, signals, a busy port, and sessions that recover when it restarts."""

import os
import signal
import time

import pytest

from gcs_tools.stack import router
from glmav.mav.zenoh_config import ZenohOptions
from glmav.mav.zenoh_link import ZenohLink
from tests.procs import Proc, free_port

TIMEOUT = 10.0  # s: a child interpreter starts in ~0.5 s on a loaded 2-core machine
RECOVERY_BOUND = 6.0  # s: zenoh retries a lost connection after 1 s, backing off to 4 s


def _router(port: int) -> Proc:
    p = Proc("gcs_tools.stack.router", "--listen", f"tcp/127.0.0.1:{port}")
    assert p.wait_for("listening on", TIMEOUT) is not None, p.text()
    return p


@pytest.mark.parametrize("argv, fragment", [
    (["--listen", "127.0.0.1:7447"], "bad zenoh endpoint '127.0.0.1:7447'"),
    (["--listen", "tcp/127.0.0.1"], "expected tcp/HOST:PORT"),
    (["--connect", "udp/host"], "expected udp/HOST:PORT"),
    (["--config", "/nonexistent.json5"], "config file '/nonexistent.json5' not found"),
    (["--port", "7447"], "unrecognized arguments"),
])
def test_bad_arguments_exit_2_with_one_line(argv, fragment, capsys):
    assert router.main(argv) == 2
    err = capsys.readouterr().err
    assert fragment in err
    assert err.count("\n") == 1


@pytest.mark.processes
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_runs_until_a_signal_and_exits_0(sig):
    port = free_port()
    p = _router(port)
    try:
        assert f"listening on tcp/127.0.0.1:{port}" in p.text()
        os.kill(p.p.pid, sig)
        assert p.wait(TIMEOUT) == 0
        assert "glmav-router: stopped" in p.text()
    finally:
        p.kill()


@pytest.mark.processes
def test_busy_port_exits_1():
    port = free_port()
    first = _router(port)
    try:
        second = Proc("gcs_tools.stack.router", "--listen", f"tcp/127.0.0.1:{port}")
        assert second.wait(TIMEOUT) == 1
        assert "cannot start" in second.text()
        assert second.text().count("\n") == 0  # one line
    finally:
        first.kill()


def _flows(pub: ZenohLink, sub: ZenohLink, timeout: float) -> float | None:
    """Seconds until a sample sent now (and every 20 ms) reaches ``sub``; None on timeout."""
    sub.recv_samples()
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        pub.send(b"ping")
        if sub.wait(0.02) and sub.recv():
            return time.monotonic() - t0
    return None


@pytest.mark.processes
@pytest.mark.parametrize("mode", ["client", "peer"])
def test_sessions_recover_when_the_router_restarts(mode):
    """Two sessions connected only through a router (subprocess); kill it, restart it on the same
    port: samples flow again within RECOVERY_BOUND, without touching the sessions (~2 s in all,
    not marked slow)."""
    port = free_port()
    ep = (f"tcp/127.0.0.1:{port}",)
    r = _router(port)
    pub = sub = None
    try:
        pub = ZenohLink(ZenohOptions(mode=mode, connect=ep, session="p"), "glmav/1/x", None,
                        split_frames=False).open()
        # two peers that join a router close together sometimes never match (zenoh 1.10 gossip
        # race, docs/architecture.md; seen ~1 run in 5 of the suite at once, and still now and
        # then 0.5 s apart): join one at a time, and a peer that has not matched joins again.
        # What this test holds is the recovery after the restart, below. Clients route through
        # the router: one try.
        tries = 3 if mode == "peer" else 1
        for _ in range(tries):
            time.sleep(0.5)
            sub = ZenohLink(ZenohOptions(mode=mode, connect=ep, session="s"), None,
                            "glmav/1/x").open()
            if _flows(pub, sub, TIMEOUT) is not None:
                break
            sub.close()
            sub = None
        assert sub is not None, f"no sample in {tries} sessions of {TIMEOUT} s each"
        r.kill()
        if mode == "client":  # clients only talk through the router: nothing flows now
            time.sleep(0.3)
            assert _flows(pub, sub, 0.5) is None
        r = _router(port)
        t_back = _flows(pub, sub, RECOVERY_BOUND)
        assert t_back is not None, f"no sample within {RECOVERY_BOUND} s of the restart"
    finally:
        for link in (pub, sub):
            if link is not None:
                link.close()
        r.kill()
