"""``glmav-gcs upload FILE | download FILE | clear``: the vehicle's mission, fence and rally points.

``upload`` validates the whole file first (``gcs_tools.plans.files``: a QGroundControl ``.plan``,
a ``QGC WPL 110`` ``.waypoints``, a mission CSV or YAML; a bad file exits 2 with
``FILE:LINE: field: problem`` and nothing is sent), then runs the mission protocol and reports
the vehicle's MISSION_ACK. A ``.plan`` carries its fence and rally points too: the vehicle's fence
is cleared, the mission uploaded, then the plan's fence (mission type FENCE) and rally points
(RALLY), so that the vehicle checks the mission against the new fence (as QGC, mission first).
``download`` writes the vehicle's lists by the file's extension: a ``.plan``
(:func:`plan_text`: mission, fence, rally points) or a ``.waypoints`` (:func:`waypoints_text`:
the mission, home on line 0), each of which ``upload`` reads back unchanged: the same items,
frames and numbers (REAL32 fields written as their shortest text, local x/y in metres to 1e-4,
lat/lon in degrees to 1e-7), the home from the vehicle's HOME_POSITION. ``clear`` removes the
mission.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink

from gcs_tools.plans.files import (
    GLOBAL_SCALE,
    LOCAL_SCALE,
    WPL_HEADER,
    Plan,
    PlanError,
    fence_to_mavlink,
    items_to_mavlink,
    load_plan_file,
    rally_to_mavlink,
)
from gcs_tools.vehicle.commands import UsageError, link_parser, run, say
from gcs_tools.vehicle.messages import f32_text, mission_result_name
from glmav import fence as glmav_fence

M = mavlink
PX4_FIRMWARE = M.MAV_AUTOPILOT_PX4
PLAN_FRAMES = {M.MAV_FRAME_GLOBAL: M.MAV_FRAME_GLOBAL,
               M.MAV_FRAME_GLOBAL_INT: M.MAV_FRAME_GLOBAL,
               M.MAV_FRAME_LOCAL_NED: M.MAV_FRAME_LOCAL_NED,
               M.MAV_FRAME_MISSION: M.MAV_FRAME_MISSION,
               M.MAV_FRAME_GLOBAL_RELATIVE_ALT: M.MAV_FRAME_GLOBAL_RELATIVE_ALT,
               M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: M.MAV_FRAME_GLOBAL_RELATIVE_ALT,
               M.MAV_FRAME_GLOBAL_TERRAIN_ALT: M.MAV_FRAME_GLOBAL_TERRAIN_ALT,
               M.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT: M.MAV_FRAME_GLOBAL_TERRAIN_ALT}
OUTPUTS = (".plan", ".json", ".waypoints")


def _number(v: float):
    """A REAL32 field as a JSON number (int when integral), NaN as null (as QGC writes it)."""
    if math.isnan(v):
        return None
    x = float(f32_text(v))
    return int(x) if x.is_integer() and abs(x) < 2**53 else x


def _exact(v: float, digits: int):
    x = round(v, digits)
    return int(x) if x.is_integer() else x


def _xy(msg, frame: int) -> tuple:
    if frame == M.MAV_FRAME_LOCAL_NED:
        return _exact(msg.x / LOCAL_SCALE, 4), _exact(msg.y / LOCAL_SCALE, 4)
    return _exact(msg.x / GLOBAL_SCALE, 7), _exact(msg.y / GLOBAL_SCALE, 7)


def _frame(msg) -> int:
    frame = PLAN_FRAMES.get(msg.frame)
    if frame is None:
        raise ValueError(f"item {msg.seq}: frame {msg.frame} has no file form here")
    return frame


def plan_item(msg) -> dict:
    """One MISSION_ITEM_INT as a QGC ``SimpleItem`` (doJumpId = seq + 1; a DO_JUMP's param1
    is its target's doJumpId, as QGC writes it)."""
    frame = _frame(msg)
    x, y = _xy(msg, frame)
    p1 = msg.param1 + 1 if msg.command == M.MAV_CMD_DO_JUMP else msg.param1
    params = [_number(p1), _number(msg.param2), _number(msg.param3),
              _number(msg.param4), x, y, _number(msg.z)]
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
            circles.append({"circle": {"center": list(_xy(m, M.MAV_FRAME_GLOBAL)),
                                       "radius": _number(m.param1)},
                            "inclusion": kind[1], "version": 1})
            k += 1
            continue
        n = max(int(m.param1), 1)
        polygons.append({"inclusion": kind[1], "polygon": [list(_xy(v, M.MAV_FRAME_GLOBAL))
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
            "plannedHomePosition": [_exact(math.degrees(lat), 7), _exact(math.degrees(lon), 7),
                                    _exact(alt, 3)],
            "vehicleType": M.MAV_TYPE_COAXIAL,
            "version": 2,
        },
        "rallyPoints": {"points": [[*_xy(m, M.MAV_FRAME_GLOBAL), _number(m.z)]
                                   for m in sorted(rally, key=lambda m: m.seq)], "version": 2},
        "version": 1,
    }


def plan_text(items: list, home, fence: list = (), rally: list = ()) -> str:
    """:func:`plan_document` as text: 4-space indent, sorted keys, newline at the end."""
    return json.dumps(plan_document(items, home, fence, rally), indent=4, sort_keys=True,
                      allow_nan=False) + "\n"


def _wpl_number(v: float) -> str:
    return f32_text(v)


def waypoints_text(items: list, home) -> str:
    """A ``QGC WPL 110`` file of MISSION_ITEM_INT messages: line 0 the home (frame 0, AMSL),
    then item k as seq k + 1 (a DO_JUMP's param1 a file seq too), tab-separated."""
    lat, lon, alt = home
    lines = [WPL_HEADER, "\t".join(["0", "1", "0", "16", "0", "0", "0", "0",
                                    f"{math.degrees(lat):.7f}", f"{math.degrees(lon):.7f}",
                                    f"{alt:.3f}", "1"])]
    for m in sorted(items, key=lambda m: m.seq):
        frame = _frame(m)
        x, y = _xy(m, frame)
        p1 = m.param1 + 1 if m.command == M.MAV_CMD_DO_JUMP else m.param1
        lines.append("\t".join([str(m.seq + 1), "0", str(frame), str(m.command),
                                *(_wpl_number(p) for p in (p1, m.param2, m.param3, m.param4)),
                                str(x), str(y), _wpl_number(m.z), str(int(m.autocontinue))]))
    return "\n".join(lines) + "\n"


def load_mission_file(path: str) -> Plan:
    """load_plan_file, with a bad or unreadable file as UsageError (exit 2)."""
    try:
        return load_plan_file(path)
    except PlanError as exc:
        raise UsageError(str(exc)) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise UsageError(f"{path}: cannot read: {exc}") from None


def upload_plan(c, plan: Plan, timeout: float, report=say) -> int:
    """Upload ``plan``'s mission (and, from a .plan, its fence and rally points: module doc);
    the number of mission items. MissionError if the vehicle refuses a list."""
    msgs = items_to_mavlink(plan.items, *c.target)
    whole = plan.file.lower().endswith((".plan", ".json"))
    if whole:
        c.mission_upload([], timeout=timeout, mission_type=M.MAV_MISSION_TYPE_FENCE)
    c.mission_upload(msgs, timeout=max(timeout, 0.2 * len(msgs)))
    if whole:
        for mtype, lst, what in ((M.MAV_MISSION_TYPE_FENCE, fence_to_mavlink(plan.fence,
                                                                            *c.target), "fence"),
                                 (M.MAV_MISSION_TYPE_RALLY, rally_to_mavlink(plan.rally,
                                                                             *c.target), "rally")):
            c.mission_upload(lst, timeout=max(timeout, 0.2 * len(lst)), mission_type=mtype)
            if lst:
                report(f"system {c.target[0]}: uploaded {len(lst)} {what} items")
    return len(msgs)


def upload_main(argv=None) -> int:
    p = link_parser("upload", "validate a mission file and upload it (mission protocol)")
    p.add_argument("file", metavar="FILE",
                   help="QGroundControl .plan, .waypoints (QGC WPL 110), mission .csv or .yaml")

    def act(c, a, plan):
        n = upload_plan(c, plan, a.timeout)
        say(f"system {c.target[0]}: uploaded {n} items from {a.file}: MISSION_ACK "
            f"{mission_result_name(M.MAV_MISSION_ACCEPTED)}")
    return run(p, argv, act, lambda a: load_mission_file(a.file))


def download_main(argv=None) -> int:
    p = link_parser("download", "download the vehicle's mission to a .plan or .waypoints file")
    p.add_argument("file", metavar="FILE", help="output .plan or .waypoints file ('-' = .plan "
                                                "on stdout)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing file")

    def prepare(a):
        if a.file == "-":
            return None
        out = Path(a.file)
        if out.suffix.lower() not in OUTPUTS:
            raise UsageError(f"{a.file}: the output must be a .plan or .waypoints file")
        if out.exists() and not a.overwrite:
            raise UsageError(f"{a.file}: exists (use --overwrite)")
        if not out.parent.is_dir():
            raise UsageError(f"{a.file}: directory {str(out.parent)!r} does not exist")
        return out

    def act(c, a, out):
        items = c.mission_download(timeout=max(a.timeout, 5.0))
        home = c.home(a.timeout)
        if out is not None and out.suffix.lower() == ".waypoints":
            text = waypoints_text(items, home)
        else:
            fence = c.mission_download(timeout=max(a.timeout, 5.0),
                                       mission_type=M.MAV_MISSION_TYPE_FENCE)
            rally = c.mission_download(timeout=max(a.timeout, 5.0),
                                       mission_type=M.MAV_MISSION_TYPE_RALLY)
            text = plan_text(items, home, fence, rally)
        if out is None:
            sys.stdout.write(text)
            return 0
        out.write_text(text)
        say(f"system {c.target[0]}: downloaded {len(items)} items to {out}")
        return 0
    return run(p, argv, act, prepare)


def clear_main(argv=None) -> int:
    p = link_parser("clear", "clear the vehicle's mission")

    def act(c, a, _):
        c.mission_clear(a.timeout)
        say(f"system {c.target[0]}: mission cleared")
    return run(p, argv, act)
