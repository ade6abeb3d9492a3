"""Failsafes on the real processes: the offboard stream stops; the simulator dies and returns."""

from __future__ import annotations

import math
import time

import pytest

from autopilot.commander.modes import Mode
from autopilot.mavlink.commands import mode_from_custom
from tests.e2e_vehicle import PX4_OFFBOARD, M, Vehicle

pytestmark = [pytest.mark.processes, pytest.mark.slow]


def _mode(v: Vehicle) -> Mode | None:
    return mode_from_custom(v.heartbeat().custom_mode)


def test_offboard_stream_loss_holds_then_lands():
    """Setpoints stop: HOLD (STATUSTEXT) 0.5 s after the last one, LAND OFFBOARD_LAND_S later
    (set to 1 s here), then on the ground and disarmed. Real time: the rule is 0.5 s of
    vehicle time, and --speed 1 makes that wall time."""
    v = Vehicle(speed=1.0)
    try:
        assert v.ready() is not None, v.logs()
        for name, value in (("OFFBOARD_LAND_S", 1.0), ("CLIMB_SPEED_M_S", 2.0),
                            ("LAND_SPEED_M_S", 1.0)):
            assert v.set_param(name, value).param_value == value
        assert v.climb_to(2.0, 60.0), v.logs()
        v.stream = (0.0, 0.0, -2.0)
        assert v.settle(0.5)
        ack = v.command(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 6, 0)
        assert ack.result == M.MAV_RESULT_ACCEPTED
        assert v.settle(1.0)
        assert v.heartbeat().custom_mode == PX4_OFFBOARD
        sp = v.last_sp_t
        while v.last_sp_t == sp:  # stop right after a setpoint went out (at vehicle time tv_last)
            v.recv(0.005)
        v.stream = None
        tv_last = v.t_vehicle
        assert v.wait_text("Failsafe: offboard lost, holding", 30.0) is not None, v.texts
        tv_hold = v.text_time("Failsafe: offboard lost, holding")
        assert 0.45 <= tv_hold - tv_last <= 0.6, tv_hold - tv_last  # vehicle time
        assert _mode(v) == Mode.HOLD
        p = v.position()
        assert math.dist(p, (0.0, 0.0, -2.0)) < 0.1  # holding where it was
        assert v.wait_text("Failsafe: landing", 30.0) is not None, v.texts
        tv_land = v.text_time("Failsafe: landing")
        assert 0.95 <= tv_land - tv_hold <= 1.1, tv_land - tv_hold  # OFFBOARD_LAND_S
        assert _mode(v) == Mode.LAND
        st = v.wait("EXTENDED_SYS_STATE",
                    lambda m: m.landed_state == M.MAV_LANDED_STATE_ON_GROUND, 40.0)
        assert st is not None, v.texts
        assert v.settle(0.3)
        assert not v.armed()
    finally:
        v.close()


def test_simulator_killed_in_flight_then_restarted():
    """kill -9 the simulator in the air: the GCS keeps getting HEARTBEAT (wall-clock keep-alive)
    and a STATUSTEXT within 1 s; a new simulator is reconnected, telemetry flows again from the
    new world (on the ground at home) and the vehicle can be armed again. No offboard stream, so
    the run is at twice real time."""
    v = Vehicle(speed=2.0)
    try:
        assert v.ready() is not None, v.logs()
        assert v.climb_to(2.0, 60.0), v.logs()
        tv_kill = v.t_vehicle
        t_kill = time.monotonic()
        v.sim.kill()
        t_text = v.wait_text("Failsafe: sim link lost", 2.0, since=t_kill)
        assert t_text is not None and t_text - t_kill < 1.0, v.texts
        beats = []
        while time.monotonic() - t_kill < 3.2:
            if v.wait("HEARTBEAT", timeout=0.2) is not None:
                beats.append(time.monotonic() - t_kill)
        gaps = [b - a for a, b in zip(beats, beats[1:], strict=False)]
        assert len(beats) >= 3 and max(gaps) < 1.5, beats
        hb = v.last["HEARTBEAT"]
        assert hb.system_status == M.MAV_STATE_CRITICAL and mode_from_custom(
            hb.custom_mode) == Mode.LAND
        st = v.wait("SYS_STATUS")
        assert not st.onboard_control_sensors_health & M.MAV_SYS_STATUS_SENSOR_GPS
        pos = v.wait("LOCAL_POSITION_NED", timeout=1.0)
        assert pos is None  # no sim, no state streams (time stands still)
        t_restart = time.monotonic()
        v.restart_sim()
        assert v.wait_text("Sim link restored", 30.0, since=t_restart) is not None, v.logs()
        assert v.wait_text("Disarmed: sim restarted", 5.0, since=t_restart) is not None
        m = v.wait("LOCAL_POSITION_NED", timeout=5.0)
        assert m is not None and abs(m.z) < 0.05  # the new world: on the ground
        assert m.time_boot_ms * 1e-3 > tv_kill  # the vehicle's clock went on, not back to 0
        assert v.settle(1.0)  # and it runs
        assert "sim link back" in v.ap.text()
        hb = v.heartbeat()
        assert hb.system_status == M.MAV_STATE_STANDBY
        assert v.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_ACCEPTED
        v.close()
        assert "out of order 0," in v.ap.text()  # the new run's clock was taken over, not refused
    finally:
        v.close()
