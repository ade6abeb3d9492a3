"""A plan as MAVLink: MISSION_ITEM_INT messages (pymavlink) of each mission type - the mission
items (:func:`items_to_mavlink`, with frame conversion about a home), the fence
(:func:`fence_to_mavlink`) and the rally points (:func:`rally_to_mavlink`) - and back, the numbers
of a MISSION_ITEM_INT as a mission file writes them (:func:`file_frame`, :func:`file_xy`,
:func:`real32`: the writers of :mod:`gcs_tools.plans.qgc_plan` and
:mod:`gcs_tools.plans.waypoints`)."""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import common as mavlink

from glmav import fence as glmav_fence
from glmav.frames import geodetic_to_ned, ned_to_geodetic
from glmav.mav.units import f32_text
from glmav.mission import COMMANDS, FRAMES, GLOBAL_SCALE, LOCAL_SCALE, MissionItem

M = mavlink
_INT32 = 2**31 - 1
# a MISSION_ITEM_INT's frame -> the frame a mission file writes (the *_INT aliases as their base)
PLAN_FRAMES = {M.MAV_FRAME_GLOBAL: M.MAV_FRAME_GLOBAL,
               M.MAV_FRAME_GLOBAL_INT: M.MAV_FRAME_GLOBAL,
               M.MAV_FRAME_LOCAL_NED: M.MAV_FRAME_LOCAL_NED,
               M.MAV_FRAME_MISSION: M.MAV_FRAME_MISSION,
               M.MAV_FRAME_GLOBAL_RELATIVE_ALT: M.MAV_FRAME_GLOBAL_RELATIVE_ALT,
               M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: M.MAV_FRAME_GLOBAL_RELATIVE_ALT,
               M.MAV_FRAME_GLOBAL_TERRAIN_ALT: M.MAV_FRAME_GLOBAL_TERRAIN_ALT,
               M.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT: M.MAV_FRAME_GLOBAL_TERRAIN_ALT}


def _int32(v: float, what: str) -> int:
    r = int(round(v))
    if not -_INT32 <= r <= _INT32:
        raise ValueError(f"{what} out of int32 range: {v}")
    return r


def _positional_xyz(it: MissionItem, f: str, home):
    if f == "LOCAL_NED":
        if it.frame == "LOCAL_NED":
            ned = (it.x_m, it.y_m, it.z_m)
        else:
            ned = tuple(geodetic_to_ned(it.lat_rad, it.lon_rad,
                                        home[2] + it.altitude_above(home[2]), home))
        return _int32(ned[0] * LOCAL_SCALE, "x"), _int32(ned[1] * LOCAL_SCALE, "y"), ned[2]
    if it.frame == "LOCAL_NED":
        lat, lon, amsl = ned_to_geodetic((it.x_m, it.y_m, it.z_m), home)
        alt = amsl if f == "GLOBAL" else amsl - home[2]
    else:
        lat, lon = it.lat_rad, it.lon_rad
        alt = it.alt_m if f == it.frame else (it.alt_m - home[2] if it.frame == "GLOBAL"
                                              else it.alt_m + home[2])
    x = _int32(math.degrees(lat) * GLOBAL_SCALE, "lat")
    y = _int32(math.degrees(lon) * GLOBAL_SCALE, "lon")
    return x, y, alt


def items_to_mavlink(items, target_system: int, target_component: int, home=None, *,
                     frame: str | None = None) -> list:
    """MISSION_ITEM_INT messages (pymavlink) of ``items``, seq 0..N-1, first one current.

    LOCAL_NED: x, y = metres * 1e4 (int), z = metres (NED, down); global frames: x, y =
    degrees * 1e7, z = metres above home (up; AMSL in GLOBAL). param1..4 as the item gives them
    (a waypoint's hold s, acceptance radius m, -, yaw deg; NaN = unchanged). ``frame`` converts
    every positional item to that frame about ``home = (lat_rad, lon_rad, alt_m_amsl)``, the
    local origin; ``home`` is only needed for a conversion. Raises ValueError on a conversion
    without home.
    """
    out = []
    for k, it in enumerate(items):
        f = (frame or it.frame) if it.has_position else it.frame
        if f not in FRAMES:
            raise ValueError(f"unknown frame {f!r}")
        if f != it.frame and home is None:
            raise ValueError(f"converting {it.frame} to {f} needs home")
        if it.has_position:
            x, y, z = _positional_xyz(it, f, home)
        else:
            scale = LOCAL_SCALE if f == "LOCAL_NED" else GLOBAL_SCALE
            x, y = (0 if math.isnan(v) else _int32(v * scale, "xy") for v in it.raw_xyz[:2])
            z = it.raw_xyz[2]
        p1, p2, p3, p4 = it.params
        out.append(M.MAVLink_mission_item_int_message(
            target_system, target_component, k, FRAMES[f], COMMANDS[it.command],
            1 if k == 0 else 0, int(it.autocontinue), p1, p2, p3, p4, x, y, float(z),
            M.MAV_MISSION_TYPE_MISSION))
    return out


def fence_to_mavlink(shapes, target_system: int, target_component: int) -> list:
    """MISSION_ITEM_INT messages of mission type FENCE: each polygon as its vertices
    (NAV_FENCE_POLYGON_VERTEX_INCLUSION/EXCLUSION, param1 = vertex count), each circle as one
    NAV_FENCE_CIRCLE_INCLUSION/EXCLUSION (param1 = radius m), frame GLOBAL."""
    rows = []
    for s in shapes:
        if s.kind == "polygon":
            cmd = glmav_fence.POLYGON_INCLUSION if s.inclusion else glmav_fence.POLYGON_EXCLUSION
            rows += [(cmd, float(len(s.points)), lat, lon) for lat, lon in s.points]
        else:
            cmd = glmav_fence.CIRCLE_INCLUSION if s.inclusion else glmav_fence.CIRCLE_EXCLUSION
            rows.append((cmd, s.radius_m, *s.points[0]))
    return [M.MAVLink_mission_item_int_message(
        target_system, target_component, k, M.MAV_FRAME_GLOBAL, cmd, 0, 1, p1, 0.0, 0.0, 0.0,
        _int32(lat * GLOBAL_SCALE, "lat"), _int32(lon * GLOBAL_SCALE, "lon"), 0.0,
        M.MAV_MISSION_TYPE_FENCE) for k, (cmd, p1, lat, lon) in enumerate(rows)]


def rally_to_mavlink(points, target_system: int, target_component: int) -> list:
    """MISSION_ITEM_INT messages of mission type RALLY (NAV_RALLY_POINT, relative altitude)."""
    return [M.MAVLink_mission_item_int_message(
        target_system, target_component, k, M.MAV_FRAME_GLOBAL_RELATIVE_ALT,
        M.MAV_CMD_NAV_RALLY_POINT, 0, 1, 0.0, 0.0, 0.0, 0.0,
        _int32(p.lat_deg * GLOBAL_SCALE, "lat"), _int32(p.lon_deg * GLOBAL_SCALE, "lon"),
        float(p.alt_m), M.MAV_MISSION_TYPE_RALLY) for k, p in enumerate(points)]


# --- from MAVLink: the numbers a mission file writes ---------------------------------------------


def json_real32(v: float):
    """A REAL32 field as a JSON number (int when integral), NaN as null (as QGC writes it)."""
    if math.isnan(v):
        return None
    x = float(f32_text(v))
    return int(x) if x.is_integer() and abs(x) < 2**53 else x


def rounded(v: float, digits: int):
    """``v`` rounded to ``digits`` decimals, an int when integral."""
    x = round(v, digits)
    return int(x) if x.is_integer() else x


def file_xy(msg, frame: int) -> tuple:
    """A MISSION_ITEM_INT's x, y in ``frame``'s file units: local metres to 1e-4, else degrees
    to 1e-7."""
    if frame == M.MAV_FRAME_LOCAL_NED:
        return rounded(msg.x / LOCAL_SCALE, 4), rounded(msg.y / LOCAL_SCALE, 4)
    return rounded(msg.x / GLOBAL_SCALE, 7), rounded(msg.y / GLOBAL_SCALE, 7)


def file_frame(msg) -> int:
    """The frame a file writes for a MISSION_ITEM_INT (PLAN_FRAMES); ValueError if none."""
    frame = PLAN_FRAMES.get(msg.frame)
    if frame is None:
        raise ValueError(f"item {msg.seq}: frame {msg.frame} has no file form here")
    return frame
