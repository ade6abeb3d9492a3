"""COMMAND_LONG / COMMAND_INT handling: one table from MAV_CMD to a named handler.

:data:`HANDLERS` maps each implemented MAV_CMD to a method of :class:`CommandHandler`; a command
not in it is UNSUPPORTED. The PX4 custom_mode encoding (HEARTBEAT, DO_SET_MODE) is
``glmav.px4_modes``; here it is only translated to and from the autopilot's ``Mode``.

Every command gets a COMMAND_ACK. Results: ACCEPTED; DENIED for a bad or out-of-range argument
(NaN where a number is needed, an unknown mode, a target outside the geofence), always with a
STATUSTEXT saying why; TEMPORARILY_REJECTED when the vehicle's state refuses it now (pre-arm
check failed, OFFBOARD without a setpoint, takeoff while disarmed, no mission ...);
UNSUPPORTED for any other command. Arguments (PX4 semantics):

- COMPONENT_ARM_DISARM: param1 1 arm / 0 disarm, param2 21196 forces (skips pre-arm checks,
  disarms in the air).
- NAV_TAKEOFF: param7 altitude AMSL (COMMAND_INT: z in its frame, GLOBAL = AMSL,
  GLOBAL_RELATIVE_ALT = above home); NaN = the current altitude + the TAKEOFF_ALT_M parameter;
  never descends (PX4 v1.14: "Already higher than takeoff altitude", ACCEPTED, holds there).
- NAV_RETURN_TO_LAUNCH -> RTL (PX4 AUTO_RTL); TEMPORARILY_REJECTED on the ground.
- DO_CHANGE_SPEED: param1 speed type (0 air, 1 ground: cruise; 2 climb; 3 descent), param2 m/s
  (-1 no change, -2 back to the parameter) -> DENIED outside (0, 20] or another type.
- DO_PAUSE_CONTINUE: param1 0 pause (HOLD where it is), 1 continue the paused MISSION / RTL /
  TAKEOFF (PX4 v1.14 answers UNSUPPORTED to it; MAVSDK pauses with DO_SET_MODE HOLD).
- NAV_LAND (at the current position), MISSION_START (param1 first item).
- DO_SET_MISSION_CURRENT: param1 item (-1 = the current one; param2 reset is implied: a
  finished mission restarts there) -> DENIED if no such item; MISSION_CURRENT follows.
- DO_REPOSITION: param4 yaw deg (NaN keep), lat/lon (COMMAND_LONG param5/6 deg, COMMAND_INT
  x/y degE7; NaN / 0 keep), altitude param7 / z (AMSL or relative by frame; NaN keep) -> HOLD
  there.
- DO_SET_HOME: param1 1 = the current position, else lat/lon/alt (param5/6/7, AMSL; COMMAND_INT
  by frame); moves home (HOME_POSITION, the RTL's home), not the local NED origin (as PX4) ->
  DENIED without a latitude/longitude.
- REQUEST_MESSAGE (param1 id; AUTOPILOT_VERSION, HOME_POSITION or any stream),
  REQUEST_AUTOPILOT_CAPABILITIES, SET_MESSAGE_INTERVAL (param1 id, param2 us: -1 off, 0
  default), GET_MESSAGE_INTERVAL (-> MESSAGE_INTERVAL).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import NamedTuple

from pymavlink.dialects.v20 import common as mavlink2

from autopilot.commander.modes import Mode
from glmav import px4_modes
from glmav.frames import geodetic_to_ned
from glmav.mav.units import rad_from_degE7

M = mavlink2
FORCE_MAGIC = 21196
PX4_MODES = {Mode(name): main_sub for name, main_sub in px4_modes.PX4_MODES.items()}
ACCEPTED, TEMP, DENIED, UNSUPPORTED = (M.MAV_RESULT_ACCEPTED, M.MAV_RESULT_TEMPORARILY_REJECTED,
                                       M.MAV_RESULT_DENIED, M.MAV_RESULT_UNSUPPORTED)
GLOBAL_AMSL = (M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_INT)
GLOBAL_REL = (M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)


def px4_custom_mode(mode: Mode) -> int:
    """The HEARTBEAT custom_mode of ``mode`` (glmav.px4_modes)."""
    return px4_modes.custom_mode(mode.value)


def mode_from_custom(custom_mode: int) -> Mode | None:
    """The Mode of a PX4 custom_mode, None if not one of ours."""
    name = px4_modes.name_of_custom(custom_mode)
    return None if name is None else Mode(name)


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
    """ACK result of an autopilot.commander.modes.Result."""
    if res.ok:
        return ACCEPTED
    return DENIED if res.bad_param else TEMP


Reply = tuple[int, list[bytes]]  # (MAV_RESULT, messages sent after the COMMAND_ACK)


class CommandHandler:
    """Executes normalised commands on a GcsSurface; returns (result, extra messages)."""

    def __init__(self, surface) -> None:
        self.s = surface

    def run(self, c: Cmd, t_s: float) -> Reply:
        handler = HANDLERS.get(c.command)
        if handler is None:
            return UNSUPPORTED, []
        return handler(self, c, t_s)

    def _deny(self, text: str) -> Reply:
        return DENIED, [self.s.statustext(4, text)]

    def _alt_above_home(self, c: Cmd) -> float:
        if not math.isfinite(c.alt_m):
            return c.alt_m
        return c.alt_m if c.relative else c.alt_m - (self.s.home[2] - self.s.fm.home_ned[2])

    def _down_of(self, alt_above_home: float) -> float:
        """NED down about the local origin of an altitude above home (DO_SET_HOME moves it)."""
        return self.s.fm.home_ned[2] - alt_above_home

    def arm_disarm(self, c: Cmd, t_s: float) -> Reply:
        """MAV_CMD_COMPONENT_ARM_DISARM."""
        arm, force = c.p[0], c.p[1] == FORCE_MAGIC
        fm = self.s.fm
        if arm == 1.0:
            return result_of(fm.arm(t_s, force)), []
        if arm == 0.0:
            return result_of(fm.disarm(t_s, force)), []
        return self._deny(f"Arm/disarm: param1 must be 0 or 1, got {arm:g}")

    def takeoff(self, c: Cmd, t_s: float) -> Reply:
        """MAV_CMD_NAV_TAKEOFF."""
        if not c.frame_ok:
            return self._deny("Takeoff: unsupported frame")
        if math.isinf(c.alt_m):
            return self._deny("Takeoff: altitude not finite")
        alt = self._alt_above_home(c)
        if math.isfinite(alt) and alt <= 0.0:
            return self._deny(f"Takeoff: altitude {alt:.1f} m not above home")
        # the FlightManager's altitude is above the origin (the ground)
        return result_of(self.s.fm.takeoff(t_s, None if math.isnan(alt) else
                                           -self._down_of(alt))), []

    def land(self, c: Cmd, t_s: float) -> Reply:
        """MAV_CMD_NAV_LAND."""
        return result_of(self.s.fm.land(t_s)), []

    def return_to_launch(self, c: Cmd, t_s: float) -> Reply:
        """MAV_CMD_NAV_RETURN_TO_LAUNCH."""
        return result_of(self.s.fm.return_to_launch(t_s)), []

    def change_speed(self, c: Cmd, t_s: float) -> Reply:
        """MAV_CMD_DO_CHANGE_SPEED."""
        kind, speed = c.p[0], c.p[1]
        if not (math.isfinite(kind) and kind == int(kind)):
            return self._deny("Change speed: bad speed type")
        if math.isnan(speed):
            speed = -1.0  # NaN: no change
        return result_of(self.s.fm.change_speed(t_s, int(kind), speed)), []

    def pause_continue(self, c: Cmd, t_s: float) -> Reply:
        """MAV_CMD_DO_PAUSE_CONTINUE."""
        if c.p[0] not in (0.0, 1.0):
            return self._deny("Pause/continue: param1 must be 0 or 1")
        return result_of(self.s.fm.pause_continue(t_s, c.p[0] == 0.0)), []

    def set_mode(self, c: Cmd, t_s: float) -> Reply:
        """MAV_CMD_DO_SET_MODE."""
        base, main, sub = c.p[0], c.p[1], c.p[2]
        if not all(math.isfinite(v) and v == int(v) for v in (base, main, sub)):
            return self._deny("Set mode: params must be integers")
        if not int(base) & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return self._deny("Set mode: custom mode flag required")
        sub = int(sub) if int(main) == px4_modes.PX4_MAIN_AUTO else 0
        name = px4_modes.name_of_set_mode(int(main), sub)
        if name is None:
            return self._deny(f"Set mode: mode {int(main)}/{sub} not available")
        return result_of(self.s.fm.set_mode(Mode(name), t_s)), []

    def mission_start(self, c: Cmd, t_s: float) -> Reply:
        """MAV_CMD_MISSION_START."""
        first = c.p[0]
        if not math.isfinite(first) or first != int(first) or first < 0:
            return self._deny("Mission start: bad first item")
        return result_of(self.s.fm.start_mission(t_s, int(first))), []

    def set_mission_current(self, c: Cmd, t_s: float) -> Reply:
        """MAV_CMD_DO_SET_MISSION_CURRENT."""
        seq, fm = c.p[0], self.s.fm
        if not math.isfinite(seq) or seq != int(seq) or seq < -1:
            return self._deny("Set mission current: bad item")
        seq = fm.mission_current if seq == -1 else int(seq)
        return result_of(fm.set_mission_current(seq, t_s)), self.s.mission_current_changed()

    def reposition(self, c: Cmd, t_s: float) -> Reply:
        """MAV_CMD_DO_REPOSITION."""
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
        d = self._down_of(alt) if math.isfinite(alt) else cur[2]
        if lat_ok:
            ned = geodetic_to_ned(c.lat_rad, c.lon_rad, home[2] - d, home)
            target = (float(ned[0]), float(ned[1]), d)
        else:
            target = (cur[0], cur[1], d)
        yaw = math.radians(c.p[3]) if math.isfinite(c.p[3]) else None
        return result_of(fm.reposition(t_s, target, yaw)), []

    def set_home(self, c: Cmd, t_s: float) -> Reply:
        """MAV_CMD_DO_SET_HOME: param1 1 = the current position, else lat/lon (param5/6 deg,
        COMMAND_INT x/y degE7) and altitude (param7 AMSL, COMMAND_INT z in its frame; NaN =
        home's altitude now). Moves home (HOME_POSITION, sent at once, and the RTL's home), not
        the local origin."""
        fm = self.s.fm
        if c.p[0] == 1.0:
            res = fm.set_home(t_s, None)
        else:
            if not c.frame_ok:
                return self._deny("Set home: unsupported frame")
            if not (math.isfinite(c.lat_rad) and math.isfinite(c.lon_rad)
                    and abs(c.lat_rad) <= math.pi / 2 and abs(c.lon_rad) <= math.pi):
                return self._deny("Set home: latitude/longitude missing or out of range")
            if math.isinf(c.alt_m):
                return self._deny("Set home: altitude not finite")
            alt = self._alt_above_home(c)
            d = self._down_of(alt) if math.isfinite(alt) else fm.home_ned[2]
            origin = self.s.home
            ned = geodetic_to_ned(c.lat_rad, c.lon_rad, origin[2] - d, origin)
            res = fm.set_home(t_s, (float(ned[0]), float(ned[1]), d))
        if not res.ok:
            return result_of(res), []
        return ACCEPTED, self.s.message_now(M.MAVLINK_MSG_ID_HOME_POSITION, t_s) or []

    def request_message(self, c: Cmd, t_s: float) -> Reply:
        """MAV_CMD_REQUEST_MESSAGE."""
        mid = c.p[0]
        if not math.isfinite(mid) or mid != int(mid):
            return self._deny("Request message: bad message id")
        out = self.s.message_now(int(mid), t_s)
        if out is None:
            return self._deny(f"Request message: {int(mid)} not available")
        return ACCEPTED, out

    def request_autopilot_capabilities(self, c: Cmd, t_s: float) -> Reply:
        """MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES."""
        if c.p[0] != 1.0:
            return ACCEPTED, []
        return ACCEPTED, self.s.message_now(M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, t_s)

    def set_message_interval(self, c: Cmd, t_s: float) -> Reply:
        """MAV_CMD_SET_MESSAGE_INTERVAL."""
        mid, iv = c.p[0], c.p[1]
        if not (math.isfinite(mid) and mid == int(mid)):
            return self._deny("Set interval: bad message id")
        if not self.s.streams.set_interval(int(mid), iv):
            return self._deny(f"Set interval: {int(mid)} / {iv:g} us refused")
        return ACCEPTED, []

    def get_message_interval(self, c: Cmd, t_s: float) -> Reply:
        """MAV_CMD_GET_MESSAGE_INTERVAL."""
        mid = c.p[0]
        if not (math.isfinite(mid) and mid == int(mid) and 0 <= mid < 2**16):
            return self._deny("Get interval: bad message id")
        iv = self.s.streams.interval_us.get(int(mid), 0)
        return ACCEPTED, [self.s.pack(M.MAVLink_message_interval_message(int(mid), iv))]


# MAV_CMD -> handler: the commands the vehicle implements; any other is UNSUPPORTED.
HANDLERS: dict[int, Callable[[CommandHandler, Cmd, float], Reply]] = {
    M.MAV_CMD_COMPONENT_ARM_DISARM: CommandHandler.arm_disarm,
    M.MAV_CMD_NAV_TAKEOFF: CommandHandler.takeoff,
    M.MAV_CMD_NAV_LAND: CommandHandler.land,
    M.MAV_CMD_NAV_RETURN_TO_LAUNCH: CommandHandler.return_to_launch,
    M.MAV_CMD_DO_CHANGE_SPEED: CommandHandler.change_speed,
    M.MAV_CMD_DO_PAUSE_CONTINUE: CommandHandler.pause_continue,
    M.MAV_CMD_DO_SET_MODE: CommandHandler.set_mode,
    M.MAV_CMD_MISSION_START: CommandHandler.mission_start,
    M.MAV_CMD_DO_SET_MISSION_CURRENT: CommandHandler.set_mission_current,
    M.MAV_CMD_DO_REPOSITION: CommandHandler.reposition,
    M.MAV_CMD_DO_SET_HOME: CommandHandler.set_home,
    M.MAV_CMD_REQUEST_MESSAGE: CommandHandler.request_message,
    M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: CommandHandler.request_autopilot_capabilities,
    M.MAV_CMD_SET_MESSAGE_INTERVAL: CommandHandler.set_message_interval,
    M.MAV_CMD_GET_MESSAGE_INTERVAL: CommandHandler.get_message_interval,
}
