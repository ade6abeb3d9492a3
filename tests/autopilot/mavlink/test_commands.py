"""COMMAND_LONG / COMMAND_INT: every command's ACK result, arming with and without pre-arm
checks, offboard rules through MAVLink, unknown commands, wrong targets, bad setpoints."""

from __future__ import annotations

import math

import pytest

from autopilot.commander.modes import Mode
from tests.gcs_surface import HOME, Link, M, command, fly, make, meas, of_type, step

ACC, TEMP, DEN, UNS = (M.MAV_RESULT_ACCEPTED, M.MAV_RESULT_TEMPORARILY_REJECTED,
                       M.MAV_RESULT_DENIED, M.MAV_RESULT_UNSUPPORTED)
NAN = math.nan
ALT = HOME[2]


def on_ground():
    s, fm = make()
    step(fm, meas(0.0))
    return s, fm


def flying():
    s, fm = on_ground()
    fm.arm(0.0)
    fm.takeoff(0.0, 5.0)
    fly(fm, 0.02, 12.0)
    fm.pop_events()
    return s, fm


@pytest.mark.parametrize("state, cmd, params, expect", [
    ("ground", 400, (1,), ACC), ("ground", 400, (0,), ACC), ("ground", 400, (2,), DEN),
    ("ground", 400, (NAN,), DEN), ("air", 400, (0,), TEMP), ("air", 400, (0, 21196), ACC),
    ("ground", 22, (0, 0, 0, NAN, 0, 0, ALT + 3), TEMP),  # disarmed
    ("armed", 22, (0, 0, 0, NAN, 0, 0, ALT + 3), ACC),
    ("armed", 22, (0, 0, 0, NAN, 0, 0, NAN), ACC),
    ("armed", 22, (0, 0, 0, NAN, 0, 0, ALT - 3), DEN),
    ("armed", 22, (0, 0, 0, 0, 0, 0, math.inf), DEN),
    ("armed", 22, (0, 0, 0, 0, 0, 0, ALT + 500), DEN),  # above the fence
    ("air", 21, (), ACC), ("ground", 21, (), TEMP),
    ("air", 176, (1, 4, 3), ACC), ("air", 176, (1, 6, 0), TEMP), ("air", 176, (1, 3, 0), DEN),
    ("air", 176, (0, 4, 3), DEN), ("air", 176, (1, NAN, 3), DEN), ("air", 176, (1, 4, 4), TEMP),
    ("air", 176, (1, 4, 6), ACC), ("air", 176, (1, 4, 2), ACC),
    ("air", 300, (0,), TEMP), ("air", 300, (-1,), DEN),
    ("air", 192, (-1, 1, 0, 90, 47.39776, 8.54561, ALT + 6), ACC),
    ("air", 192, (-1, 1, 0, NAN, NAN, NAN, NAN), ACC),
    ("air", 192, (-1, 1, 0, 0, 48.5, 8.54561, ALT + 6), DEN),  # 120 km away: fence
    ("air", 192, (-1, 1, 0, 0, 95.0, 8.5, ALT + 6), DEN), ("ground", 192, (), TEMP),
    ("air", 192, (-1, 1, 0, NAN, math.inf, 8.5, ALT + 6), DEN),  # inf is not "keep"
    ("air", 192, (-1, 1, 0, NAN, 47.39776, -math.inf, ALT + 6), DEN),
    ("ground", 512, (242,), ACC), ("ground", 512, (1234,), DEN), ("ground", 512, (NAN,), DEN),
    ("ground", 31000, (), UNS), ("ground", 246, (1,), UNS),
])
def test_command_ack_results(state, cmd, params, expect):
    s, fm = flying() if state == "air" else on_ground()
    if state == "armed":
        fm.arm(0.0)
    result, msgs = command(Link(), s, cmd, *params, t=12.0)
    assert result == expect
    acks = of_type(msgs, "COMMAND_ACK")
    assert len(acks) == 1 and acks[0].command == cmd
    assert (acks[0].target_system, acks[0].target_component) == (255, 190)
    if expect == DEN:
        assert of_type(msgs, "STATUSTEXT"), "a DENIED ack comes with a reason"


def test_command_int_reposition_and_takeoff_frames():
    s, fm = flying()
    link = Link()
    msg = M.MAVLink_command_int_message(1, 1, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, 192, 0, 0,
                                        -1, 1, 0, NAN, 473977420, 85455940, 7.0)
    ack = of_type(link.send(s, msg, 12.0), "COMMAND_ACK")[0]
    assert ack.result == ACC and fm.mode == Mode.HOLD
    _, p, _, _ = fly(fm, 12.02, 30.0, p0=fm.meas.p_ned_m)
    assert abs(p[2] + 7.0) < 0.05
    bad = M.MAVLink_command_int_message(1, 1, M.MAV_FRAME_BODY_FRD, 192, 0, 0, -1, 1, 0, NAN,
                                        0, 0, 7.0)
    assert of_type(link.send(s, bad, 30.0), "COMMAND_ACK")[0].result == DEN


def test_arm_with_and_without_prearm_checks():
    s, fm = make()  # no measurement yet: pre-arm fails
    link = Link()
    result, msgs = command(link, s, 400, 1)
    assert result == TEMP and not fm.armed()
    assert "Arming denied: no measurement" in [m.text for m in of_type(msgs, "STATUSTEXT")]
    assert command(link, s, 400, 1, 21196)[0] == ACC and fm.armed()


def test_offboard_via_mavlink():
    s, fm = flying()
    link = Link()
    assert command(link, s, 176, 1, 6, 0, t=12.0)[0] == TEMP
    sp = M.MAVLink_set_position_target_local_ned_message(
        0, 1, 1, M.MAV_FRAME_LOCAL_NED, 0b110111111000, 2.0, 0.0, -5.0, 0, 0, 0, 0, 0, 0, 0, 0)
    assert link.send(s, sp, 12.0) == []
    assert command(link, s, 176, 1, 6, 0, t=12.0)[0] == ACC and fm.mode == Mode.OFFBOARD


@pytest.mark.parametrize("frame, mask, values, reason", [
    (M.MAV_FRAME_LOCAL_NED, 0b110111111000, (NAN, 0.0, -5.0), "not finite"),
    (M.MAV_FRAME_LOCAL_NED, 0b110111111000, (1e6, 0.0, -5.0), "geofence"),
    (M.MAV_FRAME_GLOBAL, 0b110111111000, (1.0, 0.0, -5.0), "frame"),  # a global frame
    (M.MAV_FRAME_LOCAL_NED, 0b111111111000 | 512, (1.0, 0.0, -5.0), "force"),
])
def test_bad_setpoints_dropped_counted_warned_once(frame, mask, values, reason):
    s, fm = flying()
    link = Link()
    for k in range(3):
        sp = M.MAVLink_set_position_target_local_ned_message(0, 1, 1, frame, mask, *values,
                                                             0, 0, 0, 0, 0, 0, 0, 0)
        texts = of_type(link.send(s, sp, 12.0 + k * 0.1), "STATUSTEXT")
        assert len(texts) == (1 if k == 0 else 0)
        if k == 0:
            assert reason in texts[0].text
    assert s.counters["setpoints_dropped"] == 3 and fm.offboard.setpoint is None


@pytest.mark.parametrize("target", [(2, 1), (1, 5)])
def test_wrong_target_ignored(target):
    s, fm = on_ground()
    result, msgs = command(Link(), s, 400, 1, target=target)
    assert result is None and msgs == [] and not fm.armed()
