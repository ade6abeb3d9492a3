"""Offboard setpoint messages through the surface (autopilot.mavlink.setpoints): every type_mask
combination PX4 accepts, the local / offset / body frames, SET_POSITION_TARGET_GLOBAL_INT,
SET_ATTITUDE_TARGET (attitude or body rates + thrust) and the new commands (RTL,
DO_CHANGE_SPEED, DO_PAUSE_CONTINUE)."""

from __future__ import annotations

import math

import pytest
from numpy.testing import assert_allclose

from autopilot.commander.modes import Mode
from glmav.frames import ned_to_geodetic
from tests.gcs_surface import HOME, Link, M, command, fly, make, meas, of_type, step

ACC, TEMP, DEN, UNS = (M.MAV_RESULT_ACCEPTED, M.MAV_RESULT_TEMPORARILY_REJECTED,
                       M.MAV_RESULT_DENIED, M.MAV_RESULT_UNSUPPORTED)
IGN_P, IGN_V, IGN_A = 0b111, 0b111000, 0b111000000
IGN_YAW, IGN_RATE = 1024, 2048


def flying(yaw=0.0):
    s, fm = make()
    step(fm, meas(0.0))
    fm.arm(0.0)
    fm.takeoff(0.0, 5.0)
    fly(fm, 0.02, 12.0)
    step(fm, meas(12.0, (1.0, 2.0, -5.0), yaw=yaw))  # the vehicle here, heading yaw
    fm.pop_events()
    return s, fm


def local(frame, mask, p=(0, 0, 0), v=(0, 0, 0), a=(0, 0, 0), yaw=0.0, rate=0.0):
    return M.MAVLink_set_position_target_local_ned_message(0, 1, 1, frame, mask, *p, *v, *a,
                                                           yaw, rate)


@pytest.mark.parametrize("mask, p, v, a, yaw, rate", [
    (IGN_V | IGN_A | IGN_RATE, (3.0, -1.0, -6.0), None, None, 0.5, None),  # position
    (IGN_P | IGN_A | IGN_YAW, None, (0.5, -0.25, 0.125), None, None, 0.375),  # velocity + yaw rate
    (IGN_P | IGN_V | IGN_YAW | IGN_RATE, None, None, (0.5, 0.0, -0.125), None, None),  # accel
    (IGN_A | IGN_RATE, (3.0, -1.0, -6.0), (0.5, 0.0, 0.0), None, 0.0, None),  # p + v ff
    (IGN_RATE, (3.0, -1.0, -6.0), (0.5, 0.0, 0.0), (0.25, 0.0, 0.0), 0.0, None),  # p + v + a
    (IGN_V | IGN_A | IGN_YAW | IGN_RATE | 0b100, (3.0, -1.0, math.nan), None, None, None, None),
])
def test_local_ned_type_masks_as_px4(mask, p, v, a, yaw, rate):
    s, fm = flying()
    msg = local(M.MAV_FRAME_LOCAL_NED, mask, p or (9, 9, 9), v or (9, 9, 9), a or (9, 9, 9),
                9.0 if yaw is None else yaw, 9.0 if rate is None else rate)
    assert Link().send(s, msg, 12.0) == []
    sp = fm.offboard.setpoint
    for got, want in ((sp.p, p), (sp.v, v), (sp.a, a)):
        if want is None:
            assert got is None
        else:
            assert_allclose(got, want, equal_nan=True)
    assert sp.yaw == yaw and sp.yaw_rate == rate


def test_offset_and_body_frames():
    yaw = math.pi / 2  # heading east: body forward = +E
    s, fm = flying(yaw)
    link = Link()
    link.send(s, local(M.MAV_FRAME_LOCAL_OFFSET_NED, IGN_V | IGN_A | IGN_RATE, (1.0, 0.0, -1.0)),
              12.0)
    assert_allclose(fm.offboard.setpoint.p, (2.0, 2.0, -6.0))
    link.send(s, local(M.MAV_FRAME_BODY_OFFSET_NED, IGN_V | IGN_A | IGN_RATE, (1.0, 0.0, 0.0)),
              12.0)
    assert_allclose(fm.offboard.setpoint.p, (1.0, 3.0, -5.0), atol=1e-12)
    link.send(s, local(M.MAV_FRAME_BODY_NED, IGN_P | IGN_A | IGN_RATE, v=(1.0, 0.5, 0.2)), 12.0)
    assert_allclose(fm.offboard.setpoint.v, (-0.5, 1.0, 0.2), atol=1e-12)
    link.send(s, local(M.MAV_FRAME_BODY_NED, IGN_V | IGN_A | IGN_RATE, (4.0, 0.0, -5.0)), 12.0)
    assert_allclose(fm.offboard.setpoint.p, (4.0, 0.0, -5.0))  # BODY_NED position = local


@pytest.mark.parametrize("frame, alt, down", [(M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, 7.0, -7.0),
                                              (M.MAV_FRAME_GLOBAL_INT, HOME[2] + 7.0, -7.0)])
def test_global_int_setpoint(frame, alt, down):
    s, fm = flying()
    lat, lon, _ = ned_to_geodetic((10.0, -5.0, 0.0), HOME)
    msg = M.MAVLink_set_position_target_global_int_message(
        0, 1, 1, frame, IGN_V | IGN_A | IGN_RATE, int(round(math.degrees(lat) * 1e7)),
        int(round(math.degrees(lon) * 1e7)), alt, 0, 0, 0, 0, 0, 0, 0.0, 0.0)
    assert Link().send(s, msg, 12.0) == []
    assert_allclose(fm.offboard.setpoint.p, (10.0, -5.0, down), atol=0.02)  # degE7 ~ 1 cm
    bad = M.MAVLink_set_position_target_global_int_message(
        0, 1, 1, M.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT, IGN_V | IGN_A | IGN_RATE, 0, 0, 5.0,
        0, 0, 0, 0, 0, 0, 0.0, 0.0)
    texts = of_type(Link().send(s, bad, 12.1), "STATUSTEXT")
    assert texts and "frame 11 unsupported" in texts[0].text


def attitude(mask, q=(1.0, 0.0, 0.0, 0.0), rates=(0.0, 0.0, 0.0), thrust=0.5):
    return M.MAVLink_set_attitude_target_message(0, 1, 1, mask, list(q), *rates, thrust)


ATT_IGN = M.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE
RATES_IGN = 0b111


@pytest.mark.parametrize("mask, q, rates", [
    (RATES_IGN, (0.5, 0.5, 0.5, 0.5), (math.nan, math.nan, math.nan)),  # attitude + thrust
    (ATT_IGN, None, (0.25, -0.5, 1.0)),  # body rates + thrust
    (ATT_IGN | 0b011, None, (math.nan, math.nan, 1.0)),  # yaw rate only
])
def test_attitude_target_accepted_and_flown_in_offboard(mask, q, rates):
    s, fm = flying()
    link = Link()
    msg = attitude(mask, q or (1.0, 0.0, 0.0, 0.0), tuple(0.0 if math.isnan(r) else r
                                                          for r in rates), 0.625)
    assert link.send(s, msg, 12.0) == []
    sp = fm.attitude_sp
    assert sp.thrust == 0.625 and sp.q == q
    assert_allclose(sp.rates, rates, equal_nan=True)
    assert fm.attitude_target() is None  # not in OFFBOARD yet
    assert command(link, s, 176, 1, 6, 0, t=12.0)[0] == ACC and fm.attitude_target() == sp


@pytest.mark.parametrize("mask, thrust, reason", [
    (RATES_IGN | M.ATTITUDE_TARGET_TYPEMASK_THROTTLE_IGNORE, 0.5, "thrust required"),
    (RATES_IGN | 32, 0.5, "3-D thrust"),  # THRUST_BODY_SET
    (RATES_IGN, 1.5, "thrust outside [0, 1]"),
    (ATT_IGN | RATES_IGN, 0.5, "neither attitude nor rates"),
])
def test_bad_attitude_targets_dropped_and_counted(mask, thrust, reason):
    s, fm = flying()
    texts = of_type(Link().send(s, attitude(mask, thrust=thrust), 12.0), "STATUSTEXT")
    assert texts and reason in texts[0].text
    assert s.counters["setpoints_dropped"] == 1 and fm.attitude_sp is None


def test_acceleration_setpoint_accelerates():
    """An acceleration-only stream: the reference velocity grows at the commanded rate."""
    s, fm = flying()
    link = Link()
    t, p, v = 12.0, (1.0, 2.0, -5.0), (0.0, 0.0, 0.0)
    msg = local(M.MAV_FRAME_LOCAL_NED, IGN_P | IGN_V | IGN_YAW | IGN_RATE, a=(0.5, 0.0, 0.0))
    link.send(s, msg, t)
    assert command(link, s, 176, 1, 6, 0, t=t)[0] == ACC
    for _ in range(200):  # 4 s at 50 Hz
        t += 0.02
        link.send(s, msg, t)
        ref = step(fm, meas(t, p, v))
        p, v = ref.p[0], ref.p[1]
    assert fm.mode == Mode.OFFBOARD
    assert_allclose(v[0], 0.5 * 4.0, atol=0.15)  # lag of the smoother: 4 / lambda of the ramp
    assert_allclose(v[1:], (0.0, 0.0), atol=1e-6)


def test_rtl_change_speed_pause_continue_commands():
    s, fm = flying()
    link = Link()
    assert command(link, s, M.MAV_CMD_DO_CHANGE_SPEED, 1, 0.75, t=12.0)[0] == ACC
    assert fm.glide.prefilter.max_speed_m_s == 0.75
    assert command(link, s, M.MAV_CMD_DO_CHANGE_SPEED, 1, 50.0, t=12.0)[0] == DEN
    assert command(link, s, M.MAV_CMD_DO_CHANGE_SPEED, 9, 1.0, t=12.0)[0] == DEN
    assert command(link, s, M.MAV_CMD_DO_CHANGE_SPEED, 1, -2.0, t=12.0)[0] == ACC
    assert command(link, s, M.MAV_CMD_NAV_RETURN_TO_LAUNCH, t=12.0)[0] == ACC
    assert fm.mode == Mode.RTL and s.heartbeat().custom_mode == (4 << 16) | (5 << 24)
    assert command(link, s, M.MAV_CMD_DO_PAUSE_CONTINUE, 0, t=12.1)[0] == ACC
    assert fm.mode == Mode.HOLD
    assert command(link, s, M.MAV_CMD_DO_PAUSE_CONTINUE, 1, t=12.2)[0] == ACC
    assert fm.mode == Mode.RTL
    assert command(link, s, M.MAV_CMD_DO_PAUSE_CONTINUE, 2, t=12.2)[0] == DEN
    assert command(link, s, 176, 1, 4, 5, t=12.3)[0] == ACC and fm.mode == Mode.RTL  # DO_SET_MODE


def test_rtl_on_the_ground_temporarily_rejected():
    s, fm = make()
    step(fm, meas(0.0))
    assert command(Link(), s, M.MAV_CMD_NAV_RETURN_TO_LAUNCH)[0] == TEMP


def test_setpoint_capabilities_advertised():
    caps = make()[0].autopilot_version().capabilities
    assert caps & M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
    assert caps & M.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
