"""The two real processes on loopback: lockstep exactness, fault detection, fuzzed input."""

from __future__ import annotations

import os
import signal
import socket
import time

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from autopilot.control.gains import load_gains
from autopilot.navigation.flight_plan import load_flight_plan
from experiments.closed_loop import run_closed_loop
from glmav.mav import hil
from glmav.mav.codec import StreamParser
from sitl.scenario import load_scenario
from tests.procs import Proc, free_port

pytestmark = pytest.mark.processes


def _fly(tmp_path, scenario: str, duration: float, *extra_ap: str, env=None, start_s=60.0):
    """``start_s``: how long each process may take to start (a cold numba cache: minutes)."""
    port = free_port()
    truth = tmp_path / "truth.npy"
    sim = Proc("sitl.server", "--scenario", scenario, "--duration", str(duration),
               "--port", str(port), "--truth-log", str(truth), env=env)
    assert sim.wait_for("listening", start_s) is not None, sim.text()
    ap = Proc("autopilot.server", "--scenario", scenario, "--sim-port", str(port), "--once",
              "--no-gcs", *extra_ap, env=env)
    try:
        assert sim.wait(60 + start_s) == 0, sim.text()
        assert ap.wait(30) == 0, ap.text()
    finally:
        sim.kill()
        ap.kill()
    return np.load(truth), sim, ap


@pytest.mark.parametrize("scenario,duration", [("hover", 3.0), ("circle", 6.0)])
def test_lockstep_run_equals_in_process_wire_run(tmp_path, scenario, duration):
    """Lockstep is exact: the process pair and the in-process loop that exchanges the same
    frames produce the same trajectory (to 1e-9; in practice bit for bit)."""
    truth, sim, _ = _fly(tmp_path, scenario, duration)
    assert "freewheel 0" in sim.text()
    rec = run_closed_loop(load_scenario(scenario), load_flight_plan(scenario), load_gains("paper"),
                          duration_s=duration, wire=True)
    n = len(rec.t)
    assert truth["t"].shape == (n,)
    np.testing.assert_allclose(truth["t"], rec.t, atol=1e-12)
    np.testing.assert_allclose(truth["x"][:, 0:3], rec.p, atol=1e-9, rtol=0)
    np.testing.assert_allclose(truth["x"][:, 3:6], rec.v, atol=1e-9, rtol=0)
    # the command applied during each step (the last row has no step after it)
    np.testing.assert_allclose(truth["u"][:-1], rec.command[:-1], atol=1e-9, rtol=0)
    # it really tracked the reference (the circle ramps up its speed over 5 s)
    err = np.linalg.norm(truth["x"][:, 0:3] - rec.p_d, axis=1)
    assert err.max() < 0.01
    if scenario == "circle":
        assert np.linalg.norm(rec.p_d[-1] - rec.p_d[0]) > 1.0


@pytest.mark.slow
def test_a_first_run_that_compiles_the_kernels_is_still_exact(tmp_path):
    """A fresh checkout has no numba cache: both processes compile their kernels (seconds)
    before the link starts, not inside a lockstep step, so neither end waits for the other
    longer than the stall threshold and the flight is the in-process one, bit for bit."""
    cold = {"NUMBA_CACHE_DIR": str(tmp_path / "numba-cache")}  # empty: everything compiles
    truth, sim, ap = _fly(tmp_path, "circle", 2.0, env=cold, start_s=900)
    assert any((tmp_path / "numba-cache").rglob("*.nbi"))  # it did compile, into that cache
    # a compile inside a lockstep step would hold it for seconds: a stall both ends report
    assert "freewheel 0, timeouts 0, stalls 0" in sim.text(), sim.text()
    assert "stalled" not in ap.text() and "sim link stalls 0" in ap.text(), ap.text()
    rec = run_closed_loop(load_scenario("circle"), load_flight_plan("circle"), load_gains("paper"),
                          duration_s=2.0, wire=True)
    np.testing.assert_array_equal(truth["x"][:, 0:3], rec.p)
    np.testing.assert_array_equal(truth["u"][:-1], rec.command[:-1])


def test_killing_the_autopilot_is_detected_by_the_simulator(tmp_path):
    port = free_port()
    sim = Proc("sitl.server", "--scenario", "hover", "--duration", "600", "--port", str(port),
               "--speed", "1")
    ap = Proc("autopilot.server", "--scenario", "hover", "--sim-port", str(port), "--no-gcs")
    try:
        assert sim.wait_for("lockstep on", 20) is not None, sim.text() + ap.text()
        time.sleep(0.3)
        t_kill = time.monotonic()
        ap.p.send_signal(signal.SIGKILL)
        t_seen = sim.wait_for("autopilot link lost", 5)
        assert t_seen is not None, sim.text()
        assert t_seen - t_kill < 1.0
    finally:
        ap.kill()
        sim.terminate()


def test_killing_the_simulator_is_detected_by_the_autopilot_and_it_reconnects(tmp_path):
    port = free_port()
    sim = Proc("sitl.server", "--scenario", "hover", "--duration", "600", "--port", str(port),
               "--speed", "1")
    ap = Proc("autopilot.server", "--scenario", "hover", "--sim-port", str(port), "--no-gcs")
    sim2 = None
    try:
        assert sim.wait_for("lockstep on", 20) is not None, sim.text() + ap.text()
        time.sleep(0.3)
        t_kill = time.monotonic()
        os.kill(sim.p.pid, signal.SIGKILL)
        t_seen = ap.wait_for("sim link lost", 5)
        assert t_seen is not None, ap.text()
        assert t_seen - t_kill < 1.0
        sim2 = Proc("sitl.server", "--scenario", "hover", "--duration", "600", "--port",
                    str(port), "--speed", "1")
        assert sim2.wait_for("lockstep on", 20) is not None, sim2.text() + ap.text()
        assert ap.p.poll() is None
    finally:
        for p in (ap, sim, sim2):
            if p is not None:
                p.terminate()


def test_silent_autopilot_times_out_and_is_reported(tmp_path):
    """A client that connects but never answers: the simulator reports and, with
    --on-timeout stop, ends with exit code 3 instead of hanging."""
    port = free_port()
    sim = Proc("sitl.server", "--scenario", "hover", "--duration", "10", "--port", str(port),
               "--on-timeout", "stop", "--actuator-timeout", "0.3")
    try:
        assert sim.wait_for("listening", 20) is not None
        c = socket.create_connection(("127.0.0.1", port))
        # answer the first HIL_SENSOR only, then go silent
        parser = StreamParser()
        while True:
            frames = parser.feed(c.recv(65536))
            s = [f for f in frames if f.msgid == hil.MSG_ID_HIL_SENSOR]
            if s:
                t = hil.decode_hil_sensor(s[0].payload).time_usec
                msg = hil.hil_actuator_controls(t, (0.5, 0.5, 0.0, 0.0), True)
                c.sendall(hil.encode_hil_actuator_controls(msg))
                break
        assert sim.wait(10) == 3, sim.text()
        assert "no HIL_ACTUATOR_CONTROLS for 0.30 s" in sim.text()
        c.close()
    finally:
        sim.kill()


@settings(max_examples=15, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(garbage=st.lists(st.binary(min_size=1, max_size=300), min_size=1, max_size=8))
def test_fuzzed_frames_do_not_crash_the_simulator(fuzz_sim, garbage):
    """Garbage, truncated and corrupted frames on the sim link are dropped; valid actuator
    frames after them still drive the lockstep."""
    port = fuzz_sim
    c = socket.create_connection(("127.0.0.1", port), timeout=5)
    try:
        parser = StreamParser()
        valid = hil.encode_hil_actuator_controls(
            hil.hil_actuator_controls(0, (0.5, 0.5, 0.0, 0.0), True))
        corrupted = bytearray(valid)
        corrupted[12] ^= 0xFF
        for i, g in enumerate(garbage):
            c.sendall(g + (bytes(corrupted) if i % 2 else valid[: len(valid) // 2]))
        # the simulator still answers: it sends sensor frames and accepts a valid reply
        got = []
        end = time.monotonic() + 5
        while not got and time.monotonic() < end:
            got = [f for f in parser.feed(c.recv(65536)) if f.msgid == hil.MSG_ID_HIL_SENSOR]
        assert got
        t = hil.decode_hil_sensor(got[-1].payload).time_usec
        c.sendall(hil.encode_hil_actuator_controls(
            hil.hil_actuator_controls(t, (0.5, 0.5, 0.0, 0.0), True)))
    finally:
        c.close()


@pytest.fixture(scope="module")
def fuzz_sim():
    port = free_port()
    sim = Proc("sitl.server", "--scenario", "hover", "--duration", "3600", "--port", str(port),
               "--speed", "1")
    assert sim.wait_for("listening", 20) is not None
    yield port
    assert sim.p.poll() is None, "the simulator died under fuzzing:\n" + sim.text()
    sim.terminate()


def test_fuzzed_frames_do_not_crash_the_autopilot():
    """A fake simulator sends garbage mixed with valid frames (including NaN payloads); the
    autopilot keeps answering each valid HIL_SENSOR with exactly one actuator message."""
    srv = socket.socket()
    srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    srv.bind(("127.0.0.1", 0))
    srv.listen(1)
    port = srv.getsockname()[1]
    ap = Proc("autopilot.server", "--scenario", "hover", "--sim-port", str(port), "--no-gcs")
    try:
        srv.settimeout(20)
        c, _ = srv.accept()
        c.settimeout(5)
        rng = np.random.default_rng(0)
        state = hil.hil_state_from_truth(0.0, (0, 0, -10), (0, 0, 0), (1, 0, 0, 0), (0, 0, 0),
                                         (0, 0, -9.81), (0.8272, 0.1491, 488.0))
        nan_state = state._replace(rollspeed=float("nan"))
        parser, answered = StreamParser(), 0
        for k in range(200):
            t_us = k * 1000
            sensor = hil.encode_hil_sensor(hil.HilSensor(t_us, *([0.0] * 13), 0))
            st_frame = hil.encode_hil_state_quaternion(
                (nan_state if k % 7 == 3 else state)._replace(time_usec=t_us))
            junk = rng.integers(0, 256, int(rng.integers(0, 64)), dtype=np.uint8).tobytes()
            c.sendall(junk + st_frame + junk[: len(junk) // 2] + sensor)
            while answered < k + 1:
                answered += sum(f.msgid == hil.MSG_ID_HIL_ACTUATOR_CONTROLS
                                for f in parser.feed(c.recv(65536)))
        assert answered == 200
        assert ap.p.poll() is None
        c.close()
    finally:
        ap.terminate()
        srv.close()
