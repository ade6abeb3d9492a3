"""The issue's flight, as a user's pymavlink script flies it against the real processes.

Heartbeat and mode; the whole parameter list, a set in range and a refused one; message
intervals; arm; take off to 5 m; DO_REPOSITION; OFFBOARD around a 2 m square at 20 Hz (each
corner within 10 cm in <= 3 s of vehicle time, overshoot <= 10 cm: PX4's default responsiveness,
issue 14) and a 5 m climb within 10 cm in <= 4 s; a 5-item
mission uploaded, jumped with MISSION_SET_CURRENT / DO_SET_MISSION_CURRENT,
downloaded back equal, flown with MISSION_ITEM_REACHED 0..4 ending in NAV_LAND; on the ground,
disarmed. Real time (--speed 1): the offboard stream and its 0.5 s loss rule are wall-clock.
"""

from __future__ import annotations

import math
import time

import pytest

from autopilot.commander.modes import Mode
from autopilot.mavlink.commands import mode_from_custom
from tests.e2e_vehicle import PX4_OFFBOARD, M, Vehicle

pytestmark = [pytest.mark.processes, pytest.mark.slow]

HOME_LAT_DEG, HOME_LON_DEG = 47.397742, 8.545594
EARTH_R_M = 6378137.0
ALT = 5.0


def north_east_deg(n_m: float, e_m: float) -> tuple[float, float]:
    """Small offsets from home as (lat, lon) degrees (spherical, mm-level over metres)."""
    lat = HOME_LAT_DEG + math.degrees(n_m / EARTH_R_M)
    lon = HOME_LON_DEG + math.degrees(e_m / (EARTH_R_M * math.cos(math.radians(HOME_LAT_DEG))))
    return lat, lon


def samples_within(v: Vehicle, target, seconds: float) -> tuple[int, float]:
    """LOCAL_POSITION_NED over ``seconds`` of vehicle time: (count, max distance to target)."""
    got, t0 = [], None
    end = time.monotonic() + 30.0 * seconds
    while time.monotonic() < end:
        m = v.wait("LOCAL_POSITION_NED", timeout=1.0)
        if m is None:
            continue
        t0 = m.time_boot_ms if t0 is None else t0
        if m.time_boot_ms - t0 > seconds * 1e3:
            break
        got.append(math.dist((m.x, m.y, m.z), target))
    return len(got), max(got, default=math.inf)


def step_response(v: Vehicle, start, target, seconds: float) -> tuple[float, float, int]:
    """Stream ``target`` from now on and watch ``seconds`` of vehicle time: (the time after
    which the position stays within 10 cm of it, the overshoot past it along start -> target,
    samples). The time counts from the first sample after the jump (20 Hz stream: <= 50 ms)."""
    v.stream = target
    u = [b - a for a, b in zip(start, target, strict=True)]
    norm = math.sqrt(sum(c * c for c in u))
    u = [c / norm for c in u]
    rows, t0 = [], None
    end = time.monotonic() + 30.0 * seconds
    while time.monotonic() < end:
        m = v.wait("LOCAL_POSITION_NED", timeout=1.0)
        if m is None:
            continue
        t0 = m.time_boot_ms if t0 is None else t0
        t = (m.time_boot_ms - t0) * 1e-3
        if t > seconds:
            break
        p = (m.x, m.y, m.z)
        rows.append((t, math.dist(p, target),
                     sum((a - b) * c for a, b, c in zip(p, target, u, strict=True))))
    outside = [t for t, d, _ in rows if d >= 0.1]
    t_in = math.inf if not rows or rows[-1][1] >= 0.1 else (
        next((t for t, _, _ in rows if t > outside[-1]), math.inf) if outside else 0.0)
    return t_in, max((o for _, _, o in rows), default=math.inf), len(rows)


def read_all_params(v: Vehicle) -> dict[str, object]:
    v.mav.mav.param_request_list_send(v.sysid, 1)
    got: dict[str, object] = {}
    while True:
        m = v.wait("PARAM_VALUE", timeout=2.0)
        if m is None:
            return got
        got[m.param_id] = m
        if len(got) == m.param_count:
            return got


def check_heartbeat_params_intervals(v: Vehicle) -> None:
    hb = v.ready()
    assert hb is not None, v.logs()
    assert (hb.type, hb.autopilot) == (M.MAV_TYPE_COAXIAL, M.MAV_AUTOPILOT_PX4)
    assert mode_from_custom(hb.custom_mode) == Mode.HOLD
    assert hb.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert not hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
    assert hb.get_srcSystem() == v.sysid and hb.get_srcComponent() == 1
    params = read_all_params(v)
    counts = {m.param_count for m in params.values()}
    assert len(counts) == 1 and len(params) == counts.pop() > 30
    assert sorted(m.param_index for m in params.values()) == list(range(len(params)))
    assert all(len(n) <= 16 and math.isfinite(m.param_value) for n, m in params.items())
    assert params["MAX_SPEED_M_S"].param_value == 3.0
    # in range: echoed with the new value (a faster landing keeps the test short)
    for name, value in (("RTL_RETURN_ALT_M", 8.0), ("LAND_SPEED_M_S", 1.0)):
        echo = v.set_param(name, value)
        assert echo is not None and echo.param_value == value, name
    # out of range (speeds are capped at 20 m/s): the old value and a STATUSTEXT saying why
    t0 = time.monotonic()
    echo = v.set_param("MAX_SPEED_M_S", 50.0)
    assert echo is not None and echo.param_value == 3.0
    assert v.wait_text("Param refused: MAX_SPEED_M_S", 2.0, since=t0) is not None
    v.mav.mav.param_request_read_send(v.sysid, 1, b"RTL_RETURN_ALT_M", -1)
    assert v.wait("PARAM_VALUE", lambda m: m.param_id == "RTL_RETURN_ALT_M").param_value == 8.0
    # SET_MESSAGE_INTERVAL over the link: HOME_POSITION 0.2 Hz -> 10 Hz, then the default
    hp = M.MAVLINK_MSG_ID_HOME_POSITION
    ack = v.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, hp, 100000)
    assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
    v.mav.mav.command_long_send(v.sysid, 1, M.MAV_CMD_GET_MESSAGE_INTERVAL, 0, hp,
                                0, 0, 0, 0, 0, 0)
    assert v.wait("MESSAGE_INTERVAL", lambda m: m.message_id == hp).interval_us == 100000
    stamps = []
    while len(stamps) < 8:
        m = v.wait("HOME_POSITION", timeout=5.0)
        assert m is not None
        stamps.append(m.time_usec)
    gaps = [(b - a) * 1e-3 for a, b in zip(stamps[1:], stamps[2:], strict=False)]
    assert all(95.0 <= g <= 105.0 for g in gaps), gaps  # 10 Hz of vehicle time
    assert v.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, hp, 0).result == M.MAV_RESULT_ACCEPTED
    assert v.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, hp, math.nan).result == M.MAV_RESULT_DENIED


def arm_and_take_off(v: Vehicle) -> None:
    ack = v.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED, v.logs()
    assert v.armed()
    assert v.takeoff(ALT).result == M.MAV_RESULT_ACCEPTED
    ok = v.wait("LOCAL_POSITION_NED", lambda m: abs(m.z + ALT) < 0.1, 60.0)
    assert ok is not None, v.logs()
    assert v.settle(1.5)  # the transient of the climb
    n, worst = samples_within(v, (0.0, 0.0, -ALT), 1.0)
    assert n > 30 and worst < 0.1, worst
    assert v.wait("EXTENDED_SYS_STATE").landed_state == M.MAV_LANDED_STATE_IN_AIR
    assert mode_from_custom(v.heartbeat().custom_mode) == Mode.HOLD


def reposition(v: Vehicle) -> None:
    """DO_REPOSITION as COMMAND_INT (degE7, relative altitude): hold 1 m north."""
    lat, lon = north_east_deg(1.0, 0.0)
    v.mav.mav.command_int_send(v.sysid, 1, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                               M.MAV_CMD_DO_REPOSITION, 0, 0, -1, 0, 0, math.nan,
                               int(round(lat * 1e7)), int(round(lon * 1e7)), ALT)
    ack = v.wait("COMMAND_ACK", lambda m: m.command == M.MAV_CMD_DO_REPOSITION)
    assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
    target = (1.0, 0.0, -ALT)
    ok = v.wait("LOCAL_POSITION_NED", lambda m: math.dist((m.x, m.y, m.z), target) < 0.05, 30.0)
    assert ok is not None, v.last.get("LOCAL_POSITION_NED")


def offboard_square(v: Vehicle) -> None:
    v.stream = (1.0, 0.0, -ALT)
    assert v.settle(0.5)  # PX4 rule: setpoints first, then the mode
    ack = v.command(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 6, 0)
    assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED, v.logs()
    assert v.heartbeat().custom_mode == PX4_OFFBOARD
    start = (1.0, 0.0, -ALT)
    corners = ((2.0, 0.0, -ALT), (2.0, 2.0, -ALT), (0.0, 2.0, -ALT), (0.0, 0.0, -ALT))
    for corner, limit_s in [*((c, 3.0) for c in corners), ((0.0, 0.0, -2 * ALT), 4.0),
                            ((0.0, 0.0, -ALT), 5.0)]:  # the square, a 5 m climb, back down
        t_in, overshoot, n = step_response(v, start, corner, limit_s + 3.0)
        assert n > 50 and t_in <= limit_s and overshoot <= 0.1, (corner, t_in, overshoot)
        pt = v.wait("POSITION_TARGET_LOCAL_NED")
        assert math.dist((pt.x, pt.y, pt.z), corner) < 0.01, (corner, pt)
        assert pt.coordinate_frame == M.MAV_FRAME_LOCAL_NED
        start = corner
    assert v.heartbeat().custom_mode == PX4_OFFBOARD


def mission_items():
    """Five items in one frame (GLOBAL_RELATIVE_ALT_INT, as PX4 missions; one frame per
    mission is the rule of glmav.mission)."""
    rel = M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    wp, land = M.MAV_CMD_NAV_WAYPOINT, M.MAV_CMD_NAV_LAND

    def at(n, e):
        lat, lon = north_east_deg(n, e)
        return int(round(lat * 1e7)), int(round(lon * 1e7))

    # (frame, command, x, y, z, hold s, yaw deg)
    return [(rel, wp, *at(1.0, 0.0), ALT, 0.5, math.nan),
            (rel, wp, *at(1.0, 1.0), 4.0, 0.0, 90.0),
            (rel, wp, *at(0.0, 1.0), 4.0, 0.0, math.nan),
            (rel, wp, *at(0.0, 0.0), ALT, 0.0, 0.0),
            (rel, land, 0, 0, 0.0, 0.0, math.nan)]


def upload_and_download(v: Vehicle, items) -> None:
    v.mav.mav.mission_count_send(v.sysid, 1, len(items), M.MAV_MISSION_TYPE_MISSION)
    asked = []
    while len(asked) < len(items):
        req = v.wait("MISSION_REQUEST_INT", timeout=2.0)
        assert req is not None, asked
        asked.append(req.seq)
        f, cmd, x, y, z, hold, yaw = items[req.seq]
        v.mav.mav.mission_item_int_send(v.sysid, 1, req.seq, f, cmd, 0, 1, hold, 0, 0, yaw,
                                        x, y, z, M.MAV_MISSION_TYPE_MISSION)
    ack = v.wait("MISSION_ACK", timeout=2.0)
    assert ack is not None and ack.type == M.MAV_MISSION_ACCEPTED and asked == [0, 1, 2, 3, 4]
    v.mav.mav.mission_request_list_send(v.sysid, 1, M.MAV_MISSION_TYPE_MISSION)
    assert v.wait("MISSION_COUNT").count == len(items)
    for seq, (f, cmd, x, y, z, hold, yaw) in enumerate(items):
        v.mav.mav.mission_request_int_send(v.sysid, 1, seq, M.MAV_MISSION_TYPE_MISSION)
        it = v.wait("MISSION_ITEM_INT", lambda m, s=seq: m.seq == s)
        assert (it.frame, it.command, it.x, it.y, it.z, it.param1) == (f, cmd, x, y, z, hold)
        assert it.param4 == yaw or (math.isnan(it.param4) and math.isnan(yaw))


def jump_then_fly_mission(v: Vehicle) -> None:
    v.mav.mav.mission_set_current_send(v.sysid, 1, 2)
    assert v.wait("MISSION_CURRENT", lambda m: m.seq == 2, 2.0) is not None
    ack = v.command(M.MAV_CMD_DO_SET_MISSION_CURRENT, 0, 0)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    assert v.wait("MISSION_CURRENT", lambda m: m.seq == 0, 2.0) is not None
    assert v.command(M.MAV_CMD_DO_SET_MISSION_CURRENT, 9, 0).result == M.MAV_RESULT_DENIED
    ack = v.command(M.MAV_CMD_MISSION_START, 0, 4)
    assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
    v.stream = None  # MISSION does not need the setpoints
    reached, current = [], []

    def on(m):
        if m.get_type() == "MISSION_ITEM_REACHED":
            reached.append(m.seq)
        elif m.get_type() == "MISSION_CURRENT" and (not current or current[-1] != m.seq):
            current.append(m.seq)

    v.on_message = on
    end = time.monotonic() + 180.0  # about 35 s at real time
    while time.monotonic() < end and len(reached) < 5:
        v.recv(0.1)
    v.on_message = None
    texts = [t for _, t in v.texts]
    assert reached == [0, 1, 2, 3, 4], (reached, texts[texts.index("Mode MISSION") - 1:],
                                        v.last.get("LOCAL_POSITION_NED"),
                                        v.last.get("POSITION_TARGET_LOCAL_NED"), v.logs()[-1500:])
    assert current == sorted(current) and set(current) >= {0, 1, 2, 3, 4}, current
    assert not any("Failsafe" in text for _, text in v.texts), v.texts


def test_flight_as_a_user_script(vehicle):
    v = vehicle
    check_heartbeat_params_intervals(v)
    arm_and_take_off(v)
    reposition(v)
    offboard_square(v)
    items = mission_items()
    upload_and_download(v, items)
    jump_then_fly_mission(v)
    st = v.wait("EXTENDED_SYS_STATE", lambda m: m.landed_state == M.MAV_LANDED_STATE_ON_GROUND,
                20.0)
    assert st is not None
    assert v.settle(0.3)
    assert not v.armed()  # auto-disarm after the landing
    p = v.position()
    assert math.hypot(p[0], p[1]) < 0.1 and abs(p[2]) < 0.1
    cur = v.wait("MISSION_CURRENT")
    assert (cur.seq, cur.total) == (4, 5)
    assert v.ap.p.poll() is None and v.sim.p.poll() is None
