"""gcs_tools.vehicle.fly / setpoint.stream against the autopilot's real FlightManager + GcsSurface
in memory: a perfectly tracking plant (position = reference, clamped at the ground) stepped at 50 Hz
on a fake clock, its telemetry decoded by the client. Deterministic and fast; the same flights
through the real processes are in test_gcs_cli_e2e.py."""

from __future__ import annotations

import math

import pytest

from autopilot.commander.modes import Mode
from gcs_tools.plans.files import load_plan
from gcs_tools.vehicle import client as gc
from gcs_tools.vehicle.fly import fly
from gcs_tools.vehicle.setpoint import Setpoint, stream
from tests.gcs_link import plant_client as _vehicle


def _mission(tmp_path, text):
    f = tmp_path / "m.csv"
    f.write_text(text)
    return load_plan(f)


def test_fly_reaches_every_item_and_ends_landed_and_disarmed(tmp_path):
    items = _mission(tmp_path, "command,x_m,y_m,z_m,hold_s\nTAKEOFF,0,0,-3,0\n"
                               "WAYPOINT,2,0,-3,0\nWAYPOINT,2,2,-3,1\nWAYPOINT,0,2,-3,0\n"
                               "LAND,0,2,0,0\n")
    c, link, fm = _vehicle()
    lines: list[str] = []
    assert fly(c, items, report=lines.append) == [0, 1, 2, 3, 4]
    assert not fm.armed() and fm.mission_done
    assert link.p == pytest.approx((0.0, 2.0, 0.0), abs=1e-6)
    assert max(-p[2] for _, p in link.path) == pytest.approx(3.0, abs=0.05)
    assert any(math.dist(p, (2, 2, -3)) < 0.05 for _, p in link.path)  # it went there
    assert lines[0] == "system 1: uploaded 5 items" and lines[-1] == "system 1: landed and disarmed"
    assert sum("reached" in ln for ln in lines) == 5


def test_fly_takes_off_first_and_lands_when_the_mission_does_not(tmp_path):
    items = _mission(tmp_path, "x_m,y_m,z_m\n2,0,-4\n0,0,-4\n")
    c, link, fm = _vehicle()
    lines: list[str] = []
    assert fly(c, items, report=lines.append) == [0, 1]
    assert "system 1: taking off to 4 m" in lines and "system 1: landing" in lines
    assert not fm.armed() and link.p == pytest.approx((0.0, 0.0, 0.0), abs=1e-6)


def test_fly_fails_when_the_vehicle_leaves_the_mission(tmp_path):
    items = _mission(tmp_path, "command,x_m,y_m,z_m\nTAKEOFF,0,0,-3\nWAYPOINT,5,0,-3\n"
                               "LAND,5,0,0\n")

    def failsafe(link):  # a failsafe while flying to item 1: the vehicle lands
        if link.fm.mode == Mode.MISSION and link.fm.mission_current == 1 and link.p[0] > 1.0:
            link.fm.land(link.t_sim)

    c, link, fm = _vehicle(failsafe)
    with pytest.raises(gc.ClientError, match=r"left MISSION mode \(now LAND\) before item 1"):
        fly(c, items, report=lambda line: None)


def test_fly_stops_on_a_refused_mission(tmp_path):
    items = _mission(tmp_path, "command,x_m,y_m,z_m\nTAKEOFF,0,0,-3\nWAYPOINT,450,0,-3\n")
    c, link, fm = _vehicle()
    with pytest.raises(gc.MissionError, match="refused the mission: DENIED"):
        fly(c, items, report=lambda line: None)
    assert not fm.armed()  # nothing after the refusal


def test_setpoint_stream_switches_to_offboard_after_the_lead_and_reaches(tmp_path, flying_client):
    c, link, fm = flying_client
    c.arm()
    c.takeoff(2.0)
    assert c.wait_message("HEARTBEAT", lambda m: gc.mode_name(m.custom_mode) == "HOLD"
                          and -c.latest("LOCAL_POSITION_NED").z > 1.9, 30.0) is not None
    sent = len(link.sent)
    t = stream(c, [Setpoint(0.0, (1.0, -1.0, -2.5), math.radians(45))], hold_s=1.0,
               report=lambda line: None)
    msgs = link.sent[sent:]
    kinds = [m.get_type() for m in msgs]
    first_mode = kinds.index("COMMAND_LONG")
    # PX4's rule: setpoints stream before the switch (0.5 s lead at 20 Hz: ~10)
    assert kinds[:first_mode].count("SET_POSITION_TARGET_LOCAL_NED") >= 9
    assert msgs[first_mode].command == 176 and msgs[first_mode].param2 == 6.0  # OFFBOARD
    assert 0.0 < t < 10.0 and fm.mode == Mode.HOLD
    assert math.dist(link.p, (1.0, -1.0, -2.5)) < 0.3
    sps = [m for m in msgs if m.get_type() == "SET_POSITION_TARGET_LOCAL_NED"]
    assert sps[-1].yaw == pytest.approx(math.radians(45))
