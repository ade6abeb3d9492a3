"""A silent peer on the sim link: a stall that the other side waits out, or a clock that ran on.

The simulator waits for a silent autopilot (a scripted client) and goes on from the same step.
A scripted simulator on a test socket sends lockstep steps, falls silent for longer than
``--link-timeout``, then goes on either with the next step (a lockstep simulator that was
descheduled or paused: a stall, reported, no failsafe) or with a step half a second later (a
simulator that kept flying without the answers, not lockstep: the link failsafe).
"""

from __future__ import annotations

import socket
import time

import pytest
from pymavlink.dialects.v20 import common as M

from glmav.mav import hil
from glmav.mav.codec import StreamParser
from tests.procs import Proc, free_port

pytestmark = pytest.mark.processes


def _step(c: socket.socket, parser: StreamParser, t_us: int) -> None:
    """One step's frames (hovering at 10 m), and its answer."""
    state = hil.hil_state_from_truth(t_us * 1e-6, (0, 0, -10), (0, 0, 0), (1, 0, 0, 0),
                                     (0, 0, 0), (0, 0, -9.81), (0.8272, 0.1491, 488.0))
    c.sendall(hil.encode_hil_state_quaternion(state._replace(time_usec=t_us))
              + hil.encode_hil_sensor(hil.HilSensor(t_us, *([0.0] * 13), 0)))
    while True:
        got = [f for f in parser.feed(c.recv(65536)) if f.msgid == hil.MSG_ID_HIL_ACTUATOR_CONTROLS]
        if got:
            assert hil.decode_hil_actuator_controls(got[-1].payload).time_usec == t_us
            return


def _texts(sock: socket.socket) -> list[str]:
    mav = M.MAVLink(None)
    mav.robust_parsing = True
    out = []
    while True:
        try:
            data = sock.recv(65536)
        except BlockingIOError:
            return out
        out += [m.text for m in mav.parse_buffer(data) or [] if m.get_type() == "STATUSTEXT"]


@pytest.mark.parametrize("resume_us", [1000, 500_000], ids=["next-step", "clock-ran-on"])
def test_a_silent_simulator_is_a_stall_unless_its_clock_ran_on(resume_us):
    srv = socket.create_server(("127.0.0.1", 0))
    tel = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    tel.bind(("127.0.0.1", 0))
    tel.setblocking(False)
    ap = Proc("autopilot.server", "--scenario", "hover", "--sim-port",
              str(srv.getsockname()[1]), "--link-timeout", "0.3", "--pair", "off", "--gcs",
              f"udp:127.0.0.1:{tel.getsockname()[1]}")
    try:
        srv.settimeout(60)
        c, _ = srv.accept()
        c.settimeout(10)
        parser = StreamParser()
        t_us = 0
        for _ in range(200):
            _step(c, parser, t_us)
            t_us += 1000
        last = t_us - 1000
        assert ap.wait_for("stalled, waiting for the simulator", 5) is not None, ap.text()
        time.sleep(0.5)
        _step(c, parser, last + resume_us)
        for k in range(1, 51):  # the flight goes on
            _step(c, parser, last + resume_us + 1000 * k)
        if resume_us == 1000:
            assert ap.wait_for("resumed where it stopped", 5) is not None, ap.text()
            assert "safe state" not in ap.text()
        else:
            line = ap.wait_for("ran 0.500 s on without the autopilot (not lockstep): safe state",
                               5)
            assert line is not None, ap.text()
            assert "resumed where it stopped" not in ap.text()
        time.sleep(0.5)
        texts = _texts(tel)
        assert "Sim link stalled: waiting for the simulator" in texts, texts
        if resume_us == 1000:
            assert any(t.startswith("Sim link stalled 0.") and t.endswith(" s, resumed")
                       for t in texts), texts
            assert "Failsafe: sim link lost" not in texts
        else:
            assert "Failsafe: sim link lost" in texts, texts
        srv.close()  # the simulator gone: no reconnect to its backlog before the SIGTERM
        c.close()
    finally:
        srv.close()
        ap.terminate()
        tel.close()
    # counted in the closing line (the test's own pauses after the resume are stalls too)
    assert "sim link stalls 0," not in ap.text() and "sim link stalls " in ap.text(), ap.text()


def test_the_simulator_waits_out_a_silent_autopilot_and_goes_on_from_the_same_step():
    """A client that answers, falls silent for 0.8 s, then answers again: in lockstep (the
    default) the simulator waits, reports the stall, and flies every step once; no timeout."""
    srv_port = free_port()
    sim = Proc("sitl.server", "--scenario", "hover", "--duration", "0.3", "--port", str(srv_port),
               "--actuator-timeout", "0.3")
    try:
        assert sim.wait_for("listening", 60) is not None, sim.text()
        c = socket.create_connection(("127.0.0.1", srv_port), timeout=10)
        parser, answered, paused = StreamParser(), 0, False
        while True:
            try:
                data = c.recv(65536)
            except ConnectionResetError:  # the simulator ended with our last answer unread
                break
            if not data:
                break
            for f in parser.feed(data):
                if f.msgid != hil.MSG_ID_HIL_SENSOR:
                    continue
                if answered == 100 and not paused:
                    paused = True
                    time.sleep(0.8)
                t = hil.decode_hil_sensor(f.payload).time_usec
                assert t == answered * 1000  # every step once, in order: nothing skipped
                c.sendall(hil.encode_hil_actuator_controls(
                    hil.hil_actuator_controls(t, (0.5, 0.5, 0.0, 0.0), True)))
                answered += 1
        c.close()
        assert sim.wait(20) == 0, sim.text()
    finally:
        sim.kill()
    out = sim.text()
    assert "sim link stalled: no HIL_ACTUATOR_CONTROLS for 0.3" in out, out
    assert "at t = 0.100 s; waiting (lockstep)" in out, out
    assert "s at t = 0.100 s; resumed where it stopped" in out, out
    assert "lockstep steps 300, freewheel 0, timeouts 0, stalls 1," in out, out
