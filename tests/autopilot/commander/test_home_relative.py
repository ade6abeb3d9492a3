"""Measured from home, as PX4: the geofence cylinder (FENCE_RADIUS_M, FENCE_MAX_ALT_M) and the
relative-altitude frames (MAV_FRAME_GLOBAL_RELATIVE_ALT*: commands, setpoints, mission items,
GLOBAL_POSITION_INT.relative_alt) follow DO_SET_HOME; positions stay about the local origin and
AMSL altitudes are unchanged."""

from __future__ import annotations

import dataclasses
import math

import pytest
from numpy.testing import assert_allclose

from autopilot.commander.config import FlightConfig
from autopilot.commander.geofence import Geofence
from autopilot.commander.modes import Mode
from autopilot.mavlink.mission import item_to_step
from glmav.frames import ned_to_geodetic
from tests.gcs_surface import Link, M, command, fly, make, meas, of_type, step


@pytest.mark.parametrize("p, problem", [
    ((35.0, 0.0, -5.0), None),  # 5 m from home, at home's altitude
    ((0.0, 0.0, 0.0), "20.0 m beyond the 10 m fence radius"),  # the origin: 30 m from home
    ((30.0, 0.0, -26.0), "1.0 m above the 20 m fence"),  # 21 m above home (26 m above origin)
    ((30.0, 0.0, -24.0), None),
])
def test_the_cylinder_is_about_home(p, problem):
    fence = Geofence(10.0, 20.0, home_ned=(30.0, 0.0, -5.0))
    assert fence.problem(p) == problem
    assert Geofence(10.0, 20.0).problem((0.0, 0.0, -20.0)) is None  # home at the origin


def _hovering_at_new_home():
    """Armed at 5 m, moved to (20, -10), DO_SET_HOME here: home is (20, -10, -5)."""
    s, fm = make(FlightConfig(fence_radius_m=25.0, fence_max_alt_m=10.0))
    link = Link()
    step(fm, meas(0.0))
    assert fm.arm(0.0).ok and fm.takeoff(0.0, 5.0).ok
    t, p, _, _ = fly(fm, 0.02, 20.0)
    assert fm.reposition(t, (20.0, -10.0, -5.0), None).ok
    t, p, _, _ = fly(fm, t + 0.02, t + 30.0, p0=p)
    res, _ = command(link, s, M.MAV_CMD_DO_SET_HOME, 1, t=t)
    assert res == M.MAV_RESULT_ACCEPTED
    assert_allclose(fm.home_ned, (20.0, -10.0, -5.0), atol=1e-6)
    return s, fm, link, t, p


def test_set_home_moves_the_fence():
    s, fm, link, t, p = _hovering_at_new_home()
    assert fm.fence.home_ned == fm.home_ned
    assert fm.in_fence((30.0, -10.0, -14.0))  # 10 m from home, 9 m above it (14 above origin)
    assert not fm.in_fence((-8.0, -10.0, -5.0))  # 28 m from home (12.8 m from the origin)
    assert not fm.in_fence((20.0, -10.0, -15.5))  # 10.5 m above home
    fm.set_config(dataclasses.replace(fm.config, fence_radius_m=30.0))  # FENCE_RADIUS_M set
    assert fm.fence.home_ned == fm.home_ned and fm.in_fence((-8.0, -10.0, -5.0))


def test_relative_altitudes_are_above_the_new_home():
    s, fm, link, t, p = _hovering_at_new_home()
    # GLOBAL_POSITION_INT at home's altitude: relative_alt 0, alt AMSL 488 + 5 m
    _, _, _, msgs = fly(fm, t + 0.02, t + 1.0, p0=p, surface=s, link=link)
    gp = of_type(msgs, "GLOBAL_POSITION_INT")[-1]
    assert abs(gp.relative_alt) <= 1 and abs(gp.alt - 493_000) <= 1
    # DO_REPOSITION 3 m above home (GLOBAL_RELATIVE_ALT_INT), 5 m north of it: 8 m above origin
    lat, lon, _ = ned_to_geodetic((25.0, -10.0, 0.0), s.home)
    ack = of_type(link.send(s, M.MAVLink_command_int_message(
        1, 1, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_CMD_DO_REPOSITION, 0, 0, -1, 0, 0, 0,
        round(math.degrees(lat) * 1e7), round(math.degrees(lon) * 1e7), 3.0), t), "COMMAND_ACK")
    assert ack[0].result == M.MAV_RESULT_ACCEPTED
    t, p, _, _ = fly(fm, t + 0.02, t + 30.0, p0=p)
    assert_allclose(p, (25.0, -10.0, -8.0), atol=0.02)  # degE7: ~1 cm
    # the same in AMSL (GLOBAL_INT): 491 m is 3 m above the origin, whatever home is
    ack = of_type(link.send(s, M.MAVLink_command_int_message(
        1, 1, M.MAV_FRAME_GLOBAL_INT, M.MAV_CMD_DO_REPOSITION, 0, 0, -1, 0, 0, 0,
        round(math.degrees(lat) * 1e7), round(math.degrees(lon) * 1e7), 491.0), t), "COMMAND_ACK")
    assert ack[0].result == M.MAV_RESULT_ACCEPTED
    t, p, _, _ = fly(fm, t + 0.02, t + 30.0, p0=p)
    assert_allclose(p, (25.0, -10.0, -3.0), atol=0.02)
    # a mission waypoint 2 m above home: 7 m above the origin
    item = M.MAVLink_mission_item_int_message(
        1, 1, 0, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_CMD_NAV_WAYPOINT, 0, 1, 0, 0, 0,
        math.nan, round(math.degrees(lat) * 1e7), round(math.degrees(lon) * 1e7), 2.0)
    assert_allclose(item_to_step(item, s.home, fm).p_ned_m[2], -7.0, atol=1e-3)
    assert fm.mode == Mode.HOLD


def test_a_setpoint_in_the_relative_frame_is_above_home():
    from autopilot.mavlink import setpoints
    s, fm, link, t, p = _hovering_at_new_home()
    lat, lon, _ = ned_to_geodetic((22.0, -10.0, 0.0), s.home)
    msg = M.MAVLink_set_position_target_global_int_message(
        0, 1, 1, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, 0b110111111000,
        round(math.degrees(lat) * 1e7), round(math.degrees(lon) * 1e7), 4.0, 0, 0, 0, 0, 0, 0,
        0, 0)
    sp = setpoints.decode(msg, p, 0.0, s.home, fm.home_ned[2])
    assert not sp.reason
    assert_allclose(sp.p, (22.0, -10.0, -9.0), atol=0.02)  # 4 m above home, 9 above origin
    sp0 = setpoints.decode(msg, p, 0.0, s.home)  # home at the origin: 4 m above it
    assert_allclose(sp0.p[2], -4.0, atol=1e-9)
