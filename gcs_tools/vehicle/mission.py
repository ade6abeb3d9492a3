"""``glmav-gcs upload FILE | download FILE | clear``: the vehicle's mission, fence and rally points.

``upload`` validates the whole file first (``gcs_tools.plans.load``: a QGroundControl ``.plan``,
a ``QGC WPL 110`` ``.waypoints``, a mission CSV or YAML; a bad file exits 2 with
``FILE:LINE: field: problem`` and nothing is sent), then runs the mission protocol and reports
the vehicle's MISSION_ACK. A ``.plan`` carries its fence and rally points too: the vehicle's fence
is cleared, the mission uploaded, then the plan's fence (mission type FENCE) and rally points
(RALLY), so that the vehicle checks the mission against the new fence (as QGC, mission first).
``download`` writes the vehicle's lists by the file's extension: a ``.plan``
(:func:`gcs_tools.plans.qgc_plan.plan_text`: mission, fence, rally points) or a ``.waypoints``
(:func:`gcs_tools.plans.waypoints.waypoints_text`: the mission, home on line 0), each of which
``upload`` reads back unchanged: the same items,
frames and numbers (REAL32 fields written as their shortest text, local x/y in metres to 1e-4,
lat/lon in degrees to 1e-7), the home from the vehicle's HOME_POSITION. ``clear`` removes the
mission.
"""

from __future__ import annotations

import sys
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink

from gcs_tools.plans.load import load_plan_file
from gcs_tools.plans.plan import Plan
from gcs_tools.plans.qgc_plan import plan_text
from gcs_tools.plans.table import PlanError
from gcs_tools.plans.to_mavlink import fence_to_mavlink, items_to_mavlink, rally_to_mavlink
from gcs_tools.plans.waypoints import waypoints_text
from gcs_tools.vehicle.commands import UsageError, link_parser, run, say
from gcs_tools.vehicle.messages import mission_result_name

M = mavlink
OUTPUTS = (".plan", ".json", ".waypoints")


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
