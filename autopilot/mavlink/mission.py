"""The MAVLink mission protocol (vehicle side), driven by simulated time.

Three lists, by ``mission_type`` as PX4 keeps them: MISSION (0), FENCE (1), RALLY (2).
Upload: MISSION_COUNT -> MISSION_REQUEST_INT(0) ... each MISSION_ITEM_INT (or legacy
MISSION_ITEM) checked on arrival -> MISSION_ACK, all with the transfer's mission_type. An
unanswered request is re-sent every ``RETRY_S`` (from :meth:`MissionProtocol.tick`); after
``MAX_RETRIES`` the transfer is cancelled (MISSION_ACK OPERATION_CANCELLED + STATUSTEXT). A
duplicate of the previous item is ignored (the next one is requested again); any other
out-of-order seq ends the transfer with INVALID_SEQUENCE. Download: MISSION_REQUEST_LIST ->
MISSION_COUNT, MISSION_REQUEST_INT / MISSION_REQUEST(seq) -> MISSION_ITEM_INT / MISSION_ITEM.
MISSION_CLEAR_ALL -> MISSION_ACK (mission_type ALL clears the three). A refused upload leaves
the stored list as it was.

MISSION items are validated with glmav.mission.make_mavlink_item (the project's one
mission-item validation; the commands, frames and parameters are listed there) and
glmav.mission.mission_problem. Errors: another command -> UNSUPPORTED, another frame (terrain
included: no terrain data) -> UNSUPPORTED_FRAME, a bad field -> INVALID_PARAM1..4/5_X/6_Y/7, a
DO_JUMP target beyond the mission -> INVALID_PARAM1, more than mission.MAX_ITEMS -> NO_SPACE, an
item or a leg between two items outside the geofence -> DENIED with a STATUSTEXT that gives the
distance and the fence.

FENCE items (glmav.fence): NAV_FENCE_POLYGON_VERTEX_INCLUSION/EXCLUSION (param1 = vertex count
>= 3, the vertices consecutive), NAV_FENCE_CIRCLE_INCLUSION/EXCLUSION (param1 = radius > 0),
NAV_FENCE_RETURN_POINT (kept, unused), global frames; a bad count or radius -> INVALID_PARAM1,
another command -> UNSUPPORTED, a local frame -> UNSUPPORTED_FRAME. The stored mission must stay
inside a new fence (else DENIED, as above). RALLY items: NAV_RALLY_POINT in a global frame
(kept, downloadable; NED about home in :attr:`MissionProtocol.rally_ned`, handed to the
FlightManager, whose RTL goes to the nearest of them and home).
"""

from __future__ import annotations

import math
from collections.abc import Callable

from pymavlink.dialects.v20 import common as mavlink2

from autopilot.commander.modes import FlightManager
from glmav import fence as glmav_fence
from glmav import mission as glmav_mission
from glmav.frames import geodetic_to_ned
from glmav.mission import GLOBAL_SCALE, LOCAL_SCALE, MAX_ITEMS, MissionStep

M = mavlink2
RETRY_S = 0.25
MAX_RETRIES = 5
MISSION, FENCE, RALLY = (M.MAV_MISSION_TYPE_MISSION, M.MAV_MISSION_TYPE_FENCE,
                         M.MAV_MISSION_TYPE_RALLY)
TYPES = (MISSION, FENCE, RALLY)
TYPE_NAMES = {MISSION: "Mission", FENCE: "Fence", RALLY: "Rally"}
GLOBAL_FRAMES = (M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_INT,
                 M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
FIELD_ERRORS = {"hold_s": M.MAV_MISSION_INVALID_PARAM1,
                "acceptance_radius_m": M.MAV_MISSION_INVALID_PARAM2,
                "yaw_deg": M.MAV_MISSION_INVALID_PARAM4,
                "param1": M.MAV_MISSION_INVALID_PARAM1, "param2": M.MAV_MISSION_INVALID_PARAM2,
                "param3": M.MAV_MISSION_INVALID_PARAM3, "param4": M.MAV_MISSION_INVALID_PARAM4,
                "param5": M.MAV_MISSION_INVALID_PARAM5_X,
                "param6": M.MAV_MISSION_INVALID_PARAM6_Y, "param7": M.MAV_MISSION_INVALID_PARAM7,
                "x_m": M.MAV_MISSION_INVALID_PARAM5_X, "lat_deg": M.MAV_MISSION_INVALID_PARAM5_X,
                "y_m": M.MAV_MISSION_INVALID_PARAM6_Y, "lon_deg": M.MAV_MISSION_INVALID_PARAM6_Y,
                "z_m": M.MAV_MISSION_INVALID_PARAM7, "alt_m": M.MAV_MISSION_INVALID_PARAM7,
                "command": M.MAV_MISSION_UNSUPPORTED, "frame": M.MAV_MISSION_UNSUPPORTED_FRAME,
                "items": M.MAV_MISSION_NO_SPACE}


class ItemError(ValueError):
    def __init__(self, code: int, text: str) -> None:
        super().__init__(text)
        self.code = code


def _position(msg) -> tuple[float, float]:
    """x, y of an item in degrees (global) or metres (local), whatever the message."""
    if msg.get_type() != "MISSION_ITEM_INT":
        return float(msg.x), float(msg.y)
    scale = LOCAL_SCALE if msg.frame == M.MAV_FRAME_LOCAL_NED else GLOBAL_SCALE
    return msg.x / scale, msg.y / scale


def mission_item(msg) -> glmav_mission.MissionItem:
    """A MISSION_ITEM_INT / MISSION_ITEM as a glmav MissionItem; ItemError if bad."""
    x, y = _position(msg)
    params = (msg.param1, msg.param2, msg.param3, msg.param4, x, y, msg.z)
    try:
        return glmav_mission.make_mavlink_item(msg.seq, msg.frame, msg.command, params,
                                               bool(msg.autocontinue))
    except glmav_mission.ItemError as exc:
        raise ItemError(FIELD_ERRORS.get(exc.field, M.MAV_MISSION_ERROR),
                        f"{exc.field}: {exc.problem}") from None


def item_to_step(msg, home, fm: FlightManager) -> MissionStep:
    """A MISSION_ITEM_INT / MISSION_ITEM as a MissionStep (NED about the local origin ``home``,
    relative altitudes above the FlightManager's home); ItemError if bad (the item alone
    outside the geofence included)."""
    try:
        step = mission_item(msg).step(home, home[2] - fm.home_ned[2])
    except glmav_mission.ItemError as exc:
        raise ItemError(FIELD_ERRORS.get(exc.field, M.MAV_MISSION_ERROR),
                        f"{exc.field}: {exc.problem}") from None
    if math.isfinite(step.p_ned_m[2]):
        probe = tuple(0.0 if math.isnan(c) else c for c in step.p_ned_m)
        why = fm.fence.problem(probe)
        if why is not None:
            raise ItemError(M.MAV_MISSION_DENIED, f"{why}")
    return step


def fence_problem(steps: list[MissionStep], geofence) -> str | None:
    """Why the mission's path leaves ``geofence`` (a commander Geofence): the item or the leg,
    the distance, the fence; None if it stays inside."""
    pts, seqs = [], []
    for k, s in enumerate(steps):
        if s.command in ("TAKEOFF",) or not all(math.isfinite(c) for c in s.p_ned_m):
            continue
        why = geofence.problem(s.p_ned_m)
        if why is not None:
            return f"item {k}: {why}"
        pts.append(s.p_ned_m)
        seqs.append(k)
    bad = glmav_fence.path_violation(geofence.areas, pts)
    if bad is None:
        return None
    k, _q, dist, area = bad
    where = "outside" if area.inclusion else "inside"
    if k < 0:
        return f"item {seqs[0]}: {dist:.1f} m {where} fence {area.label}"
    return f"leg {seqs[k]}->{seqs[k + 1]}: {dist:.1f} m {where} fence {area.label}"


class MissionProtocol:
    """Mission, fence and rally upload/download/clear for one vehicle (see module doc)."""

    def __init__(self, fm: FlightManager, home, pack: Callable, statustext: Callable) -> None:
        self.fm, self.home = fm, home
        self._pack, self._text = pack, statustext
        self.lists: dict[int, list] = {t: [] for t in TYPES}  # stored MISSION_ITEM_INT messages
        self.rally_ned: list = []
        self._up: dict | None = None  # transfer state

    @property
    def items(self) -> list:
        """The stored mission (MISSION_ITEM_INT messages)."""
        return self.lists[MISSION]

    def _ack(self, target: tuple[int, int], code: int, mtype: int = 0) -> bytes:
        return self._pack(M.MAVLink_mission_ack_message(target[0], target[1], code, mtype))

    def _request(self, target: tuple[int, int], seq: int, t_s: float) -> bytes:
        self._up["t"] = t_s
        return self._pack(M.MAVLink_mission_request_int_message(target[0], target[1], seq,
                                                                self._up["type"]))

    def _to_ne(self, lat_deg: float, lon_deg: float) -> tuple[float, float]:
        ned = geodetic_to_ned(math.radians(lat_deg), math.radians(lon_deg), self.home[2],
                              self.home)
        return float(ned[0]), float(ned[1])

    def handle(self, msg, t_s: float) -> list[bytes]:
        kind = msg.get_type()
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        mtype = getattr(msg, "mission_type", 0)
        if kind == "MISSION_COUNT":
            if mtype not in TYPES:
                return [self._ack(src, M.MAV_MISSION_UNSUPPORTED, mtype)]
            if msg.count > MAX_ITEMS:
                return [self._ack(src, M.MAV_MISSION_NO_SPACE, mtype),
                        self._text(3, f"{TYPE_NAMES[mtype]} refused: {msg.count} > "
                                      f"{MAX_ITEMS} items")]
            if msg.count == 0:
                self._store(mtype, [], [], t_s)
                return [self._ack(src, M.MAV_MISSION_ACCEPTED, mtype)]
            self._up = {"src": src, "count": msg.count, "next": 0, "items": [], "steps": [],
                        "t": t_s, "retries": 0, "type": mtype}
            return [self._request(src, 0, t_s)]
        if kind in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            return self._on_item(msg, src, t_s)
        if kind == "MISSION_REQUEST_LIST":
            n = len(self.lists.get(mtype, []))
            return [self._pack(M.MAVLink_mission_count_message(src[0], src[1], n, mtype))]
        if kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            stored = self.lists.get(mtype, [])
            if not 0 <= msg.seq < len(stored):
                return [self._ack(src, M.MAV_MISSION_INVALID_SEQUENCE, mtype)]
            it = stored[msg.seq]
            cur = 1 if mtype == MISSION and msg.seq == self.fm.mission_current else 0
            if kind == "MISSION_REQUEST_INT":
                out = M.MAVLink_mission_item_int_message(
                    src[0], src[1], it.seq, it.frame, it.command, cur, it.autocontinue,
                    it.param1, it.param2, it.param3, it.param4, it.x, it.y, it.z, mtype)
            else:
                scale = LOCAL_SCALE if it.frame == M.MAV_FRAME_LOCAL_NED else GLOBAL_SCALE
                out = M.MAVLink_mission_item_message(
                    src[0], src[1], it.seq, it.frame, it.command, cur, it.autocontinue,
                    it.param1, it.param2, it.param3, it.param4, it.x / scale, it.y / scale,
                    it.z, mtype)
            return [self._pack(out)]
        if kind == "MISSION_CLEAR_ALL":
            if mtype not in (*TYPES, M.MAV_MISSION_TYPE_ALL):
                return [self._ack(src, M.MAV_MISSION_UNSUPPORTED, mtype)]
            for t in (TYPES if mtype == M.MAV_MISSION_TYPE_ALL else (mtype,)):
                self._store(t, [], [], t_s)
            return [self._ack(src, M.MAV_MISSION_ACCEPTED, mtype)]
        return []

    def _store(self, mtype: int, items: list, steps: list, t_s: float) -> None:
        self.lists[mtype] = items
        if mtype == MISSION:
            self.fm.set_mission(steps, t_s)
        elif mtype == FENCE:
            self.fm.set_fence_areas(steps)
        else:
            self.rally_ned = steps
            self.fm.set_rally_points(steps)  # the RTL goes to the nearest (navigator.rtl)

    def _check(self, msg, mtype: int):
        """One item of an upload of ``mtype``: its step (MISSION) or the item (FENCE, RALLY)."""
        if mtype == MISSION:
            return item_to_step(msg, self.home, self.fm)
        if msg.frame not in GLOBAL_FRAMES:
            raise ItemError(M.MAV_MISSION_UNSUPPORTED_FRAME, f"frame {msg.frame}: use a "
                                                             "global frame")
        lat, lon = _position(msg)
        if not -90.0 <= lat <= 90.0:
            raise ItemError(M.MAV_MISSION_INVALID_PARAM5_X, f"lat_deg: outside [-90, 90]: {lat}")
        if not -180.0 <= lon <= 180.0:
            raise ItemError(M.MAV_MISSION_INVALID_PARAM6_Y,
                            f"lon_deg: outside [-180, 180]: {lon}")
        if mtype == RALLY:
            if msg.command != M.MAV_CMD_NAV_RALLY_POINT:
                raise ItemError(M.MAV_MISSION_UNSUPPORTED, f"command {msg.command}: a rally "
                                                           "list holds NAV_RALLY_POINT (5100)")
            if not (math.isfinite(msg.z) and 0.0 <= msg.z <= glmav_mission.ALT_MAX_M):
                raise ItemError(M.MAV_MISSION_INVALID_PARAM7, f"alt_m: {msg.z:g}")
        elif msg.command not in (*glmav_fence.FENCE_COMMANDS, glmav_fence.RETURN_POINT):
            raise ItemError(M.MAV_MISSION_UNSUPPORTED, f"command {msg.command}: not a fence "
                                                       "item (5000-5004)")
        return msg

    def _complete(self, up, src, t_s: float) -> list[bytes]:
        """All items of a transfer arrived: the whole-list checks, then store it."""
        mtype, items = up["type"], up["items"]
        name = TYPE_NAMES[mtype]
        if mtype == MISSION:
            bad = glmav_mission.mission_problem([mission_item(m) for m in items])
            if bad is not None:
                k, field, problem = bad
                return [self._ack(src, FIELD_ERRORS.get(field, M.MAV_MISSION_ERROR), mtype),
                        self._text(3, f"Mission item {k}: {field}: {problem}")]
            why = fence_problem(up["steps"], self.fm.fence)
            if why is not None:
                return [self._ack(src, M.MAV_MISSION_DENIED, mtype),
                        self._text(3, f"Mission refused: {why}")]
            res = self.fm.set_mission(up["steps"], t_s)
            if not res.ok:
                return [self._ack(src, M.MAV_MISSION_DENIED, mtype)]
            self.lists[MISSION] = items
            return [self._ack(src, M.MAV_MISSION_ACCEPTED, mtype)]
        if mtype == FENCE:
            rows = [(m.command, m.param1, *_position(m)) for m in items]
            try:
                areas = glmav_fence.areas_from_items(rows, self._to_ne)
            except glmav_fence.FenceError as exc:
                return [self._ack(src, FIELD_ERRORS.get(exc.field, M.MAV_MISSION_ERROR), mtype),
                        self._text(3, f"Fence item {exc.index}: {exc.problem}")]
            trial = self.fm.fence._replace(areas=areas)
            why = fence_problem(list(self.fm.mission), trial) if self.fm.mission else None
            if why is not None:
                return [self._ack(src, M.MAV_MISSION_DENIED, mtype),
                        self._text(3, f"Fence refused: the mission's {why}")]
            self._store(FENCE, items, areas, t_s)
            return [self._ack(src, M.MAV_MISSION_ACCEPTED, mtype),
                    self._text(6, f"Fence: {len(areas)} areas")]
        ned = [(*self._to_ne(*_position(m)), -m.z) for m in items]
        self._store(RALLY, items, ned, t_s)
        return [self._ack(src, M.MAV_MISSION_ACCEPTED, mtype),
                self._text(6, f"{name}: {len(items)} points")]

    def _on_item(self, msg, src, t_s: float) -> list[bytes]:
        up = self._up
        if up is None or src != up["src"] or getattr(msg, "mission_type", 0) != up["type"]:
            return []
        mtype = up["type"]
        if msg.seq == up["next"] - 1:  # a retransmission of the previous item
            return [self._request(src, up["next"], t_s)] if up["next"] < up["count"] else []
        if msg.seq != up["next"]:
            self._up = None
            return [self._ack(src, M.MAV_MISSION_INVALID_SEQUENCE, mtype),
                    self._text(3, f"{TYPE_NAMES[mtype]}: got item {msg.seq}, expected "
                                  f"{up['next']}")]
        try:
            step = self._check(msg, mtype)
        except ItemError as exc:
            self._up = None
            return [self._ack(src, exc.code, mtype),
                    self._text(3, f"{TYPE_NAMES[mtype]} item {msg.seq}: {exc}")]
        up["items"].append(_as_int_item(msg))
        up["steps"].append(step)
        up["next"] += 1
        up["retries"] = 0
        if up["next"] < up["count"]:
            return [self._request(src, up["next"], t_s)]
        self._up = None
        return self._complete(up, src, t_s)

    def tick(self, t_s: float) -> list[bytes]:
        """Re-send an unanswered MISSION_REQUEST_INT, or cancel after MAX_RETRIES."""
        up = self._up
        if up is None or t_s - up["t"] < RETRY_S:
            return []
        if up["retries"] >= MAX_RETRIES:
            self._up = None
            return [self._ack(up["src"], M.MAV_MISSION_OPERATION_CANCELLED, up["type"]),
                    self._text(3, f"{TYPE_NAMES[up['type']]} upload timed out")]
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
        *(int(round(v * scale)) if math.isfinite(v) else 0 for v in (msg.x, msg.y)), msg.z,
        msg.mission_type)
