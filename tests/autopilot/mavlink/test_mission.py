"""Mission protocol: a 5-item upload, every MISSION_ACK error, download, clear, vehicle-side
retries and timeout, and MISSION_ITEM_REACHED while a fake measurement flies the mission."""

from __future__ import annotations

import math
import struct

import pytest
from numpy.testing import assert_allclose

from autopilot.commander.modes import Mode
from autopilot.mavlink.mission import MAX_RETRIES, RETRY_S
from tests.gcs_surface import HOME, Link, M, command, fly, make, meas, of_type, step

WP, TO, LAND = M.MAV_CMD_NAV_WAYPOINT, M.MAV_CMD_NAV_TAKEOFF, M.MAV_CMD_NAV_LAND
LOCAL, REL = M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT


def item(seq, cmd=WP, frame=LOCAL, x=0.0, y=0.0, z=-3.0, p1=0.0, p2=0.0, p4=math.nan):
    if frame == LOCAL:
        xi, yi = int(round(x * 1e4)), int(round(y * 1e4))
    else:
        xi, yi = int(round(x * 1e7)), int(round(y * 1e7))
    return M.MAVLink_mission_item_int_message(1, 1, seq, frame, cmd, 0, 1, p1, p2, 0.0, p4,
                                              xi, yi, z, 0)


FIVE = [item(0, TO, z=-3.0), item(1, x=4.0, z=-3.0, p1=1.0, p4=90.0),
        item(2, x=4.0, y=3.0, z=-4.0, p2=0.3), item(3, x=0.0, y=3.0, z=-3.0),
        item(4, LAND, x=0.0, y=0.0, z=0.0)]


def f32(v):
    return struct.unpack("<f", struct.pack("<f", v))[0]


def upload(link, s, items, t=0.0):
    msgs = link.send(s, M.MAVLink_mission_count_message(1, 1, len(items), 0), t)
    for it in items:
        req = of_type(msgs, "MISSION_REQUEST_INT")
        if not req:
            break
        assert req[-1].seq == it.seq
        msgs = link.send(s, it, t)
    return msgs


def test_upload_five_and_download_and_clear():
    s, fm = make()
    link = Link()
    ack = of_type(upload(link, s, FIVE), "MISSION_ACK")
    assert len(ack) == 1 and ack[0].type == M.MAV_MISSION_ACCEPTED
    assert [st.command for st in fm.mission] == ["TAKEOFF", "WAYPOINT", "WAYPOINT", "WAYPOINT",
                                                  "LAND"]
    assert_allclose(fm.mission[1].p_ned_m, (4.0, 0.0, -3.0))
    assert_allclose(fm.mission[1].yaw_rad, math.pi / 2)
    assert (fm.mission[1].hold_s, fm.mission[2].acceptance_radius_m) == (1.0, f32(0.3))
    cnt = of_type(link.send(s, M.MAVLink_mission_request_list_message(1, 1, 0)), "MISSION_COUNT")
    assert cnt[0].count == 5
    for it in FIVE:
        got = of_type(link.send(s, M.MAVLink_mission_request_int_message(1, 1, it.seq, 0)),
                      "MISSION_ITEM_INT")[0]
        assert (got.seq, got.command, got.frame, got.x, got.y, got.z) == (
            it.seq, it.command, it.frame, it.x, it.y, it.z)
    ack = of_type(link.send(s, M.MAVLink_mission_clear_all_message(1, 1, 0)), "MISSION_ACK")
    assert ack[0].type == M.MAV_MISSION_ACCEPTED and fm.mission == []
    cnt = of_type(link.send(s, M.MAVLink_mission_request_list_message(1, 1, 0)), "MISSION_COUNT")
    assert cnt[0].count == 0


@pytest.mark.parametrize("bad, code", [
    (item(2, cmd=M.MAV_CMD_NAV_LOITER_TO_ALT), M.MAV_MISSION_UNSUPPORTED),
    (item(2, frame=M.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT), M.MAV_MISSION_UNSUPPORTED_FRAME),
    (item(2, frame=M.MAV_FRAME_BODY_FRD), M.MAV_MISSION_UNSUPPORTED_FRAME),
    (item(2, p1=-1.0), M.MAV_MISSION_INVALID_PARAM1),
    (item(2, p2=math.inf), M.MAV_MISSION_INVALID_PARAM2),
    (item(2, p4=math.inf), M.MAV_MISSION_INVALID_PARAM4),
    (item(2, frame=REL, x=95.0, y=8.5, z=3.0), M.MAV_MISSION_INVALID_PARAM5_X),
    (item(2, frame=REL, x=47.4, y=190.0, z=3.0), M.MAV_MISSION_INVALID_PARAM6_Y),
    (item(2, z=math.nan), M.MAV_MISSION_INVALID_PARAM7),
    (item(2, z=5.0), M.MAV_MISSION_INVALID_PARAM7),  # below home
    (item(2, x=300.0), M.MAV_MISSION_DENIED),  # outside the geofence
    (item(3), M.MAV_MISSION_INVALID_SEQUENCE),
])
def test_item_errors(bad, code):
    s, fm = make()
    link = Link()
    msgs = link.send(s, M.MAVLink_mission_count_message(1, 1, 5, 0))
    for it in FIVE[:2]:
        msgs = link.send(s, it)
    msgs = link.send(s, bad)
    ack = of_type(msgs, "MISSION_ACK")
    assert len(ack) == 1 and ack[0].type == code and of_type(msgs, "STATUSTEXT")
    assert fm.mission == [] and not link.send(s, FIVE[3])  # the transfer is over


@pytest.mark.parametrize("count, mtype, code", [(501, 0, M.MAV_MISSION_NO_SPACE),
                                                 (2, 3, M.MAV_MISSION_UNSUPPORTED)])
def test_count_errors(count, mtype, code):
    s, fm = make()
    ack = of_type(Link().send(s, M.MAVLink_mission_count_message(1, 1, count, mtype)),
                  "MISSION_ACK")
    assert ack[0].type == code


def test_global_items_convert_about_home():
    s, fm = make()
    lat = math.degrees(HOME[0]) + math.degrees(10.0 / 6371000.0)
    items = [item(0, TO, REL, math.degrees(HOME[0]), math.degrees(HOME[1]), 5.0),
             item(1, WP, REL, lat, math.degrees(HOME[1]), 6.0)]
    assert of_type(upload(Link(), s, items), "MISSION_ACK")[0].type == M.MAV_MISSION_ACCEPTED
    assert_allclose(fm.mission[1].p_ned_m, (10.0, 0.0, -6.0), atol=0.02)


def test_duplicate_item_and_vehicle_side_retries():
    s, fm = make()
    link = Link()
    link.send(s, M.MAVLink_mission_count_message(1, 1, 2, 0), 0.0)
    msgs = link.send(s, FIVE[0], 0.0)
    assert of_type(link.send(s, FIVE[0], 0.01), "MISSION_REQUEST_INT")[0].seq == 1  # duplicate
    assert of_type(msgs, "MISSION_REQUEST_INT")[0].seq == 1
    assert not s.mission.tick(0.01 + RETRY_S * 0.5)
    got = []
    t = 0.01
    for _ in range(MAX_RETRIES + 1):
        t += RETRY_S
        got += Link.decode(s.mission.tick(t))
    assert [m.seq for m in of_type(got, "MISSION_REQUEST_INT")] == [1] * MAX_RETRIES
    ack = of_type(got, "MISSION_ACK")
    assert len(ack) == 1 and ack[0].type == M.MAV_MISSION_OPERATION_CANCELLED


def test_mission_item_reached_while_flying_it():
    s, fm = make()
    link = Link()
    step(fm, meas(0.0))
    upload(link, s, FIVE)
    assert command(link, s, M.MAV_CMD_COMPONENT_ARM_DISARM, 1)[0] == M.MAV_RESULT_ACCEPTED
    assert command(link, s, M.MAV_CMD_MISSION_START, 0)[0] == M.MAV_RESULT_ACCEPTED
    assert fm.mode == Mode.MISSION
    _, p, _, msgs = fly(fm, 0.02, 70.0, dt=0.02, surface=s)
    reached = [m.seq for m in of_type(msgs, "MISSION_ITEM_REACHED")]
    assert reached == [0, 1, 2, 3, 4]
    current = [m.seq for m in of_type(msgs, "MISSION_CURRENT")]
    assert sorted(set(current)) == [0, 1, 2, 3, 4] and current == sorted(current)
    assert not fm.armed() and abs(p[0]) < 1e-6 and abs(p[1]) < 1e-6
    last = of_type(msgs, "MISSION_CURRENT")[-1]
    assert last.mission_state == M.MISSION_STATE_COMPLETE


def test_set_current_by_message_and_by_command():
    """MISSION_SET_CURRENT answers MISSION_CURRENT; DO_SET_MISSION_CURRENT (224) ACKs and
    MISSION_CURRENT follows; a missing item is DENIED with a STATUSTEXT and changes nothing."""
    s, fm = make()
    link = Link()
    step(fm, meas(0.0))
    upload(link, s, FIVE)
    cur = of_type(link.send(s, M.MAVLink_mission_set_current_message(1, 1, 3)),
                  "MISSION_CURRENT")
    assert [(c.seq, c.total) for c in cur] == [(3, 5)] and fm.mission_current == 3
    res, msgs = command(link, s, M.MAV_CMD_DO_SET_MISSION_CURRENT, 1, 0)
    assert res == M.MAV_RESULT_ACCEPTED and fm.mission_current == 1
    assert [c.seq for c in of_type(msgs, "MISSION_CURRENT")] == [1]
    res, msgs = command(link, s, M.MAV_CMD_DO_SET_MISSION_CURRENT, -1, 0)
    assert res == M.MAV_RESULT_ACCEPTED and fm.mission_current == 1
    for bad in (5.0, math.nan, 1.5):
        res, msgs = command(link, s, M.MAV_CMD_DO_SET_MISSION_CURRENT, bad, 0)
        assert res == M.MAV_RESULT_DENIED and of_type(msgs, "STATUSTEXT")
        assert fm.mission_current == 1
    # a download marks the current item
    got = of_type(link.send(s, M.MAVLink_mission_request_int_message(1, 1, 1, 0)),
                  "MISSION_ITEM_INT")[0]
    assert got.current == 1
