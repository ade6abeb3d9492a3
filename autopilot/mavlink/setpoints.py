"""Offboard setpoint messages -> the FlightManager's setpoint (NED about home, SI units).

SET_POSITION_TARGET_LOCAL_NED and SET_POSITION_TARGET_GLOBAL_INT, as PX4 v1.14 reads them
(mavlink_receiver; PX4 offboard docs): every type_mask bit is honoured per axis (an ignored
position axis holds the reference's, an ignored velocity / acceleration axis adds nothing), so
all the combinations PX4 accepts work - position, velocity, acceleration, position + velocity
feed-forward, position + velocity + acceleration, each with yaw or yaw rate. An acceleration
without position and velocity is integrated into a velocity (autopilot.navigator.glide).

Frames (LOCAL_NED message): LOCAL_NED; LOCAL_OFFSET_NED (position = the vehicle's + the offset,
NED); BODY_NED (position as LOCAL_NED, velocity / acceleration in the yaw-rotated frame, i.e.
forward-right-down levelled); BODY_OFFSET_NED (position offset, velocity and acceleration all
yaw-rotated). GLOBAL_INT message: GLOBAL_INT (altitude AMSL) and GLOBAL_RELATIVE_ALT_INT (above
home), lat/lon in degE7, velocity / acceleration NED. Another frame, the FORCE bit, NaN / inf in
a used field -> refused with the reason (the surface drops it and says so once).

SET_ATTITUDE_TARGET (:func:`decode_attitude`, flown by autopilot.control.attitude in OFFBOARD):
the quaternion + thrust, or with ATTITUDE_IGNORE the body rates (each rate bit honoured) +
thrust; thrust in [0, 1] is required (THROTTLE_IGNORE refused) and THRUST_BODY_SET (a 3-D thrust)
is not supported.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from pymavlink.dialects.v20 import common as mavlink2

from autopilot.control.attitude import AttitudeTarget
from glmav.frames import geodetic_to_ned
from glmav.mav.units import rad_from_degE7

M = mavlink2
LOCAL_FRAMES = (M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_LOCAL_OFFSET_NED, M.MAV_FRAME_BODY_NED,
                M.MAV_FRAME_BODY_OFFSET_NED)
GLOBAL_FRAMES = (M.MAV_FRAME_GLOBAL_INT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
THRUST_BODY_SET = 32  # ATTITUDE_TARGET_TYPEMASK bit 5 (newer dialects name it)
_BITS = {"p": (1, 2, 4), "v": (8, 16, 32), "a": (64, 128, 256)}


class Decoded(NamedTuple):
    """A setpoint for FlightManager.offboard_setpoint, or ``reason`` it is refused."""

    p: tuple | None = None
    v: tuple | None = None
    a: tuple | None = None
    yaw: float | None = None
    yaw_rate: float | None = None
    reason: str = ""


def _group(mask: int, key: str, values) -> tuple[tuple | None, bool]:
    """(axes with NaN where ignored, or None if all ignored; any used field not finite)."""
    bits = _BITS[key]
    axes = tuple(math.nan if mask & b else float(x) for b, x in zip(bits, values, strict=True))
    bad = any(not mask & b and not math.isfinite(x) for b, x in zip(bits, axes, strict=True))
    return (None if all(mask & b for b in bits) else axes), bad


def _rotate_yaw(vec, yaw: float):
    if vec is None:
        return None
    c, s = math.cos(yaw), math.sin(yaw)
    n = 0.0 if math.isnan(vec[0]) else vec[0]
    e = 0.0 if math.isnan(vec[1]) else vec[1]
    if math.isnan(vec[0]) and math.isnan(vec[1]):
        return vec
    return (c * n - s * e, s * n + c * e, vec[2])


def decode(msg, vehicle_p, vehicle_yaw: float | None, home, home_d_m: float = 0.0) -> Decoded:
    """The setpoint of one SET_POSITION_TARGET_LOCAL_NED / _GLOBAL_INT message.

    ``vehicle_p`` (NED m) and ``vehicle_yaw`` (rad): the current measurement, for the offset and
    body frames (None: no measurement yet); ``home`` = (lat rad, lon rad, alt AMSL m)."""
    mask = int(msg.type_mask)
    frame = msg.coordinate_frame
    glob = msg.get_type() == "SET_POSITION_TARGET_GLOBAL_INT"
    if frame not in (GLOBAL_FRAMES if glob else LOCAL_FRAMES):
        return Decoded(reason=f"frame {frame} unsupported")
    if mask & M.POSITION_TARGET_TYPEMASK_FORCE_SET:
        return Decoded(reason="force setpoints unsupported")
    if glob:
        p, bad_p = _group(mask, "p", (msg.lat_int, msg.lon_int, msg.alt))
    else:
        p, bad_p = _group(mask, "p", (msg.x, msg.y, msg.z))
    v, bad_v = _group(mask, "v", (msg.vx, msg.vy, msg.vz))
    a, bad_a = _group(mask, "a", (msg.afx, msg.afy, msg.afz))
    yaw = None if mask & M.POSITION_TARGET_TYPEMASK_YAW_IGNORE else float(msg.yaw)
    rate = None if mask & M.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE else float(msg.yaw_rate)
    if bad_p or bad_v or bad_a or any(x is not None and not math.isfinite(x)
                                      for x in (yaw, rate)):
        return Decoded(reason="setpoint not finite")
    relative = frame in (M.MAV_FRAME_LOCAL_OFFSET_NED, M.MAV_FRAME_BODY_OFFSET_NED)
    body = frame in (M.MAV_FRAME_BODY_NED, M.MAV_FRAME_BODY_OFFSET_NED)
    if (relative or body) and (vehicle_p is None or vehicle_yaw is None):
        return Decoded(reason="no vehicle position yet")
    if glob and p is not None:
        p = _global_to_ned(p, frame, home, home_d_m)
        if p is None:
            return Decoded(reason="latitude/longitude out of range")
    if body:
        v, a = _rotate_yaw(v, vehicle_yaw), _rotate_yaw(a, vehicle_yaw)
    if relative and p is not None:
        off = _rotate_yaw(p, vehicle_yaw) if frame == M.MAV_FRAME_BODY_OFFSET_NED else p
        p = tuple(c + float(q) for c, q in zip(off, vehicle_p, strict=True))
    return Decoded(p, v, a, yaw, rate)


def _global_to_ned(p, frame: int, home, home_d_m: float = 0.0):
    """(lat degE7, lon degE7, alt m) with NaN where ignored -> NED about the origin ``home``
    (NaN kept); None if out of range. A relative altitude is above home, ``home_d_m`` down of
    the origin (PX4). Latitude and longitude go together: one ignored ignores both."""
    lat, lon, alt = p
    d = math.nan
    if not math.isnan(alt):
        d = home_d_m - alt if frame == M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT else home[2] - alt
    if math.isnan(lat) or math.isnan(lon):
        return (math.nan, math.nan, d)
    lat_r, lon_r = rad_from_degE7(int(lat)), rad_from_degE7(int(lon))
    if not (abs(lat_r) <= math.pi / 2 and abs(lon_r) <= math.pi):
        return None
    ned = geodetic_to_ned(lat_r, lon_r, home[2] - (0.0 if math.isnan(d) else d), home)
    return (float(ned[0]), float(ned[1]), d)


def decode_attitude(msg, t_s: float) -> AttitudeTarget | str:
    """The AttitudeTarget of a SET_ATTITUDE_TARGET, or the reason it is refused."""
    mask = int(msg.type_mask)
    if mask & THRUST_BODY_SET:
        return "3-D thrust unsupported"
    if mask & M.ATTITUDE_TARGET_TYPEMASK_THROTTLE_IGNORE:
        return "thrust required"
    bits = (M.ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE,
            M.ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE,
            M.ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE)
    rates = tuple(math.nan if mask & b else float(r) for b, r in zip(
        bits, (msg.body_roll_rate, msg.body_pitch_rate, msg.body_yaw_rate), strict=True))
    q = None
    if not mask & M.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE:
        q = tuple(float(c) for c in msg.q)
    elif all(math.isnan(r) for r in rates):
        return "neither attitude nor rates"
    return AttitudeTarget(float(t_s), q, rates, float(msg.thrust))
