"""The MAVLink mission protocol (vehicle side), driven by simulated time.

Upload: MISSION_COUNT -> MISSION_REQUEST_INT(0) ... each MISSION_ITEM_INT (or legacy
MISSION_ITEM) checked on arrival -> MISSION_ACK. An unanswered request is re-sent every
``RETRY_S`` (from :meth:`MissionProtocol.tick`); after ``MAX_RETRIES`` the transfer is cancelled
(MISSION_ACK OPERATION_CANCELLED + STATUSTEXT). A duplicate of the previous item is ignored (the
next one is requested again); any other out-of-order seq ends the transfer with
INVALID_SEQUENCE. Download: MISSION_REQUEST_LIST -> MISSION_COUNT, MISSION_REQUEST_INT /
MISSION_REQUEST(seq) -> MISSION_ITEM_INT / MISSION_ITEM. MISSION_CLEAR_ALL -> MISSION_ACK.
Only mission_type MISSION is stored; fence and rally lists report 0 items and refuse uploads
(UNSUPPORTED).

Items (validated with glmav.mission.make_item, the project's one mission-item validation):
NAV_WAYPOINT (param1 hold s, param2 acceptance radius m, param4 yaw deg, NaN = keep),
NAV_TAKEOFF (altitude), NAV_LAND (N/E; lat = lon = 0 in a global frame = current position);
frames LOCAL_NED (x, y = m * 1e4 in MISSION_ITEM_INT, z down) and GLOBAL_RELATIVE_ALT(_INT)
(degE7, altitude above home). Errors: another command -> UNSUPPORTED, another frame ->
UNSUPPORTED_FRAME, a bad field -> INVALID_PARAM1/2/4/5_X/6_Y/7, more than mission.MAX_ITEMS ->
NO_SPACE, outside the geofence -> DENIED.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from pymavlink.dialects.v20 import common as mavlink2

from autopilot.commander.modes import FlightManager
from glmav import mission as glmav_mission
from glmav.mission import GLOBAL_SCALE, LOCAL_SCALE, MAX_ITEMS, MissionStep

M = mavlink2
RETRY_S = 0.25
MAX_RETRIES = 5
COMMANDS = {M.MAV_CMD_NAV_WAYPOINT: "NAV_WAYPOINT", M.MAV_CMD_NAV_TAKEOFF: "NAV_TAKEOFF",
            M.MAV_CMD_NAV_LAND: "NAV_LAND"}
FRAMES = {M.MAV_FRAME_LOCAL_NED: "LOCAL_NED",
          M.MAV_FRAME_GLOBAL_RELATIVE_ALT: "GLOBAL_RELATIVE_ALT",
          M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: "GLOBAL_RELATIVE_ALT"}
FIELD_ERRORS = {"hold_s": M.MAV_MISSION_INVALID_PARAM1,
                "acceptance_radius_m": M.MAV_MISSION_INVALID_PARAM2,
                "yaw_deg": M.MAV_MISSION_INVALID_PARAM4, "x_m": M.MAV_MISSION_INVALID_PARAM5_X,
                "lat_deg": M.MAV_MISSION_INVALID_PARAM5_X, "y_m": M.MAV_MISSION_INVALID_PARAM6_Y,
                "lon_deg": M.MAV_MISSION_INVALID_PARAM6_Y, "z_m": M.MAV_MISSION_INVALID_PARAM7,
                "alt_m": M.MAV_MISSION_INVALID_PARAM7, "command": M.MAV_MISSION_UNSUPPORTED}


class ItemError(ValueError):
    def __init__(self, code: int, text: str) -> None:
        super().__init__(text)
        self.code = code


def item_to_step(msg, home, fm: FlightManager) -> MissionStep:
    """A MISSION_ITEM_INT / MISSION_ITEM as a MissionStep (NED about home); ItemError if bad."""
    is_int = msg.get_type() == "MISSION_ITEM_INT"
    if msg.command not in COMMANDS:
        raise ItemError(M.MAV_MISSION_UNSUPPORTED, f"command {msg.command} unsupported")
    if msg.frame not in FRAMES:
        raise ItemError(M.MAV_MISSION_UNSUPPORTED_FRAME, f"frame {msg.frame} unsupported")
    command, frame = COMMANDS[msg.command], FRAMES[msg.frame]
    local = frame == "LOCAL_NED"
    if local:
        pos = ((msg.x / LOCAL_SCALE, msg.y / LOCAL_SCALE) if is_int else (msg.x, msg.y)) + (msg.z,)
    else:
        pos = ((msg.x * 1e-7, msg.y * 1e-7) if is_int else (msg.x, msg.y)) + (msg.z,)
    waypoint = command == "NAV_WAYPOINT"
    hold, accept = (msg.param1, msg.param2) if waypoint else (0.0, 0.0)
    try:
        item = glmav_mission.make_item(msg.seq, frame, command, pos, msg.param4, hold, accept)
    except glmav_mission.ItemError as exc:
        raise ItemError(FIELD_ERRORS.get(exc.field, M.MAV_MISSION_ERROR), exc.problem) from None
    step = item.step(home)
    probe = tuple(0.0 if math.isnan(c) else c for c in step.p_ned_m)
    if not fm.in_fence(probe):
        raise ItemError(M.MAV_MISSION_DENIED, "outside geofence")
    return step


class MissionProtocol:
    """Mission upload/download/clear for one vehicle (see module doc)."""

    def __init__(self, fm: FlightManager, home, pack: Callable, statustext: Callable) -> None:
        self.fm, self.home = fm, home
        self._pack, self._text = pack, statustext
        self.items: list = []  # the stored MISSION_ITEM_INT messages
        self._up: dict | None = None  # transfer state

    def _ack(self, target: tuple[int, int], code: int, mtype: int = 0) -> bytes:
        return self._pack(M.MAVLink_mission_ack_message(target[0], target[1], code, mtype))

    def _request(self, target: tuple[int, int], seq: int, t_s: float) -> bytes:
        self._up["t"] = t_s
        return self._pack(M.MAVLink_mission_request_int_message(target[0], target[1], seq, 0))

    def handle(self, msg, t_s: float) -> list[bytes]:
        kind = msg.get_type()
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        mtype = getattr(msg, "mission_type", 0)
        if kind == "MISSION_COUNT":
            if mtype != M.MAV_MISSION_TYPE_MISSION:
                return [self._ack(src, M.MAV_MISSION_UNSUPPORTED, mtype)]
            if msg.count > MAX_ITEMS:
                return [self._ack(src, M.MAV_MISSION_NO_SPACE),
                        self._text(3, f"Mission refused: {msg.count} > {MAX_ITEMS} items")]
            if msg.count == 0:
                self.items = []
                self.fm.clear_mission(t_s)
                return [self._ack(src, M.MAV_MISSION_ACCEPTED)]
            self._up = {"src": src, "count": msg.count, "next": 0, "items": [], "steps": [],
                        "t": t_s, "retries": 0}
            return [self._request(src, 0, t_s)]
        if kind in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            return self._on_item(msg, src, t_s)
        if kind == "MISSION_REQUEST_LIST":
            n = len(self.items) if mtype == M.MAV_MISSION_TYPE_MISSION else 0
            return [self._pack(M.MAVLink_mission_count_message(src[0], src[1], n, mtype))]
        if kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            if mtype != M.MAV_MISSION_TYPE_MISSION or not 0 <= msg.seq < len(self.items):
                return [self._ack(src, M.MAV_MISSION_INVALID_SEQUENCE, mtype)]
            it = self.items[msg.seq]
            cur = 1 if msg.seq == self.fm.mission_current else 0
            if kind == "MISSION_REQUEST_INT":
                out = M.MAVLink_mission_item_int_message(
                    src[0], src[1], it.seq, it.frame, it.command, cur, it.autocontinue,
                    it.param1, it.param2, it.param3, it.param4, it.x, it.y, it.z, 0)
            else:
                x, y = (it.x / LOCAL_SCALE, it.y / LOCAL_SCALE) if it.frame == 1 else \
                    (it.x * 1e-7, it.y * 1e-7)
                out = M.MAVLink_mission_item_message(
                    src[0], src[1], it.seq, it.frame, it.command, cur, it.autocontinue,
                    it.param1, it.param2, it.param3, it.param4, x, y, it.z, 0)
            return [self._pack(out)]
        if kind == "MISSION_CLEAR_ALL":
            if mtype == M.MAV_MISSION_TYPE_MISSION:
                self.items = []
                self.fm.clear_mission(t_s)
            return [self._ack(src, M.MAV_MISSION_ACCEPTED, mtype)]
        return []

    def _on_item(self, msg, src, t_s: float) -> list[bytes]:
        up = self._up
        if up is None or src != up["src"] or getattr(msg, "mission_type", 0) != 0:
            return []
        if msg.seq == up["next"] - 1:  # a retransmission of the previous item
            return [self._request(src, up["next"], t_s)] if up["next"] < up["count"] else []
        if msg.seq != up["next"]:
            self._up = None
            return [self._ack(src, M.MAV_MISSION_INVALID_SEQUENCE),
                    self._text(3, f"Mission: got item {msg.seq}, expected {up['next']}")]
        try:
            step = item_to_step(msg, self.home, self.fm)
        except ItemError as exc:
            self._up = None
            return [self._ack(src, exc.code), self._text(3, f"Mission item {msg.seq}: {exc}")]
        up["items"].append(_as_int_item(msg))
        up["steps"].append(step)
        up["next"] += 1
        up["retries"] = 0
        if up["next"] < up["count"]:
            return [self._request(src, up["next"], t_s)]
        self._up = None
        res = self.fm.set_mission(up["steps"], t_s)
        if not res.ok:
            return [self._ack(src, M.MAV_MISSION_DENIED)]
        self.items = up["items"]
        return [self._ack(src, M.MAV_MISSION_ACCEPTED)]

    def tick(self, t_s: float) -> list[bytes]:
        """Re-send an unanswered MISSION_REQUEST_INT, or cancel after MAX_RETRIES."""
        up = self._up
        if up is None or t_s - up["t"] < RETRY_S:
            return []
        if up["retries"] >= MAX_RETRIES:
            self._up = None
            return [self._ack(up["src"], M.MAV_MISSION_OPERATION_CANCELLED),
                    self._text(3, "Mission upload timed out")]
        up["retries"] += 1
        return [self._request(up["src"], up["next"], t_s)]


def _as_int_item(msg):
    """Store any item as MISSION_ITEM_INT fields (what a download returns)."""
    if msg.get_type() == "MISSION_ITEM_INT":
        return msg
    scale = LOCAL_SCALE if msg.frame == M.MAV_FRAME_LOCAL_NED else GLOBAL_SCALE
    return M.MAVLink_mission_item_int_message(
        msg.target_system, msg.target_component, msg.seq, msg.frame, msg.command, msg.current,
        msg.autocontinue, msg.param1, msg.param2, msg.param3, msg.param4,
        int(round(msg.x * scale)), int(round(msg.y * scale)), msg.z, 0)
