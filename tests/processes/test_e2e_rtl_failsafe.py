"""Offboard-loss failsafe set to return (OFFB_LOSS_ACT = 3, PX4 COM_OBL_RC_ACT "Return") on the
real processes: a pymavlink script flies OFFBOARD 4 m north, stops streaming; 0.5 s of vehicle
time later the vehicle switches to RTL (AUTO_RTL 4/5), climbs to RTL_RETURN_ALT_M, flies home,
lands and disarms there."""

from __future__ import annotations

import math

import pytest

from tests.e2e_vehicle import PX4_OFFBOARD, M, Vehicle

pytestmark = [pytest.mark.processes, pytest.mark.slow]
RTL_MODE = (4 << 16) | (5 << 24)


def test_offboard_loss_returns_home_and_lands():
    v = Vehicle(speed=1.0)
    try:
        assert v.ready() is not None, v.logs()
        for name, value in (("OFFB_LOSS_ACT", 3.0), ("RTL_RETURN_ALT_M", 4.0),
                            ("LAND_SPEED_M_S", 1.0)):
            assert v.set_param(name, value).param_value == value
        assert v.climb_to(2.0, 60.0), v.logs()
        v.stream = (4.0, 0.0, -2.0)
        assert v.settle(0.5)
        ack = v.command(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 6, 0)
        assert ack.result == M.MAV_RESULT_ACCEPTED
        assert v.settle(5.0)
        assert v.heartbeat().custom_mode == PX4_OFFBOARD
        assert math.dist(v.position(), (4.0, 0.0, -2.0)) < 0.1
        v.stream = None
        tv_last = v.t_vehicle
        assert v.wait_text("Failsafe: offboard lost, returning", 30.0) is not None, v.texts
        assert 0.4 <= v.text_time("Failsafe: offboard lost, returning") - tv_last <= 0.7
        assert v.heartbeat().custom_mode == RTL_MODE
        top = v.wait("LOCAL_POSITION_NED", lambda m: m.z < -3.9, 30.0)
        assert top is not None and abs(top.x - 4.0) < 0.1  # climbs before it goes home
        down = v.wait("HEARTBEAT", lambda m: not m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED,
                      120.0)
        assert down is not None, v.texts
        x, y, z = v.position()
        assert math.hypot(x, y) < 0.2 and abs(z) < 0.2
        texts = [t for _, t in v.texts]
        assert {"RTL: home", "RTL: descend", "RTL: land", "Disarmed: landed"} <= set(texts)
    finally:
        v.close()
