"""The simulator's end-of-scenario notice (a HEARTBEAT with MAV_STATE_POWEROFF, glmav.mav.hil)
and what the autopilot makes of it: "simulation ended", not the sim-link-lost failsafe; the
interactive worlds (``interactive = true``) run until stopped unless --duration is given."""

from __future__ import annotations

import math
import signal
import socket

import pytest
from pymavlink.dialects.v20 import common as mavlink

from autopilot.commander.modes import Mode
from autopilot.control.gains import load_gains
from autopilot.navigation.flight_plan import load_flight_plan
from experiments.closed_loop import make_cores
from glmav.mav import hil
from glmav.mav.codec import StreamParser
from glmav.params import load_vehicle
from sitl.scenario import load_scenario
from sitl.wire import SimWire
from tests.procs import Proc, free_port


def test_the_notice_is_a_poweroff_heartbeat_pymavlink_reads():
    frame = hil.encode_sim_ended(seq=7, sysid=3)
    msg = mavlink.MAVLink(None).parse_char(frame)
    assert msg.get_type() == "HEARTBEAT" and msg.get_srcSystem() == 3 and msg.get_seq() == 7
    assert (msg.type, msg.autopilot, msg.system_status) == (
        mavlink.MAV_TYPE_GENERIC, mavlink.MAV_AUTOPILOT_INVALID, mavlink.MAV_STATE_POWEROFF)
    (f,) = StreamParser().feed(frame)
    assert f.msgid == hil.MSG_ID_HEARTBEAT and hil.is_sim_ended(f.payload)


@pytest.mark.parametrize("autopilot, status", [
    (mavlink.MAV_AUTOPILOT_PX4, mavlink.MAV_STATE_ACTIVE),  # a vehicle's heartbeat
    (mavlink.MAV_AUTOPILOT_INVALID, mavlink.MAV_STATE_ACTIVE),  # a GCS's
    (mavlink.MAV_AUTOPILOT_PX4, mavlink.MAV_STATE_POWEROFF),  # an autopilot shutting down
])
def test_other_heartbeats_are_not_the_notice(autopilot, status):
    payload = mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_GENERIC, autopilot, 0, 0,
                                                status, 3).pack(mavlink.MAVLink(None))[10:-2]
    assert not hil.is_sim_ended(payload)


def test_a_trimmed_payload_is_still_read():
    # a payload shorter than the message (MAVLink 2 trims trailing zeros) is zero-extended
    full = hil.encode_sim_ended()[10:-2]
    assert hil.is_sim_ended(full[:-1]) and not hil.is_sim_ended(full + b"\x00")


def test_the_core_reports_the_end_and_takes_no_failsafe():
    sim, ap = make_cores(load_scenario("hover"), load_flight_plan("hover"), load_gains("robust"),
                         load_vehicle(), load_vehicle(nominal=True))
    wire = SimWire(sim.vehicle, sim.home)
    to_ap = StreamParser()
    for _ in range(50):
        ap.handle(to_ap.feed(wire.sensor_frames(sim.sensors())))
        sim.step()
    fm = ap.flight
    fm.pop_events()
    assert not ap.sim_ended
    ap.handle(to_ap.feed(wire.end_frame()))
    assert ap.sim_ended and [e.text for e in fm.pop_events()] == ["Simulation ended"]
    ap.handle(to_ap.feed(wire.end_frame()))  # said twice: reported once
    assert fm.pop_events() == [] and fm.mode == Mode.TRAJECTORY and fm.armed()
    ap.new_connection()  # the next simulator starts a new run
    assert not ap.sim_ended


@pytest.mark.parametrize("name, interactive, duration", [
    ("ground", True, 600.0), ("hover", True, 20.0), ("scenario2", False, 40.0),
    ("circle", False, 30.0), ("launch", False, None)])
def test_interactive_worlds_run_until_stopped(name, interactive, duration):
    s = load_scenario(name)
    assert s.interactive is interactive
    if duration is not None:
        assert s.duration_s == duration  # glmav-paper's length, and a paper scenario's run
    assert s.run_duration_s() == (math.inf if interactive else s.duration_s)
    assert s.run_duration_s(12.5) == 12.5  # --duration always wins


@pytest.mark.processes
def test_a_scenario_that_ends_is_reported_as_ended_not_as_a_fault():
    port = free_port()
    gcs = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)  # the ground station's end
    gcs.bind(("127.0.0.1", 0))
    gcs.settimeout(0.2)
    sim = Proc("sitl.server", "--scenario", "circle", "--duration", "1", "--port", str(port),
               "--speed", "0")
    ap = None
    try:
        assert sim.wait_for("listening", 20), sim.text()
        ap = Proc("autopilot.server", "--scenario", "circle", "--sim-port", str(port),
                  "--gcs", f"udp:127.0.0.1:{gcs.getsockname()[1]}", "--once")
        assert ap.wait(60) == 0, ap.text()
        assert sim.wait(20) == 0, sim.text()
        text = ap.text()
        assert "glmav-autopilot: simulation ended" in text, text
        assert "sim link lost" not in text and "safe state" not in text, text
        parser, texts = mavlink.MAVLink(None), []
        while True:
            try:
                data = gcs.recv(65536)
            except OSError:
                break
            texts += [m.text for m in parser.parse_buffer(data) or []
                      if m.get_type() == "STATUSTEXT"]
        assert "Simulation ended" in texts and not any("Failsafe" in t for t in texts), texts
    finally:
        gcs.close()
        for p in (ap, sim):
            if p is not None:
                p.terminate()


@pytest.mark.processes
def test_a_simulator_stopped_by_a_signal_says_the_simulation_ended():
    port = free_port()
    sim = Proc("sitl.server", "--scenario", "hover", "--port", str(port))  # no --duration
    ap = None
    try:
        assert sim.wait_for("listening", 20), sim.text()
        ap = Proc("autopilot.server", "--scenario", "hover", "--sim-port", str(port),
                  "--no-gcs", "--once")
        assert sim.wait_for("lockstep on", 30), sim.text()
        sim.p.send_signal(signal.SIGTERM)  # Ctrl-C / glmav-stack's stop
        assert sim.wait(20) == 0 and ap.wait(60) == 0, sim.text() + ap.text()
        assert "stopped: SIGTERM" in sim.text(), sim.text()
        text = ap.text()
        assert "simulation ended" in text and "sim link lost" not in text, text
    finally:
        for p in (ap, sim):
            if p is not None:
                p.terminate()


@pytest.mark.processes
def test_a_link_that_closes_without_the_notice_is_still_lost():
    port = free_port()
    sim = Proc("sitl.server", "--scenario", "circle", "--duration", "600", "--port", str(port))
    ap = None
    try:
        assert sim.wait_for("listening", 20), sim.text()
        ap = Proc("autopilot.server", "--scenario", "circle", "--sim-port", str(port),
                  "--no-gcs", "--once")
        assert sim.wait_for("lockstep on", 30), sim.text()
        sim.kill()  # no notice
        assert ap.wait(60) == 0, ap.text()
        text = ap.text()
        assert "sim link lost" in text and "simulation ended" not in text, text
    finally:
        for p in (ap, sim):
            if p is not None:
                p.terminate()


def test_the_flight_manager_meets_the_flight_logic_contract():
    import inspect

    from autopilot.commander.modes import FlightManager
    from autopilot.runtime import FlightLogic
    names = [n for n, v in vars(FlightLogic).items() if inspect.isfunction(v)
             and not n.startswith("_")]
    assert "on_sim_ended" in names
    for n in names:
        assert callable(getattr(FlightManager, n, None)), n
        want = list(inspect.signature(getattr(FlightLogic, n)).parameters)
        assert list(inspect.signature(getattr(FlightManager, n)).parameters)[:len(want)] == want
