"""``glmav-gcs upload FILE | download FILE | clear``: the vehicle's mission.

``upload`` validates the whole file first (``gcs_tools.plans.files``: a QGroundControl ``.plan``, a
mission CSV or YAML; a bad file exits 2 with ``FILE:LINE: field: problem`` and nothing is
sent), then runs the mission protocol and reports the vehicle's MISSION_ACK. ``download`` writes the
vehicle's mission as a QGroundControl ``.plan`` (:func:`plan_text`) that ``upload`` reads back
unchanged: the same items, frame and numbers (REAL32 fields written as their shortest text,
local x/y in metres to 1e-4, lat/lon in degrees to 1e-7), ``plannedHomePosition`` from the
vehicle's HOME_POSITION. ``clear`` removes the mission.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink

from gcs_tools.plans.files import GLOBAL_SCALE, LOCAL_SCALE, PlanError, items_to_mavlink, load_plan
from gcs_tools.vehicle.commands import UsageError, link_parser, run, say
from gcs_tools.vehicle.messages import f32_text, mission_result_name

M = mavlink
PX4_FIRMWARE = M.MAV_AUTOPILOT_PX4
PLAN_FRAMES = {M.MAV_FRAME_LOCAL_NED: M.MAV_FRAME_LOCAL_NED,
               M.MAV_FRAME_GLOBAL_RELATIVE_ALT: M.MAV_FRAME_GLOBAL_RELATIVE_ALT,
               M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: M.MAV_FRAME_GLOBAL_RELATIVE_ALT}


def _number(v: float):
    """A REAL32 field as a JSON number (int when integral), NaN as null (as QGC writes it)."""
    if math.isnan(v):
        return None
    x = float(f32_text(v))
    return int(x) if x.is_integer() and abs(x) < 2**53 else x


def _exact(v: float, digits: int):
    x = round(v, digits)
    return int(x) if x.is_integer() else x


def plan_item(msg) -> dict:
    """One MISSION_ITEM_INT as a QGC ``SimpleItem``."""
    frame = PLAN_FRAMES.get(msg.frame)
    if frame is None:
        raise ValueError(f"item {msg.seq}: frame {msg.frame} has no .plan form here")
    if frame == M.MAV_FRAME_LOCAL_NED:
        x, y = _exact(msg.x / LOCAL_SCALE, 4), _exact(msg.y / LOCAL_SCALE, 4)
    else:
        x, y = _exact(msg.x / GLOBAL_SCALE, 7), _exact(msg.y / GLOBAL_SCALE, 7)
    params = [_number(msg.param1), _number(msg.param2), _number(msg.param3),
              _number(msg.param4), x, y, _number(msg.z)]
    return {"autoContinue": bool(msg.autocontinue), "command": int(msg.command),
            "doJumpId": int(msg.seq) + 1, "frame": frame, "params": params,
            "type": "SimpleItem"}


def plan_document(items: list, home) -> dict:
    """A QGroundControl plan (JSON object) of MISSION_ITEM_INT messages; ``home`` = (lat rad,
    lon rad, alt m AMSL) becomes plannedHomePosition."""
    lat, lon, alt = home
    return {
        "fileType": "Plan",
        "geoFence": {"circles": [], "polygons": [], "version": 2},
        "groundStation": "glmav-gcs",
        "mission": {
            "firmwareType": PX4_FIRMWARE,
            "items": [plan_item(m) for m in sorted(items, key=lambda m: m.seq)],
            "plannedHomePosition": [_exact(math.degrees(lat), 7), _exact(math.degrees(lon), 7),
                                    _exact(alt, 3)],
            "vehicleType": M.MAV_TYPE_COAXIAL,
            "version": 2,
        },
        "rallyPoints": {"points": [], "version": 2},
        "version": 1,
    }


def plan_text(items: list, home) -> str:
    """:func:`plan_document` as text: 4-space indent, sorted keys, newline at the end."""
    return json.dumps(plan_document(items, home), indent=4, sort_keys=True,
                      allow_nan=False) + "\n"


def load_mission_file(path: str):
    """load_plan, with a bad or unreadable file as UsageError (exit 2)."""
    try:
        return load_plan(path)
    except PlanError as exc:
        raise UsageError(str(exc)) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise UsageError(f"{path}: cannot read: {exc}") from None


def upload_main(argv=None) -> int:
    p = link_parser("upload", "validate a mission file and upload it (mission protocol)")
    p.add_argument("file", metavar="FILE", help="QGroundControl .plan, mission .csv or .yaml")

    def act(c, a, items):
        msgs = items_to_mavlink(items, *c.target)
        c.mission_upload(msgs, timeout=max(a.timeout, 0.2 * len(msgs)))
        say(f"system {c.target[0]}: uploaded {len(msgs)} items from {a.file}: MISSION_ACK "
            f"{mission_result_name(M.MAV_MISSION_ACCEPTED)}")
    return run(p, argv, act, lambda a: load_mission_file(a.file))


def download_main(argv=None) -> int:
    p = link_parser("download", "download the vehicle's mission to a QGroundControl .plan")
    p.add_argument("file", metavar="FILE", help="output .plan file ('-' = stdout)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing file")

    def prepare(a):
        if a.file == "-":
            return None
        out = Path(a.file)
        if out.suffix.lower() not in (".plan", ".json"):
            raise UsageError(f"{a.file}: the output must be a .plan file")
        if out.exists() and not a.overwrite:
            raise UsageError(f"{a.file}: exists (use --overwrite)")
        if not out.parent.is_dir():
            raise UsageError(f"{a.file}: directory {str(out.parent)!r} does not exist")
        return out

    def act(c, a, out):
        items = c.mission_download(timeout=max(a.timeout, 5.0))
        text = plan_text(items, c.home(a.timeout))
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
