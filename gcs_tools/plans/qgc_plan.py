"""QGroundControl ``.plan`` files (JSON): the reader (:func:`parse_qgc_plan_file`) and the
writer (:func:`plan_text` of the vehicle's MISSION_ITEM_INT lists).

Read: ``mission.items``; each ``SimpleItem`` gives ``command``, ``frame``, ``params`` (7 values,
``null`` = NaN as QGC writes it), ``doJumpId`` and ``autoContinue``; a DO_JUMP's param1 is the
``doJumpId`` of its target (as QGC writes it), converted to the item index. A ``ComplexItem``
(``survey``, ``CorridorScan``, ``StructureScan``) is flown from the SimpleItems QGC stored in it
(``TransectStyleComplexItem.Items``, or ``Items``), in order, not regenerated; one that stores
none is refused. ``geoFence`` (``circles``, ``polygons``, inclusion or exclusion) and
``rallyPoints`` are read for their mission types, ``plannedHomePosition`` as the home. The items
are validated as :mod:`gcs_tools.plans.load` says, the mission's path against the plan's own fence
(:func:`gcs_tools.plans.geofence.check_fence`).

Written: mission, fence and rally lists and the home, 4-space indent, sorted keys; each item a
``SimpleItem`` with doJumpId = seq + 1, which the reader reads back as the same items, frames and
numbers (REAL32 fields as their shortest text, local x/y in metres to 1e-4, lat/lon in degrees to
1e-7).
"""

from __future__ import annotations

import json
import json.decoder
import json.scanner
import math
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink

from gcs_tools.plans.geofence import check_fence
from gcs_tools.plans.plan import FenceShape, Plan, RallyPoint
from gcs_tools.plans.table import PlanError, mavlink_item, validate_mission
from gcs_tools.plans.to_mavlink import file_frame, file_xy, json_real32, rounded
from glmav import fence as glmav_fence

M = mavlink
COMPLEX_KINDS = ("survey", "CorridorScan", "StructureScan")
PX4_FIRMWARE = M.MAV_AUTOPILOT_PX4


# --- reader ------------------------------------------------------------------------------------


class _LineDict(dict):
    """A JSON object that remembers the line of its opening brace."""

    line = 1


def _json_with_lines(text: str):
    """json.loads, but every object is a _LineDict carrying its line number."""
    dec = json.JSONDecoder()
    base = json.decoder.JSONObject

    def parse_object(s_and_end, *args, **kwargs):
        s, end = s_and_end
        obj, new_end = base(s_and_end, *args, **kwargs)
        d = _LineDict(obj)
        d.line = s.count("\n", 0, end) + 1
        return d, new_end

    dec.parse_object = parse_object
    dec.scan_once = json.scanner.py_make_scanner(dec)
    return dec.decode(text)



def _simple_items(file, raw, parent_line: int) -> list[tuple[dict, int]]:
    """The SimpleItems of ``mission.items`` in flight order: complex items expanded into the
    items QGC stored in them."""
    out = []
    for obj in raw:
        line = getattr(obj, "line", parent_line)
        if not isinstance(obj, dict):
            raise PlanError(file, line, "item", "not a JSON object")
        kind = obj.get("type")
        if kind == "ComplexItem":
            name = obj.get("complexItemType", "")
            inner = obj.get("TransectStyleComplexItem", {})
            stored = inner.get("Items") if isinstance(inner, dict) else None
            stored = obj.get("Items") if stored is None else stored
            if name not in COMPLEX_KINDS:
                raise PlanError(file, line, "complexItemType",
                                f"{name!r} not supported ({', '.join(COMPLEX_KINDS)})")
            if not isinstance(stored, list) or not stored:
                raise PlanError(file, line, "type", f"ComplexItem {name!r} stores no flight "
                                                    "items (TransectStyleComplexItem.Items): "
                                                    "save the plan again with QGroundControl")
            for sub in stored:
                if isinstance(sub, dict) and sub.get("type") == "ComplexItem":
                    raise PlanError(file, getattr(sub, "line", line), "type",
                                    "a ComplexItem inside a ComplexItem")
            out += _simple_items(file, stored, line)
            continue
        if kind != "SimpleItem":
            raise PlanError(file, line, "type", f"expected SimpleItem or ComplexItem, got "
                                                f"{kind!r}")
        out.append((obj, line))
    return out


def _coord(file, line, where, v, n=2) -> tuple:
    if not isinstance(v, list) or len(v) < n or not all(
            isinstance(c, (int, float)) and not isinstance(c, bool) for c in v[:n]):
        raise PlanError(file, line, where, f"expected [lat, lon{', alt' if n == 3 else ''}]")
    return tuple(float(c) for c in v[:n])


def _geofence(file, top) -> list[FenceShape]:
    gf = top.get("geoFence")
    if gf is None:
        return []
    if not isinstance(gf, dict):
        raise PlanError(file, top.line, "geoFence", "not a JSON object")
    shapes = []
    for obj in gf.get("polygons", []):
        line = getattr(obj, "line", gf.line)
        poly = obj.get("polygon") if isinstance(obj, dict) else None
        if not isinstance(poly, list):
            raise PlanError(file, line, "geoFence.polygons", "expected {polygon: [[lat, lon], "
                                                             "...], inclusion}")
        pts = tuple(_coord(file, line, "polygon", v) for v in poly)
        if len(pts) < 3:
            raise PlanError(file, line, "polygon", f"needs at least 3 vertices, got {len(pts)}")
        shapes.append(FenceShape("polygon", bool(obj.get("inclusion", True)), pts, line=line))
    for obj in gf.get("circles", []):
        line = getattr(obj, "line", gf.line)
        c = obj.get("circle") if isinstance(obj, dict) else None
        if not isinstance(c, dict):
            raise PlanError(file, line, "geoFence.circles", "expected {circle: {center, "
                                                            "radius}, inclusion}")
        r = c.get("radius")
        if isinstance(r, bool) or not isinstance(r, (int, float)) or not r > 0:
            raise PlanError(file, line, "radius", f"must be > 0 m, got {r!r}")
        shapes.append(FenceShape("circle", bool(obj.get("inclusion", True)),
                                 (_coord(file, line, "center", c.get("center")),), float(r),
                                 line))
    return shapes


def _rally(file, top) -> list[RallyPoint]:
    rp = top.get("rallyPoints")
    if rp is None:
        return []
    pts = rp.get("points", []) if isinstance(rp, dict) else None
    if not isinstance(pts, list):
        raise PlanError(file, getattr(rp, "line", top.line), "rallyPoints", "expected points")
    out = []
    for v in pts:
        lat, lon, alt = _coord(file, rp.line, "rallyPoints.points", v, 3)
        if not (-90 <= lat <= 90 and -180 <= lon <= 180 and 0 <= alt <= 500):
            raise PlanError(file, rp.line, "rallyPoints.points", f"bad point {v}")
        out.append(RallyPoint(lat, lon, alt, rp.line))
    return out


def parse_qgc_plan_file(path) -> Plan:
    """A QGroundControl ``.plan`` file, validated (see module doc)."""
    file = Path(path)
    try:
        top = _json_with_lines(file.read_text())
    except json.JSONDecodeError as exc:
        raise PlanError(file, exc.lineno, "json", exc.msg) from None
    if not isinstance(top, dict) or top.get("fileType", "Plan") != "Plan":
        raise PlanError(file, 1, "fileType", "not a QGroundControl plan (fileType 'Plan')")
    mission = top.get("mission")
    if not isinstance(mission, dict):
        raise PlanError(file, top.line, "mission", "missing")
    raw = mission.get("items")
    if not isinstance(raw, list):
        raise PlanError(file, mission.line, "mission.items", "missing or not a list")
    simple = _simple_items(file, raw, mission.line)
    ids: list[tuple[int, int]] = []
    index_of: dict = {}
    for k, (obj, line) in enumerate(simple):
        if "doJumpId" in obj:
            ids.append((obj["doJumpId"], line))
            index_of.setdefault(obj["doJumpId"], k)
    items = []
    for k, (obj, line) in enumerate(simple):
        for key in ("command", "frame", "params"):
            if key not in obj:
                raise PlanError(file, line, key, "missing")
        params = obj["params"]
        if not isinstance(params, list) or len(params) != 7:
            raise PlanError(file, line, "params", "expected a list of 7 values")
        if obj["command"] == M.MAV_CMD_DO_JUMP:
            target = params[0]
            if target not in index_of:
                raise PlanError(file, line, "param1", f"DO_JUMP target doJumpId {target!r} "
                                                      "is not an item of this plan")
            params = [index_of[target], *params[1:]]
        items.append(mavlink_item(file, line, k, obj["frame"], obj["command"], params,
                           obj.get("autoContinue", True)))
    validate_mission(file, items, ids)
    home = mission.get("plannedHomePosition")
    home = None if home is None else _coord(file, mission.line, "plannedHomePosition", home, 3)
    plan = Plan(items, _geofence(file, top), _rally(file, top), home, str(file))
    check_fence(plan)
    return plan


# --- writer ------------------------------------------------------------------------------------


def plan_item(msg) -> dict:
    """One MISSION_ITEM_INT as a QGC ``SimpleItem`` (doJumpId = seq + 1; a DO_JUMP's param1
    is its target's doJumpId, as QGC writes it)."""
    frame = file_frame(msg)
    x, y = file_xy(msg, frame)
    p1 = msg.param1 + 1 if msg.command == M.MAV_CMD_DO_JUMP else msg.param1
    params = [json_real32(p1), json_real32(msg.param2), json_real32(msg.param3),
              json_real32(msg.param4), x, y, json_real32(msg.z)]
    return {"autoContinue": bool(msg.autocontinue), "command": int(msg.command),
            "doJumpId": int(msg.seq) + 1, "frame": frame, "params": params,
            "type": "SimpleItem"}


def geofence_document(items: list) -> dict:
    """A plan's ``geoFence`` from the vehicle's FENCE items (vertices grouped by their count)."""
    polygons, circles, k = [], [], 0
    items = sorted(items, key=lambda m: m.seq)
    while k < len(items):
        m = items[k]
        kind = glmav_fence.FENCE_COMMANDS.get(m.command)
        if kind is None:  # a return point: not part of a QGC geoFence
            k += 1
            continue
        if kind[0] == "circle":
            circles.append({"circle": {"center": list(file_xy(m, M.MAV_FRAME_GLOBAL)),
                                       "radius": json_real32(m.param1)},
                            "inclusion": kind[1], "version": 1})
            k += 1
            continue
        n = max(int(m.param1), 1)
        polygons.append({"inclusion": kind[1], "polygon": [list(file_xy(v, M.MAV_FRAME_GLOBAL))
                                                           for v in items[k:k + n]],
                         "version": 1})
        k += n
    return {"circles": circles, "polygons": polygons, "version": 2}


def plan_document(items: list, home, fence: list = (), rally: list = ()) -> dict:
    """A QGroundControl plan (JSON object) of MISSION_ITEM_INT messages (mission, fence, rally
    lists); ``home`` = (lat rad, lon rad, alt m AMSL) becomes plannedHomePosition."""
    lat, lon, alt = home
    return {
        "fileType": "Plan",
        "geoFence": geofence_document(list(fence)),
        "groundStation": "glmav-gcs",
        "mission": {
            "firmwareType": PX4_FIRMWARE,
            "items": [plan_item(m) for m in sorted(items, key=lambda m: m.seq)],
            "plannedHomePosition": [rounded(math.degrees(lat), 7), rounded(math.degrees(lon), 7),
                                    rounded(alt, 3)],
            "vehicleType": M.MAV_TYPE_COAXIAL,
            "version": 2,
        },
        "rallyPoints": {"points": [[*file_xy(m, M.MAV_FRAME_GLOBAL), json_real32(m.z)]
                                   for m in sorted(rally, key=lambda m: m.seq)], "version": 2},
        "version": 1,
    }


def plan_text(items: list, home, fence: list = (), rally: list = ()) -> str:
    """:func:`plan_document` as text: 4-space indent, sorted keys, newline at the end."""
    return json.dumps(plan_document(items, home, fence, rally), indent=4, sort_keys=True,
                      allow_nan=False) + "\n"
