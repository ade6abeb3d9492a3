"""Automatic pairing (glmav.process, --pair auto) of a lockstep pair started by hand: both ends
pin themselves to the CPU of their port, or leave their masks alone with --pair off."""

from __future__ import annotations

import os
import socket

import pytest

from glmav.process import available_cpus, pair_cpu, pair_on_one_cpu
from tests.procs import Proc, free_port

pytestmark = pytest.mark.processes


def _affinity(pid: int) -> set[int]:
    return os.sched_getaffinity(pid)


@pytest.mark.processes
@pytest.mark.parametrize("pair", ["auto", "off"])
def test_processes_started_by_hand_share_the_cpu_of_their_port(pair):
    """Default options: both ends pin themselves to pair_cpu(port) once connected on loopback;
    --pair off leaves both masks alone."""
    port = free_port()
    cpu = pair_cpu(port)
    sim = Proc("sitl.server", "--scenario", "hover", "--duration", "600", "--port", str(port),
               "--speed", "1", "--pair", pair)
    ap = Proc("autopilot.server", "--scenario", "hover", "--sim-port", str(port), "--no-gcs",
              "--pair", pair)
    try:
        assert sim.wait_for("lockstep on", 20) is not None, sim.text() + ap.text()
        if pair == "auto":
            assert sim.wait_for(f"paired with the autopilot on CPU {cpu}", 5) is not None
            assert ap.wait_for(f"paired with the simulator on CPU {cpu}", 5) is not None
            assert _affinity(sim.p.pid) == {cpu} and _affinity(ap.p.pid) == {cpu}
        else:
            assert "paired" not in sim.text() + ap.text()
            assert _affinity(sim.p.pid) == set(available_cpus())
            assert _affinity(ap.p.pid) == set(available_cpus())
    finally:
        ap.kill()
        sim.terminate()


def test_a_pairing_that_cannot_be_made_says_why_and_changes_nothing():
    """No pinning without both ends on this host, nor onto a CPU outside this process's mask:
    (None, a one-line reason) and the mask as it was."""
    before = os.sched_getaffinity(0)
    a, b = socket.socketpair()
    try:
        cpu, why = pair_on_one_cpu(a, 4560)
        assert cpu is None and "is not on this host" in why
    finally:
        a.close()
        b.close()
    srv = socket.create_server(("127.0.0.1", 0))
    cli = socket.create_connection(srv.getsockname())
    conn, _ = srv.accept()
    try:
        outside = max(available_cpus()) + 1  # a CPU this process may not run on
        cpu, why = pair_on_one_cpu(cli, 4560, cpus=[outside])
        assert cpu is None
        assert why == f"CPU {outside} is not one of this process's CPUs {available_cpus()}"
    finally:
        for s in (cli, conn, srv):
            s.close()
    assert os.sched_getaffinity(0) == before
