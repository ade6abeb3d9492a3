"""COMMAND_LONG / COMMAND_INT handling and the PX4 custom_mode encoding.

PX4 custom_mode (px4_custom_mode.h): ``main_mode << 16 | sub_mode << 24``. Modes here:
HOLD = AUTO(4)/LOITER(3), TAKEOFF = AUTO/TAKEOFF(2), LAND = AUTO/LAND(6), MISSION = AUTO/MISSION(4),
OFFBOARD = OFFBOARD(6)/0, and TRAJECTORY (the paper scenario, no PX4 equivalent) =
AUTO/FOLLOW_TARGET(8) - following a moving reference. DO_SET_MODE: param1 needs
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, param2 main mode, param3 sub mode.

Every command gets a COMMAND_ACK. Results: ACCEPTED; DENIED for a bad or out-of-range argument
(NaN where a number is needed, an unknown mode, a target outside the geofence), always with a
STATUSTEXT saying why; TEMPORARILY_REJECTED when the vehicle's state refuses it now (pre-arm
check failed, OFFBOARD without a setpoint, takeoff while disarmed, no mission ...);
UNSUPPORTED for any other command. Arguments (PX4 semantics):

- COMPONENT_ARM_DISARM: param1 1 arm / 0 disarm, param2 21196 forces (skips pre-arm checks,
  disarms in the air).
- NAV_TAKEOFF: param7 altitude AMSL (COMMAND_INT: z in its frame, GLOBAL = AMSL,
  GLOBAL_RELATIVE_ALT = above home); NaN = the TAKEOFF_ALT_M parameter.
- NAV_LAND (at the current position), MISSION_START (param1 first item).
- DO_SET_MISSION_CURRENT: param1 item (-1 = the current one; param2 reset is implied: a
  finished mission restarts there) -> DENIED if no such item; MISSION_CURRENT follows.
- DO_REPOSITION: param4 yaw deg (NaN keep), lat/lon (COMMAND_LONG param5/6 deg, COMMAND_INT
  x/y degE7; NaN / 0 keep), altitude param7 / z (AMSL or relative by frame; NaN keep) -> HOLD
  there.
- REQUEST_MESSAGE (param1 id; AUTOPILOT_VERSION, HOME_POSITION or any stream),
  REQUEST_AUTOPILOT_CAPABILITIES, SET_MESSAGE_INTERVAL (param1 id, param2 us: -1 off, 0
  default), GET_MESSAGE_INTERVAL (-> MESSAGE_INTERVAL).
"""

from __future__ import annotations

import math
from typing import NamedTuple

from pymavlink.dialects.v20 import common as mavlink2

from autopilot.commander.types import Mode
from glmav.frames import geodetic_to_ned
from glmav.mav.units import rad_from_degE7

M = mavlink2
FORCE_MAGIC = 21196
PX4_MAIN_AUTO, PX4_MAIN_OFFBOARD = 4, 6
PX4_MODES = {
    Mode.HOLD: (PX4_MAIN_AUTO, 3), Mode.TAKEOFF: (PX4_MAIN_AUTO, 2),
    Mode.LAND: (PX4_MAIN_AUTO, 6), Mode.MISSION: (PX4_MAIN_AUTO, 4),
    Mode.OFFBOARD: (PX4_MAIN_OFFBOARD, 0), Mode.TRAJECTORY: (PX4_MAIN_AUTO, 8),
}
MODE_OF_PX4 = {v: k for k, v in PX4_MODES.items()}
ACCEPTED, TEMP, DENIED, UNSUPPORTED = (M.MAV_RESULT_ACCEPTED, M.MAV_RESULT_TEMPORARILY_REJECTED,
                                       M.MAV_RESULT_DENIED, M.MAV_RESULT_UNSUPPORTED)
GLOBAL_AMSL = (M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_INT)
GLOBAL_REL = (M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)


def px4_custom_mode(mode: Mode) -> int:
    main, sub = PX4_MODES[mode]
    return (main << 16) | (sub << 24)


def mode_from_custom(custom_mode: int) -> Mode | None:
    """The Mode of a PX4 custom_mode, None if not one of ours."""
    return MODE_OF_PX4.get(((custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF))


class Cmd(NamedTuple):
    """A command normalised from COMMAND_LONG / COMMAND_INT: lat, lon in rad (NaN = none),
    alt in m with ``relative`` telling above home from AMSL."""

    command: int
    p: tuple[float, float, float, float]
    lat_rad: float
    lon_rad: float
    alt_m: float
    relative: bool
    frame_ok: bool


def normalise(msg) -> Cmd:
    p = (float(msg.param1), float(msg.param2), float(msg.param3), float(msg.param4))
    if msg.get_type() == "COMMAND_INT":
        frame_ok = msg.frame in GLOBAL_AMSL + GLOBAL_REL
        lat = rad_from_degE7(msg.x) if msg.x != 0 else math.nan
        lon = rad_from_degE7(msg.y) if msg.y != 0 else math.nan
        return Cmd(msg.command, p, lat, lon, float(msg.z), msg.frame in GLOBAL_REL, frame_ok)
    # NaN / 0 = none; an infinite latitude or longitude stays infinite (refused, not "keep")
    lat = math.radians(msg.param5) if not math.isnan(msg.param5) and msg.param5 != 0 else math.nan
    lon = math.radians(msg.param6) if not math.isnan(msg.param6) and msg.param6 != 0 else math.nan
    return Cmd(msg.command, p, lat, lon, float(msg.param7), False, True)


def result_of(res) -> int:
    """ACK result of an autopilot.commander.types.Result."""
    if res.ok:
        return ACCEPTED
    return DENIED if res.bad_param else TEMP


class CommandHandler:
    """Executes normalised commands on a GcsSurface; returns (result, extra messages)."""

    def __init__(self, surface) -> None:
        self.s = surface

    def run(self, c: Cmd, t_s: float) -> tuple[int, list[bytes]]:
        fn = getattr(self, f"_cmd_{c.command}", None)
        if fn is None:
            return UNSUPPORTED, []
        return fn(c, t_s)

    def _deny(self, text: str) -> tuple[int, list[bytes]]:
        return DENIED, [self.s.statustext(4, text)]

    def _alt_above_home(self, c: Cmd) -> float:
        if not math.isfinite(c.alt_m):
            return c.alt_m
        return c.alt_m if c.relative else c.alt_m - self.s.home[2]

    # MAV_CMD_COMPONENT_ARM_DISARM
    def _cmd_400(self, c: Cmd, t_s: float):
        arm, force = c.p[0], c.p[1] == FORCE_MAGIC
        fm = self.s.fm
        if arm == 1.0:
            return result_of(fm.arm(t_s, force)), []
        if arm == 0.0:
            return result_of(fm.disarm(t_s, force)), []
        return self._deny(f"Arm/disarm: param1 must be 0 or 1, got {arm:g}")

    # MAV_CMD_NAV_TAKEOFF
    def _cmd_22(self, c: Cmd, t_s: float):
        if not c.frame_ok:
            return self._deny("Takeoff: unsupported frame")
        if math.isinf(c.alt_m):
            return self._deny("Takeoff: altitude not finite")
        alt = self._alt_above_home(c)
        if math.isfinite(alt) and alt <= 0.0:
            return self._deny(f"Takeoff: altitude {alt:.1f} m not above home")
        return result_of(self.s.fm.takeoff(t_s, None if math.isnan(alt) else alt)), []

    # MAV_CMD_NAV_LAND
    def _cmd_21(self, c: Cmd, t_s: float):
        return result_of(self.s.fm.land(t_s)), []

    # MAV_CMD_DO_SET_MODE
    def _cmd_176(self, c: Cmd, t_s: float):
        base, main, sub = c.p[0], c.p[1], c.p[2]
        if not all(math.isfinite(v) and v == int(v) for v in (base, main, sub)):
            return self._deny("Set mode: params must be integers")
        if not int(base) & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return self._deny("Set mode: custom mode flag required")
        sub = int(sub) if int(main) == PX4_MAIN_AUTO else 0
        mode = MODE_OF_PX4.get((int(main), sub))
        if mode is None:
            return self._deny(f"Set mode: mode {int(main)}/{sub} not available")
        return result_of(self.s.fm.set_mode(mode, t_s)), []

    # MAV_CMD_MISSION_START
    def _cmd_300(self, c: Cmd, t_s: float):
        first = c.p[0]
        if not math.isfinite(first) or first != int(first) or first < 0:
            return self._deny("Mission start: bad first item")
        return result_of(self.s.fm.start_mission(t_s, int(first))), []

    # MAV_CMD_DO_SET_MISSION_CURRENT
    def _cmd_224(self, c: Cmd, t_s: float):
        seq, fm = c.p[0], self.s.fm
        if not math.isfinite(seq) or seq != int(seq) or seq < -1:
            return self._deny("Set mission current: bad item")
        seq = fm.mission_current if seq == -1 else int(seq)
        return result_of(fm.set_mission_current(seq, t_s)), self.s.mission_current_changed()

    # MAV_CMD_DO_REPOSITION
    def _cmd_192(self, c: Cmd, t_s: float):
        if not c.frame_ok:
            return self._deny("Reposition: unsupported frame")
        vals = (c.p[3], c.lat_rad, c.lon_rad, c.alt_m)
        if any(math.isinf(v) for v in vals):
            return self._deny("Reposition: values not finite")
        fm, home = self.s.fm, self.s.home
        if fm.meas is None:
            return TEMP, []
        cur = fm.meas.p_ned_m
        lat_ok = math.isfinite(c.lat_rad) and math.isfinite(c.lon_rad)
        if lat_ok and not (abs(c.lat_rad) <= math.pi / 2 and abs(c.lon_rad) <= math.pi):
            return self._deny("Reposition: latitude/longitude out of range")
        alt = self._alt_above_home(c)
        d = -alt if math.isfinite(alt) else cur[2]
        if lat_ok:
            ned = geodetic_to_ned(c.lat_rad, c.lon_rad, home[2] - d, home)
            target = (float(ned[0]), float(ned[1]), d)
        else:
            target = (cur[0], cur[1], d)
        yaw = math.radians(c.p[3]) if math.isfinite(c.p[3]) else None
        return result_of(fm.reposition(t_s, target, yaw)), []

    # MAV_CMD_REQUEST_MESSAGE
    def _cmd_512(self, c: Cmd, t_s: float):
        mid = c.p[0]
        if not math.isfinite(mid) or mid != int(mid):
            return self._deny("Request message: bad message id")
        out = self.s.message_now(int(mid), t_s)
        if out is None:
            return self._deny(f"Request message: {int(mid)} not available")
        return ACCEPTED, out

    # MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES
    def _cmd_520(self, c: Cmd, t_s: float):
        if c.p[0] != 1.0:
            return ACCEPTED, []
        return ACCEPTED, self.s.message_now(M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, t_s)

    # MAV_CMD_SET_MESSAGE_INTERVAL
    def _cmd_511(self, c: Cmd, t_s: float):
        mid, iv = c.p[0], c.p[1]
        if not (math.isfinite(mid) and mid == int(mid)):
            return self._deny("Set interval: bad message id")
        if not self.s.streams.set_interval(int(mid), iv):
            return self._deny(f"Set interval: {int(mid)} / {iv:g} us refused")
        return ACCEPTED, []

    # MAV_CMD_GET_MESSAGE_INTERVAL
    def _cmd_510(self, c: Cmd, t_s: float):
        mid = c.p[0]
        if not (math.isfinite(mid) and mid == int(mid) and 0 <= mid < 2**16):
            return self._deny("Get interval: bad message id")
        iv = self.s.streams.interval_us.get(int(mid), 0)
        return ACCEPTED, [self.s.pack(M.MAVLink_message_interval_message(int(mid), iv))]
